"""Certified tuning: the best trial of a study that the task certificate proves on a task family.

A task certificate (:mod:`scara_gym.stability.task`) costs seconds to minutes a cell, thousands of times a
trial's cost, so it is not a constraint of every trial. After the study, its feasible trials are certified in the
order of their objective (the order :func:`scara_gym.tuning.trials.best_trial` ranks by), each on the family's
cells, until one is certified, ``max_candidates`` have been tried or the time runs out; the first certified one
is the study's certified best. The result, with every candidate's verdict, is stored in the study's user
attributes (:data:`CERTIFIED_ATTR`), where ``scara report`` reads it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from scara_gym.errors import ParameterError, check_positive

if TYPE_CHECKING:  # the certificate and Optuna load with the first certification, not with `scara tune --help`
    import optuna
    from optuna.trial import FrozenTrial

    from scara_gym.stability.task.certify import TaskCell
    from scara_gym.tuning.objectives import Problem

CERTIFIED_ATTR = "certified_best"
"""The study user attribute that holds the last certified-tuning result (:meth:`CertifiedTuning.to_dict`)."""
DEFAULT_CANDIDATES = 5
"""Feasible trials certified at most (``scara tune --certify-candidates``)."""
DEFAULT_CERTIFY_TIME_S = 3600.0
"""Time for the whole certification [s] (``scara tune --certify-time``)."""
DEFAULT_CANDIDATE_TIME_S = 1200.0
"""Time for one candidate at most [s] (``scara tune --certify-candidate-time``): a hard candidate cannot take the
time of the ones after it."""


@dataclass(frozen=True)
class Candidate:
    """One feasible trial's certificate on the family.

    Attributes
    ----------
    trial : int
        The trial's number.
    value : float
        Its objective (the scalar the study ranks by).
    certified : bool
        Every cell of the family certified.
    certified_fraction : float
        The family's certified fraction (mean over its cells).
    seconds : float
        Time of its certification [s].
    reason : str
        Why not, the first uncertified cell's reason ('' when certified).
    """

    trial: int
    value: float
    certified: bool
    certified_fraction: float
    seconds: float
    reason: str


@dataclass
class CertifiedTuning:
    """The certified best of a study.

    Attributes
    ----------
    family : str
        The task family's name.
    best_value : float
        The objective of the study's best feasible trial (the uncertified best).
    candidates : list of Candidate
        The trials tried, in the order tried.
    seconds : float
        Time of the whole certification [s].
    budget : dict
        ``max_candidates``, ``time_limit_s`` and ``candidate_time_s``.
    """

    family: str
    best_value: float
    candidates: list[Candidate] = field(default_factory=list)
    seconds: float = 0.0
    budget: dict[str, Any] = field(default_factory=dict)

    @property
    def best(self) -> Candidate | None:
        """The certified candidate (the first certified in the objective's order), or None."""
        return next((c for c in self.candidates if c.certified), None)

    def describe(self) -> str:
        """One line: which trial is certified for the family, and its cost in objective, or why none is.

        Returns
        -------
        str
            The line.
        """
        b = self.best
        tried = f"{len(self.candidates)} candidate(s) in {self.seconds:.0f} s"
        if b is None:
            return f"certified best on {self.family}: none ({tried}; budget {self.budget})"
        rel = (b.value - self.best_value) / abs(self.best_value) if self.best_value else math.nan
        return (
            f"certified best on {self.family}: trial #{b.trial}, objective {b.value:.6g} "
            f"(the best feasible trial's {self.best_value:.6g}, {100 * rel:+.3g} %; {tried})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (what the study's user attribute holds).

        Returns
        -------
        dict
            The family, the best value, the certified trial (or None), the candidates, seconds and the budget.
        """
        b = self.best
        return {
            "family": self.family,
            "best_value": self.best_value,
            "certified_trial": None if b is None else b.trial,
            "certified_value": None if b is None else b.value,
            "candidates": [c.__dict__ for c in self.candidates],
            "seconds": round(self.seconds, 3),
            "budget": self.budget,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CertifiedTuning:
        """The result back from :meth:`to_dict` (a study's user attribute).

        Parameters
        ----------
        data : dict
            What :meth:`to_dict` returned.

        Returns
        -------
        CertifiedTuning
            The same result.
        """
        cands = [Candidate(**c) for c in data["candidates"]]
        return cls(data["family"], data["best_value"], cands, data["seconds"], dict(data["budget"]))


def _objective_value(problem: Problem) -> Callable[[FrozenTrial], float]:
    if problem.objective.kind == "weighted":
        return lambda t: float(t.values[0])
    w = problem.objective.tv_weight
    return lambda t: float(t.values[0] + w * t.values[1])


def ranked_feasible(study: optuna.Study, problem: Problem) -> list[FrozenTrial]:
    """The study's complete feasible trials, best objective first (ties by trial number).

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.
    problem : Problem
        Its problem.

    Returns
    -------
    list of FrozenTrial
        The trials in the order they are certified.
    """
    from optuna.trial import TrialState

    from scara_gym.tuning.trials import is_feasible

    value = _objective_value(problem)
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return sorted((t for t in done if is_feasible(t)), key=lambda t: (value(t), t.number))


def certify_study(
    study: optuna.Study,
    problem: Problem,
    family: str,
    *,
    cells: Sequence[TaskCell] | None = None,
    max_candidates: int = DEFAULT_CANDIDATES,
    time_limit_s: float = DEFAULT_CERTIFY_TIME_S,
    candidate_time_s: float = DEFAULT_CANDIDATE_TIME_S,
    on_candidate: Callable[[Candidate], None] | None = None,
) -> CertifiedTuning:
    """Certify the study's feasible trials on a task family in the order of their objective (module docstring).

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``; the result is stored in its user attributes (:data:`CERTIFIED_ATTR`).
    problem : Problem
        Its problem (its search space turns a trial's parameters into joint laws).
    family : str
        A name of :data:`scara_gym.stability.task.families.FAMILY_CELLS`.
    cells : sequence of TaskCell or None
        The family's cells (None: the family's own, at its default offset).
    max_candidates : int
        Trials certified at most, >= 1.
    time_limit_s : float
        Time for the whole certification [s], > 0.
    candidate_time_s : float
        Time for one candidate at most [s], > 0. A candidate's certification stops at its first cell or leaf that
        fails (:func:`~scara_gym.stability.task.families.certify_family`'s ``stop_on_failure``): only a yes or no
        is needed, and a law whose hardest corner fails is rejected in seconds.
    on_candidate : callable or None
        Called with each candidate's verdict as it comes (progress).

    Returns
    -------
    CertifiedTuning
        Every candidate's verdict and the certified best, if any.

    Raises
    ------
    ParameterError
        Naming ``family``, ``max_candidates``, ``time_limit_s`` or ``candidate_time_s`` when out of range, or when
        the study has no feasible trial.
    """
    from scara_gym.stability.task.families import FAMILY_CELLS, certify_family

    if family not in FAMILY_CELLS:
        raise ParameterError(f"family must be one of {', '.join(FAMILY_CELLS)}; got {family!r}")
    if int(max_candidates) != max_candidates or max_candidates < 1:
        raise ParameterError(f"max_candidates must be an integer >= 1, got {max_candidates!r}")
    check_positive("time_limit_s", time_limit_s)
    check_positive("candidate_time_s", candidate_time_s)
    trials = ranked_feasible(study, problem)
    if not trials:
        raise ParameterError(f"study {study.study_name!r} has no feasible trial to certify")
    value = _objective_value(problem)
    the_cells = list(cells) if cells is not None else FAMILY_CELLS[family]()
    budget = {"max_candidates": int(max_candidates), "time_limit_s": time_limit_s, "candidate_time_s": candidate_time_s}
    out = CertifiedTuning(family, value(trials[0]), budget=budget)
    t0 = time.perf_counter()
    for t in trials[: int(max_candidates)]:
        left = time_limit_s - (time.perf_counter() - t0)
        if left <= 0.0:
            break
        laws = problem.space.to_params(t.params)
        res = certify_family(laws, family, the_cells, time_limit_s=min(left, candidate_time_s), stop_on_failure=True)
        why = "" if res.certified else next((v.reason for v in res.verdicts if not v.certified), "")
        cand = Candidate(t.number, value(t), res.certified, res.certified_fraction, res.seconds, why)
        out.candidates.append(cand)
        if on_candidate is not None:
            on_candidate(cand)
        if cand.certified:
            break
    out.seconds = time.perf_counter() - t0
    study.set_user_attr(CERTIFIED_ATTR, out.to_dict())
    return out


__all__ = [
    "CERTIFIED_ATTR",
    "DEFAULT_CANDIDATES",
    "DEFAULT_CANDIDATE_TIME_S",
    "DEFAULT_CERTIFY_TIME_S",
    "Candidate",
    "CertifiedTuning",
    "certify_study",
    "ranked_feasible",
]
