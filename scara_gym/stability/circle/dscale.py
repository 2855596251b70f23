"""The diagonal scaling D of the circle certificate, jitted: sigma_max of stacks of small complex matrices and
the coordinate search on log D that minimises the peak of sigma_max(D G D^-1) over a frequency grid.

sigma_max(M) is sqrt(lambda_max(M^H M)); lambda_max of the Hermitian matrix H = M^H M comes from Laguerre's
iteration on det(lambda I - H), started above every eigenvalue (at the largest Gershgorin bound): for a
polynomial whose roots are all real, Laguerre's iterates from above decrease monotonically to the largest
root, cubically near a simple one and in one step for a root of full multiplicity. Its terms are the traces
of (lambda I - H)^-1 and of its square, from an L D L^H factor; the answer agrees with LAPACK's to a few
units of the last place, for less work on a 4 x 4 matrix. Where the factor breaks down (a pivot that is not
finite) or the iteration does not converge, LAPACK's eigvalsh gives the value. These values only steer the
search for D: every bound the certificate states is proven afterwards by the Hamiltonian test of
:func:`~scara_gym.stability.published.norms.hinf_norm`.

A candidate D only matters if it lowers the peak, so :func:`peak_below` rejects one at the first frequency
whose sigma_max reaches the current peak, starting from the current peak's frequency; the search takes the
steps it would take on the whole grid, for a fraction of the work. :func:`best_scaling` runs the whole search
on one loop's frequency response: Perron scalings first, then the coordinate search.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_MAX_ITER = 60
_CONVERGED = 4.0 * np.finfo(float).eps  # relative Laguerre step at which lambda_max is taken as found


@nb.njit(cache=True, error_model="numpy")
def _gershgorin(H: np.ndarray) -> float:  # pragma: no cover - jitted
    """An upper bound of every eigenvalue of the Hermitian H: its largest absolute row sum (|re| + |im| >= |z|,
    a bound without a hypot)."""
    bound = 0.0
    for i in range(H.shape[0]):
        r = 0.0
        for j in range(H.shape[0]):
            r += abs(H[i, j].real) + abs(H[i, j].imag)
        bound = max(bound, r)
    return bound


@nb.njit(cache=True, error_model="numpy")
def _ldl(H: np.ndarray, lam: float, L: np.ndarray, R: np.ndarray) -> int:  # pragma: no cover - jitted
    """lam I - H = L diag(1 / R) L^H with L unit lower and R the reciprocal pivots, in place. Returns 0, 1 if a
    pivot is exactly zero (lam is an eigenvalue) or 2 if one is not finite. No square roots: a pivot may turn
    negative once rounding puts lam a hair below lambda_max, where Laguerre's step still points at it."""
    k = H.shape[0]
    for j in range(k):
        dj = lam - H[j, j].real
        for p in range(j):
            dj -= (L[j, p].real ** 2 + L[j, p].imag ** 2) / R[p]
        if dj == 0.0:
            return 1
        if not math.isfinite(dj):
            return 2
        R[j] = 1.0 / dj
        for i in range(j + 1, k):
            z = -H[i, j]
            for p in range(j):
                z -= L[i, p] * np.conj(L[j, p]) / R[p]
            L[i, j] = z * R[j]
    return 0


@nb.njit(cache=True, error_model="numpy")
def _traces(L: np.ndarray, R: np.ndarray, X: np.ndarray) -> tuple[float, float]:  # pragma: no cover - jitted
    """(tr A^-1, tr A^-2) of A = L diag(1 / R) L^H: p'/p and (p'/p)^2 - p''/p of p(lam) = det(lam I - H).
    With X = L^-1 (unit lower), A^-1 = X^H diag(R) X; X is a work array."""
    k = L.shape[0]
    for j in range(k):
        X[j, j] = 1.0
        for i in range(j + 1, k):
            z = -L[i, j]
            for p in range(j + 1, i):
                z -= L[i, p] * X[p, j]
            X[i, j] = z
    G = 0.0
    S = 0.0
    for a in range(k):
        for b in range(a, k):
            z = 0.0j
            for p in range(b, k):
                z += np.conj(X[p, a]) * X[p, b] * R[p]
            if a == b:
                G += z.real
                S += z.real**2
            else:
                S += 2.0 * (z.real**2 + z.imag**2)
    return G, S


@nb.njit(cache=True, error_model="numpy")
def _lambda_max(H: np.ndarray, L: np.ndarray, X: np.ndarray, R: np.ndarray) -> float:  # pragma: no cover - jitted
    """Largest eigenvalue of the Hermitian positive semidefinite H (k, k) by Laguerre's iteration from above;
    L, X (k, k) and R (k,) are work arrays."""
    k = H.shape[0]
    lam = _gershgorin(H)
    if lam == 0.0:
        return 0.0
    lam *= 1.0 + 1e-6
    for _ in range(_MAX_ITER):
        status = _ldl(H, lam, L, R)
        if status == 1:  # lam I - H singular: lam is an eigenvalue, and the iterates never pass the largest
            return lam
        if status == 2:
            break
        G, S = _traces(L, R, X)
        root = math.sqrt(max((k - 1) * (k * S - G * G), 0.0))
        step = k / (G + root if G >= 0.0 else G - root)
        if not math.isfinite(step):
            break
        lam -= step
        if abs(step) <= _CONVERGED * lam:
            return lam
    return np.linalg.eigvalsh(H)[-1]


@nb.njit(cache=True, error_model="numpy")
def _sv_at(
    G: np.ndarray, f: int, d: np.ndarray, M: np.ndarray, H: np.ndarray, L: np.ndarray, X: np.ndarray, R: np.ndarray
) -> float:  # pragma: no cover - jitted
    """sigma_max(diag(d) G[f] diag(d)^-1); M, H, L, X (k, k) and R (k,) are work arrays."""
    k = G.shape[1]
    for i in range(k):
        for j in range(k):
            M[i, j] = d[i] * G[f, i, j] / d[j]
    for i in range(k):
        for j in range(k):
            z = 0.0j
            for p in range(k):
                z += np.conj(M[p, i]) * M[p, j]
            H[i, j] = z
    return math.sqrt(max(_lambda_max(H, L, X, R), 0.0))


@nb.njit(cache=True, error_model="numpy")
def _work(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - jitted
    """Work arrays M, H, L, X (k, k) complex and R (k,) of :func:`_sv_at`."""
    M = np.empty((k, k), dtype=np.complex128)
    H = np.empty((k, k), dtype=np.complex128)
    return M, H, np.zeros((k, k), dtype=np.complex128), np.zeros((k, k), dtype=np.complex128), np.empty(k)


@nb.njit(cache=True, error_model="numpy")
def _scaled_sv(G: np.ndarray, d: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - jitted
    """out[f] = sigma_max(diag(d) G[f] diag(d)^-1) for every frequency f of G (F, k, k)."""
    M, H, L, X, R = _work(G.shape[1])
    for f in range(G.shape[0]):
        out[f] = _sv_at(G, f, d, M, H, L, X, R)


@nb.njit(cache=True, error_model="numpy")
def _peak_below(
    G: np.ndarray,
    d: np.ndarray,
    limit: float,
    first: int,
    out: np.ndarray,
    M: np.ndarray,
    H: np.ndarray,
    L: np.ndarray,
    X: np.ndarray,
    R: np.ndarray,
) -> tuple[float, int]:  # pragma: no cover - jitted
    """:func:`peak_below` with its work arrays."""
    F = G.shape[0]
    first = min(max(first, 0), F - 1)
    best = _sv_at(G, first, d, M, H, L, X, R)
    if not best < limit:
        return best, -1
    out[first] = best
    ib = first
    for f in range(F):
        if f == first:
            continue
        s = _sv_at(G, f, d, M, H, L, X, R)
        if not s < limit:
            return s, -1
        out[f] = s
        if s > best or (s == best and f < ib):  # the first f attaining the peak, as np.argmax
            best, ib = s, f
    return best, ib


@nb.njit(cache=True, error_model="numpy")
def scaled_sv_max(G: np.ndarray, d: np.ndarray) -> np.ndarray:  # pragma: no cover - jitted
    """sigma_max(diag(d) G[f] diag(d)^-1) of every matrix f of the stack G.

    Parameters
    ----------
    G : ndarray
        (F, k, k) complex: the stack (a loop's frequency response, scaled channels [-]).
    d : ndarray
        (k,) the diagonal of D, > 0 [-].

    Returns
    -------
    ndarray
        (F,) the largest singular values [-].
    """
    out = np.empty(G.shape[0])
    _scaled_sv(G, d, out)
    return out


@nb.njit(cache=True, error_model="numpy")
def sv_max(M: np.ndarray) -> np.ndarray:  # pragma: no cover - jitted
    """sigma_max of each matrix of the stack M.

    Parameters
    ----------
    M : ndarray
        (F, k, k) complex: the stack.

    Returns
    -------
    ndarray
        (F,) the largest singular values, in the unit of ``M``.
    """
    return scaled_sv_max(M, np.ones(M.shape[1]))


@nb.njit(cache=True, error_model="numpy")
def peak(G: np.ndarray, d: np.ndarray) -> tuple[float, int]:  # pragma: no cover - jitted
    """(max over f of sigma_max(diag(d) G[f] diag(d)^-1), the first f attaining it).

    Parameters
    ----------
    G : ndarray
        (F, k, k) complex: the stack.
    d : ndarray
        (k,) the diagonal of D, > 0 [-].

    Returns
    -------
    value : float
        The peak [-].
    index : int
        The first frequency index attaining it.
    """
    s = scaled_sv_max(G, d)
    i = int(np.argmax(s))
    return s[i], i


@nb.njit(cache=True, error_model="numpy")
def peak_below(
    G: np.ndarray, d: np.ndarray, limit: float, first: int, out: np.ndarray
) -> tuple[float, int]:  # pragma: no cover - jitted
    """:func:`peak` and every sigma_max in ``out`` if the peak is below ``limit``; else (a sigma_max >= ``limit``,
    -1) from the first frequency found there, ``out`` partly written. Frequency ``first`` is evaluated first: a
    candidate D that does not lower the peak is rejected at the first frequency that shows it (usually the
    current peak's), without the rest of the grid.

    Parameters
    ----------
    G, d
        As :func:`peak`.
    limit : float
        The peak to beat [-].
    first : int
        The frequency index evaluated first.
    out : ndarray
        (F,) written with each sigma_max (in full only when the peak is below ``limit``).

    Returns
    -------
    value : float
        The peak, or a sigma_max >= ``limit``.
    index : int
        The peak's frequency index, or -1 if the peak is not below ``limit``.
    """
    M, H, L, X, R = _work(G.shape[1])
    return _peak_below(G, d, limit, first, out, M, H, L, X, R)


@nb.njit(cache=True, error_model="numpy")
def coordinate_search(Gs: np.ndarray, d0: np.ndarray) -> np.ndarray:  # pragma: no cover - jitted
    """log D from coordinate descent, from ``d0``, on the peak of sigma_max(D Gs D^-1) over the frequencies of
    ``Gs``: steps of 0.7 in each coordinate (up, then down), shrunk by 0.3 when none improves, 12 sweeps at
    most. A step is taken when it lowers the peak by a relative 1e-9.

    Parameters
    ----------
    Gs : ndarray
        (F, k, k) complex: the frequencies searched over.
    d0 : ndarray
        (k,) the starting diagonal of D, > 0 [-].

    Returns
    -------
    ndarray
        (k,) log of the diagonal found (natural log).
    """
    logd = np.log(d0)
    cur, first = peak(Gs, d0)
    step = 0.7
    trial = np.empty_like(logd)
    s = np.empty(Gs.shape[0])
    M, H, L, X, R = _work(Gs.shape[1])
    for _ in range(12):
        improved = False
        for q in range(logd.size):
            for sign in (1.0, -1.0):
                trial[:] = logd
                trial[q] += sign * step
                val, i = _peak_below(Gs, np.exp(trial), cur * (1 - 1e-9), first, s, M, H, L, X, R)
                if i >= 0:
                    cur, first = val, i
                    logd[:] = trial
                    improved = True
                    break
        if not improved:
            step *= 0.3
            if step < 1e-3:
                break
    return logd


def _perron_scaling(M: np.ndarray) -> np.ndarray:
    """d_i = sqrt(left_i / right_i) of the Perron vectors of a nonnegative matrix (balances its gains)."""
    M = M + 1e-12 * max(float(M.max()), 1e-300)
    wr, vr = np.linalg.eig(M)
    wl, vl = np.linalg.eig(M.T)
    r = np.abs(vr[:, int(np.argmax(wr.real))])
    lft = np.abs(vl[:, int(np.argmax(wl.real))])
    d = np.sqrt(np.maximum(lft, 1e-300) / np.maximum(r, 1e-300))
    return d / d.max()


def best_scaling(G: np.ndarray, theta: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Grid estimate of min over constant diagonal D of sup sigma_max(D G D^-1).

    D starts from the Perron scalings of the peak-gain matrix and of |G| at the peak, then a few coordinate
    sweeps on log D over the frequencies near the peak; the result is re-evaluated on the whole grid. Any D is
    sound; this only makes the bound tighter.

    Parameters
    ----------
    G : ndarray
        (n_freq, k, k) complex: the scaled loop's frequency response [-].
    theta : ndarray
        (n_freq,) its angles [rad per tick].

    Returns
    -------
    gain : float
        The peak of sigma_max(D G D^-1) on the grid [-].
    D : ndarray
        (k,) the diagonal of D [-].
    theta_peak : float
        The angle of the peak [rad per tick].
    """
    k = G.shape[1]
    sv = scaled_sv_max(G, np.ones(k))  # sigma_max over the grid at the best D so far
    ib = int(np.argmax(sv))
    best, bestd = float(sv[ib]), np.ones(k)
    if k == 1:
        return best, bestd, float(theta[ib])
    absG = np.abs(G)
    cand = np.empty_like(sv)

    def better(d: np.ndarray) -> bool:
        """Whether D = diag(d) lowers the grid peak (then it is the best D); a D that does not is dropped at the
        first frequency that shows it."""
        nonlocal best, bestd, ib, sv
        val, i = peak_below(G, d, best, ib, cand)
        if i < 0:
            return False
        best, bestd, ib, sv = val, d, i, cand.copy()
        return True

    for mat in (absG.max(axis=0), absG[ib]):
        better(_perron_scaling(mat))
    for _ in range(2):
        logd = coordinate_search(G[np.argsort(sv)[-24:]], bestd)
        if not better(np.exp(logd - logd.max())):
            break
    return best, bestd, float(theta[ib])


__all__ = ["best_scaling", "coordinate_search", "peak", "peak_below", "scaled_sv_max", "sv_max"]
