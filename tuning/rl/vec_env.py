"""The envs a run trains on: sub-envs that can replay themselves, and a worker vector env that keeps error types.

* :class:`ReplayableEnv` records the seed or RNG state before the last reset and the actions since, so a
  checkpoint can bring a sub-env back to where it was (the env's own determinism does the rest).
* :class:`WorkerVecEnv`: SB3's SubprocVecEnv loses an env exception in the worker (the parent sees EOFError);
  here the worker sends it back, the parent closes every worker (no orphan processes) and re-raises the
  original exception, with the worker's traceback as its cause.

Workers start with multiprocessing's 'forkserver' method (safe with PyTorch's threads), so a script that
trains with ``vec_env='subproc'`` must guard its entry point with ``if __name__ == "__main__":``.
"""

from __future__ import annotations

import contextlib
import copy
import multiprocessing as mp
import pickle
import signal
import traceback
from collections.abc import Callable, Mapping, Sequence
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices, VecEnvStepReturn
from stable_baselines3.common.vec_env.patch_gym import _patch_env
from stable_baselines3.common.vec_env.subproc_vec_env import _stack_obs

import scara_gym  # noqa: F401  (registers the project's envs, also in a spawned worker that unpickles a factory)
from scara_gym.errors import ParameterError

from .checkpoints import ReplayRecord
from .config import RunConfig
from .defaults import PROJECT_ENVS, JSONValue

PackedError = tuple[bytes | None, str, str, str]
"""An exception sent by a worker: its pickle (None if it does not pickle), type name, message, traceback."""


def check_env_id(env_id: str) -> None:
    """ParameterError unless ``env_id`` is one of the project's registered ids (or a former id of one).

    Parameters
    ----------
    env_id : str
        The env id.

    Raises
    ------
    ParameterError
        Naming ``--env`` and the project's ids.
    """
    from scara_gym.envs import canonical_id

    if canonical_id(env_id) not in PROJECT_ENVS or env_id not in gym.registry:
        known = [e for e in PROJECT_ENVS if e in gym.registry]
        what = "is not one of the project's envs" if env_id in gym.registry else "is not a registered env id"
        raise ParameterError(
            f"--env {env_id!r} {what}; expected one of {', '.join(known or PROJECT_ENVS)} (the workbench "
            "scores agents against the thesis and CDM presets, which only these envs define)"
        )


def tuplify(obj: JSONValue) -> object:
    """JSON lists -> tuples (the envs take ranges and tuples of names as tuples).

    Parameters
    ----------
    obj : JSON value
        The value, lists and dicts nested.

    Returns
    -------
    object
        The same value with every list a tuple.
    """
    if isinstance(obj, list):
        return tuple(tuplify(x) for x in obj)
    if isinstance(obj, dict):
        return {k: tuplify(v) for k, v in obj.items()}
    return obj


def make_env(env_id: str, env_kwargs: Mapping[str, JSONValue]) -> gym.Env:
    """``gym.make(env_id, **env_kwargs)``.

    Parameters
    ----------
    env_id : str
        One of the project's env ids.
    env_kwargs : Mapping
        The env's options (JSON values; lists become tuples).

    Returns
    -------
    gymnasium.Env
        The env.

    Raises
    ------
    ParameterError
        If the id is not the project's or an option is not accepted.
    """
    check_env_id(env_id)
    try:
        return gym.make(env_id, **tuplify(dict(env_kwargs)))
    except TypeError as exc:
        raise ParameterError(f"env_kwargs not accepted by {env_id}: {exc}") from None


class ReplayableEnv(gym.Wrapper):
    """Records what the env needs to replay itself: the seed or RNG before the last reset, and the actions since.

    :meth:`get_replay_state` returns that record; :meth:`set_replay_state` resets with the recorded seed or
    RNG state and replays the actions, returning the observation reached. This relies on the env being
    deterministic given its RNG and the actions (the project's envs are tested for it).

    Parameters
    ----------
    env : gymnasium.Env
        The env wrapped.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._reset_seed: int | None = None
        self._reset_rng: np.random.Generator | None = None
        self._reset_options: dict[str, Any] | None = None
        self._actions: list[np.ndarray] = []
        self._has_reset = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset, remembering the seed (or the RNG state it starts from) and the options.

        Parameters
        ----------
        seed, options
            As Gymnasium's ``reset``.

        Returns
        -------
        observation : ndarray
            The first observation.
        info : dict
            The reset's info.
        """
        self._reset_seed = seed
        rng = getattr(self.env.unwrapped, "_np_random", None)
        self._reset_rng = copy.deepcopy(rng) if seed is None else None
        self._reset_options = copy.deepcopy(options)
        self._actions = []
        self._has_reset = seed is not None or rng is not None
        return self.env.reset(seed=seed, options=options)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step and record the action.

        Parameters
        ----------
        action : ndarray
            The action.

        Returns
        -------
        tuple
            Gymnasium's (observation, reward, terminated, truncated, info).
        """
        self._actions.append(np.array(action, copy=True))
        return self.env.step(action)

    def get_replay_state(self) -> ReplayRecord:
        """The record (picklable): seed or RNG before the last reset, reset options, actions since.

        Returns
        -------
        ReplayRecord
            The record.

        Raises
        ------
        RuntimeError
            If the env has not been reset from a seed or a seeded RNG.
        """
        if not self._has_reset:
            raise RuntimeError(
                "ReplayableEnv: the env has not been reset from a seed or a seeded RNG; its state cannot be replayed"
            )
        return {
            "seed": self._reset_seed,
            "rng": copy.deepcopy(self._reset_rng),
            "options": copy.deepcopy(self._reset_options),
            "actions": [a.copy() for a in self._actions],
        }

    def set_replay_state(self, state: ReplayRecord) -> np.ndarray:
        """Bring the env to the recorded state (reset, then the recorded actions).

        Parameters
        ----------
        state : ReplayRecord
            As :meth:`get_replay_state` returned it.

        Returns
        -------
        ndarray
            The observation reached.

        Raises
        ------
        RuntimeError
            If the replayed episode ends early (the env is not deterministic).
        """
        seed = state["seed"]
        if seed is None:
            self.env.unwrapped.np_random = copy.deepcopy(state["rng"])
        obs, _ = self.reset(seed=seed, options=state["options"])
        if seed is None:  # keep the pre-reset RNG of the record, not the post-restore copy
            self._reset_rng = copy.deepcopy(state["rng"])
        for a in state["actions"]:
            obs, _, terminated, truncated, _ = self.step(a)
            if terminated or truncated:
                raise RuntimeError("ReplayableEnv: the replayed episode ended early; the env is not deterministic")
        return obs


class RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker process (the cause of the re-raised exception).

    Parameters
    ----------
    tb : str
        The worker's formatted traceback.
    """

    def __init__(self, tb: str) -> None:
        super().__init__(tb)
        self.tb = tb

    def __str__(self) -> str:
        return self.tb


def _pack_exception(exc: BaseException) -> PackedError:
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        blob: bytes | None = pickle.dumps(exc)
        pickle.loads(blob)
    except Exception:  # not every exception pickles; fall back to its type name and message
        blob = None
    return blob, f"{type(exc).__module__}.{type(exc).__qualname__}", str(exc), tb


def _command(env: gym.Env, cmd: str, data: Any) -> object:
    """One command of SB3's worker protocol, run on the worker's env."""
    if cmd == "step":
        obs, reward, terminated, truncated, info = env.step(data)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info: dict[str, Any] = {}
        if done:
            info["terminal_observation"] = obs
            obs, reset_info = env.reset()
        return obs, reward, done, info, reset_info
    if cmd == "reset":
        return env.reset(seed=data[0], **({"options": data[1]} if data[1] else {}))
    if cmd == "has_attr":
        try:
            env.get_wrapper_attr(data)
        except AttributeError:
            return False
        return True
    simple: dict[str, Callable[[], object]] = {
        "render": env.render,
        "get_spaces": lambda: (env.observation_space, env.action_space),
        "env_method": lambda: env.get_wrapper_attr(data[0])(*data[1], **data[2]),
        "get_attr": lambda: env.get_wrapper_attr(data),
        "set_attr": lambda: setattr(env, data[0], data[1]),
        "is_wrapped": lambda: is_wrapped(env, data),
    }
    if cmd not in simple:
        raise NotImplementedError(f"`{cmd}` is not implemented in the worker")
    return simple[cmd]()


def _worker(remote: Connection, parent_remote: Connection, env_fn_wrapper: CloudpickleWrapper) -> None:
    """Worker loop of :class:`WorkerVecEnv`: SB3's protocol, with ('ok', result) / ('error', packed) replies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes us cleanly
    parent_remote.close()
    env = None
    try:
        env = _patch_env(env_fn_wrapper.var())
        while True:
            try:
                cmd, data = remote.recv()
            except EOFError:
                break
            if cmd == "close":
                env.close()
                remote.send(("ok", None))
                break
            remote.send(("ok", _command(env, cmd, data)))
    except Exception as exc:  # sent to the parent, which re-raises it; this worker then exits
        with contextlib.suppress(Exception):
            remote.send(("error", _pack_exception(exc)))
        if env is not None:
            with contextlib.suppress(Exception):
                env.close()
    finally:
        with contextlib.suppress(Exception):
            remote.close()


def _raise_packed(error: PackedError) -> None:
    """Re-raise a worker's exception: the original type if it pickled, its traceback as the cause."""
    blob, type_name, message, tb = error
    exc: BaseException | None = None
    if blob is not None:
        with contextlib.suppress(Exception):
            exc = pickle.loads(blob)
    if exc is None:
        exc = RuntimeError(f"{type_name}: {message}")
    raise exc from RemoteTraceback(tb)


class WorkerVecEnv(SubprocVecEnv):
    """SB3's SubprocVecEnv whose workers report env exceptions instead of dying silently.

    An exception in a worker (construction, reset, step, ...) closes every worker (joined, then terminated
    if it does not exit within ``join_timeout`` s) and is re-raised here with its original type and
    message, the worker's traceback attached as ``__cause__``. Workers ignore SIGINT: Ctrl-C interrupts
    the parent, whose :meth:`close` ends them.

    Parameters
    ----------
    env_fns : sequence of callable
        One ``() -> env`` per worker.
    start_method : str or None
        The multiprocessing start method (None: SB3's choice).
    """

    join_timeout = 10.0

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], start_method: str | None = None) -> None:
        self.waiting = False
        self.closed = False
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        pipes = [ctx.Pipe() for _ in env_fns]
        self.remotes = [p[0] for p in pipes]
        self.work_remotes = [p[1] for p in pipes]
        self.processes = []
        for work_remote, remote, env_fn in zip(self.work_remotes, self.remotes, env_fns, strict=True):
            process = ctx.Process(target=_worker, args=(work_remote, remote, CloudpickleWrapper(env_fn)), daemon=True)
            process.start()
            self.processes.append(process)
            work_remote.close()
        for remote in self.remotes:  # every worker must have built its env (errors surface here)
            remote.send(("get_spaces", None))
        spaces_ = self._gather(self.remotes)
        VecEnv.__init__(self, len(env_fns), spaces_[0][0], spaces_[0][1])

    @property
    def pids(self) -> list[int]:
        """Process ids of the workers."""
        return [int(p.pid) for p in self.processes]

    def _gather(self, remotes: Sequence[Connection]) -> list[Any]:
        """Receive one reply from each remote; on any worker error close all workers and re-raise it."""
        replies: list[Any] = []
        error: PackedError | None = None
        for remote in remotes:
            try:
                tag, payload = remote.recv()
            except (EOFError, ConnectionError, OSError):
                tag, payload = "error", (None, "EOFError", "a worker process died without reporting an error", "")
            if tag == "error" and error is None:
                error = payload
            replies.append(payload)
        if error is not None:
            self.waiting = False
            self._shutdown()
            _raise_packed(error)
        return replies

    def _shutdown(self) -> None:
        """Close every worker, whatever its state, and reap it (no orphan or zombie processes)."""
        if self.closed:
            return
        for remote in self.remotes:
            with contextlib.suppress(Exception):
                remote.send(("close", None))
        for process in self.processes:
            process.join(self.join_timeout)
            if process.is_alive():
                process.terminate()
                process.join(self.join_timeout)
            if process.is_alive():
                process.kill()
                process.join()
        for remote in self.remotes:
            with contextlib.suppress(Exception):
                remote.close()
        self.closed = True

    def step_wait(self) -> VecEnvStepReturn:
        """Wait for the workers' steps (SB3's ``step_wait``).

        Returns
        -------
        VecEnvStepReturn
            Observations, rewards, dones and infos of every sub-env.

        Raises
        ------
        Exception
            An exception a worker raised, with its type and message (the worker's traceback as ``__cause__``).
        """
        results = self._gather(self.remotes)
        self.waiting = False
        obs, rews, dones, infos, self.reset_infos = zip(*results, strict=True)
        return _stack_obs(obs, self.observation_space), np.stack(rews), np.stack(dones), infos

    def reset(self) -> np.ndarray:  # type: ignore[override]
        """Reset every sub-env with its pending seed and options (SB3's ``reset``).

        Returns
        -------
        ndarray
            The stacked observations.

        Raises
        ------
        Exception
            An exception a worker raised, with its type and message (the worker's traceback as ``__cause__``).
        """
        for env_idx, remote in enumerate(self.remotes):
            remote.send(("reset", (self._seeds[env_idx], self._options[env_idx])))
        results = self._gather(self.remotes)
        obs, self.reset_infos = zip(*results, strict=True)
        self._reset_seeds()
        self._reset_options()
        return _stack_obs(obs, self.observation_space)

    def close(self) -> None:
        """End the workers (joined, then terminated after ``join_timeout`` s); an interrupted step is drained."""
        if self.closed:
            return
        if self.waiting:
            # an interrupted step_wait may have read some replies already: drain what is there, never block
            for remote in self.remotes:
                with contextlib.suppress(Exception):
                    if remote.poll(min(1.0, self.join_timeout)):
                        remote.recv()
            self.waiting = False
        self._shutdown()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Every sub-env's frame (SB3's ``get_images``).

        Returns
        -------
        sequence of (ndarray or None)
            The rgb_array frames (None each without ``render_mode="rgb_array"``).
        """
        if self.render_mode != "rgb_array":
            return [None for _ in self.remotes]
        for pipe in self.remotes:
            pipe.send(("render", None))
        return self._gather(self.remotes)

    def _call(self, cmd: str, data: object, indices: VecEnvIndices) -> list[Any]:
        target = self._get_target_remotes(indices)
        for remote in target:
            remote.send((cmd, data))
        return self._gather(target)

    def has_attr(self, attr_name: str) -> bool:
        """Whether every sub-env has an attribute.

        Parameters
        ----------
        attr_name : str
            The attribute.

        Returns
        -------
        bool
            True if all have it.
        """
        return all(self._call("has_attr", attr_name, None))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of some sub-envs.

        Parameters
        ----------
        attr_name : str
            The attribute.
        indices : None, int or sequence of int
            The sub-envs (None: all).

        Returns
        -------
        list
            Its value in each.

        Raises
        ------
        Exception
            An exception a worker raised, with its type and message (the worker's traceback as ``__cause__``).
        """
        return self._call("get_attr", attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of some sub-envs.

        Parameters
        ----------
        attr_name : str
            The attribute.
        value : object
            Its new value.
        indices : None, int or sequence of int
            The sub-envs (None: all).

        Raises
        ------
        Exception
            An exception a worker raised, with its type and message (the worker's traceback as ``__cause__``).
        """
        self._call("set_attr", (attr_name, value), indices)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of some sub-envs.

        Parameters
        ----------
        method_name : str
            The method.
        *method_args
            Its positional arguments.
        indices : None, int or sequence of int
            The sub-envs (None: all).
        **method_kwargs
            Its keyword arguments.

        Returns
        -------
        list
            What it returned in each.

        Raises
        ------
        Exception
            An exception a worker raised, with its type and message (the worker's traceback as ``__cause__``).
        """
        return self._call("env_method", (method_name, method_args, method_kwargs), indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Whether some sub-envs are wrapped by a wrapper class.

        Parameters
        ----------
        wrapper_class : type
            The gymnasium wrapper class.
        indices : None, int or sequence of int
            The sub-envs (None: all).

        Returns
        -------
        list of bool
            One per sub-env.
        """
        return self._call("is_wrapped", wrapper_class, indices)


class EnvFactory:
    """A picklable ``() -> env``: the replayable env ``env_id`` with ``env_kwargs`` (what each worker builds).

    Parameters
    ----------
    env_id : str
        One of the project's env ids.
    env_kwargs : Mapping
        The env's options.
    """

    def __init__(self, env_id: str, env_kwargs: Mapping[str, JSONValue]) -> None:
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs)

    def __call__(self) -> gym.Env:
        return ReplayableEnv(make_env(self.env_id, self.env_kwargs))


def make_vec_env(config: RunConfig) -> VecEnv:
    """The run's vector env (unseeded: SB3 seeds it with seed + i at the first reset), not yet monitored.

    Parameters
    ----------
    config : RunConfig
        The run (its env, options, sub-envs and vector env kind).

    Returns
    -------
    VecEnv
        A :class:`WorkerVecEnv` (``vec_env="subproc"``) or SB3's DummyVecEnv of :class:`EnvFactory` envs.
    """
    fns = [EnvFactory(config.env_id, config.env_kwargs) for _ in range(config.envs)]
    return WorkerVecEnv(fns) if config.vec_env == "subproc" else DummyVecEnv(fns)


__all__ = [
    "EnvFactory",
    "PackedError",
    "RemoteTraceback",
    "ReplayableEnv",
    "WorkerVecEnv",
    "check_env_id",
    "make_env",
    "make_vec_env",
    "tuplify",
]
