"""Arm files: the JSON form of ArmParams, its validation, and ``--arm`` / ``arm=`` wherever the arm is chosen."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from scara_gym.armfile import (
    ARM_FORMAT,
    ARM_VERSION,
    arm_from_dict,
    arm_to_dict,
    load_arm,
    resolve_arm,
    save_arm,
)
from scara_gym.envs.options import CommonOptions
from scara_gym.errors import ParameterError
from scara_gym.kernel import Scenario, simulate
from scara_gym.params import THESIS_ARM
from scara_gym.presets import THESIS_FUZZY
from scara_gym.tuning.cli import main
from tests._helpers import QUICK_TUNE

HEAVY = dataclasses.replace(THESIS_ARM, m2=1.488, payload=0.5)


def test_round_trip_through_a_file(tmp_path: Path) -> None:
    path = tmp_path / "arm.json"
    save_arm(path, HEAVY, meta={"source": "test"})
    data = json.loads(path.read_text())
    assert data["format"] == ARM_FORMAT and data["version"] == ARM_VERSION and data["meta"] == {"source": "test"}
    assert load_arm(path) == HEAVY
    assert arm_from_dict(arm_to_dict(HEAVY)) == HEAVY
    assert arm_from_dict({"arm": {"payload": 0.8}}) == THESIS_ARM.with_payload(0.8)  # fields left out: thesis
    assert [p.name for p in tmp_path.iterdir()] == ["arm.json"]  # atomic: no temporary left behind
    assert resolve_arm(str(path)) == resolve_arm(data) == resolve_arm(HEAVY) == HEAVY
    assert resolve_arm(None) is THESIS_ARM


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"arm": {"m3": 1.0}}, "unknown field(s) 'm3'"),
        ({"arm": {"m2": -1.0}}, "'m2' must be in [0.001, 1000] kg; got -1.0"),
        ({"arm": {"m2": 1e300}}, "'m2' must be in [0.001, 1000] kg; got 1e+300"),
        ({"arm": {"m2": 10**400}}, "'m2' must be in [0.001, 1000] kg; got an integer of 401 digits"),
        ({"arm": {"T1": 1e-300}}, "'T1' must be in [0.001, 100] s"),
        ({"arm": {"payload": -0.1}}, "'payload' must be in [0, 5] kg"),
        ({"arm": {"payload": 10}}, "field 'payload' must be in [0, 5] kg; got 10"),
        ({"arm": {"T1": "fast"}}, "'T1' must be a number in [0.001, 100] s"),
        ({"arm": {"J_M1": True}}, "'J_M1' must be a number"),
        ({"arm": {"m1": float("nan")}}, "'m1' must be in [0.001, 1000] kg"),
        ({"arm": {}, "meta": "a string"}, "'meta' must be a JSON object"),
        ({"arm": {}, "format": "urdf"}, "'format' must be 'scara-gym-arm'"),
        ({"arm": {}, "version": 2}, "'version' must be 1"),
        ({"arms": {}}, "unknown key(s) 'arms'"),
        ({"arm": {"a2": 0.5}}, "centre of mass"),
    ],
)
def test_bad_arm_files_name_the_field_and_its_range(data: dict, message: str) -> None:
    with pytest.raises(ParameterError) as exc:
        arm_from_dict(data)
    assert message in str(exc.value)


def test_cli_refuses_a_bad_arm_file_in_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad, out = tmp_path / "bad.json", tmp_path / "o.csv"
    bad.write_text(json.dumps({"arm": {"K_M2_deg": 0}}))
    for argv in (
        ["simulate", "--out", str(out)],
        ["replay", "--voltages", str(bad), "--out", str(out)],
        ["stability"],
        ["tune"],
        ["reproduce", "--out", str(tmp_path / "r")],
        ["rl", "train"],
        ["cdm", "--tau", "0.75", "--gammas", "2.5,2,2"],
        ["rl", "tune", "--out", str(tmp_path / "hp")],
    ):
        assert main([*argv, "--arm", str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--arm" in err[0] and "'K_M2_deg' must be in [0.01, 100000]" in err[0], err
    assert main(["simulate", "--arm", str(tmp_path / "missing.json")]) == 2
    assert "is not a file" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def test_simulate_runs_the_arm_and_refuses_a_second_payload(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "heavy.json"
    save_arm(path, HEAVY)
    assert main(["simulate", "--arm", str(path), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    ref = simulate(THESIS_FUZZY, Scenario(arm=HEAVY))
    for j in ("joint1", "joint2"):
        assert got[j]["iae_deg_s"] == pytest.approx(ref.metrics[j]["iae_deg_s"], rel=1e-9)
    assert main(["simulate", "--arm", str(path), "--payload", "0.8"]) == 2
    assert "disagree" in capsys.readouterr().err


def test_cdm_designs_for_the_arm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``scara cdm --arm``: the joint model, and so the gains, are the arm file's (its payload included)."""
    from scara_gym import cdm

    path = tmp_path / "heavy.json"
    save_arm(path, HEAVY)
    argv = ["cdm", "--tau", "0.75", "--gammas", "3.5,3.9809,1.7717", "--json"]
    got = {}
    for name, extra in (("thesis", []), ("heavy", ["--arm", str(path)])):
        assert main([*argv, *extra]) == 0
        got[name] = json.loads(capsys.readouterr().out)
    Ap, Bp = cdm.plant_polynomials(1, "coupled", HEAVY)
    assert got["heavy"]["Ap"] == pytest.approx(Ap.tolist(), rel=1e-12)
    assert got["heavy"]["Bp"] == pytest.approx(Bp.tolist(), rel=1e-12)
    assert got["heavy"]["payload"] == HEAVY.payload and got["heavy"]["arm"] == str(path)
    design = cdm.design_ipd(Ap, Bp, 0.75, [3.5, 3.9809, 1.7717])
    assert got["heavy"]["gains"]["Kd"] == pytest.approx(design.Kd, rel=1e-9)
    assert got["heavy"]["gains"]["Kd"] != pytest.approx(got["thesis"]["gains"]["Kd"], rel=1e-3)
    for extra, message in ((["--plant", "printed"], "--plant printed"), (["--payload", "0.8"], "disagree")):
        assert main([*argv, "--arm", str(path), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0]


def test_rl_tune_trains_its_trials_on_the_arm(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``scara rl tune --arm``: every trial's run is on the arm (its config holds the arm file's object, without
    the payload, which the task randomisation draws), and the printed training command names the arm."""
    import shlex

    from scara_gym.armfile import arm_from_dict

    monkeypatch.chdir(tmp_path)
    path = tmp_path / "heavy.json"
    save_arm(path, HEAVY)
    argv = ["rl", "tune", "--n-trials", "1", "--timesteps", "64", "--eval-episodes", "2", "--no-progress"]
    assert main([*argv, "--arm", str(path)]) == 0
    out = capsys.readouterr().out
    config = json.loads(next((tmp_path / "runs").rglob("config.json")).read_text())
    assert arm_from_dict(config["env_kwargs"]["arm"]) == HEAVY.with_payload(0.0)
    hint = shlex.split(out.split("train with it: ", 1)[1].strip())
    assert hint[hint.index("--arm") + 1] == str(path)
    twice = ["--arm", str(path), "--env-kwargs", json.dumps({"arm": str(path)}), "--study-name", "again"]
    assert main([*argv, *twice]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "given twice" in err[0]


def test_every_env_takes_the_arm(tmp_path: Path) -> None:
    import gymnasium as gym

    path = tmp_path / "heavy.json"
    save_arm(path, HEAVY)
    opts = CommonOptions(arm=str(path))
    task = opts.tasks.sample(np.random.default_rng(0))
    assert task.arm_params() == HEAVY
    with pytest.raises(ParameterError, match="payload is given twice"):
        CommonOptions(arm=HEAVY, payload=(0.0, 1.0))
    with pytest.raises(ParameterError, match="arm must be"):
        CommonOptions(arm=3.0)  # type: ignore[arg-type]
    for env_id in ("ScaraFuzzyIPD-v2", "ScaraFuzzyIPDTune-v0"):
        env = gym.make(env_id, arm=HEAVY.with_payload(0.0), payload=0.3)
        env.reset(seed=0)
        env.close()


def test_a_study_records_its_arm_and_runs_on_it() -> None:
    from scara_gym.tuning.objectives import ObjectiveConfig, Problem

    cfg = ObjectiveConfig(scenarios=("both-0kg",), constraint="none", envelope=False)
    assert "arm" not in Problem(objective=cfg).to_dict()  # studies on the thesis arm keep their stored form
    problem = Problem(objective=cfg, arm=HEAVY)
    assert Problem.from_dict(json.loads(json.dumps(problem.to_dict()))) == problem
    obj = problem.build()
    assert obj.scenarios[0].arm_params() == HEAVY.with_payload(0.0)  # the named task keeps its own payload
    assert obj.value(THESIS_FUZZY) != Problem(objective=cfg).build().value(THESIS_FUZZY)


def test_tune_and_report_name_the_arm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import optuna

    from scara_gym.tuning.objectives import PROBLEM_ATTR

    path, storage = tmp_path / "heavy.json", f"journal:{tmp_path / 'j.log'}"
    save_arm(path, HEAVY)
    base = ["--storage", storage, "--study-name", "s"]
    assert main(["tune", "--arm", str(path), "--n-trials", "2", *QUICK_TUNE, "--no-empirical", *base]) == 0
    assert "Arm (tuned for" in capsys.readouterr().out
    from scara_gym.tuning.study import open_storage, parse_storage

    study = optuna.load_study(study_name="s", storage=open_storage(parse_storage(storage)))
    assert arm_from_dict(study.user_attrs[PROBLEM_ATTR]["arm"]) == HEAVY
    assert main(["tune", "--n-trials", "1", "--no-progress", "--no-table", *base]) == 0  # resumes on its arm
    capsys.readouterr()
    other = tmp_path / "other.json"
    save_arm(other, THESIS_ARM.with_payload(0.2))
    assert main(["tune", "--arm", str(other), "--n-trials", "1", *base]) == 2  # another arm: another problem
    err = capsys.readouterr().err
    assert "was tuned for the thesis arm with m2=1.488, payload=0.5, not the thesis arm with payload=0.2" in err, err
    assert main(["report", "--no-empirical", "--out", str(tmp_path / "rep"), *base]) == 0
    assert "payload=0.5" in (tmp_path / "rep" / "table.txt").read_text()


def test_stability_runs_on_the_arm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "heavy.json"
    save_arm(path, HEAVY)
    assert main(["stability", "--arm", str(path), "--joint", "1", "--scenarios", "2", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["arm"]["file"] == str(path) and "m2=1.488" in got["arm"]["description"]
    assert "payload 0.5 kg" in got["sound"]["plant"]


def test_replay_drives_the_arm_of_the_file(tmp_path: Path) -> None:
    from scara_gym.dynamics import PLANT_NONLINEAR, simulate_open_loop
    from scara_gym.params import DEG

    path, volts, out = tmp_path / "heavy.json", tmp_path / "v.csv", tmp_path / "q.csv"
    save_arm(path, HEAVY)
    v = np.column_stack([np.linspace(0.0, 2.0, 200), np.linspace(1.0, -1.0, 200)])
    t = np.arange(200) * 1e-3
    np.savetxt(volts, np.column_stack([t, v]), delimiter=",", header="t,v1,v2", comments="", fmt="%.17g")
    assert main(["replay", "--voltages", str(volts), "--arm", str(path), "--out", str(out)]) == 0
    got = np.loadtxt(out, delimiter=",", skiprows=1)
    x = simulate_open_loop(np.zeros(4), v, 1e-3, 1, HEAVY.packed(), PLANT_NONLINEAR)
    np.testing.assert_allclose(got[:, 1:3], x[:, :2] / DEG, rtol=1e-8, atol=1e-12)
