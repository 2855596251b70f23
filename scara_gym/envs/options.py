"""Constructor options of the envs: one frozen, validated dataclass per env, shared by its single and vector forms.

Every option can be passed to ``gym.make(id, **options)`` and ``gym.make_vec(id, num_envs, **options)``;
an unknown name or a value out of range raises :class:`~scara_gym.errors.ParameterError` at make(),
naming the option and the accepted range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, TypeVar

from scara_gym.armfile import resolve_arm
from scara_gym.controllers import JointLaw
from scara_gym.errors import ParameterError, check_keys, check_nonnegative
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, ArmParams, one_payload
from scara_gym.presets import resolve_preset

from .constraints import StabilityConstraint
from .spaces import ActionLayout
from .tasks import Range, TaskDistribution


@dataclass(frozen=True)
class CommonOptions:
    """Options of both envs.

    The task options are drawn at each reset (see :mod:`scara_gym.envs.tasks`); a range ``(lo, hi)`` is drawn
    uniformly, a number is fixed. The episode cost is J = sum over joints of IAE + ``tv_weight`` * TV.

    Attributes
    ----------
    joints : {"1", "2", "both"}
        The controlled joints.
    plant : str or tuple of str
        ``"nonlinear"``, ``"linear"``, ``"decoupled"``, or a tuple to draw from.
    horizon : float
        Episode length [s].
    payload : float or (float, float)
        Payload [kg].
    goal_deg : float or (float, float)
        Goal of the move [deg].
    move_duration : float or (float, float)
        Duration of the move [s].
    profile : {"cubic", "quintic"}
        The move's profile (see :class:`~scara_gym.trajectory.Move`).
    mass_perturbation, damping_perturbation, torque_perturbation : float
        Relative half-widths of the drawn scales of the link masses, damping and torque constants (0 = nominal).
    noise_std_deg : float or (float, float)
        Measurement noise standard deviation [deg].
    quantise : bool
        Quantise the measured angles to the encoder resolution.
    substeps : int
        RK4 steps per 1 ms tick.
    preset : str
        Nominal fuzzy constants of the action: ``"thesis"`` or a preset JSON path.
    ratio : float
        An action of +-1 scales a constant by ratio^+-1.
    tune_gains : bool
        K1..K4 in the action too.
    stability : {"thesis", "sound", "none"}
        The stability test of the constants run (:func:`scara_gym.stability.constraint_values`, the uncontrolled
        joint at its nominal law).
    stability_handling : {"penalty", "projection", "termination"}
        What a violation of the stability test does.
    stability_penalty : float
        Reward per unit of constraint violation.
    tv_weight : float
        Weight of the total variation of the voltage in the cost [deg s / V], >= 0.
    failure_penalty : float
        The cost of divergence or of an action ended by termination handling, >= 0.
    arm : ArmParams, str, dict or None
        The arm, or the path of an arm JSON file (e.g. from ``scara identify``); default the thesis arm. An arm
        that carries a payload sets the tasks' payload, and then ``payload`` must stay 0.

    Raises
    ------
    ParameterError
        Naming the option and its accepted range or choices when a value is out of range.
    """

    joints: str = "both"
    plant: str | tuple[str, ...] = "nonlinear"
    horizon: float = 2.0
    payload: Range = 0.0
    goal_deg: Range = 90.0
    move_duration: Range = 1.0
    profile: str = "cubic"
    mass_perturbation: float = 0.0
    damping_perturbation: float = 0.0
    torque_perturbation: float = 0.0
    noise_std_deg: Range = 0.0
    quantise: bool = False
    substeps: int = 1
    preset: str = "thesis"
    ratio: float = 10.0
    tune_gains: bool = False
    stability: str = "none"
    stability_handling: str = "penalty"
    stability_penalty: float = 10.0
    tv_weight: float = 0.1
    failure_penalty: float = 10.0
    arm: ArmParams | str | dict[str, Any] | None = None

    def __post_init__(self) -> None:
        check_nonnegative("tv_weight", self.tv_weight)
        check_nonnegative("failure_penalty", self.failure_penalty)
        arm = resolve_arm(self.arm)
        object.__setattr__(self, "_arm", arm)
        object.__setattr__(
            self,
            "_tasks",
            TaskDistribution(
                arm=arm,
                joints=self.joints,
                plant=self.plant,
                horizon=self.horizon,
                payload=self.payload,
                goal_deg=self.goal_deg,
                move_duration=self.move_duration,
                profile=self.profile,
                mass_perturbation=self.mass_perturbation,
                damping_perturbation=self.damping_perturbation,
                torque_perturbation=self.torque_perturbation,
                noise_std_deg=self.noise_std_deg,
                quantise=self.quantise,
                substeps=self.substeps,
                payload_observable=self._payload_observable(),
            ),
        )
        one_payload(self.payload, arm)  # after the task distribution has checked the payload's range
        if not isinstance(self.preset, str):
            raise ParameterError(f"preset must be a preset name or a preset JSON path; got {self.preset!r}")
        object.__setattr__(
            self,
            "_layout",
            ActionLayout(joints=self.joints, preset=self.preset, ratio=self.ratio, tune_gains=self.tune_gains),
        )

    def _payload_observable(self) -> bool:
        return True

    @property
    def tasks(self) -> TaskDistribution:
        """The task distribution."""
        return self._tasks  # type: ignore[attr-defined,no-any-return]

    @property
    def layout(self) -> ActionLayout:
        """The action layout."""
        return self._layout  # type: ignore[attr-defined,no-any-return]

    def constraint(self) -> StabilityConstraint:
        """A fresh stability constraint handler.

        Returns
        -------
        StabilityConstraint
            The handler of ``stability``, ``stability_handling`` and ``stability_penalty`` at the action's nominal
            laws.

        Raises
        ------
        ParameterError
            If the mode is unavailable or the nominal constants fail it.
        """
        return StabilityConstraint(
            self.stability,
            self.stability_handling,
            self.stability_penalty,
            self.layout.nominal_laws,
            arm=None if self._arm == THESIS_ARM else self._arm,
        )  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ScheduledOptions(CommonOptions):
    """Options of ScaraFuzzyIPD-v0: :class:`CommonOptions` plus ``decision_interval``.

    Attributes
    ----------
    decision_interval : float
        Time between actions [s]: a whole number of 1 ms control ticks, and the horizon a whole number of
        decision intervals (max_episode_steps = horizon / decision_interval).

    Raises
    ------
    ParameterError
        If the decision interval is not a whole number of ticks or does not divide the horizon.
    """

    decision_interval: float = 0.02

    def __post_init__(self) -> None:
        super().__post_init__()
        d = self.decision_interval
        if isinstance(d, bool) or not isinstance(d, int | float) or not math.isfinite(d) or d <= 0:
            raise ParameterError(f"decision_interval must be a positive number of seconds; got {d!r}")
        k = round(d / SAMPLE_TIME)
        if k < 1 or abs(k * SAMPLE_TIME - d) > 1e-9:
            raise ParameterError(
                f"decision_interval must be a whole number of {SAMPLE_TIME * 1e3:g} ms control "
                f"ticks (e.g. 0.02); got {d!r}"
            )
        n = self.tasks.n_ticks
        if k > n or n % k:
            raise ParameterError(
                f"horizon ({self.horizon:g} s = {n} ticks) must be a whole number of decision "
                f"intervals ({k} ticks); got decision_interval={d!r}"
            )

    @property
    def interval_ticks(self) -> int:
        """Control ticks per decision interval."""
        return round(self.decision_interval / SAMPLE_TIME)

    @property
    def n_steps(self) -> int:
        """Decision intervals per episode (the registered max_episode_steps for the defaults)."""
        return self.tasks.n_ticks // self.interval_ticks


def resolve_baseline(baseline: object) -> tuple[JointLaw, JointLaw]:
    """The laws of a ``baseline`` option.

    Parameters
    ----------
    baseline : str
        A preset name, ``"cdm-ipd"``, or a preset JSON path.

    Returns
    -------
    (JointLaw, JointLaw)
        The baseline laws of joints 1 and 2.

    Raises
    ------
    ParameterError
        Prefixed ``baseline:`` if it is not a string or names no preset.
    """
    if not isinstance(baseline, str):
        raise ParameterError(f"baseline must be a preset name or a preset JSON path; got {baseline!r}")
    try:
        return resolve_preset(baseline)
    except ParameterError as exc:
        raise ParameterError(f"baseline: {exc}") from None


ACTION_MODES = ("delta", "absolute")
"""The gain scheduler's action modes: a rate-limited change of the constants in log space, or the constants."""
MAX_STEP_MAX = 2.0
"""Largest ``max_step`` of the gain scheduler (action units per decision: the whole box [-1, 1] in one step)."""


@dataclass(frozen=True)
class ScheduleV0Options(ScheduledOptions):
    """Options of ScaraFuzzyIPDSchedule-v0: :class:`ScheduledOptions` plus ``action_mode``, ``max_step``, ``baseline``.

    ``action_mode`` 'delta' (default): the action is a rate command, the constants' log-space position p (in
    action units, c = c_nominal * ratio**p) moves by ``max_step`` * clip(a, -1, 1) per decision and is clipped
    to [-1, 1], starting at 0 (the nominal preset); 'absolute': p = a as in v0. ``baseline``: the controller
    whose cost over the same interval the reward is measured against (default the thesis preset, where the
    scheduler starts; 'cdm-ipd' or a preset JSON path also work). ``failure_penalty`` is in units of the
    baseline's episode cost here (default 1: a divergence scores like doubling the baseline's cost), and the
    decision interval defaults to 50 ms (40 decisions over the 2 s horizon). ``bumpless`` (default False): at
    each change of constants the integral state u_I is shifted by the change of the positional output u_PD
    (the new constants' u_PD minus the old ones' at the last tick's y and Dy), so the control signal does not
    jump (:func:`scara_gym.envs.engine.bumpless_shift`).

    Attributes
    ----------
    decision_interval : float
        Time between actions [s] (default 0.05).
    failure_penalty : float
        The cost of a divergence, in units of the baseline's episode cost (default 1).
    action_mode : {"delta", "absolute"}
        :data:`ACTION_MODES`.
    max_step : float
        The largest change of p per decision in ``"delta"`` mode [action units], in (0, :data:`MAX_STEP_MAX`].
    baseline : str
        The reward's reference controller: a preset name, ``"cdm-ipd"`` or a preset JSON path.
    bumpless : bool
        Shift u_I at each change of constants so the control signal does not jump.

    Raises
    ------
    ParameterError
        Naming the option if ``action_mode``, ``max_step``, ``bumpless`` or ``baseline`` is not accepted.
    """

    decision_interval: float = 0.05
    failure_penalty: float = 1.0
    action_mode: str = "delta"
    max_step: float = 0.1
    baseline: str = "thesis"
    bumpless: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.action_mode not in ACTION_MODES:
            raise ParameterError(f"action_mode must be one of {', '.join(ACTION_MODES)}; got {self.action_mode!r}")
        m = self.max_step
        if isinstance(m, bool) or not isinstance(m, int | float) or not (math.isfinite(m) and 0.0 < m <= MAX_STEP_MAX):
            raise ParameterError(
                f"max_step must be a number in (0, {MAX_STEP_MAX:g}] (action units per decision); got {m!r}"
            )
        if not isinstance(self.bumpless, bool):
            raise ParameterError(f"bumpless must be True or False; got {self.bumpless!r}")
        object.__setattr__(self, "_baseline_laws", resolve_baseline(self.baseline))

    @property
    def baseline_laws(self) -> tuple[JointLaw, JointLaw]:
        """The baseline controller of the reward, as (joint 1, joint 2) laws."""
        return self._baseline_laws  # type: ignore[attr-defined,no-any-return]


@dataclass(frozen=True)
class ScheduleV1Options(ScheduleV0Options):
    """Options of ScaraFuzzyIPDSchedule-v1: :class:`ScheduleV0Options` with ``bumpless`` True by default.

    The positional u_PD path then no longer jumps the control signal at each change of constants, so a change
    during the move costs about what the same change made once and held costs.

    Attributes
    ----------
    bumpless : bool
        As in :class:`ScheduleV0Options`, default True.
    """

    bumpless: bool = True


@dataclass(frozen=True)
class OneShotOptions(CommonOptions):
    """Options of ScaraFuzzyIPDTune-v0: :class:`CommonOptions` plus ``payload_observable`` and ``baseline``.

    ``baseline`` is the reference controller of the reward log(J_baseline / J): 'cdm-ipd' (the thesis' CDM
    I-PD) or any preset name or JSON path. ``stability`` defaults to 'thesis' here (the thesis' published
    condition, a cheap closed form), while ScaraFuzzyIPD-v0 defaults to 'none': a test of frozen constants
    says nothing about constants switched every 20 ms, and it would cost much of the step rate.

    Attributes
    ----------
    stability : {"thesis", "sound", "none"}
        As in :class:`CommonOptions`, default ``"thesis"``.
    payload_observable : bool
        The payload is part of the observation.
    baseline : str
        The reward's reference controller: ``"cdm-ipd"``, a preset name or a preset JSON path.

    Raises
    ------
    ParameterError
        If ``baseline`` names no preset.
    """

    stability: str = "thesis"
    payload_observable: bool = True
    baseline: str = "cdm-ipd"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "_baseline_laws", resolve_baseline(self.baseline))

    def _payload_observable(self) -> bool:
        return self.payload_observable

    @property
    def baseline_laws(self) -> tuple[JointLaw, JointLaw]:
        """The baseline controller."""
        return self._baseline_laws  # type: ignore[attr-defined,no-any-return]


O = TypeVar("O", bound=CommonOptions)


def parse_options(cls: type[O], options: dict[str, Any]) -> O:
    """``cls(**options)``, turning an unknown option name into a ParameterError that lists the accepted ones.

    Parameters
    ----------
    cls : type
        An options dataclass (:class:`CommonOptions` or a subclass).
    options : dict
        The keyword arguments of ``gym.make``.

    Returns
    -------
    CommonOptions
        The validated options.

    Raises
    ------
    ParameterError
        Naming an unknown option and the accepted ones, or an option out of its range.
    """
    return cls(**check_keys("env", options, [f.name for f in dataclasses.fields(cls)], kind="option"))


ScheduledV1Options = ScheduleV0Options
"""Former name of :class:`ScheduleV0Options`."""
ScheduledV2Options = ScheduleV1Options
"""Former name of :class:`ScheduleV1Options`."""


__all__ = [
    "ACTION_MODES",
    "MAX_STEP_MAX",
    "CommonOptions",
    "OneShotOptions",
    "ScheduleV0Options",
    "ScheduleV1Options",
    "ScheduledOptions",
    "parse_options",
    "resolve_baseline",
]
