"""The arm's tick as an enclosure: RK4 over one control period with the voltage held, in outward-rounded
interval arithmetic with first derivatives (:mod:`.interval`).

The map is the kernel's :func:`scara_gym.dynamics.rk4` with ``substeps`` steps of h = T / substeps on the
nonlinear plant with no load torque, in real arithmetic: the stage angles are cos/sin(q2 + d) exactly (the
kernel's ``_rotate`` evaluates the same by the angle-addition formulas with series truncated below 1e-17
relative). Its inputs are u = (q1, q2, q1', q2', v1, v2, m) [rad, rad/s, V, kg]: the payload m enters the
inertia affinely (J1 = J1(0) + m l1^2, J2 = J2(0) + m l2^2, r = r(0) + m l1 l2; damping and torque constants
do not depend on it, :class:`scara_gym.params.ArmParams`). Its outputs are the next (q1, q2, q1', q2').

:func:`arm_enclosure` returns, for a box U of inputs, intervals that contain the map's value and its 4 x 7
Jacobian at every point of U: the mean-value form of the task certificate uses the first at the centre and
the second over the box.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from scara_gym.params import ArmParams
from scara_gym.stability.task import interval as ia

N_IN = 7
"""Inputs of the arm's tick: q1, q2 [rad], q1', q2' [rad/s], v1, v2 [V], payload [kg]."""
N_OUT = 4
"""Outputs: q1, q2 [rad], q1', q2' [rad/s] one period later."""


def arm_constants(arm: ArmParams) -> np.ndarray:
    """The packed parameters of :meth:`ArmParams.packed` as affine functions of the payload.

    Parameters
    ----------
    arm : ArmParams
        The arm; its own ``payload`` does not enter (the payload is an input of the map, module docstring).

    Returns
    -------
    ndarray
        (12,) J1(0), J2(0), r(0) [kg m^2], dJ1/dm, dJ2/dm, dr/dm [m^2], J_M1, J_M2, B_M1, B_M2, K_M1, K_M2 [SI, as
        :meth:`ArmParams.packed`]: the ``k`` of :func:`arm_enclosure`.
    """
    p0 = arm.with_payload(0.0).packed()
    return np.array(
        [p0[0], p0[1], p0[2], arm.l1**2, arm.l2**2, arm.l1 * arm.l2, p0[3], p0[4], p0[5], p0[6], p0[7], p0[8]]
    )


@nb.njit(cache=True)
def _accel(c2, s2, w1, w2, v1, v2, pm, k):  # type: ignore[no-untyped-def]
    """(q1'', q2'') of (3.29) as AD intervals, written so that the payload m appears as few times as possible
    (interval arithmetic loses the correlation of repeated variables): M = M0(c2) + m M1(c2) entrywise,
    m11 = a0 + a1 m, m22 = b0 + b1 m, m12 = g0 + g1 m, det = (a0 b0 - g0^2) + m (a0 b1 + a1 b0 - 2 g0 g1)
    + m^2 l1^2 l2^2 sin^2 q2 (the m^2 coefficient a1 b1 - g1^2 is exactly that), and the numerators
    m22 t1 - m12 t2 = (b0 t1 - g0 t2) + m (b1 t1 - g1 t2), m11 t2 - m12 t1 = (a0 t2 - g0 t1) + m (a1 t2 - g1 t1)."""
    # k: J1(0), J2(0), r(0), l1^2, l2^2, l1 l2, J_M1, J_M2, B_M1, B_M2, K_M1, K_M2
    a0 = ia.shift(ia.scale(c2, 2.0 * k[2]), k[0] + k[1] + k[6])
    a1 = ia.shift(ia.scale(c2, 2.0 * k[5]), k[3] + k[4])
    b0 = ia.shift(ia.scale(c2, 0.0), k[1] + k[7])
    g0 = ia.shift(ia.scale(c2, k[2]), k[1])
    g1 = ia.shift(ia.scale(c2, k[5]), k[4])
    b1 = k[4]
    r = ia.shift(ia.scale(pm, k[5]), k[2])
    rs = ia.mul(r, s2)
    t1 = ia.sub(ia.scale(v1, k[10]), ia.scale(w1, k[8]))
    t1 = ia.add(t1, ia.mul(rs, ia.add(ia.scale(ia.mul(w1, w2), 2.0), ia.sqr(w2))))
    t2 = ia.sub(ia.scale(v2, k[11]), ia.scale(w2, k[9]))
    t2 = ia.sub(t2, ia.mul(rs, ia.sqr(w1)))
    d0 = ia.sub(ia.mul(a0, b0), ia.sqr(g0))
    d1 = ia.sub(ia.add(ia.scale(a0, b1), ia.mul(a1, b0)), ia.scale(ia.mul(g0, g1), 2.0))
    d2 = ia.scale(ia.sqr(s2), k[3] * k[4])
    det = ia.add(d0, ia.mul(pm, ia.add(d1, ia.mul(pm, d2))))
    idet = ia.inv(det)
    n1 = ia.add(ia.sub(ia.mul(b0, t1), ia.mul(g0, t2)), ia.mul(pm, ia.sub(ia.scale(t1, b1), ia.mul(g1, t2))))
    n2 = ia.add(ia.sub(ia.mul(a0, t2), ia.mul(g0, t1)), ia.mul(pm, ia.sub(ia.mul(a1, t2), ia.mul(g1, t1))))
    return ia.mul(n1, idet), ia.mul(n2, idet)


@nb.njit(cache=True)
def _rk4(u: np.ndarray, k: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    """The RK4 map on the AD inputs u (7, 2, 8): the outputs (4, 2, 8)."""
    q1, q2, w1, w2, v1, v2, pm = u[0], u[1], u[2], u[3], u[4], u[5], u[6]
    h = dt / substeps
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        c, s = ia.cos_sin(q2)
        a1, b1 = _accel(c, s, w1, w2, v1, v2, pm, k)
        k2w1 = ia.add(w1, ia.scale(a1, hh))
        k2w2 = ia.add(w2, ia.scale(b1, hh))
        c2, s2 = ia.cos_sin(ia.add(q2, ia.scale(w2, hh)))
        a2, b2 = _accel(c2, s2, k2w1, k2w2, v1, v2, pm, k)
        k3w1 = ia.add(w1, ia.scale(a2, hh))
        k3w2 = ia.add(w2, ia.scale(b2, hh))
        c3, s3 = ia.cos_sin(ia.add(q2, ia.scale(k2w2, hh)))
        a3, b3 = _accel(c3, s3, k3w1, k3w2, v1, v2, pm, k)
        k4w1 = ia.add(w1, ia.scale(a3, h))
        k4w2 = ia.add(w2, ia.scale(b3, h))
        c4, s4 = ia.cos_sin(ia.add(q2, ia.scale(k3w2, h)))
        a4, b4 = _accel(c4, s4, k4w1, k4w2, v1, v2, pm, k)
        sw1 = ia.add(ia.add(w1, ia.scale(ia.add(k2w1, k3w1), 2.0)), k4w1)
        sw2 = ia.add(ia.add(w2, ia.scale(ia.add(k2w2, k3w2), 2.0)), k4w2)
        sa1 = ia.add(ia.add(a1, ia.scale(ia.add(a2, a3), 2.0)), a4)
        sa2 = ia.add(ia.add(b1, ia.scale(ia.add(b2, b3), 2.0)), b4)
        q1 = ia.add(q1, ia.scale(sw1, h6))
        q2n = ia.add(q2, ia.scale(sw2, h6))
        w1 = ia.add(w1, ia.scale(sa1, h6))
        w2 = ia.add(w2, ia.scale(sa2, h6))
        q2 = q2n
    out = np.empty((4, 2, u.shape[2]))
    out[0], out[1], out[2], out[3] = q1, q2, w1, w2
    return out


@nb.njit(cache=True)
def arm_enclosure(
    lo: np.ndarray, hi: np.ndarray, k: np.ndarray, dt: float, substeps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arm's tick and its Jacobian enclosed over a box of inputs (module docstring).

    Parameters
    ----------
    lo, hi : ndarray
        (7,) the ends of the input box U: q1, q2 [rad], q1', q2' [rad/s], v1, v2 [V], payload [kg]
        (:data:`N_IN`); lo = hi encloses the map at a point.
    k : ndarray
        The arm's constants, from :func:`arm_constants`.
    dt : float
        The control period T over which the voltage is held [s].
    substeps : int
        RK4 steps of h = dt / substeps (the kernel's tick: 1).

    Returns
    -------
    f_lo, f_hi : ndarray
        (4,) ends of intervals containing the next q1, q2 [rad], q1', q2' [rad/s] (:data:`N_OUT`) at every point
        of U; NaN where an inertia determinant's interval contains 0.
    J_lo, J_hi : ndarray
        (4, 7) ends of intervals containing the Jacobian of the map (outputs by inputs) at every point of U.
    """
    out = _rk4(ia.variables(lo, hi), k, dt, substeps)
    return out[:, 0, 0].copy(), out[:, 1, 0].copy(), out[:, 0, 1:].copy(), out[:, 1, 1:].copy()


__all__ = ["N_IN", "N_OUT", "arm_constants", "arm_enclosure"]
