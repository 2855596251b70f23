"""The set-point certificate's loop as a linear differential inclusion: the arm's ZOH with the inertia frozen
at grid nodes of (q2, payload), the intervals of the fuzzy maps' gradients, and the closed-loop step matrices
of the error state x~ (see :mod:`scara_gym.stability.setpoint.certify`, steps 1-4)."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scara_gym.controllers import IPDGains, JointLaw
from scara_gym.params import DEG, ArmParams
from scara_gym.stability.circle.plant import zoh_matrices
from scara_gym.stability.circle.sectors import channel_coefficients
from scara_gym.stability.setpoint.family import Region, TaskFamily
from scara_gym.stability.setpoint.slopes import gradient_box
from scara_gym.trajectory import Move

RAD2DEG = 1.0 / DEG
N_STATE = 10
"""x~ = (q1, q2 [rad], q1', q2' [rad/s], u_I1, u_I2 [V], e1(n-1), e2(n-1), y1(n-1), y2(n-1) [deg])."""
IQ, IW, IU, IE, IY = 0, 2, 4, 6, 8
"""Offsets of q, q', u_I, e(n-1), y(n-1) in x~."""

Q2_STEP_DEG = 2.0
"""Grid spacing of q2 for the frozen-inertia plant nodes [deg]."""
PAYLOAD_STEP = 0.05
"""Grid spacing of the payload nodes [kg]."""


@dataclass(frozen=True, eq=False)
class PlantNodes:
    """ZOH plant at grid nodes of (q2, payload), K nodes.

    Attributes
    ----------
    q2_deg : ndarray
        (K,) each node's q2 [deg].
    payload : ndarray
        (K,) each node's payload [kg].
    A : ndarray
        (K, 4, 4) the discrete state matrices (states q [rad], q' [rad/s]).
    B : ndarray
        (K, 4, 2) the discrete input matrices [rad/V, rad/s/V].
    Ac : ndarray
        (K, 4, 4) the continuous state matrices [1/s].
    lam : ndarray
        (K,) lambda_min(M) of the inertia matrix at each node [kg m^2].
    dM : float
        sup ||M(theta) - M(node)|| over a cell [kg m^2].
    r_max : float
        The coupling inertia r at the largest payload [kg m^2].
    """

    q2_deg: np.ndarray
    payload: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Ac: np.ndarray
    lam: np.ndarray
    dM: float
    r_max: float


def mass_matrix(arm: ArmParams, q2: float, payload: float) -> np.ndarray:
    """The arm's inertia matrix M(q2) with the motors' inertias.

    Parameters
    ----------
    arm : ArmParams
        The arm.
    q2 : float
        The elbow angle [rad].
    payload : float
        The payload [kg].

    Returns
    -------
    ndarray
        (2, 2) M [kg m^2].
    """
    p = arm.with_payload(payload)
    J1, J2, r = p.J1, p.J2, p.r
    c2 = math.cos(q2)
    return np.array([[J1 + J2 + arm.J_M1 + 2 * r * c2, J2 + r * c2], [J2 + r * c2, J2 + arm.J_M2]])


@functools.lru_cache(maxsize=64)
def plant_nodes(
    arm: ArmParams, q2_lo: float, q2_hi: float, m_lo: float, m_hi: float, T: float, q2_step: float, m_step: float
) -> PlantNodes:
    """Grid nodes covering q2 in [q2_lo, q2_hi] deg and payload in [m_lo, m_hi] kg: cell centres of equal
    cells at most ``q2_step`` by ``m_step`` wide (every theta of the box lies in some cell).

    Parameters
    ----------
    arm : ArmParams
        The arm (its inertias and motors).
    q2_lo, q2_hi : float
        The band of the elbow angle q2 the nodes cover [deg].
    m_lo, m_hi : float
        The payload range the nodes cover [kg].
    T : float
        Sample time [s].
    q2_step : float
        Largest cell width in q2 [deg], > 0.
    m_step : float
        Largest cell width in payload [kg], > 0.

    Returns
    -------
    PlantNodes
        The nodes (cached by the arguments).
    """
    nq = max(1, math.ceil((q2_hi - q2_lo) / q2_step - 1e-9))
    hq = (q2_hi - q2_lo) / nq
    q2s = q2_lo + hq * (np.arange(nq) + 0.5)
    nm = max(1, math.ceil((m_hi - m_lo) / m_step - 1e-9))
    hm = (m_hi - m_lo) / nm
    ms = m_lo + hm * (np.arange(nm) + 0.5)
    Bm = np.diag([arm.B_M1, arm.B_M2])
    Km = np.diag([arm.K_M1, arm.K_M2])
    r_max = arm.with_payload(m_hi).r
    l1, l2 = arm.l1, arm.l2
    # ||dM/dm|| <= its Frobenius norm with |cos q2| <= 1; ||dM/dcos q2|| = r ||[[2, 1], [1, 0]]|| = (1 + sqrt 2) r
    dMdm = math.sqrt((l1 * l1 + l2 * l2 + 2 * l1 * l2) ** 2 + 2 * (l2 * l2 + l1 * l2) ** 2 + l2**4)
    dM = (1.0 + math.sqrt(2.0)) * r_max * (0.5 * hq * DEG) + dMdm * 0.5 * hm
    out_q, out_m, As, Bs, Acs, lams = [], [], [], [], [], []
    for q in q2s:
        for m in ms:
            M = mass_matrix(arm, q * DEG, m)
            Minv = np.linalg.inv(M)
            Ac = np.zeros((4, 4))
            Ac[0, 2] = Ac[1, 3] = 1.0
            Ac[2:, 2:] = -Minv @ Bm
            Bc = np.zeros((4, 2))
            Bc[2:] = Minv @ Km
            Ad, Bd = zoh_matrices(Ac, Bc, T)
            As.append(Ad)
            Bs.append(Bd)
            Acs.append(Ac)
            lams.append(float(np.linalg.eigvalsh(M)[0]))
            out_q.append(q)
            out_m.append(m)
    return PlantNodes(
        q2_deg=np.array(out_q),
        payload=np.array(out_m),
        A=np.array(As),
        B=np.array(Bs),
        Ac=np.array(Acs),
        lam=np.array(lams),
        dM=dM,
        r_max=r_max,
    )


def _interval(lo: float, hi: float) -> tuple[float, float]:
    return (min(lo, hi), max(lo, hi))


def coefficient_intervals(law: JointLaw, j: int, family: TaskFamily, region: Region) -> dict[str, tuple[float, float]]:
    """Intervals of kI1 = dDu_I/de, kI2 = dDu_I/dDe, kP1 = du_PD/dy, kP2 = du_PD/dDy [V/deg] over the region
    (module docstring, step 2); point intervals for a linear I-PD.

    Parameters
    ----------
    law : FuzzyIPDConstants or IPDGains
        The joint's law.
    j : int
        The joint (0, 1).
    family : TaskFamily
        The family (its set-point range).
    region : Region
        The region.

    Returns
    -------
    dict of str to tuple of float
        (lo, hi) [V/deg] by name: 'kI1', 'kI2', 'kP1', 'kP2'.

    Raises
    ------
    ParameterError
        As :func:`~scara_gym.stability.circle.sectors.channel_coefficients`.
    """
    cI1, cI2, cP1, cP2 = channel_coefficients(law)
    if isinstance(law, IPDGains):
        return {"kI1": (cI1, cI1), "kI2": (cI2, cI2), "kP1": (cP1, cP1), "kP2": (cP2, cP2)}
    e, dy, de = region.e_deg[j], region.dy_deg[j], region.de_deg[j]
    lo, hi = family.setpoint_range(j)
    ia, ib = gradient_box(
        law.H_I, (-law.K1 * e / law.L_e, law.K1 * e / law.L_e), (-law.K2 * de / law.L_De, law.K2 * de / law.L_De)
    )
    pa, pb = gradient_box(
        law.H_PD,
        (law.K3 * (lo - e) / law.L_y, law.K3 * (hi + e) / law.L_y),
        (-law.K4 * dy / law.L_Dy, law.K4 * dy / law.L_Dy),
    )
    return {
        "kI1": _interval(cI1 * ia[0], cI1 * ia[1]),
        "kI2": _interval(cI2 * ib[0], cI2 * ib[1]),
        "kP1": _interval(cP1 * pa[0], cP1 * pa[1]),
        "kP2": _interval(cP2 * pb[0], cP2 * pb[1]),
    }


def z_rows(kI1: np.ndarray, kI2: np.ndarray, kP1: np.ndarray, kP2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of u_I(n) - u_I* (``uin``) and z = u_I(n) - u_PD(n) - v* (``z``) for coefficient arrays.

    Parameters
    ----------
    kI1, kI2, kP1, kP2 : ndarray
        (..., 2) the gradient coefficients per joint [V/deg].

    Returns
    -------
    uin : ndarray
        (..., 2, 10) rows of u_I(n) - u_I* over x~ [V per state unit].
    z : ndarray
        (..., 2, 10) rows of z [V per state unit].
    """
    shape = kI1.shape[:-1]
    uin = np.zeros((*shape, 2, N_STATE))
    for j in (0, 1):
        uin[..., j, IU + j] = 1.0
        uin[..., j, IQ + j] = -(kI1[..., j] + kI2[..., j]) * RAD2DEG
        uin[..., j, IE + j] = -kI2[..., j]
    z = uin.copy()
    for j in (0, 1):
        z[..., j, IQ + j] -= (kP1[..., j] + kP2[..., j]) * RAD2DEG
        z[..., j, IY + j] += kP2[..., j]
    return uin, z


def loop_matrices(
    Ad: np.ndarray, Bd: np.ndarray, kI1: np.ndarray, kI2: np.ndarray, kP1: np.ndarray, kP2: np.ndarray, psi: np.ndarray
) -> np.ndarray:
    """Closed-loop step matrices of x~ for a plant and gradient coefficients (broadcast).

    Parameters
    ----------
    Ad : ndarray
        (..., 4, 4) the plant's discrete state matrices.
    Bd : ndarray
        (..., 4, 2) the plant's discrete input matrices [rad/V, rad/s/V].
    kI1, kI2, kP1, kP2 : ndarray
        (..., 2) the gradient coefficients per joint [V/deg].
    psi : ndarray
        (..., 2) the saturation's gain per joint [-].

    Returns
    -------
    ndarray
        (..., 10, 10) the step matrices of x~ (:data:`N_STATE`).
    """
    kI1, kI2, kP1, kP2, psi = np.broadcast_arrays(kI1, kI2, kP1, kP2, psi)
    uin, z = z_rows(kI1, kI2, kP1, kP2)
    shape = np.broadcast_shapes(Ad.shape[:-2], kI1.shape[:-1])
    A = np.zeros((*shape, N_STATE, N_STATE))
    A[..., :4, :4] = Ad
    A[..., :4, :] += np.einsum("...ij,...jk->...ik", Bd, psi[..., :, None] * z)
    A[..., IU : IU + 2, :] = uin
    for j in (0, 1):
        A[..., IE + j, IQ + j] = -RAD2DEG
        A[..., IY + j, IQ + j] = RAD2DEG
    return A


def corners(iv: list[tuple[float, float]]) -> np.ndarray:
    """All 2^k corners of a box given as k intervals.

    Parameters
    ----------
    iv : list of tuple of float
        The k intervals (lo, hi).

    Returns
    -------
    ndarray
        (2^k, k) the corners.
    """
    grids = np.meshgrid(*[np.array(v) for v in iv], indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def profile_steps(family: TaskFamily, T: float) -> np.ndarray:
    """|s(n+1) - s(n)| of the normalised move profile over its ticks.

    Parameters
    ----------
    family : TaskFamily
        The family (its duration and profile).
    T : float
        Sample time [s].

    Returns
    -------
    ndarray
        The steps of s in [0, 1] per tick [-].
    """
    n = math.ceil(family.duration / T) + 2
    s = Move(0.0, 1.0, family.duration, profile=family.profile).sample(n + 1, T)
    return np.abs(np.diff(s))


def shift_rows(family: TaskFamily, iv: Sequence[dict[str, tuple[float, float]]]) -> np.ndarray:
    """The shift of x* per unit of the profile s at the goal corners (measured from the start) and the kP1
    interval's ends: the rows whose P-norms bound the reference's push (step 5).

    Parameters
    ----------
    family : TaskFamily
        The family (its goals and start).
    iv : sequence of dict
        Each joint's :func:`coefficient_intervals`.

    Returns
    -------
    ndarray
        (n, 10) the rows, in the units of x~ per unit of s.
    """
    st = family.start_deg
    gv = corners(
        [
            (family.goal_deg[0][0] - st[0], family.goal_deg[0][1] - st[0]),
            (family.goal_deg[1][0] - st[1], family.goal_deg[1][1] - st[1]),
            iv[0]["kP1"],
            iv[1]["kP1"],
        ]
    )
    dref = np.zeros((len(gv), N_STATE))
    for j in (0, 1):
        dref[:, IQ + j] = gv[:, j] * DEG
        dref[:, IU + j] = gv[:, 2 + j] * gv[:, j]
        dref[:, IY + j] = gv[:, j]
    return dref


def reference_gain(family: TaskFamily, iv: Sequence[dict[str, tuple[float, float]]], L: np.ndarray) -> float:
    """kappa_ref: ||shift of x* per unit |Delta s| of the profile||_P, the max over :func:`shift_rows` (step 5).

    Parameters
    ----------
    family, iv
        As :func:`shift_rows`.
    L : ndarray
        (10, 10) the Cholesky factor of P (||x||_P = ||L' x||).

    Returns
    -------
    float
        kappa_ref, in units of ||x~||_P per unit of s.
    """
    return float(np.max(np.linalg.norm(shift_rows(family, iv) @ L, axis=1)))


def containment_bound(
    family: TaskFamily, L: np.ndarray, T: float, rho: float, kap_ref: float, kap_load: float
) -> float:
    """c_max >= ||x~(n)||_P for all n (step 5): the initial offset, c(n+1) = rho c(n) + kappa_ref |Delta s(n)|
    over the profile, and the load ticks at their worst placement; inf without contraction.

    Parameters
    ----------
    family : TaskFamily
        The family (offsets, profile, load ticks).
    L : ndarray
        (10, 10) the Cholesky factor of P.
    T : float
        Sample time [s].
    rho : float
        The proven contraction per tick [-].
    kap_ref : float
        :func:`reference_gain`.
    kap_load : float
        The largest ||d||_P of one load tick.

    Returns
    -------
    float
        c_max (math.inf if ``rho`` >= 1).
    """
    q0 = corners([(-family.q0_max_deg, family.q0_max_deg)] * 2)
    x0 = np.zeros((len(q0), N_STATE))
    x0[:, IQ : IQ + 2] = q0 * DEG
    c = float(np.max(np.linalg.norm(x0 @ L, axis=1)))
    if rho >= 1.0:
        return math.inf
    c_max = c
    for ds in profile_steps(family, T):
        c = rho * c + kap_ref * ds
        c_max = max(c_max, c)
    return c_max + load_accumulation(family, rho, kap_load)


def load_accumulation(family: TaskFamily, rho: float, kap_load: float) -> float:
    """The most the family's load ticks add to ||x~||_P at any tick, at their worst placement (the most recent
    weigh most): kappa_load (1 - rho^ticks) / (1 - rho); 0 without load ticks (needs rho < 1).

    Parameters
    ----------
    family : TaskFamily
        The family (its load ticks).
    rho : float
        The contraction per tick, < 1 [-].
    kap_load : float
        The largest ||d||_P of one load tick.

    Returns
    -------
    float
        The accumulated bound, in units of ||x~||_P.
    """
    return kap_load * (1.0 - rho**family.load_ticks) / (1.0 - rho) if family.load_ticks else 0.0


__all__ = [
    "IE",
    "IQ",
    "IU",
    "IW",
    "IY",
    "N_STATE",
    "PAYLOAD_STEP",
    "Q2_STEP_DEG",
    "RAD2DEG",
    "PlantNodes",
    "coefficient_intervals",
    "containment_bound",
    "corners",
    "load_accumulation",
    "loop_matrices",
    "mass_matrix",
    "plant_nodes",
    "profile_steps",
    "reference_gain",
    "shift_rows",
    "z_rows",
]
