"""The plant the circle criterion closes its loop with: the arm linearised at rest (or the decoupled joint
models), ZOH-discretised at the controller's sample time; the payload given one way only."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.linalg import expm

from scara_gym.dynamics import jacobians
from scara_gym.errors import ParameterError, check_choice, check_finite, check_positive
from scara_gym.linear import RAD2DEG
from scara_gym.params import DEG, SAMPLE_TIME, THESIS_ARM, ArmParams, check_no_coulomb, one_payload

PlantKind = Literal["linear", "decoupled"]
PLANT_KINDS: tuple[str, ...] = ("linear", "decoupled")
"""Plants the certificate closes the loop with: the coupled linearisation at rest ('linear', the model of
(5.9) at q2 = 0) and the independent joint models (3.36-3.39) ('decoupled')."""
JOINTS = {"1": (0,), "2": (1,), "both": (0, 1)}


def zoh_matrices(Ac: np.ndarray, Bc: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of x' = Ac x + Bc v at sample time ``T`` [s]: (A, B) of x+ = A x + B v
    (one matrix exponential of the block [[Ac, Bc], [0, 0]] T).

    Parameters
    ----------
    Ac : ndarray
        (n, n) the continuous state matrix [1/s].
    Bc : ndarray
        (n, m) the continuous input matrix (state unit per s per input unit).
    T : float
        Sample time [s].

    Returns
    -------
    A : ndarray
        (n, n) the discrete state matrix.
    B : ndarray
        (n, m) the discrete input matrix (state unit per input unit).
    """
    n, m = Ac.shape[0], Bc.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = Ac * T, Bc * T
    E = expm(big)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True, eq=False)
class DiscretePlant:
    """ZOH-discretised plant x+ = A x + B v, y = C x (y in deg of the controlled joints, v in V).

    Attributes
    ----------
    A : ndarray
        The state matrix (states: the controlled angles [rad], both rates [rad/s]).
    B : ndarray
        The input matrix [rad/V, rad/s/V], one column per controlled joint.
    C : ndarray
        The output matrix [deg/rad].
    T : float
        Sample time [s].
    joints : tuple of int
        The controlled joints (0, 1).
    description : str
        The plant in words.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    T: float
    joints: tuple[int, ...]
    description: str


@functools.lru_cache(maxsize=64)
def discrete_plant(
    kind: PlantKind = "linear",
    *,
    joints: str = "both",
    payload: float | None = None,
    q2_deg: float = 0.0,
    arm: ArmParams = THESIS_ARM,
    T: float = SAMPLE_TIME,
) -> DiscretePlant:
    """The plant seen by the controlled joints (cached: one matrix exponential per configuration).

    'linear': the linearisation of (3.28) at rest with q2 = ``q2_deg`` and the payload (every coupling term);
    'decoupled': (3.36-3.39), each joint alone with its q2 = 0 inertia. With one controlled joint the other
    joint's voltage is 0 and its angle (which feeds nothing back at rest) is dropped.

    The payload is given once (:func:`scara_gym.params.one_payload`): ``payload`` [kg], or an ``arm`` that
    carries it (``payload=None`` or 0 takes the arm's own); two different values raise ParameterError.

    Parameters
    ----------
    kind : {"linear", "decoupled"}
        The plant.
    joints : {"1", "2", "both"}
        The controlled joints.
    payload : float or None
        The payload [kg] (None: the arm's own).
    q2_deg : float
        The elbow angle of the linearisation [deg] ('linear' only).
    arm : ArmParams
        The arm.
    T : float
        Sample time [s], > 0.

    Returns
    -------
    DiscretePlant
        The plant (read-only arrays).

    Raises
    ------
    ParameterError
        If a choice is unknown, ``q2_deg`` is not finite or given to the 'decoupled' plant, ``T`` is not > 0, the
        payload is given twice with two values, or the arm has Coulomb friction.
    """
    check_no_coulomb(arm, "discrete_plant")
    check_choice("plant", kind, PLANT_KINDS)
    check_choice("joints", joints, tuple(JOINTS))
    check_finite("q2_deg", q2_deg)
    check_positive("T", T)
    payload = float(one_payload(payload, arm))
    p = arm.with_payload(payload)
    if kind == "linear":
        Ac, Bc = jacobians(np.array([0.0, q2_deg * DEG, 0.0, 0.0]), np.zeros(2), p.packed())
        desc = f"linearised arm at rest, q2 = {q2_deg:g} deg, payload {payload:g} kg"
    else:
        if q2_deg != 0.0:
            raise ParameterError("q2_deg applies to the 'linear' plant only (the decoupled model is at q2 = 0)")
        M1, M2 = p.decoupled_inertia()
        Ac = np.zeros((4, 4))
        Ac[0, 2] = Ac[1, 3] = 1.0
        Ac[2, 2], Ac[3, 3] = -p.B_M1 / M1, -p.B_M2 / M2
        Bc = np.zeros((4, 2))
        Bc[2, 0], Bc[3, 1] = p.K_M1 / M1, p.K_M2 / M2
        desc = f"decoupled joint models, payload {payload:g} kg"
    js = JOINTS[joints]
    keep = [*js, 2, 3]  # the controlled angles and both rates
    Ac, Bc = Ac[np.ix_(keep, keep)], Bc[np.ix_(keep, list(js))]
    A, B = zoh_matrices(Ac, Bc, T)
    n = A.shape[0]
    C = np.zeros((len(js), n))
    for i in range(len(js)):
        C[i, i] = RAD2DEG
    for a in (A, B, C):
        a.setflags(write=False)
    return DiscretePlant(A=A, B=B, C=C, T=T, joints=js, description=desc)


__all__ = ["JOINTS", "PLANT_KINDS", "DiscretePlant", "PlantKind", "discrete_plant", "zoh_matrices"]
