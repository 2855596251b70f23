"""The arm as a linear parameter-varying (LPV) plant for the set-point certificate: the inverse inertia
N = M^-1(q2, payload) enclosed in a box of its three entries, the exact ZOH at the box's eight corners, and
rigorous bounds on everything the corners leave out (see :mod:`scara_gym.stability.setpoint.certify`, method 'lpv').

The continuous plant in error coordinates is q~'' = N (K_M v - B q~' - c(q, q') - d) (SI: rad, rad/s, V,
N m), affine in (n11, n12, n22) for a frozen N. :func:`inertia_box` bounds the entries of N over q2 in a
band and the payload in a range (a grid plus a Lipschitz bound: rigorous); :func:`lpv_plant` gives the ZOH
(A_d, B_d) at the corners and the bound ``delta_zoh`` on the deviation of the true ZOH at any N of the box
from the multilinear interpolation of the corners (a convex combination), and the one-tick bounds on the
acceleration the frozen-inertia ZOH does not model: the motion of q2 within the tick, the Coriolis and
centrifugal term and the load torque.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from scara_gym.errors import ParameterError
from scara_gym.params import DEG, ArmParams
from scara_gym.stability.circle.plant import zoh_matrices
from scara_gym.stability.setpoint.ldi import corners

_DM_DC = np.array([[2.0, 1.0], [1.0, 0.0]])
"""dM / d(r cos q2): M = M0 + r cos q2 [[2, 1], [1, 0]]."""
_NORM_DM_DC = 1.0 + math.sqrt(2.0)
"""||[[2, 1], [1, 0]]||_2."""


def _dM_dm_norm(arm: ArmParams) -> float:
    """||dM/dm||_2 [m^2] (M is affine in the payload m for fixed q2; the bound holds for every q2)."""
    l1, l2 = arm.l1, arm.l2
    return math.sqrt((l1 * l1 + l2 * l2 + 2 * l1 * l2) ** 2 + 2 * (l2 * l2 + l1 * l2) ** 2 + l2**4)


@dataclass(frozen=True, eq=False)
class InertiaBox:
    """Box of the entries (n11, n12, n22) of N = M^-1 over q2 in [q2_lo, q2_hi] deg and payload in [m_lo, m_hi] kg.

    Attributes
    ----------
    lo, hi : ndarray
        (3,) the entries' lower and upper bounds [1/(kg m^2)].
    n_norm : float
        Bound of ||N||_2 [1/(kg m^2)].
    dn_dq2 : float
        Bound of ||dN/dq2|| [1/(kg m^2 rad)].
    sin_max : float
        Bound of |sin q2| over the box.
    r_max : float
        The coupling inertia r over the box [kg m^2].
    q2_deg : tuple of float
        The box's q2 range [deg].
    payload : tuple of float
        The box's payload range [kg].
    """

    lo: np.ndarray
    hi: np.ndarray
    n_norm: float
    dn_dq2: float
    sin_max: float
    r_max: float
    q2_deg: tuple[float, float]
    payload: tuple[float, float]


def _sin_max(lo: float, hi: float) -> float:
    """max |sin q| for q in [lo, hi] rad."""
    if hi - lo >= math.pi:
        return 1.0
    k_lo, k_hi = math.ceil((lo - math.pi / 2) / math.pi), math.floor((hi - math.pi / 2) / math.pi)
    if k_hi >= k_lo:
        return 1.0
    return max(abs(math.sin(lo)), abs(math.sin(hi)))


@functools.lru_cache(maxsize=256)
def inertia_box(
    arm: ArmParams, q2_lo: float, q2_hi: float, m_lo: float, m_hi: float, n_grid: int = 129, m_grid: int = 513
) -> InertiaBox:
    """Rigorous box of N's entries over q2 in [q2_lo, q2_hi] deg and payload in [m_lo, m_hi] kg.

    Each entry's range on an n_grid x m_grid grid of (q2, m), widened by the tensor-product interpolation
    bound h_q^2 / 8 sup|d2/dq2^2| + h_m^2 / 8 sup|d2/dm^2| (the bilinear interpolant of a cell lies between its
    nodes' values): with dN = -N dM N, d2N/dm^2 = 2 N M_m N M_m N (M is affine in m) and d2N/dq2^2 = 2 N M_q N
    M_q N - N M_qq N, ||M_q||, ||M_qq|| <= (1 + sqrt 2) r_max; ||N|| <= 1 / (min over the grid of
    lambda_min(M) - the cell's sup ||M - M(node)||) (Weyl).

    Parameters
    ----------
    arm : ArmParams
        The arm.
    q2_lo, q2_hi : float
        The range of q2 [deg].
    m_lo, m_hi : float
        The range of the payload [kg].
    n_grid, m_grid : int
        Grid points in q2 and in payload.

    Returns
    -------
    InertiaBox
        The enclosure (cached by the arguments).
    """
    if not (q2_lo <= q2_hi and 0.0 <= m_lo <= m_hi):
        raise ParameterError(
            f"inertia_box needs q2_lo <= q2_hi and 0 <= m_lo <= m_hi, got ({q2_lo}, {q2_hi}), ({m_lo}, {m_hi})"
        )
    qs = np.linspace(q2_lo, q2_hi, n_grid) * DEG
    ms = np.linspace(m_lo, m_hi, m_grid)
    r_max = arm.with_payload(m_hi).r
    hq = float(qs[1] - qs[0]) if n_grid > 1 else 0.0
    hm = float(ms[1] - ms[0]) if m_grid > 1 else 0.0
    Q, Mm = np.meshgrid(qs, ms, indexing="ij")
    l1, l2 = arm.l1, arm.l2
    p0 = arm.with_payload(0.0)
    J1 = p0.J1 + Mm * l1 * l1
    J2 = p0.J2 + Mm * l2 * l2
    r = p0.r + Mm * l1 * l2
    c2 = np.cos(Q)
    a = J1 + J2 + arm.J_M1 + 2 * r * c2
    b = J2 + r * c2
    d = J2 + arm.J_M2
    det = a * d - b * b
    ent = np.stack([d / det, -b / det, a / det], axis=-1).reshape(-1, 3)
    lam = 0.5 * (a + d) - np.sqrt(0.25 * (a - d) ** 2 + b * b)
    dM_cell = _NORM_DM_DC * r_max * 0.5 * hq + _dM_dm_norm(arm) * 0.5 * hm
    lam_lo = float(lam.min()) - dM_cell
    if lam_lo <= 0:
        raise ParameterError(
            f"the inertia over q2 in [{q2_lo:g}, {q2_hi:g}] deg and payload [{m_lo:g}, {m_hi:g}] kg cannot be bounded "
            f"on a {n_grid} x {m_grid} grid: narrow the set-point band or the payload range"
        )
    n_norm = 1.0 / lam_lo
    mq = _NORM_DM_DC * r_max
    d2q = 2.0 * n_norm**3 * mq * mq + n_norm**2 * mq
    d2m = 2.0 * n_norm**3 * _dM_dm_norm(arm) ** 2
    pad = hq * hq / 8.0 * d2q + hm * hm / 8.0 * d2m
    sin_max = _sin_max(q2_lo * DEG, q2_hi * DEG)
    return InertiaBox(
        lo=ent.min(axis=0) - pad,
        hi=ent.max(axis=0) + pad,
        n_norm=n_norm,
        dn_dq2=n_norm * n_norm * _NORM_DM_DC * r_max * sin_max,
        sin_max=sin_max,
        r_max=r_max,
        q2_deg=(q2_lo, q2_hi),
        payload=(m_lo, m_hi),
    )


@dataclass(frozen=True, eq=False)
class LPVPlant:
    """ZOH of the frozen-inertia plant at the corners of an :class:`InertiaBox`.

    Attributes
    ----------
    A : ndarray
        (8, 4, 4) the corners' discrete state matrices.
    B : ndarray
        (8, 4, 2) the corners' discrete input matrices [rad/V, rad/s/V].
    N : ndarray
        The corners' inverse inertia entries [1/(kg m^2)].
    delta_zoh : float
        Bound of ||[A_d, B_d](N) - sum_i lambda_i(N) [A_d, B_d](N_i)||_2 over the box (lambda: the multilinear
        weights, a convex combination).
    box : InertiaBox
        The enclosure.
    """

    A: np.ndarray
    B: np.ndarray
    N: np.ndarray
    delta_zoh: float
    box: InertiaBox


def _continuous(arm: ArmParams, N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    Ac = np.zeros((4, 4))
    Ac[0, 2] = Ac[1, 3] = 1.0
    Ac[2:, 2:] = -N @ np.diag([arm.B_M1, arm.B_M2])
    Bc = np.zeros((4, 2))
    Bc[2:] = N @ np.diag([arm.K_M1, arm.K_M2])
    return Ac, Bc


@functools.lru_cache(maxsize=256)
def lpv_plant(arm: ArmParams, box: InertiaBox, T: float) -> LPVPlant:
    """Corner ZOHs of ``box`` and the interpolation remainder (module docstring).

    The remainder of multilinear interpolation of f(n) on a box is at most sum_k h_k^2 / 8 sup ||d^2 f /
    dn_k^2||; f = the [A_d, B_d] block of exp(X(n)), X = T [[Ac, Bc], [0, 0]] affine in n with dX/dn_k = Y_k,
    and ||d^2/ds^2 exp(X + s Y)|| <= ||Y||^2 exp(sup ||X||).

    Parameters
    ----------
    arm : ArmParams
        The arm.
    box : InertiaBox
        The enclosure.
    T : float
        Sample time [s].

    Returns
    -------
    LPVPlant
        The corners' ZOHs and the remainder (cached by the arguments).
    """
    As, Bs, Ns = [], [], []
    Kd = np.diag([arm.K_M1, arm.K_M2])
    Bm = np.diag([arm.B_M1, arm.B_M2])
    for n11, n12, n22 in corners([(box.lo[0], box.hi[0]), (box.lo[1], box.hi[1]), (box.lo[2], box.hi[2])]):
        N = np.array([[n11, n12], [n12, n22]])
        Ac, Bc = _continuous(arm, N)
        A, B = zoh_matrices(Ac, Bc, T)
        As.append(A)
        Bs.append(B)
        Ns.append(N)
    BK = np.hstack([-Bm, Kd])
    basis = (np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0, 0.0], [0.0, 1.0]]))
    n_abs = np.maximum(np.abs(box.lo), np.abs(box.hi))
    n_sup = float(np.linalg.norm(np.array([[n_abs[0], n_abs[1]], [n_abs[1], n_abs[2]]]), 2))  # ||N|| <= || |N| ||
    x_sup = T * (1.0 + n_sup * float(np.linalg.norm(BK, 2)))
    rem = 0.0
    for k, Ek in enumerate(basis):
        y = T * float(np.linalg.norm(Ek @ BK, 2))
        h = box.hi[k] - box.lo[k]
        rem += h * h / 8.0 * y * y
    return LPVPlant(A=np.array(As), B=np.array(Bs), N=np.array(Ns), delta_zoh=rem * math.exp(x_sup), box=box)


@dataclass(frozen=True)
class TickBounds:
    """The acceleration the frozen-inertia ZOH leaves out within one tick, bounded per unit of the state:
    sup_s ||a(s)|| <= a_w ||q~'(n)|| + a_v ||v(n)|| + a_d ||d(n)|| [rad/s^2].

    Attributes
    ----------
    a_w : float
        Per unit of ||q~'(n)|| [1/s].
    a_v : float
        Per unit of ||v(n)|| [rad/s^2/V].
    a_d : float
        Per unit of ||d(n)|| [rad/s^2/(N m)].
    g_q : float
        The next state's angles move by at most g_q sup||a|| [s^2].
    g_w : float
        The next state's rates move by at most g_w sup||a|| [s].
    zoh : float
        delta_zoh: adds delta_zoh (||q~'|| + ||v||) (+ delta_zoh ||K_M^-1 d||) to both.
    k_coriolis : float
        k_C, the Coriolis term's bound per unit of ||q~'|| [1/s].
    dn_tick : float
        Bound of ||N(s) - N0|| within a tick [1/(kg m^2)].
    dw_tick : float
        The speeds' growth within a tick [rad/s].
    """

    a_w: float
    a_v: float
    a_d: float
    g_q: float
    g_w: float
    zoh: float
    k_coriolis: float
    dn_tick: float
    dw_tick: float


def tick_bounds(
    arm: ArmParams, plant: LPVPlant, w_max_deg_s: tuple[float, float], v_max: float, d_max: float, T: float
) -> TickBounds | str:
    """:class:`TickBounds` for joint speeds up to ``w_max_deg_s`` at the ticks, |v| <= ``v_max`` and loads
    ||d|| <= ``d_max`` (or why none exist).

    With N0 = N(q2(nT)) frozen over the tick, the true acceleration differs by a(s) = (N(s) - N0)(K_M v - B
    q~'(s) - d) - N(s) c(s), ||N(s) - N0|| <= dn = T w2 sup||dN/dq2||, ||c|| <= k_C ||q~'|| with k_C = r
    sup|sin q2| max(2 w1 + w2, w1) (c = r sin q2 [[0, -(2 w1 + w2)], [w1, 0]] q'; w: the speed bounds within
    the tick, the tick bounds plus the growth over one tick, found as a verified fixed point), and sup_s
    ||q~'(s)|| <= (||q~'(n)|| + T ||N|| (K ||v|| + ||d||)) / (1 - T ||N|| (B + k_C)) (Gronwall). Variation of
    constants then moves (q, q') by int_0^T exp(Ac (T - s)) [0; a(s)] ds: at most T^2/2 e^{T ||N|| B}
    sup||a|| in q and T e^{T ||N|| B} sup||a|| in q'.

    Parameters
    ----------
    arm : ArmParams
        The arm.
    plant : LPVPlant
        The LPV plant.
    w_max_deg_s : tuple of float
        The joint speeds' bounds at the ticks [deg/s].
    v_max : float
        Bound of |v| [V].
    d_max : float
        Bound of the load ||d|| [N m].
    T : float
        Sample time [s].

    Returns
    -------
    TickBounds or str
        The bounds, or why none exist (the Gronwall factor or the fixed point fails), in words.
    """
    box = plant.box
    n = box.n_norm
    kB = max(arm.B_M1, arm.B_M2)
    kK = max(arm.K_M1, arm.K_M2)
    w = np.array(w_max_deg_s, dtype=float) * DEG

    def kc(wv: np.ndarray) -> float:
        return box.r_max * box.sin_max * max(2.0 * wv[0] + wv[1], wv[0])

    def growth(dw: float) -> float:  # the speed growth over one tick while |w_j(s)| <= w_j + dw
        wv = w + dw
        return T * n * (kK * v_max + d_max + (kB + kc(wv)) * float(np.linalg.norm(wv)))

    dw = 0.0
    for _ in range(20):
        dw = 1.01 * growth(dw) + 1e-12
    if not growth(dw) <= dw:
        return "the speed bound is too large for the one-tick bound of the speed growth"
    wt = w + dw  # |w_j(s)| <= wt_j within every tick (the bootstrap above is verified)
    kC = kc(wt)
    dn = T * float(wt[1]) * box.dn_dq2
    den = 1.0 - T * n * (kB + kC)
    if den <= 0:
        return "the speed bound is too large for the one-tick Gronwall bound"
    c_w = dn * kB + n * kC  # sup||a|| per unit sup||q~'(s)||
    a_w = c_w / den
    a_v = dn * kK + c_w * T * n * kK / den
    a_d = dn + c_w * T * n / den
    grow = math.exp(T * n * kB)
    return TickBounds(
        a_w=a_w,
        a_v=a_v,
        a_d=a_d,
        g_q=0.5 * T * T * grow,
        g_w=T * grow,
        zoh=plant.delta_zoh,
        k_coriolis=kC,
        dn_tick=dn,
        dw_tick=dw,
    )


__all__ = ["InertiaBox", "LPVPlant", "TickBounds", "inertia_box", "lpv_plant", "tick_bounds"]
