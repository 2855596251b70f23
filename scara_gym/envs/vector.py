"""Native vector envs: n sub-envs in the slots of one core, all stepped in one kernel call.

``gym.make_vec(id, num_envs=n, vectorization_mode="vector_entry_point", **options)`` builds one. Semantics
follow gymnasium 1.x's SyncVectorEnv of the same env, which the tests check number for number: sub-env i
is seeded with seed + i (its own generator, so the same tasks are drawn), ``max_episode_steps`` truncates
like TimeLimit, and the autoreset mode is NEXT_STEP by default (a sub-env that ended is reset on the next
step, which returns its reset observation with reward 0 and the reset info), or SAME_STEP (reset at once;
``info['final_obs']`` and ``info['final_info']`` hold the last step) or DISABLED (reset with
``reset(options={'reset_mask': mask})``). Infos are batched dicts with ``_key`` masks.

Each env's vector form lives in the env's module beside it (``fuzzy_ipd``, ``fuzzy_ipd_schedule``,
``fuzzy_ipd_tune``); this module holds their common base.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from scara_gym.errors import ParameterError

from ._infos import add_infos, masked_tree
from .base import check_render_mode
from .options import CommonOptions, parse_options


class NativeVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """A VectorEnv over the slots of one core (subclasses set ``options_class`` and ``core_class``).

    Parameters
    ----------
    num_envs : int
        The number of sub-envs, >= 1.
    max_episode_steps : int or None
        Truncate after this many steps, in [1, the horizon's decision intervals] (None: the horizon's).
    render_mode : {None, "rgb_array"}
        Gymnasium's render mode.
    autoreset_mode : AutoresetMode or str
        Gymnasium's autoreset mode (default ``NEXT_STEP``).
    **options
        The env's options (the fields of ``options_class``).

    Raises
    ------
    ParameterError
        Naming ``num_envs``, ``max_episode_steps``, ``autoreset_mode``, ``render_mode`` or an option whose value
        is not accepted.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    options_class: ClassVar[type[CommonOptions]]
    core_class: ClassVar[type[Any]]

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **options: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ParameterError(f"num_envs must be an integer >= 1; got {num_envs!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ParameterError(
                f"autoreset_mode must be one of {', '.join(m.value for m in AutoresetMode)}; got {autoreset_mode!r}"
            ) from None
        self.num_envs = int(num_envs)
        self.render_mode = check_render_mode(render_mode, ("rgb_array",))
        self.options = parse_options(self.options_class, options)
        self.core = self.core_class(self.num_envs, self.options)
        n_steps = self.core.n_steps
        if max_episode_steps is None:
            max_episode_steps = n_steps if n_steps > 1 else None
        elif (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int | np.integer)
            or not (1 <= max_episode_steps <= n_steps)
        ):
            raise ParameterError(
                f"max_episode_steps must be an integer in [1, {n_steps}] (the horizon's decision "
                f"intervals); got {max_episode_steps!r}"
            )
        self.max_episode_steps = max_episode_steps
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        interval = getattr(self.core.opts, "decision_interval", None)
        if interval:  # a frame per decision interval, as the single env (the one-shot env keeps its class's rate)
            self.metadata["render_fps"] = round(1.0 / interval)
        self.single_observation_space = self.core.observation_space
        self.single_action_space = self.core.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._ended = np.ones(self.num_envs, dtype=np.bool_)  # needs a reset before its next step
        self._started = False

    # --- seeding and resets ---------------------------------------------------------------------
    def _reset_slots(
        self, slots: np.ndarray, seeds: list[int | None] | None, options: dict[str, Any] | None
    ) -> list[tuple[int, dict[str, Any]]]:
        """Reset the sub-envs ``slots`` (seeding those with a seed or without a generator); (b, info) pairs."""
        out = []
        for b in slots.tolist():
            seed = None if seeds is None else seeds[b]
            if seed is not None or self._rngs[b] is None:
                self._rngs[b] = seeding.np_random(seed)[0]
            rng = self._rngs[b]
            assert rng is not None
            out.append((b, self.core.reset_slot(b, rng, options, observe=False)))
            self._elapsed[b] = 0
            self._ended[b] = False
        which = np.zeros(self.num_envs, dtype=np.bool_)
        which[slots] = True
        self.core.observe(which)
        return out

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env, or those in ``options["reset_mask"]`` (Gymnasium's ``reset``).

        Parameters
        ----------
        seed : int, list of (int or None), or None
            An int s gives sub-env i the seed s + i; a list gives one seed per sub-env.
        options : dict or None
            ``reset_mask`` ((num_envs,) bool, at least one True) and the single env's reset options
            (``scenario``).

        Returns
        -------
        observations : ndarray
            Shape (num_envs, obs size).
        infos : dict
            Gymnasium's vector infos of the reset sub-envs.

        Raises
        ------
        ParameterError
            If ``seed`` or ``reset_mask`` has the wrong form, or a reset option is not accepted.
        """
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(self.num_envs)]
        elif isinstance(seed, list | tuple) and len(seed) == self.num_envs:
            seeds = list(seed)
        else:
            raise ParameterError(f"seed must be None, an integer or a list of {self.num_envs} seeds; got {seed!r}")
        opts = dict(options) if options else {}
        mask = np.ones(self.num_envs, dtype=np.bool_)
        if "reset_mask" in opts:
            mask = opts.pop("reset_mask")
            if not (
                isinstance(mask, np.ndarray)
                and mask.dtype == np.bool_
                and mask.shape == (self.num_envs,)
                and mask.any()
            ):
                raise ParameterError(
                    f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) with at least one True"
                )
        infos = add_infos({}, self._reset_slots(np.flatnonzero(mask), seeds, opts or None), self.num_envs)
        self._started = True
        return self.core.obs.copy(), infos

    # --- stepping -------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env in one kernel call, autoresetting as ``autoreset_mode`` says (Gymnasium's ``step``).

        Parameters
        ----------
        actions : ndarray
            Shape (num_envs, action size).

        Returns
        -------
        observations : ndarray
            Shape (num_envs, obs size).
        rewards : ndarray
            Shape (num_envs,).
        terminated, truncated : ndarray
            Shape (num_envs,), bool.
        infos : dict
            Gymnasium's vector infos.

        Raises
        ------
        ResetNeeded
            Before the first reset, or with ``autoreset_mode`` DISABLED when an ended sub-env steps.
        ParameterError
            If ``actions`` has the wrong shape or non-finite entries.
        """
        if not self._started:
            raise ResetNeeded("call reset() before step()")
        core = self.core
        a = core.layout.validate(actions, batch=self.num_envs)
        mode = self.autoreset_mode
        resetting = self._ended.copy() if mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, np.bool_)
        if mode == AutoresetMode.DISABLED and self._ended.any():
            raise ResetNeeded(
                f"sub-env(s) {np.flatnonzero(self._ended).tolist()} ended: reset them with "
                "reset(options={'reset_mask': mask}) (autoreset_mode is DISABLED)"
            )
        active = ~resetting
        n = self.num_envs
        infos: dict[str, Any] = {}
        if active.any():
            core.step(a, active)
            self._elapsed += active
            reward = np.where(active, core.reward, 0.0)
            terminated = core.terminated() & active
            truncated = (
                (self._elapsed >= self.max_episode_steps) & active
                if self.max_episode_steps is not None
                else np.zeros(n, dtype=np.bool_)
            )
            done = terminated | truncated
            if mode == AutoresetMode.SAME_STEP and done.any():
                tree = core.step_info()
                infos = masked_tree(tree, active & ~done)
                final_obs = np.full(n, None, dtype=object)
                for b in np.flatnonzero(done):
                    final_obs[b] = core.obs[b].copy()
                infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
                infos["final_info"], infos["_final_info"] = masked_tree(tree, done), done.copy()
                infos = add_infos(infos, self._reset_slots(np.flatnonzero(done), None, None), n)
            else:
                infos = masked_tree(core.step_info(), active)
                self._ended |= done
        else:
            reward = np.zeros(n)
            terminated = np.zeros(n, dtype=np.bool_)
            truncated = np.zeros(n, dtype=np.bool_)
        if resetting.any():
            infos = add_infos(infos, self._reset_slots(np.flatnonzero(resetting), None, None), n)
        return core.obs.copy(), reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame per sub-env (Gymnasium's ``render``).

        Returns
        -------
        tuple of ndarray or None
            With ``render_mode="rgb_array"``, each sub-env's (size, size, 3) uint8 frame; else None.
        """
        if self.render_mode is None:
            return None
        return tuple(self.core.frame(b) for b in range(self.num_envs))


_MOVED = {
    "ScaraFuzzyIPDVectorEnv": "scara_gym.envs.fuzzy_ipd",
    "ScaraFuzzyIPDTuneVectorEnv": "scara_gym.envs.fuzzy_ipd_tune",
}
"""Former names of this module -> the env module that holds them now (still importable from here)."""


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["NativeVectorEnv"]
