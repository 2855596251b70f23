"""The tuning workbench's constraints: the stability certificate and the operating envelope, Optuna-style.

Every value follows Optuna's convention (feasible when <= 0) and is graded and finite, so that a sampler
has something to follow among infeasible trials:

* ``constraint_values(laws, mode)``: :func:`scara_gym.stability.constraint_values` ('thesis': the
  published condition (4.25), not a proof; 'sound': the project's certificate; 'none': no value).
* :class:`EnvelopeCheck`: the empirical check's task families run as a constraint (randomised goals,
  initial offsets, payloads and load-torque pulses of :func:`scara_gym.stability.checks.empirical.random_scenarios`,
  holds near 0 deg, where the fuzzy PD map is flattest, and the families' large-signal corners of
  :func:`scara_gym.stability.checks.empirical.corner_scenarios`: a few random draws seldom come near the largest
  offsets, payload and pulses together, which is where a high-gain loop saturates and winds up). Its random
  scenarios are drawn from another seed than the re-check of the best trial (:func:`empirical_check`, seed 0),
  so the re-check stays independent.
* ``empirical_check(laws)``: the stability module's randomised disturbed simulations as a JSON verdict.
* ``generalisation_check(laws)``: settled tasks of :data:`GENERALISATION_N_TASKS` fresh envelope tasks drawn
  from :data:`GENERALISATION_SEED`, a seed that neither the constraint nor the re-check uses.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from scara_gym.controllers import JointLaw, pack_controllers
from scara_gym.errors import ParameterError, check_choice, check_positive
from scara_gym.kernel import Disturbance, EpisodeBatch, Scenario
from scara_gym.metrics import KERNEL_METRICS
from scara_gym.params import THESIS_ARM, V_SAT, ArmParams
from scara_gym.stability import CONSTRAINT_MODES
from scara_gym.stability import constraint_values as _stability_constraint_values
from scara_gym.stability import empirical_check as _stability_empirical_check
from scara_gym.stability.checks.empirical import corner_scenarios, random_scenarios
from scara_gym.trajectory import THESIS_MOVE, Move

CONSTRAINT_LABELS = {
    "thesis": "thesis (the published test, not a proof)",
    "sound": "sound (the certificate)",
    "none": "none",
}
"""How tables name each constraint mode."""


def check_mode(mode: str) -> str:
    """``mode``, or ParameterError listing the accepted constraint modes.

    Parameters
    ----------
    mode : str
        One of :data:`CONSTRAINT_MODES`.

    Returns
    -------
    str
        ``mode``.

    Raises
    ------
    ParameterError
        Naming ``constraint`` and the choices.
    """
    return check_choice("constraint", mode, CONSTRAINT_MODES)


def constraint_values(laws: tuple[JointLaw, JointLaw], mode: str, arm: ArmParams | None = None) -> tuple[float, ...]:
    """Constraint values of a pair of joint laws.

    Parameters
    ----------
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    mode : str
        One of :data:`CONSTRAINT_MODES` (``"none"``: no values).
    arm : ArmParams or None
        The arm (None: the thesis arm).

    Returns
    -------
    tuple of float
        The values, feasible when every value is <= 0.

    Raises
    ------
    ParameterError
        If ``mode`` is not a choice.
    """
    check_mode(mode)
    if mode == "none":
        return ()
    kw = {} if arm is None else {"arm": arm}  # the arm a study is tuned for (its own payload)
    return tuple(float(v) for v in _stability_constraint_values(laws, mode=mode, **kw))


ENVELOPE_SEED = 1
"""Seed of the envelope constraint's random tasks (the re-check of the best trial uses seed 0)."""
ENVELOPE_N_RANDOM = 16
"""Random tasks of the envelope constraint (the empirical check's families), thesis tasks included."""
ENVELOPE_HOLD_OFFSETS_DEG = (0.5, 5.0, -20.0)
"""Initial offsets [deg] of the hold-at-0-deg tasks (both joints; the last one with a load pulse)."""
ENVELOPE_HORIZON_S = 6.0
"""Horizon of every envelope task [s] (as the empirical check)."""
ENVELOPE_SETTLE_DEG = 1.0
"""An envelope task is settled when |e| at the end and its mean over the last 0.5 s are <= this [deg]."""
ENVELOPE_TAIL_S = 0.5
"""Length of the settling window at the end of every envelope task [s]."""
ENVELOPE_BOUND_DEG = 360.0
"""An envelope task is bounded when max |e| <= this [deg] and the kernel's divergence guard never fired."""

_IAE = KERNEL_METRICS.index("iae_deg_s")
_MAXE = KERNEL_METRICS.index("max_abs_e_deg")
_FINAL = KERNEL_METRICS.index("final_e_deg")


def envelope_scenarios(
    n_random: int = ENVELOPE_N_RANDOM,
    seed: int = ENVELOPE_SEED,
    horizon: float = ENVELOPE_HORIZON_S,
    arm: ArmParams = THESIS_ARM,
    *,
    corners: bool = True,
) -> tuple[Scenario, ...]:
    """The envelope constraint's tasks on ``arm`` (payloads the tasks'): ``n_random`` of the empirical check's
    families (the two thesis tasks first), one hold at 0 deg from each of :data:`ENVELOPE_HOLD_OFFSETS_DEG` (the
    last with a pulse of a third of joint 1's stall torque after 2 s) and, with ``corners``, the families'
    large-signal corners (:func:`~scara_gym.stability.checks.empirical.corner_scenarios`: largest offsets of both signs,
    payload and load pulses), which a few random draws rarely come near and a high-gain loop fails first.

    Parameters
    ----------
    n_random : int
        Number of random tasks.
    seed : int
        Seed of their draw.
    horizon : float
        Each task's length [s].
    arm : ArmParams
        The arm (its payload replaced by each task's).
    corners : bool
        Add the families' large-signal corners.

    Returns
    -------
    tuple of Scenario
        The tasks.
    """
    scs = list(random_scenarios(n_random, seed, horizon=horizon, arm=arm))
    hold = Move(0.0, 0.0, THESIS_MOVE.duration)
    stall1 = arm.K_M1 * V_SAT
    for k, q in enumerate(ENVELOPE_HOLD_OFFSETS_DEG):
        last = k == len(ENVELOPE_HOLD_OFFSETS_DEG) - 1
        dist = (Disturbance(1, 2.0, 2.1, stall1 / 3.0),) if last else ()
        scs.append(
            Scenario(
                horizon=horizon,
                arm=arm.with_payload(0.0),
                q0_deg=(q, q),
                reference=(hold, hold),
                disturbances=dist,
                name=f"hold at 0 deg from {q:+g} deg" + (", load pulse on joint 1" if last else ""),
            )
        )
    if corners:
        scs.extend(corner_scenarios(horizon, arm=arm))
    return tuple(scs)


class EnvelopeCheck:
    """The operating envelope as one graded constraint value (feasible iff every task is settled and bounded).

    Per task, with the larger of |e(end)| and the tail's mean |e| (both joints), and max |e|:
    ``g = max(log10(max(final, tail) / settle_deg), log10(max|e| / bound_deg))`` (<= 0 iff the task is
    settled and bounded; a diverged task counts at least ``log10(Q_MAX / settle_deg)``). The constraint
    value is the mean over the tasks of max(g, 0) when some task fails (the fewer and the smaller the
    failures, the better), else max g (<= 0, the margin of the worst task). Dimensionless, finite.

    Parameters
    ----------
    scenarios : tuple of Scenario or None
        The tasks (None: :func:`envelope_scenarios` on ``arm``); each longer than ``tail_s``.
    tail_s : float
        Length of the settling window at each task's end [s], > 0.
    settle_deg : float
        Settled: the final and the tail's mean |e| at most this [deg], > 0.
    bound_deg : float
        Bounded: max |e| at most this [deg], > 0.
    arm : ArmParams or None
        The arm of the default tasks (None: the thesis arm).

    Raises
    ------
    ParameterError
        If there is no task, a tolerance is not > 0, or a task's horizon does not exceed ``tail_s``.
    """

    def __init__(
        self,
        scenarios: tuple[Scenario, ...] | None = None,
        *,
        tail_s: float = ENVELOPE_TAIL_S,
        settle_deg: float = ENVELOPE_SETTLE_DEG,
        bound_deg: float = ENVELOPE_BOUND_DEG,
        arm: ArmParams | None = None,
    ) -> None:
        if scenarios is None:
            scenarios = envelope_scenarios() if arm is None else envelope_scenarios(arm=arm)
        self.scenarios = scenarios
        if not self.scenarios:
            raise ParameterError("the envelope needs at least one scenario")
        self.tail_s = check_positive("tail_s", tail_s)
        self.settle_deg = check_positive("settle_deg", settle_deg)
        self.bound_deg = check_positive("bound_deg", bound_deg)
        for s in self.scenarios:
            if s.horizon <= tail_s:
                raise ParameterError(f"every envelope scenario's horizon must exceed tail_s = {tail_s} s")
        # one run per task: the slots stop at the start of the settling window (where the shortened horizon of
        # the empirical check ends), the window's IAE is read there, then the runs go on to the horizon
        cut = np.array([dataclasses.replace(s, horizon=s.horizon - tail_s).n_ticks for s in self.scenarios])
        self._cuts = [(int(c), cut == c) for c in np.unique(cut)]
        self._batch = EpisodeBatch(
            len(self.scenarios),
            max(s.n_ticks for s in self.scenarios),
            noise=any(s.noise_std_deg > 0 for s in self.scenarios),
            disturbances=any(s.disturbances for s in self.scenarios),
        )
        for k, sc in enumerate(self.scenarios):
            self._batch.load(k, sc)
        self._ctrl = np.array([s.controlled for s in self.scenarios])

    def _run(self, ctrls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant sets (M, 2, CTRL_N) on every task, all in each kernel call: metrics (M, S, 2, N_METRICS),
        the settling window's IAE (M, S, 2) and whether the divergence guard fired (M, S)."""
        eb = self._batch
        m, S = ctrls.shape[0], eb.size
        state, met = eb.copies(m)
        for c, group in self._cuts:
            eb.advance_sets(ctrls, state, met, c, active=group)
        at_cut = met[..., _IAE].copy()
        eb.advance_sets(ctrls, state, met, eb.max_ticks)
        tail = met[..., _IAE] - at_cut
        return met.reshape(m, S, *met.shape[1:]), tail.reshape(m, S, 2), eb.diverged_rows(state).reshape(m, S)

    def task_values(self, laws: list[tuple[JointLaw, JointLaw]]) -> np.ndarray:
        """Per-task values g (<= 0: settled and bounded).

        Parameters
        ----------
        laws : list of (JointLaw, JointLaw)
            M pairs of joint laws.

        Returns
        -------
        ndarray
            Shape (M, S).
        """
        full, tail, div = self._run(np.stack([pack_controllers(tuple(p)) for p in laws]))  # type: ignore[arg-type]
        tail = tail / self.tail_s
        m = self._ctrl[None]
        maxe = np.where(m, full[..., _MAXE], 0.0).max(axis=2)
        fin = np.where(m, np.abs(full[..., _FINAL]), 0.0).max(axis=2)
        tl = np.where(m, np.abs(tail), 0.0).max(axis=2)
        tiny = 1e-9
        g = np.maximum(
            np.log10(np.maximum(np.maximum(fin, tl), tiny) / self.settle_deg),
            np.log10(np.maximum(maxe, tiny) / self.bound_deg),
        )
        g = np.where(div, np.maximum(g, np.log10(self.bound_deg / self.settle_deg)), g)
        return np.clip(g, -9.0, 9.0)

    def values(self, laws: list[tuple[JointLaw, JointLaw]]) -> np.ndarray:
        """Constraint values (see the class docstring).

        Parameters
        ----------
        laws
            As :meth:`task_values`.

        Returns
        -------
        ndarray
            Shape (M,).
        """
        g = self.task_values(laws)
        fail = (g > 0).any(axis=1)
        return np.where(fail, np.maximum(g, 0.0).mean(axis=1), g.max(axis=1))


def _jsonable(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if hasattr(x, "tolist"):
        return x.tolist()
    return x


def empirical_check(laws: tuple[JointLaw, JointLaw], seed: int = 0, arm: ArmParams | None = None) -> dict[str, Any]:
    """Verdict of the randomised disturbed simulations for a pair of laws.

    Parameters
    ----------
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    seed : int
        Seed of the random scenarios.
    arm : ArmParams or None
        The arm (None: the thesis arm).

    Returns
    -------
    dict
        ``passed`` (bounded and settled on every random scenario), ``bounded``, ``settled``, ``seed``, the number
        of scenarios, the tolerances [deg] and the worst episode.
    """
    kw = {} if arm is None else {"arm": arm}  # the arm a study is tuned for
    res = _stability_empirical_check([laws], seed=seed, **kw)
    bounded, settled = bool(res.bounded[0]), bool(res.settled[0])
    return {
        "passed": bounded and settled,
        "bounded": bounded,
        "settled": settled,
        "seed": seed,
        "n_scenarios": len(res.scenarios),
        "bound_deg": float(res.bound_deg),
        "settle_deg": float(res.settle_deg),
        "worst": _jsonable(res.worst),
    }


GENERALISATION_SEED = 2007
"""Seed of the fresh tasks of :func:`generalisation_check`: no constraint, study or re-check draws from it."""
GENERALISATION_N_TASKS = 64
"""Fresh envelope tasks of :func:`generalisation_check`."""


def generalisation_scenarios(n: int = GENERALISATION_N_TASKS, seed: int = GENERALISATION_SEED) -> tuple[Scenario, ...]:
    """Fresh tasks of the envelope's random families (no thesis task).

    Parameters
    ----------
    n : int
        Number of tasks.
    seed : int
        Seed of their draw.

    Returns
    -------
    tuple of Scenario
        The tasks.
    """
    return random_scenarios(n, seed, horizon=ENVELOPE_HORIZON_S, include_thesis=False)


def generalisation_check(
    laws: tuple[JointLaw, JointLaw], n: int = GENERALISATION_N_TASKS, seed: int = GENERALISATION_SEED
) -> dict[str, Any]:
    """On how many of :func:`generalisation_scenarios` ``laws`` settle (bounded, and settled as the envelope
    defines it): what the constants do on tasks that nothing they were selected on contained.

    Parameters
    ----------
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    n, seed
        As :func:`generalisation_scenarios`.

    Returns
    -------
    dict
        ``settled`` (how many), ``n_tasks``, ``seed`` and the labels of the ``failed`` tasks.
    """
    scs = generalisation_scenarios(n, seed)
    res = _stability_empirical_check(
        [laws], scenarios=scs, tail_s=ENVELOPE_TAIL_S, bound_deg=ENVELOPE_BOUND_DEG, settle_deg=ENVELOPE_SETTLE_DEG
    )
    ok = res.settled_episode[0]
    return {
        "settled": int(ok.sum()),
        "n_tasks": len(scs),
        "seed": seed,
        "failed": [s.label() for s, good in zip(scs, ok, strict=True) if not good],
    }


__all__ = [
    "CONSTRAINT_LABELS",
    "CONSTRAINT_MODES",
    "ENVELOPE_SEED",
    "GENERALISATION_N_TASKS",
    "GENERALISATION_SEED",
    "EnvelopeCheck",
    "check_mode",
    "constraint_values",
    "empirical_check",
    "envelope_scenarios",
    "generalisation_check",
    "generalisation_scenarios",
]
