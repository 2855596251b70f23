"""True gain bounds of the thesis fuzzy map, computed from the map itself, next to Table 4.4.

With a = x1/L1, b = x2/L2 and s_i = clip(a_i, -1, 1), the rule-wise weighted average of section 4.3 is
exactly F = H (s1 + s2) / (2 (2 - max(|s1|, |s2|))): the numerator mu_pp - mu_nn = min(p1, p2) -
min(n1, n2) equals p1 + p2 - 1 identically, and the four strengths sum to 2 - max(|s1|, |s2|). Hence

* F = phi * sigma with sigma = x1/L1 + x2/L2 and phi in [0, H/2] for all inputs (sign(s1 + s2) =
  sign(a + b) and |s1 + s2| <= |a + b|); phi = H/2 on the edges of the inner square |a|, |b| <= 1 and
  phi = 0 in the corners IC8/IC12. On the inner square (no membership clipped) phi = H / (2 (2 - max(|a|,
  |b|))) in [H/4, H/2]; :func:`sector_bounds` gives the exact sector for any box |a| <= R1, |b| <= R2.
  These are the sectors the sound certificate uses, on the scalar channel sigma
  (:mod:`scara_gym.stability.circle.certificate`).
* sup |dF/dx_i| = 3H/(2 L_i) (inner square, near (L1, L2)), H/(4 L_i) at the origin (the Table 4.4 IC1-4
  value), H/(2 L_i) in the strips.
* |F| <= (H/(2 L1)) |x1| + (H/(2 L2)) |x2| (tight) and |F| <= H.

:func:`numeric_map_bounds` recomputes all of these by finite differences of
:func:`scara_gym.fuzzy.thesis.thesis_map` on a dense grid (the tests compare both, and with
:func:`scara_gym.fuzzy.regions.max_gains`). :func:`gain_table` puts them in controller units per joint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from scara_gym.controllers import FuzzyIPDConstants
from scara_gym.errors import ParameterError, check_nonnegative, check_positive
from scara_gym.fuzzy.regions import regions
from scara_gym.fuzzy.thesis import thesis_map


@nb.njit(cache=True)
def _map_grid(a1: np.ndarray, L1: float, a2: np.ndarray, L2: float, H: float) -> np.ndarray:
    out = np.empty((a1.size, a2.size))
    for i in range(a1.size):
        for j in range(a2.size):
            out[i, j] = thesis_map(a1[i], L1, a2[j], L2, H)
    return out


def map_grid(x1: np.ndarray, L1: float, x2: np.ndarray, L2: float, H: float) -> np.ndarray:
    """F on the tensor grid x1 x x2, from the jitted thesis map.

    Parameters
    ----------
    x1, x2 : ndarray
        The grid's scaled inputs [V], 1-D.
    L1, L2 : float
        The map's ramp half-widths [V], > 0.
    H : float
        The map's output scale (H_I or H_PD) [V], >= 0.

    Returns
    -------
    ndarray
        F [V], shape (len(x1), len(x2)).

    Raises
    ------
    ParameterError
        If a half-width is not finite and > 0, or ``H`` is negative.
    """
    check_positive("L1", L1)
    check_positive("L2", L2)
    check_nonnegative("H", H)
    return _map_grid(
        np.ascontiguousarray(x1, dtype=float), float(L1), np.ascontiguousarray(x2, dtype=float), float(L2), float(H)
    )


def sector_bounds(H: float, R1: float | None = 1.0, R2: float | None = None) -> tuple[float, float]:
    """Exact [phi_min, phi_max] of F = phi * (x1/L1 + x2/L2) over the box |x1/L1| <= R1, |x2/L2| <= R2.

    With m = max(R1, R2): phi_max = H / (2 (2 - min(m, 1))); phi_min = H/4 if m <= 1 (no membership clipped),
    0 if both R >= 1 (then F = 0 at a = R1, b = -1 while a + b != 0), else, with R_big > 1 > R_small,
    min(H/4, H (1 - R_small) / (2 (R_big - R_small))) (at a = R_big, b = -R_small, where s1 = 1).

    Parameters
    ----------
    H : float
        The output scale [V], >= 0.
    R1 : float or None
        The box's half-width in x1/L1 [-], > 0; None means all inputs: [0, H/2].
    R2 : float or None
        The same in x2/L2 (None: ``R1``).

    Returns
    -------
    tuple of float
        (phi_min, phi_max) [V].

    Raises
    ------
    ParameterError
        If ``H`` is negative or a half-width is not > 0.
    """
    H = check_nonnegative("H", H)
    if R1 is None:
        return 0.0, H / 2.0
    R1 = check_positive("R1", R1)
    R2 = R1 if R2 is None else check_positive("R2", R2)
    big, small = max(R1, R2), min(R1, R2)
    upper = H / (2.0 * (2.0 - min(big, 1.0)))
    if big <= 1.0:
        lower = H / 4.0
    elif small >= 1.0:
        lower = 0.0
    else:
        lower = min(H / 4.0, H * (1.0 - small) / (2.0 * (big - small)))
    return lower, upper


@dataclass(frozen=True)
class MapBounds:
    """Gains of F(x1, L1; x2, L2; H) per input (output unit per input unit, [V/V]).

    Attributes
    ----------
    origin_slope : tuple of float
        dF/dx_i at the origin.
    max_slope : tuple of float
        sup |dF/dx_i|.
    group_slopes : dict of str to tuple of float
        sup |dF/dx_i| per IC group of Table 4.4.
    sector : tuple of float
        The tight c_i of |F| <= c1 |x1| + c2 |x2|.
    phi_range : tuple of float
        Range of F / (x1/L1 + x2/L2) over the domain [V].
    phi_range_inner : tuple of float
        The same on the inner square [V].
    bound : float
        sup |F| [V].
    """

    origin_slope: tuple[float, float]
    max_slope: tuple[float, float]
    group_slopes: dict[str, tuple[float, float]]
    sector: tuple[float, float]
    phi_range: tuple[float, float]
    phi_range_inner: tuple[float, float]
    bound: float


_GROUPS = {"IC1-IC4": (1, 2, 3, 4), "IC5,IC9": (5, 9), "IC7,IC11": (7, 11), "IC6,IC8,IC10,IC12": (6, 8, 10, 12)}


def map_bounds(L1: float, L2: float, H: float) -> MapBounds:
    """The exact gains from the closed form (module docstring).

    Parameters
    ----------
    L1, L2, H
        As :func:`map_grid`.

    Returns
    -------
    MapBounds
        The gains in closed form.

    Raises
    ------
    ParameterError
        If a half-width is not finite and > 0, or ``H`` is negative.
    """
    L1, L2 = check_positive("L1", L1), check_positive("L2", L2)
    H = check_nonnegative("H", H)
    return MapBounds(
        origin_slope=(H / (4 * L1), H / (4 * L2)),
        max_slope=(1.5 * H / L1, 1.5 * H / L2),
        group_slopes={
            "IC1-IC4": (1.5 * H / L1, 1.5 * H / L2),
            "IC5,IC9": (0.0, 0.5 * H / L2),
            "IC7,IC11": (0.5 * H / L1, 0.0),
            "IC6,IC8,IC10,IC12": (0.0, 0.0),
        },
        sector=(H / (2 * L1), H / (2 * L2)),
        phi_range=sector_bounds(H, None),
        phi_range_inner=sector_bounds(H, 1.0),
        bound=H,
    )


def numeric_map_bounds(L1: float, L2: float, H: float, n: int = 1201, span: float = 3.0) -> MapBounds:
    """The same gains measured on the map: finite differences on an n x n grid over |x_i| <= span L_i.

    Slopes are one-sided differences between neighbouring grid points (exact for the piecewise-rational
    map up to O(h)); a group's slope is the largest difference whose both ends lie in that group.

    Parameters
    ----------
    L1, L2, H
        As :func:`map_grid`.
    n : int
        Grid points per input, >= 11.
    span : float
        The grid's half-width in units of L_i, > 0.

    Returns
    -------
    MapBounds
        The measured gains.

    Raises
    ------
    ParameterError
        If ``n`` < 11, ``span`` is not > 0, a half-width is not > 0 or ``H`` is negative.
    """
    if n < 11:
        raise ParameterError(f"n must be >= 11, got {n}")
    check_positive("span", span)
    x1 = np.linspace(-span * L1, span * L1, n)
    x2 = np.linspace(-span * L2, span * L2, n)
    F = map_grid(x1, L1, x2, L2, H)
    h1, h2 = x1[1] - x1[0], x2[1] - x2[0]
    d1 = np.diff(F, axis=0) / h1  # (n-1, n)
    d2 = np.diff(F, axis=1) / h2  # (n, n-1)
    lab = regions(x1[:, None], L1, x2[None, :], L2)
    groups: dict[str, tuple[float, float]] = {}
    for name, ids in _GROUPS.items():
        m = np.isin(lab, ids)
        m1 = m[:-1, :] & m[1:, :]
        m2 = m[:, :-1] & m[:, 1:]
        groups[name] = (float(np.max(np.abs(d1[m1]), initial=0.0)), float(np.max(np.abs(d2[m2]), initial=0.0)))
    sig = x1[:, None] / L1 + x2[None, :] / L2
    ok = np.abs(sig) > 1e-9
    phi = F[ok] / sig[ok]
    inner = (np.abs(x1[:, None]) <= L1) & (np.abs(x2[None, :]) <= L2) & ok
    phi_in = F[inner] / sig[inner]
    x1s, x2s = np.broadcast_arrays(x1[:, None], x2[None, :])
    absx = np.abs(x1s) / L1 + np.abs(x2s) / L2
    nz = absx > 1e-9
    # tight sector coefficients: sup |F| / (|x1|/L1 + |x2|/L2) times 1/L_i (the bound is symmetric in a, b)
    c = float(np.max(np.abs(F[nz]) / absx[nz]))
    e1, e2 = 1e-7 * L1, 1e-7 * L2  # the origin slope from a tiny central difference (F is C^1 there)
    origin = (
        (thesis_map(e1, L1, 0.0, L2, H) - thesis_map(-e1, L1, 0.0, L2, H)) / (2 * e1),
        (thesis_map(0.0, L1, e2, L2, H) - thesis_map(0.0, L1, -e2, L2, H)) / (2 * e2),
    )
    return MapBounds(
        origin_slope=origin,
        max_slope=(float(np.max(np.abs(d1))), float(np.max(np.abs(d2)))),
        group_slopes=groups,
        sector=(c / L1, c / L2),
        phi_range=(float(phi.min()), float(phi.max())),
        phi_range_inner=(float(phi_in.min()), float(phi_in.max())),
        bound=float(np.max(np.abs(F))),
    )


@dataclass(frozen=True)
class JointGainTable:
    """One joint's true gains in controller units next to the thesis' alpha (all [V/deg]).

    For the I map the inputs are e and De (x1 = K1 e, x2 = K2 De); for the PD map y and Dy.

    Attributes
    ----------
    slope_I, slope_PD : tuple of float
        sup of |d Du / d input| (K times sup |dF/dx|) [V/deg].
    sector_I, sector_PD : tuple of float
        The tight coefficients of |Du| <= c_e |e| + c_De |De| (resp. y, Dy) [V/deg].
    origin_I, origin_PD : tuple of float
        The slopes at the origin (= the thesis' IC1-IC4 terms) [V/deg].
    """

    slope_I: tuple[float, float]
    slope_PD: tuple[float, float]
    sector_I: tuple[float, float]
    sector_PD: tuple[float, float]
    origin_I: tuple[float, float]
    origin_PD: tuple[float, float]


def gain_table(c: FuzzyIPDConstants) -> JointGainTable:
    """True gains of one joint's two fuzzy maps, in V per deg (per deg per tick for De, Dy).

    Parameters
    ----------
    c : FuzzyIPDConstants
        The joint's constants.

    Returns
    -------
    JointGainTable
        Its gains [V/deg].

    Raises
    ------
    ParameterError
        If a constant is out of the maps' range (a half-width not > 0, H negative).
    """
    bi = map_bounds(c.L_e, c.L_De, c.H_I)
    bp = map_bounds(c.L_y, c.L_Dy, c.H_PD)

    def scale(pair: tuple[float, float], k1: float, k2: float) -> tuple[float, float]:
        return pair[0] * k1, pair[1] * k2

    return JointGainTable(
        slope_I=scale(bi.max_slope, c.K1, c.K2),
        slope_PD=scale(bp.max_slope, c.K3, c.K4),
        sector_I=scale(bi.sector, c.K1, c.K2),
        sector_PD=scale(bp.sector, c.K3, c.K4),
        origin_I=scale(bi.origin_slope, c.K1, c.K2),
        origin_PD=scale(bp.origin_slope, c.K3, c.K4),
    )


__all__ = [
    "JointGainTable",
    "MapBounds",
    "gain_table",
    "map_bounds",
    "map_grid",
    "numeric_map_bounds",
    "sector_bounds",
]
