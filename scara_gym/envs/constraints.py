"""The stability constraint as the envs use it: the values, and the penalty / projection / termination handling.

The values come from :func:`scara_gym.stability.constraint_values` (feasible when every value is <= 0);
this module only adapts it (mode 'none' has no values and is always feasible) and never does stability
math itself. Handling:

* ``penalty``: run the action; the reward term 'stability' is -penalty * sum(max(g, 0)).
* ``projection``: shrink the action toward the nominal set (a -> s a, i.e. along the log-scale) until it
  is feasible, by bisection on s in [0, 1]; the nominal set must be feasible. info reports s.
* ``termination``: an infeasible action ends the episode without running it, at the failure penalty.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from scara_gym.controllers import FuzzyIPDConstants
from scara_gym.errors import ParameterError, check_choice, check_nonnegative
from scara_gym.params import ArmParams
from scara_gym.stability import CONSTRAINT_MODES as STABILITY_MODES

HANDLINGS = ("penalty", "projection", "termination")
PROJECTION_TOL = 1e-3
"""Bisection stops when the bracket on the shrink factor s is narrower than this."""
_CACHE_MAX = 4096

Laws = tuple[FuzzyIPDConstants, FuzzyIPDConstants]


def _constraint_function() -> Callable[..., tuple[float, ...]]:
    try:
        from scara_gym.stability import constraint_values
    except ModuleNotFoundError as exc:
        if exc.name != "scara_gym.stability":
            raise
        raise ParameterError(
            "stability must be 'none' here: 'thesis' and 'sound' need scara_gym.stability, "
            "which this installation lacks"
        ) from None
    return constraint_values  # type: ignore[no-any-return]


class StabilityConstraint:
    """Constraint values of a pair of joint laws under ``mode``, with a bounded cache keyed by the constants.

    Parameters
    ----------
    mode : str
        One of :data:`STABILITY_MODES` (``"none"``: no constraint).
    handling : str
        One of :data:`HANDLINGS`.
    penalty : float
        Reward per unit of violation under ``"penalty"`` handling, >= 0.
    nominal : (FuzzyIPDConstants, FuzzyIPDConstants)
        The env's nominal pair (action 0): its values fix the number of constraint values, and it must be
        feasible for ``"projection"``.
    arm : ArmParams or None
        The env's arm (None: the thesis arm).

    Raises
    ------
    ParameterError
        Naming ``stability``, ``stability_handling`` or ``stability_penalty`` if it is not accepted, if the mode
        needs scara_gym.stability and it is missing, or if ``"projection"`` is asked with an infeasible nominal.
    """

    def __init__(self, mode: str, handling: str, penalty: float, nominal: Laws, arm: ArmParams | None = None) -> None:
        self.mode = check_choice("stability", mode, STABILITY_MODES)
        self._arm_kw = {} if arm is None else {"arm": arm}  # the env's arm (None: the thesis arm)
        self.handling = check_choice("stability_handling", handling, HANDLINGS)
        self.penalty = check_nonnegative("stability_penalty", penalty)
        self._fn = None if self.mode == "none" else _constraint_function()
        self._cache: dict[bytes, np.ndarray] = {}
        self.nominal_values = self._call(nominal)
        self.n_values = int(self.nominal_values.shape[0])
        if self.handling == "projection" and self.violation(self.nominal_values) > 0.0:
            raise ParameterError(
                f"stability_handling='projection' needs a nominal preset that is feasible under "
                f"stability={self.mode!r}; its constraint values are {self.nominal_values.tolist()}"
            )

    @property
    def active(self) -> bool:
        """Whether there is a constraint at all (mode is not 'none')."""
        return self._fn is not None

    def _call(self, laws: Laws) -> np.ndarray:
        if self._fn is None:
            return np.zeros(0)
        vals = np.asarray(tuple(self._fn(laws, mode=self.mode, **self._arm_kw)), dtype=np.float64)
        if vals.ndim != 1:
            raise ValueError(f"scara_gym.stability.constraint_values returned shape {vals.shape}, expected a tuple")
        return vals

    def values(self, key: bytes, make_laws: Callable[[], Laws]) -> np.ndarray:
        """The constraint values of a pair of laws, from the cache when it holds them.

        Parameters
        ----------
        key : bytes
            Identifies the laws (the cache key).
        make_laws : callable
            Returns the laws; called only on a cache miss.

        Returns
        -------
        ndarray
            The values, shape (n_values,); feasible when every value is <= 0.
        """
        if self._fn is None:
            return self.nominal_values
        hit = self._cache.get(key)
        if hit is None:
            hit = self._call(make_laws())
            if hit.shape != (self.n_values,):
                raise ValueError(
                    f"scara_gym.stability.constraint_values returned {hit.shape[0]} values, expected {self.n_values}"
                )
            if len(self._cache) >= _CACHE_MAX:
                self._cache.clear()
            self._cache[key] = hit
        return hit

    @staticmethod
    def violation(values: np.ndarray) -> float:
        """The total violation sum(max(g, 0)); a NaN value (no verdict) counts as a violation of 1.

        Parameters
        ----------
        values : ndarray
            Constraint values.

        Returns
        -------
        float
            The violation, 0 when feasible.
        """
        return float(sum(1.0 if g != g else max(g, 0.0) for g in values.tolist()))  # g != g: NaN

    def project(self, action: np.ndarray, evaluate: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, float]:
        """The feasible action s * clip(action) with the largest s in [0, 1] found by bisection.

        Parameters
        ----------
        action : ndarray
            The action.
        evaluate : callable
            ``evaluate(a)`` returns the constraint values of action a; s = 0 (the nominal set) is feasible.

        Returns
        -------
        action : ndarray
            The feasible action.
        s : float
            The shrink factor, within :data:`PROJECTION_TOL` of the largest feasible one.
        """
        a = np.clip(action, -1.0, 1.0)
        if self.violation(evaluate(a)) == 0.0:
            return a, 1.0
        lo, hi = 0.0, 1.0
        while hi - lo > PROJECTION_TOL:
            mid = 0.5 * (lo + hi)
            if self.violation(evaluate(mid * a)) == 0.0:
                lo = mid
            else:
                hi = mid
        return lo * a, lo


__all__ = ["HANDLINGS", "PROJECTION_TOL", "STABILITY_MODES", "Laws", "StabilityConstraint"]
