"""Empirical stability: randomised, disturbed closed-loop simulations of the nonlinear arm (seeded).

Each scenario (:mod:`~scara_gym.stability.checks.scenarios` draws them) controls both joints of the nonlinear arm
(RK4 at T) over a long horizon: a random payload, random initial angles, a cubic move from 0 to a random goal per
joint (goals near 0 matter: the fuzzy PD map is flattest at y = 0), and one load-torque pulse on a random joint
after the move. Scenario 0 is the thesis task (0 -> 90 deg, no load, no offset, no pulse) and scenario 1 the same
with 0.8 kg.

Per episode: ``bounded`` = the kernel's divergence guard never fired and max |e| <= ``bound_deg``;
``settled`` = bounded, |e(N-1)| <= ``settle_deg`` and mean |e| over the last ``tail_s`` seconds <=
``settle_deg`` (both joints). The tail mean is the IAE difference between the full horizon and the horizon
shortened by the tail: the kernel is deterministic, so both runs share their prefix exactly.
:func:`kernel.evaluate <scara_gym.kernel.evaluate>` runs every (constant set, scenario) pair in parallel.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scara_gym.controllers import CTRL_N, JointLaw, pack_controllers
from scara_gym.errors import ParameterError, check_positive
from scara_gym.kernel import (
    REC_Q,
    REC_REF,
    EpisodeBatch,
    Scenario,
    evaluate,
)
from scara_gym.metrics import KERNEL_METRICS
from scara_gym.params import THESIS_ARM, ArmParams
from scara_gym.stability.checks.region import load_at_equilibrium as load_at_equilibrium
from scara_gym.stability.checks.region import region_ratio as region_ratio
from scara_gym.stability.checks.scenarios import CORNER_GOALS_DEG as CORNER_GOALS_DEG
from scara_gym.stability.checks.scenarios import PULSE_LENGTH_S as PULSE_LENGTH_S
from scara_gym.stability.checks.scenarios import PULSE_SETTLE_S as PULSE_SETTLE_S
from scara_gym.stability.checks.scenarios import PULSE_START_MIN_S as PULSE_START_MIN_S
from scara_gym.stability.checks.scenarios import RANDOM_GOAL_MAX_DEG as RANDOM_GOAL_MAX_DEG
from scara_gym.stability.checks.scenarios import RANDOM_HORIZON_S as RANDOM_HORIZON_S
from scara_gym.stability.checks.scenarios import RANDOM_PAYLOAD_MAX_KG as RANDOM_PAYLOAD_MAX_KG
from scara_gym.stability.checks.scenarios import RANDOM_Q0_MAX_DEG as RANDOM_Q0_MAX_DEG
from scara_gym.stability.checks.scenarios import RANDOM_RANGES as RANDOM_RANGES
from scara_gym.stability.checks.scenarios import RANDOM_TORQUE_FRACTION as RANDOM_TORQUE_FRACTION
from scara_gym.stability.checks.scenarios import ScenarioRanges as ScenarioRanges
from scara_gym.stability.checks.scenarios import corner_scenarios as corner_scenarios
from scara_gym.stability.checks.scenarios import family_scenarios as family_scenarios
from scara_gym.stability.checks.scenarios import random_scenarios as random_scenarios

_IAE = KERNEL_METRICS.index("iae_deg_s")
_MAXE = KERNEL_METRICS.index("max_abs_e_deg")
_FINAL = KERNEL_METRICS.index("final_e_deg")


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
        The scenarios (None: ``n_scenarios`` of :func:`~.scenarios.random_scenarios` at ``seed``, ``horizon``).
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
    "EmpiricalResult",
    "FamilyCheck",
    "empirical_check",
    "family_check",
]
