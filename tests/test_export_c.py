"""`scara export`: the generated C99 compiles with strict flags and runs the kernel's law (law_step).

The generated source is compiled with the batch harness of :mod:`scara_gym.tuning.export_check` into a shared
library and driven through ctypes: the closed-form map against the jitted thesis map and regions.closed_form,
the tick against law_step on 10^6 random joint steps over the maps' ranges, and the closed loop of the six
thesis scenarios with the compiled law inside the Python plant against the kernel's ``simulate``.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from scara_gym import controllers as ctl  # the packed columns: ctl.C_HI, ctl.C_K1, ...
from scara_gym.baselines.scenarios import THESIS_SCENARIOS
from scara_gym.codegen import FAULT_JUMP, FAULT_NONE, FAULT_NONFINITE, c_literal, generate_c
from scara_gym.controllers import KIND_FUZZY, FuzzyIPDConstants, JointController, pack_controllers
from scara_gym.errors import ParameterError
from scara_gym.fuzzy.regions import closed_form
from scara_gym.kernel import Disturbance, Scenario, simulate
from scara_gym.params import V_SAT
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, resolve_preset, save_preset
from scara_gym.trajectory import Move
from scara_gym.tuning.cli import main
from scara_gym.tuning.export_check import (
    CFLAGS,
    CompiledExport,
    as_seen,
    check_export,
    find_cc,
    fits_q16,
    guarded_run,
    law_batch,
    loop_bound,
    map_batch,
    random_law_inputs,
    random_map_inputs,
    trajectory_magnitudes,
)

CC = find_cc()
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc) on this machine")
NAME = "ctl"
N_RANDOM = 1_000_000

MAP_TOL_D = 1e-14
"""Bound on |C double map - thesis_map| / H (both exact to a few ulp of their different formulas)."""
MAP_TOL_F = 1e-6
"""Bound on |C float map - thesis_map| / H at float inputs (float rounding: a few ulp of 6e-8)."""
LAW_TOL_D = 1e-12
"""Bound on |v_C - v_law_step| [V] and on the state's difference (relative), double, random inputs."""
LAW_TOL_F = 1e-4
"""Bound on |v_C - v_law_step| [V], float code against the double law at the same (float-rounded) inputs."""
LOOP_TOL_D = 1e-9
"""Bound on the per-tick voltage difference [V] of the double law in the closed loop."""
LOOP_TOL_F = 1e-3
"""Bound on the per-tick voltage difference [V] of the float law in the closed loop."""
LOOP_TOL_Q = 2e-3
"""Bound on the per-tick voltage difference [V] of the fixed-point law in the closed loop (its angles in Q16.16)."""


BEST_FUZZY = resolve_preset(str(Path(__file__).parent / "data" / "main_job_best_preset.json"))
"""The main job's best (scara tune --n-trials 500 --seed 0; constants from docs/results/workspace_hold.md):
singletons of 2400-5900 V, a linear-equivalent derivative gain of 167 V/deg on joint 1."""
TUNED_IPD = resolve_preset(str(Path(__file__).parent / "data" / "high_gain_ipd_preset.json"))
"""A high-gain I-PD (K4 = Kd / T = 250 V/deg, ten times the CDM gains), stable on the thesis tasks."""


def sum_h_scale(laws: tuple) -> float:
    """How many hundreds of volts the largest H_I + H_PD of a fuzzy pair holds (at least 1; 1 for an I-PD): the
    double map's few-ulp difference from thesis_map is relative to H, so a run's tolerance scales with it."""
    c = pack_controllers(laws)
    return max(1.0, float(np.max(c[:, ctl.C_HI] + c[:, ctl.C_HPD])) / 100.0) if c[0, ctl.C_KIND] == KIND_FUZZY else 1.0


def check_loop_bound(laws: tuple, scenario: Scenario, precision: str) -> float:
    """The closed-loop bound [V] `scara export --check` derives for ``laws`` on ``scenario``."""
    ctrl = pack_controllers(laws)
    return max(loop_bound(precision, ctrl[j], m) for j, m in trajectory_magnitudes(laws, scenario))


def build(tmp_path: Path, laws: tuple, tag: str) -> CompiledExport:
    """Generate the C of ``laws`` (double, float, fixed) and compile it with the batch harness in tmp_path/tag."""
    return CompiledExport(generate_c(laws, name=NAME, precision="all"), tmp_path / tag)


def fixed_tick_bound(ctrl: np.ndarray, ref: np.ndarray, y: np.ndarray, mem: np.ndarray) -> np.ndarray:
    """The stated bound on |v_fixed - v| [V] of one tick from the same (Q16.16) inputs and state, per row and joint.

    Fuzzy: each map output is rounded to Q16 (2^-17 V) with H rounded to Q16 (2^-17 V), and its inputs a, b
    carry a 29-bit mantissa and Q30 rounding (|da| <= 2^-29 + 2^-31; F is 2H-Lipschitz in max(|da|, |db|))
    plus the Q30 quotient (H 2^-31): per map 2^-16 + H (2.5 * 2^-29 + 2^-31). I-PD: each of the four products
    is rounded to Q16 (2^-17 V) with a relative gain error 2^-29.
    """
    e = ref - y
    de, dy = e - mem[:, 2:4], y - mem[:, 4:6]
    if ctrl[0, ctl.C_KIND] == KIND_FUZZY:
        h = ctrl[:, ctl.C_HI] + ctrl[:, ctl.C_HPD]
        return np.broadcast_to(2.0**-15 + h * (2.5 * 2.0**-29 + 2.0**-31), e.shape)
    terms = (
        np.abs(ctrl[:, ctl.C_K1] * e)
        + np.abs(ctrl[:, ctl.C_K2] * de)
        + np.abs(ctrl[:, ctl.C_K3] * y)
        + np.abs(ctrl[:, ctl.C_K4] * dy)
    )
    return 4 * 2.0**-17 + 2.0**-29 * terms


def _laws_variants() -> dict[str, tuple]:
    f1, f2 = THESIS_FUZZY
    return {
        "thesis": THESIS_FUZZY,
        "fuzzy-aw-linear": (f1.replace(anti_windup=True, de_sign="linear"), f2.replace(anti_windup=True)),
        "cdm-ipd": THESIS_IPD,
        "ipd-aw": tuple(dataclasses.replace(g, anti_windup=True) for g in THESIS_IPD),
        "best": BEST_FUZZY,
        "tuned-ipd": TUNED_IPD,
    }


def test_generated_text_is_deterministic_and_literals_exact() -> None:
    a = generate_c(THESIS_FUZZY, name=NAME)
    assert a == generate_c(THESIS_FUZZY, name=NAME)
    assert "#include <" not in a.source + a.header  # no library header, not even math.h
    for x in (7.6775e-4, 1 / 3, 40.7557, 1e-300, 123456789.123456789):
        assert float(c_literal(x, "double")) == x
        assert np.float32(float(c_literal(x, "float")[:-1])) == np.float32(x)


@pytest.mark.parametrize("precision", ["double", "float", "fixed", "both", "all"])
@pytest.mark.parametrize("controller", ["thesis", "cdm-ipd"])
def test_every_kind_and_precision_compiles_alone(tmp_path: Path, controller: str, precision: str) -> None:
    """Each pair compiles with the strict flags, with a main that calls only the sets that were generated."""
    code = generate_c(_laws_variants()[controller], name="k", precision=precision)
    for fname, text in code.files().items():
        (tmp_path / fname).write_text(text)
    calls = {
        "double": "k_state s; double r[2] = {1.0, 2.0}, y[2] = {0.5, 0.25}, v[2]; k_init(&s); "
        'k_tick(&s, r, y, v); printf("%.17g %.17g\\n", v[0], v[1]);',
        "float": "k_state_f sf; float rf[2] = {1.0f, 2.0f}, yf[2] = {0.5f, 0.25f}, vf[2]; k_init_f(&sf); "
        'k_tick_f(&sf, rf, yf, vf); printf("%.9g %.9g\\n", vf[0], vf[1]);',
        "fixed": "k_state_q sq; int32_t rq[2] = {65536, 131072}, yq[2] = {32768, 16384}, vq[2]; k_init_q(&sq); "
        'k_tick_q(&sq, rq, yq, vq); printf("%.9g %.9g\\n", vq[0] / 65536.0, vq[1] / 65536.0);',
    }
    sets = {"both": ["double", "float"], "all": ["double", "float", "fixed"]}.get(precision, [precision])
    body = " ".join(calls[p] for p in sets)
    (tmp_path / "main.c").write_text(f'#include <stdio.h>\n#include "k.h"\nint main(void) {{ {body} return 0; }}\n')
    exe = tmp_path / "k"
    subprocess.run([CC, *CFLAGS, str(tmp_path / "k.c"), str(tmp_path / "main.c"), "-o", str(exe)], check=True)
    printed = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    want = [
        JointController(law).step(r, y)
        for law, r, y in zip(_laws_variants()[controller], (1.0, 2.0), (0.5, 0.25), strict=True)
    ]
    for k, p in enumerate(sets):
        got = [float(v) for v in printed[2 * k : 2 * k + 2]]
        np.testing.assert_allclose(
            got,
            want,
            rtol={"double": 1e-14, "float": 1e-5, "fixed": 0.0}[p],
            atol={"double": 1e-12, "float": 1e-12, "fixed": 1e-4}[p],
        )
    for p, fn in (("double", "k_tick("), ("float", "k_tick_f("), ("fixed", "k_tick_q(")):
        assert (fn in code.header) == (p in sets)
    assert ("#include <" in code.header) == ("fixed" in sets)  # stdint.h, for the fixed point only


def test_map_closed_form_over_the_twelve_regions(tmp_path: Path) -> None:
    """The C map is regions.closed_form bit for bit (double) and thesis_map to rounding (double and float)."""
    c = build(tmp_path, THESIS_FUZZY, "map")
    x1, l1, x2, l2, h = random_map_inputs(N_RANDOM, seed=7)
    for k in range(8):  # regions.closed_form takes one (L1, L2, H): eight blocks with theirs
        b = slice(k * 1000, (k + 1) * 1000)
        ones = np.ones(1000)
        same = c.fuzzy_map("double", x1[b], l1[k] * ones, x2[b], l2[k] * ones, h[k] * ones)
        np.testing.assert_array_equal(same, closed_form(x1[b], l1[k], x2[b], l2[k], h[k]))
    err_d = np.max(np.abs(c.fuzzy_map("double", x1, l1, x2, l2, h) - map_batch(x1, l1, x2, l2, h)) / h)
    f = [v.astype(np.float32).astype(np.float64) for v in (x1, l1, x2, l2, h)]
    err_f = np.max(np.abs(c.fuzzy_map("float", *f) - map_batch(*f)) / f[4])
    print(f"map, {N_RANDOM} inputs: max |C - thesis_map| / H: double {err_d:.3g}, float {err_f:.3g}")
    assert err_d <= MAP_TOL_D
    assert err_f <= MAP_TOL_F


@pytest.mark.parametrize("variant", ["thesis", "fuzzy-aw-linear", "cdm-ipd", "ipd-aw"])
def test_tick_matches_law_step_on_random_inputs(tmp_path: Path, variant: str) -> None:
    """10^6 random joint steps over the maps' ranges (10^5 for the other variants) of the compiled tick against
    the jitted law_step: double, float, and the fixed point within its stated bound."""
    laws = _laws_variants()[variant]
    c = build(tmp_path, laws, variant)
    ctrl = pack_controllers(laws)
    n = N_RANDOM // 2 if variant == "thesis" else N_RANDOM // 20  # ticks of both joints
    ref, y, mem = random_law_inputs(ctrl, n, seed=11)
    mem_py = mem.copy()
    v_py = law_batch(ref, y, mem_py, ctrl, V_SAT)
    v_c, mem_c = c.law("double", ref, y, mem)
    assert np.max(np.abs(v_c - v_py)) <= LAW_TOL_D
    assert np.max(np.abs(mem_c - mem_py) / np.maximum(np.abs(mem_py), 1.0)) <= LAW_TOL_D
    assert np.mean(np.abs(v_py) == V_SAT) > 0.05 and np.mean(np.abs(v_py) < V_SAT) > 0.05  # both branches hit
    if laws[0].anti_windup:  # the freeze branch is taken on a fair share of the draws
        plain = ctrl.copy()
        plain[:, ctl.C_AW] = 0.0
        mem_plain = mem.copy()
        law_batch(ref, y, mem_plain, plain, V_SAT)
        assert np.mean(mem_plain[:, 0] != mem_py[:, 0]) > 0.05
    # float: the same law on the float-rounded inputs, all in single precision
    rf, yf, mf = (a.astype(np.float32).astype(np.float64) for a in (ref, y, mem))
    v_pf = law_batch(rf, yf, mf.copy(), ctrl, V_SAT)
    v_f, _ = c.law("float", rf, yf, mf)
    err = np.abs(v_f - v_pf)
    # fixed point: the same law on the Q16.16-rounded inputs, in integers
    rq, yq, mq = (as_seen("fixed", a) for a in (ref, y, mem))
    v_pq = law_batch(rq, yq, mq.copy(), ctrl, V_SAT)
    v_q, _ = c.law("fixed", rq, yq, mq)
    # the bound holds where every angle and error fits Q16.16 (|x| < 32768 deg; beyond, e saturates); the thesis
    # I map reaches b = 1 only at De = L_De / K2 ~ 1.3e5 deg, so a good share of the draws lies outside
    fits = fits_q16(rq, yq, mq)[:, None]
    assert fits.mean() > 0.25
    err_q = np.where(fits, np.abs(v_q - v_pq), 0.0)
    bound_q = fixed_tick_bound(ctrl, rq, yq, mq)
    print(
        f"{variant}, {n} ticks x 2 joints: max |v_C - v_law_step|: double {np.max(np.abs(v_c - v_py)):.3g} V; "
        f"float {np.max(err):.3g} V; fixed {np.max(err_q):.3g} V (stated bound: max {np.max(bound_q):.3g} V, "
        f"largest share used {np.max(err_q / bound_q):.2f})"
    )
    assert np.max(err) <= LAW_TOL_F
    assert np.all(err_q <= bound_q)


@pytest.mark.parametrize("controller", ["thesis", "cdm-ipd"])
def test_closed_loop_of_the_thesis_scenarios(tmp_path: Path, controller: str) -> None:
    """The compiled tick inside the Python plant gives the kernel's voltages on every tick of the six tasks."""
    laws = _laws_variants()[controller]
    c = build(tmp_path, laws, controller)
    worst = {"double": 0.0, "float": 0.0, "fixed": 0.0}
    for scenario in THESIS_SCENARIOS.values():
        kernel_v = np.where(scenario.controlled, simulate(laws, scenario).v, 0.0)
        for p in worst:
            worst[p] = max(worst[p], float(np.max(np.abs(c.closed_loop(p, scenario) - kernel_v))))
    print(
        f"{controller}: max |v_C - v_kernel| over the six thesis tasks: double {worst['double']:.3g} V, "
        f"float {worst['float']:.3g} V, fixed {worst['fixed']:.3g} V"
    )
    assert worst["double"] <= LOOP_TOL_D
    assert worst["float"] <= LOOP_TOL_F
    assert worst["fixed"] <= LOOP_TOL_Q


def test_check_export_reports_every_precision(tmp_path: Path) -> None:
    """check_export (what `scara export --check` prints) measures the same quantities within the same bounds."""
    one = {"both-0.8kg": THESIS_SCENARIOS["both-0.8kg"]}
    res = check_export(generate_c(THESIS_FUZZY, name=NAME), THESIS_FUZZY, tmp_path, samples=20_000, scenarios=one)
    assert [r.precision for r in res] == ["double", "float"]
    d, f = res
    assert d.map is not None and d.map <= MAP_TOL_D and d.tick <= LAW_TOL_D and d.loop_max <= LOOP_TOL_D
    assert f.map is not None and f.map <= MAP_TOL_F and f.tick <= LAW_TOL_F and f.loop_max <= LOOP_TOL_F
    assert f.loop_max > d.loop_max  # the float code is measurably less exact: the check sees it


def test_cli_export_writes_two_files_that_compile(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    preset = tmp_path / "best_preset.json"
    save_preset(preset, THESIS_FUZZY, meta={"study": "t"})
    out = tmp_path / "ctrl"
    assert main(["export", "--preset", str(preset), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert names == ["scara_ctrl.c", "scara_ctrl.h"]
    subprocess.run([CC, *CFLAGS, "-c", str(out / "scara_ctrl.c"), "-o", str(tmp_path / "x.o")], check=True)
    before = (out / "scara_ctrl.c").read_bytes()
    assert (
        main(["export", "--preset", str(preset), "--out", str(out), "--precision", "float", "--name", "arm2"]) == 0
    )  # our folder: written again without --force
    assert "double" not in (out / "arm2.h").read_text().split("#define")[-1]
    assert (out / "scara_ctrl.c").read_bytes() == before
    assert json.loads(preset.read_text())["meta"] == {"study": "t"}


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--name", "9bad"], "--name"),
        (["--name", "int"], "--name"),
        (["--precision", "half"], "--precision"),
        (["--preset", "nope.json"], "preset"),
        (["--max-jump", "0"], "--max-jump"),
        (["--max-jump", "nan"], "--max-jump"),
    ],
)
def test_cli_export_usage_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], needle: str
) -> None:
    out = tmp_path / "ctrl"
    args = ["export", "--preset", "thesis", "--out", str(out), *extra]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_cli_export_refuses_a_foreign_folder_and_its_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine\n")
    assert main(["export", "--preset", "thesis", "--out", str(foreign)]) == 2
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    assert main(["export", "--preset", "thesis", "--out", str(foreign), "--force"]) == 0
    preset = foreign / "p.json"
    save_preset(preset, THESIS_IPD)
    text = preset.read_text()
    capsys.readouterr()
    assert main(["export", "--preset", str(preset), "--out", str(preset)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert preset.read_text() == text


def test_fuzzy_constants_round_trip_in_the_source() -> None:
    """Every packed constant appears in the double source as a literal that reads back to the same double."""
    odd = {"K1": 1 / 3, "K2": 2 / 7, "H_I": 2 / 3}  # no short decimal form: the literal must carry 17 digits
    law = FuzzyIPDConstants(**odd, K3=0.1, K4=1e-7, L_e=0.3, L_De=7.1, L_y=1e5, L_Dy=3.3, H_PD=1e-3, de_sign="linear")
    src = generate_c((law, law), name=NAME, precision="double").source
    row = src.split(f"{NAME}_joints[2] = {{")[1].split("}")[0].strip().lstrip("{")
    vals = [float(v) for v in row.split(",")[:-1]]
    c = law.packed()
    columns = ("C_K1", "C_K2", "C_K3", "C_K4", "C_LE", "C_LDE", "C_LY", "C_LDY", "C_HI", "C_HPD")
    want = [float(c[getattr(ctl, name)]) for name in columns]
    want[1] = -want[1]  # the source holds -K2
    assert vals == want


def test_cli_export_check_prints_the_measured_differences(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ctrl"
    assert main(["export", "--preset", "cdm-ipd", "--out", str(out), "--precision", "all", "--check"]) == 0
    text = capsys.readouterr().out
    rows = [ln.split() for ln in text.splitlines() if ln.startswith(("  double", "  float", "  fixed"))]
    assert [r[0] for r in rows] == ["double", "float", "fixed"]
    for r in rows:  # precision, map, bound, tick, bound, loop, bound, result
        assert r[1] == r[2] == "-" and float(r[3]) <= float(r[4]) and float(r[5]) <= float(r[6]) and r[7] == "ok"
    assert float(rows[0][3]) <= LAW_TOL_D and float(rows[0][5]) <= LOOP_TOL_D
    assert "fixed point Q16.16: range +-32768" in text and "headroom" in text
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["scara_ctrl.c", "scara_ctrl.h"]


def test_cli_export_check_fails_when_the_compiled_code_differs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A cc that builds a slightly different controller (it changes K4 of joint 1 by 2.5 %, as a wrong constant
    or a miscompile would) makes --check exit 1 with one line, and nothing is written."""
    wrapper = tmp_path / "bin" / "cc"
    wrapper.parent.mkdir()
    wrapper.write_text(
        '#!/bin/sh\nfor a in "$@"; do case "$a" in *ctl.c|*scara_ctrl.c) sed -i \'s/40\\.7557/41.7557/\' "$a";; '
        f'esac; done\nexec {CC} "$@"\n'
    )
    wrapper.chmod(0o755)
    monkeypatch.setenv("PATH", f"{wrapper.parent}:{__import__('os').environ['PATH']}")
    assert find_cc() == str(wrapper)
    out = tmp_path / "ctrl"
    assert main(["export", "--preset", "thesis", "--out", str(out), "--precision", "double", "--check"]) == 1
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "--check failed" in err[0] and "bound" in err[0], err
    assert "EXCEEDS" in cap.out
    assert not out.exists()


def test_constants_a_precision_cannot_hold_are_refused_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    big_h = THESIS_FUZZY[0].replace(H_I=1e5)  # 1e5 V does not fit Q16.16
    with pytest.raises(ParameterError, match="H_I"):
        generate_c((big_h, THESIS_FUZZY[1]), precision="fixed")
    generate_c((big_h, THESIS_FUZZY[1]), precision="both")  # double and float hold it
    huge = THESIS_FUZZY[0].replace(K4=1e39)
    with pytest.raises(ParameterError, match="overflows a float"):
        generate_c((huge, THESIS_FUZZY[1]), precision="float")
    preset = tmp_path / "big.json"
    save_preset(preset, (big_h, THESIS_FUZZY[1]))
    out = tmp_path / "ctrl"
    assert main(["export", "--preset", str(preset), "--out", str(out), "--precision", "all"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "H_I" in err[0]
    assert not out.exists()


START_CONTROLLERS = ["thesis", "cdm-ipd", "best", "tuned-ipd"]


@pytest.mark.parametrize("controller", START_CONTROLLERS)
def test_init_at_starts_bumplessly_at_rest(tmp_path: Path, controller: str) -> None:
    """At rest at 20 deg with the reference at 20 deg, the first tick after init_at outputs |v| < 1e-6 V in every
    precision (init alone, the simulator's start, outputs a large kick there), and the arm held there stays put."""
    laws = _laws_variants()[controller]
    c = build(tmp_path, laws, controller)
    at20 = np.full((1, 2), 20.0)
    hold = Scenario(joints="both", horizon=0.5, reference=Move(20.0, 20.0, 0.5), q0_deg=(20.0, 20.0), name="hold")
    for p in ("double", "float", "fixed"):
        v, fault, _ = c.run(p, c.new_state(p, y0=(20.0, 20.0)), at20, at20)
        assert np.all(np.abs(v) < 1e-6) and np.all(fault == FAULT_NONE), (p, v)
        v0, _, _ = c.run(p, c.new_state(p), at20, at20)
        assert np.all(np.abs(v0) > 1.0), (p, v0)  # what init_at is for
        trace = c.closed_loop_trace(p, hold, y0=(20.0, 20.0))
        assert np.max(np.abs(trace.v)) < 1e-6 and np.max(np.abs(trace.q - 20.0)) < 1e-9, p
    # after init_at the double tick is the Python law from the same memory (u_I = u_PD(y0, 0), y(-1) = y0)
    rng = np.random.default_rng(3)
    y0 = (12.5, -33.0)
    y = np.array(y0) + np.cumsum(rng.normal(0.0, 0.05, (400, 2)), axis=0)
    ref = np.array(y0) + np.linspace(0.0, 5.0, 400)[:, None]
    v_c, f_c, u_c = c.run("double", c.new_state("double", y0=y0), ref, y)
    v_py, f_py, u_py = guarded_run(laws, ref, y, y0=y0)
    tol = LAW_TOL_D * sum_h_scale(laws)
    assert np.max(np.abs(v_c - v_py)) <= tol and np.array_equal(f_c, f_py)
    assert np.max(np.abs(u_c - u_py) / np.maximum(np.abs(u_py), 1.0)) <= tol


def _sensor_stream(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """ref, y (n, 2) [deg]: a smooth motion with noise and, on about 2 % of the ticks, NaN, +-inf, 1e30 glitches,
    jumps of 15 deg and runs of bad samples, so the guard's every branch is taken."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    y = np.stack([30.0 * np.sin(2.0 * t), -20.0 * np.cos(1.5 * t)], axis=1) + rng.normal(0.0, 0.01, (n, 2))
    ref = y + rng.normal(0.0, 1.0, (n, 2))
    bad = rng.random((n, 2)) < 0.02
    kinds = rng.integers(0, 5, (n, 2))
    values = np.choose(kinds, [np.nan, np.inf, -np.inf, 1e30, 0.0])
    values = np.where(kinds == 4, y + 15.0, values)
    y = np.where(bad, values, y)
    y[1000:1006, 0] = np.nan  # a run of six: held counts 1..6, then the next good sample is accepted
    return ref, y


@pytest.mark.parametrize("controller", ["thesis", "fuzzy-aw-linear", "cdm-ipd", "ipd-aw"])
def test_guard_matches_its_python_reference(tmp_path: Path, controller: str) -> None:
    """On a stream with NaN, inf, 1e30 and 15-deg jumps the double tick gives the Python reference's (the guard,
    then law_step) voltages to LAW_TOL_D and the same fault flags; no output is ever non-finite."""
    laws = _laws_variants()[controller]
    c = build(tmp_path, laws, controller)
    ref, y = _sensor_stream(4000, seed=5)
    v_c, f_c, _ = c.run("double", c.new_state("double"), ref, y)
    v_py, f_py, _ = guarded_run(laws, ref, y)
    assert np.array_equal(f_c, f_py)
    assert np.max(np.abs(v_c - v_py)) <= LAW_TOL_D and np.all(np.isfinite(v_c))
    for f in (FAULT_NONFINITE, FAULT_JUMP):
        assert np.sum(f_c == f) > 20, f
    assert list(f_c[1000:1007, 0]) == [FAULT_NONFINITE] * 6 + [FAULT_NONE]
    _, info = c.read_state("double", c.new_state("double"))
    assert list(info) == [0, 0, 0, 0, 0, 0]  # init: no fault, nothing held, not primed
    v_f, f_f, _ = c.run("float", c.new_state("float"), ref, y)  # the float tick takes the same decisions
    assert np.array_equal(f_f, f_py) and np.all(np.isfinite(v_f))


def rejoin_tol(laws: tuple, scenario: Scenario, precision: str) -> float:
    """Largest |dv| [V] over the last 500 of 10^4 ticks between a run with one bad sample and the clean run:
    1e-9 V in double; float and fixed: twice the check's closed-loop bound (each run is within it of the
    kernel's, and their roundings part once the trajectories do)."""
    return 1e-9 if precision == "double" else 2.0 * check_loop_bound(laws, scenario, precision)


@pytest.mark.parametrize("controller", ["thesis", "cdm-ipd"])
def test_one_nan_in_ten_thousand_ticks_changes_nothing_after_the_flag_clears(tmp_path: Path, controller: str) -> None:
    """10^4 ticks of the thesis move in closed loop with one NaN measurement of both joints (mid-move, tick 500;
    at the hold, tick 9000): the flag is raised on that tick only (the next good sample clears it), nothing before
    it changes, and the run rejoins the run without the NaN; at the hold the held sample is the sample to 1e-4 V."""
    laws = _laws_variants()[controller]
    c = build(tmp_path, laws, controller)
    s = Scenario(joints="both", horizon=10.0, name="10s")
    for p in ("double", "float"):
        clean = c.closed_loop_trace(p, s)
        assert not clean.fault.any()  # the default limit never trips on the arm's own motion
        for k in (500, 9000):
            hit = c.closed_loop_trace(p, s, corrupt={k: (float("nan"), float("nan"))})
            assert [list(ij) for ij in np.argwhere(hit.fault)] == [[k, 0], [k, 1]], (p, k)
            assert np.all(hit.fault[k] == FAULT_NONFINITE) and np.all(np.isfinite(hit.v))
            dv = np.abs(hit.v - clean.v)
            assert np.max(dv[:k]) == 0.0
            print(f"{controller} {p} NaN at {k}: |dv| at it {np.max(dv[k]):.3g} V, last 500 {np.max(dv[-500:]):.3g} V")
            assert np.max(dv[-500:]) <= rejoin_tol(laws, s, p) and np.max(np.abs(hit.q - clean.q)[-500:]) <= 1e-5
            if k == 9000:  # the arm creeps at 1e-6 deg per tick: the held sample is the sample to 1e-4 V
                assert np.max(dv) <= max(1e-4, rejoin_tol(laws, s, p) if p != "double" else 0.0), (p, np.max(dv))


@pytest.mark.parametrize("controller", ["thesis", "cdm-ipd", "tuned-ipd"])
def test_a_1e30_glitch_does_not_wind_the_integral(tmp_path: Path, controller: str) -> None:
    """One sample of +1e30 / -1e30 deg (fixed point: the int32 limit) mid-move is flagged as a jump and held: the
    integral moves by no more than a normal tick's increment and the run rejoins the clean one. With the guard
    opened (a 1e31 deg limit) the same glitch winds the integral by volts."""
    laws = _laws_variants()[controller]
    c = build(tmp_path, laws, controller)
    s = Scenario(joints="both", horizon=10.0, name="10s")
    k = 500
    for p in ("double", "float", "fixed"):
        clean = c.closed_loop_trace(p, s)
        hit = c.closed_loop_trace(p, s, corrupt={k: (1e30, -1e30)})
        assert [list(ij) for ij in np.argwhere(hit.fault)] == [[k, 0], [k, 1]] and np.all(hit.fault[k] == FAULT_JUMP)
        normal = np.max(np.abs(np.diff(clean.u_i, axis=0)))
        assert np.max(np.abs(hit.u_i[k] - hit.u_i[k - 1])) <= normal, p
        assert np.max(np.abs(hit.v - clean.v)[-500:]) <= rejoin_tol(laws, s, p), p
    wide = CompiledExport(generate_c(laws, name=NAME, precision="double", max_jump=1e31), tmp_path / "wide")
    wound = wide.closed_loop_trace("double", Scenario(joints="both", horizon=0.6, name="s"), corrupt={k: (1e30, -1e30)})
    assert np.max(np.abs(wound.u_i[k] - wound.u_i[k - 1])) > 1.0 and not wound.fault.any()


def test_the_jump_limit_is_configurable(tmp_path: Path) -> None:
    """A limit below the move's 0.19 deg per tick holds samples of the thesis move (and flags them); the default
    limit holds none over the six thesis tasks (the closed-loop test above runs them)."""
    tight = CompiledExport(generate_c(THESIS_FUZZY, name=NAME, precision="all", max_jump=0.1), tmp_path / "tight")
    s = THESIS_SCENARIOS["both-0kg"]
    for p in ("double", "float", "fixed"):
        trace = tight.closed_loop_trace(p, s)
        assert np.sum(trace.fault == FAULT_JUMP) > 10, p
    assert "#define CTL_MAX_JUMP_DEG 0.1 " in generate_c(THESIS_FUZZY, name=NAME, max_jump=0.1).header
    with pytest.raises(ParameterError, match="max_jump"):
        generate_c(THESIS_FUZZY, max_jump=0.0)


@pytest.mark.parametrize("controller", ["fuzzy-aw-linear", "ipd-aw"])
def test_anti_windup_in_closed_loop(tmp_path: Path, controller: str) -> None:
    """A load torque the amplifier cannot hold (20 N m on joint 1, 6.7 N m on joint 2 for 0.5 s at the hold)
    saturates the output, so the preset's anti-windup freezes the integral (the kernel's voltages differ with and
    without it); the compiled tick reproduces the kernel's run with it on, in double to LOOP_TOL_D and in float
    and fixed point within the check's closed-loop bound."""
    laws = _laws_variants()[controller]
    c = build(tmp_path, laws, controller)
    push = (Disturbance(1, 1.2, 1.7, 20.0), Disturbance(2, 1.2, 1.7, 20.0 / 3))
    s = Scenario(joints="both", horizon=2.5, disturbances=push, name="push")
    kernel_v = simulate(laws, s).v
    plain = tuple(dataclasses.replace(law, anti_windup=False) for law in laws)
    assert np.max(np.abs(simulate(plain, s).v - kernel_v)) > 0.1  # the freeze is taken
    assert np.max(np.abs(c.closed_loop("double", s) - kernel_v)) <= LOOP_TOL_D
    for p in ("float", "fixed"):
        assert np.max(np.abs(c.closed_loop(p, s) - kernel_v)) <= check_loop_bound(laws, s, p), p


@pytest.mark.parametrize("controller", ["thesis", "cdm-ipd", "best", "tuned-ipd"])
def test_check_bounds_hold_and_follow_the_gains(tmp_path: Path, controller: str) -> None:
    """check_export's bounds (from the gains and the magnitudes met) hold for every precision on the thesis, CDM,
    the main job's best and a high-gain I-PD; a code generated from other gains (K4 + 2.5 %) exceeds them."""
    laws = _laws_variants()[controller]
    one = {"both-0.8kg": THESIS_SCENARIOS["both-0.8kg"]}
    res = check_export(
        generate_c(laws, name=NAME, precision="all"), laws, tmp_path / "ok", samples=20_000, scenarios=one
    )
    for r in res:
        assert r.bounds is not None and r.exceeded() == [], (r.precision, r)
    off = tuple(dataclasses.replace(law, K4=law.K4 * 1.025) if isinstance(law, FuzzyIPDConstants) else
                dataclasses.replace(law, Kd=law.Kd * 1.025) for law in laws)  # fmt: skip
    bad = check_export(
        generate_c(off, name=NAME, precision="all"), laws, tmp_path / "off", samples=20_000, scenarios=one
    )
    assert all(r.exceeded() for r in bad)


def test_check_bounds_grow_with_the_gains() -> None:
    """The float and fixed closed-loop bounds of the main job's best (H up to 5900 V) and of the high-gain I-PD
    are larger than those of the thesis and CDM presets: the bounds follow the law's sensitivity."""
    s = THESIS_SCENARIOS["both-0kg"]
    for p in ("float", "fixed"):
        assert check_loop_bound(BEST_FUZZY, s, p) > 2 * check_loop_bound(THESIS_FUZZY, s, p)
        assert check_loop_bound(TUNED_IPD, s, p) > 2 * check_loop_bound(THESIS_IPD, s, p)


SANITIZE = ("-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all", "-g", "-O1")
_SAN_MAIN = r"""
#include <stdio.h>
#include "k.h"
/* 3000 ticks from init_at(20, -20) with a NaN, +-inf, 1e30, -1e300 or a wild int32 sample every 50 ticks */
int main(void)
{
    const double zero = 0.0;
    double bad[5];
    int32_t bad_q[3] = {INT32_MAX, -INT32_MAX, 0};
    double y0[2] = {20.0, -20.0}, v[2];
    float y0f[2] = {20.0f, -20.0f}, vf[2];
    int32_t y0q[2] = {20 * 65536, -20 * 65536}, vq[2];
    k_state s;
    k_state_f sf;
    k_state_q sq;
    long n, faults = 0;
    bad[0] = zero / zero;
    bad[1] = 1.0 / zero;
    bad[2] = -1.0 / zero;
    bad[3] = 1e30;
    bad[4] = -1e300;
    k_init_at(&s, y0);
    k_init_at_f(&sf, y0f);
    k_init_at_q(&sq, y0q);
    for (n = 0; n < 3000; ++n) {
        double r[2], y[2];
        float rf[2], yf[2];
        int32_t rq[2], yq[2];
        int j;
        r[0] = 20.0 + 0.01 * (double)n;
        r[1] = -20.0;
        y[0] = n % 50 == 0 ? bad[(n / 50) % 5] : 20.0 + 0.005 * (double)n;
        y[1] = n % 50 == 25 ? bad[(n / 50) % 5] : -20.0;
        for (j = 0; j < 2; ++j) {
            rf[j] = (float)r[j];
            yf[j] = y[j] - y[j] == 0.0 && (y[j] < 1e38 && y[j] > -1e38) ? (float)y[j] : (float)bad[(n / 50) % 3];
            rq[j] = (int32_t)(r[j] * 65536.0);
            yq[j] = y[j] - y[j] == 0.0 && (y[j] < 3e4 && y[j] > -3e4) ? (int32_t)(y[j] * 65536.0) : bad_q[n % 3];
        }
        k_tick(&s, r, y, v);
        k_tick_f(&sf, rf, yf, vf);
        k_tick_q(&sq, rq, yq, vq);
        faults += (s.fault[0] != K_FAULT_NONE) + (s.fault[1] != K_FAULT_NONE);
        if (!(v[0] - v[0] == 0.0 && v[1] - v[1] == 0.0 && vf[0] - vf[0] == 0.0f && vf[1] - vf[1] == 0.0f)) {
            printf("non-finite output at tick %ld\n", n);
            return 1;
        }
    }
    printf("%ld\n", faults);
    return 0;
}
"""


@pytest.mark.parametrize("controller", ["thesis", "cdm-ipd"])
def test_generated_code_is_clean_under_asan_and_ubsan(tmp_path: Path, controller: str) -> None:
    """All three sets, from init_at, fed NaN, +-inf, 1e30 and -1e300 (and wild int32 samples in fixed point):
    no sanitizer report, every output finite, and the double set holds exactly the samples it should (one per
    bad sample; each is a glitch or not finite)."""
    code = generate_c(_laws_variants()[controller], name="k", precision="all")
    for fname, text in code.files().items():
        (tmp_path / fname).write_text(text)
    (tmp_path / "main.c").write_text(_SAN_MAIN)
    exe = tmp_path / "k_san"
    cmd = [CC, *CFLAGS, *SANITIZE, str(tmp_path / "k.c"), str(tmp_path / "main.c"), "-o", str(exe)]
    built = subprocess.run(cmd, capture_output=True, text=True)
    if built.returncode != 0 and "sanitize" in built.stderr + built.stdout:
        pytest.skip(f"this cc cannot build with sanitizers: {built.stderr.strip().splitlines()[-1:]}")
    assert built.returncode == 0, built.stderr
    done = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stderr == "", done.stdout + done.stderr
    assert int(done.stdout) == 2 * 3000 // 50  # one bad sample per joint every 50 ticks, each held
