"""``scara report``: the comparison table, JSON, figures and preset file of tuning studies (single and Pareto)."""

from __future__ import annotations

import json
from pathlib import Path

import optuna
import pytest

from scara_gym.kernel import simulate
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, resolve_preset
from scara_gym.tuning.cli import main
from scara_gym.tuning.report import baseline_entries, best_trial, compare, format_table, study_problem
from scara_gym.tuning.study import open_storage, parse_storage

optuna.logging.set_verbosity(optuna.logging.ERROR)
PNG = b"\x89PNG\r\n\x1a\n"


def _load(url: str, name: str) -> optuna.Study:
    return optuna.load_study(study_name=name, storage=open_storage(parse_storage(url), heartbeat_interval=None))


@pytest.fixture(scope="module")
def studies(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A fuzzy study (two worker processes), an I-PD study and a Pareto study in one SQLite file."""
    url = f"sqlite:///{tmp_path_factory.mktemp('studies')}/r.db"
    common = ["--storage", url, "--no-progress", "--no-table", "--scenarios", "both-0kg,both-0.8kg"]
    assert main(["tune", *common, "--n-trials", "24", "--n-jobs", "2"]) == 0
    assert main(["tune", *common, "--n-trials", "12", "--controller", "ipd"]) == 0
    assert main(["tune", *common, "--n-trials", "16", "--objective", "pareto", "--constraint", "none"]) == 0
    return url


def test_n_jobs_workers_fill_the_study(studies: str) -> None:
    study = _load(studies, "scara-fuzzy")
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 24
    assert len({tuple(sorted(t.params.items())) for t in study.trials}) == 24
    assert study.trials[0].params == study_problem(study).space.centre_raw()


def test_report_files_table_json_and_preset(studies: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "rep"
    assert (
        main(
            ["report", "--storage", studies, "--study-name", "scara-fuzzy", "--versus", "scara-ipd", "--out", str(out)]
        )
        == 0
    )
    table = capsys.readouterr().out
    for label in ("CDM I-PD", "thesis fuzzy", "tuned fuzzy #", "tuned ipd (scara-ipd)", "empirical", "both-0.8kg"):
        assert label in table
    for name in ("history.png", "importances.png", "pareto.png", "responses_both-0kg.png", "responses_both-0.8kg.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    rep = json.loads((out / "report.json").read_text())
    assert (out / "table.txt").read_text().strip() == table.strip()
    rows = rep["comparison"]["rows"]
    assert len(rows) == 2 * 2 * 4  # scenarios x joints x controllers
    cdm = next(r for r in rows if r["controller"] == "CDM I-PD" and r["scenario"] == "both-0kg" and r["joint"] == 1)
    assert cdm["iae_deg_s"] == pytest.approx(63.72136, rel=1e-6)  # SPEC section 4
    ctrls = {c["label"]: c for c in rep["comparison"]["controllers"]}
    assert ctrls["CDM I-PD"]["values"] == [pytest.approx(1.01, abs=1e-12)]
    study = _load(studies, "scara-fuzzy")
    problem = study_problem(study)
    best = best_trial(study, problem)
    assert rep["summary"]["best"]["number"] == best.number and rep["summary"]["states"] == {"COMPLETE": 24}
    tuned = ctrls[f"tuned fuzzy #{best.number}"]
    assert tuned["values"] == pytest.approx(list(best.values), rel=1e-12)  # the report recomputes the trial
    assert tuned["empirical"] is not None and isinstance(tuned["empirical"]["passed"], bool)
    assert ctrls["thesis fuzzy"]["stability"]["thesis"]["feasible"] is True
    laws = resolve_preset(str(out / "best_preset.json"))
    assert laws == problem.space.to_params(best.params)
    res = simulate(laws, problem.build().scenarios[0])
    row = next(r for r in rows if r["controller"] == tuned["label"] and r["scenario"] == "both-0kg" and r["joint"] == 2)
    assert row["tv_v"] == pytest.approx(res.metrics["joint2"]["tv_v"], rel=1e-12)
    # the best is the best feasible trial; the thesis preset (trial 0) is infeasible under the default constraints
    feasible = [t for t in study.trials if all(v <= 0 for v in t.constraints.values())]
    assert best.user_attrs["status"] == "ok" and best in feasible
    assert best.values[0] == min(t.values[0] for t in feasible)
    assert study.trials[0].user_attrs["status"] == "unstable" and study.trials[0] not in feasible


def test_pareto_study_report(studies: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "par"
    assert (
        main(
            ["report", "--storage", studies, "--study-name", "scara-fuzzy-pareto", "--out", str(out), "--no-empirical"]
        )
        == 0
    )
    capsys.readouterr()
    rep = json.loads((out / "report.json").read_text())
    study = _load(studies, "scara-fuzzy-pareto")
    front = rep["files"]["pareto_front"]
    assert front and set(front) == {t.number for t in study.best_trials}
    assert rep["summary"]["best"]["number"] in front
    assert (out / "pareto.png").read_bytes()[:8] == PNG
    assert len(study.directions) == 2


def test_compare_and_table_of_the_baselines_alone() -> None:
    from scara_gym.tuning.objectives import ObjectiveConfig, Problem
    from scara_gym.tuning.space import SearchSpace

    cmp = compare(
        Problem(SearchSpace(), ObjectiveConfig(scenarios=("joint1-0kg",))), baseline_entries(), empirical=False
    )
    assert [c["label"] for c in cmp.controllers] == ["CDM I-PD", "thesis fuzzy"]
    assert [c["preset"]["kind"] for c in cmp.controllers] == ["ipd", "fuzzy"]
    text = format_table(cmp)
    assert "joint1-0kg" in text and "63.72" in text and "10.89" in text
    assert cmp.results[("thesis fuzzy", "joint1-0kg")].metrics["joint1"]["iae_deg_s"] == pytest.approx(
        simulate(THESIS_FUZZY, cmp.results[("CDM I-PD", "joint1-0kg")].scenario).metrics["joint1"]["iae_deg_s"]
    )
    assert cmp.entries[0].laws == THESIS_IPD
