"""The identified quantities of an arm and the model of a log: the arm those quantities give, driven by a
log's voltages.

:data:`PARAMETERS` (and, with friction, :data:`FRICTION_PARAMETERS`) are the combinations a voltage-to-angle
experiment determines (see :mod:`scara_gym.identify`); :func:`theta_of` and :func:`arm_of` map an arm to them
and back. :func:`replay` simulates the angles a log would show (the kernel's RK4, each voltage held until the
next row, with the loop's delay and encoder offset).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numba as nb
import numpy as np

from scara_gym.dynamics import PLANT_NONLINEAR, rk4_step
from scara_gym.errors import ParameterError
from scara_gym.identify.logs import ArmLog
from scara_gym.params import (
    DEG,
    N_PACKED,
    P_B1,
    P_B2,
    P_FC1,
    P_FC2,
    P_INV_VS,
    P_J1,
    P_J2,
    P_JM1,
    P_JM2,
    P_K1,
    P_K2,
    P_R,
    THESIS_ARM,
    ArmParams,
)

PARAMETERS = ("I1/K1", "I2/K2", "B1/K1", "B2/K2", "r/K1", "r/K2", "payload")
"""The identified quantities, in the order of :attr:`~scara_gym.identify.result.Identification.values`."""

FRICTION_PARAMETERS = ("Fc1/K1", "Fc2/K2")
"""The Coulomb friction torques over each torque constant [V], identified after :data:`PARAMETERS` when asked."""

UNITS = {
    "I1/K1": "V s^2/rad",
    "I2/K2": "V s^2/rad",
    "B1/K1": "V s/rad",
    "B2/K2": "V s/rad",
    "r/K1": "V s^2/rad",
    "r/K2": "V s^2/rad",
    "payload": "kg",
    "Fc1/K1": "V",
    "Fc2/K2": "V",
}
"""Unit of each identified quantity."""

JOINT_PARAMETERS = {1: ("I1/K1", "B1/K1", "r/K1"), 2: ("I2/K2", "B2/K2", "r/K2")}
"""The quantities a joint's own voltage determines (refused, by name, when that joint is not excited)."""


# --- the parameterisation -------------------------------------------------------------------------------
def theta_of(arm: ArmParams) -> np.ndarray:
    """The identified quantities of an arm.

    Parameters
    ----------
    arm : ArmParams
        The arm.

    Returns
    -------
    ndarray
        Its values of :data:`PARAMETERS` (units :data:`UNITS`).
    """
    p = arm.packed()
    k1, k2 = p[P_K1], p[P_K2]
    return np.array(
        [
            (p[P_JM1] + p[P_J1] + p[P_J2] + 2.0 * p[P_R]) / k1,
            (p[P_JM2] + p[P_J2]) / k2,
            p[P_B1] / k1,
            p[P_B2] / k2,
            p[P_R] / k1,
            p[P_R] / k2,
            arm.payload,
        ]
    )


def friction_of(arm: ArmParams) -> np.ndarray:
    """The identified friction quantities (:data:`FRICTION_PARAMETERS`) of an arm.

    Parameters
    ----------
    arm : ArmParams
        The arm (its Coulomb torques fc1, fc2 [N m] and torque constants).

    Returns
    -------
    ndarray
        [fc1 / K_M1, fc2 / K_M2]: each joint's Coulomb torque over its torque constant [V], shape (2,).
    """
    return np.array([arm.fc1 / arm.K_M1, arm.fc2 / arm.K_M2])


def _packed_of(theta: np.ndarray, base: ArmParams) -> np.ndarray:
    """The packed vector of (3.28) for ``theta`` on the base arm's geometry, K_M1 and fc_speed (no validation):
    :data:`PARAMETERS`, then :data:`FRICTION_PARAMETERS` when fitted (no friction otherwise)."""
    i1, i2, b1, b2, rk1, rk2, m_l = theta[: len(PARAMETERS)]
    k1 = base.K_M1
    r = rk1 * k1
    k2 = r / rk2
    l1, l2, a1, a2 = base.l1, base.l2, base.a1, base.a2
    m2 = (r - m_l * l1 * l2) / (l1 * a2)
    j2 = m2 * a2**2 + m_l * l2**2
    j1 = base.m1 * base.mass_scale * a1**2 + m2 * l1**2 + m_l * l1**2
    p = np.empty(N_PACKED)
    p[P_J1], p[P_J2], p[P_R] = j1, j2, r
    p[P_JM1] = i1 * k1 - j1 - j2 - 2.0 * r
    p[P_JM2] = i2 * k2 - j2
    p[P_B1], p[P_B2] = b1 * k1, b2 * k2
    p[P_K1], p[P_K2] = k1, k2
    fc = theta[len(PARAMETERS) :]
    p[P_FC1], p[P_FC2] = (fc[0] * k1, fc[1] * k2) if len(fc) else (0.0, 0.0)
    p[P_INV_VS] = 1.0 / base.fc_speed
    return p


def arm_of(theta: Sequence[float], base: ArmParams = THESIS_ARM) -> ArmParams:
    """The :class:`ArmParams` whose identified quantities are ``theta``.

    Parameters
    ----------
    theta : sequence of float
        Values of :data:`PARAMETERS` (units :data:`UNITS`), then optionally of :data:`FRICTION_PARAMETERS`
        (without them the arm has no friction).
    base : ArmParams
        The arm whose geometry, m1, K_M1 and fc_speed are kept.

    Returns
    -------
    ArmParams
        The arm. A friction fitted below 0 (noise on an arm with none) gives an arm with none on that joint.

    Raises
    ------
    ParameterError
        If they imply a non-physical arm (negative link mass or rotor inertia).
    """
    theta = np.asarray(theta, float)
    friction = theta[len(PARAMETERS) :]
    base = dataclasses.replace(base, payload=0.0, damping_scale=1.0, torque_scale=1.0)
    p = _packed_of(theta, base)
    m_l = float(theta[6])
    m2 = (p[P_R] - m_l * base.l1 * base.l2) / (base.l1 * base.a2) / base.mass_scale
    bad = {
        "m2": m2,
        "J_M1": p[P_JM1],
        "J_M2": p[P_JM2],
        "K_M2": p[P_K2],
        "B_M1": p[P_B1],
        "B_M2": p[P_B2],
        "payload": m_l + 1e-12,
    }
    for name, value in bad.items():
        if not value > 0:
            raise ParameterError(
                f"the identified quantities imply {name} = {value:.4g}, which is not physical "
                f"(must be > 0); check the logs' units (s, V, deg) and excitation"
            )
    arm = dataclasses.replace(
        base, m2=float(m2), J_M1=float(p[P_JM1]), J_M2=float(p[P_JM2]), K_M2_deg=float(p[P_K2] / DEG), T1=1.0, T2=1.0
    )
    no_load = arm.packed()  # T only scales B: derive T from the fitted damping at no load
    t1 = (no_load[P_JM1] + no_load[P_J1] + no_load[P_J2] + 2.0 * no_load[P_R]) / p[P_B1]
    t2 = (no_load[P_JM2] + no_load[P_J2]) / p[P_B2]
    fc1, fc2 = (max(float(p[P_FC1]), 0.0), max(float(p[P_FC2]), 0.0)) if len(friction) else (0.0, 0.0)
    return dataclasses.replace(arm, T1=float(t1), T2=float(t2), payload=max(m_l, 0.0), fc1=fc1, fc2=fc2)


def thesis_start() -> np.ndarray:
    """The starting point: the thesis' own identification (first-order fits of figures 5.2-5.3, no payload).

    Returns
    -------
    ndarray
        :func:`theta_of` the thesis arm.
    """
    return theta_of(THESIS_ARM)


# --- the model of a log ------------------------------------------------------------------------------------
@nb.njit(cache=True, error_model="numpy")
def _replay_steps(x0: np.ndarray, v: np.ndarray, dts: np.ndarray, substeps: int, p: np.ndarray) -> np.ndarray:
    """Angles [rad] (N+1, 2) from x0 under the voltages v (N, 2) held over the steps dts (N,) [s]."""
    n = v.shape[0]
    out = np.empty((n + 1, 2))
    x = x0.copy()
    out[0, 0], out[0, 1] = x[0], x[1]
    for k in range(n):
        rk4_step(x, v[k, 0], v[k, 1], 0.0, 0.0, dts[k], substeps, p, PLANT_NONLINEAR)
        out[k + 1, 0], out[k + 1, 1] = x[0], x[1]
    return out


def applied_voltages(log: ArmLog, delay: int = 0) -> np.ndarray:
    """The voltages (N-1, 2) [V] the arm receives over each step [t_k, t_k+1) with a loop delay of ``delay`` ticks,
    on the log's own time stamps.

    Without delay, row k's own; with one, the latest row logged at least ``delay`` nominal periods before t_k
    (row k - delay of a uniform log), and the first row's before it (the log does not say what came before; an
    arm at rest under no voltage logs 0 V there, a moving one about its last voltage).

    Parameters
    ----------
    log : ArmLog
        The log.
    delay : int
        The loop delay [ticks], >= 0.

    Returns
    -------
    ndarray
        The voltages [V], (N-1, 2).
    """
    if delay == 0:
        return np.ascontiguousarray(log.v[:-1])
    period = log.period
    src = np.searchsorted(log.t, log.t[:-1] - delay * period + 1e-6 * period, side="right") - 1
    return np.ascontiguousarray(log.v[np.maximum(src, 0)])


def held_dropped(log: ArmLog) -> np.ndarray:
    """The voltages of a log's dropped rows held from the row before each (the fit's start).

    Parameters
    ----------
    log : ArmLog
        The log.

    Returns
    -------
    ndarray
        The voltages [V], (n_dropped, 2).
    """
    ticks = log.ticks
    if ticks is None or not len(log.dropped):
        return np.zeros((0, 2))
    return log.v[np.searchsorted(ticks, log.dropped) - 1]


def _grid_inputs(
    log: ArmLog, delay: int, dropped_v: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(applied voltages (M-1, 2) [V], steps (M-1,) [s], the rows' indices among the M simulated instants).

    A log on a grid is simulated on the whole grid, its dropped rows' voltages ``dropped_v`` (default held from
    the row before), the voltage of tick k reaching the arm at tick k + delay; a jittered log on its own time
    stamps (:func:`applied_voltages`)."""
    ticks = log.ticks
    if ticks is None:
        return applied_voltages(log, delay), np.diff(log.t), np.arange(len(log.t))
    m = int(ticks[-1]) + 1
    v = np.empty((m, 2))
    v[ticks] = log.v
    if m > len(ticks):
        v[log.dropped] = held_dropped(log) if dropped_v is None else np.asarray(dropped_v, float).reshape(-1, 2)
    src = np.maximum(np.arange(m - 1) - delay, 0)
    return np.ascontiguousarray(v[src]), np.full(m - 1, log.period), ticks


def replay(
    log: ArmLog,
    packed: np.ndarray,
    q0_deg: Sequence[float] | None = None,
    substeps: int = 1,
    *,
    w0_deg: Sequence[float] | None = None,
    delay: int = 0,
    offset_deg: Sequence[float] | None = None,
    dropped_v: np.ndarray | None = None,
) -> np.ndarray:
    """The angles the log would show [deg] (N, 2) for the model: the arm ``packed`` driven by the log's voltages.

    Parameters
    ----------
    log : ArmLog
        The log (its voltages and time stamps).
    packed : array (N_PACKED,)
        :meth:`ArmParams.packed`.
    q0_deg, w0_deg : pairs, optional
        The logged angles [deg] and the speeds [deg/s] at the first row (default the log's first angles, at rest).
    substeps : int
        RK4 steps per log step.
    delay : int
        Loop delay [ticks] (:func:`applied_voltages`).
    offset_deg : pair, optional
        Encoder zero offsets [deg]: logged = true + offset (default none).
    dropped_v : array (n_dropped, 2), optional
        The voltages of the log's dropped rows [V] (:attr:`~scara_gym.identify.logs.ArmLog.dropped`; default held
        from the row before).

    Returns
    -------
    array (N, 2)
        The logged angles of the model [deg].
    """
    off = np.zeros(2) if offset_deg is None else np.asarray(offset_deg, float)
    q0 = log.q[0] if q0_deg is None else np.asarray(q0_deg, float)
    w0 = np.zeros(2) if w0_deg is None else np.asarray(w0_deg, float)
    x0 = np.concatenate([(q0 - off) * DEG, w0 * DEG])
    volts, steps, rows = _grid_inputs(log, delay, dropped_v)
    return _replay_steps(x0, volts, steps, substeps, packed)[rows] / DEG + off


__all__ = [
    "FRICTION_PARAMETERS",
    "JOINT_PARAMETERS",
    "PARAMETERS",
    "UNITS",
    "applied_voltages",
    "arm_of",
    "friction_of",
    "held_dropped",
    "replay",
    "thesis_start",
    "theta_of",
]
