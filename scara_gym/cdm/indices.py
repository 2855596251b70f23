"""The CDM view of a polynomial: stability indices gamma_i, equivalent time constant tau, the stability limits
gamma_i*, the target polynomial of given indices, Hurwitz stability, and the I-PD loop's characteristic
polynomial (conventions in :mod:`scara_gym.cdm`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scara_gym.errors import ParameterError, check_positive

LIPATOV_FACTOR = 1.12
"""gamma_i > 1.12 gamma_i* for every i (with all a_i > 0) is sufficient for Hurwitz stability (Lipatov
and Sokolov 1978, in Manabe's form)."""


def _poly(name: str, a: Sequence[float] | np.ndarray, min_len: int = 1) -> np.ndarray:
    """A finite 1-D float coefficient array (highest power first) with leading zeros removed."""
    arr = np.atleast_1d(np.asarray(a, dtype=float))
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be a 1-D sequence of finite coefficients, got {a!r}")
    nz = np.flatnonzero(arr)
    arr = arr[nz[0] :] if nz.size else arr[-1:]
    if arr.size < min_len:
        raise ParameterError(f"{name} must have degree >= {min_len - 1} (at least {min_len} coefficients), got {a!r}")
    return arr


def _nonzero(a: np.ndarray) -> np.ndarray:
    """Ascending coefficients of ``a``, checked nonzero (the indices divide by them)."""
    asc = a[::-1]
    zero = np.flatnonzero(asc == 0.0)
    if zero.size:
        raise ParameterError(
            f"coefficient a_{int(zero[0])} of the polynomial is zero: stability indices and "
            "tau need every coefficient nonzero"
        )
    return asc


def stability_indices(a: Sequence[float] | np.ndarray) -> np.ndarray:
    """Stability indices of a polynomial: gamma_i = a_i^2/(a_{i+1} a_{i-1}).

    Parameters
    ----------
    a : sequence of float or ndarray
        The polynomial's coefficients, highest power first (degree >= 1, every coefficient nonzero).

    Returns
    -------
    ndarray
        gamma_1..gamma_{n-1}.

    Raises
    ------
    ParameterError
        If ``a`` is not a 1-D sequence of finite coefficients of degree >= 1, or a coefficient is zero.
    """
    asc = _nonzero(_poly("a", a, min_len=2))
    return asc[1:-1] ** 2 / (asc[2:] * asc[:-2])


def equivalent_time_constant(a: Sequence[float] | np.ndarray) -> float:
    """Equivalent time constant tau = a_1 / a_0 of a polynomial, eq. (B.8).

    Parameters
    ----------
    a
        As :func:`stability_indices`.

    Returns
    -------
    float
        tau [s].

    Raises
    ------
    ParameterError
        If ``a`` is not a 1-D sequence of finite coefficients of degree >= 1, or a coefficient is zero.
    """
    asc = _nonzero(_poly("a", a, min_len=2))
    return float(asc[1] / asc[0])


def stability_limits(gammas: Sequence[float] | np.ndarray) -> np.ndarray:
    """Stability limits gamma_i* = 1/gamma_{i+1} + 1/gamma_{i-1} (gamma_0 = gamma_n = infinity), (B.9).

    Parameters
    ----------
    gammas : sequence of float or ndarray
        gamma_1, gamma_2, ..., each finite and > 0.

    Returns
    -------
    ndarray
        gamma_1*, gamma_2*, ...

    Raises
    ------
    ParameterError
        If a gamma is not finite and > 0.
    """
    g = np.asarray(gammas, dtype=float).ravel()
    if not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ParameterError(f"gammas must be finite and > 0, got {list(g)}")
    inv = np.concatenate([[0.0], 1.0 / g, [0.0]])
    return inv[2:] + inv[:-2]


def target_polynomial(tau: float, gammas: Sequence[float], a0: float = 1.0) -> np.ndarray:
    """Manabe's target polynomial (B.10-B.11), highest power first: a_1 = tau a_0, a_{i+1} = a_i^2/(gamma_i a_{i-1}).

    Equivalently a_i = a_0 tau^i / (gamma_{i-1} gamma_{i-2}^2 ... gamma_1^{i-1}); the degree is len(gammas) + 1.

    Parameters
    ----------
    tau : float
        Equivalent time constant [s], > 0.
    gammas : sequence of float
        gamma_1, gamma_2, ..., each finite and > 0.
    a0 : float
        The constant coefficient (the scale).

    Returns
    -------
    ndarray
        The coefficients, highest power first.

    Raises
    ------
    ParameterError
        If ``tau`` is not > 0 or a gamma is not finite and > 0.
    """
    tau = check_positive("tau", tau)
    g = _check_gammas(gammas)
    asc = [float(a0), float(a0) * tau]
    for gi in g:
        asc.append(asc[-1] ** 2 / (gi * asc[-2]))
    return np.array(asc[::-1])


def _check_gammas(gammas: Sequence[float]) -> list[float]:
    try:
        g = [float(x) for x in gammas]
    except (TypeError, ValueError):
        raise ParameterError(f"gammas must be a sequence of numbers > 0, got {gammas!r}") from None
    for i, x in enumerate(g, start=1):
        if not math.isfinite(x) or x <= 0.0:
            raise ParameterError(f"gamma_{i} must be a finite number > 0, got {x!r}")
    return g


def is_hurwitz(a: Sequence[float] | np.ndarray) -> bool:
    """Whether every root of a polynomial lies in the open left half plane.

    Parameters
    ----------
    a : sequence of float or ndarray
        The coefficients, highest power first.

    Returns
    -------
    bool
        True for a Hurwitz polynomial (a constant is).

    Raises
    ------
    ParameterError
        If ``a`` is not a 1-D sequence of finite coefficients.
    """
    arr = _poly("a", a)
    return bool(arr.size == 1 or np.all(np.roots(arr).real < 0.0))


@dataclass(frozen=True)
class CDMIndices:
    """CDM view of one characteristic polynomial (Manabe's convention: gammas[0] = gamma_1).

    Attributes
    ----------
    coefficients : ndarray
        The polynomial, highest power first.
    gammas : ndarray
        gamma_1..gamma_{n-1}.
    gamma_limits : ndarray
        gamma_1*..gamma_{n-1}* (NaN where a gamma is not positive).
    tau : float
        Equivalent time constant [s].
    satisfied : bool
        Every gamma_i exceeds its limit gamma_i* (the CDM design rule; for degree <= 4 this is exactly Hurwitz
        stability given positive coefficients).
    lipatov_sufficient : bool
        All a_i > 0 and gamma_i > 1.12 gamma_i* for every i, which proves stability.
    lipatov_unstable : bool
        Some a_i <= 0 or gamma_i gamma_{i+1} <= 1 (a_i a_{i+1} <= a_{i-1} a_{i+2}), which proves instability.
    """

    coefficients: np.ndarray
    gammas: np.ndarray
    gamma_limits: np.ndarray
    tau: float
    satisfied: bool
    lipatov_sufficient: bool
    lipatov_unstable: bool

    @property
    def degree(self) -> int:
        """Degree n of the polynomial."""
        return self.coefficients.size - 1

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly fields.

        Returns
        -------
        dict
            Every field by name, arrays as lists.
        """
        return {
            "coefficients": self.coefficients.tolist(),
            "gammas": self.gammas.tolist(),
            "gamma_limits": self.gamma_limits.tolist(),
            "tau": self.tau,
            "satisfied": self.satisfied,
            "lipatov_sufficient": self.lipatov_sufficient,
            "lipatov_unstable": self.lipatov_unstable,
        }


def cdm_indices(a: Sequence[float] | np.ndarray) -> CDMIndices:
    """tau, gammas, limits and the stability flags of a polynomial.

    Parameters
    ----------
    a : sequence of float or ndarray
        The polynomial's coefficients, highest power first (degree >= 1).

    Returns
    -------
    CDMIndices
        Its CDM view.

    Raises
    ------
    ParameterError
        If ``a`` is not a 1-D sequence of finite coefficients of degree >= 1, or a coefficient is zero.
    """
    arr = _poly("a", a, min_len=2)
    gammas = stability_indices(arr)
    tau = equivalent_time_constant(arr)
    positive = bool(np.all(arr > 0) or np.all(arr < 0))
    if gammas.size and np.all(gammas > 0):
        limits = stability_limits(gammas)
    else:
        limits = np.full(gammas.shape, np.nan)
    satisfied = bool(positive and np.all(gammas > limits))
    sufficient = bool(positive and np.all(gammas > LIPATOV_FACTOR * limits))
    unstable = bool(not positive or np.any(gammas[:-1] * gammas[1:] <= 1.0))
    return CDMIndices(
        coefficients=arr,
        gammas=gammas,
        gamma_limits=limits,
        tau=tau,
        satisfied=satisfied,
        lipatov_sufficient=sufficient,
        lipatov_unstable=unstable,
    )


def characteristic_polynomial(Ap: Sequence[float], Bp: Sequence[float], Ki: float, Kp: float, Kd: float) -> np.ndarray:
    """P(s) = s Ap(s) + Bp(s) (Kd s^2 + Kp s + Ki) of the I-PD loop around Bp/Ap.

    Parameters
    ----------
    Ap, Bp : sequence of float
        The plant's denominator and numerator, highest power first.
    Ki, Kp, Kd : float
        The integral, proportional and derivative gains [V/(deg s), V/deg, V s/deg].

    Returns
    -------
    ndarray
        P(s), highest power first.

    Raises
    ------
    ParameterError
        If a polynomial has non-finite coefficients or a gain is not finite.
    """
    ap, bp = _poly("Ap", Ap), _poly("Bp", Bp)
    gains = [float(x) for x in (Kd, Kp, Ki)]
    if not all(math.isfinite(x) for x in gains):
        raise ParameterError(f"Ki, Kp, Kd must be finite, got {Ki!r}, {Kp!r}, {Kd!r}")
    return _poly("P", np.polyadd(np.polymul(ap, [1.0, 0.0]), np.polymul(bp, gains)))


__all__ = [
    "LIPATOV_FACTOR",
    "CDMIndices",
    "cdm_indices",
    "characteristic_polynomial",
    "equivalent_time_constant",
    "is_hurwitz",
    "stability_indices",
    "stability_limits",
    "target_polynomial",
]
