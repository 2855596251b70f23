"""Checkpoints and RNG state: what exact resume needs, written so that a kill at any moment loses nothing.

A checkpoint holds the model with its optimisers, the replay buffer (SAC/TD3), VecNormalize statistics and
its running return, the Python/NumPy/PyTorch and action-space RNG states, gSDE's exploration matrices, the
counters of the callbacks and of the episode monitor, and each sub-env's replay record. It is taken only at
clean points (after a policy update, before the next rollout), written to a temporary folder that is renamed
into place, then published by atomically replacing the ``LATEST`` pointer.
"""

from __future__ import annotations

import copy
import os
import pickle
import random
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from scara_gym.tuning.io import make_temp_dir, open_atomic, write_json_atomic, write_text_atomic

from .defaults import (
    BUFFER_FILE,
    CHECKPOINTS_DIR,
    KEEP_CHECKPOINTS,
    LATEST,
    META_FILE,
    MODEL_FILE,
    STATE_FILE,
    TORCH_THREADS,
    VECNORM_FILE,
    JSONValue,
)


class RngStates(TypedDict):
    """The global RNG states SB3 draws from (see :func:`rng_states`)."""

    python: tuple[Any, ...]
    numpy: tuple[Any, ...]
    torch: torch.Tensor


class ReplayRecord(TypedDict):
    """What a sub-env needs to replay itself (:class:`~.vec_env.ReplayableEnv`): the seed or RNG before its
    last reset, the reset options and the actions since."""

    seed: int | None
    rng: np.random.Generator | None
    options: dict[str, Any] | None
    actions: list[np.ndarray]


class CallbackState(TypedDict):
    """The counters of :class:`~.callbacks.RunCallback` (next evaluation and checkpoint, best return so far)."""

    next_eval: int
    next_ckpt: int
    last_eval_step: int
    best: float
    eval_rows: int


class MonitorState(TypedDict):
    """The episode monitor's counters: returns and lengths of the running episodes, episodes done."""

    returns: np.ndarray
    lengths: np.ndarray
    count: int


class SdeState(TypedDict):
    """gSDE's exploration matrices."""

    mat: torch.Tensor
    mats: torch.Tensor


class CheckpointState(TypedDict):
    """The state record of a checkpoint (state.pkl), next to the model, buffer and VecNormalize files."""

    num_timesteps: int
    rng: RngStates
    action_space_rng: np.random.Generator
    envs: list[ReplayRecord]
    monitor: MonitorState
    vecnorm_returns: np.ndarray | None
    sde: SdeState | None
    callback: CallbackState


def rng_states() -> RngStates:
    """The global RNG states SB3 draws from: Python's, NumPy's legacy one (minibatches, action noise), PyTorch's.

    Returns
    -------
    RngStates
        The three states.
    """
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}  # noqa: NPY002


def set_rng_states(states: RngStates) -> None:
    """Restore what :func:`rng_states` returned.

    Parameters
    ----------
    states : RngStates
        The states.
    """
    random.setstate(states["python"])
    np.random.set_state(states["numpy"])  # noqa: NPY002
    torch.set_rng_state(states["torch"])


def set_threads() -> None:
    """PyTorch on :data:`~.defaults.TORCH_THREADS` CPU threads (bit-exact reproducibility)."""
    torch.set_num_threads(TORCH_THREADS)


def _sde_net(model: BaseAlgorithm) -> torch.nn.Module:
    return model.policy if isinstance(model, OnPolicyAlgorithm) else model.actor


def sde_state(model: BaseAlgorithm) -> SdeState | None:
    """gSDE's exploration matrices (drawn at the start of each rollout, before the checkpoint is taken).

    Parameters
    ----------
    model : BaseAlgorithm
        The SB3 model.

    Returns
    -------
    SdeState or None
        Copies of the matrices (None without gSDE).
    """
    if not getattr(model, "use_sde", False):
        return None
    dist = _sde_net(model).action_dist
    return {"mat": dist.exploration_mat.detach().clone(), "mats": dist.exploration_matrices.detach().clone()}


def restore_sde(model: BaseAlgorithm, state: SdeState | None) -> None:
    """Put the checkpoint's gSDE matrices back and skip the one redraw that resuming the rollout would add.

    Parameters
    ----------
    model : BaseAlgorithm
        The SB3 model.
    state : SdeState or None
        As :func:`sde_state` returned it (None: nothing to do).
    """
    if state is None:
        return
    net = _sde_net(model)
    net.action_dist.exploration_mat = state["mat"].clone()
    net.action_dist.exploration_matrices = state["mats"].clone()

    def skip_once(n_envs: int = 1) -> None:
        del net.reset_noise  # later rollouts draw as usual (the class's method)

    net.reset_noise = skip_once


def publish_dir(tmp: Path, final: Path) -> None:
    """Move a finished folder into place (replacing the old one, which is removed afterwards).

    Parameters
    ----------
    tmp : Path
        The finished folder.
    final : Path
        Its place.
    """
    old = None
    if final.exists():
        old = final.with_name(f".{final.name}.old-{os.getpid()}")
        if old.exists():
            shutil.rmtree(old)
        os.replace(final, old)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest complete checkpoint folder of a run.

    Parameters
    ----------
    run_dir : str or Path
        The run folder.

    Returns
    -------
    Path or None
        The folder ``checkpoints/LATEST`` names, or None without a complete one.
    """
    ckdir = Path(run_dir) / CHECKPOINTS_DIR
    pointer = ckdir / LATEST
    if not pointer.is_file():
        return None
    path = ckdir / pointer.read_text().strip()
    return path if (path / STATE_FILE).is_file() else None


def read_state(ckpt: Path) -> CheckpointState:
    """The state record of a checkpoint folder (see :func:`save_checkpoint`).

    Parameters
    ----------
    ckpt : Path
        The checkpoint folder.

    Returns
    -------
    CheckpointState
        Its record.
    """
    with open(ckpt / STATE_FILE, "rb") as fh:
        return pickle.load(fh)


def truncate_csv(path: Path, header_lines: int, rows: int) -> None:
    """Keep the header lines and the first data rows of a CSV (drops rows written after a checkpoint).

    Parameters
    ----------
    path : Path
        The CSV (nothing happens if it does not exist); rewritten atomically.
    header_lines : int
        Its header lines.
    rows : int
        The data rows kept.
    """
    if not path.is_file():
        return
    lines = path.read_text().splitlines(keepends=True)
    write_text_atomic(path, "".join(lines[: header_lines + rows]))


def save_checkpoint(
    run_dir: Path,
    model: BaseAlgorithm,
    venv: VecEnv,
    monitor: VecMonitor,
    normalize: VecNormalize | None,
    callback_state: CallbackState,
) -> Path:
    """Write a complete checkpoint of the current (clean) training state into ``run_dir``; returns its folder.

    Parameters
    ----------
    run_dir : Path
        The run folder.
    model : BaseAlgorithm
        The SB3 model.
    venv : VecEnv
        The env the model trains on (its sub-envs give their replay records).
    monitor : VecMonitor
        The episode monitor under it.
    normalize : VecNormalize or None
        Its VecNormalize wrapper, if any.
    callback_state : CallbackState
        The run callback's counters.

    Returns
    -------
    Path
        The checkpoint's folder.
    """
    ckdir = run_dir / CHECKPOINTS_DIR
    ckdir.mkdir(parents=True, exist_ok=True)
    name = f"step_{model.num_timesteps:012d}"
    tmp = make_temp_dir(ckdir, f".{name}.")
    try:
        model.save(tmp / MODEL_FILE)
        if isinstance(model, OffPolicyAlgorithm):
            model.save_replay_buffer(tmp / BUFFER_FILE)
        if normalize is not None:
            normalize.save(str(tmp / VECNORM_FILE))
        state: CheckpointState = {
            "num_timesteps": int(model.num_timesteps),
            "rng": rng_states(),
            "action_space_rng": copy.deepcopy(model.action_space.np_random),
            "envs": venv.env_method("get_replay_state"),
            "monitor": {
                "returns": monitor.episode_returns.copy(),
                "lengths": monitor.episode_lengths.copy(),
                "count": int(monitor.episode_count),
            },
            "vecnorm_returns": None if normalize is None else normalize.returns.copy(),
            "sde": sde_state(model),
            "callback": callback_state,
        }
        with open_atomic(tmp / STATE_FILE, "wb") as fh:
            pickle.dump(state, fh)
        final = ckdir / name
        publish_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    write_text_atomic(ckdir / LATEST, name + "\n")
    for old in sorted(p for p in ckdir.glob("step_*") if p.is_dir())[:-KEEP_CHECKPOINTS]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def save_model(dest: Path, model: BaseAlgorithm, normalize: VecNormalize | None, meta: Mapping[str, JSONValue]) -> None:
    """Write the policy for :func:`~.agent.load_agent` (model.zip, VecNormalize statistics, meta.json), atomically.

    Parameters
    ----------
    dest : Path
        The model folder (replaced as a whole).
    model : BaseAlgorithm
        The SB3 model.
    normalize : VecNormalize or None
        The observation normaliser, if any.
    meta : Mapping
        The content of meta.json.
    """
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(dest.parent, f".{dest.name}.")
    try:
        model.save(tmp / MODEL_FILE)
        if normalize is not None:
            normalize.save(str(tmp / VECNORM_FILE))
        write_json_atomic(tmp / META_FILE, dict(meta))
        publish_dir(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


__all__ = [
    "CallbackState",
    "CheckpointState",
    "MonitorState",
    "ReplayRecord",
    "RngStates",
    "SdeState",
    "latest_checkpoint",
    "publish_dir",
    "read_state",
    "restore_sde",
    "rng_states",
    "save_checkpoint",
    "save_model",
    "sde_state",
    "set_rng_states",
    "set_threads",
    "truncate_csv",
]
