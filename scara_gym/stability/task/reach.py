"""The reach step of the task certificate: a verified enclosure of every trajectory of a task cell, tick by
tick, as a zonotope of the loop's state (docs/stability/task.md has the proof).

State (11): X = (q1, q2 [rad], q1', q2' [rad/s], u_I1(n-1), u_I2(n-1) [V], y1(n-1), y2(n-1) [deg], m [kg],
th1, th2 [deg]), the payload m and the set point's deviation th from the cell's centre constant states: the set
point of a tick is sp(n) = sp_c(n) + w(n) th, with sp_c the centre task's and w(n) = 1 for a hold, the profile's
shape in [0, 1] for a move (whose goal is the uncertain one). sp is affine in th exactly; the kernel's own
rounding of start + (goal - start) shape is boxed with the law's.

The controller memory e(n-1) is not a state: ``law_step`` stores e(n-1) =
sp(n-1) - y(n-1), so e(n-1) = sp(n-1) - y(n-1) at every tick (sp(-1) = the start, the memory at the start's
equilibrium: e(-1) = 0, y(-1) = start, u_I(-1) = u_PD(start) = K3 start).

One tick n of the kernel (:func:`scara_gym.kernel.advance`, :func:`scara_gym.controllers.law_step`, linear
I-PD, no anti-windup, no noise or quantisation, no load), in real arithmetic:

1. y = q / DEG, e = sp(n) - y, De = e - e(n-1) = Dsp(n) - (y - y(n-1)), Dy = y - y(n-1);
   u_I = u_I(n-1) + K1 e - K2 De, u_PD = K3 y + K4 Dy, raw = u_I - u_PD: all affine in X (exact images).
2. v = sat(raw): exact where the cell's raw range lies inside [-v_sat, v_sat] or beyond one end; where it
   straddles an end, sat(raw) = lambda raw + mu + delta eps with the chord slope lambda in [0, 1] and |eps| <= 1
   a new generator (the error of a piecewise-linear function against a line is extreme at its breakpoints).
3. The arm: the RK4 map f of :mod:`.arm` on u = (p, m), p = (q, q', v). Mean-value form in two parts:
   f(p, m) = f(p, m_c) + g(p, m~) (m - m_c) (the mean value theorem in m alone, g = df/dm over the whole box)
   and f(p, m_c) = f(c) + J(xi)(p - p_c) (each row's J(xi) in the interval Jacobian over the box of p with the
   payload at its centre m_c). So f(u) lies in the zonotope with centre mid f(c), generators [J_mid, g_mid] G_u
   and the box rad f(c) + rad[J] r_p + rad[g] r_m (r: the box's half-widths): the payload's product with the
   voltage is counted once, in g's range, not again in the voltage columns.
4. The memory (u_I, y) is affine in X; rounding of every float product is boxed (:mod:`.zonotope`); when the
   generators exceed ``max_gen`` the smallest are enclosed by a parallelotope (:func:`.zonotope.reduce`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from scara_gym.controllers import FuzzyIPDConstants, IPDGains, JointLaw
from scara_gym.controllers import LawColumn as C
from scara_gym.fuzzy.thesis import thesis_map
from scara_gym.params import DEG
from scara_gym.stability.setpoint.slopes import gradient_box
from scara_gym.stability.task.arm import arm_enclosure
from scara_gym.stability.task.zonotope import U52, Zonotope, affine, gamma, matmul_err, outward, reduce, with_box

RAD2DEG = 1.0 / DEG
"""Degrees per radian."""
N_X = 11
"""State of the enclosure: q1, q2, q1', q2', u_I1, u_I2, y1(n-1), y2(n-1), payload, th1, th2 (module docstring)."""
XQ, XW, XU, XY, XM, XS = 0, 2, 4, 6, 8, 9
"""Offsets of q, q', u_I(n-1), y(n-1), the payload and the set point's deviation in the enclosure's state."""
GROWTH_LIMITS = np.array(
    [30.0 * DEG, 30.0 * DEG, 600.0 * DEG, 600.0 * DEG, 200.0, 200.0, 30.0, 30.0, math.inf, math.inf, math.inf]
)
"""Half-widths [rad, rad/s, V, deg] beyond which an enclosure is declared blown up (the cell is then split)."""


@dataclass
class ReachResult:
    """The enclosure of one cell, the answer of :func:`enclose`.

    Attributes
    ----------
    ok : bool
        It stayed within :data:`GROWTH_LIMITS` and finite to the end, or to the handoff when one was asked for.
    reason : str
        Why not, in words ("" when ok).
    ticks : int
        The tick the enclosure reached (where it stopped, blew up or handed over).
    lo, hi : ndarray
        (rows, :data:`N_X`) the interval hull of the state X (module docstring; [rad, rad/s, V, deg, kg, deg]),
        row i before the law of tick n0 + i (n0 the reach's first tick: 0 for a leaf of
        :func:`~scara_gym.stability.task.certify.certify_task`).
    handoff_tick : int or None
        The tick whose enclosure lies in the hold's ellipsoid (:class:`Handoff`), or None.
    handoff_norm : float
        The handoff test's bound (its P-norm bound on x~, or the ratio to the capture level of
        :class:`~scara_gym.stability.task.free_handoff.FreeHandoff`) at the passing test, or at the last tick when
        none passed; inf when the enclosure blew up or no test was asked for.
    max_gen : int
        The largest number of generators the zonotope had.
    straddle_ticks : int
        Joint-ticks at which the voltage's range straddled a saturation end (Lemma 2's chord enclosure).
    final : Zonotope or None
        The last tick's zonotope, from which a reach can continue; None when it blew up.
    """

    ok: bool
    reason: str
    ticks: int
    lo: np.ndarray = field(repr=False)
    hi: np.ndarray = field(repr=False)
    handoff_tick: int | None = None
    handoff_norm: float = math.inf
    max_gen: int = 0
    straddle_ticks: int = 0
    final: Zonotope | None = field(default=None, repr=False)


def _sat_enclosure(lo: float, hi: float, vs: float) -> tuple[float, float, float] | None:
    """(lambda, mu, delta) with sat(r) in lambda r + mu +/- delta on [lo, hi]; None when exact (no straddle)."""
    if lo >= -vs and hi <= vs:
        return None
    if lo >= vs:
        return 0.0, vs, 0.0
    if hi <= -vs:
        return 0.0, -vs, 0.0
    pts = [lo, hi] + [p for p in (-vs, vs) if lo < p < hi]

    def sat(r: float) -> float:
        return min(max(r, -vs), vs)

    lam = (sat(hi) - sat(lo)) / (hi - lo)
    lam = min(max(lam, 0.0), 1.0)
    errs = [sat(p) - lam * p for p in pts]
    mu = 0.5 * (max(errs) + min(errs))
    delta = 0.5 * (max(errs) - min(errs))
    big = max(abs(p) for p in pts) + vs
    delta = delta + 8 * U52 * big + 1e-300  # the rounding of lam * p, the errors and mu
    return lam, mu, delta


MAP_ROUNDING = 256 * U52
"""Bound on the float thesis map's error relative to H: |fl(F) - F| <= MAP_ROUNDING |H| (its value is a ratio of
sums of at most four memberships, each a few correctly rounded operations from the inputs)."""


def equilibrium_ui(law: JointLaw, g: float) -> tuple[float, float]:
    """The integral memory at rest at a set point: u_PD(g, 0), K3 g for an I-PD, F(K3 g, L_y; 0, L_Dy; H_PD) for
    a fuzzy I-PD.

    Parameters
    ----------
    law : JointLaw
        The joint's law (IPDGains or FuzzyIPDConstants).
    g : float
        The set point [deg].

    Returns
    -------
    ui : float
        u_I* as a float [V].
    err : float
        A bound on its rounding [V].
    """
    if isinstance(law, FuzzyIPDConstants):
        c = law.packed()
        return float(thesis_map(c[C.K3] * g, c[C.LY], 0.0, c[C.LDY], c[C.HPD])), MAP_ROUNDING * abs(c[C.HPD]) * 2
    k3 = law.digital[2]
    return k3 * g, abs(k3 * g) * 2 * U52


def equilibrium_ui_box(law: JointLaw, g: float, h: float) -> tuple[float, float, float]:
    """The integral memory at rest at every set point of g +/- h, affine in the deviation th with a remainder:
    u_I*(g + th) in ui + slope th +/- err for |th| <= h (exact for an I-PD, K3 (g + th); the mean value form of
    the thesis map over the box for a fuzzy I-PD, Lemma 4').

    Parameters
    ----------
    law : JointLaw
        The joint's law (IPDGains or FuzzyIPDConstants).
    g : float
        The box's centre [deg].
    h : float
        Its half-width [deg], >= 0 (0: :func:`equilibrium_ui` at g, slope 0 for a fuzzy law).

    Returns
    -------
    ui : float
        u_I* at the centre, as a float [V].
    slope : float
        The affine part's slope [V/deg].
    err : float
        A bound on the remainder and on the rounding of ui and of slope th [V].
    """
    if not isinstance(law, FuzzyIPDConstants):
        k3 = law.digital[2]
        return k3 * g, k3, (abs(k3 * g) + abs(k3) * h) * 4 * U52
    ui, err = equilibrium_ui(law, g)
    if h == 0.0:
        return ui, 0.0, err
    c = law.packed()
    k3, ly, H = c[C.K3], c[C.LY], c[C.HPD]
    a0, a1 = sorted((k3 * (g - h) / ly, k3 * (g + h) / ly))
    (ga_lo, ga_hi), _ = gradient_box(H, (a0 - abs(a0) * 4 * U52, a1 + abs(a1) * 4 * U52), (0.0, 0.0))
    gm, gr = 0.5 * (ga_lo + ga_hi), 0.5 * (ga_hi - ga_lo) * (1.0 + 4 * U52)
    slope = gm * k3 / ly
    rem = gr * abs(k3) * h / ly + 8 * U52 * (abs(slope) * h + abs(gm) * abs(k3) * h / ly)
    return ui, slope, (err + rem) * (1.0 + 1e-12)


def _map_enclosure(
    z: Zonotope, rows: np.ndarray, offs: np.ndarray, errs: np.ndarray, H: float, L: tuple[float, float]
) -> tuple[np.ndarray, float, float]:
    """The thesis map F(x1, L1; x2, L2; H) of two affine functions x_i = rows[i] . X + offs[i] (with ``errs`` the
    offsets' rounding) over the zonotope, in mean-value form (Lebourg: F(x) = F(c) + g . (x - c) with g in the
    gradient box over the inputs' box, :func:`~scara_gym.stability.setpoint.slopes.gradient_box`): (the row of
    the linear part g_mid . (x - c) over X, its offset, the radius of the rest)."""
    a_rows = rows / np.array(L)[:, None]
    a_offs = offs / np.array(L)
    a_errs = (errs + np.abs(offs) * 2 * U52) / np.array(L) + np.abs(a_offs) * 2 * U52
    c, G, e = affine(a_rows, a_offs, z, a_errs)
    r = np.abs(G).sum(axis=1) * (1.0 + gamma(G.shape[1])) + e
    (ga_lo, ga_hi), (gb_lo, gb_hi) = gradient_box(H, (c[0] - r[0], c[0] + r[0]), (c[1] - r[1], c[1] + r[1]))
    gm = np.array([0.5 * (ga_lo + ga_hi), 0.5 * (gb_lo + gb_hi)])
    gr = np.array([0.5 * (ga_hi - ga_lo), 0.5 * (gb_hi - gb_lo)]) * (1.0 + 4 * U52)
    fc = float(thesis_map(c[0] * L[0], L[0], c[1] * L[1], L[1], H))
    row = gm @ a_rows
    off = fc + gm @ (a_offs - c)
    rem = float(gr @ r + np.abs(gm) @ e) + MAP_ROUNDING * abs(H) * 2
    rem += 8 * U52 * (abs(fc) + float(np.abs(gm) @ (np.abs(a_offs) + np.abs(c))) + float(np.abs(row).sum()))
    return row, off, rem * (1.0 + 1e-12)


def _fuzzy_rows(
    packed: np.ndarray, j: int, z: Zonotope, s: float, ds: float, w: float, dw: float, eb_sp: float
) -> tuple[np.ndarray, float, float, np.ndarray, float, float]:
    """The fuzzy law of joint j at one tick in mean-value form over the zonotope: (row, offset, remainder) of
    du_I = F(K1 e, L_e; s K2 De, L_De; H_I) and of u_PD = F(K3 y, L_y; K4 Dy, L_Dy; H_PD), e, De, Dy affine in X
    (Lemma 0), ``eb_sp`` the set points' rounding in e and De [deg]."""
    k1, k2, k3, k4 = packed[C.K1], packed[C.K2], packed[C.K3], packed[C.K4]
    sgn = packed[C.DESIGN]
    yv = np.zeros(N_X)
    yv[XQ + j] = RAD2DEG
    ev = -yv.copy()
    ev[XS + j] += w
    dev = -yv.copy()
    dev[XY + j] += 1.0
    dev[XS + j] += dw
    dyv = yv.copy()
    dyv[XY + j] -= 1.0
    rows_i = np.array([k1 * ev, sgn * k2 * dev])
    offs_i = np.array([k1 * s, sgn * k2 * ds])
    errs_i = np.array([abs(k1) * eb_sp, abs(k2) * 2 * eb_sp])
    ri, oi, remi = _map_enclosure(z, rows_i, offs_i, errs_i, packed[C.HI], (packed[C.LE], packed[C.LDE]))
    rows_p = np.array([k3 * yv, k4 * dyv])
    rp, op, remp = _map_enclosure(z, rows_p, np.zeros(2), np.zeros(2), packed[C.HPD], (packed[C.LY], packed[C.LDY]))
    return ri, oi, remi, rp, op, remp


def initial_zonotope(
    start_deg: tuple[float, float],
    offset_deg: tuple[tuple[float, float], tuple[float, float]],
    payload: tuple[float, float],
    laws: tuple[JointLaw, JointLaw],
    box_hw_deg: tuple[float, float] = (0.0, 0.0),
    hold: bool = True,
) -> Zonotope:
    """The cell's initial set Z_0 (docs/stability/task.md, Theorem A): q = (start + offset) DEG at rest, the
    memory at the start's equilibrium; with a box of set points, th in +/- ``box_hw_deg``: for a hold the start
    moves with it (q, y(-1) and u_I(-1) = K3 start on one generator per joint), for a move only the goal does (th
    alone).

    Parameters
    ----------
    start_deg : tuple of float
        The start per joint [deg].
    offset_deg : tuple of (float, float)
        The initial offset's range (lo, hi) per joint [deg].
    payload : tuple of float
        The payload range (lo, hi) [kg].
    laws : tuple of JointLaw
        The joint laws (their u_I at the start's equilibrium, :func:`equilibrium_ui`).
    box_hw_deg : tuple of float
        The half-width of the box of set points per joint [deg] (0: a point).
    hold : bool
        The cell is a hold (the start is the set point) rather than a move.

    Returns
    -------
    Zonotope
        Z_0 in the state of :data:`N_X`, widened by the rounding of (start + offset) DEG and of the memory.
    """
    c = np.zeros(N_X)
    r = np.zeros(N_X)
    G = np.zeros((N_X, 2))
    for j in (0, 1):
        h = float(box_hw_deg[j])
        lo, hi = (start_deg[j] + offset_deg[j][0]) * DEG, (start_deg[j] + offset_deg[j][1]) * DEG
        big = abs(start_deg[j]) + h + max(abs(offset_deg[j][0]), abs(offset_deg[j][1]))
        c[XQ + j] = 0.5 * (lo + hi)
        r[XQ + j] = 0.5 * (hi - lo) + (abs(lo) + abs(hi)) * 4 * U52 + big * DEG * 8 * U52 + 1e-300
        # the memory at the start's equilibrium, u_I* affine in th (the start moves with th only for a hold)
        c[XU + j], k3, r[XU + j] = equilibrium_ui_box(laws[j], start_deg[j], h if hold else 0.0)
        c[XY + j] = start_deg[j]
        G[XS + j, j] = h
        if hold:
            G[XQ + j, j] = h * DEG
            G[XU + j, j] = k3 * h
            G[XY + j, j] = h
    c[XM] = 0.5 * (payload[0] + payload[1])
    r[XM] = 0.5 * (payload[1] - payload[0]) + abs(c[XM]) * 4 * U52
    G = G[:, np.any(G != 0.0, axis=0)]
    return with_box(c, G * (1.0 + 4 * U52), r)


class Handoff(Protocol):
    """A test of the handoff: :meth:`bound` of the enclosure's zonotope, compared with the reach's
    ``handoff_level`` (docs/stability/task.md, Lemma 7)."""

    def bound(self, z: Zonotope) -> float:
        """An upper bound of the hold's norm over the zonotope (or a ratio to its capture level).

        Parameters
        ----------
        z : Zonotope
            The enclosure of the reach's state X (:data:`N_X`) at a tick after the reference has reached the goal.

        Returns
        -------
        float
            The bound; every task whose state lies in ``z`` has the hold's norm at most this.
        """
        ...


def enclose(  # noqa: C901, PLR0912, PLR0915 (one tick's steps 1-4 in order, as the docstring lists them)
    laws: tuple[IPDGains, IPDGains],
    controlled: tuple[bool, bool],
    sp: np.ndarray,
    start_deg: tuple[float, float],
    z0: Zonotope,
    sp_w: np.ndarray,
    sp_abs: np.ndarray,
    arm_k: np.ndarray,
    T: float,
    v_sat: float,
    *,
    n_ticks: int,
    handoff: Handoff | None = None,
    handoff_from: int = 0,
    handoff_level: float = 0.0,
    check_every: int = 25,
    max_gen: int = 400,
    keep: int = 100,
    n0: int = 0,
) -> ReachResult:
    """Enclose ticks n0 .. n_ticks - 1 of the cell starting in ``z0`` (module docstring; docs/stability/task.md,
    Theorem A); with ``handoff``, stop at the first tested tick whose enclosure passes it.

    Parameters
    ----------
    laws : tuple of IPDGains
        The joint laws (FuzzyIPDConstants too: their maps in mean-value form); no anti-windup.
    controlled : tuple of bool
        Per joint, under control; a joint that is not gets 0 V (its memory kept).
    sp : ndarray
        (n_ticks, 2) the centre task's set points per tick [deg].
    start_deg : tuple of float
        The start per joint [deg] (sp(-1), for a reach from tick 0).
    z0 : Zonotope
        The state X (:data:`N_X`) at tick ``n0``: :func:`initial_zonotope`, or an earlier reach's ``final``.
    sp_w : ndarray
        (n_ticks, 2) the weights w(n) of the set point's deviation th in sp(n) (1 for a hold, the profile's shape
        for a move) [-].
    sp_abs : ndarray
        (2,) a bound on |start| + |goal| over the cell's tasks per joint [deg] (for the kernel's rounding of each
        task's set points).
    arm_k : ndarray
        The arm's constants, :func:`~scara_gym.stability.task.arm.arm_constants`.
    T : float
        The period [s].
    v_sat : float
        The saturation [V].
    n_ticks : int
        The tick to enclose up to (exclusive).
    handoff : Handoff or None
        The handoff test (None: enclose every tick).
    handoff_from : int
        The first tick tested: from then on every ``check_every`` ticks, and at ``n_ticks``.
    handoff_level : float
        The test passes when its bound is <= this.
    check_every : int
        Ticks between tests.
    max_gen, keep : int
        The order reduction's thresholds (:func:`~scara_gym.stability.task.zonotope.reduce`).
    n0 : int
        The tick ``z0`` is at (a reach continued from an earlier one's ``final``).

    Returns
    -------
    ReachResult
        Not ok when the enclosure blew up (beyond :data:`GROWTH_LIMITS` or not finite) or, with ``handoff``, did
        not pass the test by ``n_ticks``; rows of ``lo`` / ``hi`` are ticks n0, n0 + 1, ...
    """
    K = [None if isinstance(law, FuzzyIPDConstants) else law.digital for law in laws]
    packed = [law.packed() for law in laws]
    z = z0
    lo = np.full((n_ticks + 1 - n0, N_X), np.nan)
    hi = np.full((n_ticks + 1 - n0, N_X), np.nan)
    lo[0], hi[0] = z.hull()
    prev = np.array(start_deg if n0 == 0 else sp[n0 - 1], dtype=float)
    prev_w = np.array(sp_w[0] if n0 == 0 else sp_w[n0 - 1], dtype=float)  # sp(-1) = the start: w(-1) = w(0)
    gmax, straddles = z.G.shape[1], 0
    limits = GROWTH_LIMITS.copy()
    if not controlled[0]:  # a free joint 1's angle enters nothing (the planar arm's dynamics do not depend on q1)
        limits[XQ] = math.inf
    # a free joint's angle: nothing contracts it, so its share of a reduction is boxed on its own row (Lemma 5)
    free_rows = tuple(XQ + j for j in (0, 1) if not controlled[j])
    for n in range(n0, n_ticks):
        i = n - n0
        if handoff is not None and n >= handoff_from and (n - handoff_from) % check_every == 0:
            nb = handoff.bound(z)
            if nb <= handoff_level:
                return ReachResult(True, "", n, lo[: i + 1], hi[: i + 1], n, nb, gmax, straddles, z)
        A = np.zeros((13, N_X))  # rows: u = (q1, q2, w1, w2, v1, v2, m), then u_I1', u_I2', y1', y2', th1, th2
        b = np.zeros(13)
        berr = np.zeros(13)  # the offsets' own rounding: k1 sp, k2 Dsp (Dsp rounded too), their difference
        A[0:4, 0:4] = np.eye(4)
        A[6, XM] = 1.0
        A[11, XS], A[12, XS + 1] = 1.0, 1.0
        new_cols = []
        for j in (0, 1):
            if not controlled[j]:
                A[7 + j, XU + j] = 1.0
                A[9 + j, XY + j] = 1.0
                continue
            s, ds = float(sp[n, j]), float(sp[n, j] - prev[j])
            w, dw = float(sp_w[n, j]), float(sp_w[n, j] - prev_w[j])
            if K[j] is None:  # a fuzzy law: its two maps in mean-value form, their remainders new generators
                straddles += _fuzzy_tick(A, b, berr, new_cols, packed[j], j, z, s, ds, w, dw, float(sp_abs[j]), v_sat)
                continue
            k1, k2, k3, k4 = K[j]
            a = np.zeros(N_X)
            a[XU + j] = 1.0
            a[XQ + j] = (k2 - k1 - k3 - k4) * RAD2DEG
            a[XY + j] = k4 - k2
            a[XS + j] = k1 * w - k2 * dw
            braw = k1 * s - k2 * ds
            eb = 8 * U52 * (abs(k1 * s) + abs(k2 * ds) + abs(braw))
            if w != 0.0 or dw != 0.0:  # a box of set points: the kernel rounds each task's own sp(n) and Dsp(n)
                eb += 8 * U52 * (abs(k1) + 2.0 * abs(k2)) * float(sp_abs[j])
            straddles += _voltage_row(A, b, berr, new_cols, j, z, a, braw, eb, v_sat)[1]
            A[7 + j, XU + j] = 1.0
            A[7 + j, XQ + j] = (k2 - k1) * RAD2DEG
            A[7 + j, XY + j] = -k2
            A[7 + j, XS + j] = a[XS + j]
            b[7 + j] = braw
            berr[7 + j] = eb
            A[9 + j, XQ + j] = RAD2DEG
        prev = np.array(sp[n], dtype=float)
        prev_w = np.array(sp_w[n], dtype=float)
        c, G, e = affine(A, b, z, berr)
        if new_cols:
            G = np.hstack([G, np.array(new_cols).T * (1.0 + 8 * U52)])
        zc = with_box(c, G, e)
        cu, Gu = zc.c[:7], zc.G[:7]
        ru = np.abs(Gu).sum(axis=1) * (1.0 + gamma(Gu.shape[1])) + 1e-300
        if not np.all(np.isfinite(ru)) or np.any(ru[:4] > limits[:4]):
            return ReachResult(
                False, _grew(n, ru, limits), n, lo[: i + 1], hi[: i + 1], None, math.inf, gmax, straddles
            )
        flo, fhi, _, _ = arm_enclosure(cu, cu, arm_k, T, 1)
        # columns of (q, q', v) over the box with the payload at its centre; the payload's column over the full box
        rp = ru.copy()
        rp[6] = 0.0
        _, _, Jlo, Jhi = arm_enclosure(*outward(cu - rp, cu + rp), arm_k, T, 1)
        if ru[6] > 0.0:
            _, _, Jlo_m, Jhi_m = arm_enclosure(*outward(cu - ru, cu + ru), arm_k, T, 1)
            Jlo[:, 6], Jhi[:, 6] = Jlo_m[:, 6], Jhi_m[:, 6]
        if not (np.all(np.isfinite(Jlo)) and np.all(np.isfinite(Jhi)) and np.all(np.isfinite(flo))):
            return ReachResult(
                False,
                f"the arm's enclosure is not finite at tick {n}",
                n,
                lo[: i + 1],
                hi[: i + 1],
                None,
                math.inf,
                gmax,
                straddles,
            )
        Jm = 0.5 * (Jlo + Jhi)
        Jr = np.maximum(Jhi - Jm, Jm - Jlo) * (1.0 + 4 * U52)
        fm = 0.5 * (flo + fhi)
        fr = np.maximum(fhi - fm, fm - flo) * (1.0 + 4 * U52)
        Ga, ea = matmul_err(Jm, Gu)
        box_a = fr + (Jr @ ru) * (1.0 + 1e-12) + ea.sum(axis=1)
        cn = np.concatenate([fm, zc.c[7:11], zc.c[6:7], zc.c[11:13]])
        Gn = np.vstack([Ga, zc.G[7:11], zc.G[6:7], zc.G[11:13]])
        boxn = np.concatenate([box_a, np.zeros(7)])
        z = with_box(cn, Gn, boxn)
        gmax = max(gmax, z.G.shape[1])
        if z.G.shape[1] > max_gen:
            z = reduce(z, max_gen, keep, free_rows)
        lo[i + 1], hi[i + 1] = z.hull()
        r = z.radius
        if not np.all(np.isfinite(r)) or np.any(r > limits):
            return ReachResult(
                False, _grew(n, r, limits), n + 1, lo[: i + 2], hi[: i + 2], None, math.inf, gmax, straddles
            )
    if handoff is not None:
        nb = handoff.bound(z)
        if nb <= handoff_level and n_ticks >= handoff_from:
            return ReachResult(True, "", n_ticks, lo, hi, n_ticks, nb, gmax, straddles, z)
        return ReachResult(
            False,
            f"the enclosure did not enter the hold's ellipsoid within {n_ticks} ticks (its P-norm bound "
            f"{nb:.3g} > the capture level {handoff_level:.3g})",
            n_ticks,
            lo,
            hi,
            None,
            nb,
            gmax,
            straddles,
            z,
        )
    return ReachResult(True, "", n_ticks, lo, hi, None, math.inf, gmax, straddles, z)


def _voltage_row(
    A: np.ndarray,
    b: np.ndarray,
    berr: np.ndarray,
    new_cols: list[np.ndarray],
    j: int,
    z: Zonotope,
    a: np.ndarray,
    braw: float,
    eb: float,
    v_sat: float,
    extra_rad: float = 0.0,
) -> tuple[float, int]:
    """Joint j's voltage row (4 + j) of one tick: v = sat(a . X + braw) by Lemma 2, ``eb`` the offset's rounding,
    ``extra_rad`` the radius of generators the raw voltage has beyond a . X (a fuzzy law's remainders); the chord's
    error a new generator when the range straddles a saturation end. Returns (the chord slope, 1 if it straddled)."""
    rc, rG, re = affine(a[None], np.array([braw]), z, eb)
    r_rad = float(np.abs(rG).sum() * (1.0 + gamma(rG.shape[1])) + re[0]) + extra_rad
    enc = _sat_enclosure(float(rc[0]) - r_rad, float(rc[0]) + r_rad, v_sat)
    if enc is None:
        A[4 + j], b[4 + j], berr[4 + j] = a, braw, eb
        return 1.0, 0
    lam, mu, delta = enc
    A[4 + j], b[4 + j] = lam * a, lam * braw + mu
    berr[4 + j] = lam * eb + 8 * U52 * (abs(lam * braw) + abs(mu))
    if delta > 0.0:
        col = np.zeros(A.shape[0])
        col[4 + j] = delta
        new_cols.append(col)
        return lam, 1
    return lam, 0


def _fuzzy_tick(
    A: np.ndarray,
    b: np.ndarray,
    berr: np.ndarray,
    new_cols: list[np.ndarray],
    packed: np.ndarray,
    j: int,
    z: Zonotope,
    s: float,
    ds: float,
    w: float,
    dw: float,
    sp_abs: float,
    v_sat: float,
) -> int:
    """Fill joint j's rows of one tick of :func:`enclose` for a fuzzy law: v = sat(u_I(n-1) + du_I - u_PD) (row
    4 + j) and u_I(n) = u_I(n-1) + du_I (row 7 + j), each map in mean-value form (:func:`_fuzzy_rows`) with its
    remainder a new generator shared by both rows; returns 1 when the voltage straddles a saturation end."""
    eb_sp = 8 * U52 * (abs(s) + abs(ds) + (2.0 * sp_abs if (w != 0.0 or dw != 0.0) else 0.0))
    ri, oi, remi, rp, op, remp = _fuzzy_rows(packed, j, z, s, ds, w, dw, eb_sp)
    a = ri - rp
    a[XU + j] += 1.0
    braw = oi - op
    eb = 8 * U52 * (abs(oi) + abs(op) + abs(braw))
    lam, straddle = _voltage_row(A, b, berr, new_cols, j, z, a, braw, eb, v_sat, remi + remp)
    for rem, sign, in_ui in ((remi, 1.0, True), (remp, -1.0, False)):
        col = np.zeros(A.shape[0])
        col[4 + j] = lam * sign * rem * (1.0 + 4 * U52)
        if in_ui:
            col[7 + j] = rem
        new_cols.append(col)
    A[7 + j] = ri
    A[7 + j, XU + j] += 1.0
    b[7 + j] = oi
    berr[7 + j] = 8 * U52 * abs(oi)
    A[9 + j, XQ + j] = RAD2DEG
    return straddle


def _grew(n: int, r: np.ndarray, limits: np.ndarray) -> str:
    names = ("q1", "q2", "q1'", "q2'", "u_I1", "u_I2", "y1(n-1)", "y2(n-1)", "payload", "th1", "th2")
    units = (DEG, DEG, DEG, DEG, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    k = int(np.argmax(np.where(np.isfinite(r), r / limits[: len(r)], np.inf)))
    return f"the enclosure blew up at tick {n}: half-width of {names[k]} {r[k] / units[k]:.3g} (deg, deg/s or V)"


__all__ = [
    "GROWTH_LIMITS",
    "N_X",
    "Handoff",
    "ReachResult",
    "enclose",
    "equilibrium_ui",
    "equilibrium_ui_box",
    "initial_zonotope",
]
