"""Tuning objectives: tracking cost normalised by the CDM baseline, plus control smoothness, over scenarios.

For a scenario s and a controlled joint j the kernel gives the tracking cost c_sj (IAE [deg s], ITAE
[deg s^2] or ISE [deg^2 s]) and the total variation of the control signal TV_sj [V]. Both are divided by the
same metric of the CDM I-PD baseline on the same scenario and joint, then averaged over the controlled
joints and (with the scenario weights) over the scenario set:

    tracking   = sum_s w_s mean_j c_sj / c_sj(CDM)        (1 = as good as the CDM baseline)
    smoothness = sum_s w_s mean_j TV_sj / TV_sj(CDM)
    weighted objective = tracking + tv_weight * smoothness;  'pareto': (tracking, smoothness), minimised.

Default set: the six thesis tasks (joint 1, joint 2, both; no load and 0.8 kg), so constants must work with
and without the payload. The CDM baseline scores 1 + tv_weight by construction; a fuzzy preset tracks far
better and moves its voltage several times as much, so the default tv_weight keeps smoothness a tie-breaker.

Constraints (Optuna's ``trial.set_constraint``, feasible when <= 0, graded and finite), what the sampler
follows among infeasible trials: ``stability`` (the largest value of the ``constraint`` mode, by default
'sound', the certificate, 'thesis' being the published test; violations on a decade scale, :func:`graded`),
``envelope`` (the operating envelope of :class:`~scara_gym.tuning.constraints.EnvelopeCheck`: random goals,
offsets, payloads, load pulses, holds near 0 deg and the envelope's large-signal corners; on by default) and
``diverged`` (the share of the objective's scenarios on which the kernel's divergence guard fired). An
infeasible trial keeps its real objective value; a diverged episode's value is the bound B below which every
bounded episode scores (computed from the divergence guard: |e| <= max|ref| + Q_MAX, TV <= 2 v_sat N). The
best trial is the best feasible one.

Samplers that ignore constraints (CMA-ES, ``set_constraints=False``) get penalties instead: an infeasible
trial scores B + its value, a diverged one 2B. The trial's user attributes say which: ``status`` ('ok',
'unstable', 'diverged') and ``scores`` (tracking, smoothness, diverged scenarios, constraint values).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from scara_gym.baselines.scenarios import scenario_set
from scara_gym.controllers import JointLaw, pack_controllers
from scara_gym.errors import ParameterError
from scara_gym.kernel import M_IAE, M_ISE, M_ITAE, M_TV, Q_MAX_RAD, BatchResult, compile_scenarios, evaluate
from scara_gym.params import DEG, ArmParams
from scara_gym.presets import THESIS_IPD
from scara_gym.tuning.batch.episodes import EPISODES, new_id
from scara_gym.tuning.constraints import CONSTRAINT_MODES as CONSTRAINT_MODES  # re-exported: its former path
from scara_gym.tuning.constraints import EnvelopeCheck, check_mode, constraint_values
from scara_gym.tuning.objective_config import CONSTRAINT_NAMES as CONSTRAINT_NAMES
from scara_gym.tuning.objective_config import (
    COSTS,
    ObjectiveConfig,
    Scores,
)
from scara_gym.tuning.objective_config import DEFAULT_CONSTRAINT as DEFAULT_CONSTRAINT
from scara_gym.tuning.objective_config import DEFAULT_ENVELOPE as DEFAULT_ENVELOPE
from scara_gym.tuning.objective_config import DEFAULT_TV_WEIGHT as DEFAULT_TV_WEIGHT
from scara_gym.tuning.objective_config import OBJECTIVE_KINDS as OBJECTIVE_KINDS
from scara_gym.tuning.space import SearchSpace

if TYPE_CHECKING:
    import optuna


class Objective:
    """The study objective for a search space and an objective config (callable on an Optuna trial).

    The CDM baseline's metrics on the scenario set are computed once here; ``score`` evaluates many constant
    sets in one kernel call; ``__call__(trial)`` samples the space, scores one set, records the user
    attributes and the constraints (``trial.set_constraint``; with ``set_constraints=False`` they become
    penalties instead, for samplers that ignore constraints) and returns the value(s).

    Parameters
    ----------
    space : SearchSpace
        What is searched.
    config : ObjectiveConfig
        What is minimised, subject to what.
    set_constraints : bool
        Give the sampler the constraints (False: penalties in the values).
    arm : ArmParams or None
        The arm tuned for (None: the thesis arm): scenarios, constraint and envelope run on it.

    Raises
    ------
    ParameterError
        If the constraint mode is unavailable, or the CDM baseline diverges or has a zero cost on the scenarios.
    """

    def __init__(
        self, space: SearchSpace, config: ObjectiveConfig, *, set_constraints: bool = True, arm: ArmParams | None = None
    ) -> None:
        if config.constraint != "none":
            check_mode(config.constraint)
        self.space, self.config, self.set_constraints = space, config, set_constraints
        self.id = new_id()  # the objective's part of its batches' episode-queue keys
        self.arm = arm  # the arm tuned for (None: the thesis arm): scenarios, constraint and envelope run on it
        self.scenarios = tuple(scenario_set(config.scenarios, arm=arm))
        self.compiled = compile_scenarios(self.scenarios)
        self.mask = np.array([s.controlled for s in self.scenarios], dtype=bool)  # (S, 2)
        self.weights = config.normalised_weights()
        base = evaluate(pack_controllers(THESIS_IPD)[None], self.scenarios, compiled=self.compiled)
        if base.diverged.any():
            raise ParameterError("the CDM baseline diverged on the scenario set; cannot normalise")
        k = COSTS[config.cost]
        self.base_cost = np.where(self.mask, base.metrics[0, :, :, k], 1.0)  # (S, 2)
        self.base_tv = np.where(self.mask, base.metrics[0, :, :, M_TV], 1.0)
        if (self.base_cost <= 0).any() or (self.base_tv <= 0).any():
            raise ParameterError("the CDM baseline has a zero cost or TV on a scenario; cannot normalise")
        self.bounds = self._bounds()
        self.envelope = EnvelopeCheck(arm=arm) if config.envelope else None

    def _bounds(self) -> np.ndarray:
        """Upper bounds (K,) of the objective values of any episode the divergence guard lets finish."""
        track, smooth = [], []
        k = COSTS[self.config.cost]
        for i, s in enumerate(self.scenarios):
            n, T = s.n_ticks, s.T
            e_max = float(np.abs(self.compiled.ref[i]).max()) + Q_MAX_RAD / DEG
            cost_max = {M_IAE: e_max * n * T, M_ISE: e_max**2 * n * T, M_ITAE: e_max * T * T * n * (n - 1) / 2}[k]
            m = self.mask[i]
            track.append(float(np.max(cost_max / self.base_cost[i][m])))
            smooth.append(float(np.max(2.0 * s.v_sat * n / self.base_tv[i][m])))
        bt, bs = max(track), max(smooth)
        if self.config.kind == "weighted":
            return np.array([bt + self.config.tv_weight * bs])
        return np.array([bt, bs])

    @property
    def directions(self) -> list[str]:
        """Optuna study directions."""
        return self.config.directions

    def score(self, laws: Sequence[tuple[JointLaw, JointLaw]]) -> Scores:
        """Score constant sets in one parallel kernel call.

        Parameters
        ----------
        laws : sequence of (JointLaw, JointLaw)
            M constant sets, at least one.

        Returns
        -------
        Scores
            Their scores.

        Raises
        ------
        ParameterError
            If ``laws`` is empty.
        """
        return self.submit(laws).result()

    def submit(
        self,
        laws: Sequence[tuple[JointLaw, JointLaw]],
        threads: int | Callable[[], int] | None = None,
        *,
        batch: int | None = None,
    ) -> PendingScores:
        """Start the kernel episodes of constant sets on the episode thread and return at once; sets submitted
        in turn run their episodes in turn (:mod:`scara_gym.tuning.batch.episodes`).

        ``threads``: numba threads for the episodes (None: the caller's count), or a callable that the episode
        thread asks when the sets' turn comes. ``batch``: an id (:func:`~scara_gym.tuning.batch.episodes.new_id`)
        that makes this objective's submissions carrying it one batch: a turn that gets more than one thread
        runs the batch's submissions queued behind it in the same kernel call (each set's episodes are
        independent, so its scores are those of a call of its own). None: a call of its own.

        Parameters
        ----------
        laws : sequence of (JointLaw, JointLaw)
            M constant sets, at least one.
        threads : int, callable or None
            Numba threads for the episodes (see above).
        batch : int or None
            The batch id (see above).

        Returns
        -------
        PendingScores
            The submission; its :meth:`~PendingScores.result` waits for the scores.

        Raises
        ------
        ParameterError
            If ``laws`` is empty.
        """
        if len(laws) == 0:
            raise ParameterError("score needs at least one constant set")
        ctrls = np.stack([pack_controllers(tuple(p)) for p in laws])  # type: ignore[arg-type]
        threads = numba.get_num_threads() if threads is None else threads  # numba's count is thread-local
        key = None if batch is None else (self.id, batch)
        return PendingScores(self, tuple(laws), EPISODES.submit(self._episodes, ctrls, list(laws), threads, key))

    def _episodes(
        self, ctrls: np.ndarray, laws: list[tuple[JointLaw, JointLaw]], threads: int
    ) -> tuple[BatchResult, np.ndarray | None]:
        """The kernel's part of :meth:`score` on ``threads`` numba threads: the scenario episodes and the
        envelope constraint (M,) or None."""
        numba.set_num_threads(threads)
        res = evaluate(ctrls, self.scenarios, compiled=self.compiled)
        return res, self.envelope.values(laws) if self.envelope is not None else None

    def score_metrics(
        self, metrics: np.ndarray, diverged: np.ndarray, constraints: np.ndarray, envelope: np.ndarray | None = None
    ) -> Scores:
        """Score M episodes sets already run: kernel ``metrics`` (M, S, 2, N_METRICS) on this objective's
        scenarios, ``diverged`` (M, S), the stability ``constraints`` values (M, C; C = 0 for none) and the
        ``envelope`` constraint (M,; None: not checked).

        :meth:`score` runs constant sets through the kernel and lands here; a controller that is not a
        constant set (e.g. an RL gain schedule) is scored the same way from its own episodes.

        Parameters
        ----------
        metrics : ndarray
            Kernel metrics, (M, S, 2, N_METRICS).
        diverged : ndarray
            (M, S) bool.
        constraints : ndarray
            Stability values, (M, C).
        envelope : ndarray or None
            Envelope values, (M,) (None: not checked).

        Returns
        -------
        Scores
            The scores.

        Raises
        ------
        ParameterError
            If a value of an episode that did not diverge is not finite.
        """
        k = COSTS[self.config.cost]
        m = self.mask[None]
        n_joints = self.mask.sum(axis=1)[None]
        st = np.where(m, metrics[..., k] / self.base_cost[None], 0.0).sum(axis=2) / n_joints
        ss = np.where(m, metrics[..., M_TV] / self.base_tv[None], 0.0).sum(axis=2) / n_joints
        tracking, smoothness = st @ self.weights, ss @ self.weights
        env = np.full(len(metrics), np.nan) if envelope is None else np.asarray(envelope, dtype=float)
        div = np.asarray(diverged, dtype=bool)
        feasible = (constraints <= 0.0).all(axis=1) & ~(env > 0.0) & ~div.any(axis=1)
        raw = (
            (tracking + self.config.tv_weight * smoothness)[:, None]
            if self.config.kind == "weighted"
            else np.column_stack([tracking, smoothness])
        )
        if self.set_constraints:  # the sampler sees the constraints: real values, diverged episodes at the bound
            values = np.where(div.any(axis=1)[:, None], np.maximum(raw, self.bounds[None]), raw)
        else:  # penalties for samplers that ignore constraints
            values = np.where(
                div.any(axis=1)[:, None],
                2.0 * self.bounds[None],
                np.where(feasible[:, None], raw, self.bounds[None] + raw),
            )
        if not np.isfinite(values).all():
            raise ParameterError("objective produced a non-finite value for a non-diverged episode")
        return Scores(
            tracking=tracking,
            smoothness=smoothness,
            scenario_tracking=st,
            scenario_smoothness=ss,
            diverged=div,
            constraints=constraints,
            envelope=env,
            feasible=feasible,
            values=values,
            scenario_names=tuple(s.name or s.label() for s in self.scenarios),
        )

    def score_raw(self, raws: Sequence[Mapping[str, float]]) -> Scores:
        """Score raw parameter dicts of this space.

        Parameters
        ----------
        raws : sequence of Mapping of str to float
            {Optuna name: value} per constant set.

        Returns
        -------
        Scores
            Their scores.
        """
        return self.score([self.space.to_params(r) for r in raws])

    def value(self, laws: tuple[JointLaw, JointLaw]) -> float | tuple[float, ...]:
        """The objective value(s) of one constant set, as a study records them.

        Parameters
        ----------
        laws : (JointLaw, JointLaw)
            The constant set.

        Returns
        -------
        float or tuple of float
            One value (``"weighted"``) or (tracking, smoothness) (``"pareto"``).
        """
        v = self.score([laws]).values[0]
        return float(v[0]) if self.config.kind == "weighted" else tuple(float(x) for x in v)

    def __call__(self, trial: optuna.trial.BaseTrial) -> float | tuple[float, ...]:
        raw = self.space.sample(trial)
        return self.record(trial, self.score([self.space.to_params(raw)]), 0)

    def record(self, trial: optuna.trial.BaseTrial, sc: Scores, i: int) -> float | tuple[float, ...]:
        """Record one constant set's scores on a trial (user attributes, constraints).

        Parameters
        ----------
        trial : optuna.trial.BaseTrial
            The trial.
        sc : Scores
            The scores.
        i : int
            The set's index in ``sc``.

        Returns
        -------
        float or tuple of float
            Its value(s), as :meth:`value`.
        """
        trial.set_user_attr("status", sc.status(i))
        trial.set_user_attr("scores", sc.attrs(i))
        if self.set_constraints:
            for key, value in sc.trial_constraints(i).items():
                trial.set_constraint(key, value)
        v = sc.values[i]
        assert all(math.isfinite(x) for x in v)
        return float(v[0]) if self.config.kind == "weighted" else tuple(float(x) for x in v)


@dataclass(frozen=True)
class PendingScores:
    """Constant sets submitted for scoring (:meth:`Objective.submit`): their episodes run on the episode thread.

    Attributes
    ----------
    objective : Objective
        The objective.
    laws : tuple of (JointLaw, JointLaw)
        The sets.
    episodes : Future
        The episodes' kernel result and envelope values.
    """

    objective: Objective
    laws: tuple[tuple[JointLaw, JointLaw], ...]
    episodes: Future[tuple[Any, np.ndarray | None]]

    def result(self) -> Scores:
        """The sets' scores: the stability constraint is computed on the calling thread while the episodes run.

        Returns
        -------
        Scores
            The scores.
        """
        return gather([self])


def gather(pending: Sequence[PendingScores]) -> Scores:
    """The scores of the sets of several submissions to one objective, in order, as one :class:`Scores` (the same
    values as one submission of all the sets): every stability constraint is computed on the calling thread
    first, while the episodes run, then the episodes are waited for.

    Parameters
    ----------
    pending : sequence of PendingScores
        Submissions to one objective, at least one.

    Returns
    -------
    Scores
        The scores of all their sets.

    Raises
    ------
    ParameterError
        If there is no submission or they are to different objectives.
    """
    if not pending:
        raise ParameterError("gather needs at least one submission")
    obj = pending[0].objective
    if any(p.objective is not obj for p in pending):
        raise ParameterError("gather takes submissions to one objective")
    laws = [law for p in pending for law in p.laws]
    cons = [constraint_values(p, obj.config.constraint, arm=obj.arm) for p in laws]
    C = max((len(c) for c in cons), default=0)
    constraints = np.array([list(c) + [0.0] * (C - len(c)) for c in cons], dtype=float).reshape(len(cons), C)
    done = [p.episodes.result() for p in pending]
    metrics = np.concatenate([res.metrics for res, _ in done])
    diverged = np.concatenate([res.diverged for res, _ in done])
    env = None if done[0][1] is None else np.concatenate([e for _, e in done])
    return obj.score_metrics(metrics, diverged, constraints, env)


PROBLEM_ATTR = "scara_problem"
"""Study user attribute holding :meth:`Problem.to_dict` (what the study searches and minimises)."""


@dataclass(frozen=True)
class Problem:
    """A tuning problem, stored with the study so workers agree.

    Attributes
    ----------
    space : SearchSpace
        The search space.
    objective : ObjectiveConfig
        The objective.
    arm : ArmParams or None
        The arm tuned for (None: the thesis arm).
    """

    space: SearchSpace = field(default_factory=SearchSpace)
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    arm: ArmParams | None = None

    def build(self, *, set_constraints: bool = True) -> Objective:
        """The callable objective (computes the CDM baseline once).

        Parameters
        ----------
        set_constraints : bool
            Give the sampler the constraints (False: penalties in the values).

        Returns
        -------
        Objective
            The objective.
        """
        return Objective(self.space, self.objective, set_constraints=set_constraints, arm=self.arm)

    def to_dict(self) -> dict[str, Any]:
        """JSON form.

        Returns
        -------
        dict
            ``space``, ``objective`` and, when it is not the thesis arm, ``arm`` as its arm-file object.
        """
        out: dict[str, Any] = {"space": self.space.to_dict(), "objective": self.objective.to_dict()}
        if self.arm is not None:
            from scara_gym.armfile import arm_to_dict

            out["arm"] = arm_to_dict(self.arm)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Problem:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : Mapping
            ``space``, ``objective`` (and ``arm``).

        Returns
        -------
        Problem
            The problem these keys describe.

        Raises
        ------
        ParameterError
            If the keys are not these or a value is not accepted.
        """
        if not isinstance(data, Mapping) or not {"space", "objective"} <= set(data) <= {"space", "objective", "arm"}:
            raise ParameterError("a stored problem must be an object with keys 'space' and 'objective' (and 'arm')")
        arm = None
        if "arm" in data:
            from scara_gym.armfile import arm_from_dict

            arm = arm_from_dict(data["arm"])
        return cls(SearchSpace.from_dict(data["space"]), ObjectiveConfig.from_dict(data["objective"]), arm)


__all__ = [
    "PROBLEM_ATTR",
    "Objective",
    "PendingScores",
    "Problem",
    "gather",
]
