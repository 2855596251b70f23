"""Sound bounds on the thesis map's gradient over a box of inputs (the LDI behind the set-point certificate).

With a = x1/L1, b = x2/L2 the map is piecewise rational (:mod:`scara_gym.fuzzy.regions`). Its gradient
(dF/da, dF/db) on each piece, from the closed forms:

* inner square, |b| <= |a| <= 1 (IC1, IC3): (H (2 + b sgn a) / (2 (2 - |a|)^2), H / (2 (2 - |a|)));
* inner square, |a| <= |b| <= 1 (IC2, IC4): (H / (2 (2 - |b|)), H (2 + a sgn b) / (2 (2 - |b|)^2));
* strips |a| > 1, |b| <= 1 (IC5, IC9): (0, H/2); strips |b| > 1, |a| <= 1 (IC7, IC11): (H/2, 0);
* corners: (0, 0).

:func:`gradient_box` bounds each component over a box [a_lo, a_hi] x [b_lo, b_hi] by interval arithmetic on
every piece the box may touch (an over-approximation of the pieces is sound: it only widens the bound). The
union covers every Clarke gradient in the box (limits of neighbouring piece gradients, and their convex
hull), hence by Lebourg's mean-value theorem F(x) - F(x') = g . (x - x') with g in the box for any two points
x, x' of the box. The test compares the bound with finite differences of the jitted map on dense grids.
"""

from __future__ import annotations

import numpy as np

from scara_gym.errors import ParameterError, check_nonnegative


def _abs_range(lo: float, hi: float) -> tuple[float, float]:
    """Range of |x| for x in [lo, hi]."""
    if lo <= 0.0 <= hi:
        return 0.0, max(-lo, hi)
    return min(abs(lo), abs(hi)), max(abs(lo), abs(hi))


def _signed_other(dom_lo: float, dom_hi: float, lo: float, hi: float) -> tuple[float, float]:
    """Range of x * sgn(d) for x in [lo, hi] and d in [dom_lo, dom_hi] (d = 0 contributes both signs)."""
    out_lo, out_hi = np.inf, -np.inf
    if dom_hi >= 0.0:
        out_lo, out_hi = min(out_lo, lo), max(out_hi, hi)
    if dom_lo <= 0.0:
        out_lo, out_hi = min(out_lo, -hi), max(out_hi, -lo)
    return out_lo, out_hi


def _dominant_piece(
    H: float, d_lo: float, d_hi: float, o_lo: float, o_hi: float
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """Gradient ranges (along the dominant input, along the other) on the inner-square piece where
    |other| <= |dominant| <= 1, over the box; None when the box misses the piece."""
    al, ah = _abs_range(d_lo, d_hi)
    bl, _ = _abs_range(o_lo, o_hi)
    al, ah = max(al, bl), min(ah, 1.0)
    if al > ah:
        return None
    sl, sh = _signed_other(d_lo, d_hi, o_lo, o_hi)
    sl, sh = max(sl, -ah), min(sh, ah)  # |other| <= |dominant| <= ah on the piece
    dom = (H * (2.0 + sl) / (2.0 * (2.0 - al) ** 2), H * (2.0 + sh) / (2.0 * (2.0 - ah) ** 2))
    oth = (H / (2.0 * (2.0 - al)), H / (2.0 * (2.0 - ah)))
    return dom, oth


def gradient_box(
    H: float, a: tuple[float, float], b: tuple[float, float]
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Bounds ([lo, hi] of dF/da, [lo, hi] of dF/db) of the thesis map over the box a x b (normalised inputs
    a = x1/L1, b = x2/L2; multiply by 1/L_i for dF/dx_i). Sound: every (Clarke) gradient in the box lies in
    the product of the two intervals.

    Parameters
    ----------
    H : float
        The map's output scale [V], >= 0.
    a, b : tuple of float
        The box's intervals (lo <= hi) of the normalised inputs [-].

    Returns
    -------
    tuple of (float, float)
        ([lo, hi] of dF/da, [lo, hi] of dF/db) [V].

    Raises
    ------
    ParameterError
        If ``H`` is negative or an interval is not finite and ordered.
    """
    H = check_nonnegative("H", H)
    (a_lo, a_hi), (b_lo, b_hi) = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
    if not (a_lo <= a_hi and b_lo <= b_hi) or not np.isfinite([a_lo, a_hi, b_lo, b_hi]).all():
        raise ParameterError(f"gradient_box needs finite ordered intervals, got a={a}, b={b}")
    ga, gb = [np.inf, -np.inf], [np.inf, -np.inf]

    def add(da: tuple[float, float], db: tuple[float, float]) -> None:
        ga[0], ga[1] = min(ga[0], da[0]), max(ga[1], da[1])
        gb[0], gb[1] = min(gb[0], db[0]), max(gb[1], db[1])

    pa = _dominant_piece(H, a_lo, a_hi, b_lo, b_hi)
    if pa is not None:
        add(pa[0], pa[1])
    pb = _dominant_piece(H, b_lo, b_hi, a_lo, a_hi)
    if pb is not None:
        add(pb[1], pb[0])
    a_out, b_out = a_lo < -1.0 or a_hi > 1.0, b_lo < -1.0 or b_hi > 1.0
    a_in, b_in = a_lo <= 1.0 and a_hi >= -1.0, b_lo <= 1.0 and b_hi >= -1.0
    if a_out and b_in:
        add((0.0, 0.0), (H / 2.0, H / 2.0))
    if b_out and a_in:
        add((H / 2.0, H / 2.0), (0.0, 0.0))
    if a_out and b_out:
        add((0.0, 0.0), (0.0, 0.0))
    return (float(ga[0]), float(ga[1])), (float(gb[0]), float(gb[1]))


__all__ = ["gradient_box"]
