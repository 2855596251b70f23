"""Membership functions: frozen, validated, vectorised.

Each class is a frozen dataclass whose ``__call__`` maps a scalar or array of crisp values to membership
degrees in [0, 1] (same shape, float64). ``extent()`` gives the interval a plot should show. The ramps are
the thesis' input sets (section 4.3): ``Ramp.thesis_positive(L)`` is ``clip((L + x)/(2L), 0, 1)`` and
``Ramp.thesis_negative(L)`` is exactly its complement ``1 - clip(...)``. ``Singleton`` is the consequent
of the thesis' rules; the engine treats it as a point mass, not as a function sampled on a grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scara_gym.errors import ParameterError, check_finite, check_positive


@runtime_checkable
class MembershipFunction(Protocol):
    """Anything that maps crisp values to membership degrees in [0, 1] and knows its plotting extent."""

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]: ...

    def extent(self) -> tuple[float, float]:
        """The interval a plot should show.

        Returns
        -------
        (float, float)
            Its finite ends (the unit of x).
        """
        ...


def _field(cls: str, name: str, value: float) -> float:
    return check_finite(f"{cls}.{name}", value)


def _ordered(cls: str, names: tuple[str, ...], values: tuple[float, ...]) -> None:
    for k in range(1, len(values)):
        if values[k - 1] > values[k]:
            raise ParameterError(
                f"{cls}.{names[k]} must be >= {cls}.{names[k - 1]} ({values[k - 1]!r}), got {values[k]!r}"
            )


def _as_array(x: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(x, dtype=np.float64)


@dataclass(frozen=True)
class Ramp:
    """Shoulder set: rising ``clip((x - left)/(right - left), 0, 1)`` or, if not rising, 1 minus that.

    The falling ramp is computed as the exact complement of the rising one so that mu_n + mu_p == 1 holds in
    floating point, as in the thesis.

    Attributes
    ----------
    left, right : float
        The break points, left < right (the unit of x).
    rising : bool
        Rising (0 left of ``left``, 1 right of ``right``) or falling.

    Raises
    ------
    ParameterError
        If a break point is not finite, ``right`` is not > ``left``, or ``rising`` is not a bool.
    """

    left: float
    right: float
    rising: bool

    def __post_init__(self) -> None:
        left = _field("Ramp", "left", self.left)
        right = _field("Ramp", "right", self.right)
        if not right > left:
            raise ParameterError(f"Ramp.right must be > Ramp.left ({left!r}), got {right!r}")
        if not isinstance(self.rising, bool):
            raise ParameterError(f"Ramp.rising must be True or False, got {self.rising!r}")
        object.__setattr__(self, "left", left)
        object.__setattr__(self, "right", right)

    @classmethod
    def thesis_positive(cls, L: float) -> Ramp:
        """The thesis' "positive" set clip((L + x)/(2L), 0, 1) (eq. after 4.9).

        Parameters
        ----------
        L : float
            The ramp half-width, > 0 (the unit of x).

        Returns
        -------
        Ramp
            The rising ramp from -L to L.

        Raises
        ------
        ParameterError
            If ``L`` is not finite and > 0.
        """
        L = check_positive("L", L)
        return cls(-L, L, True)

    @classmethod
    def thesis_negative(cls, L: float) -> Ramp:
        """The thesis' "negative" set, 1 - clip((L + x)/(2L), 0, 1); parameters and errors as :meth:`thesis_positive`.

        Parameters
        ----------
        L : float
            As :meth:`thesis_positive`.

        Returns
        -------
        Ramp
            The falling ramp from -L to L.
        """
        L = check_positive("L", L)
        return cls(-L, L, False)

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        up = np.clip((_as_array(x) - self.left) / (self.right - self.left), 0.0, 1.0)
        return up if self.rising else 1.0 - up

    def extent(self) -> tuple[float, float]:
        """The interval a plot should show.

        Returns
        -------
        (float, float)
            The break points widened by half the ramp's width on each side (the unit of x).
        """
        w = self.right - self.left
        return (self.left - 0.5 * w, self.right + 0.5 * w)


class _Points:
    """A set given by its points in order (its dataclass fields, the unit of x): their checks and its extent."""

    def __post_init__(self) -> None:
        cls = type(self).__name__
        names = tuple(f.name for f in fields(self))  # type: ignore[arg-type]
        vals = tuple(_field(cls, n, getattr(self, n)) for n in names)
        _ordered(cls, names, vals)
        if not vals[-1] > vals[0]:
            raise ParameterError(f"{cls}.{names[-1]} must be > {cls}.{names[0]} ({vals[0]!r}), got {vals[-1]!r}")
        for n, v in zip(names, vals, strict=True):
            object.__setattr__(self, n, v)

    def extent(self) -> tuple[float, float]:
        """The interval a plot should show.

        Returns
        -------
        (float, float)
            The feet, the first and the last point (the unit of x).
        """
        names = [f.name for f in fields(self)]  # type: ignore[arg-type]
        return (getattr(self, names[0]), getattr(self, names[-1]))


@dataclass(frozen=True)
class Triangle(_Points):
    """Triangle with feet ``a``, ``c`` and peak ``b``; a == b or b == c is a shoulder; ``extent()`` is (a, c).

    Attributes
    ----------
    a, b, c : float
        Left foot, peak, right foot: a <= b <= c, a < c (the unit of x).

    Raises
    ------
    ParameterError
        Naming the point if one is not finite or out of order.
    """

    a: float
    b: float
    c: float

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        return _trapezoid(_as_array(x), self.a, self.b, self.b, self.c)


@dataclass(frozen=True)
class Trapezoid(_Points):
    """Trapezoid with feet ``a``, ``d`` and plateau [b, c]; ``extent()`` is (a, d); errors as :class:`Triangle`.

    Attributes
    ----------
    a, b, c, d : float
        Left foot, plateau ends, right foot: a <= b <= c <= d, a < d (the unit of x).
    """

    a: float
    b: float
    c: float
    d: float

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        return _trapezoid(_as_array(x), self.a, self.b, self.c, self.d)


def _trapezoid(x: NDArray[np.float64], a: float, b: float, c: float, d: float) -> NDArray[np.float64]:
    """Piecewise-linear 0 -> 1 on [a, b], 1 on [b, c], 1 -> 0 on [c, d]; vertical edges where a == b, c == d."""
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(x >= b, 1.0, (x - a) / (b - a)) if b > a else np.where(x >= b, 1.0, 0.0)
        down = np.where(x <= c, 1.0, (d - x) / (d - c)) if d > c else np.where(x <= c, 1.0, 0.0)
    return np.clip(np.minimum(up, down), 0.0, 1.0)


@dataclass(frozen=True)
class Gaussian:
    """Gaussian exp(-(x - mean)^2 / (2 sigma^2)).

    Attributes
    ----------
    mean : float
        The centre (the unit of x).
    sigma : float
        The width, > 0 (the unit of x).

    Raises
    ------
    ParameterError
        If ``mean`` is not finite or ``sigma`` is not finite and > 0.
    """

    mean: float
    sigma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _field("Gaussian", "mean", self.mean))
        object.__setattr__(self, "sigma", check_positive("Gaussian.sigma", self.sigma))

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        z = (_as_array(x) - self.mean) / self.sigma
        return np.exp(-0.5 * z * z)

    def extent(self) -> tuple[float, float]:
        """The interval a plot should show.

        Returns
        -------
        (float, float)
            mean +- 4 sigma (the unit of x).
        """
        return (self.mean - 4.0 * self.sigma, self.mean + 4.0 * self.sigma)


@dataclass(frozen=True)
class Singleton:
    """Fuzzy singleton: membership 1 at one value and 0 elsewhere (a consequent, eq. 4.14).

    Attributes
    ----------
    value : float
        Where the membership is 1 (the unit of the output).

    Raises
    ------
    ParameterError
        If ``value`` is not finite.
    """

    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _field("Singleton", "value", self.value))

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        return np.where(_as_array(x) == self.value, 1.0, 0.0)

    def extent(self) -> tuple[float, float]:
        """The interval a plot should show.

        Returns
        -------
        (float, float)
            The value padded by a tenth of max(1, |value|) on each side (the unit of x).
        """
        pad = max(1.0, abs(self.value)) * 0.1
        return (self.value - pad, self.value + pad)


def is_singleton(mf: object) -> bool:
    """Whether a membership function is a point-mass consequent (handled exactly, without a grid).

    Parameters
    ----------
    mf : object
        The membership function.

    Returns
    -------
    bool
        True for a :class:`Singleton`.
    """
    return isinstance(mf, Singleton)


def check_membership(name: str, mf: object) -> MembershipFunction:
    """``mf``, or ParameterError unless it is a membership function with a finite extent.

    Parameters
    ----------
    name : str
        What ``mf`` is, as the message names it.
    mf : object
        The candidate.

    Returns
    -------
    MembershipFunction
        ``mf``.

    Raises
    ------
    ParameterError
        Naming ``name`` unless ``mf`` is callable with an ``extent()`` whose ends are finite.
    """
    if not isinstance(mf, MembershipFunction):
        raise ParameterError(f"{name} must be a membership function (Ramp, Triangle, ...), got {mf!r}")
    lo, hi = mf.extent()
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParameterError(f"{name} must have a finite extent, got {(lo, hi)!r}")
    return mf


__all__ = [
    "Gaussian",
    "MembershipFunction",
    "Ramp",
    "Singleton",
    "Trapezoid",
    "Triangle",
    "check_membership",
    "is_singleton",
]
