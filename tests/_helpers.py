"""Helpers shared by the test files: running ``scara`` or worker scripts in child processes, small RL runs."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}
"""The child processes' environment: this one, with Python's warnings off (their stderr is asserted on)."""

SCARA = [sys.executable, "-c", "import sys; from scara_gym.tuning.cli import main; sys.exit(main())"]
"""The ``scara`` command of this interpreter (the installed entry point may belong to another venv)."""


SMALL_PPO = {"n_steps": 64, "batch_size": 64}
"""PPO hyperparameters of the small test runs (one 64-step rollout per env between updates)."""

QUICK_TUNE = ("--constraint", "none", "--no-envelope", "--scenarios", "both-0kg", "--no-progress")
"""``scara tune`` options of a study that runs in seconds: no stability constraint, no envelope tasks, one named
scenario, no progress bar."""


def run_config(**changes: Any) -> Any:
    """A small RL run's config: PPO, 256 env steps on 2 dummy-vectorised envs, seed 0, evaluated only at the end
    on 8 tasks, with :data:`SMALL_PPO`; ``changes`` replace fields."""
    from scara_gym.tuning import rl

    base: dict[str, Any] = {
        "algo": "ppo",
        "timesteps": 256,
        "n_envs": 2,
        "seed": 0,
        "vec_env": "dummy",
        "eval_freq": 0,
        "eval_episodes": 8,
        "hyperparams": SMALL_PPO,
    }
    return rl.RunConfig(**{**base, **changes})


def popen_scara(args: Sequence[str], cwd: Path) -> subprocess.Popen[str]:
    """Start ``scara ARGS`` in ``cwd`` with :data:`ENV`, its stdout and stderr piped as text."""
    return subprocess.Popen(
        [*SCARA, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV
    )


def release_together(argvs: Sequence[Sequence[str]], sync: Path, *, start_timeout: float = 150) -> list[str]:
    """Start one process per argv, release them together once all have imported; their stdouts.

    Each process writes ``sync/ready-*`` when it is ready and waits for ``sync/go``; every one must exit 0
    (the assertion shows the end of its stderr).
    """
    sync.mkdir()
    procs = [
        subprocess.Popen(list(argv), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
        for argv in argvs
    ]
    deadline = time.monotonic() + start_timeout
    while len(list(sync.glob("ready-*"))) < len(procs):
        assert time.monotonic() < deadline, "workers did not start"
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs if p.poll() is not None]
        time.sleep(0.05)
    (sync / "go").touch()
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-3000:]
        outs.append(out)
    return outs
