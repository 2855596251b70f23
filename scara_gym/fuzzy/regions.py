"""The twelve input regions IC1..IC12 of the thesis map, its closed forms and its exact gains.

Derivation (our own; thesis figures 4.8-4.9 are missing). Write a = x1/L1, b = x2/L2 and
p_i = clip((1 + a_i)/2, 0, 1), n_i = 1 - p_i. The rule strengths are mu_1 = min(n1, n2) (-> -H),
mu_2 = min(n1, p2) (-> 0), mu_3 = min(p1, n2) (-> 0), mu_4 = min(p1, p2) (-> +H), and
F = H (mu_4 - mu_1) / (mu_1 + mu_2 + mu_3 + mu_4). Inside the square |a|, |b| <= 1 no clip is active and
the min() selections switch only on the diagonals: n1 <= n2 <=> a >= b and n1 <= p2 <=> a + b >= 0. So
the square splits into four triangles; outside it the clips are active and the plane splits into four
strips and four corners. On every boundary the neighbouring closed forms agree (F is continuous).

=====  ==========================  ===========================  =============================
label  region                      (mu_1, mu_2, mu_3, mu_4)     F(x1, x2)
=====  ==========================  ===========================  =============================
IC1    |b| <= a <= 1   (right)     (n1, n1, n2, p2)             H (a + b) / (2 (2 - a))
IC2    |a| <= b <= 1   (top)       (n2, n1, n2, p1)             H (a + b) / (2 (2 - b))
IC3    |b| <= -a <= 1  (left)      (n2, p2, p1, p1)             H (a + b) / (2 (2 + a))
IC4    |a| <= -b <= 1  (bottom)    (n1, p2, p1, p2)             H (a + b) / (2 (2 + b))
IC5    a > 1, |b| <= 1             (0, 0, n2, p2)               H (1 + b) / 2
IC6    a > 1, b > 1                (0, 0, 0, 1)                 +H
IC7    b > 1, |a| <= 1             (0, n1, 0, p1)               H (1 + a) / 2
IC8    a < -1, b > 1               (0, 1, 0, 0)                 0
IC9    a < -1, |b| <= 1            (n2, p2, 0, 0)               -H (1 - b) / 2
IC10   a < -1, b < -1              (1, 0, 0, 0)                 -H
IC11   b < -1, |a| <= 1            (n1, 0, p1, 0)               -H (1 - a) / 2
IC12   a > 1, b < -1               (0, 0, 1, 0)                 0
=====  ==========================  ===========================  =============================

In the four triangles IC1..IC4 (the inner square) F = H (a + b) / (2 (2 - max(|a|, |b|))): linear,
F ~ (H/4)(x1/L1 + x2/L2), near the origin; in the strips IC5/IC7/IC9/IC11 F is linear in one input only
(the other is saturated); in the corners F saturates at +H (IC6), -H (IC10) or is 0 (IC8, IC12).

Relation to the thesis. Our labels are the thesis' Table 4.1/4.2 labels: every row of those membership
tables matches the column above (Table 4.1 writes K2 e for K2 De; Table 4.2 prints -1 for IC10's 1). Table
4.3's outputs for the corners are rotated by one corner (it gives IC6 = 0, IC8 = -H, IC10 = 0, IC12 = H
although its own Table 4.1 memberships give H, 0, -H, 0) and its Du_I for IC1 has the wrong sign on
K2 De (its PD column has the right one). The ECTI paper's Table I has the corners right (H, 0, -H, 0),
the same region order, but typos in the IC2/IC4/IC5/IC9 entries (K1 De, L_x for L_y). The ECTI labels
therefore agree with ours; Table 4.3's corner labels are the ones that "swap" (SPEC section 3).

Boundaries (for :func:`region_of`): the closed inner square belongs to IC1..IC4, ties inside it go to
the first of IC1, IC2, IC3, IC4 that holds (the origin is IC1); strips include their corners' edges
|b| = 1 (resp. |a| = 1). Any choice gives the same F because F is continuous.

Gains (from the closed forms, exact suprema over each region). F is nondecreasing in both inputs.
In IC1 dF/da = H (2 + b) / (2 (2 - a)^2) in [H/4, 3H/2] and dF/db = H / (2 (2 - a)) in [H/4, H/2];
IC2..IC4 by symmetry; in the strips the free input has slope H/2 and the saturated one 0. So
sup |dF/dx1| = 3H/(2 L1) and sup |dF/dx2| = 3H/(2 L2), approached at the inner square's corners
(L1, L2) and (-L1, -L2); at the origin the slopes are H/(4 L1), H/(4 L2). Sector: F = phi(x) s with
s = x1/L1 + x2/L2 and 0 <= phi <= H/2 exactly (phi = H/2 on the inner square's edges, 0 in IC8/IC12),
hence |F| <= (H/(2 L1)) |x1| + (H/(2 L2)) |x2| (tight) and |F| <= H. Lipschitz: |F(x) - F(x')| <=
2H max(|dx1|/L1, |dx2|/L2) (sup of |dF/da| + |dF/db|, approached at (L1, L2)). The thesis' Table 4.4
uses the origin slopes H K/(4 L) for IC1..IC4 (it claims the maximum is at K1 e = 0, but the IC1
denominator 4 - 2a shrinks as a grows): the exact slopes are up to 6x and the exact sector 2x that.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scara_gym.errors import ParameterError, check_nonnegative, check_positive

REGION_LABELS = tuple(range(1, 13))
"""Region labels 1..12 (IC1..IC12, as in thesis Tables 4.1/4.2 and the ECTI paper's Table I)."""

REGION_DESCRIPTIONS: Mapping[int, str] = MappingProxyType(
    {
        1: "inner square, right triangle |b| <= a <= 1: F = H(a+b)/(2(2-a))",
        2: "inner square, top triangle |a| <= b <= 1: F = H(a+b)/(2(2-b))",
        3: "inner square, left triangle |b| <= -a <= 1: F = H(a+b)/(2(2+a))",
        4: "inner square, bottom triangle |a| <= -b <= 1: F = H(a+b)/(2(2+b))",
        5: "strip a > 1, |b| <= 1: F = H(1+b)/2",
        6: "corner a > 1, b > 1: F = +H",
        7: "strip b > 1, |a| <= 1: F = H(1+a)/2",
        8: "corner a < -1, b > 1: F = 0",
        9: "strip a < -1, |b| <= 1: F = -H(1-b)/2",
        10: "corner a < -1, b < -1: F = -H",
        11: "strip b < -1, |a| <= 1: F = -H(1-a)/2",
        12: "corner a > 1, b < -1: F = 0",
    }
)
"""One line per region: where it is (a = x1/L1, b = x2/L2) and the closed-form output."""


def _normalised(x1: ArrayLike, L1: float, x2: ArrayLike, L2: float) -> tuple[NDArray, NDArray]:
    L1 = check_positive("L1", L1)
    L2 = check_positive("L2", L2)
    a, b = np.broadcast_arrays(np.asarray(x1, dtype=np.float64) / L1, np.asarray(x2, dtype=np.float64) / L2)
    if np.isnan(a).any():
        raise ParameterError("x1 must not be NaN (no region contains it)")
    if np.isnan(b).any():
        raise ParameterError("x2 must not be NaN (no region contains it)")
    return a, b


def _labels(a: NDArray, b: NDArray) -> NDArray[np.int64]:
    inner_a = np.abs(a) <= 1.0
    inner_b = np.abs(b) <= 1.0
    conds = [
        inner_a & inner_b & (a >= np.abs(b)),
        inner_a & inner_b & (b >= np.abs(a)),
        inner_a & inner_b & (-a >= np.abs(b)),
        inner_a & inner_b,
        (a > 1.0) & inner_b,
        (a > 1.0) & (b > 1.0),
        (b > 1.0) & inner_a,
        (a < -1.0) & (b > 1.0),
        (a < -1.0) & inner_b,
        (a < -1.0) & (b < -1.0),
        (b < -1.0) & inner_a,
        (a > 1.0) & (b < -1.0),
    ]
    return np.select(conds, list(REGION_LABELS), default=0).astype(np.int64)


def regions(x1: ArrayLike, L1: float, x2: ArrayLike, L2: float) -> NDArray[np.int64]:
    """Region label of every input pair, vectorised; see the module docstring for ties.

    Parameters
    ----------
    x1, x2 : float or array_like
        The scaled inputs [V] (broadcast together).
    L1, L2 : float
        Their ramp half-widths [V], > 0.

    Returns
    -------
    ndarray of int
        The labels 1..12 (IC1..IC12), the broadcast shape.

    Raises
    ------
    ParameterError
        If a half-width is not finite and > 0, or an input is NaN.
    """
    a, b = _normalised(x1, L1, x2, L2)
    return _labels(a, b)


def region_of(x1: float, L1: float, x2: float, L2: float) -> int:
    """Region label of one input pair (errors as :func:`regions`).

    Parameters
    ----------
    x1, L1, x2, L2 : float
        As :func:`regions`, the inputs scalars.

    Returns
    -------
    int
        The label 1..12 (IC1..IC12).
    """
    return int(regions(float(x1), L1, float(x2), L2))


def closed_form_memberships(x1: ArrayLike, L1: float, x2: ArrayLike, L2: float) -> NDArray[np.float64]:
    """Rule strengths from the region table (our Table 4.1); errors as :func:`regions`.

    Parameters
    ----------
    x1, L1, x2, L2
        As :func:`regions`.

    Returns
    -------
    ndarray
        mu_1..mu_4, shape (4, broadcast shape).
    """
    a, b = _normalised(x1, L1, x2, L2)
    lab = _labels(a, b)
    n1, p1, n2, p2 = (1.0 - a) / 2.0, (1.0 + a) / 2.0, (1.0 - b) / 2.0, (1.0 + b) / 2.0
    z, o = np.zeros_like(a), np.ones_like(a)
    table = {
        1: (n1, n1, n2, p2),
        2: (n2, n1, n2, p1),
        3: (n2, p2, p1, p1),
        4: (n1, p2, p1, p2),
        5: (z, z, n2, p2),
        6: (z, z, z, o),
        7: (z, n1, z, p1),
        8: (z, o, z, z),
        9: (n2, p2, z, z),
        10: (o, z, z, z),
        11: (n1, z, p1, z),
        12: (z, z, o, z),
    }
    out = np.zeros((4, *a.shape))
    for k, row in table.items():
        sel = lab == k
        for r in range(4):
            out[r][sel] = row[r][sel]
    return out


def closed_form(x1: ArrayLike, L1: float, x2: ArrayLike, L2: float, H: float) -> NDArray[np.float64] | float:
    """The thesis map F from its per-region closed form (module docstring table).

    Parameters
    ----------
    x1, L1, x2, L2
        As :func:`regions`.
    H : float
        The output singleton [V], >= 0.

    Returns
    -------
    ndarray or float
        F [V], the broadcast shape; a float for scalar inputs.

    Raises
    ------
    ParameterError
        As :func:`regions`, or if ``H`` is negative.
    """
    H = check_nonnegative("H", H)
    a, b = _normalised(x1, L1, x2, L2)
    lab = _labels(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        vals = [
            H * (a + b) / (2.0 * (2.0 - a)),
            H * (a + b) / (2.0 * (2.0 - b)),
            H * (a + b) / (2.0 * (2.0 + a)),
            H * (a + b) / (2.0 * (2.0 + b)),
            H * (1.0 + b) / 2.0,
            np.full_like(a, H),
            H * (1.0 + a) / 2.0,
            np.zeros_like(a),
            -H * (1.0 - b) / 2.0,
            np.full_like(a, -H),
            -H * (1.0 - a) / 2.0,
            np.zeros_like(a),
        ]
    out = np.select([lab == k for k in REGION_LABELS], vals)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class MapGains:
    """Exact slopes and bounds of F(x1, L1; x2, L2; H) (units: output unit per input unit).

    Attributes
    ----------
    origin_slope : (float, float)
        (dF/dx1, dF/dx2) at 0 = (H/(4 L1), H/(4 L2)).
    max_slope : (float, float)
        sup |dF/dx_i| over the plane = (3H/(2 L1), 3H/(2 L2)).
    region_slopes : Mapping of int to (float, float)
        The sups in region k, by label.
    sector : (float, float)
        (H/(2 L1), H/(2 L2)), the tight coefficients of |F| <= c1 |x1| + c2 |x2| (and F (x1/L1 + x2/L2) >= 0).
    lipschitz : float
        2H, the tight constant of |F(x) - F(x')| <= lipschitz * max(|dx1|/L1, |dx2|/L2) [V].
    bound : float
        sup |F| = H [V].
    """

    origin_slope: tuple[float, float]
    max_slope: tuple[float, float]
    region_slopes: Mapping[int, tuple[float, float]]
    sector: tuple[float, float]
    lipschitz: float
    bound: float


def max_gains(L1: float, L2: float, H: float) -> MapGains:
    """Exact gains of the thesis map from the closed forms (derivation in the module docstring).

    Parameters
    ----------
    L1, L2, H
        As :func:`closed_form`.

    Returns
    -------
    MapGains
        The slopes and bounds.

    Raises
    ------
    ParameterError
        If a half-width is not finite and > 0 or ``H`` is negative.
    """
    L1 = check_positive("L1", L1)
    L2 = check_positive("L2", L2)
    H = check_nonnegative("H", H)
    s1, s2 = H / L1, H / L2
    slopes = {
        1: (1.5 * s1, 0.5 * s2),
        2: (0.5 * s1, 1.5 * s2),
        3: (1.5 * s1, 0.5 * s2),
        4: (0.5 * s1, 1.5 * s2),
        5: (0.0, 0.5 * s2),
        7: (0.5 * s1, 0.0),
        9: (0.0, 0.5 * s2),
        11: (0.5 * s1, 0.0),
        6: (0.0, 0.0),
        8: (0.0, 0.0),
        10: (0.0, 0.0),
        12: (0.0, 0.0),
    }
    slopes = {k: slopes[k] for k in REGION_LABELS}
    return MapGains(
        origin_slope=(0.25 * s1, 0.25 * s2),
        max_slope=(1.5 * s1, 1.5 * s2),
        region_slopes=MappingProxyType(slopes),
        sector=(0.5 * s1, 0.5 * s2),
        lipschitz=2.0 * H,
        bound=H,
    )


__all__ = [
    "REGION_DESCRIPTIONS",
    "REGION_LABELS",
    "MapGains",
    "closed_form",
    "closed_form_memberships",
    "max_gains",
    "region_of",
    "regions",
]
