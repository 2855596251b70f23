"""True system norms: the H-infinity norm of discrete LTI systems and of the thesis' plant (5.10).

* :func:`hinf_norm` computes ||G||_inf = sup_{|z|=1} sigma_max(G(z)) of a stable discrete state-space
  system to a relative tolerance: a dense grid gives a lower bound, then the Bruinsma-Steinbuch iteration on
  the Hamiltonian of the bilinear (Cayley) transform s = (z - 1)/(z + 1) proves the upper bound (no
  imaginary-axis eigenvalue at gamma means ||G|| < gamma). :func:`hinf_below` is the single test. A system
  with a pole on or outside the unit circle has an infinite H-infinity norm (``math.inf``): it is not a
  bounded operator on l2, whatever a finite grid shows.
* :func:`plant_norm_report` applies this to P(z) of (5.10): P has a pole at z = 1 (each joint is an
  integrator), so ||P|| = inf, not 0.0179. sigma_max(P(e^{jwT})) equals 0.0179 near 66 Hz (a point on a
  decreasing curve, no supremum). With the 4-digit coefficients the thesis prints, the cubic denominator
  z^3 - 2.989 z^2 + 2.977 z - 0.9886 has a root at 1.0846 and the quadratic z^2 - 1.989 z + 0.9886 one at
  1.0152: the printed model is even unstable.

python-control is imported inside the functions that use it: it loads scipy.signal, slow to import, which the
circle certificate and the tuning objective never need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from scara_gym.errors import ParameterError, check_positive
from scara_gym.linear import discrete_transfer_matrix, printed_transfer_matrix, zoh
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, ArmParams
from scara_gym.stability.published.thesis import THESIS_PLANT_NORM

if TYPE_CHECKING:
    import control

TFMatrix = list[list["control.TransferFunction"]]

PRINTED_510: tuple[tuple[tuple[np.ndarray, np.ndarray], ...], ...] = (
    (
        (np.array([0.0003865, 0.00000181, -0.0003834]), np.array([1.0, -2.989, 2.977, -0.9886])),
        (np.array([-0.0001782, -0.0001775]), np.array([1.0, -1.989, 0.9886])),
    ),
    (
        (np.array([-0.0003702, -0.0003688]), np.array([1.0, -1.989, 0.9886])),
        (np.array([0.001483, 0.000001755, -0.001474]), np.array([1.0, -2.989, 2.977, -0.9886])),
    ),
)
"""(num, den) of P11, P12, P21, P22 of (5.10) with the coefficients printed in the thesis (z powers, highest
first)."""


def printed_510_matrix(dt: float = SAMPLE_TIME) -> TFMatrix:
    """P(z) of (5.10) with the thesis' printed 4-digit coefficients.

    Parameters
    ----------
    dt : float
        Sampling period [s] of the transfer functions.

    Returns
    -------
    list of list of control.TransferFunction
        The 2x2 elements [deg/V] (:data:`PRINTED_510`).
    """
    import control

    return [[control.tf(n, d, dt) for n, d in row] for row in PRINTED_510]


def _tf_coeffs(g: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    return np.ravel(g.num[0][0]).astype(float), np.ravel(g.den[0][0]).astype(float)


def frequency_response(P: TFMatrix, f_hz: np.ndarray, dt: float = SAMPLE_TIME) -> np.ndarray:
    """P(e^{j 2 pi f dt}) of a nested-list transfer matrix at frequencies f_hz [Hz].

    Parameters
    ----------
    P : list of list of control.TransferFunction
        The discrete transfer matrix (rows x cols elements).
    f_hz : ndarray
        Frequencies [Hz].
    dt : float
        Sampling period [s].

    Returns
    -------
    ndarray
        The complex responses, shape (N, rows, cols), in the unit of ``P``.
    """
    z = np.exp(2j * np.pi * np.asarray(f_hz, dtype=float) * dt)
    out = np.empty((z.size, len(P), len(P[0])), dtype=complex)
    for i, row in enumerate(P):
        for j, g in enumerate(row):
            n, d = _tf_coeffs(g)
            out[:, i, j] = np.polyval(n, z) / np.polyval(d, z)
    return out


def sigma_max(P: TFMatrix, f_hz: np.ndarray, dt: float = SAMPLE_TIME) -> np.ndarray:
    """Largest singular value of P(e^{j 2 pi f dt}) at each frequency [deg/V].

    Parameters
    ----------
    P, f_hz, dt
        As :func:`frequency_response`.

    Returns
    -------
    ndarray
        sigma_max at each frequency, shape (N,), in the unit of ``P`` [deg/V].
    """
    return np.linalg.svd(frequency_response(P, f_hz, dt), compute_uv=False)[:, 0]


def crossing_frequencies(
    P: TFMatrix, level: float = THESIS_PLANT_NORM, dt: float = SAMPLE_TIME, n: int = 20001
) -> tuple[float, ...]:
    """Frequencies [Hz] in (0, Nyquist) where sigma_max(P) crosses ``level`` (grid of n log-spaced points,
    each crossing refined by bisection to 1e-9 relative).

    Parameters
    ----------
    P : list of list of control.TransferFunction
        The discrete transfer matrix.
    level : float
        The level, > 0, in the unit of ``P`` [deg/V] (default the thesis' plant norm 0.0179).
    dt : float
        Sampling period [s].
    n : int
        Number of grid points.

    Returns
    -------
    tuple of float
        The crossings [Hz], ascending.

    Raises
    ------
    ParameterError
        If ``level`` is not finite and > 0.
    """
    check_positive("level", level)
    nyq = 0.5 / dt
    f = np.geomspace(nyq * 1e-6, nyq * (1 - 1e-9), n)
    s = sigma_max(P, f, dt) - level
    idx = np.nonzero(np.sign(s[:-1]) * np.sign(s[1:]) < 0)[0]
    out = []
    for k in idx:
        lo, hi = f[k], f[k + 1]
        slo = s[k]
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            sm = float(sigma_max(P, np.array([mid]), dt)[0] - level)
            if np.sign(sm) == np.sign(slo):
                lo, slo = mid, sm
            else:
                hi = mid
            if hi - lo <= 1e-9 * hi:
                break
        out.append(float(0.5 * (lo + hi)))
    return tuple(out)


def poles(P: TFMatrix) -> np.ndarray:
    """All roots of the element denominators of a transfer matrix (with repetitions across elements).

    Parameters
    ----------
    P : list of list of control.TransferFunction
        The discrete transfer matrix.

    Returns
    -------
    ndarray
        The poles (complex, z plane).
    """
    return np.concatenate([np.roots(_tf_coeffs(g)[1]) for row in P for g in row])


# ------------------------------------------------------------------------------------- state-space H-inf


def _check_ss(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, ...]:
    A, B, C, D = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, C, D))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise ParameterError(f"inconsistent state-space shapes A{A.shape} B{B.shape} C{C.shape} D{D.shape}")
    return A, B, C, D


def spectral_radius(A: np.ndarray) -> float:
    """max |eig(A)| (0 for an empty matrix).

    Parameters
    ----------
    A : ndarray
        A square matrix.

    Returns
    -------
    float
        Its spectral radius.
    """
    A = np.asarray(A, dtype=float)
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def _cayley(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, ...]:
    """Continuous realisation of G((1 + s)/(1 - s)): same H-inf norm, unit circle -> imaginary axis."""
    n = A.shape[0]
    Ai = np.linalg.inv(A + np.eye(n))
    return Ai @ (A - np.eye(n)), math.sqrt(2.0) * Ai @ B, math.sqrt(2.0) * C @ Ai, D - C @ Ai @ B


def _hamiltonian_crossings(
    Ac: np.ndarray, Bc: np.ndarray, Cc: np.ndarray, Dc: np.ndarray, gamma: float
) -> np.ndarray | None:
    """Imaginary-axis eigenvalue frequencies (s = j w, w >= 0) of the gamma-Hamiltonian; None if
    sigma_max(Dc) >= gamma (then ||G|| >= gamma already)."""
    m = Bc.shape[1]
    p = Cc.shape[0]
    if np.linalg.norm(Dc, 2) >= gamma:
        return None
    R = gamma**2 * np.eye(m) - Dc.T @ Dc
    Ri = np.linalg.inv(R)
    A1 = Ac + Bc @ Ri @ Dc.T @ Cc
    Hm = np.block([[A1, Bc @ Ri @ Bc.T], [-Cc.T @ (np.eye(p) + Dc @ Ri @ Dc.T) @ Cc, -A1.T]])
    ev = np.linalg.eigvals(Hm)
    scale = max(1.0, float(np.max(np.abs(ev))))
    tol = 1e-9 * scale
    on_axis = ev[np.abs(ev.real) <= tol + 1e-6 * np.abs(ev.imag)]
    # the relative term catches numerically smeared pairs; they are checked by evaluation below anyway
    return np.sort(np.abs(on_axis.imag))


def freq_response_ss(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """G(e^{j theta}) = D + C (zI - A)^-1 B at angles theta [rad/sample].

    Parameters
    ----------
    A, B, C, D : ndarray
        The discrete state-space system, shapes (n, n), (n, m), (p, n), (p, m).
    theta : ndarray
        Angles [rad/sample], shape (N,).

    Returns
    -------
    ndarray
        The complex responses, shape (N, p, m).
    """
    z = np.exp(1j * np.asarray(theta, dtype=float))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (z.size, *D.shape)).copy()
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        CV = C @ V
        ViB = np.linalg.solve(V, B)
        res = 1.0 / (z[:, None] - lam[None, :])  # (N, n)
        return D[None] + (CV[None] * res[:, None, :]) @ ViB
    M = z[:, None, None] * np.eye(n)[None] - A[None]
    return D[None] + C[None] @ np.linalg.solve(M, np.broadcast_to(B, (z.size, *B.shape)))


def default_grid(n: int = 400) -> np.ndarray:
    """Angles [rad/sample]: 0, a log grid from 1e-6 to pi and pi itself.

    Parameters
    ----------
    n : int
        Number of angles in all.

    Returns
    -------
    ndarray
        The angles [rad/sample], shape (n,), ascending.
    """
    return np.concatenate([[0.0], np.geomspace(1e-6, math.pi, n - 2), [math.pi]])


def _sig(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, theta: np.ndarray) -> np.ndarray:
    return np.linalg.svd(freq_response_ss(A, B, C, D, theta), compute_uv=False)[:, 0]


@dataclass(frozen=True)
class HinfResult:
    """||G||_inf in [lower, upper] (upper proven by a Hamiltonian test), attained near ``theta_peak``.

    Attributes
    ----------
    lower : float
        A value of sigma_max(G) found (a lower bound of the norm), in the unit of G.
    upper : float
        The proven upper bound (math.inf: not proven, or G unstable).
    theta_peak : float
        The angle of ``lower`` [rad/sample].
    """

    lower: float
    upper: float
    theta_peak: float

    @property
    def value(self) -> float:
        """The certified upper bound (the number to compare against)."""
        return self.upper


def hinf_norm(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    rtol: float = 1e-6,
    theta: np.ndarray | None = None,
    max_iter: int = 50,
    known: tuple[float, float] | None = None,
) -> HinfResult:
    """H-infinity norm of the discrete system (A, B, C, D); infinite if A is not Schur stable.

    Lower bound from a grid, then Bruinsma-Steinbuch: gamma = (1 + 2 rtol) * lower; the imaginary-axis
    eigenvalues of the Hamiltonian at gamma bound the intervals where sigma_max > gamma; the midpoints raise
    the lower bound; repeat until no crossing (then ||G|| < gamma is proven). Any start is sound; the proof is
    the final Hamiltonian test.

    Parameters
    ----------
    A, B, C, D : ndarray
        The discrete state-space system, shapes (n, n), (n, m), (p, n), (p, m).
    rtol : float
        Relative tolerance between the bounds.
    theta : ndarray or None
        Angles [rad/sample] of the starting grid (None: :func:`default_grid`).
    max_iter : int
        Most Hamiltonian iterations.
    known : tuple of float or None
        (sigma_max of G at some angle, that angle [rad/sample]), e.g. the peak of a grid the caller has evaluated
        already: the start, instead of the grid of ``theta``.

    Returns
    -------
    HinfResult
        The bounds and the peak's angle (upper math.inf if ``max_iter`` ran out without a proof).

    Raises
    ------
    ParameterError
        If the shapes of A, B, C, D do not fit together.
    """
    A, B, C, D = _check_ss(A, B, C, D)
    if A.shape[0] and spectral_radius(A) >= 1.0 - 1e-12:
        return HinfResult(math.inf, math.inf, 0.0)
    if known is not None:
        lower, peak = float(known[0]), float(known[1])
    else:
        th = default_grid() if theta is None else np.asarray(theta, dtype=float)
        s = _sig(A, B, C, D, th)
        k = int(np.argmax(s))
        lower, peak = float(s[k]), float(th[k])
    if A.shape[0] == 0:
        sd = float(np.linalg.norm(D, 2))
        return HinfResult(sd, sd, 0.0)
    Ac, Bc, Cc, Dc = _cayley(A, B, C, D)
    for _ in range(max_iter):
        gamma = max(lower * (1.0 + 2.0 * rtol), 1e-300)
        w = _hamiltonian_crossings(Ac, Bc, Cc, Dc, gamma)
        if w is None:  # sigma_max at z = -1 (s = inf) reaches gamma
            lower = max(lower, float(np.linalg.norm(Dc, 2)))
            peak = math.pi
            continue
        if w.size == 0:
            return HinfResult(lower, gamma, peak)
        th_w = 2.0 * np.arctan(w)
        cand = np.concatenate([th_w, 0.5 * (th_w[:-1] + th_w[1:])]) if th_w.size > 1 else th_w
        sc = _sig(A, B, C, D, cand)
        j = int(np.argmax(sc))
        if sc[j] <= lower * (1.0 + rtol):
            # crossings without a higher value: numerical eigenvalues near the axis; accept a looser bound
            lower_new = lower * (1.0 + 4.0 * rtol)
            if lower_new > lower * (1.0 + 1e-2):
                break
            lower = lower_new
            continue
        lower, peak = float(sc[j]), float(cand[j])
    return HinfResult(lower, math.inf, peak)


def hinf_below(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, gamma: float) -> bool:
    """Proof that ||G||_inf < gamma for the stable discrete system (A, B, C, D) (Hamiltonian test).

    Parameters
    ----------
    A, B, C, D : ndarray
        The discrete state-space system.
    gamma : float
        The bound, in the unit of G.

    Returns
    -------
    bool
        True if ||G||_inf < gamma is proven; False otherwise (A not Schur stable included).

    Raises
    ------
    ParameterError
        If the shapes of A, B, C, D do not fit together.
    """
    A, B, C, D = _check_ss(A, B, C, D)
    if A.shape[0] == 0:
        return float(np.linalg.norm(D, 2)) < gamma
    if spectral_radius(A) >= 1.0 - 1e-12:
        return False
    Ac, Bc, Cc, Dc = _cayley(A, B, C, D)
    w = _hamiltonian_crossings(Ac, Bc, Cc, Dc, gamma)
    return w is not None and w.size == 0


def tf_matrix_hinf(P: TFMatrix) -> float:
    """H-infinity norm of a discrete transfer matrix; math.inf if any element has a pole with |p| >= 1.

    Parameters
    ----------
    P : list of list of control.TransferFunction
        The discrete transfer matrix, realised block-diagonally (one state block per element).

    Returns
    -------
    float
        The proven upper bound of ||P||_inf, in the unit of ``P`` (math.inf: a pole on or outside the unit circle).
    """
    import control

    pl = poles(P)
    if pl.size and np.max(np.abs(pl)) >= 1.0 - 1e-9:
        return math.inf
    blocks = [[control.ss(g) for g in row] for row in P]
    # realisation of the matrix: block-diagonal states, each element feeding its own output row
    As, Bs, Cs = [], [], []
    rows, cols = len(P), len(P[0])
    D = np.zeros((rows, cols))
    for i in range(rows):
        for j in range(cols):
            g = blocks[i][j]
            As.append(g.A)
            b = np.zeros((g.A.shape[0], cols))
            b[:, j] = np.ravel(g.B)
            c = np.zeros((rows, g.A.shape[0]))
            c[i] = np.ravel(g.C)
            Bs.append(b)
            Cs.append(c)
            D[i, j] = float(np.ravel(g.D)[0])
    from scipy.linalg import block_diag

    return hinf_norm(block_diag(*As), np.vstack(Bs), np.hstack(Cs), D).value


@dataclass(frozen=True)
class PlantNormReport:
    """The thesis' plant norm next to the truth.

    Attributes
    ----------
    hinf : float
        ||P||_inf of the model's ZOH P(z) [deg/V] (math.inf: pole at z = 1).
    hinf_printed : float
        The same of the printed (5.10) (math.inf: poles outside the unit circle).
    max_pole : float
        max |pole| of the model's P(z).
    printed_cubic_roots, printed_quadratic_roots : tuple of complex
        Roots of the printed denominators.
    level : float
        The level of the crossings [deg/V] (0.0179).
    crossing_hz : tuple of float
        Where sigma_max(P) = ``level`` [Hz].
    crossing_hz_printed59 : tuple of float
        The same for the ZOH of the printed (5.9) [Hz].
    thesis_norm, implied_norm : float
        The thesis' plant norm and the one its product implies (0.4747 / 26.4813) [deg/V].
    """

    hinf: float
    hinf_printed: float
    max_pole: float
    printed_cubic_roots: tuple[complex, ...]
    printed_quadratic_roots: tuple[complex, ...]
    level: float
    crossing_hz: tuple[float, ...]
    crossing_hz_printed59: tuple[float, ...]
    thesis_norm: float
    implied_norm: float


def plant_norm_report(
    arm: ArmParams = THESIS_ARM, dt: float = SAMPLE_TIME, level: float = THESIS_PLANT_NORM
) -> PlantNormReport:
    """Norms of the arm's P(z) (the ZOH of its (5.9)) and of the printed (5.10).

    Parameters
    ----------
    arm : ArmParams
        The arm.
    dt : float
        Sampling period [s].
    level : float
        The level whose crossings are reported [deg/V].

    Returns
    -------
    PlantNormReport
        The norms, poles and crossings.

    Raises
    ------
    ParameterError
        If ``level`` is not finite and > 0.
    """
    from scara_gym.stability.published.thesis import THESIS_CONTROLLER_NORM, THESIS_PRODUCT

    P = discrete_transfer_matrix(arm, dt)
    Pp = printed_510_matrix(dt)
    cubic = np.roots(PRINTED_510[0][0][1])
    quad = np.roots(PRINTED_510[0][1][1])
    return PlantNormReport(
        hinf=tf_matrix_hinf(P),
        hinf_printed=tf_matrix_hinf(Pp),
        max_pole=float(np.max(np.abs(poles(P)))),
        printed_cubic_roots=tuple(complex(r) for r in cubic),
        printed_quadratic_roots=tuple(complex(r) for r in quad),
        level=level,
        crossing_hz=crossing_frequencies(P, level, dt),
        crossing_hz_printed59=crossing_frequencies(zoh(printed_transfer_matrix(), dt), level, dt),
        thesis_norm=THESIS_PLANT_NORM,
        implied_norm=THESIS_PRODUCT / THESIS_CONTROLLER_NORM,
    )


__all__ = [
    "PRINTED_510",
    "HinfResult",
    "PlantNormReport",
    "crossing_frequencies",
    "default_grid",
    "freq_response_ss",
    "frequency_response",
    "hinf_below",
    "hinf_norm",
    "plant_norm_report",
    "poles",
    "printed_510_matrix",
    "sigma_max",
    "spectral_radius",
    "tf_matrix_hinf",
]
