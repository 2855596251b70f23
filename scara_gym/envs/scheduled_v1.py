"""ScaraFuzzyIPD-v1: gain scheduling that shows what it set, moves the constants at a bounded rate, and
scores each decision against a baseline over the same interval.

What changed from v0 (``benchmarks/sched_diagnose.py`` measures why; see the CHANGELOG):

* Action (``action_mode='delta'``, the default): a rate command. The constants' log-space position p (action
  units: c = c_nominal * ratio**p, the v0 map) moves by ``max_step`` * clip(a, -1, 1) per decision and is
  clipped to [-1, 1]; p starts at 0, the nominal preset. A random policy then walks the constants instead of
  jumping them across two decades every interval. ``action_mode='absolute'`` keeps v0's p = a.
* Observation: v0's entries (see :mod:`scara_gym.envs.engine`), then the task context (goal_j / 90 deg per
  controlled joint, move end / horizon, payload [kg], as the one-shot env shows it), then p, the constants
  in effect for the interval just run (action units, one entry per action entry).
* Reward per interval, in units of the baseline's episode cost J_b (IAE + tv_weight TV over the episode of
  ``baseline``, the thesis preset by default, on the same task, noise realisation included):
  ``tracking`` = (IAE_b,k - IAE_k) / J_b, ``smoothness`` = tv_weight (TV_b,k - TV_k) / J_b over the same
  interval k; ``stability`` as in v0; ``divergence`` = -failure_penalty (default 1) once, when the kernel's
  guard trips (the episode terminates). A whole episode without failure returns 1 - J / J_b: 0 is the
  baseline, 0.2 is 20 % less cost.
* Decision interval 50 ms by default (40 decisions over the 2 s horizon, max_episode_steps = 40).

ScaraFuzzyIPD-v2 is v1 with ``bumpless=True`` by default: at each change of constants the integral state is
shifted by the change of the positional output u_PD, so the control signal does not jump
(:func:`scara_gym.envs.engine.bumpless_shift`; v1 keeps ``bumpless=False``, its behaviour unchanged).
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from scara_gym.controllers import pack_controllers
from scara_gym.kernel import JOINT_SETS, M_IAE, M_TV, S_TICK, CompiledScenarios, EpisodeBatch, Scenario, advance

from .options import ScheduledV1Options, ScheduledV2Options
from .scheduled import ScaraFuzzyIPDEnv, ScheduledCore
from .tasks import ANGLE_SCALE_DEG, GOAL_MAX_DEG, PAYLOAD_MAX_KG
from .vector import NativeVectorEnv

CACHE_MAX = 4096
"""Baseline interval costs kept per env (scenario -> per-interval IAE and TV); cleared when full."""
J_FLOOR = 1e-9
"""Smallest baseline cost a reward is divided by [deg s] (a baseline that tracks perfectly)."""


@nb.njit(cache=True)
def baseline_intervals(
    tasks: CompiledScenarios,
    b: int,
    st: np.ndarray,
    met: np.ndarray,
    record: bool,
    rec: np.ndarray,
    ctrl: np.ndarray,
    k_ticks: int,
    iae: np.ndarray,
    tv: np.ndarray,
) -> None:
    """Run slot b's episode from its loaded state with ``ctrl`` in slices of ``k_ticks``; IAE and TV per slice.

    One jitted call per reset (the kernel's per-slice metric, summed over both joints as v0's terms are).
    """
    for k in range(iae.shape[0]):
        i0 = met[0, M_IAE] + met[1, M_IAE]
        t0 = met[0, M_TV] + met[1, M_TV]
        advance(tasks, b, st, met, record, rec, ctrl, min(int(st[S_TICK]) + k_ticks, tasks.n_ticks[b]))
        iae[k] = (met[0, M_IAE] + met[1, M_IAE]) - i0
        tv[k] = (met[0, M_TV] + met[1, M_TV]) - t0


class ScheduledV1Core(ScheduledCore):
    """B slots of ScaraFuzzyIPD-v1: v0's core plus the constants' position, the context and the baseline."""

    def __init__(self, size: int, opts: ScheduledV1Options) -> None:
        super().__init__(size, opts)
        self.v1 = opts
        self.obs0 = self.obs  # v0's rows, written by the jitted step (bound in its arguments)
        controlled = [j for j in range(2) if JOINT_SETS[opts.joints][j]]
        self.controlled = controlled
        n_act = self.layout.size
        ctx_low = [-GOAL_MAX_DEG / ANGLE_SCALE_DEG] * len(controlled) + [0.0, 0.0]
        ctx_high = [GOAL_MAX_DEG / ANGLE_SCALE_DEG] * len(controlled) + [1.0, PAYLOAD_MAX_KG]
        base = self.observation_space
        low = np.concatenate([base.low, ctx_low, -np.ones(n_act)]).astype(np.float32)
        high = np.concatenate([base.high, ctx_high, np.ones(n_act)]).astype(np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.n_obs0 = base.shape[0]
        self.n_ctx = len(ctx_low)
        self.obs = np.zeros((size, low.shape[0]), dtype=np.float32)
        self.pos = np.zeros((size, n_act))
        self.base_ctrls = np.tile(pack_controllers(opts.baseline_laws), (size, 1, 1))
        self.base_batch = EpisodeBatch(size, self.tasks.n_ticks, noise=True, disturbances=True)
        self.base_iae = np.zeros((size, self.n_steps))
        self.base_tv = np.zeros((size, self.n_steps))
        self.base_J = np.ones(size)
        self.J = np.zeros(size)
        self._cache: dict[Scenario, tuple[np.ndarray, np.ndarray]] = {}

    def bumpless(self) -> bool:
        """The ``bumpless`` option (a change of constants shifts u_I so that the control signal is continuous)."""
        return bool(self.opts.bumpless)  # type: ignore[attr-defined]

    def _baseline(self, b: int, scenario: Scenario) -> None:
        """Slot b's baseline IAE and TV per decision interval on ``scenario`` (cached by scenario)."""
        hit = self._cache.get(scenario)
        if hit is None:
            bb = self.base_batch
            bb.load(b, scenario)
            iae, tv = np.zeros(self.n_steps), np.zeros(self.n_steps)
            baseline_intervals(
                bb.tasks, b, bb.state[b], bb.met[b], bb.record, bb.rec[b], self.base_ctrls[b], self.k_ticks, iae, tv
            )
            if len(self._cache) >= CACHE_MAX:
                self._cache.clear()
            hit = self._cache[scenario] = (iae, tv)
        self.base_iae[b], self.base_tv[b] = hit
        tvw = float(self.v1.tv_weight)
        self.base_J[b] = max(float(hit[0].sum() + tvw * hit[1].sum()), J_FLOOR)

    def reset_slot(
        self, b: int, rng: np.random.Generator, options: dict[str, Any] | None, observe: bool = True
    ) -> dict[str, Any]:
        """Load a task in slot b, its baseline costs and context; the constants back at the nominal."""
        info = super().reset_slot(b, rng, options, observe=False)
        if self.changed[b]:
            scenario = self.scenarios[b]
            assert scenario is not None
            self._baseline(b, scenario)
        ctx = self.contexts[b]
        row = [float(ctx[f"goal{j + 1}_deg"]) / ANGLE_SCALE_DEG for j in self.controlled]  # type: ignore[arg-type]
        row += [float(ctx["move_end_s"]) / self.tasks.horizon, float(ctx["payload_kg"])]  # type: ignore[arg-type]
        lo, hi = self.n_obs0, self.n_obs0 + self.n_ctx
        self.obs[b, lo:hi] = np.clip(row, self.observation_space.low[lo:hi], self.observation_space.high[lo:hi])
        self.pos[b] = 0.0
        self.J[b] = 0.0
        if observe:
            which = np.zeros(self.size, dtype=np.bool_)
            which[b] = True
            self.observe(which)
        info["baseline_J"] = float(self.base_J[b])
        return info

    def observe(self, which: np.ndarray) -> None:
        """Recompute the observation rows of the slots in ``which`` (v0's entries, then p; context is set at reset)."""
        super().observe(which)
        self._fill(which)

    def _fill(self, which: np.ndarray) -> None:
        self.obs[which, : self.n_obs0] = self.obs0[which]
        self.obs[which, self.n_obs0 + self.n_ctx :] = self.pos[which]

    def step(self, actions: np.ndarray, active: np.ndarray) -> None:
        """One decision interval of the active slots: move p, run, rescore against the baseline, observe."""
        a = np.clip(actions, -1.0, 1.0)
        if self.v1.action_mode == "delta":
            target = np.clip(self.pos + self.v1.max_step * a, -1.0, 1.0)
        else:
            target = a
        run = self.stable_actions(target, active)
        self.pos[active] = run[active]  # projection handling moves p to the constants actually run
        k = np.minimum(self.steps, self.n_steps - 1)  # the interval about to run, per slot
        self.run_interval(run, active)
        rows = np.flatnonzero(active)
        kb = k[rows]
        terms = self.term_values
        iae, tv_cost = -terms[rows, 0], -terms[rows, 1]  # v0's terms: -IAE, -tv_weight TV of the interval
        jb = self.base_J[rows]
        tvw = float(self.v1.tv_weight)
        self.J[rows] += iae + tv_cost
        terms[rows, 0] = (self.base_iae[rows, kb] - iae) / jb
        terms[rows, 1] = (tvw * self.base_tv[rows, kb] - tv_cost) / jb
        skipped = self.skip[rows]  # an infeasible action under termination handling: nothing ran
        terms[rows, 0] = np.where(skipped, 0.0, terms[rows, 0])
        terms[rows, 1] = np.where(skipped, 0.0, terms[rows, 1])
        terms[rows, 2] = np.where(skipped, -float(self.v1.failure_penalty), terms[rows, 2])
        terms[rows, 3] = np.where(self.diverged[rows], -float(self.v1.failure_penalty), 0.0)
        self.reward[rows] = terms[rows].sum(axis=1)
        self._fill(active)

    def slot_info(self, b: int) -> dict[str, Any]:
        """v0's step info plus the constants in effect (p), the episode's cost so far and the baseline's."""
        out = super().slot_info(b)
        out.update({"position": self.pos[b].copy(), "J": float(self.J[b]), "baseline_J": float(self.base_J[b])})
        return out

    def step_info(self) -> dict[str, Any]:
        """The batched info of the last step."""
        out = super().step_info()
        out.update({"position": self.pos.copy(), "J": self.J.copy(), "baseline_J": self.base_J.copy()})
        return out


class ScaraFuzzyIPDV1Env(ScaraFuzzyIPDEnv):
    """ScaraFuzzyIPD-v1 (see the module docstring); options :class:`~scara_gym.envs.options.ScheduledV1Options`."""

    options_class = ScheduledV1Options
    core_class = ScheduledV1Core
    _core: ScheduledV1Core

    def constants(self) -> dict[str, dict[str, float]]:
        """The constants in effect (the last step's, or the nominal after reset), per controlled joint."""
        return self._core.layout.constants(self._core.layout.to_ctrl(self._core.pos[0]))


class ScaraFuzzyIPDV1VectorEnv(NativeVectorEnv):
    """ScaraFuzzyIPD-v1 as a native vector env (options: :class:`~scara_gym.envs.options.ScheduledV1Options`)."""

    options_class = ScheduledV1Options
    core_class = ScheduledV1Core
    core: ScheduledV1Core

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **options: Any,
    ) -> None:
        super().__init__(num_envs, max_episode_steps, render_mode, autoreset_mode, **options)
        self.metadata["render_fps"] = round(1.0 / self.core.opts.decision_interval)  # type: ignore[attr-defined]


class ScaraFuzzyIPDV2Env(ScaraFuzzyIPDV1Env):
    """ScaraFuzzyIPD-v2: v1 with bumpless switching by default (:class:`~scara_gym.envs.options.ScheduledV2Options`)."""

    options_class = ScheduledV2Options


class ScaraFuzzyIPDV2VectorEnv(ScaraFuzzyIPDV1VectorEnv):
    """ScaraFuzzyIPD-v2 as a native vector env (options: :class:`~scara_gym.envs.options.ScheduledV2Options`)."""

    options_class = ScheduledV2Options


__all__ = [
    "ScaraFuzzyIPDV1Env",
    "ScaraFuzzyIPDV1VectorEnv",
    "ScaraFuzzyIPDV2Env",
    "ScaraFuzzyIPDV2VectorEnv",
    "ScheduledV1Core",
]
