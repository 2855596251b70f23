"""A training run's configuration (:class:`RunConfig`) and its hyperparameters checked against SB3.

Every default comes from :mod:`.defaults` (the RL Zoo files for the hyperparameters and the budget); a field
left None takes it, and the stored config.json holds the resolved values.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch.nn as nn
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise

from scara_gym.errors import ParameterError, check_keys

from .defaults import (
    ACTIVATIONS,
    DEFAULT_ALGO,
    DEFAULT_ENV,
    DEFAULT_EVAL_EPISODES,
    DEFAULT_EVAL_SEED,
    DEFAULT_SEED,
    DEFAULT_VEC_ENV,
    ON_POLICY,
    OWN_KEYS,
    VEC_ENVS,
    Hyperparams,
    JSONValue,
    check_algo,
    default_eval_freq,
    default_hyperparams,
    resolved_env_kwargs,
    training_budget,
)

ALGO_CLASSES: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "td3": TD3}
"""SB3 class of each algorithm of :data:`~.defaults.ALGOS`."""
_NOT_HYPERPARAMS = {"self", "env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model", "action_noise"}
"""SB3 constructor arguments a run sets itself (not hyperparameters)."""
_VECNORM_OPTIONS = {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon"}


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of an algorithm.

    Parameters
    ----------
    algo : str
        One of the algorithms (:data:`ALGO_CLASSES`).

    Returns
    -------
    type
        The Stable-Baselines3 class.

    Raises
    ------
    ParameterError
        If ``algo`` is not one of them.
    """
    check_algo(algo)
    return ALGO_CLASSES[algo]


def check_hyperparams(algo: str, hp: Mapping[str, JSONValue]) -> Hyperparams:
    """Hyperparameters validated against an algorithm's SB3 constructor.

    Parameters
    ----------
    algo : str
        One of the algorithms (:data:`ALGO_CLASSES`).
    hp : Mapping
        The hyperparameters (RL Zoo's names).

    Returns
    -------
    Hyperparams
        ``hp`` validated.

    Raises
    ------
    ParameterError
        Naming an unknown or bad key.
    """
    accepted = set(inspect.signature(algo_class(algo).__init__).parameters) - _NOT_HYPERPARAMS
    accepted |= {"policy", "normalize"} | ({"action_noise_std"} if algo not in ON_POLICY else set())
    unknown = sorted(set(hp) - accepted)
    if unknown:
        raise ParameterError(
            f"hyperparameters {unknown} are not accepted by {algo}; accepted: {', '.join(sorted(accepted))}"
        )
    out: Hyperparams = json.loads(json.dumps(dict(hp)))  # a deep, JSON-clean copy
    _check_value_types(algo, out)
    pk = out.get("policy_kwargs", {})
    if not isinstance(pk, dict):
        raise ParameterError("hyperparameter policy_kwargs must be a JSON object")
    act = pk.get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise ParameterError(f"policy_kwargs.activation_fn must be one of {', '.join(ACTIVATIONS)}; got {act!r}")
    norm = out.get("normalize", False)
    if not (norm is False or isinstance(norm, dict)):
        raise ParameterError(
            "hyperparameter normalize must be false or an object of VecNormalize options "
            f"({', '.join(sorted(_VECNORM_OPTIONS))})"
        )
    if isinstance(norm, dict) and set(norm) - _VECNORM_OPTIONS:
        raise ParameterError(f"normalize: unknown VecNormalize option(s) {sorted(set(norm) - _VECNORM_OPTIONS)}")
    std = out.get("action_noise_std")
    if std is not None and not (isinstance(std, int | float) and math.isfinite(std) and std >= 0):
        raise ParameterError(f"action_noise_std must be a number >= 0; got {std!r}")
    return out


def _check_value_types(algo: str, hp: Mapping[str, JSONValue]) -> None:
    """Each value has the kind of its SB3 default: an integer for a count, a number for a float, true/false for a
    bool, a string or a number for a string default (SAC's ent_coef 'auto'); ParameterError names the key."""
    params = inspect.signature(algo_class(algo).__init__).parameters
    for key, value in hp.items():
        default = params[key].default if key in params else inspect.Parameter.empty
        if isinstance(default, bool):
            ok = isinstance(value, bool)
            kind = "true or false"
        elif isinstance(default, int):  # counts (n_steps, batch_size, ...); train_freq may also be [n, "step"]
            ok = (isinstance(value, int) and not isinstance(value, bool)) or isinstance(value, list)
            kind = "an integer"
        elif isinstance(default, float):
            ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            kind = "a finite number"
        elif isinstance(default, str):
            ok = isinstance(value, str) or (isinstance(value, int | float) and not isinstance(value, bool))
            kind = "a string or a number"
        else:
            continue
        if not ok:
            raise ParameterError(f"hyperparameter {key} of {algo} must be {kind} (default {default!r}); got {value!r}")


def model_kwargs(algo: str, hp: Mapping[str, JSONValue], n_actions: int) -> dict[str, Any]:
    """SB3 constructor arguments from validated hyperparameters (activation names -> torch classes, noise).

    Parameters
    ----------
    algo : str
        One of the algorithms (:data:`ALGO_CLASSES`).
    hp : Mapping
        Validated hyperparameters (:func:`check_hyperparams`).
    n_actions : int
        The action's size (of the exploration noise of off-policy algorithms).

    Returns
    -------
    dict
        The keyword arguments.
    """
    kw: dict[str, Any] = {k: copy.deepcopy(v) for k, v in hp.items() if k not in OWN_KEYS}
    pk = kw.get("policy_kwargs")
    if pk and "activation_fn" in pk:
        pk["activation_fn"] = getattr(nn, ACTIVATIONS[pk["activation_fn"]])
    std = hp.get("action_noise_std")
    if algo not in ON_POLICY and std:
        kw["action_noise"] = NormalActionNoise(np.zeros(n_actions), np.full(n_actions, float(std)))
    return kw


def _check_int(name: str, value: object, lo: int) -> None:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= lo):
        raise ParameterError(f"{name} must be an integer >= {lo}; got {value!r}")


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines a training run (stored as config.json; :func:`~.exp_manager.resume` rebuilds it).

    ``env_kwargs`` update the project's default env options (:data:`~.defaults.DEFAULT_ENV_KWARGS`) key by
    key; the stored config holds the result. ``timesteps`` counts env steps over all sub-envs (on the one-shot
    env: simulated episodes) and must be a multiple of ``n_envs``; both default to the RL Zoo entry's
    n_timesteps and n_envs. ``eval_freq`` and ``checkpoint_freq`` are in the same steps (0: never; the final
    evaluation and checkpoint are always made; default: a tenth of the budget, and the evaluation period).
    ``hyperparams`` override the defaults key by key.

    Attributes
    ----------
    algo : str
        The algorithm (:data:`ALGO_CLASSES`).
    env_id : str
        The env.
    env_kwargs : Mapping
        Updates of the default env options.
    timesteps : int or None
        Env steps over all sub-envs, a multiple of ``n_envs`` (None: the RL Zoo entry's).
    n_envs : int or None
        Sub-envs (None: the RL Zoo entry's).
    seed : int
        Training seed, >= 0.
    vec_env : str
        The vector env kind (:data:`~.defaults.VEC_ENVS`).
    eval_freq : int or None
        Env steps between evaluations (0: only the final one; None: a tenth of the budget).
    eval_episodes : int
        Tasks per evaluation, >= 1.
    eval_seed : int
        Seed of the evaluation tasks, >= 0.
    checkpoint_freq : int or None
        Env steps between checkpoints (0: only the final one; None: the evaluation period).
    hyperparams : Mapping
        Overrides of the default hyperparameters.
    progress_bar : bool
        Show SB3's progress bar.
    verbose : int
        SB3's verbosity.

    Raises
    ------
    ParameterError
        Naming the field whose value is not accepted.
    """

    algo: str = DEFAULT_ALGO
    env_id: str = DEFAULT_ENV
    env_kwargs: Mapping[str, JSONValue] = field(default_factory=dict)
    timesteps: int | None = None
    n_envs: int | None = None
    seed: int = DEFAULT_SEED
    vec_env: str = DEFAULT_VEC_ENV
    eval_freq: int | None = None
    eval_episodes: int = DEFAULT_EVAL_EPISODES
    eval_seed: int = DEFAULT_EVAL_SEED
    checkpoint_freq: int | None = None
    hyperparams: Mapping[str, JSONValue] = field(default_factory=dict)
    progress_bar: bool = False
    verbose: int = 0

    def __post_init__(self) -> None:
        check_algo(self.algo)
        if self.vec_env not in VEC_ENVS:
            raise ParameterError(f"vec_env must be one of {', '.join(VEC_ENVS)}; got {self.vec_env!r}")
        budget, n_envs = training_budget(self.algo, self.env_id)
        self._set("timesteps", budget)
        self._set("n_envs", n_envs)
        for name, lo in (("timesteps", 1), ("n_envs", 1), ("eval_episodes", 1), ("seed", 0), ("eval_seed", 0)):
            _check_int(name, getattr(self, name), lo)
        if self.total % self.envs:
            raise ParameterError(
                f"timesteps ({self.total}) must be a multiple of n_envs ({self.envs}): "
                f"each vectorised step advances all {self.envs} envs"
            )
        self._set("eval_freq", default_eval_freq(self.total, self.envs))
        self._set("checkpoint_freq", self.eval_freq)
        _check_int("eval_freq", self.eval_freq, 0)
        _check_int("checkpoint_freq", self.checkpoint_freq, 0)
        if not isinstance(self.env_kwargs, Mapping):
            raise ParameterError("env_kwargs must be a JSON object of keyword arguments of the env")
        object.__setattr__(self, "env_kwargs", resolved_env_kwargs(self.env_id, self.env_kwargs))
        merged = {**default_hyperparams(self.algo, self.env_id), **dict(self.hyperparams)}
        object.__setattr__(self, "hyperparams", check_hyperparams(self.algo, merged))

    def _set(self, name: str, default: int) -> None:
        """Give the field ``name`` its default where it is None."""
        if getattr(self, name) is None:
            object.__setattr__(self, name, default)

    @property
    def total(self) -> int:
        """``timesteps``, resolved (an int after construction)."""
        return int(self.timesteps)

    @property
    def envs(self) -> int:
        """``n_envs``, resolved (an int after construction)."""
        return int(self.n_envs)

    @property
    def rollout_size(self) -> int:
        """Env steps between two policy updates (PPO: n_steps x n_envs; SAC/TD3: train_freq x n_envs)."""
        hp = self.hyperparams
        per_env = hp.get("n_steps", 2048) if self.algo in ON_POLICY else hp.get("train_freq", 1)
        if not isinstance(per_env, int):
            per_env = 1
        return int(per_env) * self.envs

    def to_dict(self) -> dict[str, JSONValue]:
        """JSON form.

        Returns
        -------
        dict
            Every field.
        """
        d = dataclasses.asdict(self)
        d["env_kwargs"] = dict(self.env_kwargs)
        d["hyperparams"] = dict(self.hyperparams)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : Mapping
            The fields (all optional).

        Returns
        -------
        RunConfig
            The config.

        Raises
        ------
        ParameterError
            Naming unknown keys or a value that is not accepted.
        """
        return cls(**check_keys("run config", data, {f.name for f in dataclasses.fields(cls)}))


__all__ = ["ALGO_CLASSES", "RunConfig", "algo_class", "check_hyperparams", "model_kwargs"]
