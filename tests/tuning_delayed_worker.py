"""A ``--max-trials`` worker whose batch steps are delayed at random, for the race tests: imports first, writes
DIR/ready-SEED, waits for DIR/go, then loads the study (created by the test as ``scara tune`` does) and runs the
batched optimisation with ``max_trials``, each storage step of a batch (sync, claim, start, the reservation read,
finish) and each claim of a queued trial preceded and followed by a random sleep of up to DELAY s, as a loaded
machine spreads them. Prints one JSON line.

Usage: python tuning_delayed_worker.py STORAGE STUDY MAX_TRIALS SEED DIR DELAY [BATCH_SIZE]
"""

from __future__ import annotations

import functools
import json
import random
import sys
import time
import warnings
from pathlib import Path
from typing import Any

warnings.simplefilter("ignore")

import optuna  # noqa: E402

from scara_gym.tuning.batch import loop, mirror  # noqa: E402
from scara_gym.tuning.batch.storage import study_storage  # noqa: E402
from scara_gym.tuning.workers import WorkerSpec, load_worker_study, run_worker  # noqa: E402


def _delayed(fn: Any, rng: random.Random, delay: float) -> Any:
    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        time.sleep(rng.uniform(0.0, delay))
        out = fn(*args, **kwargs)
        time.sleep(rng.uniform(0.0, delay))
        return out

    return run


def main(argv: list[str]) -> int:
    storage, name, max_trials, seed, sync, delay = (
        argv[0],
        argv[1],
        int(argv[2]),
        int(argv[3]),
        Path(argv[4]),
        float(argv[5]),
    )
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    rng = random.Random(seed)
    for cls, attr in (
        (mirror.Mirror, "sync"),
        (mirror.Mirror, "claim"),
        (mirror.Mirror, "start"),
        (mirror.Mirror, "finish"),
        (loop._Run, "_over_max_trials"),
    ):
        setattr(cls, attr, _delayed(getattr(cls, attr), rng, delay))
    size = int(argv[6]) if len(argv) > 6 else loop.DEFAULT_BATCH_SIZE
    spec = WorkerSpec(
        storage=storage, study_name=name, seed=seed, max_trials=max_trials, numba_threads=1, batch_size=size
    )
    (sync / f"ready-{seed}").touch()
    while not (sync / "go").exists():
        time.sleep(0.001)
    study, problem = load_worker_study(spec, seed)
    storage_backend = study_storage(study)
    storage_backend.set_trial_state_values = _delayed(storage_backend.set_trial_state_values, rng, delay)
    res = run_worker(spec, study, problem)
    print(json.dumps({"states": res.states}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
