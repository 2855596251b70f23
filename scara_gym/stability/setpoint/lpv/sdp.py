"""The SDP that proposes the 'lpv' method's common Lyapunov function (:mod:`scara_gym.stability.setpoint.lpv.loop`
builds the loop's vertices and norm-bounded blocks; :mod:`scara_gym.stability.setpoint.lpv.proof` proves it).

At every vertex v of the loop, with S-procedure multipliers tau >= 0,
Q_v = [A_v E_v]' P [A_v E_v] - blockdiag(rho^2 P - sum tau_b F_b' F_b, diag(tau)) <= 0.
Clarabel (through cvxpy) only proposes P and tau, in several forms (Schur, balanced, shaped), each retried with
other solver settings and, when its answer misses the check, re-centred at it (:func:`refine`). The proof is
:func:`~scara_gym.stability.setpoint.lpv.proof.verify` (in numpy, of its own module): the loop has the structure
under which its vertices cover its parameter box and every Q_v recomputed in numpy has lambda_max(Q_v) <= -1e-9
||P||, with P positive definite with that margin. A solver's status is never read as a certificate.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from scara_gym.stability.setpoint.assessment import SCALE
from scara_gym.stability.setpoint.ldi import N_STATE
from scara_gym.stability.setpoint.lpv.loop import LoopLPV
from scara_gym.stability.setpoint.lpv.proof import FLOAT_SAFETY as FLOAT_SAFETY
from scara_gym.stability.setpoint.lpv.proof import VERIFY_MARGIN as VERIFY_MARGIN
from scara_gym.stability.setpoint.lpv.proof import verified_rho as verified_rho
from scara_gym.stability.setpoint.lpv.proof import verify as verify
from scara_gym.stability.setpoint.lpv.proof import verify_vertices as verify_vertices
from scara_gym.stability.setpoint.lpv.proof import vertices_cover_box as vertices_cover_box

SOLVER_BASE: dict[str, float | int | bool] = {
    "max_iter": 300,
    "max_threads": 1,
    "tol_feas": 1e-8,
    "tol_gap_abs": 1e-8,
    "tol_gap_rel": 1e-8,
    "tol_ktratio": 1e-6,
    "equilibrate_enable": True,
    "static_regularization_constant": 1e-8,
    "presolve_enable": True,
    "chordal_decomposition_enable": True,
}
"""Every Clarabel option the solves depend on, fixed here rather than left to the release's defaults (a patch
release may change a default), with one solver thread: a parallel factorisation's sums may be taken in another
order with another thread count, and the verdict must not depend on the machine. The per-solve option sets below
are applied over it."""
CLARABEL_SETTINGS: dict[str, float | int | bool] = {**SOLVER_BASE}
"""Options of the Clarabel solves."""
CLARABEL_RETRIES: tuple[dict[str, float | int | bool], ...] = ({**SOLVER_BASE, "equilibrate_enable": False},)
"""Options tried when no SDP form's answer passes the numpy check with :data:`CLARABEL_SETTINGS`: without
Clarabel's equilibration the slow mode's tiny room (~1e-4 per tick) is not scaled away."""
LAST_STATUS = ["none"]
"""The last SDP's solver status (diagnostics only: never a proof)."""
TAU_LOG_RANGE = 80.0
""":func:`best_tau`'s log tau_b is clipped to this distance from its start (the p block's own need): a block
without uncertainty (F_b = 0) wants tau_b -> infinity, and an unbounded search runs past exp's range."""
TAU_LOG_MAX = 690.0
"""Absolute bound on :func:`best_tau`'s log tau (exp(690) is finite in float64)."""


def solver_environment() -> dict[str, Any]:
    """What a certificate's numbers may depend on beyond its inputs: the library versions, the CPU, and the thread
    counts (the certificate itself runs single-threaded:
    :func:`scara_gym.stability.setpoint.certify.single_threaded`).

    Returns
    -------
    dict of str to object
        The versions, the CPU and the thread counts by name (JSON-serialisable).
    """
    import importlib.metadata as md
    import os
    import platform

    from threadpoolctl import threadpool_info

    libs = {}
    for name in ("numpy", "scipy", "cvxpy", "clarabel", "numba"):
        try:
            libs[name] = md.version(name)
        except md.PackageNotFoundError:
            libs[name] = None
    blas = [
        {"api": p.get("internal_api"), "version": p.get("version"), "threads": p.get("num_threads")}
        for p in threadpool_info()
        if p.get("user_api") == "blas"
    ]
    return {
        "libraries": libs,
        "blas": blas,
        "threads_env": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")},
        "certificate_threads": 1,
        "solver_threads": SOLVER_BASE["max_threads"],
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
    }


def _balance(loop: LoopLPV, rho: float) -> np.ndarray:
    """A congruence W (x^ = W x) that makes the mean vertex's Lyapunov function the identity: W = L0' S with
    (A0 / rho0)' P0 (A0 / rho0) - P0 + I = 0 in the scaled coordinates (conditioning only: any W is sound)."""
    S, Si = np.diag(SCALE), np.diag(1.0 / SCALE)
    A0 = S @ loop.A.mean(axis=0) @ Si
    r0 = float(np.max(np.abs(np.linalg.eigvals(A0))))
    rho0 = max(rho, r0 * (1.0 + 1e-7), 1e-12)
    P0 = solve_discrete_lyapunov((A0 / rho0).T, np.eye(N_STATE))
    P0 = 0.5 * (P0 + P0.T)
    try:
        L0 = np.linalg.cholesky(P0 / float(np.linalg.eigvalsh(P0)[0]))
    except np.linalg.LinAlgError:
        return S
    return L0.T @ S


def _balance_blocks(loop: LoopLPV, Es: np.ndarray, Fs: np.ndarray, unit_f: bool = False) -> list[np.ndarray]:
    """Scale each block in place (p_b -> p_b / s_b: E_b s_b, F_b / s_b; tau_b F_b'F_b is unchanged by it):
    ``unit_f`` makes ||F_b|| = 1, else ||E_b s_b|| = ||F_b / s_b||. Returns the s_b per vertex."""
    sbs = []
    for rs, ps in loop.blocks:
        fb = np.maximum(np.linalg.norm(Fs[:, rs], 2, axis=(1, 2)), 1e-300)
        eb = np.maximum(np.linalg.norm(Es[:, :, ps], 2, axis=(1, 2)), 1e-300)
        sb = fb if unit_f else np.sqrt(fb / eb)
        Fs[:, rs] /= sb[:, None, None]
        Es[:, :, ps] *= sb[:, None, None]
        sbs.append(sb)
    return sbs


def _multiplier_blocks(Fv: np.ndarray, blocks: tuple[tuple[slice, slice], ...], n: int, m: int) -> list[np.ndarray]:
    """The matrix each S-procedure multiplier tau_b adds to -Q_v (m x m): -F_b'F_b in the x block, I in its p
    block (``Fv`` one vertex's F in the coordinates at hand)."""
    Gs = []
    for rs, ps in blocks:
        G = np.zeros((m, m))
        G[:n, :n] = -(Fv[rs].T @ Fv[rs])
        G[n + ps.start : n + ps.stop, n + ps.start : n + ps.stop] = np.eye(ps.stop - ps.start)
        Gs.append(G)
    return Gs


def _vertex_blocks(
    loop: LoopLPV, W: np.ndarray, ts: np.ndarray, rho: float, Es: np.ndarray, Fs: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray, list[np.ndarray]]]:
    """Per vertex, in the coordinates W (x^ = W x) at X = I: -Q_v with the multipliers ``ts`` (in the blocks'
    scaled units of ``Es``, ``Fs``), [A_v E_v], and the matrix each multiplier's change adds to -Q_v (the
    constant part the SDPs of :func:`solve_sdp` and :func:`refine` add their linear part to)."""
    n, m = N_STATE, N_STATE + Es.shape[2]
    As = W @ loop.A @ np.linalg.inv(W)
    out = []
    for v in range(As.shape[0]):
        AE = np.hstack([As[v], Es[v]])
        C = -(AE.T @ AE)
        C[:n, :n] += rho * rho * np.eye(n)
        Gs = _multiplier_blocks(Fs[v], loop.blocks, n, m)
        for b, G in enumerate(Gs):
            C = C + ts[v, b] * G
        out.append((C, AE, Gs))
    return out


def _solve(prob: object, settings: dict[str, float | int | bool] | None = None) -> bool:
    """Solve with Clarabel (``settings``, default :data:`CLARABEL_SETTINGS`); False (and the reason in
    :data:`LAST_STATUS`) when the solver fails."""
    import cvxpy as cp

    assert isinstance(prob, cp.Problem)
    try:
        with warnings.catch_warnings():  # 'inaccurate' is recorded in LAST_STATUS; the numpy check decides
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver="CLARABEL", **(CLARABEL_SETTINGS if settings is None else settings))
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # a solver failure (Clarabel's Rust panics included) is no answer
        LAST_STATUS[0] = f"solver failed: {type(exc).__name__}"
        return False
    iters = getattr(prob.solver_stats, "num_iters", None)
    LAST_STATUS[0] = f"{prob.status} ({iters} iterations)"
    return True


def solve_sdp(
    loop: LoopLPV, rho: float, mu: float = 0.0, settings: dict[str, float | int | bool] | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """A candidate (P, tau) from the SDP at contraction ``rho`` (Clarabel); None if the solver finds none. Only a
    candidate: the proof is :func:`~.proof.verify`.

    In balanced coordinates (:func:`_balance`) X = I + Y; each vertex's block matrix -Q_v is written as its
    constant part at Y = 0, tau = 0 (computed in numpy: small entries, no cancellation left to the solver)
    plus a part linear in (Y, tau), without a Schur complement. Objective: the smallest s with Y <= s I, X >= 1e-3 I
    (P stays near the mean vertex's Lyapunov function).

    Parameters
    ----------
    loop : LoopLPV
        The loop's vertices and blocks.
    rho : float
        The contraction per tick asked [-].
    mu : float
        Extra margin asked of each vertex condition [-].
    settings : dict or None
        Clarabel's settings (None: :data:`SOLVER_BASE` and the defaults).

    Returns
    -------
    tuple of ndarray or None
        (P (10, 10), tau (V, n_blocks)), or None.
    """
    import cvxpy as cp

    W = _balance(loop, rho)
    Es = W @ loop.E
    Fs = loop.F @ np.linalg.inv(W)
    nv, n, n_p = Es.shape
    sbs = _balance_blocks(loop, Es, Fs)
    nb = len(loop.blocks)
    Y = cp.Variable((n, n), symmetric=True)
    s = cp.Variable()
    tau = cp.Variable((nv, max(nb, 1)), nonneg=True)
    cons = [Y << s * np.eye(n), Y >> -(1.0 - 1e-3) * np.eye(n)]
    m = n + n_p
    # a congruence of every vertex constraint (it changes no sign) that makes the mean vertex's constant part
    # the identity in its x block: the slow mode's room (~1 - rho) and the fast modes' (~1) get one scale
    A0 = (W @ loop.A @ np.linalg.inv(W)).mean(axis=0)
    C0 = rho * rho * np.eye(n) - A0.T @ A0
    w0, U0 = np.linalg.eigh(0.5 * (C0 + C0.T))
    Tc = np.eye(m)
    if w0[0] > 0:
        Tc[:n, :n] = U0 @ np.diag(w0**-0.5) @ U0.T
    Jx = np.zeros((m, n))
    Jx[:n] = np.eye(n)
    for v, (C, AE, Gs) in enumerate(_vertex_blocks(loop, W, np.zeros((nv, nb)), rho, Es, Fs)):
        lin = -(AE.T @ Y @ AE)
        lin = lin + rho * rho * (Jx @ Y @ Jx.T)
        for b, G in enumerate(Gs):
            lin = lin + tau[v, b] * G
        Mv = Tc.T @ (C + lin) @ Tc
        cons.append(0.5 * (Mv + Mv.T) >> mu * np.eye(m))
    prob = cp.Problem(cp.Minimize(s), cons)
    if not _solve(prob, settings):
        return None
    if Y.value is None or (nb and tau.value is None):
        return None
    Xv = np.eye(n) + 0.5 * (Y.value + Y.value.T)
    tv = np.maximum(np.asarray(tau.value), 0.0)[:, :nb] if nb else np.zeros((nv, 0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a non-finite tau fails the numpy check
        for b in range(nb):  # back to the blocks' own units: tau_b (F_b / s_b)'(F_b / s_b) = (tau_b / s_b^2) F_b'F_b
            tv[:, b] /= sbs[b] * sbs[b]
    return W.T @ Xv @ W, tv if nb else np.zeros((nv, 0))


def _q_parts(loop: LoopLPV, X: np.ndarray, W: np.ndarray, v: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Q_v at tau = 0 and rho = 0 (``base``) and the matrix each block's tau multiplies, in the coordinates W."""
    Wi = np.linalg.inv(W)
    AE = np.hstack([W @ loop.A[v] @ Wi, W @ loop.E[v]])
    n = X.shape[0]
    m = AE.shape[1]
    base = AE.T @ X @ AE
    return base, [-G for G in _multiplier_blocks(loop.F[v] @ Wi, loop.blocks, n, m)]


def best_tau(loop: LoopLPV, P: np.ndarray, rho: float, W: np.ndarray) -> tuple[np.ndarray, float]:
    """S-procedure multipliers for a fixed P: per vertex, tau >= 0 minimising lambda_max(Q_v) / ||X|| (a convex
    function of tau; Powell's method on log tau from a balanced start, clipped to :data:`TAU_LOG_RANGE` around
    it). Any tau is sound: :func:`~.proof.verify` checks it.

    Parameters
    ----------
    loop : LoopLPV
        The loop's vertices and blocks.
    P : ndarray
        (10, 10) the Lyapunov matrix.
    rho : float
        The contraction per tick [-].
    W : ndarray
        The coordinates x^ = W x.

    Returns
    -------
    tau : ndarray
        (V, n_blocks) the multipliers.
    worst : float
        The worst lambda_max / ||X|| [-].
    """
    from scipy.optimize import minimize

    Wi = np.linalg.inv(W)
    X = Wi.T @ P @ Wi
    X = 0.5 * (X + X.T)
    nx = float(np.linalg.norm(X, 2))
    n = X.shape[0]
    nv, nb = loop.A.shape[0], len(loop.blocks)
    tau = np.zeros((nv, nb))
    worst = -math.inf
    for v in range(nv):
        base, parts = _q_parts(loop, X, W, v)
        base = base.copy()
        base[:n, :n] -= rho * rho * X

        need = [float(np.linalg.norm(-G[n:, n:] @ base[n:, n:], 2)) for G in parts]
        th0 = np.array([math.log(min(max(x, 1e-300), 1e300)) if math.isfinite(x) else 0.0 for x in need])
        lo = np.maximum(th0 - TAU_LOG_RANGE, -TAU_LOG_MAX)
        hi = np.minimum(th0 + TAU_LOG_RANGE, TAU_LOG_MAX)

        def lam(
            th: np.ndarray,
            base: np.ndarray = base,
            parts: list[np.ndarray] = parts,
            lo: np.ndarray = lo,
            hi: np.ndarray = hi,
        ) -> float:
            Q = base + sum(math.exp(t) * G for t, G in zip(np.clip(th, lo, hi), parts, strict=True))
            if not np.all(np.isfinite(Q)):
                return math.inf
            return float(np.linalg.eigvalsh(0.5 * (Q + Q.T))[-1]) / nx

        if nb == 0:
            worst = max(worst, lam(np.zeros(0)))
            continue
        # start: tau_b = ||E_b' X E_b|| (the p block's own need), a common factor scanned on a log grid; the
        # search runs on log tau clipped to [lo, hi] (flat outside), so exp never overflows
        best = min((lam(th0 + k), k) for k in np.linspace(-4.0, 12.0, 17))
        th = th0 + best[1]
        res = minimize(lam, th, method="Powell", options={"xtol": 1e-3, "ftol": 1e-12, "maxfev": 4000})
        th = np.clip(res.x if np.all(np.isfinite(res.x)) and res.fun < best[0] else th, lo, hi)
        tau[v] = np.exp(th)
        worst = max(worst, lam(th))
    return tau, worst


def _shape_constraints(X: object, t: object, shape: tuple[np.ndarray, np.ndarray, np.ndarray], S: np.ndarray) -> list:
    """d' X d <= 1 for the disturbance rows and h' X^-1 h <= t bound_h^2 (Schur) in the scaled coordinates."""
    import cvxpy as cp

    H, bounds, D = shape
    Hs, Ds = H @ np.linalg.inv(S), D @ S.T
    sc = float(np.max(np.abs(Ds))) if Ds.size else 1.0  # d' X d <= 1 in units where the disturbances are O(1)
    cons = [X >> 1e-9 * np.eye(S.shape[0])]
    cons += [cp.quad_form(d / sc, X) <= 1.0 / sc**2 for d in Ds]
    for h, bd in zip(Hs, bounds, strict=True):
        cons.append(cp.bmat([[X, h[:, None]], [h[None, :], cp.reshape(t * bd * bd, (1, 1), order="F")]]) >> 0)
    return cons


def solve_sdp_schur(
    loop: LoopLPV,
    rho: float,
    mu: float = 1e-7,
    unit_f: bool = True,
    shape: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    settings: dict[str, float | int | bool] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The same SDP in Schur form in the scaled coordinates (X >= I, minimise t with X <= t I): the fallback
    when :func:`solve_sdp` fails (solvers differ in which form they handle); a candidate only.

    Parameters
    ----------
    loop, rho, mu
        As :func:`solve_sdp`.
    unit_f : bool
        Scale each block to ||F_b|| = 1 (else balance ||E_b|| = ||F_b||).
    shape : tuple of ndarray or None
        (H, bounds, D): shape the invariant ellipsoid instead (d' P d <= 1 for the disturbance vectors D, minimise
        max_h h' P^-1 h / bound_h^2 over the functionals H: the region the containment step will imply, per unit
        disturbance).
    settings : dict or None
        Clarabel's settings (None: :data:`SOLVER_BASE` and the defaults).

    Returns
    -------
    tuple of ndarray or None
        (P (10, 10), tau (V, n_blocks)), or None if the solver finds none.
    """
    import cvxpy as cp

    S, Si = np.diag(SCALE), np.diag(1.0 / SCALE)
    As, Es, Fs = S @ loop.A @ Si, S @ loop.E, loop.F @ Si
    nv, n, n_p = Es.shape
    nb = len(loop.blocks)
    sbs = _balance_blocks(loop, Es, Fs, unit_f)
    X = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    tau = cp.Variable((nv, max(nb, 1)), nonneg=True)
    cons = [X >> np.eye(n), X << t * np.eye(n)] if shape is None else _shape_constraints(X, t, shape, S)
    for v in range(nv):
        top = rho * rho * X - (mu * np.eye(n) if shape is None else 0.0)
        for b, (rs, _) in enumerate(loop.blocks):
            top = top - tau[v, b] * (Fs[v, rs].T @ Fs[v, rs])
        if nb:
            dvec = []
            for b, (_, ps) in enumerate(loop.blocks):
                dvec += [tau[v, b]] * (ps.stop - ps.start)
            D = (1.0 - 1e-6) * cp.diag(cp.hstack(dvec)) - (mu * np.eye(n_p) if shape is None else 0.0)
            M = cp.bmat(
                [
                    [top, np.zeros((n, n_p)), As[v].T @ X],
                    [np.zeros((n_p, n)), D, Es[v].T @ X],
                    [X @ As[v], X @ Es[v], X],
                ]
            )
        else:
            M = cp.bmat([[top, As[v].T @ X], [X @ As[v], X]])
        cons.append(0.5 * (M + M.T) >> 0)
    prob = cp.Problem(cp.Minimize(t), cons)
    if not _solve(prob, settings):
        return None
    if X.value is None:
        return None
    tv = np.maximum(np.asarray(tau.value), 0.0)[:, :nb] if nb else np.zeros((nv, 0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a non-finite tau fails the numpy check
        for b in range(nb):
            tv[:, b] /= sbs[b] * sbs[b]
    Xv = 0.5 * (X.value + X.value.T)
    return S @ Xv @ S, tv


REFINE_ITERATIONS = 8
"""Re-centrings :func:`refine` makes at most (one suffices from a solver's inaccurate answer; the mean vertex's
Lyapunov function needs more)."""
REFINE_STALL = 0.05
""":func:`refine` stops when a re-centring raises the smallest eigenvalue by less than this fraction."""
REFINE_CANDIDATES = 3
""":func:`lyapunov_candidate` re-centres at most this many of the answers that missed the check (a failing set
costs about one solve per re-centring)."""
REFINE_TRUST = 0.5
"""Trust region of one re-centring: -t I <= Y <= t I in the candidate's own coordinates (X = I + Y)."""
REFINE_SETTINGS: tuple[dict[str, float | int | bool], ...] = (
    {**SOLVER_BASE, "equilibrate_enable": False},
    {**SOLVER_BASE},
    {**SOLVER_BASE, "equilibrate_enable": False, "static_regularization_constant": 1e-6},
)
"""Clarabel options one re-centring tries in turn until one returns an answer: without equilibration first;
the others rescue the cases where it stops with a numerical error."""


def refine(
    loop: LoopLPV,
    P: np.ndarray,
    tau: np.ndarray,
    rho: float,
    iterations: int = REFINE_ITERATIONS,
    trust: float = REFINE_TRUST,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Re-centre the SDP at a candidate (P, tau) that misses :func:`~.proof.verify`.

    In coordinates where P is the identity (x^ = W x, W'W = P), each vertex's -Q_v at the candidate is computed in
    numpy, and Clarabel only finds a correction (Y, dtau), -trust I <= Y <= trust I, tau + dtau >= 0, maximising the
    smallest eigenvalue of every corrected -Q_v; repeated up to ``iterations`` times, until :func:`verify` accepts or
    the gain stalls (:data:`REFINE_STALL`). Why: the interior-point answer is accurate to about 1e-8 of the problem's
    scale, which the slow integral mode's room (5e-5 .. 1.6e-3 per tick) does not survive; around the candidate the
    small numbers are in the constant part, exact, and the solver's error is relative to the correction.

    Parameters
    ----------
    loop : LoopLPV
        The loop's vertices and blocks.
    P, tau
        The candidate that missed, as :func:`~.proof.verify_vertices` takes it.
    rho : float
        The contraction per tick to prove [-].
    iterations : int
        Most re-centrings.
    trust : float
        The bound of each correction ||Y|| in the candidate's coordinates [-].

    Returns
    -------
    tuple of ndarray or None
        (P, tau) that pass :func:`~.proof.verify`, or None; a candidate only.
    """
    import cvxpy as cp

    Sd, Si = np.diag(SCALE), np.diag(1.0 / SCALE)
    n, nb = N_STATE, len(loop.blocks)
    t_last = -math.inf
    for _ in range(max(1, iterations)):
        Xs = Si @ P @ Si
        try:
            W = np.linalg.cholesky(0.5 * (Xs + Xs.T)).T @ Sd
        except np.linalg.LinAlgError:
            return None
        Es, Fs = W @ loop.E, loop.F @ np.linalg.inv(W)
        sb = np.array(_balance_blocks(loop, Es, Fs)).T.reshape(loop.A.shape[0], nb)  # (V, n_blocks)
        ts = tau * sb * sb
        m = n + Es.shape[2]
        Y = cp.Variable((n, n), symmetric=True)
        dt = cp.Variable(ts.shape)
        t = cp.Variable()
        cons = [Y << trust * np.eye(n), Y >> -trust * np.eye(n), ts + dt >= 0]
        Jx = np.zeros((m, n))
        Jx[:n] = np.eye(n)
        for v, (C, AE, Gs) in enumerate(_vertex_blocks(loop, W, ts, rho, Es, Fs)):
            M = C - AE.T @ Y @ AE + rho * rho * (Jx @ Y @ Jx.T)
            for b, G in enumerate(Gs):
                M = M + dt[v, b] * G
            cons.append(0.5 * (M + M.T) >> t * np.eye(m))
        prob = cp.Problem(cp.Maximize(t), cons)
        if not any(_solve(prob, st) and Y.value is not None and dt.value is not None for st in REFINE_SETTINGS):
            return None
        X = np.eye(n) + 0.5 * (Y.value + Y.value.T)
        P = W.T @ X @ W
        P = 0.5 * (P + P.T)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # non-finite: the check fails it
            tau = np.maximum(ts + dt.value, 0.0) / (sb * sb)
        if verify(loop, P, tau, rho)[0]:
            return P, tau
        if t_last > -math.inf and float(t.value) - t_last < REFINE_STALL * abs(t_last):
            return None
        t_last = float(t.value)
    return None


def lyapunov_candidate(
    loop: LoopLPV,
    rho_sdp: float,
    shape: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    quick: bool = False,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(P, tau, rho): the first SDP form whose answer the numpy check accepts, with its verified contraction.

    The forms (:func:`verified_rho` gives the contraction): the shaped Schur form (``shape``), the plain Schur form,
    the balanced form (:func:`solve_sdp`), the Schur form with balanced blocks, each with :data:`CLARABEL_SETTINGS`,
    then with each of :data:`CLARABEL_RETRIES`; if none passes, the first :data:`REFINE_CANDIDATES` answers
    re-centred (:func:`refine`), or, when the solver gave none, the mean vertex's Lyapunov function with the
    multipliers of :func:`best_tau`.

    Parameters
    ----------
    loop : LoopLPV
        The loop's vertices and blocks.
    rho_sdp : float
        The contraction per tick asked of the SDP [-].
    shape : tuple of ndarray or None
        (H, bounds, D) of the shaped form (:func:`solve_sdp_schur`); None: the shaped form is skipped.
    quick : bool
        The first form only, with :data:`CLARABEL_SETTINGS`, and no re-centring. Where it finds a P, it is the P of
        the full search (the full search returns its first form's answer when that passes); where it does not, the
        full search might still: a quick 'no' is for a caller that has a cheaper way on (a cover that splits the
        cell), not a verdict at the last resort.

    Returns
    -------
    tuple or None
        (P (10, 10), tau (V, n_blocks), rho [-]), or None if nothing passes.
    """
    missed: list[tuple[np.ndarray, np.ndarray]] = []
    for st in (CLARABEL_SETTINGS,) if quick else (CLARABEL_SETTINGS, *CLARABEL_RETRIES):
        attempts = [
            lambda st=st: solve_sdp_schur(loop, rho_sdp, settings=st),
            lambda st=st: solve_sdp(loop, rho_sdp, settings=st),
            lambda st=st: solve_sdp_schur(loop, rho_sdp, unit_f=False, settings=st),
        ]
        if shape is not None:
            attempts.insert(0, lambda st=st: solve_sdp_schur(loop, rho_sdp, shape=shape, settings=st))
        for attempt in attempts[:1] if quick else attempts:
            sol = attempt()
            if sol is None:
                continue
            rho = verified_rho(loop, sol[0], sol[1], rho_sdp)
            if rho < 1.0:
                return sol[0], sol[1], rho
            missed.append(sol)
    if quick:
        return None
    if not missed:
        W = _balance(loop, rho_sdp)
        P0 = W.T @ W
        missed.append((P0, best_tau(loop, P0, rho_sdp, W)[0]))
    for sol in missed[:REFINE_CANDIDATES]:
        found = refine(loop, sol[0], sol[1], rho_sdp)
        if found is not None:
            return found[0], found[1], verified_rho(loop, found[0], found[1], rho_sdp)
    return None


__all__ = [
    "CLARABEL_RETRIES",
    "CLARABEL_SETTINGS",
    "LAST_STATUS",
    "REFINE_CANDIDATES",
    "REFINE_ITERATIONS",
    "REFINE_SETTINGS",
    "REFINE_STALL",
    "REFINE_TRUST",
    "SOLVER_BASE",
    "TAU_LOG_MAX",
    "TAU_LOG_RANGE",
    "best_tau",
    "lyapunov_candidate",
    "refine",
    "solve_sdp",
    "solve_sdp_schur",
    "solver_environment",
]
