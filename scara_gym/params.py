"""Physical parameters of the thesis SCARA arm: one frozen, validated set, packed once for the kernels.

The reconciled set of SPEC section 2 (``docs/model.md``; chapter 5.1 masses and lengths, Table A.1/A.2 rotor
inertias, the identified time constants and the published torque constants). Damping is derived from the identified time
constants at *no load* (eq. 3.38-3.39 at q2 = 0), so a payload changes inertia only, as on the real arm.
Everything downstream (dynamics, linear models, kernels, envs) consumes :meth:`ArmParams.packed`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scara_gym.errors import ParameterError, check_nonnegative, check_positive

DEG = math.pi / 180.0
"""Radians per degree."""

# Index layout of the packed parameter vector consumed by the jitted dynamics.
P_J1, P_J2, P_R, P_JM1, P_JM2, P_B1, P_B2, P_K1, P_K2 = range(9)
N_PACKED = 9


@dataclass(frozen=True)
class ArmParams:
    """Two-link direct-drive SCARA arm with actuators (thesis eq. 3.28). SI units unless stated.

    Attributes:
        m1, m2: link masses [kg].
        l1, l2: link lengths [m].
        a1, a2: distance of each link's centre of mass from its joint [m].
        J_M1, J_M2: rotor inertias [kg m^2].
        T1, T2: identified open-loop time constants at no load [s].
        K_M1_deg, K_M2_deg: torque constants as published, per degree [N m / V / deg-unit].
        payload: point mass at the end effector, distance l2 from joint 2 [kg].
        mass_scale, damping_scale, torque_scale: multiplicative perturbations (1 = nominal) of the link
            masses, the damping constants and the torque constants, for robustness studies.
    """

    m1: float = 12.27
    m2: float = 1.24
    l1: float = 0.2
    l2: float = 0.2
    a1: float = 0.063
    a2: float = 0.080
    J_M1: float = 0.085
    J_M2: float = 0.021
    T1: float = 0.2657
    T2: float = 0.1563
    K_M1_deg: float = 158.0801
    K_M2_deg: float = 76.0955
    payload: float = 0.0
    mass_scale: float = 1.0
    damping_scale: float = 1.0
    torque_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "m1",
            "m2",
            "l1",
            "l2",
            "a1",
            "a2",
            "J_M1",
            "J_M2",
            "T1",
            "T2",
            "K_M1_deg",
            "K_M2_deg",
            "mass_scale",
            "damping_scale",
            "torque_scale",
        ):
            check_positive(name, getattr(self, name))
        check_nonnegative("payload", self.payload)
        if self.a1 > self.l1 * 1.5 or self.a2 > self.l2 * 1.5:
            raise ParameterError("a1, a2 (centre of mass) must lie within 1.5 link lengths of the joint")

    # --- derived inertial quantities (point masses, eq. 3.17) -----------------------------------
    def _inertia(self, payload: float) -> tuple[float, float, float]:
        m1, m2 = self.m1 * self.mass_scale, self.m2 * self.mass_scale
        J1 = m1 * self.a1**2 + m2 * self.l1**2 + payload * self.l1**2
        J2 = m2 * self.a2**2 + payload * self.l2**2
        r = m2 * self.l1 * self.a2 + payload * self.l1 * self.l2
        return J1, J2, r

    @property
    def J1(self) -> float:
        """m1 a1^2 + m2 l1^2 (+ m_L l1^2) [kg m^2]."""
        return self._inertia(self.payload)[0]

    @property
    def J2(self) -> float:
        """m2 a2^2 (+ m_L l2^2) [kg m^2]."""
        return self._inertia(self.payload)[1]

    @property
    def r(self) -> float:
        """Coupling inertia m2 l1 a2 (+ m_L l1 l2) [kg m^2]."""
        return self._inertia(self.payload)[2]

    @property
    def B_M1(self) -> float:
        """Joint-1 damping from T1 at no load and q2 = 0: (J_M1 + J1 + J2 + 2r)/T1 [N m s/rad]."""
        J1, J2, r = self._inertia(0.0)
        return (self.J_M1 + J1 + J2 + 2.0 * r) / self.T1 * self.damping_scale

    @property
    def B_M2(self) -> float:
        """Joint-2 damping from T2 at no load: (J_M2 + J2)/T2 [N m s/rad]."""
        _, J2, _ = self._inertia(0.0)
        return (self.J_M2 + J2) / self.T2 * self.damping_scale

    @property
    def K_M1(self) -> float:
        """Joint-1 torque constant in SI [N m/V] (published value is per degree: times pi/180)."""
        return self.K_M1_deg * DEG * self.torque_scale

    @property
    def K_M2(self) -> float:
        """Joint-2 torque constant in SI [N m/V]."""
        return self.K_M2_deg * DEG * self.torque_scale

    def decoupled_inertia(self) -> tuple[float, float]:
        """Effective inertias of the decoupled joint models (3.36-3.37): (J_M1+J1+J2+2r, J_M2+J2)."""
        J1, J2, r = self._inertia(self.payload)
        return self.J_M1 + J1 + J2 + 2.0 * r, self.J_M2 + J2

    def with_payload(self, payload: float) -> ArmParams:
        """The same arm carrying a payload at the end effector.

        Parameters
        ----------
        payload : float
            The payload [kg], >= 0.

        Returns
        -------
        ArmParams
            A copy of this arm with ``payload``.

        Raises
        ------
        ParameterError
            If ``payload`` is negative or not finite.
        """
        return dataclasses.replace(self, payload=payload)

    def perturbed(self, *, mass_scale: float = 1.0, damping_scale: float = 1.0, torque_scale: float = 1.0) -> ArmParams:
        """The same arm with masses, damping and torque constants scaled by the given factors."""
        return dataclasses.replace(
            self,
            mass_scale=self.mass_scale * mass_scale,
            damping_scale=self.damping_scale * damping_scale,
            torque_scale=self.torque_scale * torque_scale,
        )

    def packed(self) -> np.ndarray:
        """Float64 vector [J1, J2, r, J_M1, J_M2, B_M1, B_M2, K_M1, K_M2] (SI) for the jitted code."""
        J1, J2, r = self._inertia(self.payload)
        out = np.empty(N_PACKED)
        out[P_J1], out[P_J2], out[P_R] = J1, J2, r
        out[P_JM1], out[P_JM2] = self.J_M1, self.J_M2
        out[P_B1], out[P_B2] = self.B_M1, self.B_M2
        out[P_K1], out[P_K2] = self.K_M1, self.K_M2
        return out


def one_payload(payload: Any, arm: ArmParams, *, name: str = "payload") -> Any:
    """The payload of a task that can be given as an argument or on its arm: the payload is given once.

    The one rule of every place that takes both a payload and an arm (scenarios, env options, the stability
    plant and report, the command line): two sources of the same quantity could disagree silently.

    Parameters
    ----------
    payload : float, (float, float) or None
        The payload given as an argument [kg] (a range where the caller draws it); ``None`` or 0 means not
        given.
    arm : ArmParams
        The arm, whose ``payload`` [kg] is 0 when it carries none.
    name : str
        The argument's name in the error message (``"--payload"`` on the command line).

    Returns
    -------
    float or (float, float)
        ``payload`` when it is given, else the arm's payload [kg].

    Raises
    ------
    ParameterError
        If a scalar ``payload`` is negative or not finite, or if both ``payload`` and the arm carry a payload
        and the two differ.
    """
    if payload is None or (not isinstance(payload, tuple | list) and check_nonnegative(name, payload) == 0.0):
        return arm.payload
    if arm.payload != 0.0 and payload != arm.payload:
        shown = payload if isinstance(payload, tuple | list) else f"{payload:g}"
        raise ParameterError(
            f"payload is given twice and the two disagree: {name}={shown} kg and an arm carrying "
            f"{arm.payload:g} kg; give it once (leave {name} at 0 to take the arm's)"
        )
    return payload


THESIS_ARM = ArmParams()
"""The reconciled thesis arm (SPEC section 2), no payload."""

THESIS_PAYLOAD_KG = 0.8
"""The payload of the thesis' load experiments [kg]."""

SAMPLE_TIME = 1e-3
"""Controller sampling period of the thesis [s]."""

V_SAT = 8.0
"""D/A output saturation [V]."""

ENCODER_COUNTS = (614_400, 507_904)
"""Encoder resolution of joints 1 and 2 [counts/rev]."""


__all__ = [
    "DEG",
    "ENCODER_COUNTS",
    "N_PACKED",
    "P_B1",
    "P_B2",
    "P_J1",
    "P_J2",
    "P_JM1",
    "P_JM2",
    "P_K1",
    "P_K2",
    "P_R",
    "SAMPLE_TIME",
    "THESIS_ARM",
    "THESIS_PAYLOAD_KG",
    "V_SAT",
    "ArmParams",
    "one_payload",
]
