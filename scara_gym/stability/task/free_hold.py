"""The hold step of the task certificate with one joint free (a single-joint move: the other joint gets 0 V):
a robust quadratic contraction of the controlled joint's error, both joints' speeds and the controller memory,
for every Jacobian of the one-tick map in an interval matrix (docs/stability/task.md, "One joint free").

A free joint has no set point, so the set-point certificate (which controls both joints) does not apply. What
converges is the reduced error x~ = (q_c - g DEG [rad], q1' [rad/s], q2' [rad/s], u_Ic(n-1) - K3 g [V],
y_c(n-1) - g [deg]) of the controlled joint c at its goal g; the free joint's angle is a parameter of the map
(joint 2's sets the inertia; joint 1's enters nothing), confined to an interval Q by a drift bound.

The map. Once the reference is at g (so e_c(n-1) = g - y_c(n-1), Lemma 0 of the task page), one tick is, in
real arithmetic, x~(n+1) = F(x~(n); q_f, m) with F linear in the law's rows (u_I, y: exact, and v = a_v' x~,
unsaturated in the region) and the kernel's RK4 tick f for the arm's rows. F(0; q_f, m) = 0 for every q_f and
m (at rest with 0 V the arm stays). For x~ in a box B, q_f in Q and m in M, the mean value theorem row by row
gives F(x~) = A x~ with each row of A in the row of the interval matrix [A] = [J] S (S: the exact linear map
from x~ to the arm's inputs, [J] the interval Jacobian of f over the box of inputs, :func:`.arm.arm_enclosure`).

The certificate. Write [A] = A_0 + sum_k delta_k r_k e_(i_k) e_(j_k)', |delta_k| <= 1, one term per uncertain
entry. Then x+ = A_0 x + E w with w_k = delta_k x_(j_k), so w_k^2 <= x_(j_k)^2, and (S-procedure) if P > 0,
lambda_k >= 0 and

    M = [[A_0' P A_0 - rho^2 P + sum_k lambda_k e_(j_k) e_(j_k)',  A_0' P E],
         [E' P A_0,                                               E' P E - diag(lambda)]]  <= 0

then x+' P x+ <= rho^2 x' P x for every such x+, i.e. ||F(x~)||_P <= rho ||x~||_P on B. The SDP (cvxpy with
Clarabel, bisection on rho) only proposes P and lambda; :func:`verify` checks M <= 0 and P > 0 in numpy with a
bound on the evaluation's rounding (Weyl), so a solver's status is never the proof. The capture level c_cap is
the largest c with the ellipsoid {||x~||_P <= c} inside B and inside |v| <= v_sat; it is forward invariant.

The drift. The free joint 2's angle moves by Delta q2 = f_q2 - q2 = a' x~ with a in an interval row (the same
mean value argument), so |Delta q2| <= kappa ||x~||_P, and from a handoff at level c the total drift is at most
D = c kappa / (1 - rho): the certificate holds for every tick after a handoff whose q2 hull widened by D lies in
Q (induction on the tick: q2(n) in Q and x~(n) in the ellipsoid give both at n + 1).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from scara_gym.controllers import FuzzyIPDConstants, JointLaw
from scara_gym.controllers import LawColumn as C
from scara_gym.params import DEG
from scara_gym.stability.setpoint.slopes import gradient_box
from scara_gym.stability.task.arm import arm_enclosure
from scara_gym.stability.task.handoff import norm_factor
from scara_gym.stability.task.zonotope import U52, gamma, outward

RAD2DEG = 1.0 / DEG
"""Degrees per radian."""
N_R = 5
"""Reduced error state: q_c - g DEG [rad], q1', q2' [rad/s], u_Ic(n-1) - K3 g [V], y_c(n-1) - g [deg]."""
BOX_TEMPLATE = np.array([0.2 * DEG, 2.0 * DEG, 2.0 * DEG, 0.5, 0.2])
"""The region B's half-widths at scale 1 [rad, rad/s, rad/s, V, deg]; :func:`free_hold_step` tries the scales
:data:`BOX_SCALES` from the largest down and keeps the first it certifies."""
BOX_SCALES = (4.0, 2.0, 1.0, 0.5, 0.25, 0.125)
"""The scales of :data:`BOX_TEMPLATE` tried, the largest first."""
RHO_TOL = 2e-6
"""Bisection tolerance on rho (per tick)."""
SMALL_TERM = 1e-9
"""Uncertainty terms smaller than this (in the SDP's coordinates) are bounded after the SDP, not in it."""


@dataclass
class FreeHold:
    """A verified hold of one joint with the other free (module docstring; docs/stability/task.md, Lemmas 8, 9).

    Attributes
    ----------
    controlled : int
        The joint under control, 1 or 2 (the other gets 0 V).
    goal_deg : float
        Its goal g [deg].
    P : ndarray
        (5, 5) the verified Lyapunov matrix, in x~'s units (:data:`N_R`).
    rho : float
        The verified contraction of ||x~||_P per tick [-], < 1.
    c_cap : float
        The capture level: the ellipsoid ||x~||_P <= c_cap lies in the region B and in |v| <= v_sat.
    kappa : float
        The drift of q2 per tick per unit of ||x~||_P [rad] (0 when joint 2 is controlled).
    q_free : tuple of float or None
        The interval Q of joint 2's angle it holds for [rad]; None when joint 1 is free. A handoff at level c
        needs joint 2's hull widened by c kappa / (1 - rho) inside Q.
    box : ndarray
        (5,) B's half-widths [rad, rad/s, rad/s, V, deg].
    seconds : float
        Time spent finding it [s].
    """

    controlled: int
    goal_deg: float
    P: np.ndarray
    rho: float
    c_cap: float
    kappa: float
    q_free: tuple[float, float] | None
    box: np.ndarray
    seconds: float

    def describe(self) -> str:
        """The region in words.

        Returns
        -------
        str
            B's bounds in deg, deg/s and V, and Q when joint 2 is free.
        """
        b = self.box
        q = "" if self.q_free is None else f", q2 in [{self.q_free[0] / DEG:.4g}, {self.q_free[1] / DEG:.4g}] deg"
        return (
            f"|q{self.controlled} - g| <= {b[0] / DEG:.3g} deg, |q'| <= {b[1] / DEG:.3g}, {b[2] / DEG:.3g} deg/s, "
            f"|u_I - u_I*| <= {b[3]:.3g} V, |y(n-1) - g| <= {b[4]:.3g} deg, v unsaturated{q}"
        )


def _law_rows(
    law: JointLaw, c: int, goal_deg: float, box: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The law of the controlled joint in x~ (rows over x~'s 5 entries): (u_I(n) - u_I*, v, the terms of u_I's
    uncertainty, the terms of v's). An I-PD is exact: u_I(n) - K3 g = x3 + (K2 - K1) y~ - K2 x4 and v = x3 +
    (K2 - K1 - K3 - K4) y~ + (K4 - K2) x4 (y~ = x0 / DEG), no terms. A fuzzy law in mean-value form over the
    region's box (Lebourg, with the gradient boxes of
    :func:`~scara_gym.stability.setpoint.slopes.gradient_box`): du_I = F_I(a, b) - F_I(0, 0) = g_a a + g_b b and
    u_PD - u_PD* = g'_a (a' - a'*) + g'_b b', each gradient its centre plus a term (its radius times its input's
    row): a = K1 e / L_e, b = s K2 De / L_De, a' = K3 y / L_y, b' = K4 Dy / L_Dy, with e = -y~, De = -(y~ - x4),
    Dy = y~ - x4 once the reference is at g."""
    y = np.array([RAD2DEG, 0.0, 0.0, 0.0, 0.0])
    dy = np.array([RAD2DEG, 0.0, 0.0, 0.0, -1.0])
    ui = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    if not isinstance(law, FuzzyIPDConstants):
        k1, k2, k3, k4 = law.digital
        ui_row = np.array([(k2 - k1) * RAD2DEG, 0.0, 0.0, 1.0, -k2])
        v_row = np.array([(k2 - k1 - k3 - k4) * RAD2DEG, 0.0, 0.0, 1.0, k4 - k2])
        return ui_row, v_row, np.zeros((0, N_R)), np.zeros((0, N_R))
    p = law.packed()
    k1, k2, k3, k4, sgn = p[C.K1], p[C.K2], p[C.K3], p[C.K4], p[C.DESIGN]
    forms_i = (-k1 / p[C.LE] * y, -sgn * k2 / p[C.LDE] * dy)  # a, b of the I map as rows over x~
    ra = [float(np.abs(f) @ box) * (1.0 + gamma(N_R)) for f in forms_i]
    ga, gb = gradient_box(p[C.HI], (-ra[0], ra[0]), (-ra[1], ra[1]))
    a0 = k3 * goal_deg / p[C.LY]
    forms_p = (k3 / p[C.LY] * y, k4 / p[C.LDY] * dy)
    rp = [float(np.abs(f) @ box) * (1.0 + gamma(N_R)) + abs(a0) * 4 * U52 for f in forms_p]
    gpa, gpb = gradient_box(p[C.HPD], (a0 - rp[0], a0 + rp[0]), (-rp[1], rp[1]))
    mid = [0.5 * (g[0] + g[1]) for g in (ga, gb, gpa, gpb)]
    rad = [0.5 * (g[1] - g[0]) * (1.0 + 4 * U52) for g in (ga, gb, gpa, gpb)]
    du_i = mid[0] * forms_i[0] + mid[1] * forms_i[1]
    u_pd = mid[2] * forms_p[0] + mid[3] * forms_p[1]
    ui_row = ui + du_i
    v_row = ui + du_i - u_pd
    rnd = 8 * U52 * (np.abs(du_i) + np.abs(u_pd) + 1.0)  # the rows' own rounding, as a term per entry
    ui_terms = np.array([rad[0] * forms_i[0], rad[1] * forms_i[1], *np.diag(rnd)])
    v_terms = np.array(
        [rad[0] * forms_i[0], rad[1] * forms_i[1], rad[2] * forms_p[0], rad[3] * forms_p[1], *np.diag(rnd)]
    )
    return ui_row, v_row, ui_terms, v_terms


def interval_matrix(  # noqa: C901, PLR0915 (the inputs, the arm rows, the law rows and their terms in order)
    law: JointLaw,
    c: int,
    goal_deg: float,
    box: np.ndarray,
    q_free: tuple[float, float] | None,
    payload: tuple[float, float],
    arm_k: np.ndarray,
    T: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The one-tick map's Jacobians in x~ as an interval matrix A_0 + E diag(delta) C, |delta_k| <= 1 (module
    docstring; docs/stability/task.md, Lemmas 8 and 9).

    One term per uncertain entry (i, j) of the arm's interval Jacobian [J] (E's column r_ij e_i and C's row the
    input map's row S_j, so that an entry's uncertainty multiplies the input it belongs to, the voltage whole),
    and one per rounded product or law coefficient; all widened by their evaluation's rounding.

    Parameters
    ----------
    law : JointLaw
        The controlled joint's law (IPDGains, or FuzzyIPDConstants in mean-value form over the box).
    c : int
        The controlled joint's index, 0 or 1.
    goal_deg : float
        Its goal g [deg].
    box : ndarray
        (5,) the region B's half-widths [rad, rad/s, rad/s, V, deg]: the Jacobians hold for |x~| <= box.
    q_free : tuple of float or None
        The interval Q of a free joint 2's angle [rad]; None when joint 2 is controlled.
    payload : tuple of float
        The payload range [kg].
    arm_k : ndarray
        The arm's constants, :func:`~scara_gym.stability.task.arm.arm_constants`.
    T : float
        The period [s].

    Returns
    -------
    A_0 : ndarray
        (5, 5) the centre.
    E : ndarray
        (5, K) the terms' columns.
    C : ndarray
        (K, 5) their rows.
    a_0 : ndarray
        (5,) the centre of joint 2's drift row a (f_q2 - q2 = a' x~); zeros when joint 2 is controlled.
    R_a : ndarray
        (K_a, 5) its terms, a = a_0 + sum_k delta_k R_a[k]; none when joint 2 is controlled.
    """
    ui_row, v_row, ui_terms, v_terms = _law_rows(law, c, goal_deg, box)
    S = np.zeros((7, N_R))  # the arm's inputs u = (q1, q2, q1', q2', v1, v2, m) as a linear function of x~
    S[c, 0] = 1.0
    S[2, 1] = 1.0
    S[3, 2] = 1.0
    S[4 + c] = v_row
    ustar = np.zeros(7)
    ustar[c] = goal_deg * DEG
    ur = np.abs(S) @ box * (1.0 + gamma(N_R)) + np.abs(ustar) * 2 * U52
    if v_terms.size:
        ur[4 + c] += float((np.abs(v_terms) @ box).sum()) * (1.0 + gamma(N_R))
    lo, hi = ustar - ur, ustar + ur
    if q_free is not None:
        lo[1], hi[1] = q_free
    lo[6], hi[6] = payload
    _, _, Jlo, Jhi = arm_enclosure(*outward(lo, hi), arm_k, T, 1)
    Jm = 0.5 * (Jlo + Jhi)
    Jr = np.maximum(Jhi - Jm, Jm - Jlo) * (1.0 + 4 * U52)
    used = np.flatnonzero(np.any(S != 0.0, axis=1))  # the inputs that move with x~
    rows = (c, 2, 3)  # the outputs q_c, q1', q2'
    A0 = np.zeros((N_R, N_R))
    A0[0:3] = Jm[list(rows)][:, used] @ S[used]
    A0[3] = ui_row
    A0[4, 0] = RAD2DEG
    Ecols, Crows = [], []

    def term(i: int, scale: float, row: np.ndarray) -> None:
        e = np.zeros(N_R)
        e[i] = scale
        Ecols.append(e)
        Crows.append(row)

    for t in ui_terms:
        term(3, 1.0, t)
    for i, out in enumerate(rows):
        for t in v_terms:  # the voltage's uncertainty through the arm's voltage column, centre and radius
            term(i, Jm[out, 4 + c], t)
            term(i, Jr[out, 4 + c], t)
    for i, out in enumerate(rows):
        # the product's rounding: a box per entry, gamma |J_mid| |S|, as terms of their own (rows of C unit vectors)
        err = gamma(len(used)) * (np.abs(Jm[out, used]) @ np.abs(S[used]))
        for j in used:
            if Jr[out, j] > 0.0:
                e = np.zeros(N_R)
                e[i] = Jr[out, j]
                Ecols.append(e)
                Crows.append(S[j].copy())
        for j in np.flatnonzero(err > 0.0):
            e = np.zeros(N_R)
            e[i] = err[j]
            Ecols.append(e)
            Crows.append(np.eye(N_R)[j])
    for i in (3, 4):  # the law's coefficients as floats
        for j in np.flatnonzero(A0[i] != 0.0):
            e = np.zeros(N_R)
            e[i] = abs(A0[i, j]) * 4 * U52
            Ecols.append(e)
            Crows.append(np.eye(N_R)[j])
    E = np.array(Ecols).T if Ecols else np.zeros((N_R, 0))
    C = np.array(Crows) if Crows else np.zeros((0, N_R))
    if q_free is None:
        return A0, E, C, np.zeros(N_R), np.zeros((0, N_R))
    # the drift row a = [J]_q2 S: a_0 plus terms r_j S_j (the uncertain entries) and the rounding per entry
    a0 = Jm[1, used] @ S[used]
    a_err = gamma(len(used)) * (np.abs(Jm[1, used]) @ np.abs(S[used]))
    terms = [Jr[1, j] * S[j] for j in used if Jr[1, j] > 0.0] + [a_err[j] * np.eye(N_R)[j] for j in range(N_R)]
    terms += [(abs(Jm[1, 4 + c]) + Jr[1, 4 + c]) * t for t in v_terms]
    return A0, E, C, a0, np.array(terms)


def _lmi(A: np.ndarray, E: np.ndarray, C: np.ndarray, P: np.ndarray, lam: np.ndarray, rho: float) -> np.ndarray:
    """M of the module docstring for A_0 = ``A``, the terms E, C and the multipliers lambda."""
    top = A.T @ P @ A - rho**2 * P + C.T @ (lam[:, None] * C)
    off = A.T @ P @ E
    bot = E.T @ P @ E - np.diag(lam)
    M = np.block([[top, off], [off.T, bot]])
    return 0.5 * (M + M.T)


def verify(A: np.ndarray, E: np.ndarray, C: np.ndarray, P: np.ndarray, lam: np.ndarray, rho: float) -> bool:
    """Whether P > 0, lambda >= 0 and M <= 0 (module docstring) hold in real arithmetic for these floats: the
    largest eigenvalue of the float M plus a bound on its rounding and on the eigensolver's error is < 0, and the
    least eigenvalue of P minus the same kind of bound is > 0 (Weyl's inequality). The proof of the contraction:
    the SDP only proposes P and lambda.

    Parameters
    ----------
    A, E, C : ndarray
        The interval matrix A_0 + E diag(delta) C (:func:`interval_matrix`, in the units P is in).
    P : ndarray
        (n, n) the candidate Lyapunov matrix.
    lam : ndarray
        (K,) the S-procedure's multipliers, one per term.
    rho : float
        The contraction per tick to verify [-].

    Returns
    -------
    bool
        True when ||x+||_P <= rho ||x||_P is proved for every map of the interval matrix; False also for a
        non-finite P or lambda, or a negative lambda.
    """
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(lam)) and np.all(lam >= 0.0)):
        return False
    P = 0.5 * (P + P.T)
    n, K = A.shape[0], E.shape[1]
    M = _lmi(A, E, C, P, lam, rho)
    B = np.hstack([np.abs(A), np.abs(E)])
    absM = B.T @ np.abs(P) @ B
    absM[:n, :n] += rho**2 * np.abs(P) + np.abs(C).T @ (lam[:, None] * np.abs(C))
    absM[n:, n:] += np.diag(lam)
    err = 4.0 * gamma(2 * (n + K)) * float(np.linalg.norm(absM, "fro"))
    eig_err = 16.0 * (n + K) * U52 * float(np.linalg.norm(M, 2))
    p_err = 16.0 * n * U52 * float(np.linalg.norm(P, 2))
    return bool(np.max(np.linalg.eigvalsh(M)) + err + eig_err < 0.0 and np.min(np.linalg.eigvalsh(P)) > p_err)


def _solve(A: np.ndarray, E: np.ndarray, C: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray] | None:
    """A candidate (P, lambda) for the LMI at ``rho`` from the SDP (P >= I, M <= -eps I), or None."""
    import cvxpy as cp

    n, K = A.shape[0], E.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    lam = cp.Variable(K, nonneg=True)
    top = A.T @ P @ A - rho**2 * P + C.T @ cp.diag(lam) @ C
    off = A.T @ P @ E
    bot = E.T @ P @ E - cp.diag(lam)
    M = cp.bmat([[top, off], [off.T, bot]])
    cons = [P >> np.eye(n), 0.5 * (M + M.T) << -1e-8 * np.eye(n + K)]
    prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    try:
        with warnings.catch_warnings():  # an inaccurate answer is caught by verify, not by a warning
            warnings.simplefilter("ignore")
            prob.solve(solver=cp.CLARABEL)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if P.value is None or lam.value is None:
        return None
    return np.array(P.value), np.maximum(np.array(lam.value), 0.0)


def _preconditioner(Ah: np.ndarray) -> np.ndarray | None:
    """T_0 with T_0' T_0 = P_0, the nominal map's Lyapunov matrix (A' P_0 A - P_0 = -I), or None."""
    import scipy.linalg as sl

    try:
        P0 = sl.solve_discrete_lyapunov(Ah.T, np.eye(Ah.shape[0]))
        return np.linalg.cholesky(0.5 * (P0 + P0.T)).T
    except (np.linalg.LinAlgError, ValueError):
        return None


def _small_rate(P: np.ndarray, small: np.ndarray) -> float:
    """A bound on ||Delta x||_P / ||x||_P for every Delta with |Delta| <= ``small`` entrywise: with P = L L',
    ||L' Delta L^-T||_2 <= || |L'| small |L^-T| ||_2, widened by the float inverse's residual (inf if P is not
    positive definite)."""
    if not np.any(small):
        return 0.0
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return math.inf
    Li = np.linalg.inv(L)
    res = float(np.linalg.norm(Li @ L - np.eye(L.shape[0]), 2))
    if not res < 0.5:
        return math.inf
    return float(np.linalg.norm(np.abs(L.T) @ small @ np.abs(Li.T), 2)) * (1.0 + 4.0 * res) * (1.0 + 1e-6)


def _contraction(A0: np.ndarray, E: np.ndarray, C: np.ndarray, box: np.ndarray) -> tuple[float, np.ndarray] | None:
    """The smallest verified rho < 1 (bisection to :data:`RHO_TOL`) and its P in x~'s units, or None.

    The SDP is solved in coordinates where the nominal map's Lyapunov matrix (A_0' P_0 A_0 - P_0 = -I) is the
    identity (the slow integral mode makes P_0 ill-conditioned otherwise); terms whose size there is below
    :data:`SMALL_TERM` are left out of the SDP and added after it as a perturbation Delta with
    |Delta| <= sum_k |E_k| |C_k| entrywise (:func:`_small_rate`), so the verified rate is rho plus its bound;
    each kept term's E_k and C_k are balanced in norm (the same product) for the solver. Every check is made on
    the returned P in x~ / box coordinates, whatever coordinates found it."""
    if not (np.all(np.isfinite(A0)) and np.all(np.isfinite(E)) and np.all(np.isfinite(C))):
        return None
    D = box  # x^ = x~ / box: A^ = D^-1 A D, E^ = D^-1 E, C^ = C D
    Ah = A0 * D[None, :] / D[:, None]
    Eh = E / D[:, None] * (1.0 + 4 * U52)
    Ch = C * D[None, :] * (1.0 + 4 * U52)
    r0 = float(np.max(np.abs(np.linalg.eigvals(Ah))))
    T0 = _preconditioner(Ah) if r0 < 1.0 else None
    if T0 is None:
        return None
    Ti = np.linalg.inv(T0)
    At, Et, Ct = T0 @ Ah @ Ti, T0 @ Eh, Ch @ Ti
    big = np.linalg.norm(Et, axis=0) * np.linalg.norm(Ct, axis=1) > SMALL_TERM
    # each term's E_k and C_k balanced (E_k t, C_k / t: the same product, so the same set of maps) for the solver
    t = np.sqrt(np.linalg.norm(Ct[big], axis=1) / np.linalg.norm(Et[:, big], axis=0))
    Et, Ct = Et[:, big] * t[None, :], Ct[big] / t[:, None]
    Eb, Cb = Eh[:, big] * t[None, :], Ch[big] / t[:, None]
    small = np.abs(Eh[:, ~big]) @ np.abs(Ch[~big])

    def attempt(rho: float) -> np.ndarray | None:
        sol = _solve(At, Et, Ct, rho)
        if sol is None:
            return None
        Ph = T0.T @ sol[0] @ T0
        Ph = 0.5 * (Ph + Ph.T)
        if not verify(Ah, Eb, Cb, Ph, sol[1], rho):
            return None
        if not rho + _small_rate(Ph, small) < 1.0:
            return None
        return Ph

    lo, hi = r0, 1.0 - 1e-7
    best: tuple[float, np.ndarray] | None = None
    while hi - lo > RHO_TOL:  # feasibility is monotone in rho: the least verified rho to RHO_TOL
        mid = 0.5 * (lo + hi)
        Ph = attempt(mid)
        if Ph is not None:
            best, hi = (mid, Ph), mid
        else:
            lo = mid
    if best is None:
        return None
    rho, Ph = best
    rho_total = rho + _small_rate(Ph, small)
    Dinv = 1.0 / D
    return rho_total, Ph * Dinv[:, None] * Dinv[None, :]


def free_hold_step(
    law: JointLaw,
    controlled: int,
    goal_deg: float,
    payload: tuple[float, float],
    q_free: tuple[float, float] | None,
    arm_k: np.ndarray,
    T: float,
    v_sat: float,
) -> FreeHold | str:
    """The hold of one joint at its goal with the other joint free (module docstring; docs/stability/task.md,
    Lemma 8): the region B tried at the scales :data:`BOX_SCALES` of :data:`BOX_TEMPLATE`, the largest first,
    rho bisected to :data:`RHO_TOL`.

    Parameters
    ----------
    law : JointLaw
        The controlled joint's law.
    controlled : int
        The joint under control, 1 or 2.
    goal_deg : float
        Its goal [deg].
    payload : tuple of float
        The payload range [kg].
    q_free : tuple of float or None
        The interval Q of joint 2's angle [rad] when joint 2 is free; None when joint 1 is.
    arm_k : ndarray
        The arm's constants, :func:`~scara_gym.stability.task.arm.arm_constants`.
    T : float
        The period [s].
    v_sat : float
        The saturation [V] (the capture ellipsoid keeps the voltage inside it).

    Returns
    -------
    FreeHold or str
        The verified hold at the first scale certified, or why none was (in words).
    """
    t0 = time.perf_counter()
    c = controlled - 1
    why = "no box scale gave a verified contraction"
    for scale in BOX_SCALES:
        box = BOX_TEMPLATE * scale
        A0, E, C, a0, Ra = interval_matrix(law, c, goal_deg, box, q_free, payload, arm_k, T)
        got = _contraction(A0, E, C, box)
        if got is None:
            continue
        rho, P = got
        L = np.linalg.cholesky(P)
        f = norm_factor(P, L)
        if not math.isfinite(f):
            why = "the certificate's P is too ill-conditioned to bound its norms"
            continue
        Pinv = np.linalg.inv(P)
        res = float(np.linalg.norm(Pinv @ P - np.eye(N_R), 2))
        if not res < 1e-6:
            continue
        infl = f * (1.0 + 2.0 * res)  # sqrt(h' P^-1 h) for the true inverse, above the float one's
        norms = np.sqrt(np.maximum(np.diag(Pinv), 0.0)) * infl
        _, v_row, _, v_terms = _law_rows(law, c, goal_deg, box)
        nv = sum(math.sqrt(max(float(a @ Pinv @ a), 0.0)) for a in (v_row, *v_terms)) * infl * (1.0 + 1e-9)
        c_cap = float(min(np.min(box / norms), v_sat / nv)) * (1.0 - 1e-6)
        kappa = 0.0
        if q_free is not None:
            terms = [math.sqrt(max(float(a @ Pinv @ a), 0.0)) for a in (a0, *Ra)]
            kappa = (terms[0] + sum(terms[1:])) * infl * (1.0 + 1e-9)
        return FreeHold(controlled, goal_deg, P, rho, c_cap, kappa, q_free, box, time.perf_counter() - t0)
    return why


__all__ = ["BOX_SCALES", "BOX_TEMPLATE", "FreeHold", "free_hold_step", "interval_matrix", "verify"]
