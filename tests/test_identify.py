"""``scara identify`` and scara_gym.identify: exact recovery, interval coverage on noisy logs, refusals, real logs
(delay, encoder offset, gaps, a poor start), logs as files come, and validation on data the fit did not see."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from scara_gym.armfile import load_arm
from scara_gym.errors import ParameterError
from scara_gym.identify import (
    MAX_DROPPED_ROWS,
    MAX_GAP_PERIODS,
    MAX_LOG_BYTES,
    PARAMETERS,
    arm_of,
    identify,
    make_log,
    parse_log,
    plot_fit,
    plot_validation,
    predict,
    quantise,
    read_log,
    replay,
    thesis_start,
    theta_of,
)
from scara_gym.kernel import Scenario, simulate
from scara_gym.params import DEG, NO_LOOP, THESIS_ARM, V_SAT, LoopParams
from scara_gym.plotting import figure_problems
from scara_gym.presets import THESIS_FUZZY
from scara_gym.trajectory import Waypoints
from scara_gym.tuning.cli import main

OTHER_ARM = dataclasses.replace(THESIS_ARM, m2=THESIS_ARM.m2 * 1.2, payload=0.5)
"""The synthetic other arm: link 2 20 % heavier, carrying 0.5 kg."""


def _metrics(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict[str, dict[str, float]]:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_identify_simulate_gives_the_same_iae(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log, arm_file, png = tmp_path / "log.csv", tmp_path / "arm.json", tmp_path / "fit.png"
    truth = _metrics(
        capsys, ["simulate", "--controller", "fuzzy", "--payload", "0.5", "--horizon", "6", "--out", str(log), "--json"]
    )
    assert main(["identify", "--log", str(log), "--out", str(arm_file), "--plot", str(png)]) == 0
    printed = capsys.readouterr().out
    for name in PARAMETERS:
        assert name in printed
    assert "95%" in printed and "residual" in printed
    assert png.stat().st_size > 0
    arm = load_arm(arm_file)
    assert arm.payload == pytest.approx(0.5, rel=1e-6)
    np.testing.assert_allclose(arm.packed(), THESIS_ARM.with_payload(0.5).packed(), rtol=1e-6)
    again = _metrics(capsys, ["simulate", "--controller", "fuzzy", "--arm", str(arm_file), "--horizon", "6", "--json"])
    for j in ("joint1", "joint2"):
        assert again[j]["iae_deg_s"] == pytest.approx(truth[j]["iae_deg_s"], rel=0.01)


def test_thesis_start_is_the_first_order_identification() -> None:
    """Figures 5.2-5.3: B/K = 1/slope (181.89, 411.04 deg/s per V) and I/K = T B/K (T = 0.2657, 0.1563 s)."""
    th = dict(zip(PARAMETERS, thesis_start(), strict=True))
    assert th["B1/K1"] == pytest.approx(1.0 / (181.89 * DEG), rel=1e-3)
    assert th["B2/K2"] == pytest.approx(1.0 / (411.04 * DEG), rel=1e-3)
    assert th["I1/K1"] == pytest.approx(0.2657 * th["B1/K1"], rel=1e-9)
    assert th["I2/K2"] == pytest.approx(0.1563 * th["B2/K2"], rel=1e-9)
    assert th["payload"] == 0.0


def test_parameters_map_back_to_the_same_arm() -> None:
    for arm in (THESIS_ARM, OTHER_ARM, THESIS_ARM.with_payload(0.8)):
        back = arm_of(theta_of(arm))
        np.testing.assert_allclose(back.packed(), arm.packed(), rtol=1e-12)
        assert back.payload == pytest.approx(arm.payload)
    with pytest.raises(ParameterError, match="not physical"):
        arm_of(theta_of(OTHER_ARM) * np.array([0.1, 1, 1, 1, 1, 1, 1]))  # J_M1 < 0


@pytest.fixture(scope="module")
def other_arm_episode() -> object:
    return simulate(THESIS_FUZZY, Scenario(arm=OTHER_ARM, horizon=6.0, noise_std_deg=0.01, seed=3))


def test_true_parameters_inside_the_95_intervals_on_noisy_quantised_logs(other_arm_episode: object) -> None:
    """Six seeded logs (noise 0.01 deg, quantised to 0.01 deg): at least 90 % of the 42 intervals hold the truth.

    Over 60 seeds (experiments/sim_to_real.py) the coverage is about 95 %, so 38 or more of 42 holds with
    probability 0.94 for independent intervals; these seeds give 40 of 42 (seed 0 misses B1/K1 and r/K1, two
    correlated estimates)."""
    res = other_arm_episode
    truth = theta_of(OTHER_ARM)
    inside = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        q = quantise(res.q + rng.normal(0.0, 0.01, res.q.shape), 0.01)
        fit = identify([make_log(res.t, res.v, q, name=f"seed {seed}")], delay=0)  # the kernel's loop has none
        inside.append((fit.low <= truth) & (truth <= fit.high))
        assert 0.008 < fit.rms_deg[0] < 0.013 and 0.008 < fit.rms_deg[1] < 0.013  # the noise and the steps
        np.testing.assert_allclose(fit.values, truth, rtol=0.05)
    rate = np.mean(inside)
    assert rate >= 0.9, f"coverage {rate:.2f}"


def test_log_columns_in_any_order_with_extra_columns(tmp_path: Path) -> None:
    res = simulate(THESIS_FUZZY, Scenario(horizon=0.5))
    path = tmp_path / "log.csv"
    table = np.column_stack([res.q[:, 1], res.v[:, 0], res.t, res.t * 0 + 7.0, res.q[:, 0], res.v[:, 1]])
    np.savetxt(path, table, delimiter=",", header="q2,v1,t,temperature,q1,v2", comments="", fmt="%.12g")
    log = read_log(path)
    np.testing.assert_allclose(log.q, res.q, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(log.v, res.v, rtol=1e-11, atol=1e-11)
    (tmp_path / "bad.csv").write_text("t,v1,q1,q2\n0,0,0,0\n")
    with pytest.raises(ParameterError, match="lacks column"):
        read_log(tmp_path / "bad.csv")


def test_a_joint_without_excitation_is_refused_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log, arm_file = tmp_path / "j1.csv", tmp_path / "arm.json"
    assert main(["simulate", "--joints", "1", "--horizon", "1", "--out", str(log)]) == 0
    capsys.readouterr()
    assert main(["identify", "--log", str(log), "--out", str(arm_file)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "joint 2 is not excited" in err and "I2/K2" in err
    assert not arm_file.exists()


def test_fit_figure_has_title_labels_and_legend(other_arm_episode: object) -> None:
    res = other_arm_episode
    fit = identify([make_log(res.t, res.v, res.q, name="noise-free")])
    assert figure_problems(plot_fit(fit)) == []


def test_a_log_too_short_to_identify_a_parameter_is_refused_by_name() -> None:
    """A 0.3 s, 0.05 V step on both joints (noise 0.01 deg) barely moves the arm: the fit names what it lacks."""
    from scara_gym.dynamics import simulate_open_loop

    n = 300
    v = np.full((n, 2), 0.05)
    x = simulate_open_loop(np.zeros(4), v[:-1], 1e-3, 1, THESIS_ARM.with_payload(0.3).packed(), 0)
    q = x[:, :2] / DEG + np.random.default_rng(0).normal(0.0, 0.01, (n, 2))
    with pytest.raises(ParameterError, match=r"the logs cannot identify .*/K|payload"):
        identify([make_log(np.arange(n) * 1e-3, v, q)])


# --- a real arm's log: delay, encoder offset, noise, quantisation, arms far from the thesis ------------------------
REAL_NOISE_DEG = 0.02
"""The logged angles' noise (and the controller's) [deg]."""
REAL_STEP_DEG = 0.01
"""The logs' quantisation [deg]."""
REAL_DELAY = 1
"""The loop delay of the logs [ticks]: the voltage logged at row k reaches the arm at row k + 1."""
REAL_OFFSET_DEG = np.array([0.3, 0.3])
"""Both encoders' zero offsets [deg] (logged = true + offset)."""
REAL_RATIOS = (
    ((1.3, 0.7, 1.5, 0.6, 1.2, 0.8), 0.3),
    ((1.2, 1.5, 0.7, 1.4, 1.5, 1.5), 0.5),
    ((0.7, 0.6, 0.5, 1.5, 0.6, 0.55), 0.1),
)
"""Three arms: each identifiable quantity the thesis' times a factor in [0.5, 1.5] (I1/K1, I2/K2, B1/K1, B2/K2,
r/K1, r/K2), and a payload [kg]."""
FRESH_REFERENCE = (Waypoints((0.0, -40.0, 30.0), (0.8, 1.0)), Waypoints((0.0, 60.0, -30.0), (0.7, 1.1)))
"""An excitation the fit never sees (the fitted logs follow the thesis move)."""


def _real_arm(k: int) -> object:
    ratios, payload = REAL_RATIOS[k]
    return arm_of(np.append(theta_of(THESIS_ARM)[:6] * np.array(ratios), payload))


def _real_log(arm: object, reference: object, seed: int, horizon: float = 3.0) -> tuple[object, np.ndarray]:
    """A log from the kernel's closed loop with the imperfections a real loop adds: the log's voltage column runs
    one tick ahead of the voltage the arm received (a one-tick delay), the angles carry the encoders' offsets,
    noise and quantisation. Returns the log and the true logged angles (offsets, no noise)."""
    res = simulate(
        THESIS_FUZZY, Scenario(arm=arm, reference=reference, horizon=horizon, noise_std_deg=REAL_NOISE_DEG, seed=seed)
    )
    truth = res.q[:-REAL_DELAY] + REAL_OFFSET_DEG
    rng = np.random.default_rng(seed + 1000)
    q = quantise(truth + rng.normal(0.0, REAL_NOISE_DEG, truth.shape), REAL_STEP_DEG)
    return make_log(res.t[:-REAL_DELAY], res.v[REAL_DELAY:], q, name=f"arm seed {seed}"), truth


FITTED_REFERENCE = Waypoints((0.0, 90.0, -30.0), (1.0, 1.2))
"""The fitted logs' reference on both joints: out to 90 deg and back past 0 (q2 sweeps both signs)."""


@pytest.fixture(scope="module")
def real_fits() -> list[tuple[object, object, object]]:
    """Two logs per arm (seeds 2k, 2k + 1), each fitted on its own: (arm, log, fit)."""
    out = []
    for k in range(len(REAL_RATIOS)):
        arm = _real_arm(k)
        for seed in (2 * k, 2 * k + 1):
            log, _ = _real_log(arm, FITTED_REFERENCE, seed=seed)
            out.append((arm, log, identify([log])))
    return out


def test_real_logs_from_arms_far_from_the_thesis_fit_with_honest_intervals(real_fits: list) -> None:
    """Three arms up to +-50 % from the thesis per identifiable quantity, logs with noise 0.02 deg, quantisation,
    a one-tick delay and 0.3 deg encoder offsets: no log refused, the delay found, >= 90 % of the 54 intervals
    (7 quantities, the delay, joint 2's offset; two logs per arm) hold the truth, and each fit predicts a fresh
    excitation within 0.05 deg of its true angles."""
    inside = []
    for seed, (arm, _, fit) in enumerate(real_fits):
        ratios = theta_of(arm)[:6] / theta_of(THESIS_ARM)[:6]
        assert (np.abs(ratios - 1) <= 0.5 + 1e-9).all() and np.abs(ratios - 1).max() >= 0.4
        truth = theta_of(arm)
        assert fit.delay == REAL_DELAY
        inside += list((fit.low <= truth) & (truth <= fit.high))
        inside.append(fit.delay_low <= REAL_DELAY <= fit.delay_high)
        inside.append(fit.offset_low <= REAL_OFFSET_DEG[1] <= fit.offset_high)
        assert 0.018 < min(fit.rms_deg) and max(fit.rms_deg) < 0.023  # the noise and the steps, nothing else
        fresh, fresh_truth = _real_log(arm, FRESH_REFERENCE, seed=10 + seed)
        pred = predict(fit, fresh)
        assert np.abs(pred.predicted - fresh_truth).max() < 0.05
        assert max(pred.rms_deg) < 1.2 * REAL_NOISE_DEG  # against the noisy log: the noise, hardly more
    rate = float(np.mean(inside))
    assert len(inside) == 54 and rate >= 0.9, f"coverage {rate:.2f}"


def test_a_log_that_starts_in_motion_is_fitted_with_its_initial_speed() -> None:
    """The first 0.4 s of a log cut off: the arm moves at about 100 deg/s at the first row; the fit estimates that
    speed (within 2 deg/s: the voltage before the first row is not logged) and the arm within 1 %."""
    arm = _real_arm(1)
    res = simulate(THESIS_FUZZY, Scenario(arm=arm, reference=FITTED_REFERENCE, horizon=3.0))
    cut = 400
    rng = np.random.default_rng(7)
    q = quantise(res.q[cut:] + rng.normal(0.0, REAL_NOISE_DEG, res.q[cut:].shape), REAL_STEP_DEG)
    fit = identify([make_log(res.t[cut:] - res.t[cut], res.v[cut:], q, name="moving")], delay=0)
    assert np.abs(res.dq[cut]).max() > 50.0
    np.testing.assert_allclose(fit.w0_deg[0], res.dq[cut], atol=2.0)
    np.testing.assert_allclose(fit.values, theta_of(arm), rtol=0.01)


def test_the_loop_terms_are_written_to_the_arm_file(real_fits: list, tmp_path: Path) -> None:
    from scara_gym.armfile import loop_from_dict, read_arm_file, save_arm

    _, _, fit = real_fits[0]
    path = tmp_path / "arm.json"
    save_arm(path, fit.arm, meta={"identified": fit.as_dict()}, loop=fit.loop)
    data = read_arm_file(path)
    assert loop_from_dict(data) == LoopParams(delay_ticks=REAL_DELAY, q2_offset_deg=fit.offset_deg)
    assert load_arm(path) == fit.arm
    json.dumps(fit.as_dict())  # the meta is JSON
    assert loop_from_dict({"arm": {}}) is NO_LOOP or loop_from_dict({"arm": {}}) == NO_LOOP
    bad = dict(data, loop={"delay_ticks": 1.5})
    with pytest.raises(ParameterError, match=r"delay_ticks must be an integer in \[0, 20\]"):
        loop_from_dict(bad)
    with pytest.raises(ParameterError, match="q2_offset_deg"):
        LoopParams(q2_offset_deg=float("nan"))


def test_the_fit_does_not_depend_on_its_start(real_fits: list) -> None:
    """From a start far off (every quantity a third of the truth, no payload), the same answer as the default
    starts'; a start that is not 7 numbers is refused."""
    arm, log, fit = real_fits[2]
    bad_start = theta_of(arm) * np.array([1 / 3] * 6 + [0.0])
    again = identify([log], start=bad_start, delay=REAL_DELAY)
    assert again.starts[0].name == "your start"
    np.testing.assert_allclose(again.values, fit.values, rtol=1e-6, atol=1e-9)
    assert again.delay_given and (again.delay_low, again.delay_high) == (REAL_DELAY, REAL_DELAY)
    with pytest.raises(ParameterError, match="start must be 7 finite numbers"):
        identify([log], start=[1.0, 2.0])
    with pytest.raises(ParameterError, match="same data"):
        identify([log, dataclasses.replace(log, name="copy")])
    with pytest.raises(ParameterError, match=r"delay must be an integer in \[0, 20\]"):
        identify([log], delay=21)


def test_validation_figure_has_title_labels_and_legend(real_fits: list) -> None:
    arm, log, fit = real_fits[4]
    fresh, _ = _real_log(arm, FRESH_REFERENCE, seed=20, horizon=1.0)
    pred = predict(fit, fresh)
    assert "validation" in pred.line() and "prediction error" in pred.line()
    assert figure_problems(plot_validation([pred])) == []
    with pytest.raises(ParameterError, match="did not see"):
        predict(fit, log)


# --- logs as they come ------------------------------------------------------------------------------------------
def _csv(res: object, header: str = "t,v1,v2,q1,q2", newline: str = "\n") -> str:
    table = np.column_stack([res.t, res.v, res.q])
    rows = [",".join(f"{x:.12g}" for x in row) for row in table]
    return newline.join([header, *rows]) + newline


def _with_column(text: str, name: str, value: str) -> str:
    """The CSV text with one more column: ``name`` in the header, ``value`` in every row."""
    header, *rows = text.splitlines()
    return "\n".join([f"{header},{name}", *(f"{row},{value}" for row in rows)]) + "\n"


@pytest.fixture(scope="module")
def short_episode() -> object:
    return simulate(THESIS_FUZZY, Scenario(horizon=0.5))


def test_a_bom_crlf_and_blank_lines_read_as_the_plain_file(short_episode: object) -> None:
    plain = parse_log(_csv(short_episode), "plain")
    messy = parse_log(
        "\ufeff\r\n" + _csv(short_episode, newline="\r\n").replace("\r\n0.1,", "\r\n\r\n0.1,") + "\r\n\n", "messy"
    )
    for a, b in ((plain.t, messy.t), (plain.v, messy.v), (plain.q, messy.q)):
        np.testing.assert_array_equal(a, b)
    assert messy.ignored == ()


def test_malformed_logs_are_refused_naming_the_line_or_column(short_episode: object) -> None:
    text = _csv(short_episode)
    lines = text.splitlines()
    with pytest.raises(ParameterError, match=r"column 'q1' appears twice in its header \(columns 4 and 6\)"):
        parse_log(_with_column(text, "q1", "0"), "dup")
    extra = "\n".join([*lines[:5], lines[5] + ",7", *lines[6:]])
    with pytest.raises(ParameterError, match=r"line 6 has 6 fields, more than the header's 5"):
        parse_log(extra, "extra")
    log = parse_log(_with_column(text, "temp", "20"), "x")
    assert log.ignored == ("temp",)
    sat = "\n".join([*lines[:8], "0.007,50,0,0,0", *lines[9:]])
    with pytest.raises(
        ParameterError, match=rf"line 9: v1 = 50 V is beyond the amplifier's saturation \(\+-{V_SAT:g} V\)"
    ):
        parse_log(sat, "sat")
    back = "\n".join([*lines[:8], lines[7], *lines[9:]])
    with pytest.raises(ParameterError, match=r"line 9: t = .* does not increase"):
        parse_log(back, "back")
    gap = "\n".join([*lines[:20], *lines[20 + MAX_GAP_PERIODS + 1 :]])
    with pytest.raises(ParameterError, match=r"line 21: a gap of .* split the log there"):
        parse_log(gap, "gap")


def test_units_are_checked_by_name(short_episode: object) -> None:
    res = short_episode
    rad = dataclasses.replace(res, q=res.q * DEG)
    with pytest.raises(ParameterError, match=r"q1 spans 0.623 \(q2 0.592\): radians\? this needs degrees"):
        parse_log(_csv(rad), "rad")
    ms = dataclasses.replace(res, t=res.t * 1000.0)
    with pytest.raises(ParameterError, match=r"t steps by 1 \(median\): milliseconds\? this needs seconds"):
        parse_log(_csv(ms), "ms")


def test_dropped_rows_are_simulated_on_the_logs_grid() -> None:
    """Rows dropped where the voltage does not change: the replay on the log's grid, each dropped row's voltage
    held from the row before, is the full log's replay at the remaining rows; a log lacking more rows than
    MAX_DROPPED_ROWS is refused."""
    from scara_gym.dynamics import simulate_open_loop

    n = 400
    v = np.repeat(np.array([[0.5, -0.4], [-0.3, 0.6], [0.2, 0.1], [-0.6, -0.5]]), n // 4, axis=0)
    p = THESIS_ARM.with_payload(0.3).packed()
    x = simulate_open_loop(np.zeros(4), v[:-1], 1e-3, 1, p, 0)
    t, q = np.arange(n) * 1e-3, x[:, :2] / DEG
    keep = np.setdiff1d(np.arange(n), [31, 57, 58, 222, 350])  # inside constant-voltage stretches
    full = replay(make_log(t, v, q), p)
    gappy = make_log(t[keep], v[keep], q[keep])
    assert not gappy.uniform and list(gappy.dropped) == [31, 57, 58, 222, 350]
    np.testing.assert_allclose(replay(gappy, p), full[keep], atol=1e-9)
    sparse = np.setdiff1d(np.arange(n), np.arange(10, 10 + 6 * 60, 6))  # 60 single rows dropped
    with pytest.raises(ParameterError, match=rf"60 rows .* before row 10\); at most {MAX_DROPPED_ROWS} dropped rows"):
        make_log(t[sparse], v[sparse], q[sparse])


def test_a_real_log_with_dropped_rows_is_identified(real_fits: list) -> None:
    """Five rows dropped from a real-like log (issue 34: refused as "t must be uniformly spaced"): the fit, on the
    log's 1 ms grid with the dropped rows' voltages estimated, finds the delay and the arm within its intervals
    (held from the row before instead, the closed loop's tick-to-tick voltage noise of about 0.5 V moved the
    delay to 2 ticks and the residual to 5 times the noise)."""
    arm, log, _ = real_fits[0]
    keep = np.setdiff1d(np.arange(len(log.t)), [400, 900, 901, 1500, 2400])
    gappy = make_log(log.t[keep], log.v[keep], log.q[keep], name="gappy")
    fit = identify([gappy])
    assert fit.delay == REAL_DELAY
    truth = theta_of(arm)
    assert np.mean((fit.low <= truth) & (truth <= fit.high)) >= 6 / 7
    assert max(fit.rms_deg) < 0.023
    assert [d.shape for d in fit.dropped_v] == [(5, 2)]


def test_cli_refuses_bad_log_files_before_reading(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import os

    good = tmp_path / "good.csv"
    good.write_text(_csv(simulate(THESIS_FUZZY, Scenario(horizon=0.05))))
    huge = tmp_path / "huge.csv"
    with huge.open("wb") as fh:
        fh.truncate(MAX_LOG_BYTES + 1)  # sparse: nothing is written
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    out = tmp_path / "arm.json"
    cases = [
        (["--log", str(good), "--log", str(tmp_path / "." / "good.csv")], "is given twice"),
        (["--log", str(good), "--validate", str(good)], "is given twice"),
        (["--log", "/dev/zero"], "fifo or socket, not a file"),
        (["--log", str(fifo)], "fifo or socket, not a file"),
        (["--log", str(huge)], f"more than the {MAX_LOG_BYTES} accepted"),
        (["--log", str(good), "--delay", "21"], "--delay"),
        (["--log", str(good), "--validate-plot", str(tmp_path / "v.png")], "--validate-plot needs --validate"),
        (["--log", str(good), "--start", str(good)], "--start"),
    ]
    for path, expected in (("/dev/zero", "not a regular file"), (fifo, "not a regular file"), (huge, "accepted")):
        with pytest.raises(ParameterError, match=expected):
            read_log(path)  # the Python API checks before reading too
    for argv, expected in cases:
        assert main(["identify", *argv, "--out", str(out)]) == 2, argv
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and expected in err, (argv, err)
        assert not out.exists()


def test_cli_start_delay_and_validation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`scara identify` on a real-like log with --start, --delay and --validate: the arm file holds the loop
    terms and the validation, the prediction figure is written."""
    from scara_gym.armfile import loop_from_dict, read_arm_file, save_arm

    arm = _real_arm(0)
    log, _ = _real_log(arm, FITTED_REFERENCE, seed=7, horizon=2.5)
    fresh, _ = _real_log(arm, FRESH_REFERENCE, seed=6, horizon=2.0)
    paths = []
    for name, lg in (("log.csv", log), ("fresh.csv", fresh)):
        path = tmp_path / name
        table = np.column_stack([lg.t, lg.v, lg.q, lg.t * 0 + 21.5])
        np.savetxt(path, table, delimiter=",", header="t,v1,v2,q1,q2,temp", comments="", fmt="%.12g")
        paths.append(path)
    start, out, png = tmp_path / "start.json", tmp_path / "arm.json", tmp_path / "pred.png"
    save_arm(start, THESIS_ARM.with_payload(0.1))
    argv = ["identify", "--log", str(paths[0]), "--start", str(start), "--delay", "1", "--out", str(out)]
    assert main([*argv, "--validate", str(paths[1]), "--validate-plot", str(png)]) == 0
    printed = capsys.readouterr().out
    assert "your start" in printed and "delay    = 1 ticks" in printed and "(given)" in printed
    assert "note: " in printed and "temp" in printed
    assert f"validation {paths[1]}: prediction error rms" in printed
    data = read_arm_file(out)
    assert loop_from_dict(data).delay_ticks == 1
    assert abs(loop_from_dict(data).q2_offset_deg - REAL_OFFSET_DEG[1]) < 0.2
    assert max(data["meta"]["validated"][str(paths[1])]["rms_deg"]) < 1.5 * REAL_NOISE_DEG
    assert png.stat().st_size > 0


# --- Coulomb friction (asked for with friction="coulomb" / --friction coulomb) ---------------------------------
FRICTION_ARMS = ((0, 0.2, 0.1), (1, 0.05, 0.3))
"""(arm of REAL_RATIOS, fc1, fc2 [N m]): Coulomb torques of 1 to 3 % of each motor's torque at 8 V."""


@pytest.fixture(scope="module")
def friction_fits() -> list[tuple[object, object]]:
    """One real-like log per friction arm (noise, quantisation, a one-tick delay, offsets), fitted with friction."""
    out = []
    for k, fc1, fc2 in FRICTION_ARMS:
        arm = dataclasses.replace(_real_arm(k), fc1=fc1, fc2=fc2)
        log, _ = _real_log(arm, FITTED_REFERENCE, seed=30 + k)
        out.append((arm, identify([log], friction="coulomb")))
    return out


def test_coulomb_friction_is_identified_with_honest_intervals(friction_fits: list) -> None:
    """Arms with Coulomb friction 0.05-0.3 N m, logs with noise 0.02 deg: both friction intervals of each fit hold
    the truth, >= 90 % of all the intervals do, the arm carries the friction and the residual is the noise."""
    from scara_gym.identify import FRICTION_PARAMETERS, friction_of

    inside = []
    for arm, fit in friction_fits:
        assert fit.names == PARAMETERS + FRICTION_PARAMETERS and fit.delay == REAL_DELAY
        truth = np.append(theta_of(arm), friction_of(arm))
        held = (fit.low <= truth) & (truth <= fit.high)
        assert held[-2:].all(), (fit.low[-2:], truth[-2:], fit.high[-2:])
        inside += list(held)
        np.testing.assert_allclose([fit.arm.fc1, fit.arm.fc2], [arm.fc1, arm.fc2], rtol=0.05)
        assert max(fit.rms_deg) < 0.023
        assert "Fc1/K1" in fit.table() and "friction = " in fit.table() and "friction" in fit.as_dict()
    assert np.mean(inside) >= 0.9


def test_friction_off_by_default_and_on_a_friction_free_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Without --friction the fit and its arm file have no friction term; with --friction coulomb on a friction-free
    log the friction found is below 1e-3 N m (2 % of the least friction the test above identifies) and resolved to
    2e-3 N m."""
    log, _ = _real_log(_real_arm(0), FITTED_REFERENCE, seed=40, horizon=2.5)
    path = tmp_path / "log.csv"
    np.savetxt(path, np.column_stack([log.t, log.v, log.q]), delimiter=",", header="t,v1,v2,q1,q2", comments="")
    for friction, out in (([], tmp_path / "off.json"), (["--friction", "coulomb"], tmp_path / "on.json")):
        assert main(["identify", "--log", str(path), "--delay", "1", "--out", str(out), *friction]) == 0
        printed = capsys.readouterr().out
        data = json.loads(out.read_text())
        params = data["meta"]["identified"]["parameters"]
        if not friction:
            assert "Fc1/K1" not in printed and "friction" not in data["meta"]["identified"]
            assert not {"fc1", "fc2", "fc_speed"} & set(data["arm"]) and list(params) == list(PARAMETERS)
        else:
            assert "Fc1/K1" in printed and "Fc2/K2" in printed
            fitted = load_arm(out)
            for name, k in (("Fc1/K1", fitted.K_M1), ("Fc2/K2", fitted.K_M2)):
                lo, hi = params[name]["ci95"]
                value = params[name]["value"]
                assert abs(value) * k < 1e-3 and (hi - lo) / 2 * k < 2e-3, (name, lo, value, hi)  # N m
    assert main(["identify", "--log", str(path), "--out", str(tmp_path / "x.json"), "--friction", "dry"]) == 2
    assert "--friction" in capsys.readouterr().err
