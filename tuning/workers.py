"""Running a tuning study: set-up (problem recorded, centre preset enqueued), one worker, or many processes.

A study records its :class:`~scara_gym.tuning.objectives.Problem` as a user attribute when it is created, so
every worker (this process, ``--n-jobs`` child processes, other machines on a shared storage) rebuilds the
same objective from the storage alone. ``--n-jobs N`` starts N worker processes (each with one numba thread:
a trial costs ~1 ms of simulation next to ~20-40 ms of Optuna bookkeeping, so processes, not threads, are
what scale); each worker seeds its sampler with ``seed + rank``.

Run as ``python -m scara_gym.tuning.workers SPEC_JSON RANK`` by :func:`run_workers`; prints its
:class:`~scara_gym.tuning.study.RunResult` as one JSON line.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from types import FrameType

import numpy as np
import optuna
from optuna.trial import TrialState

from scara_gym.errors import ParameterError
from scara_gym.tuning.batch import DEFAULT_BATCH_SIZE, optimize_batched
from scara_gym.tuning.objectives import PROBLEM_ATTR, Problem
from scara_gym.tuning.study import (
    CONSTRAINT_SAMPLERS,
    DEFAULT_GRACE_S,
    DEFAULT_HEARTBEAT_S,
    Progress,
    RunResult,
    create_or_load_study,
    make_sampler,
    open_checked_storage,
    open_storage,
    optimize,
    parse_storage,
    wait_for_study_attr,
)

ORIGIN_ATTR = "origin"
"""Trial user attribute of the enqueued trials: 'centre preset', 'feasible start'."""
N_STARTS = 2
"""Feasible starts enqueued after the centre preset when a study is created (the best feasible candidates
of :meth:`SearchSpace.start_candidates <scara_gym.tuning.space.SearchSpace.start_candidates>`)."""


def sampler_seed(seed: int | None, rank: int, n_trials: int) -> int | None:
    """The sampler seed of worker ``rank`` joining a study that already holds ``n_trials`` trials.

    ``seed + rank`` for a new study (0 trials: reproducible runs); otherwise a seed derived from (seed, rank,
    n_trials), so that resuming a study with the same ``--seed`` continues the search instead of drawing
    the first run's parameters again.
    """
    if seed is None:
        return None
    if n_trials == 0:
        return seed + rank
    return int(np.random.SeedSequence([seed, rank, n_trials]).generate_state(1)[0])


def feasible_starts(problem: Problem, n: int = N_STARTS) -> list[dict[str, float]]:
    """Up to ``n`` start candidates of the problem's space that satisfy all its constraints, best first
    (empty when the problem has no constraint but divergence)."""
    if problem.objective.constraint == "none" and not problem.objective.envelope:
        return []
    cands = problem.space.start_candidates()
    if not cands:
        return []
    sc = problem.build().score_raw(cands)
    order = [i for i in np.argsort(sc.values[:, 0], kind="stable") if sc.feasible[i]]
    return [cands[i] for i in order[:n]]


@dataclass(frozen=True)
class WorkerSpec:
    """Everything a worker needs besides the stored problem (JSON-serialisable, passed to child processes).

    ``n_trials`` counts this worker's trials; ``max_trials`` stops every worker once the study holds that
    many COMPLETE trials; ``heartbeat_interval`` None turns heartbeats off; ``batch_size`` trials are asked
    and scored together (:mod:`scara_gym.tuning.batch`; None: Optuna's one-trial-at-a-time loop);
    ``numba_threads`` None: all cores.
    """

    storage: str | None
    study_name: str
    sampler: str = "tpe"
    seed: int | None = 0
    n_trials: int | None = None
    timeout: float | None = None
    max_trials: int | None = None
    heartbeat_interval: int | None = DEFAULT_HEARTBEAT_S
    grace_period: int | None = DEFAULT_GRACE_S
    numba_threads: int | None = 1
    batch_size: int | None = DEFAULT_BATCH_SIZE

    def to_json(self) -> str:
        """JSON form."""
        return json.dumps(dataclasses.asdict(self))

    @classmethod
    def from_json(cls, text: str) -> WorkerSpec:
        """Inverse of :meth:`to_json`."""
        return cls(**json.loads(text))


def _open(spec: WorkerSpec, *, create: bool) -> optuna.storages.BaseStorage:
    return open_checked_storage(
        spec.storage, create=create, heartbeat_interval=spec.heartbeat_interval, grace_period=spec.grace_period
    )


def open_spec_storage(spec: WorkerSpec, *, create: bool = True) -> optuna.storages.BaseStorage:
    """Validate and open the storage of ``spec`` (ParameterError, and nothing created, if it is unusable)."""
    return _open(spec, create=create)


def stored_problem(storage: optuna.storages.BaseStorage, name: str) -> Problem | None:
    """The problem recorded by study ``name`` if that study exists in ``storage``, else None."""
    names = {s.study_name for s in optuna.get_all_study_summaries(storage, include_best_trial=False)}
    if name not in names:
        return None
    return Problem.from_dict(wait_for_study_attr(optuna.load_study(storage=storage, study_name=name), PROBLEM_ATTR))


def setup_study(
    spec: WorkerSpec, problem: Problem, storage: optuna.storages.BaseStorage | None = None
) -> tuple[optuna.Study, Problem, bool]:
    """Create the study (recording ``problem``, enqueuing the centre preset and the feasible starts) or load it.

    Returns (study, the problem the study holds, created). A loaded study keeps its stored problem; the
    caller decides whether a differing ``problem`` is an error. The sampler is seeded by
    :func:`sampler_seed` from the number of trials the study held before this run.
    """
    if storage is None:
        storage = _open(spec, create=True)

    def on_create(study: optuna.Study) -> None:
        starts = feasible_starts(problem)
        study.set_user_attr(PROBLEM_ATTR, problem.to_dict())
        names = ["objective"] if problem.objective.kind == "weighted" else ["tracking", "smoothness"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study.set_metric_names(names)
        study.enqueue_trial(problem.space.centre_raw(), user_attrs={ORIGIN_ATTR: "centre preset"})
        for raw in starts:
            study.enqueue_trial(raw, user_attrs={ORIGIN_ATTR: "feasible start"})

    sampler = make_sampler(spec.sampler, spec.seed, n_objectives=problem.objective.n_objectives)
    study, created = create_or_load_study(
        storage, spec.study_name, problem.objective.directions, sampler, on_create=on_create
    )
    stored = Problem.from_dict(wait_for_study_attr(study, PROBLEM_ATTR))
    if not created:
        n = len(study.get_trials(deepcopy=False))
        study.sampler = make_sampler(
            spec.sampler, sampler_seed(spec.seed, 0, n), n_objectives=stored.objective.n_objectives
        )
    return study, stored, created


def load_worker_study(spec: WorkerSpec, rank: int = 0) -> tuple[optuna.Study, Problem]:
    """Load an existing study for a worker of rank ``rank`` (sampler seeded with seed + rank)."""
    storage = _open(spec, create=False)
    from scara_gym.tuning.study import load_study

    probe = load_study(storage, spec.study_name)
    problem = Problem.from_dict(wait_for_study_attr(probe, PROBLEM_ATTR))
    seed = sampler_seed(spec.seed, rank, len(probe.get_trials(deepcopy=False)))
    sampler = make_sampler(spec.sampler, seed, n_objectives=problem.objective.n_objectives)
    return optuna.load_study(storage=storage, study_name=spec.study_name, sampler=sampler), problem


def run_worker(
    spec: WorkerSpec,
    study: optuna.Study | None = None,
    problem: Problem | None = None,
    *,
    rank: int = 0,
    progress: Progress | None = None,
) -> RunResult:
    """Run one worker's trials on the study (loaded from the storage unless given)."""
    if spec.numba_threads is not None:
        import numba

        numba.set_num_threads(max(1, min(spec.numba_threads, numba.config.NUMBA_NUM_THREADS)))
    if study is None or problem is None:
        study, problem = load_worker_study(spec, rank)
    objective = problem.build(set_constraints=spec.sampler in CONSTRAINT_SAMPLERS)
    if spec.batch_size is not None:
        return optimize_batched(
            study,
            objective,
            batch_size=spec.batch_size,
            n_trials=spec.n_trials,
            timeout=spec.timeout,
            max_trials=spec.max_trials,
            progress=progress,
        )
    return optimize(
        study, objective, n_trials=spec.n_trials, timeout=spec.timeout, max_trials=spec.max_trials, progress=progress
    )


def _split(n: int | None, k: int) -> list[int | None]:
    if n is None:
        return [None] * k
    return [n // k + (1 if r < n % k else 0) for r in range(k)]


def _spawn(spec: WorkerSpec, n_jobs: int) -> list[subprocess.Popen[str]]:
    """Start the worker processes of :func:`run_workers` (rank r gets its share of ``spec.n_trials``)."""
    procs = []
    for rank, n in enumerate(_split(spec.n_trials, n_jobs)):
        if n == 0:
            continue
        child = dataclasses.replace(spec, n_trials=n)
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "scara_gym.tuning.workers", child.to_json(), str(rank)],
                stdout=subprocess.PIPE,
                start_new_session=True,
                text=True,
            )
        )
    return procs


def _forwarder(procs: list[subprocess.Popen[str]], got: list[int]) -> Callable[[int, FrameType | None], None]:
    """A signal handler that forwards the first SIGINT/SIGTERM to the live workers as SIGTERM (recorded in ``got``)."""

    def forward(signum: int, frame: FrameType | None) -> None:
        if not got:
            got.append(signum)
            for p in procs:
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)

    return forward


def _best_feasible(study: optuna.Study) -> float | None:
    """The best feasible value of a single-objective study (Optuna filters by the constraints), else None."""
    if len(study.directions) != 1:
        return None
    try:
        return study.best_value
    except ValueError:  # nothing complete, or no feasible trial yet
        return None


def _collect(procs: list[subprocess.Popen[str]], outs: list[str]) -> dict[str, int]:
    """Sum the workers' trial counts by state from their last JSON line (RuntimeError if one failed)."""
    states: dict[str, int] = {}
    for p, out in zip(procs, outs, strict=True):
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        if p.returncode != 0 or not lines:
            raise RuntimeError(f"worker process {p.args[-1]} exited with status {p.returncode}")
        for k, v in json.loads(lines[-1])["states"].items():
            states[k] = states.get(k, 0) + v
    return states


def run_workers(spec: WorkerSpec, n_jobs: int, progress: Progress | None = None, poll_s: float = 0.5) -> RunResult:
    """Run ``n_jobs`` worker processes on the (existing) study; ``spec.n_trials`` is split between them.

    The children run in their own sessions; SIGINT/SIGTERM to this process are forwarded once as SIGTERM,
    so each child ends its trial in flight as FAIL. Returns the summed result.
    """
    if n_jobs < 1:
        raise ParameterError(f"n_jobs must be >= 1, got {n_jobs}")
    ss = parse_storage(spec.storage)
    storage = open_storage(ss, heartbeat_interval=None)
    study = optuna.load_study(storage=storage, study_name=spec.study_name)
    sid = storage.get_study_id_from_name(spec.study_name)
    done_states = (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED)

    def n_done() -> int:
        return sum(storage.get_n_trials(sid, s) for s in done_states)

    seen = n_done()
    t0 = time.perf_counter()
    procs = _spawn(spec, n_jobs)
    got: list[int] = []
    forward = _forwarder(procs, got)
    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while any(p.poll() is None for p in procs):
            time.sleep(poll_s)
            if progress is not None:
                now = n_done()
                progress.update(now - seen, _best_feasible(study))
                seen = now
        outs = [p.communicate()[0] for p in procs]
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    states = _collect(procs, outs)
    if progress is not None:
        progress.update(n_done() - seen)
    return RunResult(states, got[0] if got else None, time.perf_counter() - t0)


def _main(argv: list[str]) -> int:
    spec, rank = WorkerSpec.from_json(argv[0]), int(argv[1])
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    res = run_worker(spec, rank=rank)
    print(json.dumps(dataclasses.asdict(res)), flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover - exercised through run_workers in the tests
    raise SystemExit(_main(sys.argv[1:]))


__all__ = [
    "N_STARTS",
    "ORIGIN_ATTR",
    "WorkerSpec",
    "feasible_starts",
    "load_worker_study",
    "open_spec_storage",
    "run_worker",
    "run_workers",
    "sampler_seed",
    "setup_study",
    "stored_problem",
]
