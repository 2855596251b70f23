"""Coefficient diagram method (CDM, Manabe) for the thesis' I-PD design (appendix B, SPEC section 6).

Conventions, used everywhere in this module:

* A polynomial is a coefficient array, highest power first, the order of ``numpy.polyval``,
  ``numpy.poly1d`` and python-control's ``tf``: ``[a_n, ..., a_1, a_0]``.
* Indices follow Manabe: ``a_i`` is the coefficient of ``s**i``; ``gammas[0]`` is gamma_1, so a list
  of indices reads gamma_1, gamma_2, ... as the thesis prints them (the reverse of the coefficient order).
* gamma_i = a_i^2 / (a_{i+1} a_{i-1}) for i = 1..n-1, tau = a_1 / a_0 [s], and the stability limits
  gamma_i* = 1/gamma_{i+1} + 1/gamma_{i-1} with gamma_0 = gamma_n = infinity (B.7-B.9).

The I-PD loop u = Ki/s (r - y) - (Kp + Kd s) y around a plant Bp/Ap has the characteristic polynomial
P(s) = s Ap(s) + Bp(s) (Kd s^2 + Kp s + Ki): Manabe's standard form with Ac(s) = s, Bc(s) = Kd s^2 +
Kp s + Ki and pre-filter Ba = Ki. :func:`design` solves the general problem P = Ac Ap + Bc Bp = a_0 P_T
for the free coefficients of Ac and Bc, where P_T(s) is the target polynomial of (B.10-B.11);
:func:`design_ipd` is its I-PD case. Gains are in the controller's units (deg in, V out).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from scipy.optimize import least_squares

from scara_gym import linear
from scara_gym.controllers import IPDGains
from scara_gym.errors import ParameterError, check_choice, check_positive
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, ArmParams

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Plant = Literal["coupled", "decoupled", "printed"]
PLANTS: tuple[str, ...] = ("coupled", "decoupled", "printed")
"""Joint models the CDM tool designs for: the diagonal element P_jj of (5.9) computed from the arm
('coupled'), the decoupled model (3.38-3.39) ('decoupled'), and P_jj of (5.9) as printed ('printed')."""

LIPATOV_FACTOR = 1.12
"""gamma_i > 1.12 gamma_i* for every i (with all a_i > 0) is sufficient for Hurwitz stability (Lipatov
and Sokolov 1978, in Manabe's form)."""

MAX_FREE = 3
"""At most this many of tau and the gammas may be left free (solved for) in one design."""

_TAU_BOUNDS = (1e-6, 1e6)
_GAMMA_BOUNDS = (0.05, 100.0)
"""Search ranges [s], [-] of free indices (a free index at a bound means no exact solution exists)."""
_TAU_GRID = np.logspace(-3, 3, 13)
_GAMMA_GRID = np.array([1.2, 1.6, 2.0, 2.5, 3.5, 5.0, 8.0])


# --------------------------------------------------------------------------------------------- indices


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
    a : sequence of float or ndarray
        The polynomial's coefficients, highest power first (degree >= 1, every coefficient nonzero).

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
    Ki : float
        Integral gain [V/(deg s)].
    Kp : float
        Proportional gain [V/deg].
    Kd : float
        Derivative gain [V s/deg].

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


# ---------------------------------------------------------------------------------------------- design

Template = Sequence[float | None]
"""A controller polynomial, highest power first, each coefficient fixed (a number) or free (None)."""


@dataclass(frozen=True)
class CDMDesign:
    """Result of :func:`design`: the controller, the achieved polynomial and how well it meets the target.

    Attributes
    ----------
    Ac, Bc : ndarray
        The controller polynomials, highest power first.
    polynomial : ndarray
        The achieved characteristic polynomial Ac Ap + Bc Bp.
    target : ndarray
        a_0 P_T(s) with the requested tau and gammas (free ones as solved).
    tau_target : float
        The target's tau [s].
    gammas_target : ndarray
        The target's gammas.
    free : tuple of str
        The indices that were solved for (``"tau"``, ``"gamma_1"``, ...).
    at_bound : tuple of str
        The free indices that ended at the edge of their search range (no exact solution).
    errors : ndarray
        The relative coefficient errors P_i / target_i - 1 (highest power first).
    residual : float
        Their largest magnitude (0 up to rounding when the system is square and solvable).
    n_equations, n_unknowns : int
        Coefficient equations and unknowns (free coefficients, the a_0 scale, free indices).
    indices : CDMIndices
        The CDM view of the achieved polynomial.
    """

    Ac: np.ndarray
    Bc: np.ndarray
    polynomial: np.ndarray
    target: np.ndarray
    tau_target: float
    gammas_target: np.ndarray
    free: tuple[str, ...]
    at_bound: tuple[str, ...]
    errors: np.ndarray
    residual: float
    n_equations: int
    n_unknowns: int
    indices: CDMIndices = field(repr=False)

    @property
    def square(self) -> bool:
        """As many unknowns (free coefficients, a_0 scale, free indices) as coefficient equations."""
        return self.n_equations == self.n_unknowns

    @property
    def exact(self) -> bool:
        """The target is met to rounding (relative coefficient errors below 1e-9)."""
        return self.residual < 1e-9

    @property
    def a0(self) -> float:
        """The scale a_0 of the target polynomial."""
        return float(self.target[-1])


def _template(name: str, t: Template) -> tuple[np.ndarray, np.ndarray]:
    """(fixed values with 0 at free places, free mask) of a controller template."""
    if isinstance(t, str) or len(t) == 0:
        raise ParameterError(f"{name} must be a non-empty sequence of numbers or None (free), got {t!r}")
    vals, free = np.zeros(len(t)), np.zeros(len(t), dtype=bool)
    for k, c in enumerate(t):
        if c is None:
            free[k] = True
            continue
        try:
            vals[k] = float(c)
        except (TypeError, ValueError):
            raise ParameterError(f"{name}[{k}] must be a number or None (free), got {c!r}") from None
        if not math.isfinite(vals[k]):
            raise ParameterError(f"{name}[{k}] must be finite, got {c!r}")
    return vals, free


def _free_value(name: str, x: float | str | None) -> float | None:
    """None for a free index, else the value checked > 0."""
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number > 0 or None (free), got {x!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ParameterError(f"{name} must be a finite number > 0 (or None: free), got {x!r}")
    return v


def _asc_target(tau: float, gammas: np.ndarray) -> np.ndarray:
    asc = np.empty(gammas.size + 2)
    asc[0], asc[1] = 1.0, tau
    for i, g in enumerate(gammas, start=1):
        asc[i + 1] = asc[i] ** 2 / (g * asc[i - 1])
    return asc


class _Problem:
    """P = M x + p0 (ascending coefficients, affine in the free controller coefficients x)."""

    def __init__(self, Ap: np.ndarray, Bp: np.ndarray, Ac: Template, Bc: Template) -> None:
        self.ac_vals, self.ac_free = _template("Ac", Ac)
        self.bc_vals, self.bc_free = _template("Bc", Bc)
        self.n = max(Ap.size + self.ac_vals.size, Bp.size + self.bc_vals.size) - 2
        cols = []
        for vals, free, plant in ((self.ac_vals, self.ac_free, Ap), (self.bc_vals, self.bc_free, Bp)):
            for k in np.flatnonzero(free):
                unit = np.zeros(vals.size)
                unit[k] = 1.0
                cols.append(self._asc(np.polymul(unit, plant)))
        self.M = np.array(cols).T if cols else np.zeros((self.n + 1, 0))
        self.p0 = self._asc(np.polyadd(np.polymul(self.ac_vals, Ap), np.polymul(self.bc_vals, Bp)))
        self.homogeneous = not np.any(self.p0)
        self.Ap, self.Bp = Ap, Bp

    def _asc(self, p: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n + 1)
        asc = np.asarray(p, dtype=float)[::-1]
        out[: asc.size] = asc[: self.n + 1]
        return out

    @property
    def n_linear(self) -> int:
        """Free controller coefficients plus the a_0 scale (unless the problem is homogeneous)."""
        return self.M.shape[1] + (0 if self.homogeneous else 1)

    def solve(self, c: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """(x, a_0, relative errors ascending) minimising sum_i (P_i / (a_0 c_i) - 1)^2 for the target c.

        With y = x / a_0, w = 1 / a_0 the errors (M y + p0 w) / c - 1 are linear in (y, w).
        """
        A = self.M / c[:, None]
        if not self.homogeneous:
            A = np.hstack([A, (self.p0 / c)[:, None]])
        sol, *_ = np.linalg.lstsq(A, np.ones(c.size), rcond=None)
        w = 1.0 if self.homogeneous else sol[-1]
        if not math.isfinite(w) or abs(w) < 1e-300:
            raise ParameterError("the controller structure cannot reach the target polynomial (a_0 unbounded)")
        a0 = 1.0 / w
        x = sol[: self.M.shape[1]] * a0
        err = (self.M @ x + self.p0) / (a0 * c) - 1.0
        return x, a0, err

    def controller(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ac, bc = self.ac_vals.copy(), self.bc_vals.copy()
        m = int(self.ac_free.sum())
        ac[self.ac_free] = x[:m]
        bc[self.bc_free] = x[m:]
        return ac, bc


def design(
    Ap: Sequence[float],
    Bp: Sequence[float],
    Ac: Template,
    Bc: Template,
    tau: float | None,
    gammas: Sequence[float | None],
) -> CDMDesign:
    """Solve Ac Ap + Bc Bp = a_0 P_T(tau, gammas) for the free (None) coefficients of Ac and Bc.

    The equations are the n + 1 coefficients; the unknowns the free coefficients, a_0 (unless nothing is
    fixed, then a_0 = 1) and the free indices. The coefficients are fitted in relative terms by (linear) least
    squares; free indices by a multi-start nonlinear least squares on top. Over-determined systems report
    their residual.

    Parameters
    ----------
    Ap, Bp : sequence of float
        The plant Bp/Ap, highest power first.
    Ac, Bc : Template
        Controller templates, highest power first: a number fixes a coefficient and None frees it.
    tau : float or None
        The target's equivalent time constant [s], > 0, or None (free: solved for).
    gammas : sequence of (float or None)
        gamma_1, .., gamma_{n-1} (n = deg P), each > 0 or None (free); at most :data:`MAX_FREE` indices free.

    Returns
    -------
    CDMDesign
        The controller, the achieved polynomial and how well it meets the target.

    Raises
    ------
    ParameterError
        If a polynomial or index is not accepted, too many indices are free, or the system is
        under-determined or rank-deficient.
    """
    ap, bp = _poly("Ap", Ap), _poly("Bp", Bp)
    prob = _Problem(ap, bp, Ac, Bc)
    n = prob.n
    tau_v, g_v, free_names = _check_indices(n, tau, gammas)
    n_unknowns = prob.n_linear + len(free_names)
    _check_determined(prob, n, n_unknowns)

    def unpack(theta: np.ndarray) -> tuple[float, np.ndarray]:
        it = iter(np.exp(theta))
        t = next(it) if tau_v is None else tau_v
        g = np.array([next(it) if gi is None else gi for gi in g_v])
        return float(t), g

    def errors(theta: np.ndarray) -> np.ndarray:
        t, g = unpack(theta)
        return prob.solve(_asc_target(t, g))[2]

    theta, at_bound = _fit_indices(errors, free_names)
    t_sol, g_sol = unpack(theta)
    c = _asc_target(t_sol, g_sol)
    x, a0, err = prob.solve(c)
    ac, bc = prob.controller(x)
    poly = _poly("P", np.polyadd(np.polymul(ac, ap), np.polymul(bc, bp)))
    target = (a0 * c)[::-1]
    return CDMDesign(
        Ac=ac,
        Bc=bc,
        polynomial=poly,
        target=target,
        tau_target=t_sol,
        gammas_target=g_sol,
        free=free_names,
        at_bound=at_bound,
        errors=err[::-1],
        residual=float(np.max(np.abs(err))),
        n_equations=n + 1,
        n_unknowns=n_unknowns,
        indices=_indices_or_nan(poly),
    )


def _check_indices(
    n: int, tau: float | None, gammas: Sequence[float | None]
) -> tuple[float | None, list[float | None], tuple[str, ...]]:
    """Validated (tau, gammas, names of the free ones) for a characteristic polynomial of degree ``n``."""
    if n < 1:
        raise ParameterError("the characteristic polynomial must have degree >= 1")
    if isinstance(gammas, str) or len(gammas) != n - 1:
        raise ParameterError(
            f"gammas must list gamma_1..gamma_{n - 1} ({n - 1} values: the characteristic "
            f"polynomial has degree {n}), got {len(gammas)}: {list(gammas)!r}"
        )
    tau_v = _free_value("tau", tau)
    g_v = [_free_value(f"gamma_{i}", g) for i, g in enumerate(gammas, start=1)]
    free_names = (("tau",) if tau_v is None else ()) + tuple(f"gamma_{i}" for i, g in enumerate(g_v, 1) if g is None)
    if len(free_names) > MAX_FREE:
        raise ParameterError(f"at most {MAX_FREE} of tau and the gammas may be free, got {len(free_names)}")
    return tau_v, g_v, free_names


def _check_determined(prob: _Problem, n: int, n_unknowns: int) -> None:
    """Refuse a design with nothing free, more unknowns than the n + 1 equations, or dependent unknowns."""
    if prob.n_linear == 0:
        raise ParameterError("Ac and Bc have no free coefficient: nothing to design")
    if n_unknowns > n + 1:
        raise ParameterError(
            f"under-determined: {n_unknowns} unknowns for {n + 1} coefficient equations; fix "
            "controller coefficients or indices"
        )
    if np.linalg.matrix_rank(prob.M) < prob.M.shape[1]:
        raise ParameterError("the free controller coefficients are not independent (rank-deficient design)")


def _fit_indices(
    errors: Callable[[np.ndarray], np.ndarray], free_names: tuple[str, ...]
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Log-indices minimising ``errors`` (multi-start bounded least squares from the 4 best grid points) and
    the names of those that ended on a bound; empty when nothing is free."""
    if not free_names:
        return np.zeros(0), ()
    lo = np.array([_TAU_BOUNDS[0] if name == "tau" else _GAMMA_BOUNDS[0] for name in free_names])
    hi = np.array([_TAU_BOUNDS[1] if name == "tau" else _GAMMA_BOUNDS[1] for name in free_names])
    grids = [np.log(_TAU_GRID if name == "tau" else _GAMMA_GRID) for name in free_names]
    starts = sorted(itertools.product(*grids), key=lambda th: _safe_norm(errors, np.array(th)))[:4]
    best = None
    for th0 in starts:
        fit = least_squares(
            errors,
            np.array(th0),
            bounds=(np.log(lo), np.log(hi)),
            method="trf",
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
            max_nfev=2000,
        )
        if best is None or fit.cost < best.cost:
            best = fit
    assert best is not None
    theta = best.x
    edge = np.isclose(theta, np.log(lo), atol=1e-6) | np.isclose(theta, np.log(hi), atol=1e-6)
    return theta, tuple(name for name, e in zip(free_names, edge, strict=True) if e)


def _safe_norm(fun: Callable[[np.ndarray], np.ndarray], theta: np.ndarray) -> float:
    """||fun(theta)||, or infinity where the inner problem has no solution (start-point search only)."""
    try:
        return float(np.linalg.norm(fun(theta)))
    except (ParameterError, FloatingPointError, np.linalg.LinAlgError):
        return math.inf


def _indices_or_nan(poly: np.ndarray) -> CDMIndices:
    """cdm_indices, or an all-NaN record when a coefficient vanished (indices undefined)."""
    if poly.size >= 2 and np.all(poly != 0.0):
        return cdm_indices(poly)
    n = poly.size - 1
    nan = np.full(max(n - 1, 0), np.nan)
    return CDMIndices(
        coefficients=poly,
        gammas=nan,
        gamma_limits=nan,
        tau=math.nan,
        satisfied=False,
        lipatov_sufficient=False,
        lipatov_unstable=bool(np.any(poly <= 0)),
    )


@dataclass(frozen=True)
class IPDDesign:
    """A CDM I-PD design: the continuous gains and the underlying :class:`CDMDesign`.

    Attributes
    ----------
    Ki : float
        Integral gain [V/(deg s)].
    Kp : float
        Proportional gain [V/deg].
    Kd : float
        Derivative gain [V s/deg].
    cdm : CDMDesign
        The design behind them.
    """

    Ki: float
    Kp: float
    Kd: float
    cdm: CDMDesign

    @property
    def indices(self) -> CDMIndices:
        """Indices the gains achieve on the design plant."""
        return self.cdm.indices

    def digital(self, T: float = SAMPLE_TIME) -> tuple[float, float, float, float]:
        """The digital gains of (4.7): Ki T, Ki T / 2, Kp, Kd / T.

        Parameters
        ----------
        T : float
            Sampling period [s], > 0.

        Returns
        -------
        (float, float, float, float)
            K1, K2, K3, K4.

        Raises
        ------
        ParameterError
            If ``T`` is not > 0.
        """
        T = check_positive("T", T)
        return self.Ki * T, self.Ki * T / 2.0, self.Kp, self.Kd / T

    def gains(self, T: float = SAMPLE_TIME) -> IPDGains:
        """The controller object.

        Parameters
        ----------
        T : float
            Sampling period [s], > 0.

        Returns
        -------
        IPDGains
            The I-PD with these gains.

        Raises
        ------
        ParameterError
            If a designed gain is negative or ``T`` is not > 0.
        """
        return IPDGains(Ki=self.Ki, Kp=self.Kp, Kd=self.Kd, T=T)


def design_ipd(
    Ap: Sequence[float], Bp: Sequence[float], tau: float | None, gammas: Sequence[float | None]
) -> IPDDesign:
    """CDM I-PD for the plant Bp/Ap: Ac = s, Bc = Kd s^2 + Kp s + Ki, see :func:`design`.

    For a type-1 third-order plant (the arm's P_jj of (5.9)) P has degree 4: three gammas and tau are four
    conditions on the three gains, so the fit is least squares unless one index is left free (None).

    Parameters
    ----------
    Ap, Bp : sequence of float
        The plant's denominator and numerator, highest power first (:func:`plant_polynomials`).
    tau : float or None
        The equivalent time constant [s]; None leaves it free.
    gammas : sequence of float or None
        gamma_1, gamma_2, ...; a None leaves that index free.

    Returns
    -------
    IPDDesign
        Ki, Kp, Kd (deg in, V out) and the underlying :class:`CDMDesign`.

    Raises
    ------
    ParameterError
        If an index is out of range, or the conditions cannot determine the gains.
    """
    d = design(Ap, Bp, Ac=[1.0, 0.0], Bc=[None, None, None], tau=tau, gammas=gammas)
    Kd, Kp, Ki = (float(v) for v in d.Bc)
    return IPDDesign(Ki=Ki, Kp=Kp, Kd=Kd, cdm=d)


def plant_polynomials(
    joint: int, plant: Plant = "coupled", params: ArmParams = THESIS_ARM
) -> tuple[np.ndarray, np.ndarray]:
    """The plant polynomials of one joint.

    Parameters
    ----------
    joint : int
        1 or 2.
    plant : {"coupled", "decoupled", "printed"}
        P_jj of (5.9) computed from ``params`` (``"coupled"``) or as the thesis prints it (``"printed"``), or
        the decoupled model (3.38-3.39).
    params : ArmParams
        The arm (unused for ``"printed"``).

    Returns
    -------
    Ap, Bp : ndarray
        Denominator and numerator, highest power first [deg/V].

    Raises
    ------
    ParameterError
        If ``joint`` is not 1 or 2 or ``plant`` is not a choice.
    """
    if joint not in (1, 2):
        raise ParameterError(f"joint must be 1 or 2, got {joint!r}")
    check_choice("plant", plant, PLANTS)
    j = joint - 1
    if plant == "coupled":
        g = linear.transfer_matrix(params)[j][j]
    elif plant == "printed":
        g = linear.printed_transfer_matrix()[j][j]
    else:
        g = linear.decoupled_models(params)[j]
    return np.ravel(g.den[0][0]).astype(float), np.ravel(g.num[0][0]).astype(float)


_PUBLISHED = ("APPENDIX_B_STATED", "THESIS_STATED", "PublishedJointReport", "StatedIndices", "report_published")
"""Names of :mod:`scara_gym.cdm_published` (the thesis' gains against its stated indices), still reachable here."""


def __getattr__(name: str) -> object:
    if name in _PUBLISHED:  # imported on first use: cdm_published builds on this module
        from scara_gym import cdm_published

        return getattr(cdm_published, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def coefficient_diagram(
    a: Sequence[float] | np.ndarray,
    ax: Axes | None = None,
    components: Mapping[str, Sequence[float]] | None = None,
    title: str | None = None,
) -> Figure:
    """Manabe's coefficient diagram: a_i on a log scale against i (highest order on the left), gamma_i and
    gamma_i* on a second log axis, tau in the title.

    Parameters
    ----------
    a : sequence of float or ndarray
        The polynomial, highest power first (degree >= 1).
    ax : matplotlib.axes.Axes or None
        Draw into it (the legend goes where it covers the fewest of the coefficients), or None: a new figure
        with the legend below the panel (inside it, the legend of the two axes' lines would sit on one of them).
    components : Mapping of str to sequence of float, or None
        Named polynomials (e.g. s Ap, Ki Bp) overlaid by |coefficient|.
    title : str or None
        The axes title (default "coefficient diagram" with tau [s]).

    Returns
    -------
    matplotlib.figure.Figure
        The (Agg) figure.

    Raises
    ------
    ParameterError
        If ``a`` is not a polynomial of degree >= 1 with finite, nonzero coefficients.
    """
    arr = _poly("a", a, min_len=2)
    ind = cdm_indices(arr)
    own = ax is None
    if ax is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure as _Figure

        fig = _Figure(figsize=(6.4, 4.8), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
    n = ind.degree
    i = np.arange(n, -1, -1)
    ax.semilogy(i, np.abs(arr), "o-", color="tab:blue", label="$a_i$")
    palette = ("tab:green", "tab:purple", "tab:brown", "tab:gray", "tab:olive", "tab:cyan")
    for k, (name, p) in enumerate((components or {}).items()):
        c = _poly(name, p)
        ax.semilogy(
            np.arange(c.size - 1, -1, -1)[c != 0], np.abs(c[c != 0]), "x:", color=palette[k % len(palette)], label=name
        )
    ax.set_xlabel("order $i$ [-]")
    ax.set_ylabel("coefficient $a_i$ [-]")
    ax.set_xticks(np.arange(n + 1))
    ax.set_xlim(n + 0.3, -0.3)
    ax.grid(True, which="both", alpha=0.3)
    ax2 = ax.twinx()
    gi = np.arange(1, n)
    if gi.size:
        ax2.semilogy(gi, ind.gammas, "s-", color="tab:red", label=r"$\gamma_i$")
        ax2.semilogy(gi, ind.gamma_limits, "v--", color="tab:orange", label=r"$\gamma_i^*$")
        ax2.set_ylabel(r"stability index $\gamma_i$, limit $\gamma_i^*$ [-]")
        from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

        ax2.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax2.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))
        ax2.yaxis.set_minor_formatter(NullFormatter())
    ax2.set_xlim(n + 0.3, -0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    if own:
        ax.figure.legend(h1 + h2, l1 + l2, loc="outside lower center", ncol=min(len(h1 + h2), 3), fontsize="small")
    else:
        ax.legend(h1 + h2, l1 + l2, loc="best", fontsize="small")
    ax.set_title(title or rf"coefficient diagram, $\tau$ = {ind.tau:.4g} s")
    return ax.figure  # type: ignore[return-value]


__all__ = [
    "LIPATOV_FACTOR",
    "MAX_FREE",
    "PLANTS",
    "CDMDesign",
    "CDMIndices",
    "IPDDesign",
    "Plant",
    "Template",
    "cdm_indices",
    "characteristic_polynomial",
    "coefficient_diagram",
    "design",
    "design_ipd",
    "equivalent_time_constant",
    "is_hurwitz",
    "plant_polynomials",
    "stability_indices",
    "stability_limits",
    "target_polynomial",
]
