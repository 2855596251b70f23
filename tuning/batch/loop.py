"""The batch loop: ask k trials of the sampler, score their constant sets on every core, tell them, store them.

:func:`optimize_batched` asks each batch of the in-memory :class:`~.mirror.Mirror`, writes it RUNNING to the
storage in one transaction (:class:`~.storage.StoredStudy`), submits its constant sets to the episode queue
(:mod:`.episodes`) as they are asked, and finishes it in one transaction once its trials are told. With a batch
of 1 the sampler sees what it sees under ``study.optimize`` and draws the same trials.

SIGINT/SIGTERM: the batch in flight is recorded as FAIL (user attribute ``interrupted``) and no further
batch starts; an interrupted run loses at most that batch, and resumes from the storage.
"""

from __future__ import annotations

import contextlib
import copy
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numba
import optuna
from optuna.trial import FrozenTrial, TrialState

from scara_gym.errors import ParameterError
from scara_gym.tuning.batch.episodes import new_id
from scara_gym.tuning.batch.mirror import Mirror
from scara_gym.tuning.batch.storage import StoredStudy, trial_id
from scara_gym.tuning.objectives import gather
from scara_gym.tuning.study import RESERVED_ATTR, Interrupt, Progress, RunResult

if TYPE_CHECKING:
    from scara_gym.tuning.objectives import Objective, PendingScores

DEFAULT_BATCH_SIZE = 4
"""Trials asked of the sampler and scored together by default (``--batch-size``): two per core on the
2-core reference machine, few enough that the constant liar keeps TPE's batches apart and that a killed
worker leaves few trials to retry."""


SWITCH_INTERVAL_S = 2e-4
"""The interpreter's GIL switch interval [s] while the batch loop runs (Python's default: 5 ms). The episode
thread takes the GIL between its kernel calls; while the sampler's Python holds it on the asking thread, each
hand-over would otherwise wait for up to the whole interval."""


@contextlib.contextmanager
def _switch_interval(seconds: float) -> Iterator[None]:
    """Set :func:`sys.setswitchinterval` for the block, and restore the caller's after it."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(seconds)
    try:
        yield
    finally:
        sys.setswitchinterval(before)


BATCH_SIZE_MAX = 1024
"""Largest batch (``--batch-size``): a batch's constant sets and episodes are allocated together."""


def check_batch_size(batch_size: int) -> int:
    """``batch_size``, or ParameterError unless it is an integer in [1, :data:`BATCH_SIZE_MAX`].

    Parameters
    ----------
    batch_size : int
        Trials asked per batch.

    Returns
    -------
    int
        ``batch_size``.

    Raises
    ------
    ParameterError
        If it is not such an integer.
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or not 1 <= batch_size <= BATCH_SIZE_MAX:
        raise ParameterError(f"batch size must be an integer in [1, {BATCH_SIZE_MAX}], got {batch_size!r}")
    return batch_size


class _Heartbeat:
    """A thread that records the heartbeat of the batch's RUNNING trials while they are scored."""

    def __init__(self, stored: StoredStudy) -> None:
        self.stored = stored
        self.interval = stored.heartbeat_interval()
        self.ids: list[int] = []
        self.stop = threading.Event()
        self.checked: float | None = None  # time.monotonic() of the last look for stale trials
        self.thread: threading.Thread | None = None
        if self.interval is not None:
            self.thread = threading.Thread(target=self._run, daemon=True)
            self.thread.start()

    def _run(self) -> None:
        assert self.interval is not None
        while not self.stop.wait(self.interval):
            for tid in list(self.ids):
                try:
                    self.stored.record_heartbeat(tid)
                except Exception:  # a missed heartbeat only risks a retry
                    pass

    def stale_check_due(self) -> bool:
        """Whether to look for stale trials now: at the first batch, then once per heartbeat interval of an RDB
        storage (a trial is stale only after the grace period, several intervals long); at every batch for the
        other storages (Optuna's own check, a no-op where heartbeats are off)."""
        if self.interval is None:
            return True
        now = time.monotonic()
        if self.checked is not None and now - self.checked < self.interval:
            return False
        self.checked = now
        return True

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join()


@dataclass
class _Batch:
    """Trials asked and written RUNNING, the constant sets of those within ``max_trials`` submitted."""

    trials: list[optuna.Trial]
    asked: list[FrozenTrial]  # as :meth:`Mirror.start` wrote them
    ids: list[int]  # storage trial ids
    over: list[bool]  # over the common total max_trials: PRUNED unevaluated
    pending: list[PendingScores]  # the sets of the trials not over, in order

    @property
    def run(self) -> list[int]:
        """Indices of the trials scored."""
        return [i for i, over in enumerate(self.over) if not over]


class _Cores:
    """The numba threads of an episode job, read when the job starts: all but one while the batch is still
    being asked (the sampler keeps a core), all once it is asked."""

    def __init__(self) -> None:
        self.all = numba.get_num_threads()  # the asking thread's count (numba's count is thread-local)
        self.asking = True

    def __call__(self) -> int:
        return max(1, self.all - 1) if self.asking else self.all


@dataclass
class _Run:
    """One :func:`optimize_batched` call: what it asks and tells, and how far it has gone.

    ``threads`` None: each trial's set is submitted as soon as it is asked (one episode-queue batch), else the
    batch's sets together once it is asked, on ``threads`` numba threads (pipelined batches)."""

    mirror: Mirror
    objective: Objective
    beat: _Heartbeat
    intr: Interrupt
    batch_size: int
    n_trials: int | None
    timeout: float | None
    max_trials: int | None
    progress: Progress | None
    threads: int | None
    t0: float
    done: int = 0  # trials asked
    stop: bool = False  # no further batch: interrupted, timed out or max_trials reached
    counts: dict[str, int] = field(default_factory=dict)  # told trials by state name

    def batches(self) -> Iterator[_Batch]:
        """Ask batches while the run goes on: each is asked when the caller wants the next one, so that a
        batch's :meth:`tell` may come before or after the next batch is asked."""
        while True:
            timed_out = self.timeout is not None and time.perf_counter() - self.t0 >= self.timeout
            self.stop = self.stop or self.intr.signum is not None or timed_out
            k = 0 if self.stop else self._budget()
            if k <= 0:
                return
            self.done += k
            yield self._ask(k)

    def _budget(self) -> int:
        """Trials the next batch may ask: the batch size, capped by this run's trials left and ``max_trials``."""
        k = self.batch_size if self.n_trials is None else min(self.batch_size, self.n_trials - self.done)
        if self.max_trials is not None:
            k = min(k, self.max_trials - self.mirror.stored.n_complete())
        return k

    def _over_max_trials(self, ids: Sequence[int]) -> list[bool]:
        """For each of the batch's stored trials: whether the COMPLETE trials and the RUNNING trials numbered
        before it already reach ``max_trials`` (the rule of :func:`~scara_gym.tuning.study.optimize`)."""
        if self.max_trials is None:
            return [False] * len(ids)
        return [n >= self.max_trials for n in self.mirror.stored.reserved_before(ids)]

    def _ask(self, k: int) -> _Batch:
        """Ask ``k`` trials, write them RUNNING and submit their constant sets (see the class)."""
        mirror, objective = self.mirror, self.objective
        if self.beat.stale_check_due():
            optuna.storages.fail_stale_trials(mirror.study)
        mirror.sync()
        mirror.claim(k)
        cores, batch = (_Cores(), new_id()) if self.threads is None else (None, None)
        trials, raws, pending = [], [], []
        for i in range(k):
            trials.append(mirror.mem.study.ask())
            raws.append(objective.space.sample(trials[-1]))
            if cores is not None:
                cores.asking = i < k - 1
                pending.append(objective.submit([objective.space.to_params(raws[-1])], cores, batch=batch))
        asked = [copy.deepcopy(mirror.mem.get(trial_id(t))) for t in trials]
        ids = mirror.start(asked)
        self.beat.ids = [*self.beat.ids, *ids]
        over = self._over_max_trials(ids)
        run = [i for i, o in enumerate(over) if not o]
        if cores is not None:  # a trial over max_trials had its episodes run for nothing: it is PRUNED unevaluated
            pending = [pending[i] for i in run]
        elif run:
            pending = [objective.submit([objective.space.to_params(raws[i]) for i in run], self.threads)]
        return _Batch(trials, asked, ids, over, pending)

    def tell(self, b: _Batch) -> None:
        """Score, record, tell and store finished the trials of ``b``, and count them. A trial over the common
        total ``max_trials`` is PRUNED unevaluated (user attribute ``over_max_trials``) and stops the run, an
        interrupted one is FAIL."""
        mem, intr, run, sc = self.mirror.mem, self.intr, b.run, None
        try:
            sc = gather(b.pending) if b.pending else None
        except KeyboardInterrupt:  # the second signal: the batch is recorded as interrupted all the same
            if intr.signum is None:
                raise
        for i, t in enumerate(b.trials):
            if b.over[i]:
                t.set_user_attr(RESERVED_ATTR, self.max_trials)
                mem.study.tell(t, state=TrialState.PRUNED)
            elif intr.signum is not None:
                t.set_user_attr("interrupted", signal.Signals(intr.signum).name)
                mem.study.tell(t, state=TrialState.FAIL)
            else:
                mem.study.tell(t, self.objective.record(t, sc, run.index(i)))
        told = [mem.get(trial_id(t)) for t in b.trials]
        self.mirror.finish(b.asked, told)
        self.beat.ids = [i for i in self.beat.ids if i not in b.ids]
        for t in told:
            self.counts[t.state.name] = self.counts.get(t.state.name, 0) + 1
            if self.progress is not None:
                self.progress.callback(mem.study, t)
        self.stop = any(RESERVED_ATTR in t.user_attrs for t in told) or self.stop


def optimize_batched(
    study: optuna.Study,
    objective: Objective,
    *,
    batch_size: int = DEFAULT_BATCH_SIZE,
    n_trials: int | None,
    timeout: float | None = None,
    max_trials: int | None = None,
    progress: Progress | None = None,
    pipeline: bool = False,
) -> RunResult:
    """Run trials in batches until ``n_trials`` (this call), ``timeout`` [s] (no batch starts after it) or
    ``max_trials`` COMPLETE trials in the study; the same contract as :func:`~scara_gym.tuning.study.optimize`.

    Each batch: stale trials failed (and retried), the mirror synchronised, up to ``batch_size`` trials asked,
    each trial's constant set submitted as soon as it is asked (its episodes run on the cores the sampler leaves
    while the next ones are asked; the rest of the batch's sets share one kernel call on every core once the
    batch is asked), the certificates computed while the episodes finish, each trial recorded and told. The
    scores are those of one ``objective.score`` of the batch's sets, bit for bit.

    With ``pipeline`` the next batch is asked while a batch's episodes run (on all numba threads but one): the
    sampler then sees the batch in flight only as running trials (the constant liar), so it draws other trials
    than without, and an interrupt fails the two batches in flight. Off by default: on the default problem it
    runs faster but finds worse bests (``experiments/faster_asks.py``).

    Parameters
    ----------
    study : optuna.Study
        The study.
    objective : Objective
        Its objective.
    batch_size : int
        Trials asked per batch, in [1, :data:`BATCH_SIZE_MAX`].
    n_trials, timeout, max_trials, progress
        As :func:`~scara_gym.tuning.study.optimize`.
    pipeline : bool
        Ask the next batch while a batch's episodes run.

    Returns
    -------
    RunResult
        The trials finished by state and the signal, if one stopped it.

    Raises
    ------
    ParameterError
        If ``batch_size`` is not accepted.
    """
    check_batch_size(batch_size)
    threads = max(1, numba.get_num_threads() - 1) if pipeline else None
    mirror = Mirror(study)
    t0 = time.perf_counter()
    beat = _Heartbeat(mirror.stored)
    try:
        with Interrupt() as intr, warnings.catch_warnings(), _switch_interval(SWITCH_INTERVAL_S):
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            run = _Run(mirror, objective, beat, intr, batch_size, n_trials, timeout, max_trials, progress, threads, t0)
            batches = run.batches()
            if not pipeline:
                for b in batches:
                    run.tell(b)
            else:
                flight = next(batches, None)
                while flight is not None:
                    asked_meanwhile = next(batches, None)  # while the episodes of the batch in flight run
                    run.tell(flight)
                    flight = asked_meanwhile
            return RunResult(run.counts, intr.signum, time.perf_counter() - t0)
    finally:
        beat.close()


__all__ = ["BATCH_SIZE_MAX", "DEFAULT_BATCH_SIZE", "SWITCH_INTERVAL_S", "check_batch_size", "optimize_batched"]
