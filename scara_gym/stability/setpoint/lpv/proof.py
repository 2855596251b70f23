"""The numpy proof of the 'lpv' method's common Lyapunov function: the conditions an SDP's answer must pass.

:func:`verify` accepts (P, tau) at a contraction rho only when the loop has the structure under which its vertices
cover its parameter box (:func:`vertices_cover_box`: every block's E_b or F_b is the same at all vertices;
docs/stability/vertex.md) and every vertex condition
Q_v = [A_v E_v]' P [A_v E_v] - blockdiag(rho^2 P - sum tau_b F_b' F_b, diag(tau)) <= 0,
recomputed in numpy, has lambda_max(Q_v) <= -1e-9 ||P|| after its floating-point error bound, with P positive
definite with that margin (:func:`verify_vertices`). :mod:`.sdp` proposes the candidates; a solver's status is never
read as a certificate.
"""

from __future__ import annotations

import math

import numpy as np

from scara_gym.stability.setpoint.assessment import SCALE
from scara_gym.stability.setpoint.lpv.loop import LoopLPV

FLOAT_SAFETY = 10.0
"""Factor on :func:`_rounding_bound`'s first-order floating-point error bound of the numpy check."""
VERIFY_MARGIN = 1e-9
"""Relative margin of the numpy check: lambda_max(Q_v) <= -VERIFY_MARGIN ||P||, lambda_min(P) >= it ||P||."""


def vertices_cover_box(loop: LoopLPV) -> bool:
    """Whether the vertex conditions of ``loop`` prove its whole parameter box: every block's E_b or F_b is the
    same at all vertices, so that for any x~ and ||Delta_b|| <= 1 the step A x~ + sum_b E_b Delta_b F_b x~ is
    multi-affine in the parameters and a convex combination of admissible vertex steps
    (docs/stability/vertex.md). The multipliers tau may differ per vertex either way.

    Parameters
    ----------
    loop : LoopLPV
        The loop's vertices and blocks.

    Returns
    -------
    bool
        True if the vertices cover the box.
    """
    for rs, ps in loop.blocks:
        Eb, Fb = loop.E[:, :, ps], loop.F[:, rs]
        if not (
            np.array_equal(Eb, np.broadcast_to(Eb[:1], Eb.shape))
            or np.array_equal(Fb, np.broadcast_to(Fb[:1], Fb.shape))
        ):
            return False
    return True


def verify(
    loop: LoopLPV, P: np.ndarray, tau: np.ndarray, rho: float, W: np.ndarray | None = None
) -> tuple[bool, float]:
    """The numpy proof: :func:`vertices_cover_box` and :func:`verify_vertices`.

    Parameters
    ----------
    loop, P, tau, rho, W
        As :func:`verify_vertices`.

    Returns
    -------
    ok : bool
        Whether the conditions hold.
    worst : float
        :func:`verify_vertices`' worst value (inf when the vertices do not cover the box).
    """
    if not vertices_cover_box(loop):
        return False, math.inf
    return verify_vertices(loop, P, tau, rho, W)


def verify_vertices(
    loop: LoopLPV, P: np.ndarray, tau: np.ndarray, rho: float, W: np.ndarray | None = None
) -> tuple[bool, float]:
    """The vertex conditions in numpy: every Q_v <= -VERIFY_MARGIN ||X|| at ``rho`` after its floating-point
    error, and X > 0 likewise, X = P in the coordinates x^ = W x (default: the scaled ones; a congruence changes
    no sign, it only sets the scale the margin is relative to). They prove the box only with
    :func:`vertices_cover_box`.

    Each p block is first scaled by the congruence diag(I, d_b I), d_b = sqrt(||X|| / tau_b), which changes no
    sign and keeps Q's entries near ||X|| (multipliers reach 1e14, and Q = E'XE - tau I would then lose its
    sign to rounding). The error bound (:func:`_rounding_bound`) covers forming Q and its eigenvalues.

    Parameters
    ----------
    loop : LoopLPV
        The loop's vertices and blocks.
    P : ndarray
        (10, 10) the candidate Lyapunov matrix.
    tau : ndarray
        (V, n_blocks) the S-procedure multipliers, >= 0.
    rho : float
        The contraction per tick to prove [-].
    W : ndarray or None
        The coordinates x^ = W x (None: the scaled ones).

    Returns
    -------
    ok : bool
        Whether every condition holds.
    worst : float
        The worst (lambda_max(Q_v) + its error bound) / ||X|| [-].
    """
    W = np.diag(SCALE) if W is None else W
    Wi = np.linalg.inv(W)
    X = Wi.T @ P @ Wi
    X = 0.5 * (X + X.T)
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(tau))) or np.any(tau < 0):
        return False, math.inf
    nx = float(np.linalg.norm(X, 2))
    n = X.shape[0]
    if float(np.linalg.eigvalsh(X)[0]) < VERIFY_MARGIN * nx + _rounding_bound(n, [np.abs(X)]):
        return False, math.inf
    As = W @ loop.A @ Wi
    Es = W @ loop.E
    Fs = loop.F @ Wi
    absX = np.abs(X)
    worst = -math.inf
    for v in range(As.shape[0]):
        d = np.ones(Es.shape[2])
        for b, (_, ps) in enumerate(loop.blocks):
            if tau[v, b] > 0:
                d[ps] = math.sqrt(nx / tau[v, b])
        AE = np.hstack([As[v], Es[v] * d])
        Q = AE.T @ X @ AE
        Q[:n, :n] -= rho * rho * X
        terms = [np.abs(AE).T @ absX @ np.abs(AE), rho * rho * absX]
        for b, (rs, ps) in enumerate(loop.blocks):
            FF = Fs[v, rs].T @ Fs[v, rs]
            Q[:n, :n] += tau[v, b] * FF
            k = ps.stop - ps.start
            Q[n + ps.start : n + ps.stop, n + ps.start : n + ps.stop] -= tau[v, b] * d[ps.start] ** 2 * np.eye(k)
            terms += [tau[v, b] * (np.abs(Fs[v, rs]).T @ np.abs(Fs[v, rs])), tau[v, b] * d[ps.start] ** 2 * np.eye(k)]
        Q = 0.5 * (Q + Q.T)
        err = _rounding_bound(Q.shape[0], terms)
        worst = max(worst, (float(np.linalg.eigvalsh(Q)[-1]) + err) / nx)
    return worst <= -VERIFY_MARGIN, worst


def _rounding_bound(m: int, terms: list[np.ndarray]) -> float:
    """An upper bound on the floating-point error of a computed m x m symmetric matrix's extreme eigenvalue, from
    the absolute values of the terms it was summed from: :data:`FLOAT_SAFETY` m^2 u sum ||term||_F (each
    product's and sum's rounding, |fl(A'XA) - A'XA| <= 2 m u |A|'|X||A| to first order, then the eigensolver's
    backward error, p(m) u ||Q||), u the unit roundoff."""
    u = float(np.finfo(float).eps) / 2.0
    return FLOAT_SAFETY * m * m * u * sum(float(np.linalg.norm(t)) for t in terms)


def verified_rho(loop: LoopLPV, P: np.ndarray, tau: np.ndarray, rho_sdp: float) -> float:
    """The smallest rho in [rho_sdp, 1) (bisection, 30 steps) that :func:`verify` accepts.

    Parameters
    ----------
    loop, P, tau
        As :func:`verify_vertices`.
    rho_sdp : float
        The contraction the SDP was asked for [-].

    Returns
    -------
    float
        The verified contraction per tick [-]; 1 if none.
    """
    lo, hi = rho_sdp, 1.0
    if not verify(loop, P, tau, hi - 1e-15)[0]:
        return 1.0
    if verify(loop, P, tau, lo)[0]:
        return lo
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if verify(loop, P, tau, mid)[0]:
            hi = mid
        else:
            lo = mid
    return hi


__all__ = [
    "FLOAT_SAFETY",
    "VERIFY_MARGIN",
    "verified_rho",
    "verify",
    "verify_vertices",
    "vertices_cover_box",
]
