"""The scenarios of the empirical checks: random disturbed tasks, corner tasks, and the tasks of a task family.

Random tasks (:func:`random_scenarios`): a random payload, random initial angles, a cubic move from 0 to a random
goal per joint (goals near 0 matter: the fuzzy PD map is flattest at y = 0), and one load-torque pulse on a random
joint after the move; scenario 0 is the thesis task (0 -> 90 deg, no load, no offset, no pulse) and scenario 1 the
same with 0.8 kg. Corner tasks (:func:`corner_scenarios`) take the ranges' ends instead; :func:`family_scenarios`
draws the tasks of a :class:`~scara_gym.stability.setpoint.family.TaskFamily`. All are seeded.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from scara_gym.errors import ParameterError, check_nonnegative, check_positive, check_within
from scara_gym.kernel import (
    Disturbance,
    Scenario,
)
from scara_gym.params import ANGLE_MAX_DEG, PAYLOAD_MAX_KG, THESIS_ARM, THESIS_PAYLOAD_KG, V_SAT, ArmParams
from scara_gym.stability.setpoint.family import TaskFamily
from scara_gym.trajectory import THESIS_MOVE, Move

RANDOM_HORIZON_S = 6.0
"""Default horizon of the random tasks [s]."""
RANDOM_Q0_MAX_DEG = 20.0
"""Largest initial offset |q_j(0)| of a random task [deg] (the reference starts at 0)."""
RANDOM_PAYLOAD_MAX_KG = 1.0
"""Largest payload of a random task [kg]."""
RANDOM_GOAL_MAX_DEG = 90.0
"""Largest |goal| of a random task's move [deg]."""
RANDOM_TORQUE_FRACTION = 0.5
"""Largest load pulse of a random task, as a fraction of the joint's stall torque K_M v_sat."""
PULSE_START_MIN_S = 1.2
"""Earliest start of a random task's load pulse [s] (after the 1 s move)."""
PULSE_SETTLE_S = 1.5
"""Latest start of a load pulse before the horizon [s]: the time left to recover and settle."""
PULSE_LENGTH_S = (0.02, 0.2)
"""Shortest and longest load pulse of a random task [s]."""


@dataclasses.dataclass(frozen=True)
class ScenarioRanges:
    """The ranges of the random tasks' distribution, shared by :func:`random_scenarios` (draws inside them) and
    :func:`corner_scenarios` (takes their ends).

    Parameters
    ----------
    q0_max_deg : float
        Largest initial offset |q_j(0)| [deg], in [0, ANGLE_MAX_DEG] (the reference starts at 0).
    payload_max : float
        Largest payload [kg], in [0, PAYLOAD_MAX_KG] (the arm's payload range, as a task family's).
    goal_max_deg : float
        Largest |goal| of the move [deg], in [0, ANGLE_MAX_DEG].
    torque_fraction : float
        Largest load pulse, as a fraction of the joint's stall torque K_M v_sat [-], >= 0.

    Raises
    ------
    ParameterError
        If a field is outside its range (the message names it).
    """

    q0_max_deg: float = RANDOM_Q0_MAX_DEG
    payload_max: float = RANDOM_PAYLOAD_MAX_KG
    goal_max_deg: float = RANDOM_GOAL_MAX_DEG
    torque_fraction: float = RANDOM_TORQUE_FRACTION

    def __post_init__(self) -> None:
        check_within("q0_max_deg", self.q0_max_deg, 0.0, ANGLE_MAX_DEG)
        check_within("payload_max", self.payload_max, 0.0, PAYLOAD_MAX_KG)
        check_within("goal_max_deg", self.goal_max_deg, 0.0, ANGLE_MAX_DEG)
        check_nonnegative("torque_fraction", self.torque_fraction)


RANDOM_RANGES = ScenarioRanges()
"""The default ranges of the random and corner tasks."""


def random_scenarios(
    n: int = 8,
    seed: int = 0,
    *,
    horizon: float = RANDOM_HORIZON_S,
    ranges: ScenarioRanges = RANDOM_RANGES,
    include_thesis: bool = True,
    joints: str = "both",
    arm: ArmParams = THESIS_ARM,
) -> tuple[Scenario, ...]:
    """n scenarios (see the module docstring), drawn from ``seed``, on ``arm`` (its own payload replaced by each
    scenario's).

    Pulses: start uniform in [:data:`PULSE_START_MIN_S`, horizon - :data:`PULSE_SETTLE_S`], length within
    :data:`PULSE_LENGTH_S`, torque up to ``ranges.torque_fraction`` of the joint's stall torque K_M v_sat (22.1 N m,
    10.6 N m), either sign.

    Parameters
    ----------
    n : int
        Number of scenarios, >= 1.
    seed : int
        Seed of the draw.
    horizon : float
        Each scenario's horizon [s], >= 3.
    ranges : ScenarioRanges
        The ranges the offsets, payloads, goals and pulses are drawn in.
    include_thesis : bool
        Scenarios 0 and 1 are the thesis task without and with 0.8 kg.
    joints : {"1", "2", "both"}
        The controlled joints, as in :class:`~scara_gym.kernel.Scenario`.
    arm : ArmParams
        The arm.

    Returns
    -------
    tuple of Scenario
        The n scenarios.

    Raises
    ------
    ParameterError
        If ``n`` < 1 or ``horizon`` is not >= 3 s.
    """
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    check_positive("horizon", horizon)
    if horizon < 3.0:
        raise ParameterError(f"horizon must be >= 3 s (move, pulse, settling), got {horizon!r}")
    rng = np.random.default_rng(seed)
    stall = (arm.K_M1 * V_SAT, arm.K_M2 * V_SAT)
    arm = arm.with_payload(0.0)
    out: list[Scenario] = []
    if include_thesis:
        out.append(Scenario(joints=joints, horizon=horizon, arm=arm, name="thesis task, no load"))
        if n > 1:
            out.append(
                Scenario(joints=joints, horizon=horizon, payload=THESIS_PAYLOAD_KG, arm=arm, name="thesis task, 0.8 kg")
            )
    while len(out) < n:
        k = len(out)
        goals = rng.uniform(-ranges.goal_max_deg, ranges.goal_max_deg, 2)
        q0 = rng.uniform(-ranges.q0_max_deg, ranges.q0_max_deg, 2)
        joint = int(rng.integers(1, 3))
        t0 = float(rng.uniform(PULSE_START_MIN_S, horizon - PULSE_SETTLE_S))
        dur = float(rng.uniform(*PULSE_LENGTH_S))
        torque = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 1.0) * ranges.torque_fraction * stall[joint - 1])
        payload = float(rng.uniform(0.0, ranges.payload_max))
        out.append(
            Scenario(
                joints=joints,
                horizon=horizon,
                payload=payload,
                arm=arm,
                q0_deg=(float(q0[0]), float(q0[1])),
                reference=(
                    Move(0.0, float(goals[0]), THESIS_MOVE.duration),
                    Move(0.0, float(goals[1]), THESIS_MOVE.duration),
                ),
                disturbances=(Disturbance(joint, t0, t0 + dur, torque),),
                name=f"random {k}: goals ({goals[0]:.1f}, {goals[1]:.1f}) deg, q0 ({q0[0]:.1f}, {q0[1]:.1f}) deg, "
                f"{payload:.2f} kg, {torque:+.1f} N m on joint {joint} at {t0:.2f} s",
            )
        )
    return tuple(out)


CORNER_GOALS_DEG = ((0.0, 0.0), (1.0, 1.0), (1.0, -1.0))
"""Goals of the corner tasks, as multiples of the largest goal: holds at 0 and the largest moves, same and opposite
signs (the arm and the fuzzy maps are odd, so the mirrored tasks are the same tasks)."""


def corner_scenarios(
    horizon: float = RANDOM_HORIZON_S,
    *,
    ranges: ScenarioRanges = RANDOM_RANGES,
    arm: ArmParams = THESIS_ARM,
) -> tuple[Scenario, ...]:
    """The large-signal corners of :func:`random_scenarios`' distribution on ``arm``, all at the largest payload.

    Offset starts: every goal of :data:`CORNER_GOALS_DEG` from the largest initial offsets of both signs per
    joint (a hold at 0 from two of them: the other two are its mirror images), where an aggressive loop
    saturates from the first tick and a weakly damped one winds up. Load pulses: a hold at 0 deg (joint 1's
    largest inertia) hit by the largest pulse on each joint, as long and as late as the distribution allows,
    where a weak integral action recovers too slowly to settle by the horizon.

    Parameters
    ----------
    horizon : float
        Each scenario's horizon [s], >= PULSE_START_MIN_S + PULSE_SETTLE_S.
    ranges : ScenarioRanges
        The ranges whose ends the corners take: the largest offsets and goals, every corner at the largest
        payload, the pulses at the largest torque.
    arm : ArmParams
        The arm.

    Returns
    -------
    tuple of Scenario
        The corner scenarios.

    Raises
    ------
    ParameterError
        If ``horizon`` is too short for a pulse and its settling.
    """
    check_positive("horizon", horizon)
    if horizon < PULSE_START_MIN_S + PULSE_SETTLE_S:
        raise ParameterError(f"horizon must be >= {PULSE_START_MIN_S + PULSE_SETTLE_S:g} s, got {horizon!r}")
    stall = (arm.K_M1 * V_SAT, arm.K_M2 * V_SAT)
    arm = arm.with_payload(0.0)
    off, payload_max = ranges.q0_max_deg, ranges.payload_max
    out: list[Scenario] = []
    for g1, g2 in CORNER_GOALS_DEG:
        goals = (g1 * ranges.goal_max_deg, g2 * ranges.goal_max_deg)
        signs = ((1, 1), (1, -1)) if goals == (0.0, 0.0) else ((1, 1), (1, -1), (-1, 1), (-1, -1))
        for s1, s2 in signs:
            q0 = (s1 * off, s2 * off)
            out.append(
                Scenario(
                    horizon=horizon,
                    payload=payload_max,
                    arm=arm,
                    q0_deg=q0,
                    reference=(Move(0.0, goals[0], THESIS_MOVE.duration), Move(0.0, goals[1], THESIS_MOVE.duration)),
                    name=f"corner: goals ({goals[0]:g}, {goals[1]:g}) deg, q0 ({q0[0]:+g}, {q0[1]:+g}) deg, "
                    f"{payload_max:g} kg",
                )
            )
    t0 = horizon - PULSE_SETTLE_S
    hold = Move(0.0, 0.0, THESIS_MOVE.duration)
    for j in (1, 2):
        torque = ranges.torque_fraction * stall[j - 1]
        out.append(
            Scenario(
                horizon=horizon,
                payload=payload_max,
                arm=arm,
                reference=(hold, hold),
                disturbances=(Disturbance(j, t0, t0 + PULSE_LENGTH_S[1], torque),),
                name=f"corner: at rest at 0 deg, {payload_max:g} kg, {torque:+.1f} N m on joint {j} at {t0:g} s",
            )
        )
    return tuple(out)


def family_scenarios(
    family: TaskFamily, n: int = 12, seed: int = 0, *, horizon: float = 6.0, arm: ArmParams = THESIS_ARM
) -> tuple[Scenario, ...]:
    """Tasks of a :class:`~scara_gym.stability.setpoint.family.TaskFamily` for simulation: the goal corners at both
    payload ends with the worst-signed initial offsets, then random tasks (goals, payload, offsets uniform;
    load pulses of the family's bound, random sign, joint and placement, ``load_ticks`` ms in all).

    Parameters
    ----------
    family : TaskFamily
        The family.
    n : int
        Number of scenarios in all, >= 1.
    seed : int
        Seed of the random tasks.
    horizon : float
        Each scenario's horizon [s].
    arm : ArmParams
        The arm.

    Returns
    -------
    tuple of Scenario
        The scenarios, corners first.

    Raises
    ------
    ParameterError
        If ``n`` < 1.
    """
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    st, off = family.start_deg, family.q0_max_deg
    out: list[Scenario] = []

    def make(
        g: tuple[float, float], m: float, q0: tuple[float, float], dist: tuple[Disturbance, ...], name: str
    ) -> Scenario:
        return Scenario(
            horizon=horizon,
            payload=m,
            arm=arm,
            q0_deg=(st[0] + q0[0], st[1] + q0[1]),
            reference=(
                Move(st[0], g[0], family.duration, profile=family.profile),
                Move(st[1], g[1], family.duration, profile=family.profile),
            ),
            disturbances=dist,
            name=name,
        )

    for g1 in family.goal_deg[0]:
        for g2 in family.goal_deg[1]:
            for m in sorted(set(family.payload)):
                q0 = (-off if g1 >= st[0] else off, -off if g2 >= st[1] else off)
                out.append(make((g1, g2), m, q0, (), f"corner goals ({g1:g}, {g2:g}) deg, {m:g} kg"))
    while len(out) < n:
        g = (float(rng.uniform(*family.goal_deg[0])), float(rng.uniform(*family.goal_deg[1])))
        m = float(rng.uniform(*family.payload))
        q0 = (float(rng.uniform(-off, off)), float(rng.uniform(-off, off)))
        dist: tuple[Disturbance, ...] = ()
        if family.load_ticks and any(family.load_torque):
            j = int(rng.integers(1, 3))
            t0 = float(rng.uniform(0.0, horizon - 1.5 - family.load_ticks * 1e-3))
            dist = (
                Disturbance(
                    j, t0, t0 + family.load_ticks * 1e-3, float(rng.choice([-1.0, 1.0])) * family.load_torque[j - 1]
                ),
            )
        out.append(make(g, m, q0, dist, f"random {len(out)}"))
    return tuple(out[: max(n, len(out))])


__all__ = [
    "CORNER_GOALS_DEG",
    "PULSE_LENGTH_S",
    "PULSE_SETTLE_S",
    "PULSE_START_MIN_S",
    "RANDOM_GOAL_MAX_DEG",
    "RANDOM_HORIZON_S",
    "RANDOM_PAYLOAD_MAX_KG",
    "RANDOM_Q0_MAX_DEG",
    "RANDOM_RANGES",
    "RANDOM_TORQUE_FRACTION",
    "ScenarioRanges",
    "corner_scenarios",
    "family_scenarios",
    "random_scenarios",
]
