"""What both envs share: B episode slots on one EpisodeBatch, task loading, stability handling, frames.

A core holds B slots (B = 1 for a single env, n for the native vector env); the env classes only add
Gymnasium's API around it, so every figure a single env returns is computed by the same code as the vector
env's.
"""

from __future__ import annotations

from typing import Any, ClassVar, Generic, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded

from scara_gym.errors import ParameterError
from scara_gym.kernel import S_TICK, S_VP, STATE_N, EpisodeBatch, Scenario
from scara_gym.params import DEG, THESIS_ARM

from . import engine
from .options import CommonOptions, parse_options
from .render import FRAME_SIZE, HumanViewer, draw_frame
from .spaces import laws_from_ctrl
from .tasks import task_context

RENDER_MODES = ("human", "rgb_array")
RESET_OPTIONS = ("scenario",)
"""Accepted keys of reset(options=...): 'scenario', a kernel.Scenario to run instead of a drawn task."""


class CoreBase:
    """Slots, their scenarios, the controller arrays and the stability bookkeeping of B sub-envs.

    Parameters
    ----------
    size : int
        The number of slots B, >= 1.
    opts : CommonOptions
        The env's validated options.

    Raises
    ------
    ParameterError
        If the stability mode is unavailable or the nominal constants fail it.
    """

    terms: tuple[str, ...] = ()

    def __init__(self, size: int, opts: CommonOptions) -> None:
        self.size = size
        self.opts = opts
        self.tasks = opts.tasks
        self.layout = opts.layout
        self.constraint = opts.constraint()
        # noise and disturbance buffers always: a reset option's scenario may have either (zeros add nothing)
        self.batch = EpisodeBatch(size, self.tasks.n_ticks, noise=True, disturbances=True)
        self.nominal = self.layout.nominal
        self.amap = self.layout.amap
        self.ctrls = np.tile(self.nominal, (size, 1, 1))
        self.par = np.array([float(self.layout.ratio), float(opts.tv_weight), float(opts.failure_penalty)])
        self.stab_term = np.zeros(size)
        self.skip = np.zeros(size, dtype=np.bool_)
        self.violation = np.zeros(size)
        self.stab_values = np.zeros((size, self.constraint.n_values))
        self.proj_scale = np.ones(size)
        self.term_values = np.zeros((size, len(self.terms)))
        self.reward = np.zeros(size)
        self.diverged = np.zeros(size, dtype=np.bool_)
        self.scenarios: list[Scenario | None] = [None] * size
        self.contexts: list[dict[str, Any]] = [{} for _ in range(size)]
        self.changed = np.ones(size, dtype=np.bool_)  # whether the last load put a new scenario in the slot
        self.init_state = np.zeros((size, STATE_N))  # each slot's state right after EpisodeBatch.load

    def env_arrays(self) -> engine.ScheduledArrays | engine.OneShotArrays:
        """The env's own arrays for its jitted step (each core says which).

        Returns
        -------
        ScheduledArrays or OneShotArrays
            The arrays of :mod:`scara_gym.envs.engine` this core's step reads and writes.
        """
        raise NotImplementedError

    def bind_arrays(self) -> None:
        """Build ``arrays``, the one :class:`~scara_gym.envs.engine.SlotArrays` struct the jitted steps take.

        Called once at the end of a core's constructor (and after unpickling: the struct itself does not
        pickle); every array in it is only ever written in place, so it stays bound.
        """
        self.arrays = engine.slot_arrays(
            self.batch.arrays,
            self.skip,
            self.amap,
            self.nominal,
            self.par,
            self.ctrls,
            self.stab_term,
            self.term_values,
            self.reward,
            self.diverged,
            self.env_arrays(),
        )

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("arrays", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.bind_arrays()

    # --- tasks ----------------------------------------------------------------------------------
    def load(self, b: int, rng: np.random.Generator, options: dict[str, Any] | None) -> Scenario:
        """Put a task in a slot: ``options["scenario"]`` if given, else one drawn from ``rng``.

        Parameters
        ----------
        b : int
            The slot.
        rng : numpy.random.Generator
            The env's generator.
        options : dict or None
            The reset options (keys :data:`RESET_OPTIONS`).

        Returns
        -------
        Scenario
            The slot's task.

        Raises
        ------
        ParameterError
            Naming an unknown reset option, or a ``scenario`` that does not fit the env.
        """
        scenario = None
        if options:
            unknown = sorted(set(options) - set(RESET_OPTIONS))
            if unknown:
                raise ParameterError(
                    f"unknown reset option(s) {', '.join(map(repr, unknown))}; accepted: {', '.join(RESET_OPTIONS)}"
                )
            if "scenario" in options:
                scenario = self.tasks.check_scenario(options["scenario"])
        if scenario is None:
            scenario = self.tasks.sample(rng)
        bt = self.batch
        old = self.scenarios[b]
        self.changed[b] = not (old is scenario or (old is not None and old == scenario))
        if not self.changed[b]:
            # same task again: restore the state EpisodeBatch.load left (no re-compilation of the scenario)
            bt.state[b] = self.init_state[b]
            bt.met[b] = 0.0
            if bt.record:
                bt.rec[b] = np.nan
        else:
            bt.load(b, scenario)
            self.init_state[b] = bt.state[b]
            self.scenarios[b] = scenario
            self.contexts[b] = task_context(scenario)
        return scenario

    def observe(self, which: np.ndarray) -> None:
        """Recompute the observation rows of some slots (nothing to do unless a core says so).

        Parameters
        ----------
        which : ndarray
            (B,) bool: the slots.
        """

    def reset_info(self, b: int) -> dict[str, Any]:
        """The info of a reset: the task's context.

        Parameters
        ----------
        b : int
            The slot.

        Returns
        -------
        dict
            :func:`~scara_gym.envs.tasks.task_context` of its task.
        """
        return {"task": dict(self.contexts[b])}

    # --- stability ------------------------------------------------------------------------------
    def constraint_values(self, action: np.ndarray) -> np.ndarray:
        """Constraint values of one action (cached by its constants).

        Parameters
        ----------
        action : ndarray
            One action, shape (size,).

        Returns
        -------
        ndarray
            Its constraint values (feasible when all <= 0).
        """
        ctrl = self.layout.to_ctrl(action)
        return self.constraint.values(ctrl.tobytes(), lambda: laws_from_ctrl(self.layout.nominal_laws, ctrl))

    def apply_stability(self, actions: np.ndarray, active: np.ndarray, steps_left: np.ndarray) -> np.ndarray:
        """Handle the constraint for the active slots; returns the actions to run (projected where asked).

        Sets ``stab_term`` (the reward term), ``skip`` (termination handling: do not run), ``violation``,
        ``stab_values`` and ``proj_scale``.

        Parameters
        ----------
        actions : ndarray
            Every slot's action, shape (B, size).
        active : ndarray
            (B,) bool: the slots that step.
        steps_left : ndarray
            (B,) int: the decision intervals after this one (the termination penalty covers them).

        Returns
        -------
        ndarray
            The actions to run, shape (B, size).
        """
        if not self.constraint.active:  # skip and stab_term stay all zero
            return actions
        self.skip[:] = False
        self.stab_term[:] = 0.0
        c = self.constraint
        out = actions.copy()
        for b in np.flatnonzero(active):
            if c.handling == "projection":
                out[b], self.proj_scale[b] = c.project(actions[b], self.constraint_values)
            values = self.constraint_values(out[b])
            viol = c.violation(values)
            self.stab_values[b] = values
            self.violation[b] = viol
            if c.handling == "penalty" and viol > 0.0:
                self.stab_term[b] = -c.penalty * viol
            elif c.handling == "termination" and viol > 0.0:
                self.skip[b] = True
                self.stab_term[b] = -self.opts.failure_penalty * (steps_left[b] + 1)
        return out

    def slot_stability_info(self, b: int) -> dict[str, Any]:
        """A slot's stability entries for info.

        Parameters
        ----------
        b : int
            The slot (0 to B - 1).

        Returns
        -------
        dict
            ``stability`` (values, violation, feasible) and, with projection, ``projection_scale``; empty with
            ``stability="none"``.
        """
        if not self.constraint.active:
            return {}
        viol = float(self.violation[b])
        out: dict[str, Any] = {
            "stability": {"values": self.stab_values[b].copy(), "violation": viol, "feasible": viol == 0.0}
        }
        if self.constraint.handling == "projection":
            out["projection_scale"] = float(self.proj_scale[b])
        return out

    def stability_info(self) -> dict[str, Any]:
        """Batched stability entries for info.

        Returns
        -------
        dict
            As :meth:`slot_stability_info`, with arrays over the B slots; empty with ``stability="none"``.
        """
        if not self.constraint.active:
            return {}
        out: dict[str, Any] = {
            "stability": {"values": self.stab_values, "violation": self.violation, "feasible": self.violation == 0.0}
        }
        if self.constraint.handling == "projection":
            out["projection_scale"] = self.proj_scale
        return out

    def terms_info(self) -> dict[str, np.ndarray]:
        """Batched reward terms by name.

        Returns
        -------
        dict of str to ndarray
            Each term of ``terms``, shape (B,).
        """
        return {name: self.term_values[:, k] for k, name in enumerate(self.terms)}

    # --- rendering ------------------------------------------------------------------------------
    def frame(self, b: int, size: int = FRAME_SIZE) -> np.ndarray:
        """The rgb_array frame of a slot at its current tick.

        Parameters
        ----------
        b : int
            The slot.
        size : int
            Frame width and height [pixels].

        Returns
        -------
        ndarray
            The frame, shape (size, size, 3), uint8 (:func:`~scara_gym.envs.render.draw_frame`).
        """
        st = self.batch.state[b]
        n = int(st[S_TICK])
        i = min(n, self.batch.max_ticks - 1)
        tasks = self.batch.tasks
        sc = self.scenarios[b]
        arm = THESIS_ARM if sc is None else sc.arm
        q, ref, v = st[0:2] / DEG, tasks.ref[b, i], st[S_VP : S_VP + 2]
        return draw_frame(q, ref, v, float(tasks.v_sat[b]), n / tasks.n_ticks[b], size, links=(arm.l1, arm.l2))


def check_render_mode(render_mode: str | None, modes: tuple[str, ...] = RENDER_MODES) -> str | None:
    """``render_mode`` if it is None or one of ``modes``.

    Parameters
    ----------
    render_mode : str or None
        The requested mode.
    modes : tuple of str
        The accepted modes.

    Returns
    -------
    str or None
        ``render_mode``.

    Raises
    ------
    ParameterError
        Listing ``modes`` if ``render_mode`` is none of them.
    """
    if render_mode is not None and render_mode not in modes:
        raise ParameterError(f"render_mode must be None or one of {', '.join(modes)}; got {render_mode!r}")
    return render_mode


CoreT = TypeVar("CoreT", bound=CoreBase)
_ONE = np.ones(1, dtype=np.bool_)  # the active mask of a one-slot core


class SingleEnv(gym.Env[np.ndarray, np.ndarray], Generic[CoreT]):
    """A Gymnasium env on a one-slot core: construction, reset, render, close and pickling.

    Subclasses set ``options_class`` and ``core_class`` and implement ``step``.

    Parameters
    ----------
    render_mode : {None, "rgb_array", "human"}
        Gymnasium's render mode.
    **options
        The env's options (the fields of ``options_class``).

    Raises
    ------
    ParameterError
        Naming an unknown option, an option out of range, or an unknown render mode.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 50}
    options_class: ClassVar[type[CommonOptions]]
    core_class: ClassVar[type[Any]]
    _core: CoreT

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.render_mode = check_render_mode(render_mode)
        self.options = parse_options(self.options_class, options)
        self._core = self.core_class(1, self.options)
        self.observation_space = self._core.observation_space
        self.action_space = self._core.action_space
        self._needs_reset = True
        self._was_reset = False
        self._viewer: HumanViewer | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (Gymnasium's ``reset``).

        Parameters
        ----------
        seed : int or None
            Seeds the env's generator (the task drawn is then the same at every run).
        options : dict or None
            ``{"scenario": Scenario}`` runs that task instead of a drawn one.

        Returns
        -------
        observation : ndarray
            The first observation.
        info : dict
            The task's context.

        Raises
        ------
        ParameterError
            Naming an unknown reset option, or a scenario that does not fit the env.
        """
        super().reset(seed=seed)
        info = self._core.reset_slot(0, self.np_random, options)
        self._needs_reset = False
        self._was_reset = True
        if self.render_mode == "human":
            self.render()
        return self._core.obs[0].copy(), info

    @property
    def core(self) -> CoreT:
        """The slot engine (one slot)."""
        return self._core

    def _advance(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Validate ``action``, run the core's step on the slot, render (human): ``step``'s five results."""
        core: Any = self._core
        a = core.layout.validate(action)
        core.step(a[None, :], _ONE)
        terminated = bool(core.terminated()[0])
        self._needs_reset = terminated
        info = core.slot_info(0)
        if self.render_mode == "human":
            self.render()
        return core.obs[0].copy(), float(core.reward[0]), terminated, False, info

    def _reset_needed(self, why: str) -> ResetNeeded:
        """The error of a step without a live episode: never reset yet, or ``why`` (the episode ended)."""
        if not self._was_reset:
            return ResetNeeded("step() before the first reset(): call reset() to start an episode")
        return ResetNeeded(why)

    def render(self) -> np.ndarray | None:
        """The current frame (Gymnasium's ``render``).

        Returns
        -------
        ndarray or None
            With ``render_mode="rgb_array"``, the frame (size, size, 3) uint8; else None (``"human"`` shows it).
        """
        if self.render_mode is None:
            return None
        frame = self._core.frame(0)
        if self.render_mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(self.metadata["render_fps"])
        self._viewer.show(frame)
        return None

    def current_scenario(self) -> Scenario | None:
        """The kernel scenario of the current episode, e.g. to replay or score it.

        Returns
        -------
        Scenario or None
            None before the first reset.
        """
        return self._core.scenarios[0]

    def applied_controllers(self) -> np.ndarray:
        """The controllers the last step ran.

        Returns
        -------
        ndarray
            A copy of the packed array, shape (2, CTRL_N) (the nominal set before a step).
        """
        return self._core.ctrls[0].copy()

    def close(self) -> None:
        """Close the human viewer's window, if one is open."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_viewer"] = None
        return state


__all__ = ["RENDER_MODES", "RESET_OPTIONS", "CoreBase", "SingleEnv", "check_render_mode"]
