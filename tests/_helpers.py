"""Helpers shared by the test files that run ``scara`` or worker scripts in child processes."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}
"""The child processes' environment: this one, with Python's warnings off (their stderr is asserted on)."""

SCARA = [sys.executable, "-c", "import sys; from scara_gym.tuning.cli import main; sys.exit(main())"]
"""The ``scara`` command of this interpreter (the installed entry point may belong to another venv)."""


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
