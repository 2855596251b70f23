"""The RL workbench's hyperparameters run under RL Zoo on every registered id; the v1 scheduler learns."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import scara_gym  # noqa: F401  (registers the ids)
from scara_gym.envs import ENV_IDS, SCHEDULED_V1_ID
from scara_gym.tuning import rl
from scara_gym.tuning.rl.defaults import HYPERPARAMS_DIR
from scara_gym.tuning.rl.vec_env import tuplify

# RL Zoo runs in a child process, as its command line does: importing rl_zoo3 patches gymnasium's TimeLimit for
# the whole process (its gym_patches module), which would change every later env test's infos
needs_zoo = pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="rl_zoo3 is not installed")

HELD_OUT_SEED = 2_000_003


@needs_zoo
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rl_zoo_trains_every_registered_id_with_the_project_hyperparameters(env_id: str, tmp_path: Path) -> None:
    """``python -m rl_zoo3.train --gym-packages scara_gym --conf-file <ours>`` for a few hundred steps."""
    conf = HYPERPARAMS_DIR / "ppo.yml"
    argv = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        env_id,
        "--gym-packages",
        "scara_gym",
        "--conf-file",
        str(conf),
        "-n",
        "256",
        "--eval-freq",
        "-1",
        "--log-folder",
        str(tmp_path),
        "--seed",
        "0",
        "--n-eval-envs",
        "1",
        "--device",
        "cpu",
    ]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = list((tmp_path / "ppo").glob(f"{env_id}_*"))
    assert len(runs) == 1 and (runs[0] / f"{env_id}.zip").is_file()


def _score(model, n: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    env = gym.make(SCHEDULED_V1_ID, **tuplify(dict(rl.DEFAULT_ENV_KWARGS[SCHEDULED_V1_ID])))
    out = np.empty(n)
    for i in range(n):
        obs, _ = env.reset(seed=HELD_OUT_SEED + i)
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(model.predict(obs, deterministic=True)[0])
            ret += float(r)
            done = term or trunc
        out[i] = ret
    return out
