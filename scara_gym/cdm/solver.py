"""The general CDM design: Ac Ap + Bc Bp = a_0 P_T(tau, gammas) solved for the free coefficients of the
controller polynomials Ac and Bc (and any free indices), as :class:`CDMDesign` (appendix B).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from scara_gym.cdm.indices import CDMIndices, _poly, cdm_indices
from scara_gym.errors import ParameterError

MAX_FREE = 3
"""At most this many of tau and the gammas may be left free (solved for) in one design."""

_TAU_BOUNDS = (1e-6, 1e6)
_GAMMA_BOUNDS = (0.05, 100.0)
"""Search ranges [s], [-] of free indices (a free index at a bound means no exact solution exists)."""
_TAU_GRID = np.logspace(-3, 3, 13)
_GAMMA_GRID = np.array([1.2, 1.6, 2.0, 2.5, 3.5, 5.0, 8.0])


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


__all__ = [
    "MAX_FREE",
    "CDMDesign",
    "Template",
    "design",
]
