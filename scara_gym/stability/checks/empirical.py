"""Empirical stability: randomised, disturbed closed-loop simulations of the nonlinear arm (seeded).

Each scenario controls both joints of the nonlinear arm (RK4 at T) over a long horizon: a random payload,
random initial angles, a cubic move from 0 to a random goal per joint (goals near 0 matter: the fuzzy PD map
is flattest at y = 0), and one load-torque pulse on a random joint after the move. Scenario 0 is the thesis
task (0 -> 90 deg, no load, no offset, no pulse) and scenario 1 the same with 0.8 kg.

Per episode: ``bounded`` = the kernel's divergence guard never fired and max |e| <= ``bound_deg``;
``settled`` = bounded, |e(N-1)| <= ``settle_deg`` and mean |e| over the last ``tail_s`` seconds <=
``settle_deg`` (both joints). The tail mean is the IAE difference between the full horizon and the horizon
shortened by the tail: the kernel is deterministic, so both runs share their prefix exactly.
:func:`kernel.evaluate <scara_gym.kernel.evaluate>` runs every (constant set, scenario) pair in parallel.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scara_gym.controllers import CTRL_N, IPDGains, JointLaw, pack_controllers
from scara_gym.errors import ParameterError, check_positive
from scara_gym.fuzzy.thesis import thesis_map
from scara_gym.kernel import (
    REC_DQ,
    REC_Q,
    REC_REF,
    REC_UI,
    REC_UPD,
    S_EP,
    S_UI,
    S_YP,
    Disturbance,
    EpisodeBatch,
    Scenario,
    evaluate,
)
from scara_gym.metrics import KERNEL_METRICS
from scara_gym.params import THESIS_ARM, THESIS_PAYLOAD_KG, V_SAT, ArmParams
from scara_gym.stability.setpoint.family import TaskFamily
from scara_gym.trajectory import THESIS_MOVE, Move

_IAE = KERNEL_METRICS.index("iae_deg_s")
_MAXE = KERNEL_METRICS.index("max_abs_e_deg")
_FINAL = KERNEL_METRICS.index("final_e_deg")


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


def random_scenarios(
    n: int = 8,
    seed: int = 0,
    *,
    horizon: float = RANDOM_HORIZON_S,
    q0_max_deg: float = RANDOM_Q0_MAX_DEG,
    payload_max: float = RANDOM_PAYLOAD_MAX_KG,
    goal_max_deg: float = RANDOM_GOAL_MAX_DEG,
    torque_fraction: float = RANDOM_TORQUE_FRACTION,
    include_thesis: bool = True,
    joints: str = "both",
    arm: ArmParams = THESIS_ARM,
) -> tuple[Scenario, ...]:
    """n scenarios (see the module docstring), drawn from ``seed``, on ``arm`` (its own payload replaced by each
    scenario's).

    Pulses: start uniform in [:data:`PULSE_START_MIN_S`, horizon - :data:`PULSE_SETTLE_S`], length within
    :data:`PULSE_LENGTH_S`, torque up to ``torque_fraction`` of the joint's stall torque K_M v_sat (22.1 N m,
    10.6 N m), either sign.

    Parameters
    ----------
    n : int
        Number of scenarios, >= 1.
    seed : int
        Seed of the draw.
    horizon : float
        Each scenario's horizon [s], >= 3.
    q0_max_deg : float
        Largest initial offset |q_j(0)| [deg].
    payload_max : float
        Largest payload [kg].
    goal_max_deg : float
        Largest |goal| of the move [deg].
    torque_fraction : float
        Largest load pulse, as a fraction of the joint's stall torque [-].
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
        goals = rng.uniform(-goal_max_deg, goal_max_deg, 2)
        q0 = rng.uniform(-q0_max_deg, q0_max_deg, 2)
        joint = int(rng.integers(1, 3))
        t0 = float(rng.uniform(PULSE_START_MIN_S, horizon - PULSE_SETTLE_S))
        dur = float(rng.uniform(*PULSE_LENGTH_S))
        torque = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 1.0) * torque_fraction * stall[joint - 1])
        payload = float(rng.uniform(0.0, payload_max))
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
    q0_max_deg: float = RANDOM_Q0_MAX_DEG,
    payload_max: float = RANDOM_PAYLOAD_MAX_KG,
    goal_max_deg: float = RANDOM_GOAL_MAX_DEG,
    torque_fraction: float = RANDOM_TORQUE_FRACTION,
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
    q0_max_deg : float
        The largest initial offset [deg].
    payload_max : float
        The payload of every corner [kg].
    goal_max_deg : float
        The largest |goal| [deg].
    torque_fraction : float
        The pulses' torque, as a fraction of the joint's stall torque [-].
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
    off = q0_max_deg
    out: list[Scenario] = []
    for g1, g2 in CORNER_GOALS_DEG:
        goals = (g1 * goal_max_deg, g2 * goal_max_deg)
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
        torque = torque_fraction * stall[j - 1]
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


@dataclass(frozen=True)
class EmpiricalResult:
    """Per constant set (M) and scenario (S) the figures of :func:`empirical_check`; ``worst``: the worst episode.

    Attributes
    ----------
    max_error : ndarray
        (M, S) max over joints of max |e| [deg].
    final_error : ndarray
        (M, S) max |e(N-1)| [deg].
    tail_error : ndarray
        (M, S) max over joints of the tail's mean |e| [deg].
    diverged : ndarray
        (M, S) bool: the divergence guard fired.
    bounded_episode, settled_episode : ndarray
        (M, S) bool: bounded, settled (module docstring).
    scenarios : tuple of Scenario
        The S scenarios.
    bound_deg : float
        The bound of ``bounded`` [deg].
    settle_deg : float
        The tolerance of ``settled`` [deg].
    """

    max_error: np.ndarray
    final_error: np.ndarray
    tail_error: np.ndarray
    diverged: np.ndarray
    bounded_episode: np.ndarray
    settled_episode: np.ndarray
    scenarios: tuple[Scenario, ...]
    bound_deg: float
    settle_deg: float

    @property
    def bounded(self) -> np.ndarray:
        """(M,) bool: bounded on every scenario."""
        return self.bounded_episode.all(axis=1)

    @property
    def settled(self) -> np.ndarray:
        """(M,) bool: settled on every scenario."""
        return self.settled_episode.all(axis=1)

    @property
    def fraction_bounded(self) -> float:
        """Fraction of constant sets bounded on every scenario."""
        return float(self.bounded.mean())

    @property
    def fraction_settled(self) -> float:
        """Fraction of constant sets settled on every scenario."""
        return float(self.settled.mean())

    @property
    def worst(self) -> dict[str, float | int | str | bool]:
        """The worst episode: diverged first, then unbounded, then unsettled by tail error, then by max |e|."""
        order = np.lexsort(
            (
                self.max_error.ravel(),
                self.tail_error.ravel(),
                ~self.settled_episode.ravel(),
                ~self.bounded_episode.ravel(),
                self.diverged.ravel(),
            )
        )
        i, s = np.unravel_index(int(order[-1]), self.max_error.shape)
        return {
            "set": int(i),
            "scenario": self.scenarios[s].label(),
            "max_error_deg": float(self.max_error[i, s]),
            "final_error_deg": float(self.final_error[i, s]),
            "tail_error_deg": float(self.tail_error[i, s]),
            "diverged": bool(self.diverged[i, s]),
            "bounded": bool(self.bounded_episode[i, s]),
            "settled": bool(self.settled_episode[i, s]),
        }


def _as_array(ctrls: tuple[JointLaw, JointLaw] | Sequence[tuple[JointLaw, JointLaw]] | np.ndarray) -> np.ndarray:
    if isinstance(ctrls, np.ndarray):
        arr = np.ascontiguousarray(ctrls, dtype=np.float64)
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3 or arr.shape[1:] != (2, CTRL_N):
            raise ParameterError(f"ctrls must have shape (M, 2, {CTRL_N}), got {arr.shape}")
        return arr
    seq = list(ctrls)
    if len(seq) == 2 and not isinstance(seq[0], tuple | list):
        return pack_controllers(tuple(seq))[None]  # type: ignore[arg-type]
    return np.stack([pack_controllers(tuple(c)) for c in seq])  # type: ignore[arg-type]


def empirical_check(
    ctrls: tuple[JointLaw, JointLaw] | Sequence[tuple[JointLaw, JointLaw]] | np.ndarray,
    scenarios: Sequence[Scenario] | None = None,
    *,
    n_scenarios: int = 8,
    seed: int = 0,
    horizon: float = 6.0,
    tail_s: float = 0.5,
    bound_deg: float = 360.0,
    settle_deg: float = 1.0,
    arm: ArmParams = THESIS_ARM,
) -> EmpiricalResult:
    """Simulate every constant set on every scenario (default :func:`random_scenarios` on ``arm``) and classify.

    Parameters
    ----------
    ctrls : tuple of JointLaw, sequence of them, or ndarray
        One pair of joint laws, M pairs, or packed controllers of shape (M, 2, CTRL_N).
    scenarios : sequence of Scenario or None
        The scenarios (None: ``n_scenarios`` of :func:`random_scenarios` at ``seed``, ``horizon``).
    n_scenarios : int
        Number of random scenarios.
    seed : int
        Seed of the random scenarios.
    horizon : float
        Horizon of the random scenarios [s].
    tail_s : float
        The tail of ``settled`` [s], > 0, shorter than every horizon.
    bound_deg : float
        The bound of ``bounded`` [deg], > 0.
    settle_deg : float
        The tolerance of ``settled`` [deg], > 0.
    arm : ArmParams
        The arm of the random scenarios.

    Returns
    -------
    EmpiricalResult
        The figures of every (set, scenario) episode.

    Raises
    ------
    ParameterError
        Naming a bound that is not > 0, packed controllers of the wrong shape, or a scenario not longer than
        ``tail_s``.
    """
    check_positive("tail_s", tail_s)
    check_positive("bound_deg", bound_deg)
    check_positive("settle_deg", settle_deg)
    arr = _as_array(ctrls)
    scs = tuple(scenarios) if scenarios is not None else random_scenarios(n_scenarios, seed, horizon=horizon, arm=arm)
    for s in scs:
        if s.horizon <= tail_s:
            raise ParameterError(f"every scenario horizon must exceed tail_s = {tail_s} s")
    short = tuple(dataclasses.replace(s, horizon=s.horizon - tail_s) for s in scs)
    res = evaluate(arr, (*scs, *short))
    S = len(scs)
    met = res.metrics
    ctrl = np.array([s.controlled for s in scs])  # (S, 2)
    full, cut = met[:, :S], met[:, S:]
    tail = (full[..., _IAE] - cut[..., _IAE]) / tail_s  # (M, S, 2)
    maxe = np.where(ctrl[None], full[..., _MAXE], 0.0).max(axis=2)
    fin = np.where(ctrl[None], np.abs(full[..., _FINAL]), 0.0).max(axis=2)
    tl = np.where(ctrl[None], tail, 0.0).max(axis=2)
    div = res.diverged[:, :S] | res.diverged[:, S:]
    bounded = ~div & (maxe <= bound_deg)
    settled = bounded & (fin <= settle_deg) & (tl <= settle_deg)
    return EmpiricalResult(
        max_error=maxe,
        final_error=fin,
        tail_error=tl,
        diverged=div,
        bounded_episode=bounded,
        settled_episode=settled,
        scenarios=scs,
        bound_deg=bound_deg,
        settle_deg=settle_deg,
    )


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


@dataclass(frozen=True)
class FamilyCheck:
    """Per constant set (M) and scenario (S): the results of :func:`family_check`.

    Attributes
    ----------
    settled : ndarray
        (M, S) bool: settled as in :func:`empirical_check`.
    inside : ndarray
        (M, S) bool: every tick's |e|, |Dy|, |De|, |q'|, |u_I - u_PD| within the region given, per joint.
    max_ratio : ndarray
        (M, S) the largest of those over its bound [-].
    scenarios : tuple of Scenario
        The S scenarios.
    """

    settled: np.ndarray
    inside: np.ndarray
    max_ratio: np.ndarray
    scenarios: tuple[Scenario, ...]


def _steady_memory(law: JointLaw, y0: float) -> float:
    """u_PD(y0, Dy = 0) [V]: the integral state of the equilibrium at y0 (v = 0)."""
    if isinstance(law, IPDGains):
        return law.digital[2] * y0
    return float(thesis_map(law.K3 * y0, law.L_y, 0.0, law.L_Dy, law.H_PD))


def load_at_equilibrium(
    eb: EpisodeBatch, b: int, scenario: Scenario, laws: tuple[JointLaw, JointLaw], start_deg: Sequence[float]
) -> None:
    """Load ``scenario`` into episode ``b`` of ``eb`` with the controller memory at the equilibrium of the start.

    Parameters
    ----------
    eb : EpisodeBatch
        The batch, built with ``record=True`` where the episode's signals are to be checked.
    b : int
        The episode's index in the batch.
    scenario : Scenario
        The task; its arm starts at rest at its ``q0_deg``.
    laws : tuple of JointLaw
        The two joints' laws.
    start_deg : sequence of float
        The angles the memory is at rest at, per joint [deg]: y(-1) = start, e(-1) = 0, u_I(-1) = u_PD(start)
        (for start 0 the kernel's own zero memory).
    """
    eb.load(b, scenario)
    for j in (0, 1):
        eb.state[b, S_UI + j] = _steady_memory(laws[j], start_deg[j])
        eb.state[b, S_YP + j] = start_deg[j]
        eb.state[b, S_EP + j] = 0.0


def region_ratio(rec: np.ndarray, start_deg: Sequence[float], region: np.ndarray) -> float:
    """The largest signal of a recorded episode over its bound in a set-point region.

    Parameters
    ----------
    rec : ndarray, shape (n, REC_N)
        The kernel's record of the episode's n ticks.
    start_deg : sequence of float
        The memory's angles before the first tick (y(-1), with e(-1) = 0), per joint [deg].
    region : ndarray, shape (5, 2)
        The bounds of |e| [deg], |Dy| and |De| [deg per tick], |q'| [deg/s] and |u_I - u_PD| [V] per joint, as
        :meth:`~scara_gym.stability.setpoint.family.Region.as_array`.

    Returns
    -------
    float
        max over the ticks, signals and joints of signal / bound: at most 1 when every tick is in the region;
        inf when a signal is not finite.
    """
    e = rec[:, REC_REF] - rec[:, REC_Q]
    y = np.vstack([start_deg, rec[:, REC_Q]])
    ep = np.vstack([[0.0, 0.0], e])
    sig = np.stack(
        [
            np.abs(e),
            np.abs(np.diff(y, axis=0)),
            np.abs(np.diff(ep, axis=0)),
            np.abs(rec[:, REC_DQ]),
            np.abs(rec[:, REC_UI] - rec[:, REC_UPD]),
        ],
        axis=1,
    )  # (n, 5, 2)
    return float(np.max(sig / region[None])) if np.all(np.isfinite(sig)) else math.inf


def family_check(
    sets: Sequence[tuple[JointLaw, JointLaw]],
    scenarios: Sequence[Scenario],
    region: np.ndarray | None = None,
    *,
    start_deg: tuple[float, float] = (0.0, 0.0),
    settle_deg: float = 1.0,
    tail_s: float = 0.5,
) -> FamilyCheck:
    """Simulate every set on every scenario of a family (:func:`family_scenarios`) with the controller memory
    at the start's equilibrium (y(-1) = start, e(-1) = 0, u_I(-1) = u_PD(start): for start 0 the kernel's own
    zero memory), recording each tick.

    Parameters
    ----------
    sets : sequence of tuple of JointLaw
        The M pairs of joint laws.
    scenarios : sequence of Scenario
        The S scenarios.
    region : ndarray or None
        (5, 2) or (M, 5, 2) bounds as :meth:`~scara_gym.stability.setpoint.family.Region.as_array` (None: ``inside``
        is not checked, all True).
    start_deg : tuple of float
        The start the memory is at rest at, per joint [deg].
    settle_deg : float
        The tolerance of ``settled`` [deg].
    tail_s : float
        The tail of ``settled`` [s].

    Returns
    -------
    FamilyCheck
        The results of every (set, scenario) episode.
    """
    M, S = len(sets), len(scenarios)
    N = max(s.n_ticks for s in scenarios)
    settled = np.zeros((M, S), dtype=bool)
    inside = np.ones((M, S), dtype=bool)
    ratio = np.zeros((M, S))
    batch = max(1, min(M * S, 4000000 // (N * 12)))
    pairs = [(i, k) for i in range(M) for k in range(S)]
    for c0 in range(0, len(pairs), batch):
        chunk = pairs[c0 : c0 + batch]
        eb = EpisodeBatch(len(chunk), N, record=True)
        ctrls = np.stack([pack_controllers(sets[i]) for i, _ in chunk])
        for b, (i, k) in enumerate(chunk):
            load_at_equilibrium(eb, b, scenarios[k], sets[i], start_deg)
        eb.advance(ctrls, N)
        div = eb.diverged()
        for b, (i, k) in enumerate(chunk):
            n = scenarios[k].n_ticks
            rec = eb.rec[b, :n]
            e = rec[:, REC_REF] - rec[:, REC_Q]
            tail = np.abs(e[-round(tail_s / scenarios[k].T) :]).mean(axis=0)
            ok = (
                (not div[b])
                and np.all(np.isfinite(rec))
                and np.all(np.abs(e[-1]) <= settle_deg)
                and np.all(tail <= settle_deg)
            )
            settled[i, k] = bool(ok)
            if region is not None:
                r = region_ratio(rec, start_deg, region[i] if region.ndim == 3 else region)
                ratio[i, k] = r
                inside[i, k] = bool(r <= 1.0 and not div[b])
    return FamilyCheck(settled=settled, inside=inside, max_ratio=ratio, scenarios=tuple(scenarios))


__all__ = [
    "CORNER_GOALS_DEG",
    "PULSE_LENGTH_S",
    "PULSE_SETTLE_S",
    "PULSE_START_MIN_S",
    "RANDOM_GOAL_MAX_DEG",
    "RANDOM_HORIZON_S",
    "RANDOM_PAYLOAD_MAX_KG",
    "RANDOM_Q0_MAX_DEG",
    "RANDOM_TORQUE_FRACTION",
    "EmpiricalResult",
    "FamilyCheck",
    "corner_scenarios",
    "empirical_check",
    "family_check",
    "family_scenarios",
    "load_at_equilibrium",
    "random_scenarios",
    "region_ratio",
]
