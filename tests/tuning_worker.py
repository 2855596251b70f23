"""A tuning worker for the concurrency tests: imports first, writes DIR/ready-SEED, waits for DIR/go, then sets
up (creates or loads) the study exactly as ``scara tune`` does and runs its trials. Prints one JSON line.

Usage: python tuning_worker.py STORAGE STUDY N_TRIALS SEED DIR
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

warnings.simplefilter("ignore")

import optuna  # noqa: E402

from scara_gym.tuning.objectives import ObjectiveConfig, Problem  # noqa: E402
from scara_gym.tuning.space import SearchSpace  # noqa: E402
from scara_gym.tuning.workers import WorkerSpec, run_worker, setup_study  # noqa: E402

PROBLEM = Problem(
    SearchSpace(), ObjectiveConfig(scenarios=("both-0kg", "both-0.8kg"), constraint="none", envelope=False)
)


def main(argv: list[str]) -> int:
    storage, name, n_trials, seed, sync = argv[0], argv[1], int(argv[2]), int(argv[3]), Path(argv[4])
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    spec = WorkerSpec(
        storage=storage, study_name=name, seed=seed, n_trials=n_trials, heartbeat_interval=5, grace_period=10
    )
    (sync / f"ready-{seed}").touch()
    while not (sync / "go").exists():
        time.sleep(0.001)
    study, problem, created = setup_study(spec, PROBLEM)
    res = run_worker(spec, study, problem)
    print(json.dumps({"created": created, "states": res.states}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
