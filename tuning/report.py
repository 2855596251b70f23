"""The study report: CDM I-PD vs thesis fuzzy vs best tuned, as a table, JSON, figures and a preset file.

For every scenario of the study's problem and every controlled joint: IAE [deg s], max |e| [deg], final e
[deg], max |v| [V] and TV [V] of each controller; per controller its objective value (and components) under
the study's objective, the stability verdicts (thesis condition, sound certificate) and, for tuned
constants, the empirical re-check (randomised disturbed simulations; flagged when it fails).

The best trial of a single-objective study is the feasible COMPLETE trial (status 'ok': every constraint
<= 0, nothing diverged) of lowest value; of a Pareto study, the trial of the feasible front with the lowest
tracking + tv_weight * smoothness. Without a feasible trial it is the least infeasible one (smallest sum of
constraint violations), and its status says so.

:func:`write_report` writes ``report.json``, ``table.txt``, ``best_preset.json`` (a preset file for
``scara simulate --preset``, the envs and ``scara rl``), ``certified_preset.json`` (the certified best of
``scara tune --certify``, when the study has one: :mod:`scara_gym.tuning.certified`), ``responses_<scenario>.png``
(response, error and
control signal of the three controllers), ``history.png``, ``importances.png`` and ``pareto.png``.

Its pieces, re-exported here: the comparison and its table (:mod:`~scara_gym.tuning.comparison`), the study read
back and its best trial (:mod:`~scara_gym.tuning.trials`), the figures (:mod:`~scara_gym.tuning.report_figures`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import optuna

from scara_gym.errors import ParameterError
from scara_gym.presets import preset_to_dict
from scara_gym.tuning.certified import CERTIFIED_ATTR
from scara_gym.tuning.comparison import TABLE_METRICS as TABLE_METRICS
from scara_gym.tuning.comparison import (
    VERDICT_MODES as VERDICT_MODES,
)
from scara_gym.tuning.comparison import (
    Comparison,
    Entry,
    baseline_entries,
    compare,
    format_table,
)
from scara_gym.tuning.comparison import arm_lines as arm_lines
from scara_gym.tuning.io import mark_run_dir, write_json_atomic, write_text_atomic
from scara_gym.tuning.objectives import Problem
from scara_gym.tuning.report_figures import (
    write_figures,
)
from scara_gym.tuning.trials import best_trial as best_trial
from scara_gym.tuning.trials import (
    has_feasible,
    study_problem,
    study_summary,
    tuned_entry,
)
from scara_gym.tuning.trials import is_feasible as is_feasible


def write_report(
    study: optuna.Study,
    out: str | Path,
    *,
    versus: Sequence[optuna.Study] = (),
    empirical: bool = True,
    storage_display: str = "",
) -> dict[str, Any]:
    """Write the report of a study (and tuned entries of other studies) into a folder.

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.
    out : str or Path
        The report folder.
    versus : sequence of optuna.Study
        Studies whose tuned constants are compared too.
    empirical : bool
        Re-check tuned entries with the randomised disturbed simulations.
    storage_display : str
        The storage as the report names it.

    Returns
    -------
    dict
        ``table`` (the text of table.txt), ``report`` (the content of report.json), ``comparison`` and
        ``feasible`` (whether the study holds a feasible trial, and best_preset.json was written).

    Raises
    ------
    ParameterError
        If a study was not created by ``scara tune`` or has no completed trial.
    """
    problem = study_problem(study)
    entries = [*baseline_entries(), tuned_entry(study, problem)]
    for other in versus:
        op = study_problem(other)
        entries.append(tuned_entry(other, op, label=f"tuned {op.space.controller} ({other.study_name})"))
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise ParameterError(f"controller labels must differ, got {labels}")
    feasible = has_feasible(study)
    out = mark_run_dir(out, "report")
    cmp = compare(problem, entries, empirical=empirical)
    table = format_table(cmp)
    write_text_atomic(out / "table.txt", table + "\n")
    files = write_figures(study, cmp, out)
    tuned = entries[2]
    if not feasible:  # no preset claims to be the tuned best; a stale one of an earlier report goes
        (out / "best_preset.json").unlink(missing_ok=True)
    else:
        _write_best_preset(out, study, tuned, cmp, problem, storage_display)
    files["preset"] = "best_preset.json" if feasible else None
    files["table"] = "table.txt"
    certified = study.user_attrs.get(CERTIFIED_ATTR)
    files["certified_preset"] = _write_certified_preset(out, study, problem, certified, storage_display)
    report = {
        "storage": storage_display,
        "feasible": feasible,
        "certified": certified,
        "summary": study_summary(study, problem),
        "comparison": cmp.to_dict(),
        "files": files,
    }
    write_json_atomic(out / "report.json", report, default=_json_default)
    return {"table": table, "report": report, "comparison": cmp, "feasible": feasible}


def _write_best_preset(
    out: Path, study: optuna.Study, tuned: Entry, cmp: Comparison, problem: Problem, storage_display: str
) -> None:
    write_json_atomic(
        out / "best_preset.json",
        preset_to_dict(
            tuned.laws,
            meta={
                "study": study.study_name,
                "trial": tuned.trial,
                "storage": storage_display,
                "values": cmp.controllers[2]["values"],
                "problem": problem.to_dict(),
            },
        ),
    )


def _write_certified_preset(
    out: Path, study: optuna.Study, problem: Problem, certified: dict[str, Any] | None, storage_display: str
) -> str | None:
    """``certified_preset.json``: the certified best of ``scara tune --certify`` (None, and a stale file removed,
    when the study has none)."""
    trial = None if certified is None else certified.get("certified_trial")
    if trial is None:
        (out / "certified_preset.json").unlink(missing_ok=True)
        return None
    t = next(x for x in study.get_trials(deepcopy=False) if x.number == trial)
    meta = {"study": study.study_name, "trial": trial, "storage": storage_display, "certified_for": certified}
    write_json_atomic(out / "certified_preset.json", preset_to_dict(problem.space.to_params(t.params), meta=meta))
    return "certified_preset.json"


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Mapping):
        return dict(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


__all__ = [
    "write_report",
]
