"""What a set-point method is asked about (:class:`SetpointProblem`) and returns for one region, and the pieces
every method computes the same way: the state scaling of its Lyapunov solves, the saturation sector of a region
and the region functionals' norms (steps 2 and 5 of :mod:`scara_gym.stability.setpoint.certify`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from scara_gym.controllers import JointLaw
from scara_gym.params import ArmParams
from scara_gym.stability.setpoint.family import Region, TaskFamily
from scara_gym.stability.setpoint.ldi import IE, IQ, IW, IY, N_STATE, RAD2DEG

SCALE = np.array([RAD2DEG, RAD2DEG, RAD2DEG * 0.05, RAD2DEG * 0.05, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
"""State scaling of the Lyapunov solves (x_scaled = SCALE x~): angles in deg, rates in 20 deg/s, volts, deg."""


@dataclass(frozen=True)
class SetpointProblem:
    """The loop and the tasks whose regions a set-point method assesses (one per certificate; the region
    iteration asks for one region of it at a time).

    Attributes
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2.
    family : TaskFamily
        The tasks.
    arm : ArmParams
        The arm.
    T : float
        Sample time [s].
    v_sat : float
        The actuator's saturation [V].
    """

    laws: tuple[JointLaw, JointLaw]
    family: TaskFamily
    arm: ArmParams
    T: float
    v_sat: float


class Refusal(NamedTuple):
    """A region a method could not assess: the spectral radius of its central or worst vertex and why, in words.

    A tuple, so that :func:`~scara_gym.stability.setpoint.certify.certify_setpoint` tells it from an
    :class:`Assessment` by ``isinstance(result, tuple)``, and a method may return a plain ``(radius, why)``.

    Parameters
    ----------
    radius : float
        The spectral radius [-].
    why : str
        The reason.
    """

    radius: float
    why: str


@dataclass
class Assessment:
    """Every number of one method's check of one region with one P.

    Attributes
    ----------
    P : ndarray
        (10, 10) the Lyapunov matrix, in the scaled coordinates of :data:`SCALE`.
    rho : float
        The vertex contraction per tick [-].
    margin_I, margin_plant : float
        The margins added to it [-] (0 where the method has none).
    rho_total : float
        The proven contraction per tick [-].
    c_max : float
        The bound on ||x~||_P.
    implied : ndarray
        (5, 2) the region the bound implies (rows as :meth:`Region.as_array`).
    eps : tuple of float
        The saturation sector's lower end per joint [-].
    intervals : tuple of dict
        The gradient intervals per joint, by coefficient name.
    central_radius : float
        The spectral radius the method reports [-].
    n_vertices : int
        The vertex matrices checked.
    """

    P: np.ndarray
    rho: float
    margin_I: float
    margin_plant: float
    rho_total: float
    c_max: float
    implied: np.ndarray
    eps: tuple[float, float]
    intervals: tuple[dict[str, tuple[float, float]], ...]
    central_radius: float
    n_vertices: int


def sat_lower(laws: tuple[JointLaw, JointLaw], region: Region, v_sat: float) -> np.ndarray:
    """eps per joint: the saturation's sector [eps, 1] on |z| <= z_volt (1 for anti-windup laws).

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2.
    region : Region
        The region (its ``z_volt`` [V]).
    v_sat : float
        The actuator's saturation [V].

    Returns
    -------
    ndarray
        (2,) eps per joint [-].
    """
    aw = tuple(bool(getattr(law, "anti_windup", False)) for law in laws)
    return np.array([1.0 if aw[j] else min(1.0, v_sat / region.z_volt[j]) for j in (0, 1)])


def functional_norms(Linv: np.ndarray, zr: np.ndarray) -> np.ndarray:
    """sqrt(h' P^-1 h) of each region functional (e, Dy, De, q', z per joint): the implied region per unit c_max.

    Parameters
    ----------
    Linv : ndarray
        (10, 10) the inverse Cholesky factor of P (P^-1 = Linv' Linv).
    zr : ndarray
        The z rows at the gradient box's corners, (n, 2, 10).

    Returns
    -------
    ndarray
        (5, 2): rows e [deg], Dy, De [deg per tick], q' [deg/s], z [V] per unit c_max.
    """
    H = np.zeros((4, 2, N_STATE))
    for j in (0, 1):
        H[0, j, IQ + j] = RAD2DEG
        H[1, j, IQ + j], H[1, j, IY + j] = RAD2DEG, -1.0
        H[2, j, IQ + j], H[2, j, IE + j] = -RAD2DEG, -1.0
        H[3, j, IW + j] = RAD2DEG
    hn = np.linalg.norm(H @ Linv.T, axis=-1)  # (4, 2): sqrt(h' P^-1 h)
    zn = np.linalg.norm(zr @ Linv.T, axis=-1).max(axis=0)  # (2,)
    return np.vstack([hn, zn[None]])


__all__ = ["SCALE", "Assessment", "Refusal", "SetpointProblem", "functional_norms", "sat_lower"]
