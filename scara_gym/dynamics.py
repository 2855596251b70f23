"""The arm's dynamics, written once as jitted pure functions of (state, input, params).

State x = [q1, q2, dq1, dq2] in rad and rad/s (q2 relative to link 1); input v = [v1, v2] in volts;
an optional load torque d = [d1, d2] in N m opposes the motors; params is :meth:`ArmParams.packed`.
Three plants share one code path, selected by an integer ``plant``:

* ``PLANT_NONLINEAR`` (0): the full coupled model (3.28), M~(q) q'' + V~(q, q') = K_M v - d.
* ``PLANT_LINEAR`` (1): its linearisation at x0 = 0, u0 = 0 (3.31-3.32), i.e. M~(0) q'' + B_M q' = K_M v - d;
  this is the model behind the transfer matrix (5.9).
* ``PLANT_DECOUPLED`` (2): the independent joint models (3.36-3.37), the diagonal of M~(0).

An arm with Coulomb friction (``fc1``, ``fc2`` of :class:`~scara_gym.params.ArmParams`) adds -fc_i tanh(q_i' / v_s)
to joint i's torque in the nonlinear and the decoupled plants (both are nonlinear models of the arm; the smooth
sign keeps the fixed-step RK4 accurate through rest). The linear plant has none: it is the linearisation at
rest, where sign(q') has no derivative, and the model of the transfer matrix, the CDM design and the
certificates, none of which covers Coulomb friction. With fc_i = 0 the term is skipped, not added as 0.0, so the
thesis model's numbers are unchanged bit for bit (and a non-finite speed is not turned into a NaN torque).

Gravity plays no part (planar SCARA). The kernels, the envs and the analysis all call these functions.
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Callable
from typing import Any, TypeVar

import numba as nb
import numpy as np

from scara_gym.errors import check_choice
from scara_gym.params import P_B1, P_B2, P_FC1, P_FC2, P_INV_VS, P_J1, P_J2, P_JM1, P_JM2, P_K1, P_K2, P_R

PLANT_NONLINEAR = 0
PLANT_LINEAR = 1
PLANT_DECOUPLED = 2
PLANTS = ("nonlinear", "linear", "decoupled")
"""Plant names, indexed by the integer codes above."""

_F = TypeVar("_F", bound=Callable[..., Any])

_ENTRIES = {
    "x": """x : ndarray
    State [q1, q2, dq1, dq2] [rad, rad/s], shape (4,).""",
    "v": """v : ndarray
    Motor voltages [V], shape (2,).""",
    "d": """d1, d2 : float
    Load torques opposing the motors [N m].""",
    "dt": """dt : float
    Time to advance [s].""",
    "p": """p : ndarray or tuple of float
    The packed arm, :meth:`ArmParams.packed` (or its :func:`params_tuple`).""",
    "p_array": """p : ndarray
    The packed arm, :meth:`ArmParams.packed`.""",
    "plant": """plant : int
    :data:`PLANT_NONLINEAR`, :data:`PLANT_LINEAR` or :data:`PLANT_DECOUPLED`.""",
}
"""The numpydoc Parameters entries that several functions here share, written once (see :func:`_shared_entries`)."""

_ENTRY_LINE = re.compile(r"^( *)%\((\w+)\)s$", re.M)


def _shared_entries(func: _F) -> _F:
    """Fill ``func``'s docstring from :data:`_ENTRIES`: a line ``%(name)s`` becomes that entry, indented as the line.

    Applied under ``nb.njit``, so that the dispatcher, which takes its ``__doc__`` from the function, shows the
    filled text; the function's code is untouched.
    """
    func.__doc__ = _ENTRY_LINE.sub(lambda m: textwrap.indent(_ENTRIES[m[2]], m[1]), func.__doc__ or "")
    return func


def plant_code(name: str) -> int:
    """The integer code of a plant name.

    Parameters
    ----------
    name : str
        One of :data:`PLANTS`: ``"nonlinear"``, ``"linear"`` or ``"decoupled"``.

    Returns
    -------
    int
        Its index in :data:`PLANTS` (:data:`PLANT_NONLINEAR`, :data:`PLANT_LINEAR`, :data:`PLANT_DECOUPLED`).

    Raises
    ------
    ParameterError
        Naming ``plant`` and the choices if ``name`` is not one of :data:`PLANTS`.
    """
    return PLANTS.index(check_choice("plant", name, PLANTS))


@nb.njit(cache=True, inline="always", error_model="numpy")
def _mass_matrix_cs(c2: float, p: np.ndarray, plant: int) -> tuple[float, float, float]:
    """(M11, M12, M22) of M~ given c2 = cos q2 (1 for the linear and decoupled plants) [kg m^2]."""
    if plant != PLANT_NONLINEAR:
        c2 = 1.0
    J1, J2, r = p[P_J1], p[P_J2], p[P_R]
    m11 = J1 + J2 + p[P_JM1] + 2.0 * r * c2
    m12 = J2 + r * c2 if plant != PLANT_DECOUPLED else 0.0
    m22 = J2 + p[P_JM2]
    return m11, m12, m22


@nb.njit(cache=True, inline="always", error_model="numpy")
@_shared_entries
def mass_matrix(q2: float, p: np.ndarray, plant: int) -> tuple[float, float, float]:
    """Entries of the inertia matrix M~(q) of (3.28) for the given plant.

    Parameters
    ----------
    q2 : float
        Joint-2 angle [rad] (ignored by the linear and decoupled plants).
    %(p)s
    %(plant)s

    Returns
    -------
    (float, float, float)
        M11, M12, M22 [kg m^2].
    """
    return _mass_matrix_cs(math.cos(q2), p, plant)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _accel_cs(
    c2: float, s2: float, dq1: float, dq2: float, v1: float, v2: float, d1: float, d2: float, p: np.ndarray, plant: int
) -> tuple[float, float]:
    """:func:`accel` given c2 = cos q2 and s2 = sin q2."""
    m11, m12, m22 = _mass_matrix_cs(c2, p, plant)
    t1 = p[P_K1] * v1 - d1 - p[P_B1] * dq1
    t2 = p[P_K2] * v2 - d2 - p[P_B2] * dq2
    if plant == PLANT_NONLINEAR:
        rs2 = p[P_R] * s2
        t1 += rs2 * (2.0 * dq1 * dq2 + dq2 * dq2)
        t2 -= rs2 * dq1 * dq1
    if plant != PLANT_LINEAR:  # Coulomb friction, smooth sign; skipped (not added as 0.0) when absent
        if p[P_FC1] != 0.0:
            t1 -= p[P_FC1] * math.tanh(dq1 * p[P_INV_VS])
        if p[P_FC2] != 0.0:
            t2 -= p[P_FC2] * math.tanh(dq2 * p[P_INV_VS])
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    return (m22 * t1 - m12 * t2) * inv_det, (m11 * t2 - m12 * t1) * inv_det


@nb.njit(cache=True, inline="always", error_model="numpy")
@_shared_entries
def accel(
    q2: float, dq1: float, dq2: float, v1: float, v2: float, d1: float, d2: float, p: np.ndarray, plant: int
) -> tuple[float, float]:
    """Joint accelerations from (3.29): M~^-1 (K_M v - d - V~).

    Parameters
    ----------
    q2 : float
        Joint-2 angle [rad].
    dq1, dq2 : float
        Joint rates [rad/s].
    v1, v2 : float
        Motor voltages [V].
    %(d)s
    %(p)s
    %(plant)s

    Returns
    -------
    (float, float)
        q1'' and q2'' [rad/s^2].
    """
    return _accel_cs(math.cos(q2), math.sin(q2), dq1, dq2, v1, v2, d1, d2, p, plant)


SMALL_ANGLE = 0.25
"""Largest RK4 stage offset [rad] for which :func:`_rotate` uses its series (far above h * |dq2| here)."""


@nb.njit(cache=True, inline="always", error_model="numpy")
def _rotate(c: float, s: float, d: float) -> tuple[float, float]:
    """(cos(q + d), sin(q + d)) from c = cos q, s = sin q, by the angle-addition formulas.

    For |d| <= SMALL_ANGLE, cos d and sin d come from their Taylor series to d^12 and d^11 (truncation below
    1e-17 relative), so an RK4 step needs one pair of trigonometric calls instead of four.
    """
    if abs(d) > SMALL_ANGLE:
        cd, sd = math.cos(d), math.sin(d)
    else:
        z = d * d
        cd = 1.0 + z * (
            -1.0 / 2
            + z * (1.0 / 24 + z * (-1.0 / 720 + z * (1.0 / 40320 + z * (-1.0 / 3628800 + z * (1.0 / 479001600)))))
        )
        sd = d * (
            1.0 + z * (-1.0 / 6 + z * (1.0 / 120 + z * (-1.0 / 5040 + z * (1.0 / 362880 + z * (-1.0 / 39916800)))))
        )
    return c * cd - s * sd, s * cd + c * sd


@nb.njit(cache=True, inline="always", error_model="numpy")
def params_tuple(
    p: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float]:
    """The packed parameters as a tuple of floats, for hot loops.

    Parameters
    ----------
    p : ndarray
        :meth:`ArmParams.packed`, shape (:data:`N_PACKED`,).

    Returns
    -------
    tuple of float
        Its :data:`N_PACKED` entries.

    Notes
    -----

    Every inlined call that takes an array updates its reference count (an atomic call that also stops the
    compiler from keeping anything in registers across it); a tuple of floats costs nothing. The functions
    here index either alike.
    """
    return p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11]  # the N_PACKED entries


@nb.njit(cache=True, inline="always", error_model="numpy")
@_shared_entries
def rk4(
    q1: float,
    q2: float,
    w1: float,
    w2: float,
    v1: float,
    v2: float,
    d1: float,
    d2: float,
    dt: float,
    substeps: int,
    p: np.ndarray,
    plant: int,
) -> tuple[float, float, float, float]:
    """The state (q1, q2, dq1, dq2) after ``dt`` seconds of ``substeps`` classical RK4 steps, input held (ZOH).

    On scalars, so that a caller's loop keeps the state in registers (see :func:`rk4_step` for arrays).

    Parameters
    ----------
    q1, q2 : float
        Joint angles [rad] at the start.
    w1, w2 : float
        Joint rates [rad/s] at the start.
    v1, v2 : float
        Motor voltages [V], held over ``dt``.
    d1, d2 : float
        Load torques opposing the motors [N m], held over ``dt``.
    %(dt)s
    substeps : int
        Number of RK4 steps of ``dt / substeps`` each.
    %(p)s
    %(plant)s

    Returns
    -------
    (float, float, float, float)
        q1, q2 [rad], dq1, dq2 [rad/s] after ``dt``.
    """
    h = dt / substeps
    for _ in range(substeps):
        c, s = math.cos(q2), math.sin(q2)
        a1, b1 = _accel_cs(c, s, w1, w2, v1, v2, d1, d2, p, plant)
        k2w1, k2w2 = w1 + 0.5 * h * a1, w2 + 0.5 * h * b1
        c2, s2 = _rotate(c, s, 0.5 * h * w2)
        a2, b2 = _accel_cs(c2, s2, k2w1, k2w2, v1, v2, d1, d2, p, plant)
        k3w1, k3w2 = w1 + 0.5 * h * a2, w2 + 0.5 * h * b2
        c3, s3 = _rotate(c, s, 0.5 * h * k2w2)
        a3, b3 = _accel_cs(c3, s3, k3w1, k3w2, v1, v2, d1, d2, p, plant)
        k4w1, k4w2 = w1 + h * a3, w2 + h * b3
        c4, s4 = _rotate(c, s, h * k3w2)
        a4, b4 = _accel_cs(c4, s4, k4w1, k4w2, v1, v2, d1, d2, p, plant)
        q1, q2, w1, w2 = (
            q1 + h / 6.0 * (w1 + 2.0 * k2w1 + 2.0 * k3w1 + k4w1),
            q2 + h / 6.0 * (w2 + 2.0 * k2w2 + 2.0 * k3w2 + k4w2),
            w1 + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            w2 + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
        )
    return q1, q2, w1, w2


@nb.njit(cache=True, error_model="numpy")
@_shared_entries
def rk4_step(
    x: np.ndarray, v1: float, v2: float, d1: float, d2: float, dt: float, substeps: int, p: np.ndarray, plant: int
) -> None:
    """Advance a state in place by ``dt`` seconds with ``substeps`` classical RK4 steps, input held (ZOH).

    Parameters
    ----------
    x : ndarray
        State [q1, q2, dq1, dq2] [rad, rad/s], shape (4,); overwritten.
    v1, v2 : float
        Motor voltages [V].
    %(d)s
    %(dt)s
    substeps : int
        Number of RK4 steps.
    %(p)s
    %(plant)s
    """
    x[0], x[1], x[2], x[3] = rk4(x[0], x[1], x[2], x[3], v1, v2, d1, d2, dt, substeps, params_tuple(p), plant)


@nb.njit(cache=True, error_model="numpy")
@_shared_entries
def derivative(x: np.ndarray, v: np.ndarray, p: np.ndarray, plant: int) -> np.ndarray:
    """dx/dt = f(x, v) of the chosen plant (no load torque).

    Parameters
    ----------
    %(x)s
    %(v)s
    %(p)s
    %(plant)s

    Returns
    -------
    ndarray
        [dq1, dq2, q1'', q2''] [rad/s, rad/s^2], a new array of shape (4,).
    """
    a1, a2 = accel(x[1], x[2], x[3], v[0], v[1], 0.0, 0.0, p, plant)
    return np.array([x[2], x[3], a1, a2])


@nb.njit(cache=True, error_model="numpy")
@_shared_entries
def simulate_open_loop(
    x0: np.ndarray, v: np.ndarray, dt: float, substeps: int, p: np.ndarray, plant: int
) -> np.ndarray:
    """States at t = 0, dt, ..., N dt for voltages held over each period (no load torque).

    Parameters
    ----------
    x0 : ndarray
        Initial state [q1, q2, dq1, dq2] [rad, rad/s], shape (4,).
    v : ndarray
        Motor voltages [V], shape (N, 2), row k held over period k.
    dt : float
        Period [s].
    substeps : int
        RK4 steps per period.
    %(p)s
    %(plant)s

    Returns
    -------
    ndarray
        The states, shape (N + 1, 4), the first ``x0``.
    """
    n = v.shape[0]
    out = np.empty((n + 1, 4))
    x = x0.copy()
    out[0] = x
    for k in range(n):
        rk4_step(x, v[k, 0], v[k, 1], 0.0, 0.0, dt, substeps, p, plant)
        out[k + 1] = x
    return out


@nb.njit(cache=True, error_model="numpy")
@_shared_entries
def jacobians(x: np.ndarray, v: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Analytic A = df/dx and B = df/dv of the nonlinear model (3.31-3.32) at (x, v).

    Uses q'' = M^-1 (tau - V): d q''/dz = M^-1 (d tau/dz - dV/dz - (dM/dz) q''). The model of (3.31-3.32),
    without Coulomb friction: the linearised plant has none (see the module docstring), so an arm's fc1, fc2 are
    left out here as in ``PLANT_LINEAR``.

    Parameters
    ----------
    %(x)s
    %(v)s
    %(p_array)s

    Returns
    -------
    A : ndarray
        df/dx, shape (4, 4) [1/s, rad/s^2 per rad or per rad/s].
    B : ndarray
        df/dv, shape (4, 2) [rad/s^2 per V].
    """
    if p[P_FC1] != 0.0 or p[P_FC2] != 0.0:
        p = p.copy()
        p[P_FC1] = p[P_FC2] = 0.0
    q2, w1, w2 = x[1], x[2], x[3]
    c2, s2 = math.cos(q2), math.sin(q2)
    J1, J2, r = p[P_J1], p[P_J2], p[P_R]
    m11 = J1 + J2 + p[P_JM1] + 2.0 * r * c2
    m12 = J2 + r * c2
    m22 = J2 + p[P_JM2]
    det = m11 * m22 - m12 * m12
    i11, i12, i22 = m22 / det, -m12 / det, m11 / det
    qdd1, qdd2 = accel(q2, w1, w2, v[0], v[1], 0.0, 0.0, p, PLANT_NONLINEAR)
    # partial derivatives of h = tau - V - (dM) qdd with respect to q2, dq1, dq2
    dM11, dM12 = -2.0 * r * s2, -r * s2
    hq2_1 = r * c2 * (2.0 * w1 * w2 + w2 * w2) - (dM11 * qdd1 + dM12 * qdd2)
    hq2_2 = -r * c2 * w1 * w1 - (dM12 * qdd1)
    hw1_1 = 2.0 * r * s2 * w2 - p[P_B1]
    hw1_2 = -2.0 * r * s2 * w1
    hw2_1 = 2.0 * r * s2 * (w1 + w2)
    hw2_2 = -p[P_B2]
    A = np.zeros((4, 4))
    A[0, 2] = 1.0
    A[1, 3] = 1.0
    A[2, 1] = i11 * hq2_1 + i12 * hq2_2
    A[3, 1] = i12 * hq2_1 + i22 * hq2_2
    A[2, 2] = i11 * hw1_1 + i12 * hw1_2
    A[3, 2] = i12 * hw1_1 + i22 * hw1_2
    A[2, 3] = i11 * hw2_1 + i12 * hw2_2
    A[3, 3] = i12 * hw2_1 + i22 * hw2_2
    B = np.zeros((4, 2))
    B[2, 0] = i11 * p[P_K1]
    B[3, 0] = i12 * p[P_K1]
    B[2, 1] = i12 * p[P_K2]
    B[3, 1] = i22 * p[P_K2]
    return A, B


@nb.njit(cache=True, error_model="numpy")
@_shared_entries
def kinetic_energy(x: np.ndarray, p: np.ndarray) -> float:
    """Kinetic energy 0.5 q'^T M~(q) q' of arm and rotors.

    Parameters
    ----------
    %(x)s
    %(p_array)s

    Returns
    -------
    float
        The energy [J].
    """
    m11, m12, m22 = mass_matrix(x[1], p, PLANT_NONLINEAR)
    return 0.5 * (m11 * x[2] ** 2 + 2.0 * m12 * x[2] * x[3] + m22 * x[3] ** 2)


__all__ = [
    "PLANTS",
    "PLANT_DECOUPLED",
    "PLANT_LINEAR",
    "PLANT_NONLINEAR",
    "SMALL_ANGLE",
    "accel",
    "derivative",
    "jacobians",
    "kinetic_energy",
    "mass_matrix",
    "params_tuple",
    "plant_code",
    "rk4",
    "rk4_step",
    "simulate_open_loop",
]
