"""Task randomisation of the envs: one :class:`~scara_gym.kernel.Scenario` drawn per reset from the env's RNG.

A range option is a number (held constant) or a pair (lo, hi) drawn uniformly. Per reset: the payload
[kg], the goal angle of each joint [deg] (independently, each move starting at 0 deg), the move duration
[s], multiplicative perturbations of the link masses, damping and torque constants (each factor uniform in
[1 - p, 1 + p], through :meth:`ArmParams.perturbed`), the measurement-noise level [deg] and the seed of its
realisation, and the plant when several are allowed. Every draw comes from the generator passed to
:meth:`TaskDistribution.sample` (the env's ``np_random``), a fixed number of draws per reset, so a seeded
reset always yields the same task. The defaults live in the envs' options (:mod:`scara_gym.envs.options`),
where they give the thesis scenario (0 -> 90 deg in 1 s, 2 s horizon, no load, nonlinear plant).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scara_gym.dynamics import PLANTS
from scara_gym.errors import ParameterError
from scara_gym.kernel import JOINT_SETS, Scenario
from scara_gym.params import ANGLE_MAX_DEG, PAYLOAD_MAX_KG, SAMPLE_TIME, THESIS_ARM, ArmParams
from scara_gym.trajectory import Move

Range = float | tuple[float, float]

GOAL_MAX_DEG = ANGLE_MAX_DEG
HORIZON_MAX_S = 60.0
PERTURBATION_MAX = 0.9
NOISE_MAX_DEG = 5.0
SUBSTEPS_MAX = 100
ANGLE_SCALE_DEG = 90.0
"""Angles in observations are divided by this (the thesis move)."""

_N_UNIFORM = 9  # uniforms drawn per reset (payload, goal1, goal2, duration, 3 scales, noise, plant)


def check_range(name: str, value: object, lo: float, hi: float, *, lo_open: bool = False) -> tuple[float, float]:
    """A range option as a pair.

    Parameters
    ----------
    name : str
        The option, as the message names it.
    value : object
        A number (held constant) or a pair (lo, hi).
    lo, hi : float
        The accepted bounds (in the option's units).
    lo_open : bool
        Exclude ``lo`` itself.

    Returns
    -------
    (float, float)
        (a, b) with lo <= a <= b <= hi (lo < a with ``lo_open``); (v, v) for a number v.

    Raises
    ------
    ParameterError
        Naming ``name`` and the accepted range if ``value`` is not a finite number or pair within it.
    """
    rng = "(" if lo_open else "["
    accepted = f"a number or a pair (lo, hi) within {rng}{lo:g}, {hi:g}]"
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be {accepted}; got {value!r}")
    if isinstance(value, int | float | np.integer | np.floating):
        pair = (float(value), float(value))
    elif (
        isinstance(value, tuple | list)
        and len(value) == 2
        and all(isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool) for v in value)
    ):
        pair = (float(value[0]), float(value[1]))
    else:
        raise ParameterError(f"{name} must be {accepted}; got {value!r}")
    a, b = pair
    ok_lo = (a > lo) if lo_open else (a >= lo)
    if not (math.isfinite(a) and math.isfinite(b) and ok_lo and a <= b <= hi):
        raise ParameterError(f"{name} must be {accepted} with lo <= hi; got {value!r}")
    return pair


def _lerp(pair: tuple[float, float], u: float) -> float:
    a, b = pair
    return a if a == b else a + (b - a) * u


def _check_plants(joints: object, plant: object) -> tuple[str, ...]:
    """Check ``joints`` (a JOINT_SETS key) and return ``plant`` (a name or a non-empty sequence of names) as a tuple."""
    if joints not in JOINT_SETS:
        j = joints
        got = repr(j) if isinstance(j, str) else f"{j!r} of type {type(j).__name__} (give the string {str(j)!r})"
        raise ParameterError(f"joints must be one of the strings '1', '2', 'both'; got {got}")
    plants = (plant,) if isinstance(plant, str) else plant
    plants = tuple(plants) if isinstance(plants, tuple | list) else plants
    if not (isinstance(plants, tuple) and plants and all(isinstance(p, str) and p in PLANTS for p in plants)):
        raise ParameterError(f"plant must be one of {', '.join(PLANTS)} or a non-empty tuple of them; got {plant!r}")
    return plants


@dataclass(frozen=True, kw_only=True)
class TaskDistribution:
    """The distribution of tasks an env draws from at each reset (see the module docstring).

    The fields are the task options of :class:`~scara_gym.envs.options.CommonOptions`, which documents their
    units; a :data:`Range` is a number or a pair (lo, hi) drawn uniformly.

    Attributes
    ----------
    joints : {"1", "2", "both"}
        The controlled joints.
    plant : str or tuple of str
        One plant name or a tuple of names to draw from.
    horizon : float
        Episode length [s], in (0, :data:`HORIZON_MAX_S`].
    payload : Range
        Payload [kg], within [0, PAYLOAD_MAX_KG].
    goal_deg : Range
        Goal of each joint's move [deg], within +-:data:`GOAL_MAX_DEG`.
    move_duration : Range
        Duration of the move [s], at most ``horizon``.
    profile : {"cubic", "quintic"}
        The move's profile.
    mass_perturbation, damping_perturbation, torque_perturbation : float
        Relative half-widths of the drawn scales, in [0, :data:`PERTURBATION_MAX`].
    noise_std_deg : Range
        Measurement noise standard deviation [deg], within [0, :data:`NOISE_MAX_DEG`].
    quantise : bool
        Quantise the measured angles to the encoder resolution.
    substeps : int
        RK4 steps per tick, 1 to :data:`SUBSTEPS_MAX`.
    payload_observable : bool
        The one-shot env shows the payload in its observation.
    arm : ArmParams
        The nominal arm.

    Raises
    ------
    ParameterError
        Naming the field and its accepted range or choices.
    """

    joints: str
    plant: str | tuple[str, ...]
    horizon: float
    payload: Range
    goal_deg: Range
    move_duration: Range
    profile: str
    mass_perturbation: float
    damping_perturbation: float
    torque_perturbation: float
    noise_std_deg: Range
    quantise: bool
    substeps: int
    payload_observable: bool
    arm: ArmParams = THESIS_ARM

    def __post_init__(self) -> None:
        plants = _check_plants(self.joints, self.plant)
        object.__setattr__(self, "_plants", plants)
        h = check_range("horizon", self.horizon, 0.0, HORIZON_MAX_S, lo_open=True)
        if h[0] != h[1]:
            raise ParameterError(f"horizon must be a single number in (0, {HORIZON_MAX_S:g}] s; got {self.horizon!r}")
        object.__setattr__(self, "_payload", check_range("payload", self.payload, 0.0, PAYLOAD_MAX_KG))
        object.__setattr__(self, "_goal", check_range("goal_deg", self.goal_deg, -GOAL_MAX_DEG, GOAL_MAX_DEG))
        if h[0] < SAMPLE_TIME:
            raise ParameterError(
                f"horizon must be at least one control tick ({SAMPLE_TIME:g} s) and at most "
                f"{HORIZON_MAX_S:g} s; got {self.horizon!r}"
            )
        d = check_range("move_duration", self.move_duration, 0.0, HORIZON_MAX_S, lo_open=True)
        if d[1] > h[0]:
            raise ParameterError(
                f"move_duration ({self.move_duration!r} s; default 1 s) must not exceed horizon "
                f"({h[0]:g} s): give a shorter move_duration or a longer horizon"
            )
        object.__setattr__(self, "_duration", d)
        for name in ("mass_perturbation", "damping_perturbation", "torque_perturbation"):
            p = check_range(name, getattr(self, name), 0.0, PERTURBATION_MAX)
            if p[0] != p[1]:
                raise ParameterError(
                    f"{name} must be a single number in [0, {PERTURBATION_MAX:g}]; got {getattr(self, name)!r}"
                )
        object.__setattr__(self, "_noise", check_range("noise_std_deg", self.noise_std_deg, 0.0, NOISE_MAX_DEG))
        self._check_settings()
        fixed = (
            all(r[0] == r[1] for r in (self._payload, self._goal, self._duration, self._noise))  # type: ignore[attr-defined]
            and self._noise[1] == 0.0
            and len(plants) == 1  # type: ignore[attr-defined]
            and self.mass_perturbation == self.damping_perturbation == self.torque_perturbation == 0.0
        )
        object.__setattr__(self, "_fixed", self._build(np.zeros(_N_UNIFORM), 0) if fixed else None)

    def _check_settings(self) -> None:
        """The non-range fields: profile, the two flags, substeps and the arm."""
        if self.profile not in ("cubic", "quintic"):
            raise ParameterError(f"profile must be 'cubic' or 'quintic'; got {self.profile!r}")
        for name in ("quantise", "payload_observable"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be True or False; got {getattr(self, name)!r}")
        if not (
            isinstance(self.substeps, int)
            and not isinstance(self.substeps, bool)
            and 1 <= self.substeps <= SUBSTEPS_MAX
        ):
            raise ParameterError(f"substeps must be an integer in [1, {SUBSTEPS_MAX}]; got {self.substeps!r}")
        if not isinstance(self.arm, ArmParams):
            raise ParameterError(f"arm must be an ArmParams; got {type(self.arm).__name__}")

    @property
    def plants(self) -> tuple[str, ...]:
        """The plants drawn from."""
        return self._plants  # type: ignore[attr-defined,no-any-return]

    @property
    def n_ticks(self) -> int:
        """Control ticks per episode."""
        return round(self.horizon / SAMPLE_TIME)

    @property
    def has_noise(self) -> bool:
        """Whether any task can have measurement noise."""
        return self._noise[1] > 0.0  # type: ignore[attr-defined,no-any-return]

    def sample(self, rng: np.random.Generator) -> Scenario:
        """Draw one task (always the same number of draws from ``rng``).

        Parameters
        ----------
        rng : numpy.random.Generator
            The env's generator.

        Returns
        -------
        Scenario
            The task.
        """
        u = rng.random(_N_UNIFORM)
        noise_seed = int(rng.integers(0, 2**31 - 1))
        if self._fixed is not None:  # type: ignore[attr-defined]
            return self._fixed  # type: ignore[attr-defined,no-any-return]
        return self._build(u, noise_seed)

    def _build(self, u: np.ndarray, noise_seed: int) -> Scenario:
        payload = _lerp(self._payload, u[0])  # type: ignore[attr-defined]
        duration = _lerp(self._duration, u[3])  # type: ignore[attr-defined]
        goals = (_lerp(self._goal, u[1]), _lerp(self._goal, u[2]))  # type: ignore[attr-defined]
        scales = [
            1.0 + p * (2.0 * ui - 1.0) if p > 0.0 else 1.0
            for p, ui in zip(
                (self.mass_perturbation, self.damping_perturbation, self.torque_perturbation), u[4:7], strict=True
            )
        ]
        noise = _lerp(self._noise, u[7])  # type: ignore[attr-defined]
        plants = self.plants
        plant = plants[min(int(u[8] * len(plants)), len(plants) - 1)]
        arm = self.arm.perturbed(mass_scale=scales[0], damping_scale=scales[1], torque_scale=scales[2])
        ref = tuple(Move(0.0, g, duration, 0.0, self.profile) for g in goals)
        return Scenario(
            joints=self.joints,
            payload=payload,
            plant=plant,
            horizon=self.horizon,
            reference=ref,
            arm=arm,
            substeps=self.substeps,
            noise_std_deg=noise,
            quantise=self.quantise,
            seed=noise_seed if noise > 0.0 else 0,
        )  # the seed matters only with noise (cache key)

    def check_scenario(self, scenario: object) -> Scenario:
        """A user-given scenario (reset option ``scenario``) that fits this env: same joints and horizon.

        Parameters
        ----------
        scenario : object
            The reset option's value.

        Returns
        -------
        Scenario
            ``scenario``.

        Raises
        ------
        ParameterError
            If it is not a Scenario, or its joints or horizon differ from this distribution's.
        """
        if not isinstance(scenario, Scenario):
            raise ParameterError(
                f"reset option 'scenario' must be a scara_gym.kernel.Scenario; got {type(scenario).__name__}"
            )
        if scenario.joints != self.joints:
            raise ParameterError(
                f"reset option 'scenario' must control joints={self.joints!r} like the env; got {scenario.joints!r}"
            )
        if scenario.n_ticks != self.n_ticks or scenario.T != SAMPLE_TIME:
            raise ParameterError(
                f"reset option 'scenario' must have the env's horizon {self.horizon:g} s at "
                f"T = {SAMPLE_TIME:g} s; got horizon {scenario.horizon:g} s, T = {scenario.T:g} s"
            )
        return scenario


def task_context(scenario: Scenario) -> dict[str, float | str]:
    """What defines a task, for info and for the one-shot observation.

    Parameters
    ----------
    scenario : Scenario
        The task to describe.

    Returns
    -------
    dict
        Its goals [deg], move end [s], payload [kg] and the other quantities that define it, by name.
    """
    refs = scenario.references()
    arm = scenario.arm
    return {
        "goal1_deg": float(np.asarray(refs[0].position(scenario.horizon))),
        "goal2_deg": float(np.asarray(refs[1].position(scenario.horizon))),
        "move_end_s": float(min(max(refs[0].t_end, refs[1].t_end), scenario.horizon)),
        "payload_kg": float(scenario.payload),
        "plant": scenario.plant,
        "mass_scale": float(arm.mass_scale),
        "damping_scale": float(arm.damping_scale),
        "torque_scale": float(arm.torque_scale),
        "noise_std_deg": float(scenario.noise_std_deg),
    }


def context_bounds(n_controlled: int, payload: bool) -> tuple[list[float], list[float]]:
    """The bounds of the task-context entries of an observation (:func:`context_row`'s entries).

    Parameters
    ----------
    n_controlled : int
        The number of controlled joints (one goal entry each).
    payload : bool
        Whether the payload entry follows the move end's.

    Returns
    -------
    low, high : list of float
        Goals / ANGLE_SCALE_DEG in +-GOAL_MAX_DEG / ANGLE_SCALE_DEG, the move end / horizon in [0, 1], then the
        payload in [0, PAYLOAD_MAX_KG] [kg].
    """
    low = [-GOAL_MAX_DEG / ANGLE_SCALE_DEG] * n_controlled + [0.0]
    high = [GOAL_MAX_DEG / ANGLE_SCALE_DEG] * n_controlled + [1.0]
    if payload:
        low.append(0.0)
        high.append(PAYLOAD_MAX_KG)
    return low, high


def context_row(ctx: dict[str, float | str], controlled: Sequence[int], horizon: float, payload: bool) -> list[float]:
    """The task-context entries of an observation, unclipped (bounds: :func:`context_bounds`).

    Parameters
    ----------
    ctx : dict
        The task's :func:`task_context`.
    controlled : sequence of int
        The controlled joints (0, 1).
    horizon : float
        The episode's horizon [s].
    payload : bool
        Whether the payload [kg] follows the move end.

    Returns
    -------
    list of float
        Each controlled joint's goal / ANGLE_SCALE_DEG [deg / 90], the move end / ``horizon`` [-], then the payload
        [kg].
    """
    row = [float(ctx[f"goal{j + 1}_deg"]) / ANGLE_SCALE_DEG for j in controlled]
    row.append(float(ctx["move_end_s"]) / horizon)
    if payload:
        row.append(float(ctx["payload_kg"]))
    return row


__all__ = [
    "ANGLE_SCALE_DEG",
    "GOAL_MAX_DEG",
    "HORIZON_MAX_S",
    "NOISE_MAX_DEG",
    "PAYLOAD_MAX_KG",
    "PERTURBATION_MAX",
    "SUBSTEPS_MAX",
    "Range",
    "TaskDistribution",
    "check_range",
    "context_bounds",
    "context_row",
    "task_context",
]
