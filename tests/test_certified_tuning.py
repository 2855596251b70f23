"""Certified tuning: a real SQLite study's feasible trials certified in the order of their objective, each verdict
the task certificate's own on the trial's laws, the result stored in the study and named by the report; bad
budgets refused by name."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import optuna
import pytest

from scara_gym.errors import ParameterError
from scara_gym.presets import resolve_preset
from scara_gym.stability.task import TaskCell, certify_task
from scara_gym.tuning.certified import CERTIFIED_ATTR, CertifiedTuning, certify_study, ranked_feasible
from scara_gym.tuning.cli import main
from scara_gym.tuning.trials import study_problem

CELL = TaskCell(payload=(0.8, 0.8), offset_deg=((-0.05, 0.05), (-0.05, 0.05)), name="both joints, 0.8 kg")
"""A small cell of the thesis move (both joints), so that a candidate costs seconds."""


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[optuna.Study, str]:
    url = f"sqlite:///{tmp_path_factory.mktemp('certified') / 'study.db'}"
    argv = ["tune", "--n-trials", "8", "--seed", "0", "--storage", url, "--study-name", "c", "--no-progress"]
    assert main([*argv, "--no-table"]) == 0
    return optuna.load_study(study_name="c", storage=url), url


def test_candidates_come_in_objective_order_with_the_certificates_own_verdicts(study) -> None:  # type: ignore[no-untyped-def]
    st, _ = study
    problem = study_problem(st)
    ranked = ranked_feasible(st, problem)
    assert ranked and all(a.values[0] <= b.values[0] for a, b in itertools.pairwise(ranked))
    res = certify_study(st, problem, "thesis-moves", cells=[CELL], max_candidates=2, time_limit_s=900)
    assert [c.trial for c in res.candidates] == [t.number for t in ranked[: len(res.candidates)]]
    assert res.best_value == ranked[0].values[0]
    for c in res.candidates:  # the verdict is the task certificate's on the trial's laws
        laws = problem.space.to_params(next(t for t in ranked if t.number == c.trial).params)
        assert certify_task(laws, CELL).certified == c.certified
    # the first certified candidate ends the search, and it is the best one certified
    certified = [c for c in res.candidates if c.certified]
    assert certified == ([res.candidates[-1]] if certified else [])
    stored = optuna.load_study(study_name="c", storage=study[1]).user_attrs[CERTIFIED_ATTR]
    assert stored == json.loads(json.dumps(res.to_dict()))
    assert CertifiedTuning.from_dict(stored).describe() == res.describe()


def test_the_report_names_the_certified_best_and_writes_its_preset(study, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from scara_gym.tuning.report import write_report

    st, _ = study
    problem = study_problem(st)
    res = certify_study(st, problem, "thesis-moves", cells=[CELL], max_candidates=2, time_limit_s=900)
    rep = write_report(st, tmp_path / "r", empirical=False)
    assert rep["report"]["certified"]["family"] == "thesis-moves"
    preset = tmp_path / "r" / "certified_preset.json"
    if res.best is None:
        assert not preset.exists() and rep["report"]["files"]["certified_preset"] is None
    else:
        trial = next(t for t in st.trials if t.number == res.best.trial)
        assert resolve_preset(str(preset)) == problem.space.to_params(trial.params)
        assert json.loads(preset.read_text())["meta"]["trial"] == res.best.trial


def test_bad_families_and_budgets_are_refused_by_name(study, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    st, url = study
    problem = study_problem(st)
    with pytest.raises(ParameterError, match="family"):
        certify_study(st, problem, "no-such-family")
    with pytest.raises(ParameterError, match="max_candidates"):
        certify_study(st, problem, "thesis-moves", max_candidates=0)
    with pytest.raises(ParameterError, match="time_limit_s"):
        certify_study(st, problem, "thesis-moves", time_limit_s=0.0)
    with pytest.raises(ParameterError, match="candidate_time_s"):
        certify_study(st, problem, "thesis-moves", candidate_time_s=-1.0)
    for bad in (
        ["--certify", "nope"],
        ["--certify", "thesis-moves", "--certify-candidates", "0"],
        ["--certify", "thesis-moves", "--certify-time", "-1"],
        ["--certify", "thesis-moves", "--certify-candidate-time", "0"],
    ):
        argv = ["tune", "--n-trials", "1", "--storage", url, "--study-name", "c", *bad]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "Traceback" not in err[0] and "--certify" in err[0]
