"""Tuning workbench: search space, objectives (FixedTrial vs the kernel), storages, seeds, signals, CLI errors."""

from __future__ import annotations

import math
import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import numpy as np
import optuna
import pytest

from scara_gym.baselines.scenarios import THESIS_SCENARIOS, scenario_set
from scara_gym.errors import ParameterError
from scara_gym.kernel import M_IAE, M_ISE, M_ITAE, M_TV, evaluate
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.stability.constraints import constraint_values as stability_constraints
from scara_gym.tuning.batch import DEFAULT_BATCH_SIZE
from scara_gym.tuning.cli import main
from scara_gym.tuning.objectives import Objective, ObjectiveConfig, Problem
from scara_gym.tuning.space import SearchSpace, load_space
from scara_gym.tuning.study import (
    check_storage,
    create_or_load_study,
    make_sampler,
    open_storage,
    parse_storage,
)
from scara_gym.tuning.workers import WorkerSpec, run_worker, setup_study

from ._helpers import ENV, SCARA, popen_scara

optuna.logging.set_verbosity(optuna.logging.ERROR)


# ---------------------------------------------------------------- search space


def test_space_default_is_log_range_around_thesis_preset() -> None:
    sp = SearchSpace()
    dims = sp.dimensions()
    assert len(dims) == 12 and sp.names[0] == "j1_L_e" and sp.names[-1] == "j2_H_PD"
    for d in dims:
        x0 = getattr(THESIS_FUZZY[d.joint - 1], d.field)
        assert d.centre == x0 and math.isclose(d.low * d.high, x0 * x0) and math.isclose(d.high / d.low, 100.0)
    assert sp.to_params(sp.centre_raw()) == THESIS_FUZZY
    laws = sp.to_params({"j2_H_I": 300.0})
    assert laws[0] == THESIS_FUZZY[0] and laws[1] == THESIS_FUZZY[1].replace(H_I=300.0)


def test_space_groups_bounds_ipd_and_json_round_trip(tmp_path: Path) -> None:
    sp = SearchSpace(params=("gains", "H_I"), ratio=3.0, joints=(2,), bounds=(("j2_K4", 10.0, 90.0),))
    assert sp.names == ("j2_K1", "j2_K2", "j2_K3", "j2_K4", "j2_H_I")
    assert {d.name: (d.low, d.high) for d in sp.dimensions()}["j2_K4"] == (10.0, 90.0)
    assert SearchSpace.from_dict(sp.to_dict()) == sp
    f = tmp_path / "space.json"
    f.write_text('{"controller": "ipd", "ratio": 5, "params": "Ki,Kd"}')
    ipd = load_space(f)
    assert ipd.names == ("j1_Ki", "j1_Kd", "j2_Ki", "j2_Kd")
    assert ipd.to_params(ipd.centre_raw()) == THESIS_IPD
    for bad in (
        {"params": ["nope"]},
        {"ratio": 1.0},
        {"bounds": {"j1_L_e": [5, 1]}},
        {"bounds": {"j9_x": [1, 2]}},
        {"joints": [3]},
        {"colour": "red"},
    ):
        with pytest.raises(ParameterError):
            SearchSpace.from_dict(bad)


def test_space_samples_inside_its_ranges() -> None:
    sp = SearchSpace(ratio=10.0)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    for _ in range(20):
        raw = sp.sample(study.ask())
        for d in sp.dimensions():
            assert d.low <= raw[d.name] <= d.high


# ---------------------------------------------------------------- objectives


def _reference_value(
    laws: tuple,
    cost_index: int,
    tv_weight: float,
    names: tuple[str, ...] = tuple(THESIS_SCENARIOS),
    weights: np.ndarray | None = None,
) -> tuple[float, float]:
    """Tracking and smoothness recomputed from kernel.evaluate, independently of tuning.objectives."""
    scs = scenario_set(names)
    both = evaluate([laws, THESIS_IPD], scs).metrics  # (2, S, 2, 7)
    w = np.ones(len(scs)) / len(scs) if weights is None else weights / weights.sum()
    track = smooth = 0.0
    for s, sc in enumerate(scs):
        js = [j for j in range(2) if sc.controlled[j]]
        track += w[s] * np.mean([both[0, s, j, cost_index] / both[1, s, j, cost_index] for j in js])
        smooth += w[s] * np.mean([both[0, s, j, M_TV] / both[1, s, j, M_TV] for j in js])
    return float(track), float(smooth)


@pytest.mark.parametrize("cost,index", [("iae", M_IAE), ("itae", M_ITAE), ("ise", M_ISE)])
def test_objective_fixed_trial_equals_kernel_recomputation(cost: str, index: int) -> None:
    sp = SearchSpace(ratio=10.0)
    raw = {n: v * (1.3 if i % 2 else 0.8) for i, (n, v) in enumerate(sp.centre_raw().items())}
    obj = Objective(sp, ObjectiveConfig(cost=cost, tv_weight=0.02, constraint="none", envelope=False))
    trial = optuna.trial.FixedTrial(raw)
    value = obj(trial)
    track, smooth = _reference_value(sp.to_params(raw), index, 0.02)
    assert value == pytest.approx(track + 0.02 * smooth, rel=1e-12)
    assert trial.user_attrs["status"] == "ok" and trial.user_attrs["scores"]["diverged"] == []
    assert trial.user_attrs["scores"]["tracking"] == pytest.approx(track, rel=1e-12)


def test_objective_reference_values_of_the_presets() -> None:
    obj = Objective(SearchSpace(), ObjectiveConfig(constraint="none", envelope=False))
    sc = obj.score([THESIS_IPD, THESIS_FUZZY])
    assert sc.tracking[0] == pytest.approx(1.0, abs=1e-12) and sc.smoothness[0] == pytest.approx(1.0, abs=1e-12)
    assert sc.values[0, 0] == pytest.approx(1.01, abs=1e-12)
    # the thesis fuzzy IAE of both joints, no load (SPEC section 4) over the CDM's: 10.89463/63.72136, 9.63819/62.62495
    both0 = list(obj.config.scenarios).index("both-0kg")
    assert sc.scenario_tracking[1, both0] == pytest.approx((10.89463 / 63.72136 + 9.63819 / 62.62495) / 2, rel=1e-5)
    assert 0.15 < sc.tracking[1] < 0.18 and 5 < sc.smoothness[1] < 12


def test_pareto_objective_weights_and_scenario_subset() -> None:
    names = ("both-0kg", "joint1-0.8kg")
    cfg = ObjectiveConfig(scenarios=names, weights=(3.0, 1.0), kind="pareto", constraint="none", envelope=False)
    sp = SearchSpace()
    obj = Objective(sp, cfg)
    raw = {**sp.centre_raw(), "j1_H_PD": 150.0, "j2_L_y": 60.0}
    trial = optuna.trial.FixedTrial(raw)
    values = obj(trial)
    ref = _reference_value(sp.to_params(raw), M_IAE, 0.0, names, np.array([3.0, 1.0]))
    assert values == pytest.approx(ref, rel=1e-12) and obj.directions == ["minimize", "minimize"]
    with pytest.raises(ParameterError, match="unknown scenario"):
        ObjectiveConfig(scenarios=("both-9kg",))
    with pytest.raises(ParameterError):
        ObjectiveConfig(weights=(1.0,))
    with pytest.raises(ParameterError):
        ObjectiveConfig(cost="mse")


def test_unstable_and_diverged_trials_get_finite_penalties() -> None:
    sp = SearchSpace(ratio=10.0)
    cfg = ObjectiveConfig(constraint="thesis", envelope=False)
    obj = Objective(sp, cfg, set_constraints=False)  # a sampler that ignores constraints: penalties
    loud = (THESIS_FUZZY[0].replace(H_PD=2000.0), THESIS_FUZZY[1])  # violates the thesis condition on joint 1
    assert stability_constraints(loud, "thesis")[0] > 0
    diverging = sp.to_params(
        {
            "j1_L_e": 26.3,
            "j1_L_De": 17.3,
            "j1_L_y": 9.06,
            "j1_L_Dy": 10.25,
            "j1_H_I": 867.6,
            "j1_H_PD": 669.1,
            "j2_L_e": 26.1,
            "j2_L_De": 143.9,
            "j2_L_y": 116.1,
            "j2_L_Dy": 685.9,
            "j2_H_I": 877.9,
            "j2_H_PD": 11.14,
        }
    )
    sc = obj.score([THESIS_FUZZY, loud, diverging])
    free = Objective(sp, ObjectiveConfig(constraint="none", envelope=False)).score([loud])
    B = obj.bounds[0]
    assert [sc.status(i) for i in range(3)] == ["ok", "unstable", "diverged"]
    assert np.isfinite(sc.values).all() and np.isfinite(sc.tracking).all()
    assert sc.values[0, 0] < B and sc.values[1, 0] == pytest.approx(B + free.values[0, 0], rel=1e-12)
    assert sc.values[2, 0] == 2 * B and sc.diverged[2].any()
    # the bound is a true bound of every bounded episode: here far above any realistic score
    assert B > 100 * sc.values[0, 0]
    # a constraint-aware sampler sees the real value of the infeasible set and a graded constraint instead
    real = Objective(sp, cfg).score([THESIS_FUZZY, loud, diverging])
    assert [real.status(i) for i in range(3)] == ["ok", "unstable", "diverged"]
    assert real.values[1, 0] == pytest.approx(free.values[0, 0], rel=1e-12) and real.values[2, 0] >= B
    g = max(stability_constraints(loud, "thesis"))
    assert real.trial_constraints(1)["stability"] == pytest.approx(math.log10(1.0 + g)) and g > 0
    assert real.trial_constraints(1)["diverged"] == 0.0 and real.trial_constraints(2)["diverged"] > 0.0
    trial = optuna.trial.FixedTrial(sp.centre_raw())
    Objective(sp, cfg)(trial)
    assert trial.user_attrs["scores"]["constraint"] == pytest.approx(
        list(stability_constraints(THESIS_FUZZY, "thesis"))
    )


def test_problem_round_trip() -> None:
    p = Problem(SearchSpace(controller="ipd", ratio=6.0), ObjectiveConfig(cost="itae", scenarios=("joint2-0kg",)))
    assert Problem.from_dict(p.to_dict()) == p


# ---------------------------------------------------------------- storages and samplers


def test_storage_urls_are_validated_before_anything_is_created(tmp_path: Path) -> None:
    assert parse_storage(None).kind == "sqlite" and parse_storage(None).path == Path("scara_tune.db")
    pg = parse_storage("postgresql://u:secret@127.0.0.1:5/db")
    assert pg.kind == "server" and "secret" not in pg.display
    j = parse_storage(f"journal:{tmp_path}/j.log")
    assert j.kind == "journal" and j.path == tmp_path / "j.log"
    for bad in ("not a url", "sqlite://", "sqlite:///:memory:", "redis://localhost/0", "postgresql://h", ""):
        with pytest.raises(ParameterError):
            parse_storage(bad)
    for bad in (f"sqlite:///{tmp_path}/missing/x.db", f"journal:{tmp_path}/missing/x.log"):
        with pytest.raises(ParameterError, match="does not exist"):
            check_storage(parse_storage(bad), create=True)
    notdb = tmp_path / "notes.db"
    notdb.write_text("hello")
    with pytest.raises(ParameterError, match="not a SQLite"):
        check_storage(parse_storage(f"sqlite:///{notdb}"), create=True)
    with pytest.raises(ParameterError, match="no such study file"):
        check_storage(parse_storage(f"sqlite:///{tmp_path}/absent.db"), create=False)
    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match="cannot connect"):
        check_storage(parse_storage("postgresql://nobody@127.0.0.1:9/none"), create=True)
    assert time.perf_counter() - t0 < 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.db"]


def test_journal_storage_runs_a_study(tmp_path: Path) -> None:
    spec = WorkerSpec(storage=f"journal:{tmp_path}/study.log", study_name="j", n_trials=6, sampler="random")
    problem_in = Problem(SearchSpace(), ObjectiveConfig(constraint="none", envelope=False))
    study, problem, created = setup_study(spec, problem_in)
    assert created
    run_worker(spec, study, problem)
    again = optuna.load_study(study_name="j", storage=open_storage(parse_storage(spec.storage)))
    assert [t.state.name for t in again.trials] == ["COMPLETE"] * 6
    assert again.trials[0].params == problem.space.centre_raw()


@pytest.mark.parametrize("sampler", ["tpe", "cmaes", "nsga2", "random"])
def test_seeded_studies_reproduce(tmp_path: Path, sampler: str) -> None:
    runs = []
    for k, seed in enumerate((7, 7, 8)):
        spec = WorkerSpec(
            storage=f"sqlite:///{tmp_path}/s{k}.db",
            study_name="s",
            sampler=sampler,
            seed=seed,
            n_trials=12,
            heartbeat_interval=None,
        )
        study, problem, _ = setup_study(spec, Problem(SearchSpace(), ObjectiveConfig()))
        run_worker(spec, study, problem)
        runs.append([(t.params, t.values, t.user_attrs["status"]) for t in study.trials])
    assert runs[0] == runs[1] and len(runs[0]) == 12
    assert len({tuple(sorted(p.items())) for p, _, _ in runs[0]}) == 12
    assert runs[0][0][0] == SearchSpace().centre_raw()  # the centre preset is the first trial
    assert [p for p, _, _ in runs[2]][1:] != [p for p, _, _ in runs[0]][1:]  # another seed, other trials


def test_tpe_ei_candidates_is_optunas_option() -> None:
    """ei_candidates=24 draws Optuna's default TPE trials; 12 draws other ones from the same seed (the option
    reaches the sampler)."""

    def proposals(**kw: int) -> list[tuple[float, float]]:
        study = optuna.create_study(sampler=make_sampler("tpe", 3, **kw))
        study.optimize(lambda t: (t.suggest_float("x", -2, 2) - 0.3) ** 2 + t.suggest_float("y", -2, 2) ** 2, 25)
        return [(t.params["x"], t.params["y"]) for t in study.trials]

    default = proposals()
    assert proposals(ei_candidates=24) == default
    assert proposals(ei_candidates=12)[:10] == default[:10]  # the random start-up trials
    assert proposals(ei_candidates=12)[10:] != default[10:]


def test_sampler_choices_and_direction_mismatch(tmp_path: Path) -> None:
    with pytest.raises(ParameterError):
        make_sampler("grid", 0)
    with pytest.raises(ParameterError, match="single-objective"):
        make_sampler("cmaes", 0, n_objectives=2)
    for bad, name in ((0, "tpe"), (True, "tpe"), (12.5, "tpe"), (12, "random")):
        with pytest.raises(ParameterError, match="ei_candidates must be an integer >= 1 and needs sampler tpe"):
            make_sampler(name, 0, ei_candidates=bad)
    storage = open_storage(parse_storage(f"sqlite:///{tmp_path}/d.db"), heartbeat_interval=None)
    create_or_load_study(storage, "x", ["minimize"])
    _, created = create_or_load_study(storage, "x", ["minimize"])
    assert not created
    with pytest.raises(ParameterError, match="objective"):
        create_or_load_study(storage, "x", ["minimize", "minimize"])


def test_interrupt_marks_the_running_trial_failed() -> None:
    study = optuna.create_study()

    def objective(trial: optuna.trial.Trial) -> float:
        x = trial.suggest_float("x", 0, 1)
        if trial.number == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return x

    from scara_gym.tuning.study import optimize

    res = optimize(study, objective, n_trials=50)
    assert res.interrupted == signal.SIGTERM
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 3 + ["FAIL"]
    assert study.trials[3].user_attrs["interrupted"] == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# ---------------------------------------------------------------- CLI


def _states(db: Path) -> list[str]:
    with sqlite3.connect(db) as con:
        return [r[0] for r in con.execute("SELECT state FROM trials ORDER BY number")]


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--sampler", "bayes"], "invalid choice"),
        (["--n-trials", "-5"], "--n-trials"),
        (["--n-trials", "0"], "--n-trials"),
        (["--storage", "sqlite:///nowhere/x.db"], "does not exist"),
        (["--storage", "postgresql://nobody@127.0.0.1:9/none"], "cannot connect"),
        (["--storage", "::bad::"], "not a valid URL"),
        (["--scenarios", "both-0kg,moon-0kg"], "unknown scenario"),
        (["--objective", "pareto", "--sampler", "cmaes"], "single-objective"),
        (["--ratio", "0.5"], "ratio"),
        (["--params", "L_e,Q"], "unknown fuzzy parameter"),
    ],
)
def test_cli_usage_errors_exit_2_with_one_line_and_no_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture, argv: list[str], needle: str
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["tune", "--n-trials", "3", *argv]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_cli_usage_error_in_a_real_process(tmp_path: Path) -> None:
    proc = subprocess.run(
        [*SCARA, "tune", "--storage", "postgresql://nobody@127.0.0.1:9/none", "--n-trials", "-1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "--n-trials" in proc.stderr
    proc = subprocess.run(
        [*SCARA, "tune", "--storage", "postgresql://nobody@127.0.0.1:9/none"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )
    assert proc.returncode == 2 and "cannot connect" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_cli_tune_resumes_by_name_and_refuses_a_changed_problem(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    db = tmp_path / "t.db"
    base = ["tune", "--storage", f"sqlite:///{db}", "--no-progress", "--no-empirical", "--n-trials"]
    assert main([*base, "6", "--scenarios", "both-0kg,both-0.8kg", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "CDM I-PD" in out and "thesis fuzzy" in out and "tuned fuzzy #" in out and "both-0.8kg" in out
    assert main([*base, "4", "--seed", "2"]) == 0  # resumes with the stored scenario set
    capsys.readouterr()
    assert _states(db) == ["COMPLETE"] * 10
    t0 = time.perf_counter()
    assert main([*base[:-1], "--timeout", "1.5", "--no-table", "--seed", "3"]) == 0
    assert time.perf_counter() - t0 < 30 and len(_states(db)) > 10
    capsys.readouterr()
    study = optuna.load_study(study_name="scara-fuzzy", storage=f"sqlite:///{db}")
    assert [k for k in study.user_attrs if k.startswith("empirical_check_trial_")] == []  # --no-empirical
    assert main([*base, "2", "--cost", "ise"]) == 2
    assert "exists with another problem" in capsys.readouterr().err
    assert main(["report", "--storage", f"sqlite:///{db}", "--study-name", "nope"]) == 2
    assert "no study named 'nope'" in capsys.readouterr().err


def test_cli_sigint_ends_the_running_trial_as_fail(tmp_path: Path) -> None:
    db = tmp_path / "i.db"
    proc = popen_scara(
        [
            "tune",
            "--storage",
            f"sqlite:///{db}",
            "--n-trials",
            "100000",
            "--no-table",
            "--no-progress",
            "--sampler",
            "random",
        ],
        tmp_path,
    )
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        time.sleep(0.3)
        if db.exists():
            try:
                if _states(db).count("COMPLETE") >= 5:
                    break
            except sqlite3.OperationalError:
                continue
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "Traceback" not in err and "interrupted" in err
    states = _states(db)
    # the batch in flight (the signal may also land between two batches) ends as FAIL; none stays RUNNING
    n_fail = states.count("FAIL")
    assert "RUNNING" not in states and n_fail <= DEFAULT_BATCH_SIZE and "FAIL" not in states[: len(states) - n_fail]
