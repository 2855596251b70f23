"""Interval arithmetic with first derivatives (forward mode), outward rounded: the enclosures of the task
certificate's one-tick map are built from it.

An AD interval of ``nd`` directions is a float array ``a`` of shape (2, 1 + nd): ``a[0]`` the lower and
``a[1]`` the upper ends, column 0 the value, columns 1..nd the partial derivatives with respect to the
``nd`` inputs. Evaluated on input intervals that form a box X, every operation returns intervals that contain
the value and the gradient of the exact (real-arithmetic) function at every point of X: the value by the
inclusion property of interval arithmetic, the gradient by the same applied to the chain and product rules.

Rounding. Every computed end is pushed outward by :func:`down` / :func:`up`: a correctly rounded +, -, *, /
(IEEE 754) is within half an ulp (at most 2^-53 |r|) of the exact result, and the push moves it by at least
2^-51 |r| (minus the push's own half-ulp rounding) plus 2^-1000 (underflow), so the exact result lies inside.
``math.cos`` and ``math.sin`` are taken to be within one ulp of the exact value (glibc's documented bound for
these functions in double precision); their results are pushed by 2^-49 |r| + 2^-1000 and clamped to [-1, 1].
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

REL = 2.0**-51
"""Relative outward push of every rounded end (four half-ulps)."""
REL_TRIG = 2.0**-49
"""Relative outward push of cos and sin (their libm error of one ulp, and more)."""
TINY = 2.0**-1000
"""Absolute outward push (covers underflow to subnormals)."""


@nb.njit(cache=True, inline="always")
def down(x: float) -> float:
    """A float <= every real within half an ulp of ``x`` (the exact value of a correctly rounded result x).

    Parameters
    ----------
    x : float
        A correctly rounded result.

    Returns
    -------
    float
        x pushed down by :data:`REL` relative and :data:`TINY` absolute.
    """
    return x - abs(x) * REL - TINY


@nb.njit(cache=True, inline="always")
def up(x: float) -> float:
    """A float >= every real within half an ulp of ``x``: the upper twin of :func:`down`.

    Parameters
    ----------
    x : float
        A correctly rounded result, as for :func:`down`.

    Returns
    -------
    float
        x pushed up by the same amount.
    """
    return x + abs(x) * REL + TINY


@nb.njit(cache=True, inline="always")
def imul(alo: float, ahi: float, blo: float, bhi: float) -> tuple[float, float]:
    """Outward-rounded product of two scalar intervals.

    Parameters
    ----------
    alo, ahi : float
        The first interval's ends.
    blo, bhi : float
        The second's.

    Returns
    -------
    lo, hi : float
        An interval containing a b for every a in [alo, ahi], b in [blo, bhi].
    """
    p1, p2, p3, p4 = alo * blo, alo * bhi, ahi * blo, ahi * bhi
    return down(min(min(p1, p2), min(p3, p4))), up(max(max(p1, p2), max(p3, p4)))


@nb.njit(cache=True)
def variables(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The inputs as AD intervals, the start of an enclosure over the box [lo, hi].

    Parameters
    ----------
    lo, hi : ndarray
        (n,) the box's ends, in the inputs' own units.

    Returns
    -------
    ndarray
        (n, 2, 1 + n): input k with value [lo_k, hi_k] and gradient e_k (exactly).
    """
    n = lo.shape[0]
    out = np.zeros((n, 2, 1 + n))
    for k in range(n):
        out[k, 0, 0] = lo[k]
        out[k, 1, 0] = hi[k]
        out[k, 0, 1 + k] = 1.0
        out[k, 1, 1 + k] = 1.0
    return out


@nb.njit(cache=True)
def const(c: float, m: int) -> np.ndarray:
    """The exact float constant ``c`` as an AD interval (zero gradient).

    Parameters
    ----------
    c : float
        The constant, taken as exact.
    m : int
        Columns, 1 + the number of directions nd.

    Returns
    -------
    ndarray
        (2, m) with value [c, c].
    """
    out = np.zeros((2, m))
    out[0, 0] = c
    out[1, 0] = c
    return out


@nb.njit(cache=True)
def add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a + b.

    Parameters
    ----------
    a, b : ndarray
        AD intervals (2, 1 + nd) over the same directions (module docstring).

    Returns
    -------
    ndarray
        (2, 1 + nd) an enclosure of the sum's value and gradient.
    """
    out = np.empty_like(a)
    for k in range(a.shape[1]):
        out[0, k] = down(a[0, k] + b[0, k])
        out[1, k] = up(a[1, k] + b[1, k])
    return out


@nb.njit(cache=True)
def sub(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a - b.

    Parameters
    ----------
    a, b : ndarray
        As :func:`add` (the difference pairs a's lower end with b's upper, and a's upper with b's lower).

    Returns
    -------
    ndarray
        The difference, enclosed.
    """
    out = np.empty_like(a)
    for k in range(a.shape[1]):
        out[0, k] = down(a[0, k] - b[1, k])
        out[1, k] = up(a[1, k] - b[0, k])
    return out


@nb.njit(cache=True)
def scale(a: np.ndarray, c: float) -> np.ndarray:
    """c a for a float constant c (exact as given).

    Parameters
    ----------
    a : ndarray
        An AD interval (2, 1 + nd).
    c : float
        The factor.

    Returns
    -------
    ndarray
        The product, value and gradient scaled.
    """
    out = np.empty_like(a)
    for k in range(a.shape[1]):
        lo, hi = imul(a[0, k], a[1, k], c, c)
        out[0, k] = lo
        out[1, k] = hi
    return out


@nb.njit(cache=True)
def shift(a: np.ndarray, c: float) -> np.ndarray:
    """a + c for a float constant c (the gradient unchanged).

    Parameters
    ----------
    a : ndarray
        As :func:`scale`.
    c : float
        The offset.

    Returns
    -------
    ndarray
        The shifted interval.
    """
    out = a.copy()
    out[0, 0] = down(a[0, 0] + c)
    out[1, 0] = up(a[1, 0] + c)
    return out


@nb.njit(cache=True)
def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a b (product rule: (ab)' in a' [b] + [a] b').

    Parameters
    ----------
    a, b : ndarray
        As :func:`add`; a variable that occurs in both widens the enclosure (the correlation is lost).

    Returns
    -------
    ndarray
        An enclosure of the product and its gradient.
    """
    out = np.empty_like(a)
    lo, hi = imul(a[0, 0], a[1, 0], b[0, 0], b[1, 0])
    out[0, 0] = lo
    out[1, 0] = hi
    for k in range(1, a.shape[1]):
        l1, h1 = imul(a[0, 0], a[1, 0], b[0, k], b[1, k])
        l2, h2 = imul(a[0, k], a[1, k], b[0, 0], b[1, 0])
        out[0, k] = down(l1 + l2)
        out[1, k] = up(h1 + h2)
    return out


@nb.njit(cache=True)
def sqr(a: np.ndarray) -> np.ndarray:
    """a^2 (the value's square is >= 0; the derivative 2 a a').

    Parameters
    ----------
    a : ndarray
        An AD interval; a single use, so tighter than ``mul(a, a)``.

    Returns
    -------
    ndarray
        The square, enclosed.
    """
    lo, hi = a[0, 0], a[1, 0]
    if lo >= 0.0:
        slo, shi = down(lo * lo), up(hi * hi)
    elif hi <= 0.0:
        slo, shi = down(hi * hi), up(lo * lo)
    else:
        slo, shi = 0.0, up(max(lo * lo, hi * hi))
    out = np.empty_like(a)
    out[0, 0] = max(slo, 0.0)
    out[1, 0] = shi
    for k in range(1, a.shape[1]):
        l1, h1 = imul(lo, hi, a[0, k], a[1, k])
        out[0, k] = down(2.0 * l1)
        out[1, k] = up(2.0 * h1)
    return out


@nb.njit(cache=True)
def inv(a: np.ndarray) -> np.ndarray:
    """1 / a for a value interval of one sign; the derivative -a' / a^2.

    Parameters
    ----------
    a : ndarray
        An AD interval (2, 1 + nd).

    Returns
    -------
    ndarray
        The reciprocal, enclosed; all NaN when a's value interval contains 0 (NaN fails every later check).
    """
    lo, hi = a[0, 0], a[1, 0]
    out = np.empty_like(a)
    if lo <= 0.0 <= hi:
        out[:] = np.nan
        return out
    ilo, ihi = down(1.0 / hi), up(1.0 / lo)
    out[0, 0] = ilo
    out[1, 0] = ihi
    q = np.zeros((2, 1))
    q[0, 0], q[1, 0] = ilo, ihi
    s = sqr(q)
    for k in range(1, a.shape[1]):
        l1, h1 = imul(s[0, 0], s[1, 0], a[0, k], a[1, k])
        out[0, k] = -h1
        out[1, k] = -l1
    return out


@nb.njit(cache=True)
def _cos_range(lo: float, hi: float) -> tuple[float, float]:
    """Enclosure of cos over [lo, hi] (the endpoints and any multiple of pi inside)."""
    if not (hi - lo < 3.0):
        return -1.0, 1.0
    c1, c2 = math.cos(lo), math.cos(hi)
    clo, chi = min(c1, c2), max(c1, c2)
    clo = clo - abs(clo) * REL_TRIG - TINY
    chi = chi + abs(chi) * REL_TRIG + TINY
    k0 = math.ceil(lo / math.pi - 1e-12)
    k1 = math.floor(hi / math.pi + 1e-12)
    for k in range(k0 - 1, k1 + 2):  # generous: any k*pi that may lie in the interval (pi is not exact)
        if k * math.pi >= lo - 1e-9 and k * math.pi <= hi + 1e-9:
            if k % 2 == 0:
                chi = 1.0
            else:
                clo = -1.0
    return max(clo, -1.0), min(chi, 1.0)


@nb.njit(cache=True)
def cos_sin(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cos a, sin a) with derivatives (-sin a a', cos a a').

    Parameters
    ----------
    a : ndarray
        An AD interval of an angle [rad].

    Returns
    -------
    cos, sin : ndarray
        Enclosures within [-1, 1] that take in every extremum inside a's range (module docstring, Rounding).
    """
    lo, hi = a[0, 0], a[1, 0]
    clo, chi = _cos_range(lo, hi)
    # sin x = cos(x - pi/2); x - pi/2 in floats (pi/2 rounded, the difference rounded) is widened first
    d = (abs(lo) + abs(hi) + 4.0) * 2.0**-52
    slo, shi = _cos_range(lo - 0.5 * math.pi - d, hi - 0.5 * math.pi + d)
    c = np.empty_like(a)
    s = np.empty_like(a)
    c[0, 0], c[1, 0] = clo, chi
    s[0, 0], s[1, 0] = slo, shi
    for k in range(1, a.shape[1]):
        l1, h1 = imul(slo, shi, a[0, k], a[1, k])
        c[0, k], c[1, k] = -h1, -l1
        l2, h2 = imul(clo, chi, a[0, k], a[1, k])
        s[0, k], s[1, k] = l2, h2
    return c, s


__all__ = [
    "REL",
    "REL_TRIG",
    "TINY",
    "add",
    "const",
    "cos_sin",
    "down",
    "imul",
    "inv",
    "mul",
    "scale",
    "shift",
    "sqr",
    "sub",
    "up",
    "variables",
]
