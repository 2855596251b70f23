"""Zonotopes {c + G xi : |xi_i| <= 1} with rounding-safe affine images and order reduction.

Every operation returns a zonotope that contains the exact (real-arithmetic) image of the input set: the
products are computed in floats and their rounding error, bounded componentwise by gamma (|A| |B|) with
gamma = (n + 4) 2^-52 for inner dimension n (the textbook bound n u / (1 - n u), u = 2^-53, with room for the
rounding of the coefficients themselves and of the bound's own evaluation), is added as an axis-aligned box
(one generator per row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

U52 = 2.0**-52
"""The unit of the rounding bounds: one ulp of 1 (twice the unit roundoff u = 2^-53)."""


def gamma(n: int) -> float:
    """The relative rounding bound of a float dot product (module docstring).

    Parameters
    ----------
    n : int
        Its length (the inner dimension).

    Returns
    -------
    float
        (n + 4) 2^-52: |fl(a . x) - a . x| <= gamma(n) |a| . |x|.
    """
    return (n + 4) * U52


def matmul_err(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A float matrix product and a bound on its rounding.

    Parameters
    ----------
    A, B : ndarray
        Float matrices (or A a matrix and B a vector) of matching inner dimension.

    Returns
    -------
    C : ndarray
        fl(A @ B).
    E : ndarray
        A bound with |A @ B - C| <= E componentwise, the exact product in real arithmetic.
    """
    C = A @ B
    E = gamma(A.shape[-1]) * (np.abs(A) @ np.abs(B)) * (1.0 + 1e-8)
    return C, E


@dataclass
class Zonotope:
    """The zonotope {c + G xi : |xi_i| <= 1} (module docstring).

    Attributes
    ----------
    c : ndarray
        (n,) the centre.
    G : ndarray
        (n, k) the generators, one a column.
    """

    c: np.ndarray
    G: np.ndarray

    @property
    def radius(self) -> np.ndarray:
        """Half-widths of the interval hull, rounded up."""
        r = np.abs(self.G).sum(axis=1)
        return r * (1.0 + gamma(self.G.shape[1])) + 1e-300

    def hull(self) -> tuple[np.ndarray, np.ndarray]:
        """The interval hull, rounded outward.

        Returns
        -------
        lo, hi : ndarray
            (n,) its ends: every point of the zonotope lies in [lo, hi].
        """
        r = self.radius
        lo, hi = self.c - r, self.c + r
        return lo - np.abs(lo) * 2.0**-51 - 1e-300, hi + np.abs(hi) * 2.0**-51 + 1e-300


def affine(
    A: np.ndarray, b: np.ndarray, z: Zonotope, b_err: np.ndarray | float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The image A z + b of a zonotope, with the rounding of the products as a box (not added yet).

    Parameters
    ----------
    A : ndarray
        (m, n) the map's matrix.
    b : ndarray
        (m,) its offsets.
    z : Zonotope
        The set, in n dimensions.
    b_err : ndarray or float
        A bound on the error of the offsets b themselves (their own evaluation).

    Returns
    -------
    c : ndarray
        (m,) the image's centre.
    G : ndarray
        (m, k) its generators.
    box : ndarray
        (m,) half-widths of the rounding: {A x + b : x in z} lies in ``with_box(c, G, box)``.
    """
    c, ec = matmul_err(A, z.c)
    c2 = c + b
    ec = ec + np.abs(c2) * U52 + np.abs(b) * U52 + b_err
    G, eg = matmul_err(A, z.G)
    return c2, G, ec + eg.sum(axis=1)


def outward(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ends pushed outward by more than their rounding (as :func:`scara_gym.stability.task.interval.down`).

    Parameters
    ----------
    lo, hi : ndarray
        The ends of a box, each a correctly rounded result.

    Returns
    -------
    lo, hi : ndarray
        The box widened to contain every real its rounded ends stand for.
    """
    return lo - np.abs(lo) * 2.0**-51 - 1e-300, hi + np.abs(hi) * 2.0**-51 + 1e-300


def with_box(c: np.ndarray, G: np.ndarray, box: np.ndarray) -> Zonotope:
    """The zonotope c + G xi plus a box (a diagonal generator per nonzero row).

    Parameters
    ----------
    c : ndarray
        (n,) the centre.
    G : ndarray
        (n, k) the generators.
    box : ndarray
        (n,) the box's half-widths (as :func:`affine` returns them).

    Returns
    -------
    Zonotope
        The Minkowski sum, the box's generators rounded up.
    """
    rows = np.flatnonzero(box > 0)
    D = np.zeros((c.shape[0], rows.size))
    D[rows, np.arange(rows.size)] = box[rows] * (1.0 + 4 * U52)
    return Zonotope(c, np.hstack([G, D]))


def reduce(z: Zonotope, max_gen: int, keep: int, boxed: tuple[int, ...] = ()) -> Zonotope:
    """Order reduction: a zonotope with fewer generators that contains ``z`` (docs/stability/task.md, Lemma 5).

    Keep the ``keep`` largest generators (norm in units of the hull's half-widths) and enclose the rest in a
    parallelotope whose axes are their principal directions (SVD in the same units), so that the correlations of
    the dropped generators (e.g. y(n) with y(n-1)) survive. Sound for any basis: the dropped part R = B W exactly
    up to the residual R - B W, boxed with its rounding bound.

    Parameters
    ----------
    z : Zonotope
        The set.
    max_gen : int
        Reduce only when ``z`` has more generators than this.
    keep : int
        Generators kept as they are.
    boxed : tuple of int
        Rows whose share of the dropped generators is enclosed by its own interval (sum of |.|) rather than in the
        parallelotope: for a coordinate that nothing contracts (a free joint's angle), whose wrapping by the
        parallelotope would add up reduction after reduction.

    Returns
    -------
    Zonotope
        ``z`` itself when it has at most ``max_gen`` generators; else one with at most ``keep`` + n + n.
    """
    k = z.G.shape[1]
    if k <= max_gen:
        return z
    s = z.radius
    s = np.where(s > 0, s, 1.0)
    Gs = z.G / s[:, None]
    order = np.argsort(-np.linalg.norm(Gs, axis=0))
    kept, drop_all = z.G[:, order[:keep]], z.G[:, order[keep:]]
    rows = np.array([i for i in range(z.c.shape[0]) if i not in boxed], dtype=int)
    own = np.zeros(z.c.shape[0])  # the boxed rows' dropped part: |D_i xi| <= sum_k |D_ik|
    if len(boxed):
        b = list(boxed)
        own[b] = np.abs(drop_all[b]).sum(axis=1) * (1.0 + gamma(drop_all.shape[1]))
    drop, s = drop_all[rows], s[rows]
    Ds = drop / s[:, None]
    U, _, _ = np.linalg.svd(Ds, full_matrices=False)
    B = s[:, None] * U  # basis in raw units
    Binv = U.T / s[None, :]
    W, ew = matmul_err(Binv, drop)
    del ew  # W is used as computed: its error from Binv @ drop enters through the residual below
    scales = np.abs(W).sum(axis=1) * (1.0 + gamma(W.shape[1]))
    # exact identity: drop = B W + (drop - B W); the residual and its rounding go into a box
    BW, ebw = matmul_err(B, W)
    res = np.abs(drop - BW).sum(axis=1) * (1.0 + 4 * U52) + ebw.sum(axis=1) + np.abs(drop).sum(axis=1) * 4 * U52
    # B diag(scales) in floats: each column's rounding into the box too
    P = B * scales[None, :]
    ep = np.abs(P).sum(axis=1) * 2 * U52
    Pn = np.zeros((z.c.shape[0], P.shape[1]))
    Pn[rows] = P
    box = own.copy()
    box[rows] += res + ep
    return with_box(z.c, np.hstack([kept, Pn]), box)


__all__ = ["Zonotope", "affine", "gamma", "matmul_err", "outward", "reduce", "with_box"]
