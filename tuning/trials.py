"""A finished study read back: its recorded problem, its best trial, feasibility, and its summary.

The best trial of a single-objective study is the feasible COMPLETE trial (status 'ok': every constraint
<= 0, nothing diverged) of lowest value; of a Pareto study, the trial of the feasible front with the lowest
tracking + tv_weight * smoothness. Without a feasible trial it is the least infeasible one (smallest sum of
constraint violations), and its status says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import optuna
from optuna.trial import FrozenTrial, TrialState

from scara_gym.errors import ParameterError
from scara_gym.tuning.comparison import Entry
from scara_gym.tuning.objectives import PROBLEM_ATTR, Problem
from scara_gym.tuning.workers import ORIGIN_ATTR


def study_problem(study: optuna.Study) -> Problem:
    """The problem recorded in a study by ``scara tune``.

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.

    Returns
    -------
    Problem
        The problem.

    Raises
    ------
    ParameterError
        If the study has none.
    """
    data = study.user_attrs.get(PROBLEM_ATTR)
    if data is None:
        raise ParameterError(f"study {study.study_name!r} was not created by `scara tune` (no {PROBLEM_ATTR!r})")
    return Problem.from_dict(data)


def best_trial(study: optuna.Study, problem: Problem) -> FrozenTrial:
    """The study's best trial (see the module docstring).

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.
    problem : Problem
        Its problem (:func:`study_problem`).

    Returns
    -------
    FrozenTrial
        The best feasible trial, else the least infeasible one.

    Raises
    ------
    ParameterError
        If no trial has completed.
    """
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not done:
        raise ParameterError(f"study {study.study_name!r} has no COMPLETE trial yet")
    ok = [t for t in done if t.user_attrs.get("status") == "ok"]
    if not ok:

        def violation(t: FrozenTrial) -> float:
            return sum(max(v, 0.0) for v in t.constraints.values())

        least = min(violation(t) for t in done)
        ok = [t for t in done if violation(t) == least]
    if problem.objective.kind == "weighted":
        return min(ok, key=lambda t: (t.values[0], t.number))
    w = problem.objective.tv_weight
    front = _non_dominated(ok)
    return min(front, key=lambda t: (t.values[0] + w * t.values[1], t.number))


def _non_dominated(trials: Sequence[FrozenTrial]) -> list[FrozenTrial]:
    vals = np.array([t.values for t in trials])
    keep = []
    for i, v in enumerate(vals):
        dominated = np.any(np.all(vals <= v, axis=1) & np.any(vals < v, axis=1))
        if not dominated:
            keep.append(trials[i])
    return keep


def is_feasible(trial: FrozenTrial) -> bool:
    """Whether a COMPLETE trial satisfies every constraint and nothing diverged.

    Parameters
    ----------
    trial : FrozenTrial
        A COMPLETE trial.

    Returns
    -------
    bool
        Its status is ``"ok"``.
    """
    return trial.user_attrs.get("status") == "ok"


def has_feasible(study: optuna.Study) -> bool:
    """Whether the study holds a feasible COMPLETE trial (else :func:`best_trial` is the least infeasible).

    Parameters
    ----------
    study
        As :func:`best_trial`.

    Returns
    -------
    bool
        Some COMPLETE trial is feasible.
    """
    return any(is_feasible(t) for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def tuned_entry(study: optuna.Study, problem: Problem, label: str | None = None) -> Entry:
    """The best constants of a study as a comparison entry.

    Parameters
    ----------
    study, problem
        As :func:`best_trial`.
    label : str or None
        The entry's label (None: ``"tuned"``, or ``"least infeasible"`` without a feasible trial, with the
        controller and the trial's number).

    Returns
    -------
    Entry
        The entry.

    Raises
    ------
    ParameterError
        If no trial has completed.
    """
    t = best_trial(study, problem)
    kind = "tuned" if is_feasible(t) else "least infeasible"
    name = label or f"{kind} {problem.space.controller} #{t.number}"
    return Entry(name, problem.space.to_params(t.params), study=study.study_name, trial=t.number)


def study_summary(study: optuna.Study, problem: Problem) -> dict[str, Any]:
    """Counts by state and status, the best trial and the centre trial of a study.

    Parameters
    ----------
    study, problem
        As :func:`best_trial`.

    Returns
    -------
    dict
        The summary, JSON-friendly.

    Raises
    ------
    ParameterError
        If no trial has completed.
    """
    trials = study.get_trials(deepcopy=False)
    states: dict[str, int] = {}
    statuses: dict[str, int] = {}
    for t in trials:
        states[t.state.name] = states.get(t.state.name, 0) + 1
        if t.state == TrialState.COMPLETE:
            s = str(t.user_attrs.get("status"))
            statuses[s] = statuses.get(s, 0) + 1
    best = best_trial(study, problem)
    centre = [t.number for t in trials if t.user_attrs.get(ORIGIN_ATTR) == "centre preset"]
    return {
        "study": study.study_name,
        "n_trials": len(trials),
        "states": states,
        "statuses": statuses,
        "best": {
            "number": best.number,
            "values": list(best.values),
            "params": best.params,
            "user_attrs": best.user_attrs,
        },
        "centre_trial": centre[0] if centre else None,
    }


__all__ = [
    "best_trial",
    "has_feasible",
    "is_feasible",
    "study_problem",
    "study_summary",
    "tuned_entry",
]
