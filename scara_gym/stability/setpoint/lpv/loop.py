"""The set-point certificate's 'lpv' method: exact LPV inertia and norm-bounded uncertainty through the
S-procedure (see :mod:`scara_gym.stability.setpoint.certify`, whose steps 1, 2 and 5 it shares).

The loop step is x~(n+1) = A(theta) x~ + E p + w_n with

* A(theta) multi-affine in the multilinear weights of the inverse-inertia box's eight corners
  (:mod:`scara_gym.stability.setpoint.lpv.plant`), the saturation slope psi per joint and, by default, the PD map's
  gradient coefficients (kP1, kP2 per joint): its vertices A_v;
* p the norm-bounded parts: the I map's gradients around their centre (|p_k| <= r_k |f_k x~|, one scalar
  each; also the PD map's with ``kp='bounded'``), and the plant's deviation from the corner interpolation
  in the angles (p_q) and the rates (p_w): the ZOH interpolation remainder, the motion of q2 within the
  tick and the Coriolis term, ||p_q|| <= ||F_q x~||, ||p_w|| <= ||F_w x~|| (Cauchy-Schwarz stacks of the
  speed, the voltage and the I-map terms; the voltage of the true gradients, not the centre's);
* w_n exogenous: the set-point steps and the load torque (its ZOH and its share of the tick bounds).

One quadratic V = x~' P x~ for all of it: at every vertex v, with S-procedure multipliers tau_v >= 0,
Q_v = [A_v E_v]' P [A_v E_v] - blockdiag(rho^2 P - sum tau_vb F_vb' F_vb, diag(tau_v)) <= 0, which gives
||A_v x~ + E_v p||_P <= rho ||x~||_P for every p admissible at v. The vertices cover the box because every
block's E_b or F_b is the same at all vertices (the plant blocks enter through constant columns, the gradient
blocks through constant rows; only the plant blocks' voltage rows psi z move, with the saturation and the PD
gradients): writing an admissible p_b as Delta_b F_b(theta) x~ with ||Delta_b|| <= 1, the step A(theta) x~ +
sum_b E_b(theta) Delta_b F_b(theta) x~ is multi-affine in theta, hence the convex combination, with the
multilinear weights, of the vertex steps with p_vb = Delta_b F_vb x~, each admissible at its vertex; the norm
is convex. The multipliers may differ per vertex (docs/stability/vertex.md has the proof). The SDP (cvxpy,
Clarabel) only proposes P and tau: :func:`scara_gym.stability.setpoint.lpv.proof.verify` checks that structure and
recomputes every Q_v in numpy, requiring lambda_max(Q_v) <= -1e-9 ||P|| at the reported rho, and P positive
definite with margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scara_gym.controllers import JointLaw
from scara_gym.params import DEG, ArmParams
from scara_gym.stability.setpoint.family import Region, TaskFamily
from scara_gym.stability.setpoint.ldi import (
    IE,
    IQ,
    IU,
    IW,
    IY,
    N_STATE,
    RAD2DEG,
    coefficient_intervals,
    corners,
    load_accumulation,
    loop_matrices,
    profile_steps,
    reference_gain,
    shift_rows,
    z_rows,
)
from scara_gym.stability.setpoint.lpv.plant import LPVPlant, TickBounds, inertia_box, lpv_plant, tick_bounds


@dataclass(frozen=True, eq=False)
class LoopLPV:
    """The loop of one region as vertices and norm-bounded blocks (module docstring).

    Attributes
    ----------
    A : ndarray
        (V, 10, 10) the vertices' step matrices of x~.
    E : ndarray
        (V, 10, n_p) the columns of p (blocks: q 2, w 2, then one per scalar gradient).
    F : ndarray
        (V, n_p_rows, 10) the rows bounding p.
    blocks : tuple of (slice, slice)
        The (row slice of F, column slice of E) of each S-procedure block.
    rows_z : ndarray
        (C, 2, 10): z at the corners of the full gradient box (for the region's |z| bound) [V per state unit].
    intervals : tuple of dict
        The gradient intervals per joint [V/deg], by coefficient name.
    eps : ndarray
        (2,) the saturation sector's lower end per joint [-].
    tick : TickBounds
        The tick bounds.
    plant : LPVPlant
        The LPV plant.
    rad_max : float
        The vertices' largest spectral radius [-].
    """

    A: np.ndarray
    E: np.ndarray
    F: np.ndarray
    blocks: tuple[tuple[slice, slice], ...]
    rows_z: np.ndarray
    intervals: tuple[dict[str, tuple[float, float]], ...]
    eps: np.ndarray
    tick: TickBounds
    plant: LPVPlant
    rad_max: float


def _cs_stack(terms: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """Rows G with ||G x|| >= sum_i alpha_i ||G_i x|| (Cauchy-Schwarz: (sum a_i u_i)^2 <= (sum a_i) sum a_i u_i^2)."""
    tot = sum(a for a, _ in terms if a > 0)
    rows = [math.sqrt(a * tot) * g for a, g in terms if a > 0]
    return np.vstack(rows) if rows else np.zeros((1, N_STATE))


def _gradient_columns(
    bounded: tuple[str, ...], r: dict[str, np.ndarray], Bv: np.ndarray, psiv: np.ndarray
) -> tuple[np.ndarray, list[np.ndarray], list[float]]:
    """E (V, 10, 4 + k): the plant blocks' columns (angles, rates) and one column per norm-bounded gradient
    (the I map adds to u_I and z, the PD map subtracts from z; z reaches the plant through B_d psi), with the
    rows f of the signals they multiply (e, De, y~, Dy) and their half-widths r."""
    f_rows: dict[str, np.ndarray] = {}
    for j in (0, 1):
        e = np.zeros(N_STATE)
        e[IQ + j] = -RAD2DEG  # e = -y~
        de = e.copy()
        de[IE + j] = -1.0  # De = e - e~(n-1)
        dy = -e
        dy[IY + j] = -1.0  # Dy = y~ - y~(n-1)
        f_rows[f"kI1{j}"], f_rows[f"kI2{j}"], f_rows[f"kP1{j}"], f_rows[f"kP2{j}"] = e, de, -e, dy
    scal = [(k, j) for k in bounded for j in (0, 1)]
    nv = Bv.shape[0]
    E = np.zeros((nv, N_STATE, 4 + len(scal)))
    E[:, IQ : IQ + 2, 0:2] = np.eye(2)
    E[:, IW : IW + 2, 2:4] = np.eye(2)
    for i, (k, j) in enumerate(scal):
        sgn = 1.0 if k.startswith("kI") else -1.0
        E[:, :4, 4 + i] = sgn * Bv[:, :, j] * psiv[:, j : j + 1]
        if k.startswith("kI"):
            E[:, IU + j, 4 + i] = 1.0
    return E, [f_rows[f"{k}{j}"] for k, j in scal], [float(r[k][j]) for k, j in scal]


def _blocks(
    tb: TickBounds, Vrows: np.ndarray, f_list: list[np.ndarray], r_list: list[float]
) -> tuple[np.ndarray, tuple[tuple[slice, slice], ...]]:
    """F (V, rows, 10) and the (row slice, p slice) of each block: the plant's angle and rate deviations
    (Cauchy-Schwarz stacks of the speed, the centre voltage ``Vrows`` and the gradient terms, since ||v_true||
    <= ||V_c x|| + sum_k r_k |f_k x| with psi <= 1), then one scalar block per norm-bounded gradient."""
    Sw = np.zeros((2, N_STATE))
    Sw[:, IW : IW + 2] = np.eye(2)
    F_blocks = []
    for v in range(Vrows.shape[0]):
        fb = []
        for g in (tb.g_q, tb.g_w):
            terms = [(g * tb.a_w + tb.zoh, Sw), (g * tb.a_v + tb.zoh, Vrows[v])]
            terms += [((g * tb.a_v + tb.zoh) * rk, fk[None]) for rk, fk in zip(r_list, f_list, strict=True)]
            fb.append(_cs_stack(terms))
        fb += [rk * fk[None] for rk, fk in zip(r_list, f_list, strict=True)]
        F_blocks.append(fb)
    sizes = [b.shape[0] for b in F_blocks[0]]
    off = np.concatenate([[0], np.cumsum(sizes)])
    pslices = [slice(0, 2), slice(2, 4)] + [slice(4 + i, 5 + i) for i in range(len(f_list))]
    blocks = tuple((slice(int(off[b]), int(off[b + 1])), pslices[b]) for b in range(len(sizes)))
    return np.array([np.vstack(fb) for fb in F_blocks]), blocks


def prune_blocks(
    E: np.ndarray, F: np.ndarray, blocks: tuple[tuple[slice, slice], ...]
) -> tuple[np.ndarray, np.ndarray, tuple[tuple[slice, slice], ...]]:
    """Drop the blocks whose F_b is zero at every vertex, with their columns of E and rows of F.

    Such a block's p_b obeys ||p_b|| <= ||F_b x~|| = 0, so it is zero and adds nothing to the step: dropping it
    changes no admissible trajectory (a linear I-PD's gradient blocks are all of this kind, their intervals being
    points). Kept, it would ask the SDP for a multiplier without a bound (tau_b -> infinity) and make the
    problem larger.

    Parameters
    ----------
    E : ndarray, shape (V, 10, n_p)
        The columns of p per vertex.
    F : ndarray, shape (V, n_rows, 10)
        The rows bounding p per vertex.
    blocks : tuple of (slice, slice)
        The (row slice of F, column slice of E) of each block.

    Returns
    -------
    E, F, blocks
        The same with the zero blocks removed (the slices renumbered).
    """
    keep = [b for b in blocks if np.any(F[:, b[0]])]
    if len(keep) == len(blocks):
        return E, F, blocks
    rows = np.concatenate([np.arange(rs.start, rs.stop) for rs, _ in keep]) if keep else np.zeros(0, int)
    cols = np.concatenate([np.arange(ps.start, ps.stop) for _, ps in keep]) if keep else np.zeros(0, int)
    out, r0, c0 = [], 0, 0
    for rs, ps in keep:
        nr, nc = rs.stop - rs.start, ps.stop - ps.start
        out.append((slice(r0, r0 + nr), slice(c0, c0 + nc)))
        r0, c0 = r0 + nr, c0 + nc
    F2 = F[:, rows] if keep else np.zeros((F.shape[0], 1, F.shape[2]))
    return E[:, :, cols], F2, tuple(out)


PAD_ROUNDS = 6
"""Rounds :func:`_padded_plant` enlarges the inertia box's q2 band at most."""


def _padded_plant(
    arm: ArmParams,
    region: Region,
    q2_lo: float,
    q2_hi: float,
    m_lo: float,
    m_hi: float,
    z_max: float,
    d_max: float,
    T: float,
) -> tuple[LPVPlant, TickBounds] | str:
    """The LPV plant over a q2 band that contains q2 at every instant of every tick, and its tick bounds.

    At the ticks |q2 - q2*| <= e_max; within a tick q2 moves by at most T (w2 + dw), w2 the region's speed bound at
    the ticks and dw the speed's growth within a tick (:func:`~scara_gym.stability.setpoint.lpv.plant.tick_bounds`),
    which itself depends on the band through the inertia box. So the band is padded by e_max + T (w2 + dw) of the box it
    was computed on, enlarging it until the pad covers that (a first pad of e_max + 2 T w2 is enough whenever dw <= w2).
    """
    w2 = region.w_deg_s[1]
    pad = region.e_deg[1] + 2.0 * T * w2 + 1e-9
    for _ in range(PAD_ROUNDS):
        box = inertia_box(arm, q2_lo - pad, q2_hi + pad, m_lo, m_hi)
        plant = lpv_plant(arm, box, T)
        tick = tick_bounds(arm, plant, region.w_deg_s, z_max, d_max, T)
        if isinstance(tick, str):
            return tick
        need = region.e_deg[1] + T * (w2 + tick.dw_tick * RAD2DEG) + 1e-9
        if need <= pad:
            return plant, tick
        pad = 1.05 * need
    return "the inertia box's q2 band does not contain the joint's motion within a tick (the speed grows too fast)"


def build_loop(
    laws: tuple[JointLaw, JointLaw],
    family: TaskFamily,
    region: Region,
    arm: ArmParams,
    T: float,
    v_sat: float,
    eps: np.ndarray,
    kp: str = "vertices",
) -> LoopLPV | str:
    """The vertices and blocks of ``region`` (or why none exist).

    Parameters
    ----------
    laws, family, arm, T, v_sat
        The fields of a :class:`~scara_gym.stability.setpoint.assessment.SetpointProblem`.
    region : Region
        The region.
    eps : ndarray
        (2,) the saturation sector's lower end per joint [-].
    kp : {"vertices", "bounded"}
        The PD map's gradients as vertices or as norm-bounded blocks.

    Returns
    -------
    LoopLPV or str
        The loop, or why it cannot be built, in words.
    """
    iv = [coefficient_intervals(laws[j], j, family, region) for j in (0, 1)]
    z_max = float(np.linalg.norm(np.minimum(np.array(region.z_volt), v_sat)))
    d_max = float(np.linalg.norm(family.load_torque)) if family.load_ticks else 0.0
    q2_lo, q2_hi = family.setpoint_range(1)
    m_lo, m_hi = family.payload
    found = _padded_plant(arm, region, q2_lo, q2_hi, m_lo, m_hi, z_max, d_max, T)
    if isinstance(found, str):
        return found
    plant, tick = found
    c = {k: np.array([0.5 * (iv[j][k][0] + iv[j][k][1]) for j in (0, 1)]) for k in ("kI1", "kI2", "kP1", "kP2")}
    r = {k: np.array([0.5 * (iv[j][k][1] - iv[j][k][0]) for j in (0, 1)]) for k in ("kI1", "kI2", "kP1", "kP2")}
    psi_iv = [(float(eps[0]), 1.0), (float(eps[1]), 1.0)]
    if kp == "vertices":
        V = np.unique(corners([iv[0]["kP1"], iv[1]["kP1"], iv[0]["kP2"], iv[1]["kP2"], *psi_iv]), axis=0)
        kP1, kP2, psi = V[:, 0:2], V[:, 2:4], V[:, 4:6]
        bounded = ("kI1", "kI2")
    else:
        V = np.unique(corners(psi_iv), axis=0)
        psi = V
        kP1 = np.broadcast_to(c["kP1"], psi.shape)
        kP2 = np.broadcast_to(c["kP2"], psi.shape)
        bounded = ("kI1", "kI2", "kP1", "kP2")
    nk = len(V)
    n_n = plant.A.shape[0]
    A = loop_matrices(plant.A[:, None], plant.B[:, None], c["kI1"], c["kI2"], kP1[None], kP2[None], psi[None])
    A = A.reshape(-1, N_STATE, N_STATE)
    psiv = np.tile(psi, (n_n, 1))  # (V, 2)
    E, f_list, r_list = _gradient_columns(bounded, r, np.repeat(plant.B, nk, axis=0), psiv)
    _, zr = z_rows(
        np.broadcast_to(c["kI1"], psiv.shape),
        np.broadcast_to(c["kI2"], psiv.shape),
        np.tile(kP1, (n_n, 1)),
        np.tile(kP2, (n_n, 1)),
    )
    F, blocks = _blocks(tick, psiv[:, :, None] * zr, f_list, r_list)
    E, F, blocks = prune_blocks(E, F, blocks)
    Vz = np.unique(
        corners(
            [
                iv[0]["kI1"],
                iv[1]["kI1"],
                iv[0]["kI2"],
                iv[1]["kI2"],
                iv[0]["kP1"],
                iv[1]["kP1"],
                iv[0]["kP2"],
                iv[1]["kP2"],
            ]
        ),
        axis=0,
    )
    _, zc = z_rows(Vz[:, 0:2], Vz[:, 2:4], Vz[:, 4:6], Vz[:, 6:8])
    rad_max = float(np.max(np.abs(np.linalg.eigvals(A))))
    return LoopLPV(
        A=A, E=E, F=F, blocks=blocks, rows_z=zc, intervals=tuple(iv), eps=eps, tick=tick, plant=plant, rad_max=rad_max
    )


def region_rows(loop: LoopLPV) -> np.ndarray:
    """(10, 10) rows of the region's functionals e, Dy, De, q' (per joint) and z at the gradients' centre.

    Parameters
    ----------
    loop : LoopLPV
        The loop.

    Returns
    -------
    ndarray
        (10, 10) the rows (e [deg], Dy, De [deg per tick], q' [deg/s], z [V] per state unit).
    """
    H = np.zeros((10, N_STATE))
    for j in (0, 1):
        H[0 + j, IQ + j] = RAD2DEG
        H[2 + j, IQ + j], H[2 + j, IY + j] = RAD2DEG, -1.0
        H[4 + j, IQ + j], H[4 + j, IE + j] = -RAD2DEG, -1.0
        H[6 + j, IW + j] = RAD2DEG
    H[8:10] = loop.rows_z.mean(axis=0)
    return H


def disturbance_rows(loop: LoopLPV, family: TaskFamily, arm: ArmParams) -> np.ndarray:
    """Rows d with ||d||_P <= 1 asked of the shaped SDP: the whole set-point shift (goal corners x kP1 ends),
    the initial offsets and the load's ZOH times its number of ticks.

    Parameters
    ----------
    loop : LoopLPV
        The loop.
    family : TaskFamily
        The tasks (goals, offsets, load).
    arm : ArmParams
        The arm (its motor constants).

    Returns
    -------
    ndarray
        (n, 10) the rows, in the units of x~.
    """
    rows = list(shift_rows(family, loop.intervals))
    if family.q0_max_deg:
        for q in corners([(-family.q0_max_deg, family.q0_max_deg)] * 2):
            d = np.zeros(N_STATE)
            d[IQ : IQ + 2] = q * DEG
            rows.append(d)
    D = np.array(family.load_torque)
    if family.load_ticks and D.any():
        Kinv = np.diag([1.0 / arm.K_M1, 1.0 / arm.K_M2])
        for k in range(loop.plant.B.shape[0]):
            for dv in corners([(-D[0], D[0]), (-D[1], D[1])]):
                d = np.zeros(N_STATE)
                d[:4] = -loop.plant.B[k] @ Kinv @ dv * family.load_ticks
                rows.append(d)
    rows = [r for r in rows if np.any(r)]
    return np.array(rows) if rows else np.zeros((0, N_STATE))


def exogenous_gains(loop: LoopLPV, family: TaskFamily, arm: ArmParams, L: np.ndarray) -> tuple[float, float]:
    """(kappa_ref, kappa_load): ||shift of x* per unit |Delta s| of the profile||_P (max over the goal corners
    and the kP1 interval) and the largest ||w_n||_P of a load tick (its ZOH at the corners, the interpolation
    remainder and its share of the tick bounds).

    Parameters
    ----------
    loop : LoopLPV
        The region's loop (its plant corners, intervals and tick bounds).
    family : TaskFamily
        The tasks (goal corners, start, load bound).
    arm : ArmParams
        The arm (its motor constants K_M).
    L : ndarray
        (10, 10) the Cholesky factor of P.

    Returns
    -------
    tuple of float
        (kappa_ref, kappa_load), in units of ||x~||_P (per unit of s, per load tick).
    """
    kap_ref = reference_gain(family, loop.intervals, L)
    D = np.array(family.load_torque)
    if not (family.load_ticks > 0 and D.any()):
        return kap_ref, 0.0
    Kinv = np.diag([1.0 / arm.K_M1, 1.0 / arm.K_M2])
    dv = corners([(-D[0], D[0]), (-D[1], D[1])])
    wl = -np.einsum("kij,jl,vl->kvi", loop.plant.B, Kinv, dv)
    wpad = np.zeros((*wl.shape[:2], N_STATE))
    wpad[..., :4] = wl
    tb = loop.tick
    Eq = np.zeros((N_STATE, 2))
    Eq[IQ : IQ + 2] = np.eye(2)
    Ew = np.zeros((N_STATE, 2))
    Ew[IW : IW + 2] = np.eye(2)
    nq, nw = float(np.linalg.norm(L.T @ Eq, 2)), float(np.linalg.norm(L.T @ Ew, 2))
    dn = float(np.linalg.norm(D))
    extra = (nq + nw) * tb.zoh * float(np.linalg.norm(Kinv @ D)) + (nq * tb.g_q + nw * tb.g_w) * tb.a_d * dn
    return kap_ref, float(np.max(np.linalg.norm(wpad @ L, axis=-1))) + extra


TUBE_MAX_TICKS = 60_000
"""Longest nominal response the tube follows [ticks] (60 s at 1 ms) before it hands over to the ellipsoid."""
TUBE_TAIL_FRACTION = 0.02
"""The tube hands over once the nominal response's P-norm is below this fraction of its start."""
TUBE_CHUNK = 2000
"""Ticks of the nominal response the tube bounds at once (vectorised)."""


def _tube_corners(
    loop: LoopLPV, family: TaskFamily, gb: list[tuple[float, float]], L: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """The tube's corners (goal box [deg from the start] x offset box): their initial states (K, 10), the
    equilibrium's shift per unit of the profile at the kP1 centre (K, 10), and the largest ||.||_P of the
    shift's deviation over the kP1 interval."""
    moving = any(lo != 0.0 or hi != 0.0 for lo, hi in gb)
    G = corners(gb) if moving else np.zeros((1, 2))
    Q = corners([(-family.q0_max_deg, family.q0_max_deg)] * 2) if family.q0_max_deg else np.zeros((1, 2))
    K = len(G) * len(Q)
    X = np.zeros((K, N_STATE))
    X[:, IQ : IQ + 2] = np.repeat(Q, len(G), axis=0) * DEG
    Gk = np.tile(G, (len(Q), 1))
    kp1 = [loop.intervals[j]["kP1"] for j in (0, 1)]
    Dref = np.zeros((K, N_STATE))
    rdev = np.zeros((4 * K, N_STATE))
    for j in (0, 1):
        Dref[:, IQ + j], Dref[:, IY + j] = Gk[:, j] * DEG, Gk[:, j]
        Dref[:, IU + j] = 0.5 * (kp1[j][0] + kp1[j][1]) * Gk[:, j]
    for i, sg in enumerate(corners([(-1.0, 1.0)] * 2)):
        for j in (0, 1):
            rdev[i * K : (i + 1) * K, IU + j] = sg[j] * 0.5 * (kp1[j][1] - kp1[j][0]) * Gk[:, j]
    return X, Dref, float(np.max(np.linalg.norm(rdev @ L, axis=1)))


def tube_implied(
    loop: LoopLPV, family: TaskFamily, P: np.ndarray, rho: float, kap_load: float, T: float
) -> np.ndarray | None:
    """(5, 2) bounds of the region functionals (e, Dy, De, q', z per joint) along a tube around the nominal response
    (None for a hold without offsets, or a profile longer than :data:`TUBE_MAX_TICKS`).

    Every task is a convex combination of the corners of the goal box x offset box, whose nominal responses
    x0(n+1) = A0 x0(n) - ds(n) x*'(g) (A0 the mean vertex, inside the polytope; ds the profile's step, x*' the
    equilibrium's shift per unit of it at the kP1 centre, the kernel's convention) are computed exactly; the
    deviation d = x~ - x0 obeys d(n+1) = [A d + E p_d] + [(A - A0) x0 + E p_0] - ds (x*'_true - x*') (every
    norm-bounded p splits linearly as p = Delta F x), so with the verified contraction ||d(n+1)||_P <= rho
    ||d(n)||_P + delta(n), delta(n) = max_v ||(A_v - A0) x0(n)||_P + sum_b max_v ||E_vb||_P max_v ||F_vb x0(n)||
    + ds(n) max ||x*'_true - x*'||_P (+ the load ticks at their worst placement). Once the profile has ended and
    ||x0||_P has fallen to :data:`TUBE_TAIL_FRACTION` of its peak, the ellipsoid ||x~||_P <= ||x0(N)||_P + c(N)
    takes over (||A0||_P <= rho). Sound for the same hypotheses as the ellipsoid; far tighter for the fast
    functionals (Dy, De, z), which the slow mode's ellipsoid overstates.

    Parameters
    ----------
    loop : LoopLPV
        The loop.
    family : TaskFamily
        The tasks.
    P : ndarray
        (10, 10) the verified Lyapunov matrix.
    rho : float
        Its verified contraction per tick [-].
    kap_load : float
        The largest ||w_n||_P of a load tick.
    T : float
        Sample time [s].

    Returns
    -------
    ndarray or None
        (5, 2): rows e [deg], Dy, De [deg per tick], q' [deg/s], z [V]; None where no tube is computed.
    """
    st = family.start_deg
    gb = [(family.goal_deg[j][0] - st[j], family.goal_deg[j][1] - st[j]) for j in (0, 1)]
    moving = any(lo != 0.0 or hi != 0.0 for lo, hi in gb)
    if not (moving or family.q0_max_deg):
        return None
    L = np.linalg.cholesky(P)
    Linv = np.linalg.inv(L)
    A0 = loop.A.mean(axis=0)
    D, (X, Dref, kap_dev) = loop.A - A0[None], _tube_corners(loop, family, gb, L)
    ds = profile_steps(family, T) if moving else np.zeros(0)
    if len(ds) >= TUBE_MAX_TICKS:  # the tail's ellipsoid assumes the profile has ended: the ellipsoid alone
        return None
    H, zc = region_rows(loop)[:8], loop.rows_z  # zc (C, 2, 10): z at the gradient box's corners
    hn, zn = np.linalg.norm(H @ Linv.T, axis=1), np.linalg.norm(zc @ Linv.T, axis=-1).max(axis=0)
    eb = [float(np.max(np.linalg.norm(L.T @ loop.E[:, :, ps], 2, axis=(1, 2)))) for _, ps in loop.blocks]
    load = load_accumulation(family, rho, kap_load)
    peak = 0.0
    c, best_h, best_z = 0.0, np.zeros(8), np.zeros(2)
    done = 0
    while done < TUBE_MAX_TICKS:  # chunks of ticks: the corner responses, then their bounds vectorised
        k = min(TUBE_CHUNK, TUBE_MAX_TICKS - done)
        Xs = np.empty((k, *X.shape))
        dsk = np.zeros(k)
        for n in range(k):
            Xs[n] = X
            X = X @ A0.T
            if done + n < len(ds):
                dsk[n] = ds[done + n]
                X = X - dsk[n] * Dref
        xn = np.max(np.linalg.norm(Xs @ L, axis=-1), axis=1)  # (k,)
        peak = max(peak, float(np.max(xn)))
        after = np.arange(done, done + k) >= len(ds)  # the profile has ended: no more set-point shifts
        below = np.flatnonzero(after & (xn <= TUBE_TAIL_FRACTION * peak))
        m = int(below[0]) + 1 if below.size else k  # ticks of this chunk the tube covers (the last one included)
        dx = Xs[:m, None] @ (D.transpose(0, 2, 1) @ L)[None]  # (m, V, K, 10): rows L'(A_v - A0) x0
        delta = np.max(np.linalg.norm(dx, axis=-1), axis=(1, 2)) + kap_dev * dsk[:m]
        fx = Xs[:m, None] @ loop.F.transpose(0, 2, 1)[None]  # (m, V, 4, rows)
        for e, (rs, _) in zip(eb, loop.blocks, strict=True):
            delta = delta + e * np.max(np.linalg.norm(fx[..., rs], axis=-1), axis=(1, 2))
        cs = np.empty(m + 1)  # c(n) for the chunk's ticks and the one after
        cs[0] = c
        for n in range(m):
            cs[n + 1] = rho * cs[n] + delta[n]
        hx = np.max(np.abs(Xs[:m] @ H.T), axis=1)  # (m, 8)
        zx = np.max(np.abs(Xs[:m, None] @ zc.transpose(0, 2, 1)[None]), axis=(1, 2))  # (m, 2)
        best_h = np.maximum(best_h, np.max(hx + (cs[:m, None] + load) * hn[None], axis=0))
        best_z = np.maximum(best_z, np.max(zx + (cs[:m, None] + load) * zn[None], axis=0))
        done += m
        if below.size:  # the tail from the tick where the nominal fell below the fraction
            c, xlast = float(cs[m - 1]), float(xn[m - 1])
            break
        c, xlast = float(cs[m]), float(np.max(np.linalg.norm(X @ L, axis=1)))
    tail = xlast + c + load
    out = np.maximum(np.concatenate([best_h, best_z]), tail * np.concatenate([hn, zn]))
    return out.reshape(5, 2)


__all__ = [
    "PAD_ROUNDS",
    "TUBE_MAX_TICKS",
    "TUBE_TAIL_FRACTION",
    "LoopLPV",
    "build_loop",
    "disturbance_rows",
    "exogenous_gains",
    "prune_blocks",
    "region_rows",
    "tube_implied",
]
