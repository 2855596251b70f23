"""ScaraFuzzyIPDTune-v0: one-shot gain proposal; reset shows the task, one step runs the whole episode.

The env's documentation (Gymnasium's sections, rendered as its page of the docs site) is the docstring of
:class:`ScaraFuzzyIPDTuneEnv`; :class:`ScaraFuzzyIPDTuneVectorEnv` is its native vector form.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from scara_gym.controllers import pack_controllers
from scara_gym.dynamics import PLANTS
from scara_gym.kernel import JOINT_SETS, N_METRICS, S_DIV, STATE_N
from scara_gym.metrics import KERNEL_METRICS

from . import engine
from .base import RENDER_MODES, CoreBase, SingleEnv
from .options import OneShotOptions
from .tasks import context_bounds, context_row
from .vector import NativeVectorEnv

CACHE_MAX = 65536
"""Baseline results kept per env (scenario -> metrics); the cache is cleared when full."""


class OneShotCore(CoreBase):
    """B slots of the one-shot env.

    Parameters
    ----------
    size, opts
        As :class:`CoreBase <scara_gym.envs.base.CoreBase>` (``opts`` a :class:`OneShotOptions`).
    """

    terms = engine.ONESHOT_TERMS
    n_steps = 1

    def __init__(self, size: int, opts: OneShotOptions) -> None:
        super().__init__(size, opts)
        controlled = tuple(j for j in range(2) if JOINT_SETS[opts.joints][j])
        self.controlled = controlled
        low, high = context_bounds(len(controlled), opts.payload_observable)
        low += [0.0] * len(PLANTS)
        high += [1.0] * len(PLANTS)
        self.observation_space = spaces.Box(
            np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32
        )
        self.action_space = self.layout.space()
        self.obs = np.zeros((size, len(low)), dtype=np.float32)
        self.base_ctrl = pack_controllers(opts.baseline_laws)
        self.base_state = np.zeros((size, STATE_N))
        self.base_met = np.zeros((size, 2, N_METRICS))
        self.base_J = np.zeros(size)
        self.base_div = np.zeros(size, dtype=np.bool_)
        self.need_base = np.zeros(size, dtype=np.bool_)
        self.J = np.zeros(size)
        self._no_steps_left = np.zeros(size, dtype=np.int64)
        self._const_idx = np.array([self.layout.packed_index(f) for f in self.layout.fields])
        self._cache: dict[Any, tuple[np.ndarray, float, bool]] = {}
        self.bind_arrays()

    def env_arrays(self) -> engine.OneShotArrays:
        """The one-shot env's own arrays for its jitted step.

        Returns
        -------
        OneShotArrays
            The baseline and episode state of the B slots.
        """
        return engine.OneShotArrays(
            self.need_base, self.base_ctrl, self.init_state, self.base_state, self.base_met, self.base_J, self.J
        )

    def reset_slot(
        self, b: int, rng: np.random.Generator, options: dict[str, Any] | None, observe: bool = True
    ) -> dict[str, Any]:
        """Load a task in a slot, look up its baseline and set its observation.

        Parameters
        ----------
        b, rng, options, observe
            As :meth:`~scara_gym.envs.fuzzy_ipd.ScheduledCore.reset_slot`; ``observe`` is moot here (the observation
            is always set).

        Returns
        -------
        dict
            The reset's info, the task's context (:meth:`~scara_gym.envs.base.CoreBase.reset_info`).

        Raises
        ------
        ParameterError
            As :meth:`CoreBase.load <scara_gym.envs.base.CoreBase.load>`.
        """
        scenario = self.load(b, rng, options)
        if self.changed[b]:  # else the slot's baseline entries and observation are this scenario's already
            hit = self._cache.get(scenario)
            self.need_base[b] = hit is None
            if hit is not None:
                self.base_met[b], self.base_J[b], self.base_div[b] = hit
            ctx = self.contexts[b]
            row = context_row(ctx, self.controlled, self.tasks.horizon, self.tasks.payload_observable)
            row += [float(ctx["plant"] == p) for p in PLANTS]
            self.obs[b] = np.clip(
                np.array(row, dtype=np.float32), self.observation_space.low, self.observation_space.high
            )
        return self.reset_info(b)

    def step(self, actions: np.ndarray, active: np.ndarray) -> None:
        """Run the whole episode of every active slot.

        Parameters
        ----------
        actions, active
            As :meth:`~scara_gym.envs.fuzzy_ipd.ScheduledCore.step`.
        """
        run = self.apply_stability(actions, active, self._no_steps_left)
        step = engine.oneshot_step_parallel if self.size > 1 else engine.oneshot_step
        step(self.arrays, run, active)
        for b in np.flatnonzero(active & self.need_base):
            self.base_div[b] = self.base_state[b, S_DIV] >= 0.0
            if len(self._cache) >= CACHE_MAX:
                self._cache.clear()
            self._cache[self.scenarios[b]] = (self.base_met[b].copy(), float(self.base_J[b]), bool(self.base_div[b]))
            self.need_base[b] = False

    def terminated(self) -> np.ndarray:
        """Which slots ended: all, one step being the episode.

        Returns
        -------
        ndarray
            (B,) bool: always True after the step.
        """
        return np.ones(self.size, dtype=np.bool_)

    def _metric_tree(self, met: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
        return {f"joint{j + 1}": {m: met[:, j, k] for k, m in enumerate(KERNEL_METRICS)} for j in self.controlled}

    def _slot_metrics(self, met: np.ndarray) -> dict[str, dict[str, float]]:
        return {f"joint{j + 1}": dict(zip(KERNEL_METRICS, met[j].tolist(), strict=True)) for j in self.controlled}

    def slot_info(self, b: int) -> dict[str, Any]:
        """The info of slot ``b`` after its episode (``index_tree(step_info(), b)``, built faster).

        Parameters
        ----------
        b : int
            The slot (0 to B - 1), as :meth:`~scara_gym.envs.fuzzy_ipd.ScheduledCore.slot_info` takes it.

        Returns
        -------
        dict
            Its reward terms, metrics, the baseline's and stability entries.
        """
        ctrl = self.ctrls[b]
        idx = self._const_idx
        out: dict[str, Any] = {
            "reward_terms": dict(zip(self.terms, self.term_values[b].tolist(), strict=True)),
            "J": float(self.J[b]),
            "J_baseline": float(self.base_J[b]),
            "diverged": bool(self.diverged[b]),
            "baseline_diverged": bool(self.base_div[b]),
            "metrics": self._slot_metrics(self.batch.met[b]),
            "baseline_metrics": self._slot_metrics(self.base_met[b]),
            "constants": {
                f"joint{j + 1}": dict(zip(self.layout.fields, ctrl[j, idx].tolist(), strict=True))
                for j in self.controlled
            },
        }
        out.update(self.slot_stability_info(b))
        return out

    def step_info(self) -> dict[str, Any]:
        """The batched info of the episodes just run.

        Returns
        -------
        dict
            The entries of :meth:`slot_info` as arrays over the B slots.
        """
        consts = {
            f"joint{j + 1}": {f: self.ctrls[:, j, self.layout.packed_index(f)] for f in self.layout.fields}
            for j in self.controlled
        }
        out: dict[str, Any] = {
            "reward_terms": self.terms_info(),
            "J": self.J,
            "J_baseline": self.base_J,
            "diverged": self.diverged,
            "baseline_diverged": self.base_div,
            "metrics": self._metric_tree(self.batch.met),
            "baseline_metrics": self._metric_tree(self.base_met),
            "constants": consts,
        }
        out.update(self.stability_info())
        return out


class ScaraFuzzyIPDTuneEnv(SingleEnv[OneShotCore]):
    """One-shot proposal of the fuzzy I-PD constants for a task: a contextual gain-tuning benchmark.

    ## Description

    ``reset`` draws a task (payload, goals, move duration, plant, ...) and shows it; the one step proposes
    the fuzzy constants for that task, runs the whole episode (2 s, 2,000 control ticks) in the kernel with
    them held, and scores the result against a baseline controller on the same task. This is what an
    Optuna study does for one fixed task set, made contextual: an agent learns constants per task.

    ## Action Space

    As ``ScaraFuzzyIPD-v0``: ``Box(-1, 1, (n,), float32)``, per controlled joint L_e, L_De, L_y, L_Dy, H_I,
    H_PD (then K1..K4 with ``tune_gains``), c = c_nominal * ratio**a; n = 12 for both joints. Held for the
    whole episode.

    ## Observation Space

    ``Box(float32)``, the task context: 7 entries for both joints with ``payload_observable`` (the default).

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | goal of joint 1 / 90 | -2 | 2 | deg / 90 |
    | 1 | goal of joint 2 / 90 | -2 | 2 | deg / 90 |
    | 2 | move end / horizon | 0 | 1 | - |
    | 3 | payload (only with ``payload_observable``) | 0 | 5 | kg |
    | 4 | plant is nonlinear | 0 | 1 | one-hot |
    | 5 | plant is linear | 0 | 1 | one-hot |
    | 6 | plant is decoupled | 0 | 1 | one-hot |

    ## Rewards

    The sum of ``info["reward_terms"]``:

    - ``performance`` = log(J_baseline / J), J = IAE + ``tv_weight`` TV summed over the controlled joints,
      J_baseline the same cost of ``baseline`` (the thesis' CDM I-PD by default) on the same task, computed
      in the same call (cached by task): 0 is the baseline, log 2 half its cost;
    - ``stability`` = -``stability_penalty`` x the violation of ``stability`` ('thesis' by default: the
      thesis' published condition) under ``stability_handling='penalty'``;
    - ``divergence`` = -``failure_penalty`` if the divergence guard trips (``performance`` is then 0).

    ``info`` holds the metrics, the baseline's metrics, J, J_baseline, the constants run and the stability
    figures.

    ## Starting State

    A task drawn from the env's ``np_random`` at ``reset`` (or ``options={"scenario": Scenario(...)}``); the
    arm at rest at 0 deg.

    ## Episode End

    Every episode is one step: ``terminated=True``. A step after it raises ``gymnasium.error.ResetNeeded``.

    ## Arguments

    ```python
    import gymnasium as gym
    import scara_gym

    env = gym.make(
        "ScaraFuzzyIPDTune-v0", payload=(0.0, 1.0), goal_deg=(20.0, 120.0),
        stability="thesis", stability_handling="projection",
    )
    ```

    Options: :class:`~scara_gym.envs.options.OneShotOptions` (the common options plus ``payload_observable``
    and ``baseline``).

    ## Version History

    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 4}
    options_class = OneShotOptions
    core_class = OneShotCore

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Run one whole episode with the proposed constants (Gymnasium's ``step``).

        Parameters
        ----------
        action
            As :meth:`ScaraFuzzyIPDEnv.step <scara_gym.envs.fuzzy_ipd.ScaraFuzzyIPDEnv.step>`.

        Returns
        -------
        observation, reward, terminated, truncated, info
            As :meth:`ScaraFuzzyIPDEnv.step <scara_gym.envs.fuzzy_ipd.ScaraFuzzyIPDEnv.step>`, but ``terminated`` is
            always True (one step is the episode) and ``info`` holds the episode's reward terms, metrics, the
            baseline's and stability entries.

        Raises
        ------
        ResetNeeded, ParameterError
            As :meth:`ScaraFuzzyIPDEnv.step <scara_gym.envs.fuzzy_ipd.ScaraFuzzyIPDEnv.step>`.
        """
        if self._needs_reset:
            raise self._reset_needed("the one-shot episode is over: call reset()")
        return self._advance(action)


class ScaraFuzzyIPDTuneVectorEnv(NativeVectorEnv):
    """ScaraFuzzyIPDTune-v0 as a native vector env (options: :class:`~scara_gym.envs.options.OneShotOptions`)."""

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    options_class = OneShotOptions
    core_class = OneShotCore
    core: OneShotCore


__all__ = ["CACHE_MAX", "OneShotCore", "ScaraFuzzyIPDTuneEnv", "ScaraFuzzyIPDTuneVectorEnv"]
