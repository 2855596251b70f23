"""The closed loop's tasks: :class:`Scenario` (one task: joints, plant, arm and payload, reference, horizon and
imperfections), :class:`Disturbance` (a load-torque pulse), and :func:`compile_scenarios`, which stacks them into
the arrays of one :class:`CompiledScenarios` named tuple that the jitted kernel (:mod:`scara_gym.kernel`) reads.

The kernel imports every name here (``from scara_gym.kernel import Scenario`` keeps working); the API
reference documents them on this page.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from scara_gym.dynamics import plant_code
from scara_gym.errors import ParameterError, check_nonnegative, check_positive
from scara_gym.params import DEG, ENCODER_COUNTS, SAMPLE_TIME, THESIS_ARM, V_SAT, ArmParams, one_payload
from scara_gym.trajectory import THESIS_MOVE, Move, Waypoints

JOINT_SETS = {"1": (True, False), "2": (False, True), "both": (True, True)}
"""Accepted values of ``joints``: which joints are under control."""


@dataclass(frozen=True)
class Disturbance:
    """A load-torque pulse of ``torque`` [N m] on ``joint`` (1 or 2) over [t_start, t_end) [s].

    Parameters
    ----------
    joint : int
        The joint the load acts on, 1 or 2.
    t_start, t_end : float
        The pulse's interval [s], 0 <= t_start < t_end.
    torque : float
        The load torque [N m], opposing the motor; finite.

    Raises
    ------
    ParameterError
        If a value is outside its range.
    """

    joint: int
    t_start: float
    t_end: float
    torque: float

    def __post_init__(self) -> None:
        if self.joint not in (1, 2):
            raise ParameterError(f"disturbance joint must be 1 or 2, got {self.joint!r}")
        check_nonnegative("disturbance t_start", self.t_start)
        if not self.t_end > self.t_start:
            raise ParameterError("disturbance t_end must be > t_start")
        if not math.isfinite(self.torque):
            raise ParameterError("disturbance torque must be finite")


@dataclass(frozen=True)
class Scenario:
    """One closed-loop task: which joints, plant, arm (with payload), reference, horizon and imperfections.

    Parameters
    ----------
    joints : str
        The joints under control: ``"1"``, ``"2"`` or ``"both"`` (an uncontrolled joint gets 0 V).
    payload : float
        The payload [kg], given once: either here or on the arm (``arm=THESIS_ARM.with_payload(m)``); 0 (the
        default) takes the arm's (:func:`scara_gym.params.one_payload`). After construction it is the payload
        simulated.
    plant : str
        The plant simulated: ``"nonlinear"``, ``"linear"`` or ``"decoupled"``.
    horizon : float
        The episode's length [s], at least one control period.
    reference : Move, Waypoints or a pair of them
        One trajectory for both joints or a pair (joint 1, joint 2) [deg].
    arm : ArmParams
        The arm's parameters.
    T : float
        The control period [s].
    substeps : int
        RK4 steps per control period, >= 1.
    v_sat : float
        The amplifier's saturation [V].
    noise_std_deg : float
        Standard deviation of additive measurement noise [deg], drawn from ``seed``.
    quantise : bool
        Apply the encoders' resolution to the measurement.
    disturbances : tuple of Disturbance
        Load-torque pulses.
    q0_deg : (float, float)
        The initial angles [deg]; the controller memory starts at e(-1) = y(-1) = 0 as in the thesis.
    seed : int
        The noise's seed.
    name : str
        A label (not part of the task's identity).

    Raises
    ------
    ParameterError
        If a value is outside its range, or the payload is given twice with two different values.
    """

    joints: str = "both"
    payload: float = 0.0
    plant: str = "nonlinear"
    horizon: float = 2.0
    reference: Move | Waypoints | tuple[Move | Waypoints, Move | Waypoints] = THESIS_MOVE
    arm: ArmParams = THESIS_ARM
    T: float = SAMPLE_TIME
    substeps: int = 1
    v_sat: float = V_SAT
    noise_std_deg: float = 0.0
    quantise: bool = False
    disturbances: tuple[Disturbance, ...] = ()
    q0_deg: tuple[float, float] = (0.0, 0.0)
    seed: int = 0
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if self.joints not in JOINT_SETS:
            j = self.joints
            got = repr(j) if isinstance(j, str) else f"{j!r} of type {type(j).__name__} (give the string {str(j)!r})"
            raise ParameterError(f"joints must be one of the strings {', '.join(map(repr, JOINT_SETS))}; got {got}")
        plant_code(self.plant)
        object.__setattr__(self, "payload", one_payload(self.payload, self.arm))
        check_positive("horizon", self.horizon)
        check_positive("T", self.T)
        if not (isinstance(self.substeps, int | np.integer) and self.substeps >= 1):
            raise ParameterError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        check_positive("v_sat", self.v_sat)
        check_nonnegative("noise_std_deg", self.noise_std_deg)
        if self.n_ticks < 1:
            raise ParameterError("horizon must cover at least one control period T")

    @property
    def n_ticks(self) -> int:
        """Number of control ticks N = round(horizon / T)."""
        return round(self.horizon / self.T)

    @property
    def controlled(self) -> tuple[bool, bool]:
        """Which joints are under control."""
        return JOINT_SETS[self.joints]

    def references(self) -> tuple[Move | Waypoints, Move | Waypoints]:
        """The reference of each joint.

        Returns
        -------
        (Move or Waypoints, Move or Waypoints)
            Joint 1's and joint 2's (one reference given for both is returned twice).
        """
        ref = self.reference
        return ref if isinstance(ref, tuple) else (ref, ref)

    def arm_params(self) -> ArmParams:
        """The arm with this scenario's payload (the one given, on the arm or as ``payload``).

        Returns
        -------
        ArmParams
            ``arm`` carrying ``payload`` [kg].
        """
        return self.arm.with_payload(self.payload)

    def label(self) -> str:
        """A short human-readable name.

        Returns
        -------
        str
            ``name`` if given, else the joints, payload [kg] and plant.
        """
        if self.name:
            return self.name
        j = {"1": "joint 1", "2": "joint 2", "both": "both joints"}[self.joints]
        return f"{j}, {self.payload:g} kg, {self.plant}"


class CompiledScenarios(NamedTuple):
    """Scenarios stacked into the arrays the jitted core reads (padded to the longest horizon).

    A named tuple, so that numba takes it as one argument: the task arrays of S scenarios (or of the B slots
    of a :class:`~scara_gym.kernel.batch.EpisodeBatch`) travel into the jitted code together, indexed by scenario.

    Parameters
    ----------
    ref : ndarray
        References [deg], shape (S, N, 2), each held at its last value past its horizon.
    arm : ndarray
        Packed arms (:meth:`~scara_gym.params.ArmParams.packed`), shape (S, N_PACKED).
    plant : ndarray
        Plant codes (:func:`~scara_gym.dynamics.plant_code`), shape (S,), int.
    mask : ndarray
        Controlled joints, shape (S, 2), bool.
    n_ticks : ndarray
        Horizons [ticks], shape (S,), int.
    noise : ndarray
        Measurement noise [deg], shape (S, N, 2), or (S, 0, 2) when no scenario has any.
    dist : ndarray
        Load torques [N m], shape (S, N, 2), or (S, 0, 2) when no scenario has any.
    counts : ndarray
        Encoder resolution [counts/rev], shape (S, 2); 0 = no quantisation.
    q0 : ndarray
        Start angles [rad], shape (S, 2).
    T : ndarray
        Sampling periods [s], shape (S,).
    substeps : ndarray
        RK4 steps per period, shape (S,), int.
    v_sat : ndarray
        Output saturations [V], shape (S,).
    """

    ref: np.ndarray  # (S, N, 2) deg
    arm: np.ndarray  # (S, N_PACKED)
    plant: np.ndarray  # (S,) int
    mask: np.ndarray  # (S, 2) bool
    n_ticks: np.ndarray  # (S,) int
    noise: np.ndarray  # (S, N, 2) deg, or (S, 0, 2)
    dist: np.ndarray  # (S, N, 2) N m, or (S, 0, 2)
    counts: np.ndarray  # (S, 2) encoder counts/rev, 0 = no quantisation
    q0: np.ndarray  # (S, 2) rad
    T: np.ndarray  # (S,)
    substeps: np.ndarray  # (S,) int
    v_sat: np.ndarray  # (S,)

    @property
    def size(self) -> int:
        """Number of scenarios S."""
        return int(self.plant.shape[0])


def compile_scenarios(scenarios: Sequence[Scenario]) -> CompiledScenarios:
    """Stack scenarios into the arrays of the jitted core; noise is drawn here from each scenario's seed.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The S tasks, at least one.

    Returns
    -------
    CompiledScenarios
        Their arrays, padded to the longest horizon.

    Raises
    ------
    ParameterError
        If ``scenarios`` is empty.
    """
    if len(scenarios) == 0:
        raise ParameterError("scenarios must not be empty")
    S = len(scenarios)
    N = max(s.n_ticks for s in scenarios)
    ref = np.zeros((S, N, 2))
    any_noise = any(s.noise_std_deg > 0 for s in scenarios)
    any_dist = any(s.disturbances for s in scenarios)
    noise = np.zeros((S, N if any_noise else 0, 2))
    dist = np.zeros((S, N if any_dist else 0, 2))
    for i, s in enumerate(scenarios):
        n = s.n_ticks
        for j, r in enumerate(s.references()):
            ref[i, :n, j] = r.sample(n, s.T)
            ref[i, n:, j] = ref[i, n - 1, j] if n else 0.0
        if s.noise_std_deg > 0:
            noise[i, :n] = np.random.default_rng(s.seed).normal(0.0, s.noise_std_deg, size=(n, 2))
        for d in s.disturbances:
            t = np.arange(n) * s.T
            dist[i, :n, d.joint - 1] += np.where((t >= d.t_start) & (t < d.t_end), d.torque, 0.0)
    return CompiledScenarios(
        ref=ref,
        arm=np.stack([s.arm_params().packed() for s in scenarios]),
        plant=np.array([plant_code(s.plant) for s in scenarios], dtype=np.int64),
        mask=np.array([s.controlled for s in scenarios], dtype=np.bool_),
        n_ticks=np.array([s.n_ticks for s in scenarios], dtype=np.int64),
        noise=noise,
        dist=dist,
        counts=np.array([ENCODER_COUNTS if s.quantise else (0, 0) for s in scenarios], dtype=np.float64),
        q0=np.array([s.q0_deg for s in scenarios], dtype=np.float64) * DEG,
        T=np.array([s.T for s in scenarios]),
        substeps=np.array([s.substeps for s in scenarios], dtype=np.int64),
        v_sat=np.array([s.v_sat for s in scenarios]),
    )


__all__ = ["JOINT_SETS", "CompiledScenarios", "Disturbance", "Scenario", "compile_scenarios"]
