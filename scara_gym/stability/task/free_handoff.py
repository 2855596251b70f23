"""The handoff test of a single-joint cell (docs/stability/task.md, Theorem B): the reduced error x~ of the
controlled joint as an affine function of the reach's state, its P-norm bound against the free hold's capture
level (:mod:`.free_hold`), and the interval Q of a free joint 2's angle chosen at each test from its hull and its
drift bound, with the certificates of one cell shared by its leaves."""

from __future__ import annotations

import math

import numpy as np

from scara_gym.controllers import JointLaw
from scara_gym.params import DEG
from scara_gym.stability.task.free_hold import BOX_SCALES, BOX_TEMPLATE, N_R, FreeHold, free_hold_step
from scara_gym.stability.task.handoff import norm_factor, p_norm_bound
from scara_gym.stability.task.reach import N_X, XQ, XU, XW, XY, equilibrium_ui
from scara_gym.stability.task.zonotope import U52, Zonotope, affine, with_box

Q_GRID = 0.05 * DEG
Q_PAD = 0.5 * DEG
"""Joint 2's interval Q for a free joint 2: its hull at the handoff test widened by Q_PAD and rounded out to a
multiple of Q_GRID [rad] (hulls a tick apart then share a certificate)."""
Q_MAX = 20.0 * DEG
"""Widest hull of a free joint 2 [rad] for which a certificate is tried: the hulls of the leaves that close are a few
deg wide; one of tens of deg (early in the hold) would only fail, slowly."""
Q_WIDE = 40.0 * DEG
"""Widest interval Q [rad] tried for the drift of a free joint 2 (:meth:`FreeHandoff.bound`)."""
DRIFT_MARGIN = 1.5
"""An interval Q chosen for the drift d of a free joint 2 is its hull widened by DRIFT_MARGIN d (the drift shrinks
as the enclosure does, so one certificate serves the tests that follow)."""


class FreeHandoff:
    """The handoff test of a single-joint cell: the reduced error x~ as an affine function of the reach's state,
    and the certificate at the goal, recomputed when joint 2's hull leaves the interval it holds for.

    :meth:`bound` returns ||x~||_P / c_cap over a zonotope (<= 1: inside the capture ellipsoid) when the free
    joint 2's hull widened by the drift bound from that level, ||x~||_P kappa / (1 - rho), lies in the
    certificate's interval Q; else inf. ``hold`` is the certificate of the last test, ``attempts`` the number
    of certificates computed, ``reason`` why the last one failed.

    Parameters
    ----------
    law, controlled, goal_deg, payload, arm_k, T, v_sat
        As :func:`free_hold_step` (the interval Q is chosen by each test from joint 2's hull).
    shared : dict or None
        Certificates computed so far, by (payload range, Q), shared by the handoffs of one cell's leaves: a
        certificate for a payload range and an interval Q holds for any range and interval inside them.
    """

    def __init__(
        self,
        law: JointLaw,
        controlled: int,
        goal_deg: float,
        payload: tuple[float, float],
        arm_k: np.ndarray,
        T: float,
        v_sat: float,
        shared: dict[tuple[tuple[float, float], tuple[float, float] | None], FreeHold | str] | None = None,
    ) -> None:
        self.law, self.controlled, self.goal_deg = law, controlled, goal_deg
        self.payload, self.arm_k, self.T, self.v_sat = payload, arm_k, T, v_sat
        c = controlled - 1
        ui, ui_err = equilibrium_ui(law, goal_deg)
        A = np.zeros((N_R, N_X))
        b = np.zeros(N_R)
        A[0, XQ + c], b[0] = 1.0, -goal_deg * DEG
        A[1, XW] = 1.0
        A[2, XW + 1] = 1.0
        A[3, XU + c], b[3] = 1.0, -ui
        A[4, XY + c], b[4] = 1.0, -goal_deg
        self.A, self.b, self.b_err = A, b, np.abs(b) * 2 * U52
        self.b_err[3] = max(self.b_err[3], ui_err)
        self.hold: FreeHold | None = None
        self.attempts = 0
        self.reason = "the enclosure never came inside the hold's largest region"
        self._tried = {} if shared is None else shared
        self._failed_width = math.inf  # the narrowest interval Q whose certificate failed [rad]

    def _reuse(self, need_lo: float, need_hi: float) -> FreeHold | None:
        """A certificate already computed whose payload range and interval Q hold the leaf's and [need_lo,
        need_hi], the narrowest such Q first; None if there is none."""
        fits = [
            h
            for (pay, key), h in self._tried.items()
            if isinstance(h, FreeHold)
            and key is not None
            and pay[0] <= self.payload[0]
            and pay[1] >= self.payload[1]
            and key[0] <= need_lo
            and key[1] >= need_hi
        ]
        return min(fits, key=lambda h: h.q_free[1] - h.q_free[0]) if fits else None  # type: ignore[index]

    def _certificate(self, q2lo: float, q2hi: float, pad: float = Q_PAD) -> FreeHold | None:
        key = None
        if self.controlled == 1:  # joint 2 free: an interval around its hull, on a grid so that nearby hulls share
            key = (math.floor((q2lo - pad) / Q_GRID) * Q_GRID, math.ceil((q2hi + pad) / Q_GRID) * Q_GRID)
            got_old = self._reuse(q2lo - pad, q2hi + pad)
            if got_old is not None:
                return got_old
            if key[1] - key[0] >= self._failed_width:
                return None
        full = (self.payload, key)
        if full not in self._tried:
            self.attempts += 1
            self._tried[full] = free_hold_step(
                self.law, self.controlled, self.goal_deg, self.payload, key, self.arm_k, self.T, self.v_sat
            )
        got = self._tried[full]
        if isinstance(got, str):
            self.reason = f"the hold of joint {self.controlled} with the other joint free is not certified ({got})"
            if key is not None:
                self._failed_width = min(self._failed_width, key[1] - key[0])
            return None
        return got

    def _ratio(self, h: FreeHold, zz: Zonotope) -> tuple[float, float]:
        """(||x~||_P / c_cap bound, the drift bound d [rad]) of the zonotope ``zz`` of x~ under ``h``."""
        L = np.linalg.cholesky(h.P)
        nb = p_norm_bound(L.T, norm_factor(h.P, L), zz)
        d = nb * h.kappa / (1.0 - h.rho) * (1.0 + 1e-9) if h.q_free is not None else 0.0
        return nb / h.c_cap, d

    def bound(self, z: Zonotope) -> float:
        """||x~||_P / c_cap over the zonotope, or inf (class docstring; docs/stability/task.md, Theorem B).

        Parameters
        ----------
        z : Zonotope
            As :meth:`Handoff.bound <scara_gym.stability.task.reach.Handoff.bound>`.

        Returns
        -------
        float
            The ratio bound (<= 1: every task of ``z`` is inside the capture ellipsoid); inf outside the largest
            region, for a free joint 2's hull wider than :data:`Q_MAX`, without a certificate, or when the drift
            could leave Q.
        """
        c, G, e = affine(self.A, self.b, z)
        zz = with_box(c, G, e + self.b_err)
        if np.any(np.abs(zz.c) + zz.radius > BOX_TEMPLATE * BOX_SCALES[0]):
            return math.inf  # outside the largest region: no certificate can take it
        lo, hi = z.hull()
        q2lo, q2hi = float(lo[XQ + 1]), float(hi[XQ + 1])
        h = self.hold
        if self.controlled == 1 and q2hi - q2lo > Q_MAX:
            return math.inf
        if h is None or (h.q_free is not None and not (q2lo >= h.q_free[0] and q2hi <= h.q_free[1])):
            h = self._certificate(q2lo, q2hi)
            if h is None:
                return math.inf
            self.hold = h
        ratio, d = self._ratio(h, zz)
        if h.q_free is None or (q2lo - d >= h.q_free[0] and q2hi + d <= h.q_free[1]):
            return ratio
        # joint 2 could drift out of Q: an interval Q for that drift, if the enclosure is in the capture ellipsoid
        pad = max(Q_PAD, DRIFT_MARGIN * d)
        if ratio > 1.0 or q2hi - q2lo + 2.0 * pad > Q_WIDE:
            return math.inf
        h2 = self._certificate(q2lo, q2hi, pad)
        if h2 is None:
            return math.inf
        self.hold = h2
        ratio, d = self._ratio(h2, zz)
        if not (q2lo - d >= h2.q_free[0] and q2hi + d <= h2.q_free[1]):  # type: ignore[index]
            return math.inf
        return ratio


__all__ = ["DRIFT_MARGIN", "Q_GRID", "Q_MAX", "Q_PAD", "Q_WIDE", "FreeHandoff"]
