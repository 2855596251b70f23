"""The closed-loop kernel against the compiled-C reference, the reference controller loop, and itself."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess

import numpy as np
import pytest

from scara_gym.baselines.scenarios import CONTROLLERS, THESIS_SCENARIOS
from scara_gym.controllers import JointController, pack_controllers
from scara_gym.errors import ParameterError
from scara_gym.kernel import R_V, REC_Q, REC_V, Disturbance, EpisodeBatch, Scenario, evaluate, simulate
from scara_gym.metrics import CANONICAL_METRICS, KERNEL_METRICS, joint_metrics
from scara_gym.params import THESIS_ARM
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD

from .conftest import DATA, SHARED_BENCH

REFERENCE = json.loads((DATA / "reference_table.json").read_text())
JOINTS = {1: "1", 2: "2", 3: "both"}


def _close(got: float, want: float) -> bool:
    """SPEC: agree to 1e-6 relative or 1e-9 absolute, whichever is looser."""
    return abs(got - want) <= max(1e-6 * abs(want), 1e-9)


def test_committed_reference_table_is_what_the_c_reference_prints() -> None:
    script = SHARED_BENCH / "reference.sh"
    if not script.exists() or shutil.which("cc") is None:
        pytest.skip("../shared/bench/reference.sh or a C compiler is not available here")
    live = json.loads(subprocess.run(["bash", str(script), "table"], capture_output=True, text=True, check=True).stdout)
    assert live == REFERENCE


@pytest.mark.parametrize(
    "row", REFERENCE, ids=lambda r: f"{r['controller']}-j{r['joints']}-{r['payload_kg']}kg-joint{r['joint']}"
)
def test_sixteen_joint_results_match_the_c_reference(row: dict) -> None:
    scenario = Scenario(joints=JOINTS[row["joints"]], payload=float(row["payload_kg"]))
    m = simulate(CONTROLLERS[row["controller"]], scenario).metrics[f"joint{row['joint']}"]
    for key in CANONICAL_METRICS:
        assert _close(m[key], row[key]), (key, m[key], row[key])


def test_substeps_do_not_change_the_thesis_results_beyond_the_tolerance() -> None:
    for row in REFERENCE[-2:]:
        scenario = Scenario(joints="both", payload=0.8, substeps=4)
        m = simulate(THESIS_FUZZY, scenario).metrics[f"joint{row['joint']}"]
        for key in CANONICAL_METRICS:
            assert _close(m[key], row[key]), key


@pytest.mark.parametrize("laws", [THESIS_FUZZY, THESIS_IPD], ids=["fuzzy", "ipd"])
def test_kernel_equals_the_reference_step_loop(laws) -> None:
    """The kernel's wiring (measure, control, hold, step) against JointController driving rk4_step by hand."""
    from scara_gym.dynamics import PLANT_NONLINEAR, rk4_step
    from scara_gym.params import DEG

    scenario = Scenario(payload=0.8, horizon=0.5)
    res = simulate(laws, scenario)
    ctrls = [JointController(law) for law in laws]
    x = np.zeros(4)
    p = THESIS_ARM.with_payload(0.8).packed()
    for n in range(scenario.n_ticks):
        np.testing.assert_allclose(res.q[n], x[:2] / DEG, rtol=1e-12, atol=1e-12)
        v = [c.step(res.ref[n, j], x[j] / DEG) for j, c in enumerate(ctrls)]
        np.testing.assert_allclose(res.v[n], v, rtol=1e-12, atol=1e-12)
        rk4_step(x, v[0], v[1], 0.0, 0.0, 1e-3, 1, p, PLANT_NONLINEAR)


def test_kernel_metrics_equal_the_array_definitions() -> None:
    res = simulate(THESIS_FUZZY, Scenario(payload=0.8))
    for j in range(2):
        ref = joint_metrics(res.t, res.ref[:, j], res.q[:, j], res.v[:, j])
        for key in KERNEL_METRICS:
            assert res.metrics[f"joint{j + 1}"][key] == pytest.approx(ref[key], rel=1e-10, abs=1e-12)


def test_uncontrolled_joint_gets_zero_volts_and_no_metrics() -> None:
    res = simulate(THESIS_FUZZY, Scenario(joints="1"))
    assert set(res.metrics) == {"joint1"}
    assert np.all(res.v[:, 1] == 0.0)
    assert np.max(np.abs(res.q[:, 1])) > 0  # free joint 2 is pushed by the coupling


def test_batch_equals_single_episodes_on_all_scenarios() -> None:
    scenarios = list(THESIS_SCENARIOS.values())
    sets = [THESIS_FUZZY, THESIS_IPD, tuple(law.replace(H_I=150.0) for law in THESIS_FUZZY)]
    batch = evaluate(sets, scenarios)
    assert batch.metrics.shape == (3, 6, 2, len(KERNEL_METRICS))
    for i, laws in enumerate(sets):
        for s, sc in enumerate(scenarios):
            single = simulate(laws, sc).metrics
            for j in range(2):
                if sc.controlled[j]:
                    got = dict(zip(KERNEL_METRICS, batch.metrics[i, s, j], strict=True))
                    assert got == single[f"joint{j + 1}"]
                else:
                    assert np.all(batch.metrics[i, s, j] == 0.0)
    assert not batch.diverged.any()


def test_episode_batch_slices_reproduce_the_whole_episode() -> None:
    sc = Scenario(payload=0.8)
    whole = simulate(THESIS_FUZZY, sc)
    eb = EpisodeBatch(2, sc.n_ticks, record=True)
    eb.load(0, sc)
    eb.load(1, dataclasses.replace(sc, joints="2"))
    ctrl = np.stack([pack_controllers(THESIS_FUZZY)] * 2)
    iae = 0.0
    while eb.tick(0) < sc.n_ticks:
        iae += eb.advance(ctrl, 37)[0, 0, 0]
    np.testing.assert_array_equal(eb.rec[0, :, REC_Q], whole.q)
    np.testing.assert_array_equal(eb.rec[0, :, REC_V], whole.v)
    assert iae == pytest.approx(whole.metrics["joint1"]["iae_deg_s"], rel=1e-12)
    assert np.all(eb.rec[1, :, R_V] == 0.0)


def test_advance_sets_runs_every_set_on_every_slot_as_one_episode_would() -> None:
    """m constant sets on copies of every slot in one call: bitwise the episodes simulate() runs per set and
    task, in slices as in one go, with inactive slots left as they are."""
    scs = [
        Scenario(payload=0.8),
        Scenario(joints="2", q0_deg=(0.0, 5.0)),
        Scenario(disturbances=(Disturbance(1, 0.5, 1.0, 1.0),), noise_std_deg=0.01, seed=2),
    ]
    sets = [THESIS_FUZZY, THESIS_IPD]
    n = max(sc.n_ticks for sc in scs)
    eb = EpisodeBatch(len(scs), n)
    for b, sc in enumerate(scs):
        eb.load(b, sc)
    ctrls = np.stack([pack_controllers(p) for p in sets])
    state, met = eb.copies(len(sets))
    eb.advance_sets(ctrls, state, met, 700, active=np.array([True, False, True]))
    assert np.all(state[1::3, 0] == eb.state[1, 0]) and np.all(met[1::3] == 0.0)  # slot 1 not run yet
    eb.advance_sets(ctrls, state, met, n)
    for i, laws in enumerate(sets):
        for b, sc in enumerate(scs):
            single = simulate(laws, sc).metrics
            for j in range(2):
                if sc.controlled[j]:
                    assert dict(zip(KERNEL_METRICS, met[i * len(scs) + b, j], strict=True)) == single[f"joint{j + 1}"]
    assert not EpisodeBatch.diverged_rows(state).any()
    with pytest.raises(ParameterError, match="advance_sets needs ctrls"):
        eb.advance_sets(ctrls[:1], state, met, 10)
    with pytest.raises(ParameterError, match="m >= 1"):
        eb.copies(0)


def test_noise_is_seeded_and_changes_the_result() -> None:
    base = Scenario(noise_std_deg=0.05, quantise=True, seed=3)
    a = simulate(THESIS_FUZZY, base)
    b = simulate(THESIS_FUZZY, base)
    c = simulate(THESIS_FUZZY, dataclasses.replace(base, seed=4))
    np.testing.assert_array_equal(a.v, b.v)
    assert np.max(np.abs(a.v - c.v)) > 1e-3
    clean = simulate(THESIS_FUZZY, Scenario())
    assert a.metrics["joint1"]["tv_v"] > clean.metrics["joint1"]["tv_v"]


def test_quantisation_rounds_to_encoder_counts() -> None:
    q = simulate(THESIS_FUZZY, Scenario(quantise=True))
    clean = simulate(THESIS_FUZZY, Scenario())
    # 614,400 counts/rev = 5.9e-4 deg: tracking is practically unchanged, but the control signal differs
    assert q.metrics["joint1"]["iae_deg_s"] == pytest.approx(clean.metrics["joint1"]["iae_deg_s"], rel=1e-3)
    assert np.max(np.abs(q.v - clean.v)) > 0


def test_load_torque_disturbance_acts_against_the_motor() -> None:
    d = Disturbance(joint=1, t_start=1.2, t_end=1.5, torque=2.0)
    res = simulate(THESIS_FUZZY, Scenario(disturbances=(d,)))
    clean = simulate(THESIS_FUZZY, Scenario())
    n = int(1.2 / 1e-3)
    np.testing.assert_array_equal(res.q[: n + 1], clean.q[: n + 1])
    assert np.max(res.e[n:, 0]) > np.max(clean.e[n:, 0])  # pushed back: error grows
    assert np.mean(res.v[n:1500, 0]) > np.mean(clean.v[n:1500, 0])  # controller pushes harder


@pytest.mark.parametrize("scale", [1e6])
def test_divergence_guard_on_absurd_constants(scale: float) -> None:
    absurd = tuple(
        law.replace(K1=law.K1 * scale, K3=law.K3 * scale, H_I=law.H_I * scale, H_PD=law.H_PD * scale)
        for law in THESIS_FUZZY
    )
    for sc in (Scenario(), Scenario(v_sat=1e12)):
        res = simulate(absurd, sc)
        for m in res.metrics.values():
            assert all(np.isfinite(list(m.values())))
    unsat = simulate(absurd, Scenario(v_sat=1e12))
    assert unsat.diverged and unsat.diverged_at is not None and unsat.diverged_at < 2.0
    k = round(unsat.diverged_at / 1e-3)
    assert np.all(np.isfinite(unsat.q[: k + 1])) and np.all(np.isnan(unsat.q[k + 1 :]))
    batch = evaluate([absurd, THESIS_FUZZY], [Scenario(v_sat=1e12)])
    assert batch.diverged.tolist() == [[True], [False]]
    assert np.all(np.isfinite(batch.metrics))
    ipd_absurd = tuple(dataclasses.replace(g, Ki=g.Ki * scale, Kp=g.Kp * scale) for g in THESIS_IPD)
    assert simulate(ipd_absurd, Scenario(v_sat=1e12)).diverged


def test_linear_and_decoupled_plants_run_and_differ() -> None:
    iae = {
        p: simulate(THESIS_FUZZY, Scenario(plant=p, payload=0.8)).metrics["joint1"]["iae_deg_s"]
        for p in ("nonlinear", "linear", "decoupled")
    }
    assert len({round(v, 6) for v in iae.values()}) == 3
    assert all(abs(v - iae["nonlinear"]) < 0.2 * iae["nonlinear"] for v in iae.values())


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(joints="3"), "joints"),
        (dict(plant="rigid"), "plant"),
        (dict(payload=-1.0), "payload"),
        (dict(horizon=0.0), "horizon"),
        (dict(substeps=0), "substeps"),
        (dict(noise_std_deg=-1.0), "noise"),
    ],
)
def test_bad_scenarios_raise_naming_the_parameter(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        Scenario(**kwargs)


def test_payload_on_the_arm_or_on_the_scenario_is_one_task() -> None:
    on_scenario = Scenario(joints="both", payload=0.8)
    on_arm = Scenario(joints="both", arm=THESIS_ARM.with_payload(0.8))
    assert on_arm.payload == 0.8 and on_scenario.arm_params() == on_arm.arm_params()
    a, b = simulate(THESIS_FUZZY, on_scenario), simulate(THESIS_FUZZY, on_arm)
    assert a.metrics == b.metrics
    assert a.metrics["joint1"]["iae_deg_s"] == pytest.approx(11.14033, abs=5e-6)  # SPEC: fuzzy, both, 0.8 kg
    assert Scenario(payload=0.8, arm=THESIS_ARM.with_payload(0.8)).payload == 0.8  # the same value twice is fine
    with pytest.raises(ParameterError, match="payload is given twice"):
        Scenario(payload=0.5, arm=THESIS_ARM.with_payload(0.8))


def test_every_place_that_takes_a_payload_and_an_arm_refuses_two_payloads_by_one_rule() -> None:
    from scara_gym.envs.options import CommonOptions
    from scara_gym.params import one_payload
    from scara_gym.stability import discrete_plant

    heavy = THESIS_ARM.with_payload(0.8)
    assert one_payload(None, heavy) == one_payload(0.0, heavy) == one_payload(0.8, heavy) == 0.8
    assert one_payload(0.5, THESIS_ARM) == 0.5 and one_payload((0.0, 1.0), THESIS_ARM) == (0.0, 1.0)
    messages = set()
    for make in (
        lambda: Scenario(payload=0.5, arm=heavy),
        lambda: CommonOptions(payload=0.5, arm=heavy),
        lambda: discrete_plant("linear", payload=0.5, arm=heavy),
    ):
        with pytest.raises(ParameterError, match="payload is given twice") as err:
            make()
        messages.add(str(err.value))
    assert len(messages) == 1  # one rule, one message
    assert CommonOptions(payload=0.8, arm=heavy).tasks.sample(np.random.default_rng(0)).arm_params().payload == 0.8
    with pytest.raises(ParameterError, match="payload must be >= 0"):
        one_payload(-0.1, THESIS_ARM)


def test_thesis_claims_hold() -> None:
    """Section 5.3: fuzzy tracks much faster, reaches 90 deg, with a larger and busier control signal."""
    f = simulate(THESIS_FUZZY, Scenario(joints="both", payload=0.8)).metrics
    c = simulate(THESIS_IPD, Scenario(joints="both", payload=0.8)).metrics
    for j in ("joint1", "joint2"):
        assert f[j]["iae_deg_s"] < 0.25 * c[j]["iae_deg_s"]
        assert abs(f[j]["final_e_deg"]) < 0.2 < abs(c[j]["final_e_deg"])
        assert f[j]["tv_v"] > 10 * c[j]["tv_v"]
    slow = simulate(THESIS_IPD, Scenario(joints="1", horizon=8.0)).full_metrics()["joint1"]
    # the CDM I-PD needs about 5 s to come within 0.5 deg of 90 deg
    res = simulate(THESIS_IPD, Scenario(joints="1", horizon=8.0))
    inside = np.nonzero(np.abs(res.e[:, 0]) > 0.5)[0][-1] * 1e-3
    assert 4.0 < inside < 6.5
    assert slow["settling_time_s"] < 8.0
