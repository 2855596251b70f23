"""ScaraFuzzyIPDSchedule: a gain scheduler that moves the constants at a bounded rate, sees them and the task,
and is scored against a baseline over the same interval.

The env's documentation (Gymnasium's sections, rendered as its page of the docs site) is the docstring of
:class:`ScaraFuzzyIPDScheduleV1Env`, the latest version (``ScaraFuzzyIPDSchedule-v1``).
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
from gymnasium import spaces

from scara_gym.controllers import pack_controllers
from scara_gym.kernel import JOINT_SETS, M_IAE, M_TV, S_TICK, CompiledScenarios, EpisodeBatch, Scenario, advance

from .fuzzy_ipd import ScaraFuzzyIPDEnv, ScheduledCore
from .options import ScheduleV0Options, ScheduleV1Options
from .tasks import context_bounds, context_row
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


class ScheduleCore(ScheduledCore):
    """B slots of the gain scheduler: ScaraFuzzyIPD-v0's core plus the constants' position, the context and the
    baseline.

    Parameters
    ----------
    size, opts
        As :class:`~scara_gym.envs.fuzzy_ipd.ScheduledCore` (``opts`` a :class:`ScheduleV0Options`).
    """

    def __init__(self, size: int, opts: ScheduleV0Options) -> None:
        super().__init__(size, opts)
        self.v1 = opts
        self.obs0 = self.obs  # v0's rows, written by the jitted step (bound in its arguments)
        controlled = [j for j in range(2) if JOINT_SETS[opts.joints][j]]
        self.controlled = controlled
        n_act = self.layout.size
        ctx_low, ctx_high = context_bounds(len(controlled), True)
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
        """The ``bumpless`` option.

        Returns
        -------
        bool
            Whether a change of constants shifts u_I so that the control signal is continuous.
        """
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

    def _reset_more(self, b: int, info: dict[str, Any]) -> None:
        """The slot's baseline costs (a new task), its context entries, p and J back at 0, ``baseline_J`` in info."""
        if self.changed[b]:
            scenario = self.scenarios[b]
            assert scenario is not None
            self._baseline(b, scenario)
        ctx = self.contexts[b]
        row = context_row(ctx, self.controlled, self.tasks.horizon, True)
        lo, hi = self.n_obs0, self.n_obs0 + self.n_ctx
        self.obs[b, lo:hi] = np.clip(row, self.observation_space.low[lo:hi], self.observation_space.high[lo:hi])
        self.pos[b] = 0.0
        self.J[b] = 0.0
        info["baseline_J"] = float(self.base_J[b])

    def observe(self, which: np.ndarray) -> None:
        """Recompute the observation rows of some slots (v0's entries, then p; the context is set at reset).

        Parameters
        ----------
        which : ndarray
            (B,) bool: the slots.
        """
        super().observe(which)
        self._fill(which)

    def _fill(self, which: np.ndarray) -> None:
        self.obs[which, : self.n_obs0] = self.obs0[which]
        self.obs[which, self.n_obs0 + self.n_ctx :] = self.pos[which]

    def step(self, actions: np.ndarray, active: np.ndarray) -> None:
        """One decision interval of the active slots: move p, run, rescore against the baseline, observe.

        Parameters
        ----------
        actions, active
            As :meth:`ScheduledCore.step <scara_gym.envs.fuzzy_ipd.ScheduledCore.step>`.
        """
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

    def _more_info(self, b: int | None) -> dict[str, Any]:
        """The constants in effect (p), the episode's cost so far and the baseline's: of slot ``b``, or batched."""
        if b is None:
            return {"position": self.pos.copy(), "J": self.J.copy(), "baseline_J": self.base_J.copy()}
        return {"position": self.pos[b].copy(), "J": float(self.J[b]), "baseline_J": float(self.base_J[b])}


class ScaraFuzzyIPDScheduleV0Env(ScaraFuzzyIPDEnv):
    """ScaraFuzzyIPDSchedule-v0: the gain scheduler without bumpless switching.

    Its documentation is that of the latest version, :class:`ScaraFuzzyIPDScheduleV1Env`.

    Options: :class:`~scara_gym.envs.options.ScheduleV0Options`.
    """

    options_class = ScheduleV0Options
    core_class = ScheduleCore
    _core: ScheduleCore

    def constants(self) -> dict[str, dict[str, float]]:
        """The constants in effect (the last step's, or the nominal after reset), per controlled joint.

        Returns
        -------
        dict
            ``{"joint1": {"L_e": ...}}`` (:meth:`~scara_gym.envs.spaces.ActionLayout.constants`).
        """
        return self._core.layout.constants(self._core.layout.to_ctrl(self._core.pos[0]))


class ScaraFuzzyIPDScheduleV0VectorEnv(NativeVectorEnv):
    """ScaraFuzzyIPDSchedule-v0 as a native vector env (options: :class:`~.options.ScheduleV0Options`)."""

    options_class = ScheduleV0Options
    core_class = ScheduleCore
    core: ScheduleCore


class ScaraFuzzyIPDScheduleV1Env(ScaraFuzzyIPDScheduleV0Env):
    """A gain scheduler of the fuzzy I-PD: rate-limited changes of the constants, scored against a baseline.

    ## Description

    The arm, controller and tasks of ``ScaraFuzzyIPD-v0``, with a scheduler that an agent can learn: every
    decision interval (50 ms by default) the action moves the constants by at most ``max_step``, the
    observation shows the task and the constants in effect, and each interval is scored against the
    baseline controller (``baseline``, the thesis preset by default) on the same task over the same
    interval. A change of constants is bumpless by default: the integral state u_I is shifted by the change
    of the positional output u_PD = H_PD F_PD(K3 y, K4 Dy) at the last tick's y and Dy
    (:func:`scara_gym.envs.engine.bumpless_shift`), so the control signal does not jump.

    ## Action Space

    ``Box(-1, 1, (n,), float32)``, the entries of ``ScaraFuzzyIPD-v0`` (n = 12 for both joints). With
    ``action_mode='delta'`` (the default) the action is a rate command: the constants' log-space position p
    (c = c_nominal * ratio**p) moves by ``max_step`` x clip(a, -1, 1) per decision (``max_step`` 0.1) and is
    clipped to [-1, 1], from p = 0 (the nominal preset) at reset. With ``action_mode='absolute'``, p = a.

    ## Observation Space

    ``Box(float32)`` of 32 entries for both joints (18 + 2 x 6 for one joint, more with ``tune_gains``):
    the 16 of ``ScaraFuzzyIPD-v0``, then the task, then p, the constants in effect over the interval just run.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0-13 | the joints' entries of ``ScaraFuzzyIPD-v0`` (its entries 0-13) | -100 | 100 | as there |
    | 14-15 | progress of the episode and of the move | 0 | 1 | - |
    | 16 | goal of joint 1 / 90 | -2 | 2 | deg / 90 |
    | 17 | goal of joint 2 / 90 | -2 | 2 | deg / 90 |
    | 18 | move end / horizon | 0 | 1 | - |
    | 19 | payload | 0 | 5 | kg |
    | 20-31 | p of each action entry (joint 1: L_e, L_De, L_y, L_Dy, H_I, H_PD; then joint 2) | -1 | 1 | action units |

    ## Rewards

    In units of the baseline's episode cost J_b (IAE + tv_weight TV of ``baseline`` over the whole episode of
    the same task, noise realisation included), over interval k, in ``info["reward_terms"]``:

    - ``tracking`` = (IAE_b,k - IAE_k) / J_b;
    - ``smoothness`` = tv_weight (TV_b,k - TV_k) / J_b;
    - ``stability`` as in ``ScaraFuzzyIPD-v0``;
    - ``divergence`` = -``failure_penalty`` (default 1) once, when the divergence guard trips.

    An episode without failure returns 1 - J / J_b: 0 is the baseline, 0.2 is 20 % less cost.

    ## Starting State

    As ``ScaraFuzzyIPD-v0``: a task drawn from ``np_random`` (or ``options={"scenario": ...}``), the arm at
    rest at 0 deg, p = 0. The baseline's interval costs on the task are computed at reset (cached by task).

    ## Episode End

    - Termination: the divergence guard trips, or an infeasible action under
      ``stability_handling='termination'``.
    - Truncation: ``max_episode_steps`` = horizon / decision_interval = 40 (2 s over 50 ms).

    ## Arguments

    ```python
    import gymnasium as gym
    import scara_gym

    env = gym.make(
        "ScaraFuzzyIPDSchedule-v1", payload=(0.0, 1.0), goal_deg=(20.0, 120.0),
        max_step=0.05,
    )
    ```

    Options: :class:`~scara_gym.envs.options.ScheduleV1Options` (those of ``ScaraFuzzyIPD-v0`` plus
    ``action_mode``, ``max_step``, ``baseline``, ``bumpless``).

    ## Version History

    - v1: ``bumpless=True`` by default (the only difference from v0). Formerly ``ScaraFuzzyIPD-v2``, an id
      that still works with a ``DeprecationWarning``.
    - v0: initial version, without bumpless switching. Formerly ``ScaraFuzzyIPD-v1`` (deprecated alias).
    """

    options_class = ScheduleV1Options


class ScaraFuzzyIPDScheduleV1VectorEnv(ScaraFuzzyIPDScheduleV0VectorEnv):
    """ScaraFuzzyIPDSchedule-v1 as a native vector env (options: :class:`~.options.ScheduleV1Options`)."""

    options_class = ScheduleV1Options


# the former names (ScaraFuzzyIPDSchedule-v0 and -v1 were ScaraFuzzyIPD-v1 and -v2)
ScaraFuzzyIPDV1Env = ScaraFuzzyIPDScheduleV0Env
ScaraFuzzyIPDV1VectorEnv = ScaraFuzzyIPDScheduleV0VectorEnv
ScaraFuzzyIPDV2Env = ScaraFuzzyIPDScheduleV1Env
ScaraFuzzyIPDV2VectorEnv = ScaraFuzzyIPDScheduleV1VectorEnv
ScheduledV1Core = ScheduleCore


__all__ = [
    "ScaraFuzzyIPDScheduleV0Env",
    "ScaraFuzzyIPDScheduleV0VectorEnv",
    "ScaraFuzzyIPDScheduleV1Env",
    "ScaraFuzzyIPDScheduleV1VectorEnv",
    "ScheduleCore",
]
