"""Constrained tuning on real SQLite studies: the constraints reach the sampler graded, the enqueued feasible
start is feasible, the best trial is the best feasible one, and a resumed study never re-samples its trials."""

from __future__ import annotations

import importlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.samplers._tpe.sampler import _get_infeasible_trial_score

from scara_gym.envs import constraints as env_constraints
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.stability import CONSTRAINT_MODES as STABILITY_MODES
from scara_gym.stability import constraint_values as stability_constraint_values
from scara_gym.stability.checks.empirical import empirical_check as stability_empirical_check
from scara_gym.tuning import constraints as tuning_constraints
from scara_gym.tuning.cli import main
from scara_gym.tuning.constraints import EnvelopeCheck, envelope_scenarios
from scara_gym.tuning.objectives import CONSTRAINT_NAMES, ObjectiveConfig, Problem
from scara_gym.tuning.report import best_trial
from scara_gym.tuning.space import SearchSpace, default_params
from scara_gym.tuning.study import open_storage, parse_storage
from scara_gym.tuning.workers import ORIGIN_ATTR, WorkerSpec, run_worker, sampler_seed, setup_study
from tests._helpers import QUICK_TUNE

optuna.logging.set_verbosity(optuna.logging.WARNING)

SCEN = ("both-0kg", "both-0.8kg")
"""Two thesis tasks keep the studies fast."""


def _default_problem() -> Problem:
    """The CLI's default problem (sound + envelope, fuzzy constants and gains) on two thesis tasks."""
    cfg = ObjectiveConfig(scenarios=SCEN)
    return Problem(SearchSpace(params=default_params("fuzzy", cfg.constraint)), cfg)


@pytest.fixture(scope="module")
def constrained(tmp_path_factory: pytest.TempPathFactory) -> tuple[optuna.Study, Problem]:
    """A 30-trial TPE study of the default problem in a real SQLite file."""
    url = f"sqlite:///{tmp_path_factory.mktemp('constrained')}/c.db"
    spec = WorkerSpec(storage=url, study_name="c", sampler="tpe", seed=3, n_trials=30, heartbeat_interval=None)
    study, problem, created = setup_study(spec, _default_problem())
    assert created
    run_worker(spec, study, problem)
    return optuna.load_study(study_name="c", storage=open_storage(parse_storage(url), heartbeat_interval=None)), problem


def test_the_stability_face_is_lazy_and_complete() -> None:
    """Every public name resolves from the submodule the face names (and is in that submodule's __all__), but
    the mode list, which the face holds itself: it loads no submodule (nor python-control), so the envs can check
    ``stability=`` cheaply."""
    import scara_gym.stability as st

    for name, mod in st._EXPORTS.items():
        sub = importlib.import_module(f"scara_gym.stability.{mod}")
        assert name in sub.__all__ and getattr(st, name) is getattr(sub, name)
    assert sorted(st.__all__) == sorted(["CONSTRAINT_MODES", "ConstraintMode", *st._EXPORTS])
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = st.nope
    code = (
        "import sys, scara_gym.envs.constraints; "
        "print('control' in sys.modules, any(m.startswith('scara_gym.stability.') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False False"


def test_the_mode_list_is_the_stability_modules() -> None:
    assert tuning_constraints.CONSTRAINT_MODES is STABILITY_MODES
    assert env_constraints.STABILITY_MODES is STABILITY_MODES  # the envs hold no copy of their own
    assert tuple(tuning_constraints.CONSTRAINT_LABELS) == STABILITY_MODES  # every mode named in the tables
    assert "published test" in tuning_constraints.CONSTRAINT_LABELS["thesis"]
    assert not hasattr(tuning_constraints, "importlib") and not hasattr(tuning_constraints, "_stability")
    assert tuning_constraints.constraint_values(THESIS_IPD, "sound") == stability_constraint_values(
        THESIS_IPD, mode="sound"
    )
    assert tuning_constraints.constraint_values(THESIS_IPD, "none") == ()


def test_envelope_agrees_with_the_empirical_check_per_task() -> None:
    scs = envelope_scenarios()
    assert sum("hold at 0 deg" in s.name for s in scs) == 3 and scs[0].name == "thesis task, no load"
    env = EnvelopeCheck(scs)
    laws = [THESIS_FUZZY, THESIS_IPD, (THESIS_FUZZY[0].replace(H_PD=400.0), THESIS_FUZZY[1].replace(H_PD=400.0))]
    g = env.task_values(laws)
    ref = stability_empirical_check(laws, scenarios=scs)
    assert np.array_equal(g <= 0.0, ref.settled_episode)  # the same verdict on every (set, task)
    v = env.values(laws)
    assert np.isfinite(v).all() and v[0] > 0 and v[1] <= 0  # the thesis preset fails (holds near 0), CDM passes
    assert v[0] == pytest.approx(np.maximum(g[0], 0).mean())  # graded: mean violation over the tasks
    assert v[1] == pytest.approx(g[1].max())  # feasible: the margin of the worst task


def test_envelope_of_a_batch_is_each_sets_envelope() -> None:
    """The envelope runs a batch of sets in one kernel call per cut: bitwise the values of one set at a time."""
    env = EnvelopeCheck()
    laws = [THESIS_FUZZY, THESIS_IPD, (THESIS_FUZZY[0].replace(H_PD=400.0), THESIS_FUZZY[1].replace(H_PD=400.0))]
    together = env.task_values(laws)
    assert together.shape == (3, len(env.scenarios))
    assert np.array_equal(together, np.concatenate([env.task_values([p]) for p in laws]))


def test_constraints_reach_the_sampler_graded_with_real_values(constrained: tuple[optuna.Study, Problem]) -> None:
    study, problem = constrained
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(trials) == 30
    obj = problem.build()
    sc = obj.score_raw([t.params for t in trials])
    n_infeasible = 0
    for i, t in enumerate(trials):
        assert set(t.constraints) == set(CONSTRAINT_NAMES)
        assert t.constraints == pytest.approx(sc.trial_constraints(i), rel=1e-9, abs=1e-12)
        feasible = all(v <= 0.0 for v in t.constraints.values())
        assert feasible == bool(sc.feasible[i]) == (t.user_attrs["status"] == "ok")
        # what TPE ranks infeasible trials by: their total violation (> 0), graded
        assert (_get_infeasible_trial_score(t) > 0) == (not feasible)
        n_infeasible += not feasible
        if not sc.diverged[i].any():  # the real objective, feasible or not (no penalty)
            raw = sc.tracking[i] + problem.objective.tv_weight * sc.smoothness[i]
            assert t.values[0] == pytest.approx(raw, rel=1e-12)
    infeasible = [t for t in trials if t.user_attrs["status"] != "ok"]
    assert n_infeasible >= 5
    # graded, not a flat penalty: (nearly) every infeasible trial has its own value and violation
    assert len({round(t.values[0], 9) for t in infeasible}) >= len(infeasible) - 1
    assert len({round(_get_infeasible_trial_score(t), 9) for t in infeasible}) >= len(infeasible) - 1
    # below the bound B unless diverged (a diverged episode's value is B itself)
    assert all(t.values[0] < obj.bounds[0] for t in infeasible if not t.user_attrs["scores"]["diverged"])
    assert all(t.values[0] == pytest.approx(obj.bounds[0]) for t in infeasible if t.user_attrs["scores"]["diverged"])


def test_the_enqueued_feasible_start_is_feasible(constrained: tuple[optuna.Study, Problem]) -> None:
    study, problem = constrained
    starts = [t for t in study.trials if t.user_attrs.get(ORIGIN_ATTR) == "feasible start"]
    assert study.trials[0].user_attrs[ORIGIN_ATTR] == "centre preset"
    assert starts and [t.number for t in starts] == list(range(1, 1 + len(starts)))  # right after the centre
    for t in starts:
        assert t.state == optuna.trial.TrialState.COMPLETE and all(v <= 0 for v in t.constraints.values())
        laws = problem.space.to_params(t.params)
        # independently: the certificate and the envelope accept it, and the empirical re-check passes
        assert all(v <= 0 for v in stability_constraint_values(laws, mode="sound"))
        assert EnvelopeCheck().values([laws])[0] <= 0
        assert tuning_constraints.empirical_check(laws)["passed"]
        # a fuzzy I-PD whose linearisation at the origin is the CDM I-PD's (times a common gain)
        for law, cdm in zip(laws, THESIS_IPD, strict=True):
            k1, _, k3, k4 = law.linear_equivalent()
            c1, _, c3, c4 = cdm.digital
            assert k1 / c1 == pytest.approx(k3 / c3, rel=1e-9) == pytest.approx(k4 / c4, rel=1e-9)


def test_the_best_trial_is_the_best_feasible_one(constrained: tuple[optuna.Study, Problem]) -> None:
    study, problem = constrained
    done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    feasible = [t for t in done if all(v <= 0 for v in t.constraints.values())]
    best = best_trial(study, problem)
    assert best.number in {t.number for t in feasible}
    assert best.values[0] == min(t.values[0] for t in feasible)
    assert best.number == study.best_trial.number  # Optuna's constrained best agrees
    # infeasible trials (the thesis preset among them) score better here, and are never the best
    assert min(t.values[0] for t in done) < best.values[0]
    assert study.trials[0].user_attrs["status"] == "unstable" and study.trials[0].number != best.number


def test_sampler_seed_of_a_resumed_study() -> None:
    assert sampler_seed(7, 0, 0) == 7 and sampler_seed(7, 2, 0) == 9 and sampler_seed(None, 0, 5) is None
    seeds = {sampler_seed(7, r, n) for r in range(3) for n in (1, 12, 24)}
    assert len(seeds) == 9 and all(0 <= s < 2**32 for s in seeds if s is not None)


@pytest.mark.parametrize("sampler", ["tpe", "random"])
def test_a_resumed_study_never_resamples_its_trials(
    tmp_path: Path, sampler: str, capsys: pytest.CaptureFixture
) -> None:
    url = f"sqlite:///{tmp_path}/resume.db"
    args = [
        "tune",
        "--storage",
        url,
        "--study-name",
        "r",
        "--sampler",
        sampler,
        "--seed",
        "0",
        "--n-trials",
        "14",
        *QUICK_TUNE,
        "--no-table",
    ]
    assert main(args) == 0
    assert main(args) == 0  # the same command again: resumes the study
    capsys.readouterr()
    study = optuna.load_study(study_name="r", storage=open_storage(parse_storage(url), heartbeat_interval=None))
    trials = study.trials
    assert len(trials) == 28 and all(t.state.name == "COMPLETE" for t in trials)
    first = {tuple(sorted(t.params.items())) for t in trials[:14]}
    second = {tuple(sorted(t.params.items())) for t in trials[14:]}
    assert len(first) == 14 and len(second) == 14 and not first & second
    # not even one coordinate repeats: the resumed sampler draws from another stream
    for name in trials[0].params:
        a = {t.params[name] for t in trials[1:14]}
        assert not any(math.isclose(t.params[name], x, rel_tol=1e-15) for t in trials[14:] for x in a)
