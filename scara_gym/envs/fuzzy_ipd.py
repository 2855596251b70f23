"""ScaraFuzzyIPD-v0: the fuzzy I-PD's constants of each decision interval are the action.

The env's documentation (Gymnasium's sections, rendered as its page of the docs site) is the docstring of
:class:`ScaraFuzzyIPDEnv`; :class:`ScaraFuzzyIPDVectorEnv` is its native vector form.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from scara_gym.kernel import JOINT_SETS, S_TICK
from scara_gym.params import SAMPLE_TIME

from . import engine
from .base import CoreBase, SingleEnv
from .options import ScheduledOptions
from .vector import NativeVectorEnv


class ScheduledCore(CoreBase):
    """B slots of the scheduled env.

    Parameters
    ----------
    size, opts
        As :class:`~scara_gym.envs.base.CoreBase` (``opts`` a :class:`ScheduledOptions`).
    """

    terms = engine.SCHEDULED_TERMS

    def __init__(self, size: int, opts: ScheduledOptions) -> None:
        super().__init__(size, opts)
        self.k_ticks = opts.interval_ticks
        self.n_steps = opts.n_steps
        nj = sum(JOINT_SETS[opts.joints])
        self.obs_dim = len(engine.JOINT_FEATURES) * nj + 2
        low = np.full(self.obs_dim, -engine.OBS_BOUND, dtype=np.float32)
        high = np.full(self.obs_dim, engine.OBS_BOUND, dtype=np.float32)
        low[-2:], high[-2:] = 0.0, 1.0
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = self.layout.space()
        self.obs = np.zeros((size, self.obs_dim), dtype=np.float32)
        self.move_end = np.ones(size)
        self.steps = np.zeros(size, dtype=np.int64)
        self.steps_left = np.zeros(size, dtype=np.int64)
        self.bind_arrays()

    def env_arrays(self) -> engine.ScheduledArrays:
        """The scheduled env's own arrays for its jitted step.

        Returns
        -------
        ScheduledArrays
            Decision interval, steps, move ends, observations and the bumpless state of the B slots.
        """
        self.y_prev2 = getattr(self, "y_prev2", None)
        if self.y_prev2 is None:
            self.y_prev2 = np.zeros((self.size, 2))
        return engine.ScheduledArrays(
            self.k_ticks, self.n_steps, self.move_end, self.steps, self.obs, self.bumpless(), self.y_prev2
        )

    def bumpless(self) -> bool:
        """Whether a change of constants is bumpless (:func:`~scara_gym.envs.engine.bumpless_shift`).

        Returns
        -------
        bool
            False: never on this env.
        """
        return False

    def reset_slot(
        self, b: int, rng: np.random.Generator, options: dict[str, Any] | None, observe: bool = True
    ) -> dict[str, Any]:
        """Load a task in a slot and observe it.

        Parameters
        ----------
        b, rng, options
            As :meth:`~scara_gym.envs.base.CoreBase.load`.
        observe : bool
            Compute the slot's observation now (False: the caller calls :meth:`observe` for several slots).

        Returns
        -------
        dict
            The reset's info (the task's context).

        Raises
        ------
        ParameterError
            Naming an unknown reset option, or a scenario that does not fit the env.
        """
        self.load(b, rng, options)
        self.move_end[b] = self.contexts[b]["move_end_s"]
        self.steps[b] = 0
        info = self.reset_info(b)
        self._reset_more(b, info)
        if observe:
            which = np.zeros(self.size, dtype=np.bool_)
            which[b] = True
            self.observe(which)
        return info

    def _reset_more(self, b: int, info: dict[str, Any]) -> None:
        """What a subclass adds to a slot's reset before it is observed (``info``: the reset's info, in place)."""

    def observe(self, which: np.ndarray) -> None:
        """Recompute the observation rows of some slots.

        Parameters
        ----------
        which : ndarray
            (B,) bool: the slots.
        """
        engine.observe_all(self.arrays, which)

    def step(self, actions: np.ndarray, active: np.ndarray) -> None:
        """Run one decision interval of the active slots.

        Parameters
        ----------
        actions : ndarray
            Validated actions, shape (B, size).
        active : ndarray
            (B,) bool: the slots that step.
        """
        self.run_interval(self.stable_actions(actions, active), active)

    def stable_actions(self, actions: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The actions to run after stability handling.

        Parameters
        ----------
        actions, active
            As :meth:`step`.

        Returns
        -------
        ndarray
            The actions to run (the actions themselves with ``stability="none"``).
        """
        if not self.constraint.active:
            return actions
        np.subtract(self.n_steps - 1, self.steps, out=self.steps_left)
        return self.apply_stability(actions, active, self.steps_left)

    def run_interval(self, run: np.ndarray, active: np.ndarray) -> None:
        """Run one decision interval of the active slots in the kernel.

        Parameters
        ----------
        run : ndarray
            The (absolute) actions to run, shape (B, size).
        active : ndarray
            (B,) bool: the slots that step.
        """
        step = engine.scheduled_step_parallel if self.size > 1 else engine.scheduled_step
        step(self.arrays, run, active)

    def terminated(self) -> np.ndarray:
        """Which slots ended.

        Returns
        -------
        ndarray
            (B,) bool: divergence, or an infeasible action under termination handling.
        """
        return self.diverged | self.skip

    def slot_info(self, b: int) -> dict[str, Any]:
        """A slot's info of the last step (the same as ``index_tree(step_info(), b)``, built faster).

        Parameters
        ----------
        b
            As :meth:`~scara_gym.envs.base.CoreBase.reset_info`.

        Returns
        -------
        dict
            Its reward terms, tick, time [s], divergence flag and stability entries.
        """
        tick = int(self.batch.state[b, S_TICK])
        out: dict[str, Any] = {
            "reward_terms": dict(zip(self.terms, self.term_values[b].tolist(), strict=True)),
            "tick": tick,
            "time_s": tick * SAMPLE_TIME,
            "diverged": bool(self.diverged[b]),
        }
        if self.constraint.active:
            out.update(self.slot_stability_info(b))
        out.update(self._more_info(b))
        return out

    def _more_info(self, b: int | None) -> dict[str, Any]:
        """The info entries a subclass adds after the stability entries: of slot ``b``, or batched (None)."""
        return {}

    def step_info(self) -> dict[str, Any]:
        """The batched info of the last step.

        Returns
        -------
        dict
            As :meth:`slot_info`, with arrays over the B slots.
        """
        ticks = self.batch.state[:, S_TICK].astype(np.int64)
        out: dict[str, Any] = {
            "reward_terms": self.terms_info(),
            "tick": ticks,
            "time_s": ticks * SAMPLE_TIME,
            "diverged": self.diverged,
        }
        out.update(self.stability_info())
        out.update(self._more_info(None))
        return out


class ScaraFuzzyIPDEnv(SingleEnv[ScheduledCore]):
    """Gain scheduling of the thesis fuzzy I-PD on the direct-drive SCARA arm, one decision per 20 ms.

    ## Description

    The two-link arm of the thesis (:data:`scara_gym.params.THESIS_ARM`) follows a cubic move of each joint
    from 0 deg to its goal under the Mamdani fuzzy I-PD controller, at a 1 ms control period. Each step sets
    the fuzzy constants (and, with ``tune_gains``, the gains K1..K4) of the controlled joints for the next
    decision interval (``decision_interval``, 20 ms = 20 control ticks by default) and runs the closed loop
    over it in the jitted kernel. The agent schedules the controller's constants during the move; the
    controller, not the agent, closes the loop at 1 kHz.

    ## Action Space

    ``Box(-1, 1, (n,), float32)``: per controlled joint the fuzzy constants L_e, L_De, L_y, L_Dy, H_I, H_PD
    (then K1, K2, K3, K4 with ``tune_gains``), each set to c = c_nominal * ratio**a around the nominal
    preset (``preset``, the thesis constants by default; ``ratio`` 10). n = 12 for both joints (6 for one,
    20 with the gains). Finite actions outside [-1, 1] are clipped; NaN, inf and wrong shapes raise
    ``ValueError``.

    ## Observation Space

    ``Box(float32)`` of 16 entries for both joints (9 for one joint): seven per controlled joint j, measured
    at the decision instant t = nT, then the progress of the episode and of the move. Every entry is clipped
    to +-100.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | reference r_1 / 90 | -100 | 100 | deg / 90 |
    | 1 | position q_1 / 90 | -100 | 100 | deg / 90 |
    | 2 | error e_1 = r_1 - q_1, / 10 | -100 | 100 | deg / 10 |
    | 3 | error rate r_1' - q_1', / 100 | -100 | 100 | (deg/s) / 100 |
    | 4 | velocity q_1' / 100 | -100 | 100 | (deg/s) / 100 |
    | 5 | last control signal v_1(n-1) / 8 | -100 | 100 | V / 8 |
    | 6 | integral state u_I,1(n-1) / 8 | -100 | 100 | V / 8 |
    | 7-13 | the same for joint 2 | -100 | 100 | as 0-6 |
    | 14 | episode progress n / N | 0 | 1 | - |
    | 15 | move progress min(t / t_move_end, 1) | 0 | 1 | - |

    ## Rewards

    The reward is the sum of the terms in ``info["reward_terms"]`` (they sum to it exactly):

    - ``tracking`` = -sum over joints of the IAE over the interval [deg s];
    - ``smoothness`` = -``tv_weight`` x the total variation of the control signal over the interval
      [``tv_weight`` in deg s / V, default 0.1];
    - ``stability`` = -``stability_penalty`` x the violation of the stability test ``stability`` ('none' by
      default, then always 0) under ``stability_handling='penalty'``;
    - ``divergence`` = -``failure_penalty`` x the intervals left (this one included) when the kernel's
      divergence guard trips.

    An episode without failure returns -J, J = IAE + tv_weight TV summed over the joints.

    ## Starting State

    ``reset`` draws a task from the env's ``np_random`` (payload, goals, move duration, parameter
    perturbations, noise, plant, each a number or a (lo, hi) range option) and puts the arm at rest at 0 deg
    with the controller's memory cleared. ``reset(options={"scenario": Scenario(...)})`` runs a given
    :class:`~scara_gym.kernel.Scenario` instead (same joints and horizon).

    ## Episode End

    - Termination: the kernel's divergence guard trips, or an infeasible action under
      ``stability_handling='termination'``.
    - Truncation: the TimeLimit of the registration, ``max_episode_steps`` = horizon / decision_interval = 100
      (pass ``max_episode_steps`` to ``gym.make`` when changing either). Stepping past the horizon raises
      ``gymnasium.error.ResetNeeded``.

    ## Arguments

    ```python
    import gymnasium as gym
    import scara_gym

    env = gym.make(
        "ScaraFuzzyIPD-v0", payload=(0.0, 0.8), goal_deg=(-90.0, 90.0),
        render_mode="rgb_array",
    )
    vec = gym.make_vec(
        "ScaraFuzzyIPD-v0", num_envs=64, vectorization_mode="vector_entry_point"
    )
    ```

    Options: :class:`~scara_gym.envs.options.ScheduledOptions` (an out-of-range value raises
    :class:`~scara_gym.errors.ParameterError` at ``make``, naming the option and its range). Render modes
    ``rgb_array`` (top view of the arm, the reference pose as a ghost, the control signals) and ``human``.

    ## Version History

    - v0: initial version.
    """

    options_class = ScheduledOptions
    core_class = ScheduledCore

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        super().__init__(render_mode, **options)
        self.metadata = {**type(self).metadata, "render_fps": round(1.0 / self._core.opts.decision_interval)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Run one decision interval (Gymnasium's ``step``).

        Parameters
        ----------
        action : ndarray
            The action, shape (size,) in [-1, 1] (entries beyond act as -1 or 1).

        Returns
        -------
        observation : ndarray
            The next observation.
        reward : float
            The step's reward.
        terminated : bool
            Divergence, or an infeasible action under termination handling.
        truncated : bool
            Always False (TimeLimit truncates).
        info : dict
            The step's reward terms, tick, time [s], divergence flag and stability entries.

        Raises
        ------
        ResetNeeded
            Before the first reset or after the episode ended.
        ParameterError
            If the action has the wrong shape or non-finite entries.
        """
        core = self._core
        if self._needs_reset:
            raise self._reset_needed("the episode is over (terminated): call reset()")
        if core.steps[0] >= core.n_steps:
            raise ResetNeeded(
                f"the episode is at its horizon ({core.n_steps} decision intervals): call reset(); "
                f"when changing horizon or decision_interval, pass max_episode_steps={core.n_steps} "
                "to gym.make so that TimeLimit truncates there"
            )
        return self._advance(action)

    def constants(self) -> dict[str, dict[str, float]]:
        """The constants the last step ran with, per controlled joint.

        Returns
        -------
        dict
            ``{"joint1": {"L_e": ...}}`` (:meth:`~scara_gym.envs.spaces.ActionLayout.constants`).
        """
        return self._core.layout.constants(self._core.ctrls[0])


class ScaraFuzzyIPDVectorEnv(NativeVectorEnv):
    """ScaraFuzzyIPD-v0 as a native vector env (options: :class:`~scara_gym.envs.options.ScheduledOptions`)."""

    options_class = ScheduledOptions
    core_class = ScheduledCore
    core: ScheduledCore


__all__ = ["ScaraFuzzyIPDEnv", "ScaraFuzzyIPDVectorEnv", "ScheduledCore"]
