"""What a tuning study minimises and what scoring returns: :class:`ObjectiveConfig` (the scenarios and their
weights, the cost, the smoothness weight, the constraint modes) and :class:`Scores` (the components, flags,
constraint values and objective values of scored constant sets), with their names and defaults.

The objective itself, which simulates and scores, is :class:`~scara_gym.tuning.objectives.Objective` (its
module docstring gives the formulas); these names are re-exported there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from scara_gym.baselines.scenarios import THESIS_SCENARIOS, scenario_set
from scara_gym.errors import ParameterError, check_keys, check_nonnegative
from scara_gym.kernel import M_IAE, M_ISE, M_ITAE
from scara_gym.tuning.constraints import CONSTRAINT_MODES

if TYPE_CHECKING:
    pass

COSTS = {"iae": M_IAE, "itae": M_ITAE, "ise": M_ISE}
"""Tracking costs by name -> kernel metric index."""
OBJECTIVE_KINDS = ("weighted", "pareto")
"""'weighted': one value, tracking + tv_weight * smoothness; 'pareto': (tracking, smoothness)."""
DEFAULT_TV_WEIGHT = 0.01
"""Default weight of the smoothness term: small, so that tracking leads and smoothness breaks near ties."""
DEFAULT_CONSTRAINT = "sound"
"""Default stability constraint: the certificate ('thesis' is the published test, not a proof)."""
DEFAULT_ENVELOPE = True
"""Whether the operating envelope is a constraint by default."""
CONSTRAINT_NAMES = ("stability", "envelope", "diverged")
"""Names of the constraints a trial records (Optuna ``trial.set_constraint``), in this order."""
STATUS_OK, STATUS_UNSTABLE, STATUS_DIVERGED = "ok", "unstable", "diverged"


@dataclass(frozen=True)
class ObjectiveConfig:
    """What a study minimises: scenarios (names of THESIS_SCENARIOS) and weights, cost, smoothness, and
    subject to what: the stability ``constraint`` mode and the operating ``envelope`` (module docstring).

    Attributes
    ----------
    scenarios : tuple of str
        Names of :data:`~scara_gym.baselines.scenarios.THESIS_SCENARIOS`, at least one, none repeated.
    weights : tuple of float
        Empty: uniform; otherwise one non-negative weight per scenario (normalised to sum 1), not all zero.
    cost : str
        The tracking cost, one of :data:`COSTS` (normalised by the CDM I-PD's).
    tv_weight : float
        Weight of the smoothness (TV over the CDM I-PD's) in a weighted objective, >= 0.
    kind : str
        One of :data:`OBJECTIVE_KINDS`: ``"weighted"`` (one value) or ``"pareto"`` (tracking and smoothness).
    constraint : str
        The stability constraint mode, one of :data:`CONSTRAINT_MODES`.
    envelope : bool
        Add the operating-envelope constraint.

    Raises
    ------
    ParameterError
        Naming the field whose value is not accepted.
    """

    scenarios: tuple[str, ...] = tuple(THESIS_SCENARIOS)
    weights: tuple[float, ...] = ()
    cost: str = "iae"
    tv_weight: float = DEFAULT_TV_WEIGHT
    kind: str = "weighted"
    constraint: str = DEFAULT_CONSTRAINT
    envelope: bool = DEFAULT_ENVELOPE

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        scenario_set(self.scenarios)  # raises ParameterError for unknown names
        if not self.scenarios:
            raise ParameterError("scenarios must name at least one scenario")
        if len(set(self.scenarios)) != len(self.scenarios):
            raise ParameterError(f"scenarios must not repeat a name, got {list(self.scenarios)}")
        if self.weights:
            self._check_weights()
        if self.cost not in COSTS:
            raise ParameterError(f"cost must be one of {', '.join(COSTS)}; got {self.cost!r}")
        check_nonnegative("tv_weight", self.tv_weight)
        if self.kind not in OBJECTIVE_KINDS:
            raise ParameterError(f"objective must be one of {', '.join(OBJECTIVE_KINDS)}; got {self.kind!r}")
        if self.constraint not in CONSTRAINT_MODES:
            raise ParameterError(f"constraint must be one of {', '.join(CONSTRAINT_MODES)}; got {self.constraint!r}")
        if not isinstance(self.envelope, bool):
            raise ParameterError(f"envelope must be true or false, got {self.envelope!r}")

    def _check_weights(self) -> None:
        """One non-negative weight per scenario, not all zero (ParameterError otherwise)."""
        if len(self.weights) != len(self.scenarios):
            raise ParameterError(
                f"weights must give one value per scenario ({len(self.scenarios)}), got {len(self.weights)}"
            )
        for w in self.weights:
            check_nonnegative("scenario weight", w)
        if sum(self.weights) <= 0.0:
            raise ParameterError("scenario weights must not all be zero")

    @property
    def n_objectives(self) -> int:
        """1 for 'weighted', 2 for 'pareto'."""
        return 1 if self.kind == "weighted" else 2

    @property
    def directions(self) -> list[str]:
        """Optuna study directions (all minimised)."""
        return ["minimize"] * self.n_objectives

    def normalised_weights(self) -> np.ndarray:
        """The scenario weights summing to 1.

        Returns
        -------
        ndarray
            Shape (S,).
        """
        w = np.array(self.weights) if self.weights else np.ones(len(self.scenarios))
        return w / w.sum()

    def to_dict(self) -> dict[str, Any]:
        """JSON form (stored in the study).

        Returns
        -------
        dict
            Every field.
        """
        return {
            "scenarios": list(self.scenarios),
            "weights": list(self.weights),
            "cost": self.cost,
            "tv_weight": self.tv_weight,
            "kind": self.kind,
            "constraint": self.constraint,
            "envelope": self.envelope,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ObjectiveConfig:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : Mapping
            The keys of :meth:`to_dict` (all optional).

        Returns
        -------
        ObjectiveConfig
            The config.

        Raises
        ------
        ParameterError
            Naming unknown keys or a value that is not accepted.
        """
        known = {"scenarios", "weights", "cost", "tv_weight", "kind", "constraint", "envelope"}
        data = check_keys("objective config", data, known)
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def graded(g: float) -> float:
    """A violation on the envelope's decade scale: log10(1 + g) for g > 0, g itself when feasible (g <= 0).

    Monotone and sign-preserving, so feasibility is unchanged; it keeps one huge violation (the certificate's
    cap of 1e6 for an unstable nominal loop) from drowning the other constraints in TPE's sum of violations.

    Parameters
    ----------
    g : float
        A constraint value (feasible when <= 0; dimensionless).

    Returns
    -------
    float
        The graded value, of the sign of ``g``.
    """
    return math.log10(1.0 + g) if g > 0.0 else g


@dataclass(frozen=True)
class Scores:
    """Scores of M constant sets: components (M,), per scenario (M, S), flags and the objective values (M, K).

    Attributes
    ----------
    tracking, smoothness : ndarray
        (M,): the weighted cost and TV, each over the CDM I-PD's.
    scenario_tracking, scenario_smoothness : ndarray
        (M, S): the same per scenario.
    diverged : ndarray
        (M, S) bool: the divergence guard fired.
    constraints : ndarray
        (M, C): the stability mode's values (C = 0 for ``"none"``).
    envelope : ndarray
        (M,): the envelope constraint (NaN when it is off).
    feasible : ndarray
        (M,) bool: every stability and envelope value <= 0 and no scenario diverged.
    values : ndarray
        (M, K): the objective values a study records.
    scenario_names : tuple of str
        The S scenarios' names.
    """

    tracking: np.ndarray
    smoothness: np.ndarray
    scenario_tracking: np.ndarray
    scenario_smoothness: np.ndarray
    diverged: np.ndarray
    constraints: np.ndarray
    envelope: np.ndarray
    feasible: np.ndarray
    values: np.ndarray
    scenario_names: tuple[str, ...]

    def status(self, i: int) -> str:
        """The status of one constant set.

        Parameters
        ----------
        i : int
            The constant set.

        Returns
        -------
        str
            ``"diverged"``, ``"unstable"`` or ``"ok"``.
        """
        if self.diverged[i].any():
            return STATUS_DIVERGED
        return STATUS_OK if self.feasible[i] else STATUS_UNSTABLE

    def attrs(self, i: int) -> dict[str, Any]:
        """JSON-friendly summary of one constant set (stored as the trial's ``scores`` user attribute).

        Parameters
        ----------
        i
            As :meth:`status`.

        Returns
        -------
        dict
            Tracking, smoothness, the diverged scenarios, the constraint and envelope values.
        """
        return {
            "tracking": float(self.tracking[i]),
            "smoothness": float(self.smoothness[i]),
            "diverged": [n for n, d in zip(self.scenario_names, self.diverged[i], strict=True) if d],
            "constraint": [float(c) for c in self.constraints[i]],
            "envelope": None if np.isnan(self.envelope[i]) else float(self.envelope[i]),
        }

    def trial_constraints(self, i: int) -> dict[str, float]:
        """The named Optuna constraint values of one constant set.

        Parameters
        ----------
        i
            As :meth:`attrs`.

        Returns
        -------
        dict of str to float
            By :data:`CONSTRAINT_NAMES`; feasible when all <= 0.
        """
        out = {"diverged": float(self.diverged[i].mean())}
        if self.constraints.shape[1]:
            out["stability"] = graded(float(self.constraints[i].max()))
        if not np.isnan(self.envelope[i]):
            out["envelope"] = float(self.envelope[i])
        return {k: out[k] for k in CONSTRAINT_NAMES if k in out}


__all__ = [
    "CONSTRAINT_NAMES",
    "COSTS",
    "DEFAULT_CONSTRAINT",
    "DEFAULT_ENVELOPE",
    "DEFAULT_TV_WEIGHT",
    "OBJECTIVE_KINDS",
    "ObjectiveConfig",
    "Scores",
    "graded",
]
