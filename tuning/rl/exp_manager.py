"""Training and exact resume (RL Zoo's experiment manager): a run folder from a :class:`RunConfig`.

:func:`train` writes config.json, hyperparams.json, monitor.csv, evaluations.csv, TensorBoard logs, the
checkpoints, the best and the final model; :func:`resume` continues from the newest checkpoint, and ends
with the same parameters as a run that was never interrupted. Everything runs on the CPU with
``TORCH_THREADS`` threads and every RNG seeded from the run's seed: two runs of one configuration give the
same rewards and parameters.
"""

from __future__ import annotations

import copy
import dataclasses
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

import scara_gym
from scara_gym.envs import ONESHOT_ID
from scara_gym.errors import ParameterError
from scara_gym.files import read_json
from scara_gym.tuning.io import write_json_atomic

from .callbacks import RunCallback
from .checkpoints import (
    CheckpointState,
    latest_checkpoint,
    read_state,
    restore_sde,
    set_rng_states,
    set_threads,
    truncate_csv,
)
from .config import RunConfig, algo_class, model_kwargs
from .defaults import (
    BUFFER_FILE,
    CONFIG_FILE,
    EVAL_FILE,
    FINAL_DIR,
    HYPERPARAMS_FILE,
    MODEL_FILE,
    MONITOR_FILE,
    ON_POLICY,
    TB_DIR,
    VECNORM_FILE,
    JSONValue,
)
from .evaluation import EvalResult
from .session import Session
from .vec_env import check_env_id, make_env


@dataclass(frozen=True)
class TrainResult:
    """What a training session produced: the run folder, the steps done, the final evaluation.

    Attributes
    ----------
    run_dir : Path
        The run folder.
    timesteps : int
        Env steps done.
    final_eval : EvalResult or None
        The final evaluation.
    model_dir : Path
        The folder of the final model.
    untrained_steps : int
        Steps of a last, partial PPO rollout that were collected but not trained on.
    """

    run_dir: Path
    timesteps: int
    final_eval: EvalResult | None
    model_dir: Path
    untrained_steps: int = 0

    def summary(self) -> dict[str, JSONValue]:
        """JSON form.

        Returns
        -------
        dict
            Every field, the evaluation as its summary.
        """
        return {
            "run_dir": str(self.run_dir),
            "timesteps": self.timesteps,
            "model_dir": str(self.model_dir),
            "untrained_steps": self.untrained_steps,
            "final_eval": None if self.final_eval is None else self.final_eval.summary(),
        }


def _log_interval(config: RunConfig) -> int:
    """SB3's log_interval so that TensorBoard gets a row about every 1,000 steps (rollouts, or episodes)."""
    if config.algo in ON_POLICY:
        return max(1, 1000 // config.rollout_size)
    spec = gym.spec(config.env_id)
    ep_len = spec.max_episode_steps or (1 if config.env_id == ONESHOT_ID else 100)
    return max(1, 1000 // int(ep_len))


def _check_budget(config: RunConfig) -> None:
    check_env_id(config.env_id)
    if config.algo not in ON_POLICY and config.total % config.rollout_size:
        raise ParameterError(
            f"timesteps ({config.timesteps}) must be a multiple of train_freq x n_envs "
            f"({config.rollout_size}) for {config.algo}"
        )


def _versions() -> dict[str, str]:
    return {
        "scara_gym": scara_gym.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "python": sys.version.split()[0],
    }


def train(
    config: RunConfig, out: str | Path, *, callbacks: Sequence[BaseCallback] = (), command: Sequence[str] | None = None
) -> TrainResult:
    """Train a new agent into the empty or new folder ``out`` (see the module docstring for what it holds).

    Parameters
    ----------
    config : RunConfig
        The run.
    out : str or Path
        The run folder, empty or new.
    callbacks : sequence of BaseCallback
        Extra SB3 callbacks.
    command : sequence of str or None
        The command line stored in config.json.

    Returns
    -------
    TrainResult
        What the session produced.

    Raises
    ------
    ParameterError
        If ``out`` already holds a run, or the budget or the env options are not accepted.
    """
    _check_budget(config)
    out = Path(out)
    if (out / CONFIG_FILE).exists():
        raise ParameterError(
            f"{out} already holds a run; continue it with resume (--resume {out}) or choose another output folder"
        )
    make_env(config.env_id, config.env_kwargs).close()  # bad env options fail here, in this process
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / CONFIG_FILE, {**config.to_dict(), "command": list(command or []), "versions": _versions()})
    write_json_atomic(out / HYPERPARAMS_FILE, dict(config.hyperparams))
    set_threads()
    session = Session(config, out)
    try:
        session.build_env(resume_monitor_rows=None)
        assert session.venv is not None
        n_actions = int(np.prod(session.venv.action_space.shape))
        session.model = algo_class(config.algo)(
            env=session.venv,
            seed=config.seed,
            device="cpu",
            tensorboard_log=str(out / TB_DIR),
            verbose=config.verbose,
            **model_kwargs(config.algo, config.hyperparams, n_actions),
        )
        return _learn(session, RunCallback(session, config.total), config.total, reset=True, callbacks=callbacks)
    finally:
        session.close()


def _stored_config(run_dir: Path) -> tuple[RunConfig, list[JSONValue]]:
    """The run config stored in ``run_dir`` and its resume history."""
    cfg_path = run_dir / CONFIG_FILE
    if not cfg_path.is_file():
        raise ParameterError(
            f"{run_dir} is not a training run (no {CONFIG_FILE}); --resume takes the --out folder of `scara rl train`"
        )
    stored = read_json(cfg_path, "run config")
    if not isinstance(stored, dict):
        raise ParameterError(f"run config {cfg_path} holds a JSON {type(stored).__name__}; expected an object")
    history = stored.pop("resumed", [])
    stored.pop("command", None)
    stored.pop("versions", None)
    return RunConfig.from_dict(stored), history


def _restart(
    config: RunConfig, run_dir: Path, callbacks: Sequence[BaseCallback], command: Sequence[str] | None
) -> TrainResult:
    """A run without a checkpoint starts again from scratch (the same thing, by determinism)."""
    for p in (run_dir / CONFIG_FILE, run_dir / MONITOR_FILE, run_dir / EVAL_FILE):
        p.unlink(missing_ok=True)
    shutil.rmtree(run_dir / TB_DIR, ignore_errors=True)
    return train(config, run_dir, callbacks=callbacks, command=command)


def resume(
    run_dir: str | Path,
    *,
    timesteps: int | None = None,
    progress_bar: bool | None = None,
    callbacks: Sequence[BaseCallback] = (),
    command: Sequence[str] | None = None,
) -> TrainResult:
    """Continue the run in ``run_dir`` from its newest checkpoint up to ``timesteps`` (default: the stored budget).

    ``progress_bar`` (a display choice, not part of the run) overrides the stored one for this session.
    Without a checkpoint the run restarts from scratch. The result equals that of a run that was never
    interrupted.

    Parameters
    ----------
    run_dir : str or Path
        The run folder.
    timesteps : int or None
        The new budget [env steps] (None: the stored one).
    progress_bar : bool or None
        Override the stored display choice for this session.
    callbacks : sequence of BaseCallback
        Extra SB3 callbacks.
    command : sequence of str or None
        The command line recorded in the run's history.

    Returns
    -------
    TrainResult
        What the resumed session produced (as :func:`train`).

    Raises
    ------
    ParameterError
        If the folder holds no run or the budget is not accepted.
    """
    run_dir = Path(run_dir)
    config, history = _stored_config(run_dir)
    if timesteps is not None:
        config = dataclasses.replace(config, timesteps=timesteps)
    if progress_bar is not None:
        config = dataclasses.replace(config, progress_bar=progress_bar)
    _check_budget(config)
    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        return _restart(config, run_dir, callbacks, command)
    state = read_state(ckpt)
    done = int(state["num_timesteps"])
    if done > config.total:
        raise ParameterError(f"the run's newest checkpoint is at {done} steps, past the requested {config.timesteps}")
    cfg_path = run_dir / CONFIG_FILE
    write_json_atomic(
        cfg_path,
        {
            **read_json(cfg_path, "run config"),
            "timesteps": config.timesteps,
            "resumed": [*history, {"from_step": done, "command": list(command or [])}],
        },
    )
    set_threads()
    session = Session(config, run_dir)
    try:
        _restore(session, ckpt, state)
        cb = RunCallback(session, config.total)
        cb.load_state_dict(state["callback"])
        return _learn(session, cb, config.total - done, reset=False, callbacks=callbacks)
    finally:
        session.close()


def _restore(session: Session, ckpt: Path, state: CheckpointState) -> None:
    """Bring the session's envs, model, buffers and RNGs to checkpoint ``ckpt`` (its state record ``state``)."""
    config, run_dir = session.config, session.out
    monitor_state = state["monitor"]
    session.build_env(resume_monitor_rows=int(monitor_state["count"]))
    assert session.base_venv is not None and session.monitor is not None
    observed = [
        session.base_venv.env_method("set_replay_state", st, indices=[i])[0] for i, st in enumerate(state["envs"])
    ]
    session.monitor.episode_returns = monitor_state["returns"].copy()
    session.monitor.episode_lengths = monitor_state["lengths"].copy()
    session.monitor.episode_count = int(monitor_state["count"])
    if (ckpt / VECNORM_FILE).is_file():
        session.venv = VecNormalize.load(str(ckpt / VECNORM_FILE), session.monitor)
        session.venv.returns = state["vecnorm_returns"].copy()
    model = session.model = algo_class(config.algo).load(
        ckpt / MODEL_FILE, env=session.venv, device="cpu", force_reset=False, tensorboard_log=str(run_dir / TB_DIR)
    )
    expected = session.venv.old_obs if isinstance(session.venv, VecNormalize) else model._last_obs
    if not np.array_equal(np.stack(observed), np.asarray(expected)):
        raise RuntimeError(
            "resume: the replayed envs do not reach the checkpoint's observations; the env is "
            "not deterministic under reset(seed) and the same actions"
        )
    if config.algo not in ON_POLICY:
        model.load_replay_buffer(ckpt / BUFFER_FILE)
    truncate_csv(run_dir / EVAL_FILE, 1, int(state["callback"]["eval_rows"]))
    restore_sde(model, state.get("sde"))
    set_rng_states(state["rng"])
    model.action_space._np_random = copy.deepcopy(state["action_space_rng"])


def _learn(
    session: Session, cb: RunCallback, steps: int, *, reset: bool, callbacks: Sequence[BaseCallback]
) -> TrainResult:
    """model.learn for ``steps`` more steps, then the final evaluation, checkpoint and model."""
    cfg = session.config
    model = session.trained
    if steps > 0:
        model.learn(
            total_timesteps=steps,
            callback=[cb, *callbacks],
            reset_num_timesteps=reset,
            tb_log_name="run",
            progress_bar=cfg.progress_bar,
            log_interval=_log_interval(cfg),
        )
    final_eval = None
    if cb.last_eval_step != model.num_timesteps:
        cb.init_callback(model)
        final_eval = cb.evaluate()
        model.logger.dump(model.num_timesteps)
    if not cb.stopped_mid_rollout:
        session.save_checkpoint(cb.state_dict())
    session.save_model(
        session.out / FINAL_DIR,
        {"timesteps": int(model.num_timesteps), "eval": None if final_eval is None else final_eval.summary()},
    )
    tail = int(model.num_timesteps) % cfg.rollout_size if cb.stopped_mid_rollout else 0
    return TrainResult(session.out, int(model.num_timesteps), final_eval, session.out / FINAL_DIR, tail)


__all__ = ["TrainResult", "resume", "train"]
