"""The set-point certificate's frozen-cell method: the inertia frozen at the nodes of a (q2, payload) grid,
the cells' variation, the motion within a tick and the Coriolis term as margins added by the triangle
inequality (steps 3-4 of :mod:`scara_gym.stability.setpoint.certify`).

It is sound but weak: the margin multiplies a few-percent inertia error by the loop's per-tick feedback gain
through the voltage (O(1) in the P-norm: K4 = Kd / T), which the fast modes absorb but the bound cannot see, so
the margins exceed the contraction's room on the thesis family. Kept as the fast, simple reference of the
containment step; :class:`scara_gym.stability.setpoint.methods.LPV` removes the cell margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from scara_gym.controllers import JointLaw
from scara_gym.errors import check_choice, check_nonnegative, check_positive
from scara_gym.params import DEG, ArmParams
from scara_gym.stability.setpoint.assessment import (
    SCALE,
    Assessment,
    Refusal,
    SetpointProblem,
    functional_norms,
    sat_lower,
)
from scara_gym.stability.setpoint.family import Region, TaskFamily
from scara_gym.stability.setpoint.ldi import (
    IE,
    IQ,
    IU,
    IW,
    N_STATE,
    PAYLOAD_STEP,
    Q2_STEP_DEG,
    RAD2DEG,
    PlantNodes,
    coefficient_intervals,
    containment_bound,
    corners,
    loop_matrices,
    plant_nodes,
    reference_gain,
    z_rows,
)

if TYPE_CHECKING:
    from scara_gym.stability.setpoint.certify import SetpointCertificate

METHOD_FROZEN = "common quadratic Lyapunov function over the LDI of the maps' gradients, saturation and inertia"
"""The frozen-cell method in words (its :attr:`FrozenCell.name` adds where P comes from)."""
CANDIDATES: tuple[str, ...] = ("lyapunov", "sdp")
"""Where :class:`FrozenCell` takes P from: the central vertex's Lyapunov equation, or the package's SDP."""


def _central(
    laws: tuple[JointLaw, JointLaw], family: TaskFamily, region: Region, nodes: PlantNodes, eps: np.ndarray
) -> tuple[np.ndarray, list[dict[str, tuple[float, float]]]]:
    iv = [coefficient_intervals(laws[j], j, family, region) for j in (0, 1)]
    mid = {k: np.array([0.5 * (iv[j][k][0] + iv[j][k][1]) for j in (0, 1)]) for k in ("kI1", "kI2", "kP1", "kP2")}
    k0 = len(nodes.q2_deg) // 2
    A0 = loop_matrices(nodes.A[k0], nodes.B[k0], mid["kI1"], mid["kI2"], mid["kP1"], mid["kP2"], 0.5 * (1.0 + eps))
    return A0, iv


def _lyapunov_P(A0: np.ndarray) -> np.ndarray | None:
    """P of the discrete Lyapunov equation A0' P A0 - P + Q = 0, Q = the identity in scaled coordinates
    (deg, deg/s, V); None if A0 is not Schur stable."""
    if float(np.max(np.abs(np.linalg.eigvals(A0)))) >= 1.0:
        return None
    sc = SCALE
    S = np.diag(sc)
    # in scaled coordinates xs = S x: As = S A0 S^-1, solve As' X As - X + I = 0, P = S X S
    As = S @ A0 @ np.diag(1.0 / sc)
    X = solve_discrete_lyapunov(As.T, np.eye(N_STATE))
    X = 0.5 * (X + X.T)
    return S @ X @ S


def _vertex_contraction(
    nodes: PlantNodes,
    iv: list[dict[str, tuple[float, float]]],
    box: list[tuple[float, float]],
    Lt: np.ndarray,
    LtInvT: np.ndarray,
) -> tuple[float, int]:
    """(rho, number of vertex matrices): the largest P-norm gain over every node and every vertex of (kP1, kP2,
    psi) per joint, the I map at its centre (step 4)."""
    cI1 = np.array([0.5 * sum(iv[j]["kI1"]) for j in (0, 1)])
    cI2 = np.array([0.5 * sum(iv[j]["kI2"]) for j in (0, 1)])
    V = corners(box)
    V = np.unique(V, axis=0)
    kP1, kP2, psi = V[:, 0:2], V[:, 2:4], V[:, 4:6]
    Av = loop_matrices(nodes.A[:, None], nodes.B[:, None], cI1, cI2, kP1[None], kP2[None], psi[None])  # (K, nv, 10, 10)
    G = Lt @ Av @ LtInvT
    return float(np.max(np.linalg.norm(G, 2, axis=(-2, -1)))), int(Av.shape[0] * Av.shape[1])


def _margin_I(
    nodes: PlantNodes, iv: list[dict[str, tuple[float, float]]], eps: np.ndarray, L: np.ndarray, Linv: np.ndarray
) -> float:
    """The I map's deviation from its centre by the triangle inequality: dA/dkI1_j = u v1', dA/dkI2_j = u v2'
    with u = [B_d[:, j] psi_j; e_U_j] (``margins['I']``)."""
    margin_I = 0.0
    for j in (0, 1):
        v1 = np.zeros(N_STATE)
        v1[IQ + j] = -RAD2DEG
        v2 = v1.copy()
        v2[IE + j] = -1.0
        best = 0.0
        for ps in (eps[j], 1.0):
            u = np.zeros((len(nodes.q2_deg), N_STATE))
            u[:, :4] = nodes.B[:, :, j] * ps
            u[:, IU + j] = 1.0
            best = max(best, float(np.max(np.linalg.norm(u @ L, axis=1))))
        r1 = 0.5 * (iv[j]["kI1"][1] - iv[j]["kI1"][0])
        r2 = 0.5 * (iv[j]["kI2"][1] - iv[j]["kI2"][0])
        margin_I += best * (r1 * float(np.linalg.norm(Linv @ v1)) + r2 * float(np.linalg.norm(Linv @ v2)))
    return margin_I


@dataclass(frozen=True, eq=False)
class _TickBound:
    """The one-tick (Gronwall) bound of the frozen-inertia plant's error per node (step 3): a deviation of
    the acceleration by ``acc_w`` per unit speed and ``mu kK`` per unit voltage moves the next state by at
    most T Gam (...) / den in the P-norm."""

    T: float
    Gam: np.ndarray
    nu: np.ndarray
    mu: np.ndarray
    acc_w: np.ndarray
    den: np.ndarray
    kK: float

    def margin(self, beta_w: float, beta_v: float) -> float:
        """``margins['plant']``: the bound per unit ||x~||_P, with ||q'|| <= beta_w and ||v|| <= beta_v times it."""
        T, nu, kK = self.T, self.nu, self.kK
        m_pl = T * self.Gam * (self.acc_w * (beta_w + T * nu * kK * beta_v) / self.den + self.mu * kK * beta_v)
        return float(np.max(m_pl))


def _tick_bound(arm: ArmParams, nodes: PlantNodes, region: Region, T: float, Lt: np.ndarray) -> _TickBound | str:
    """The plant deviation (cells, intra-tick motion, Coriolis) as a :class:`_TickBound`, or why it has none."""
    w_max = np.array(region.w_deg_s) * DEG
    kB = max(arm.B_M1, arm.B_M2)
    kK = max(arm.K_M1, arm.K_M2)
    kC = nodes.r_max * math.sqrt((2 * w_max[0] + w_max[1]) ** 2 + w_max[0] ** 2)
    dM = nodes.dM + (1.0 + math.sqrt(2.0)) * nodes.r_max * T * w_max[1]
    lam_cell = nodes.lam - dM
    if np.any(lam_cell <= 0):
        return "the inertia cells are too coarse to bound M^-1 (refine payload_step or q2_step)"
    nu = 1.0 / lam_cell  # sup ||M^-1|| over a cell
    mu = nu / nodes.lam * dM  # sup ||M^-1(theta) - M^-1(node)||
    Epad = np.zeros((N_STATE, 2))
    Epad[IW : IW + 2] = np.eye(2)
    a_n = np.linalg.norm(nodes.Ac, 2, axis=(1, 2))
    AE = np.zeros((len(a_n), N_STATE, 2))
    AE[:, :4] = nodes.Ac[:, :, 2:4]
    g_end = np.linalg.norm(Lt @ (Epad[None] + T * AE), 2, axis=(1, 2))
    Lt_pl = float(np.linalg.norm(Lt[:, :4], 2))
    Gam = np.maximum(float(np.linalg.norm(Lt @ Epad, 2)), g_end) + Lt_pl * (T * a_n) ** 2 * np.exp(T * a_n) / 2
    den = 1.0 - T * nu * (kB + kC)
    if np.any(den <= 0):
        return "the speed bound is too large for the one-tick Gronwall bound"
    return _TickBound(T=T, Gam=Gam, nu=nu, mu=mu, acc_w=mu * kB + nu * kC, den=den, kK=kK)


def _speed_gain(LtInvT: np.ndarray) -> float:
    """beta_w: ||q'|| <= beta_w ||x~||_P."""
    Sw = np.zeros((2, N_STATE))
    Sw[:, IW : IW + 2] = np.eye(2)
    return float(np.linalg.norm(Sw @ LtInvT, 2))


def _voltage_gain(
    iv: list[dict[str, tuple[float, float]]], box: list[tuple[float, float]], LtInvT: np.ndarray
) -> tuple[float, np.ndarray]:
    """(beta_v, z rows at the vertices): ||v|| <= beta_v ||x~||_P, v = psi z multi-affine in (kI, kP, psi), so
    the max is at a vertex."""
    boxv = [iv[0]["kI1"], iv[1]["kI1"], iv[0]["kI2"], iv[1]["kI2"], *box]
    Vv = np.unique(corners(boxv), axis=0)
    _, zr = z_rows(Vv[:, 0:2], Vv[:, 2:4], Vv[:, 4:6], Vv[:, 6:8])
    vrows = Vv[:, 8:10, None] * zr
    return float(np.max(np.linalg.norm(vrows @ LtInvT, 2, axis=(1, 2)))), zr


def _load_gain(family: TaskFamily, arm: ArmParams, nodes: PlantNodes, L: np.ndarray, tick: _TickBound) -> float:
    """kappa_load: the largest ||d_n||_P of a load-torque tick (through the ZOH and the cell variation)."""
    D = np.array(family.load_torque)
    if not (family.load_ticks > 0 and D.any()):
        return 0.0
    T, nu, den, mu = tick.T, tick.nu, tick.den, tick.mu
    Kinv = np.diag([1.0 / arm.K_M1, 1.0 / arm.K_M2])
    dv = corners([(-D[0], D[0]), (-D[1], D[1])])
    wl = -np.einsum("kij,jl,vl->kvi", nodes.B, Kinv, dv)
    wpad = np.zeros((*wl.shape[:2], N_STATE))
    wpad[..., :4] = wl
    extra = T * tick.Gam * (tick.acc_w * T * nu * float(np.linalg.norm(D)) / den + mu * float(np.linalg.norm(D)))
    return float(np.max(np.linalg.norm(wpad @ L, axis=-1))) + float(np.max(extra))


def _assess(
    problem: SetpointProblem, region: Region, P: np.ndarray | None, q2_step: float, m_step: float
) -> Assessment | tuple[float, str]:
    """Check one region with P (None: the central Lyapunov P). Returns the assessment, or (spectral radius
    of the central vertex, why no assessment exists)."""
    laws, family, arm, T = problem.laws, problem.family, problem.arm, problem.T
    R = region
    eps = sat_lower(laws, R, problem.v_sat)
    q2_lo, q2_hi = family.setpoint_range(1)
    nodes = plant_nodes(
        arm, q2_lo - R.e_deg[1], q2_hi + R.e_deg[1], family.payload[0], family.payload[1], T, q2_step, m_step
    )
    A0, iv = _central(laws, family, region, nodes, eps)
    rad0 = float(np.max(np.abs(np.linalg.eigvals(A0))))
    if P is None:
        P = _lyapunov_P(A0)
        if P is None:
            return Refusal(rad0, "the central vertex (mid gradients, mid saturation, middle node) is not Schur stable")
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return Refusal(rad0, "the candidate P is not positive definite")
    Lt = L.T
    Linv = np.linalg.inv(L)  # ||x||_P = ||L' x||; P^-1 = Linv' Linv
    LtInvT = Linv.T  # (L')^-1
    box = [iv[0]["kP1"], iv[1]["kP1"], iv[0]["kP2"], iv[1]["kP2"], (eps[0], 1.0), (eps[1], 1.0)]
    rho, n_vertices = _vertex_contraction(nodes, iv, box, Lt, LtInvT)
    margin_I = _margin_I(nodes, iv, eps, L, Linv)
    tick = _tick_bound(arm, nodes, R, T, Lt)
    if isinstance(tick, str):
        return rad0, tick
    beta_v, zr = _voltage_gain(iv, box, LtInvT)
    margin_plant = tick.margin(_speed_gain(LtInvT), beta_v)
    rho_total = rho + margin_I + margin_plant
    c_max = containment_bound(
        family, L, T, rho_total, reference_gain(family, iv, L), _load_gain(family, arm, nodes, L, tick)
    )
    implied = c_max * functional_norms(Linv, zr)
    return Assessment(
        P=P,
        rho=rho,
        margin_I=margin_I,
        margin_plant=margin_plant,
        rho_total=rho_total,
        c_max=c_max,
        implied=implied,
        eps=(float(eps[0]), float(eps[1])),
        intervals=tuple(iv),
        central_radius=rad0,
        n_vertices=n_vertices,
    )


def _sdp_P(problem: SetpointProblem, region: Region, decay: float) -> np.ndarray | None:
    """A candidate P from the package's SDP (:func:`scara_gym.stability.setpoint.lpv.sdp.solve_sdp_schur`, no
    norm-bounded blocks): A_v' P A_v <= (1 - decay T)^2 P at the vertices of the corner nodes (q2 at both ends
    and the middle of its range, both payload ends), minimising the condition number in scaled coordinates.
    Only a candidate: :func:`_assess` verifies it on every node in numpy."""
    from scara_gym.stability.setpoint.lpv.loop import LoopLPV
    from scara_gym.stability.setpoint.lpv.sdp import solve_sdp_schur

    laws, family, arm, T = problem.laws, problem.family, problem.arm, problem.T
    eps = sat_lower(laws, region, problem.v_sat)
    q2_lo, q2_hi = family.setpoint_range(1)
    q2s = (q2_lo - region.e_deg[1], 0.5 * (q2_lo + q2_hi), q2_hi + region.e_deg[1])
    As, Bs = [], []
    for q in q2s:
        for m in sorted(set(family.payload)):
            nd = plant_nodes(arm, q - 1e-6, q + 1e-6, m, m, T, 1.0, 1.0)
            As.append(nd.A[0])
            Bs.append(nd.B[0])
    iv = [coefficient_intervals(laws[j], j, family, region) for j in (0, 1)]
    cI1 = np.array([0.5 * sum(iv[j]["kI1"]) for j in (0, 1)])
    cI2 = np.array([0.5 * sum(iv[j]["kI2"]) for j in (0, 1)])
    V = np.unique(
        corners([iv[0]["kP1"], iv[1]["kP1"], iv[0]["kP2"], iv[1]["kP2"], (eps[0], 1.0), (eps[1], 1.0)]), axis=0
    )
    Av = loop_matrices(
        np.array(As)[:, None], np.array(Bs)[:, None], cI1, cI2, V[None, :, 0:2], V[None, :, 2:4], V[None, :, 4:6]
    ).reshape(-1, N_STATE, N_STATE)
    nv = Av.shape[0]
    vertices = LoopLPV(
        A=Av,
        E=np.zeros((nv, N_STATE, 0)),
        F=np.zeros((nv, 0, N_STATE)),
        blocks=(),
        rows_z=np.zeros((0, 2, N_STATE)),
        intervals=tuple(iv),
        eps=eps,
        tick=None,  # type: ignore[arg-type]
        plant=None,
        rad_max=float(np.max(np.abs(np.linalg.eigvals(Av)))),
    )  # type: ignore[arg-type]
    found = solve_sdp_schur(vertices, 1.0 - decay * T, mu=0.0)
    return None if found is None else found[0]


@dataclass(frozen=True)
class FrozenCell:
    """The frozen-cell set-point method (module docstring). Every number is recomputed from P in numpy.

    Attributes
    ----------
    candidate : {"lyapunov", "sdp"}
        Where P comes from: the central vertex's discrete Lyapunov equation (fast) or the SDP over the corner
        nodes at the target decay ``decay``.
    q2_step : float
        The inertia grid's spacing in q2 [deg], > 0.
    payload_step : float
        The inertia grid's spacing in payload [kg], > 0.
    decay : float
        The SDP's target decay [1/s], >= 0.

    Raises
    ------
    ParameterError
        Naming the field out of its range.
    """

    candidate: Literal["lyapunov", "sdp"] = "lyapunov"
    q2_step: float = Q2_STEP_DEG
    payload_step: float = PAYLOAD_STEP
    decay: float = 0.2

    def __post_init__(self) -> None:
        check_choice("candidate", self.candidate, CANDIDATES)
        check_positive("q2_step", self.q2_step)
        check_positive("payload_step", self.payload_step)
        check_nonnegative("decay", self.decay)

    @property
    def name(self) -> str:
        """The method in words."""
        src = "central Lyapunov equation" if self.candidate == "lyapunov" else "SDP, Clarabel"
        return f"{METHOD_FROZEN} (P: {src})"

    def assess(self, problem: SetpointProblem, region: Region) -> Assessment | Refusal:
        """Check ``region`` of ``problem`` with P from :attr:`candidate`: the assessment, or why none exists.

        Parameters
        ----------
        problem, region
            As :meth:`~scara_gym.stability.setpoint.methods.SetpointMethod.assess`.

        Returns
        -------
        Assessment or Refusal
            The numbers of the check with the two margins, or why none exists.
        """
        P = _sdp_P(problem, region, self.decay) if self.candidate == "sdp" else None
        return _assess(problem, region, P, self.q2_step, self.payload_step)

    def contraction_line(self, cert: SetpointCertificate) -> str:
        """The certificate's contraction line: the vertices and the two margins added to them.

        Parameters
        ----------
        cert : SetpointCertificate
            The certificate whose ``rho``, margins, ``rho_total``, ``decay_per_s`` and ``sat_lower`` the line
            shows.

        Returns
        -------
        str
            The line.
        """
        eps = cert.sat_lower
        return (
            f"  contraction per tick: vertices {cert.rho:.6f} + I-map {cert.margin_I:.3g} + plant (inertia cells, "
            f"Coriolis) {cert.margin_plant:.3g} = {cert.rho_total:.6f} (decay {cert.decay_per_s:.4g} /s); "
            f"saturation sector [{eps[0]:.3g}, 1] / [{eps[1]:.3g}, 1]"
        )


__all__ = ["CANDIDATES", "METHOD_FROZEN", "FrozenCell"]
