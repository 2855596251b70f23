"""LTI views of the arm, all derived from :mod:`scara_gym.dynamics` and one :class:`ArmParams`.

Outputs are joint angles in degrees and inputs are volts, as in the thesis' (5.9) and (5.10).
* :func:`state_space` - the analytic linearisation (3.31-3.32) at any operating point.
* :func:`transfer_matrix` - P(s) of (3.33)/(5.9), each element reduced (the s of P12, P21 cancels).
* :func:`discrete_transfer_matrix` - the ZOH equivalent P(z) of (5.10).
* :func:`decoupled_models` - the independent joint models (3.38-3.39).

python-control is imported inside the functions that use it: it loads scipy.signal, slow to import, which the
circle certificate and the tuning objective never need.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from scara_gym.dynamics import jacobians
from scara_gym.params import DEG, SAMPLE_TIME, ArmParams

if TYPE_CHECKING:
    import control

RAD2DEG = 1.0 / DEG


def state_space(params: ArmParams, x0: np.ndarray | None = None, v0: np.ndarray | None = None) -> control.StateSpace:
    """Linearisation of (3.28) at an operating point.

    Parameters
    ----------
    params : ArmParams
        The arm (with its payload).
    x0 : ndarray or None
        The state [q1, q2, dq1, dq2] [rad, rad/s] (default the origin).
    v0 : ndarray or None
        The input voltages [V] (default zero).

    Returns
    -------
    control.StateSpace
        States [rad, rad/s], outputs the angles [deg], inputs the voltages [V].
    """
    import control

    x = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float)
    v = np.zeros(2) if v0 is None else np.asarray(v0, dtype=float)
    A, B = jacobians(x, v, params.packed())
    C = RAD2DEG * np.hstack([np.eye(2), np.zeros((2, 2))])
    return control.ss(A, B, C, np.zeros((2, 2)))


@dataclass(frozen=True)
class TransferCoefficients:
    """P(s) at the origin in the thesis' normalised form N_ij(s) / (s (d2 s^2 + d1 s + 1)).

    Attributes
    ----------
    den : ndarray
        [d2, d1, 1] (d2 [s^2], d1 [s]).
    num : ((ndarray, ndarray), (ndarray, ndarray))
        ``num[i][j]``: the numerator polynomial (highest power first) [deg/V].
    """

    den: np.ndarray
    num: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def transfer_coefficients(params: ArmParams) -> TransferCoefficients:
    """Coefficients of (3.33) at the origin, normalised as (5.9) prints them.

    Parameters
    ----------
    params : ArmParams
        The arm (with its payload).

    Returns
    -------
    TransferCoefficients
        The common denominator and the four numerators.
    """
    A, B = jacobians(np.zeros(4), np.zeros(2), params.packed())
    a33, a34, a43, a44 = A[2, 2], A[2, 3], A[3, 2], A[3, 3]
    b31, b32, b41, b42 = B[2, 0], B[2, 1], B[3, 0], B[3, 1]
    c0 = a33 * a44 - a34 * a43
    den = np.array([1.0, -(a33 + a44), c0]) / c0
    g = RAD2DEG / c0
    n11 = g * np.array([b31, -a44 * b31 + a34 * b41])
    n12 = g * np.array([b32, -a44 * b32 + a34 * b42])
    n21 = g * np.array([b41, -a33 * b41 + a43 * b31])
    n22 = g * np.array([b42, -a33 * b42 + a43 * b32])
    return TransferCoefficients(den=den, num=((n11, n12), (n21, n22)))


def _element_tf(num: np.ndarray, den: np.ndarray) -> control.TransferFunction:
    """num / (s * den), with a vanishing constant term of num cancelled against the s."""
    import control

    num = np.array(num, dtype=float)
    if abs(num[-1]) <= 1e-12 * np.max(np.abs(num)):
        return control.tf(num[:-1], den)
    return control.tf(num, np.polymul(den, [1.0, 0.0]))


def transfer_matrix(params: ArmParams) -> list[list[control.TransferFunction]]:
    """P(s) of (5.9) as a 2x2 nested list of reduced SISO transfer functions.

    Parameters
    ----------
    params
        As :func:`transfer_coefficients`.

    Returns
    -------
    list of list of control.TransferFunction
        The 2x2 elements [deg/V], row i the output of joint i+1, column j the input of joint j+1.
    """
    c = transfer_coefficients(params)
    return [[_element_tf(c.num[i][j], c.den) for j in range(2)] for i in range(2)]


def discrete_transfer_matrix(params: ArmParams, dt: float = SAMPLE_TIME) -> list[list[control.TransferFunction]]:
    """ZOH equivalent P(z) of each reduced element of P(s) of this arm, monic as (5.10) prints it.

    Parameters
    ----------
    params : ArmParams
        The arm (with its payload).
    dt : float
        Sampling period [s] (default the thesis' 1 ms).

    Returns
    -------
    list of list of control.TransferFunction
        The 2x2 elements [deg/V] of period ``dt``, row i the output of joint i+1, column j the input of joint j+1.
    """
    return zoh(transfer_matrix(params), dt)


def discrete_state_space(params: ArmParams, dt: float = SAMPLE_TIME) -> control.StateSpace:
    """ZOH discretisation of :func:`state_space` at the origin (a minimal-free 4-state model).

    Parameters
    ----------
    params, dt
        As :func:`discrete_transfer_matrix`.

    Returns
    -------
    control.StateSpace
        The discrete model, period ``dt``.
    """
    import control

    return control.c2d(state_space(params), dt, method="zoh")


def decoupled_models(params: ArmParams) -> tuple[control.TransferFunction, control.TransferFunction]:
    """Independent joint models (3.38-3.39): (K_Mi / B_Mi) / (s (T_i s + 1)) in deg/V.

    T_i is the effective time constant of the given arm (with its payload), M_i / B_Mi.

    Parameters
    ----------
    params
        As :func:`transfer_matrix`.

    Returns
    -------
    (control.TransferFunction, control.TransferFunction)
        The models of joints 1 and 2 [deg/V].
    """
    import control

    M1, M2 = params.decoupled_inertia()
    out = []
    for K, B, M in ((params.K_M1, params.B_M1, M1), (params.K_M2, params.B_M2, M2)):
        out.append(control.tf([RAD2DEG * K / B], [M / B, 1.0, 0.0]))
    return out[0], out[1]


PRINTED_59_DEN = np.array([0.0367, 0.4219, 1.0])
"""Denominator d2 s^2 + d1 s + 1 of (5.9) as printed in the thesis."""
PRINTED_59_NUM = (
    (np.array([28.4155, 181.8685]), np.array([-13.1301, 0.0])),
    (np.array([-27.2763, 0.0]), np.array([109.1570, 410.8829])),
)
"""Numerators of (5.9) as printed [deg/V]; P(z) of (5.10) is the ZOH of exactly these."""


def printed_transfer_matrix() -> list[list[control.TransferFunction]]:
    """P(s) of (5.9) with the thesis' printed coefficients (the source of its (5.10)).

    Returns
    -------
    list of list of control.TransferFunction
        The 2x2 elements [deg/V], row i the output of joint i+1, column j the input of joint j+1.
    """
    return [[_element_tf(PRINTED_59_NUM[i][j], PRINTED_59_DEN) for j in range(2)] for i in range(2)]


def zoh(
    elements: list[list[control.TransferFunction]], dt: float = SAMPLE_TIME
) -> list[list[control.TransferFunction]]:
    """ZOH-discretise each SISO element and normalise it monic (the form (5.10) prints).

    Parameters
    ----------
    elements : list of list of control.TransferFunction
        Continuous SISO elements.
    dt : float
        Sampling period [s] (default the thesis' 1 ms).

    Returns
    -------
    list of list of control.TransferFunction
        The discrete elements, in the same layout.
    """
    import control

    out = []
    for row in elements:
        out_row = []
        for g in row:
            gd = control.c2d(g, dt, method="zoh")
            num, den = np.ravel(gd.num[0][0]), np.ravel(gd.den[0][0])
            out_row.append(control.tf(num / den[0], den / den[0], dt))
        out.append(out_row)
    return out


__all__ = [
    "PRINTED_59_DEN",
    "PRINTED_59_NUM",
    "RAD2DEG",
    "TransferCoefficients",
    "decoupled_models",
    "discrete_state_space",
    "discrete_transfer_matrix",
    "printed_transfer_matrix",
    "state_space",
    "transfer_coefficients",
    "transfer_matrix",
    "zoh",
]
