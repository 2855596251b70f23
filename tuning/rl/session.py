"""One training session's live objects: the config, its folder, the model, the env wrappers and the eval env."""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from .checkpoints import CallbackState, rng_states, save_checkpoint, save_model, set_rng_states, truncate_csv
from .config import RunConfig
from .defaults import MONITOR_FILE, JSONValue
from .evaluation import EvalResult, cdm_returns, nominal_policy, rollout_returns
from .vec_env import make_env, make_vec_env


class Session:
    """A run being trained: :meth:`build_env` makes the envs; ``model`` is set by the experiment manager.

    ``base_venv`` is the vector env of the sub-envs, ``monitor`` the episode monitor on it (monitor.csv),
    ``venv`` what the model trains on (the monitor, or VecNormalize over it).

    Parameters
    ----------
    config : RunConfig
        The run.
    out : Path
        The run folder.
    """

    def __init__(self, config: RunConfig, out: Path) -> None:
        self.config = config
        self.out = out
        self.base_venv: VecEnv | None = None
        self.monitor: VecMonitor | None = None
        self.venv: VecEnv | None = None
        self.model: BaseAlgorithm | None = None
        self.eval_env: gym.Env | None = None
        self.thesis_eval: np.ndarray | None = None
        self.cdm_eval: np.ndarray = np.zeros(0)

    @property
    def normalize(self) -> VecNormalize | None:
        """The VecNormalize wrapper the model trains through, if any."""
        return self.venv if isinstance(self.venv, VecNormalize) else None

    def build_env(self, *, resume_monitor_rows: int | None) -> None:
        """The vector env, monitored (monitor.csv), then normalised if the hyperparameters ask for it.

        On resume (``resume_monitor_rows``: the episodes the checkpoint counted) the monitor file keeps its
        first rows and is appended to; the VecNormalize wrapper then comes from the checkpoint.

        Parameters
        ----------
        resume_monitor_rows : int or None
            The episodes the checkpoint counted (None: a new run).
        """
        cfg = self.config
        self.base_venv = make_vec_env(cfg)
        monitor = self.monitor = VecMonitor(self.base_venv)
        path = self.out / MONITOR_FILE
        if resume_monitor_rows is not None:
            truncate_csv(path, 2, resume_monitor_rows)
        monitor.results_writer = ResultsWriter(
            str(path),
            header={"t_start": monitor.t_start, "env_id": cfg.env_id},
            override_existing=resume_monitor_rows is None,
        )
        self.venv = monitor
        norm = cfg.hyperparams.get("normalize")
        if norm and isinstance(norm, dict) and resume_monitor_rows is None:
            self.venv = VecNormalize(monitor, **norm)

    def close(self) -> None:
        """Close the envs (every worker process ends)."""
        for env in (self.venv, self.eval_env):
            if env is not None:
                with contextlib.suppress(Exception):
                    env.close()
        if self.base_venv is not None:
            self.base_venv.close()

    @property
    def trained(self) -> BaseAlgorithm:
        """The model (set once the session has built or loaded it)."""
        if self.model is None:
            raise RuntimeError("the session has no model yet")
        return self.model

    def policy(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one raw observation (normalised like in training).

        Parameters
        ----------
        obs : ndarray
            The observation.

        Returns
        -------
        ndarray
            The action.
        """
        norm = self.normalize
        x = norm.normalize_obs(obs) if norm is not None else obs
        action, _ = self.trained.predict(x, deterministic=True)
        return action

    def save_checkpoint(self, callback_state: CallbackState) -> Path:
        """Write a complete checkpoint of the current (clean) training state.

        Parameters
        ----------
        callback_state : CallbackState
            The run callback's counters, which a resumed run continues from.

        Returns
        -------
        Path
            The checkpoint's folder.
        """
        assert self.venv is not None and self.monitor is not None
        return save_checkpoint(self.out, self.trained, self.venv, self.monitor, self.normalize, callback_state)

    def save_model(self, dest: Path, meta: Mapping[str, JSONValue]) -> None:
        """Write the policy and the meta.json that :func:`~.agent.load_agent` reads.

        Parameters
        ----------
        dest : Path
            The model folder.
        meta : Mapping
            Entries of meta.json besides the algorithm, the env and its options.
        """
        cfg = self.config
        save_model(
            dest,
            self.trained,
            self.normalize,
            {"algo": cfg.algo, "env_id": cfg.env_id, "env_kwargs": dict(cfg.env_kwargs), **meta},
        )

    def evaluate(self) -> EvalResult:
        """The periodic evaluation (agent vs thesis preset vs CDM on the run's fixed eval tasks).

        Runs in the main process on its own env and leaves every training RNG as it found it.

        Returns
        -------
        EvalResult
            The returns on the run's eval tasks.
        """
        cfg = self.config
        saved = rng_states()
        try:
            if self.eval_env is None:
                self.eval_env = make_env(cfg.env_id, cfg.env_kwargs)
            agent, infos = rollout_returns(self.policy, self.eval_env, cfg.eval_episodes, cfg.eval_seed)
            if self.thesis_eval is None:  # the references are the same at every evaluation: computed once
                self.thesis_eval, _ = rollout_returns(
                    nominal_policy(self.eval_env), self.eval_env, cfg.eval_episodes, cfg.eval_seed
                )
                self.cdm_eval = cdm_returns(self.eval_env, cfg.eval_episodes, cfg.eval_seed)
        finally:
            set_rng_states(saved)
        return EvalResult(agent, self.thesis_eval, self.cdm_eval, tuple(infos))


__all__ = ["Session"]
