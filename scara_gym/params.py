"""Physical parameters of the thesis SCARA arm: one frozen, validated set, packed once for the kernels.

The reconciled set of SPEC section 2 (``docs/model.md``; chapter 5.1 masses and lengths, Table A.1/A.2 rotor
inertias, the identified time constants and the published torque constants). Damping is derived from the identified time
constants at no load (eq. 3.38-3.39 at q2 = 0), so a payload changes inertia only, as on the real arm.
Everything downstream (dynamics, linear models, kernels, envs) consumes :meth:`ArmParams.packed`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scara_gym.errors import ParameterError, check_nonnegative

DEG = math.pi / 180.0
"""Radians per degree."""

# Index layout of the packed parameter vector consumed by the jitted dynamics: the inertias, damping and torque
# constants of (3.28), then the Coulomb friction torques and the inverse of their smoothing speed.
P_J1, P_J2, P_R, P_JM1, P_JM2, P_B1, P_B2, P_K1, P_K2, P_FC1, P_FC2, P_INV_VS = range(12)
N_PACKED = 12


SAMPLE_TIME = 1e-3
"""Controller sampling period of the thesis [s]."""

COULOMB_SPEED = 0.01
"""Default smoothing speed v_s of the Coulomb friction term tanh(q' / v_s) [rad/s] (0.57 deg/s: the sign to within
1e-8 above 0.1 rad/s; smooth enough for the 1 ms RK4 step up to fc = 0.5 N m on the thesis arm, see
:data:`COULOMB_STIFFNESS_MAX`)."""

COULOMB_STIFFNESS_MAX = 2.0
"""Largest SAMPLE_TIME * max(fc) / (fc_speed lambda_min(M~)) an arm may have (the classical RK4 is stable on the
negative real axis up to 2.78; the margin keeps the step accurate too)."""

COULOMB_FIELDS = ("fc1", "fc2", "fc_speed")
"""The :class:`ArmParams` fields of the Coulomb friction term (an arm file leaves them out at their defaults)."""

FRICTION_MODELS = ("none", "coulomb")
"""What ``scara identify --friction`` (``identify(friction=)``) accepts: no friction term (the default) or Coulomb
friction per joint."""

PAYLOAD_MAX_KG = 5.0
"""Heaviest payload [kg] the arm model, the envs and the CLI accept (the motors' rated load region)."""

ANGLE_MAX_DEG = 180.0
"""The largest |angle| of a goal, set point or start any part of the project accepts [deg]."""

ARM_UNITS: dict[str, str] = {
    "m1": "kg",
    "m2": "kg",
    "l1": "m",
    "l2": "m",
    "a1": "m",
    "a2": "m",
    "J_M1": "kg m^2",
    "J_M2": "kg m^2",
    "T1": "s",
    "T2": "s",
    "K_M1_deg": "N m/V per deg-unit",
    "K_M2_deg": "N m/V per deg-unit",
    "payload": "kg",
    "mass_scale": "1",
    "damping_scale": "1",
    "torque_scale": "1",
    "fc1": "N m",
    "fc2": "N m",
    "fc_speed": "rad/s",
}
"""Unit of each :class:`ArmParams` field, as the messages and the docs name it."""

ARM_RANGES: dict[str, tuple[float, float]] = {
    "m1": (1e-3, 1e3),
    "m2": (1e-3, 1e3),
    "l1": (1e-3, 10.0),
    "l2": (1e-3, 10.0),
    "a1": (1e-4, 15.0),
    "a2": (1e-4, 15.0),
    "J_M1": (1e-6, 1e2),
    "J_M2": (1e-6, 1e2),
    "T1": (SAMPLE_TIME, 1e2),
    "T2": (SAMPLE_TIME, 1e2),
    "K_M1_deg": (1e-2, 1e5),
    "K_M2_deg": (1e-2, 1e5),
    "payload": (0.0, PAYLOAD_MAX_KG),
    "mass_scale": (1e-2, 1e2),
    "damping_scale": (1e-2, 1e2),
    "torque_scale": (1e-2, 1e2),
    "fc1": (0.0, 1e2),
    "fc2": (0.0, 1e2),
    "fc_speed": (1e-4, 10.0),
}
"""The physical range [lo, hi] of each :class:`ArmParams` field (units :data:`ARM_UNITS`), defined once: the
arm's constructor, arm files (``--arm``, ``arm=``) and the docs use it. Masses 1 g to 1 t, links 1 mm to 10 m
(a centre of mass up to 1.5 link lengths out), rotor inertias 1e-6 to 100 kg m^2, torque constants 1e-2 to 1e5
(the thesis' 158 and 76), time constants from one control tick (an RK4 step of 1 ms is stable for them) to
100 s, the payload the envs' 0 to 5 kg, the perturbation scales 1/100 to 100, the Coulomb friction torques 0 (none,
the thesis model) to 100 N m (the motors give at most 22 and 11 N m at 8 V) and their smoothing speed 1e-4 to
10 rad/s (see :class:`ArmParams`). Each range holds the thesis arm
with orders of magnitude to spare; beyond it the products of the dynamics leave the float range or the arm
cannot move within an episode (a 1e300 kg link, a 1e-300 s time constant), which no simulation would report
as a result."""


def _shown(value: object) -> str:
    """``value`` for a message: an integer too long to read is described, not printed."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        return f"an integer of {len(str(abs(value)))} digits"
    return repr(value)


def arm_range(name: str) -> str:
    """The accepted range of an arm field as the messages and docs state it: ``[0.001, 1000] kg``.

    Parameters
    ----------
    name : str
        An :class:`ArmParams` field.

    Returns
    -------
    str
        Its range from :data:`ARM_RANGES` with its unit from :data:`ARM_UNITS` (none for a scale factor).
    """
    lo, hi = ARM_RANGES[name]
    unit = ARM_UNITS[name]
    return f"[{lo:g}, {hi:g}]" + ("" if unit == "1" else f" {unit}")


def check_arm_field(name: str, value: object) -> float:
    """``value`` as a float, or ParameterError unless it is a real number within the field's range.

    Parameters
    ----------
    name : str
        An :class:`ArmParams` field.
    value : object
        Its value (SI units, see :data:`ARM_UNITS`).

    Returns
    -------
    float
        The value.

    Raises
    ------
    ParameterError
        Naming the field and :func:`arm_range` unless ``value`` is an int or float (not bool) in the range.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ParameterError(f"{name} must be a number in {arm_range(name)}; got {_shown(value)}")
    lo, hi = ARM_RANGES[name]
    try:
        v = float(value)
    except OverflowError:  # an integer beyond the float range
        v = math.inf
    if not (lo <= v <= hi):
        raise ParameterError(f"{name} must be in {arm_range(name)}; got {_shown(value)}")
    return v


@dataclass(frozen=True)
class ArmParams:
    """Two-link direct-drive SCARA arm with actuators (thesis eq. 3.28). SI units unless stated.

    Each field must lie in its range of :data:`ARM_RANGES`.

    Attributes
    ----------
    m1, m2 : float
        Link masses [kg].
    l1, l2 : float
        Link lengths [m].
    a1, a2 : float
        Distance of each link's centre of mass from its joint [m].
    J_M1, J_M2 : float
        Rotor inertias [kg m^2].
    T1, T2 : float
        Identified open-loop time constants at no load [s].
    K_M1_deg, K_M2_deg : float
        Torque constants as published, per degree [N m / V / deg-unit].
    payload : float
        Point mass at the end effector, distance l2 from joint 2 [kg].
    mass_scale, damping_scale, torque_scale : float
        Multiplicative perturbations (1 = nominal) of the link masses, the damping constants and the torque
        constants, for robustness studies.
    fc1, fc2 : float
        Coulomb friction torques of the joints [N m]; 0 (the default) is the thesis model, viscous damping only.
    fc_speed : float
        The smoothing speed v_s of the Coulomb term [rad/s].

    Coulomb friction adds -fc_i tanh(q_i' / v_s) to joint i's torque in the nonlinear and decoupled plants
    (:mod:`scara_gym.dynamics`; the linearised plant has none: sign(q') has no derivative at rest). The smooth
    sign is the model on purpose: the exact sign(q') is discontinuous at rest, where a fixed-step RK4 would
    chatter about q' = 0 and lose its order, while tanh keeps the right-hand side smooth and, for
    |q'| >> v_s, is the sign to within exp(-2 |q'| / v_s). v_s must stay large enough for the 1 ms RK4 step:
    near rest the term acts as a damping fc_i / v_s, so an arm whose SAMPLE_TIME * max(fc_i) / (v_s
    lambda_min(M~)) exceeds :data:`COULOMB_STIFFNESS_MAX` is refused (lambda_min over q2). With fc1 = fc2 = 0
    the term is not evaluated at all, so every result of the thesis model is unchanged bit for bit. The
    stability certificates do not cover an arm with Coulomb friction and refuse it
    (:func:`check_no_coulomb`).

    Raises
    ------
    ParameterError
        Naming the field and its range if a field is not a real number within :data:`ARM_RANGES`, or if a centre
        of mass lies beyond 1.5 link lengths of its joint.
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
    fc1: float = 0.0
    fc2: float = 0.0
    fc_speed: float = COULOMB_SPEED

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_arm_field(f.name, getattr(self, f.name))
        if self.a1 > self.l1 * 1.5 or self.a2 > self.l2 * 1.5:
            raise ParameterError("a1, a2 (centre of mass) must lie within 1.5 link lengths of the joint")
        if self.has_coulomb:
            stiffness = SAMPLE_TIME * max(self.fc1, self.fc2) / (self.fc_speed * self._min_inertia())
            if not stiffness <= COULOMB_STIFFNESS_MAX:
                raise ParameterError(
                    f"Coulomb friction fc1={self.fc1:g}, fc2={self.fc2:g} N m with fc_speed={self.fc_speed:g} rad/s "
                    f"is too stiff for the {SAMPLE_TIME * 1e3:g} ms RK4 step (SAMPLE_TIME max(fc) / (fc_speed "
                    f"lambda_min(M)) = {stiffness:.3g}, must be <= {COULOMB_STIFFNESS_MAX:g}); raise fc_speed to at "
                    f"least {self.fc_speed * stiffness / COULOMB_STIFFNESS_MAX:.3g} rad/s"
                )

    @property
    def has_coulomb(self) -> bool:
        """Whether the arm has Coulomb friction (fc1 or fc2 non-zero)."""
        return self.fc1 != 0.0 or self.fc2 != 0.0

    def _min_inertia(self) -> float:
        """The smallest eigenvalue of M~(q) over q2 [kg m^2] (M~ is affine in cos q2: the least is at cos q2 = +-1)."""
        J1, J2, r = self._inertia(self.payload)
        least = math.inf
        for c2 in (1.0, -1.0):
            m11, m12, m22 = J1 + J2 + self.J_M1 + 2.0 * r * c2, J2 + r * c2, J2 + self.J_M2
            mean, half = 0.5 * (m11 + m22), math.hypot(0.5 * (m11 - m22), m12)
            least = min(least, mean - half)
        return least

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
        """Effective inertias of the decoupled joint models (3.36-3.37).

        Returns
        -------
        (float, float)
            J_M1 + J1 + J2 + 2r and J_M2 + J2 at this arm's payload [kg m^2].
        """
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
        """The same arm with masses, damping and torque constants scaled by the given factors.

        Parameters
        ----------
        mass_scale, damping_scale, torque_scale : float
            Factors (1 = unchanged) multiplying this arm's own scales of the link masses, the damping constants
            and the torque constants.

        Returns
        -------
        ArmParams
            A copy of this arm with the scales multiplied.

        Raises
        ------
        ParameterError
            If a resulting scale is outside its range of :data:`ARM_RANGES`.
        """
        return dataclasses.replace(
            self,
            mass_scale=self.mass_scale * mass_scale,
            damping_scale=self.damping_scale * damping_scale,
            torque_scale=self.torque_scale * torque_scale,
        )

    def packed(self) -> np.ndarray:
        """The arm as the float64 vector the jitted code reads.

        Returns
        -------
        ndarray
            [J1, J2, r, J_M1, J_M2, B_M1, B_M2, K_M1, K_M2, fc1, fc2, 1/fc_speed] in SI units, shape
            (:data:`N_PACKED`,).
        """
        J1, J2, r = self._inertia(self.payload)
        out = np.empty(N_PACKED)
        out[P_J1], out[P_J2], out[P_R] = J1, J2, r
        out[P_JM1], out[P_JM2] = self.J_M1, self.J_M2
        out[P_B1], out[P_B2] = self.B_M1, self.B_M2
        out[P_K1], out[P_K2] = self.K_M1, self.K_M2
        out[P_FC1], out[P_FC2], out[P_INV_VS] = self.fc1, self.fc2, 1.0 / self.fc_speed
        return out


def check_no_coulomb(arm: ArmParams, where: str) -> None:
    """ParameterError unless ``arm`` is free of Coulomb friction: the one refusal of every stability certificate.

    The certificates (Lyapunov, set-point, workspace, task) are proved for the model with viscous damping only;
    a Coulomb term is a hypothesis they do not cover, so an arm that has one is refused by name, not certified
    silently as if it had none.

    Parameters
    ----------
    arm : ArmParams
        The arm a certificate was asked for.
    where : str
        The entry point, for the message (``"certify"``).

    Raises
    ------
    ParameterError
        Naming fc1 and fc2 [N m] if either is non-zero.
    """
    if arm.has_coulomb:
        raise ParameterError(
            f"arm has Coulomb friction fc1={arm.fc1:g}, fc2={arm.fc2:g} N m: the certificates do not cover it "
            f"({where} is proved for viscous damping only); give the arm with fc1 = fc2 = 0 to certify its "
            f"friction-free model, or check the friction by simulation"
        )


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

V_SAT = 8.0
"""D/A output saturation [V]."""

V_SAT_MAX = 1e3
"""Largest saturation voltage [V] a command accepts for a generated controller (an amplifier's output; 125 times
the thesis' 8 V): beyond it the fixed-point and float ticks' products leave their ranges."""

ENCODER_COUNTS = (614_400, 507_904)
"""Encoder resolution of joints 1 and 2 [counts/rev]."""

MAX_DELAY_TICKS = 20
"""Largest loop delay a :class:`LoopParams` holds [sampling periods] (``scara identify`` scans 0 to this)."""

MAX_ENCODER_OFFSET_DEG = 10.0
"""Largest encoder zero offset a :class:`LoopParams` holds, either sign [deg]."""


@dataclass(frozen=True)
class LoopParams:
    """The measurement chain between a real arm and its log: what a log shows besides the arm (3.28).

    The default (all zero) is the model of every simulation: the kernel, the envs and the certificates have no
    delay and read the true angles; ``scara identify`` estimates these terms and records them in the arm file.

    Attributes
    ----------
    delay_ticks : int
        Loop delay [sampling periods]: the voltage logged at row k reaches the arm ``delay_ticks`` periods later
        (0 to :data:`MAX_DELAY_TICKS`).
    q1_offset_deg, q2_offset_deg : float
        Encoder zero offsets [deg]: a joint's logged angle is its true angle plus the offset (q2 = 0 is the
        straight arm; |offset| <= :data:`MAX_ENCODER_OFFSET_DEG`).

    Raises
    ------
    ParameterError
        Naming the field and its range if ``delay_ticks`` is not an integer in [0, :data:`MAX_DELAY_TICKS`] or an
        offset is not a number within :data:`MAX_ENCODER_OFFSET_DEG`.
    """

    delay_ticks: int = 0
    q1_offset_deg: float = 0.0
    q2_offset_deg: float = 0.0

    def __post_init__(self) -> None:
        d = self.delay_ticks
        if isinstance(d, bool) or not isinstance(d, int | np.integer) or not 0 <= d <= MAX_DELAY_TICKS:
            raise ParameterError(f"delay_ticks must be an integer in [0, {MAX_DELAY_TICKS}] [ticks]; got {d!r}")
        object.__setattr__(self, "delay_ticks", int(d))
        for name in ("q1_offset_deg", "q2_offset_deg"):
            v = getattr(self, name)
            ok = not isinstance(v, bool) and isinstance(v, int | float) and abs(v) <= MAX_ENCODER_OFFSET_DEG
            if not ok:
                raise ParameterError(
                    f"{name} must be a number in [-{MAX_ENCODER_OFFSET_DEG:g}, {MAX_ENCODER_OFFSET_DEG:g}] [deg]; "
                    f"got {v!r}"
                )
            object.__setattr__(self, name, float(v))

    @property
    def offsets_deg(self) -> np.ndarray:
        """(q1_offset_deg, q2_offset_deg) as an array [deg]."""
        return np.array([self.q1_offset_deg, self.q2_offset_deg])


NO_LOOP = LoopParams()
"""The default measurement chain: no delay, no encoder offsets (every simulation's)."""


__all__ = [
    "ANGLE_MAX_DEG",
    "ARM_RANGES",
    "ARM_UNITS",
    "COULOMB_FIELDS",
    "COULOMB_SPEED",
    "COULOMB_STIFFNESS_MAX",
    "DEG",
    "ENCODER_COUNTS",
    "FRICTION_MODELS",
    "MAX_DELAY_TICKS",
    "MAX_ENCODER_OFFSET_DEG",
    "NO_LOOP",
    "N_PACKED",
    "PAYLOAD_MAX_KG",
    "P_B1",
    "P_B2",
    "P_FC1",
    "P_FC2",
    "P_INV_VS",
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
    "V_SAT_MAX",
    "ArmParams",
    "LoopParams",
    "arm_range",
    "check_arm_field",
    "check_no_coulomb",
    "one_payload",
]
