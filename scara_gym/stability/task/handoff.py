"""The handoff test of the task certificate with both joints under control (docs/stability/task.md, Lemma 7): the
set-point certificate's error x~ as an affine function of the reach's state, and a bound on its P-norm over a
zonotope, through a float Cholesky factor whose shortfall :func:`norm_factor` bounds."""

from __future__ import annotations

import math

import numpy as np

from scara_gym.controllers import FuzzyIPDConstants, JointLaw
from scara_gym.params import DEG
from scara_gym.stability.task.reach import N_X, XQ, XS, XU, XW, XY, equilibrium_ui, equilibrium_ui_box
from scara_gym.stability.task.zonotope import U52, Zonotope, affine, gamma, with_box


def norm_factor(P: np.ndarray, L: np.ndarray) -> float:
    """The factor by which norms through a float Cholesky factor may fall short of the P-norm.

    With E = L L' - P (bounded with its evaluation's rounding), P >= L L' - ||E|| I >= (1 - ||E|| /
    (lambda_min(P) - ||E||)) L L', so f = (1 - ||E|| / (lambda_min - ||E||))^-1/2 (lambda_min taken 1 % low).

    Parameters
    ----------
    P : ndarray
        (n, n) a symmetric positive definite matrix.
    L : ndarray
        (n, n) its float Cholesky factor (P ~ L L').

    Returns
    -------
    float
        f >= 1 with sqrt(x' P x) <= f ||L' x|| and sqrt(h' P^-1 h) <= f ||L^-1 h|| for every x, h; inf when
        lambda_min(P) is not above twice ||E||.
    """
    n = P.shape[0]
    E = L @ L.T - P
    e = float(np.linalg.norm(E, 2)) + gamma(n) * float(np.linalg.norm(np.abs(L) @ np.abs(L.T), 2)) * 2.0
    lam = 0.99 * float(np.min(np.linalg.eigvalsh(P)))
    if not lam > 2.0 * e:
        return math.inf
    return 1.0 / math.sqrt(1.0 - e / (lam - e))


def p_norm_bound(Lt: np.ndarray, factor: float, z: Zonotope) -> float:
    """An upper bound of sqrt(x' P x) over a zonotope (Lemma 7): ||L' c|| plus the smaller of the triangle
    inequality over the generators and the spectral bound sqrt(k) ||L' G||_2, widened by the evaluation's rounding
    and by :func:`norm_factor`.

    Parameters
    ----------
    Lt : ndarray
        (n, n) the transposed float Cholesky factor of P.
    factor : float
        Its :func:`norm_factor`.
    z : Zonotope
        The set, in n dimensions.

    Returns
    -------
    float
        The bound.
    """
    LG = Lt @ z.G
    tri = float(np.linalg.norm(LG, axis=0).sum())
    spec = float(np.linalg.norm(LG, 2)) * math.sqrt(max(LG.shape[1], 1))
    return (float(np.linalg.norm(Lt @ z.c)) + min(tri, spec)) * (1.0 + 1e-9) * factor


class HandoffCheck:
    """Bound on sup ||x~||_P over a zonotope at a hold at ``goal_deg``: x~ = (q - g DEG, q', u_I - K3 g,
    e(n-1) - 0, y(n-1) - g) in the certificate's units, with e(n-1) = g - y(n-1) once sp(n-1) = g; with a box
    of goals g = ``goal_deg`` + th (Lemma 7).

    Parameters
    ----------
    P : ndarray
        (10, 10) the hold certificate's Lyapunov matrix, in the state units of
        :mod:`scara_gym.stability.setpoint.ldi` (``P`` of :func:`~scara_gym.stability.task.certify.hold_step`).
    goal_deg : tuple of float
        The goal per joint (the centre of a box of goals) [deg].
    laws : tuple of JointLaw
        The joint laws (their u_I* at the goal, :func:`equilibrium_ui`).
    box_hw_deg : tuple of float
        The half-width of the box of goals per joint [deg] (a fuzzy law's u_I* over it:
        :func:`~scara_gym.stability.task.reach.equilibrium_ui_box`).
    """

    def __init__(
        self,
        P: np.ndarray,
        goal_deg: tuple[float, float],
        laws: tuple[JointLaw, JointLaw],
        box_hw_deg: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        L = np.linalg.cholesky(P)
        self.Lt = L.T
        self.factor = norm_factor(P, L)
        A = np.zeros((10, N_X))
        b = np.zeros(10)
        ui_err = np.zeros(2)
        for j in (0, 1):  # the goal is goal_deg + th, u_I*(g) affine in th with a remainder (equilibrium_ui_box)
            g = goal_deg[j]
            if isinstance(laws[j], FuzzyIPDConstants):
                ui, k3, ui_err[j] = equilibrium_ui_box(laws[j], g, box_hw_deg[j])
            else:
                k3 = laws[j].digital[2]
                ui, ui_err[j] = equilibrium_ui(laws[j], g)
            A[0 + j, XQ + j], A[0 + j, XS + j], b[0 + j] = 1.0, -DEG, -g * DEG
            A[2 + j, XW + j] = 1.0
            A[4 + j, XU + j], A[4 + j, XS + j], b[4 + j] = 1.0, -k3, -ui
            A[6 + j, XY + j], A[6 + j, XS + j], b[6 + j] = -1.0, 1.0, g
            A[8 + j, XY + j], A[8 + j, XS + j], b[8 + j] = 1.0, -1.0, -g
        self.A, self.b = A, b
        # g DEG and u_I* are rounded: their error into the box below
        self.b_err = np.abs(b) * 2 * U52
        self.b_err[4:6] = np.maximum(self.b_err[4:6], ui_err)

    def bound(self, z: Zonotope) -> float:
        """An upper bound of ||x~||_P over the zonotope (triangle inequality or the spectral bound, Lemma 7).

        Parameters
        ----------
        z : Zonotope
            As :meth:`Handoff.bound`.

        Returns
        -------
        float
            The bound, widened by the evaluation's rounding and :func:`norm_factor`.
        """
        c, G, e = affine(self.A, self.b, z)
        return p_norm_bound(self.Lt, self.factor, with_box(c, G, e + self.b_err))


__all__ = ["HandoffCheck", "norm_factor", "p_norm_bound"]
