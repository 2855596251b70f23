"""Batched trials: ask k trials of the sampler, score their constant sets on every core, tell them.

The sampler runs on an in-memory mirror of the study, so asking k trials (and each ``suggest``) costs no
storage round trip. The mirror is brought up to date from the storage at the start of every batch: the
trials other workers added or finished since (read as one delta), and the queued (WAITING) trials this
batch claims, which the mirror then pops exactly as Optuna pops its queue. With a batch of 1 the sampler
sees what it sees under ``study.optimize`` and draws the same trials.

RDB storages (SQLite, PostgreSQL) see a batch as two transactions: its trials are written RUNNING with
their parameters (and heartbeats) once it is asked, while its episodes run, and finished after. A worker
killed mid-batch leaves RUNNING trials that the next worker fails after the grace period and retries with
the same parameters; other workers' samplers see the batch in flight (the constant liar). The journal
storage gets the same writes through Optuna's public storage calls.

SIGINT/SIGTERM: the batch in flight is recorded as FAIL (user attribute ``interrupted``) and no further
batch starts; an interrupted run loses at most that batch, and resumes from the storage.
"""

from __future__ import annotations

import contextlib
import copy
import datetime
import json
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numba
import optuna
from optuna.storages import InMemoryStorage, RDBStorage
from optuna.trial import FrozenTrial, TrialState

from scara_gym.errors import ParameterError
from scara_gym.tuning.objectives import gather
from scara_gym.tuning.study import RESERVED_ATTR, Interrupt, Progress, RunResult, reserved_before, storage_backend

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
    """Return ``batch_size`` or raise ParameterError (an integer in [1, :data:`BATCH_SIZE_MAX`])."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or not 1 <= batch_size <= BATCH_SIZE_MAX:
        raise ParameterError(f"batch size must be an integer in [1, {BATCH_SIZE_MAX}], got {batch_size!r}")
    return batch_size


class _Mirror:
    """An in-memory copy of a stored study that the sampler works on (storage trial ids <-> mirror ids)."""

    def __init__(self, study: optuna.Study) -> None:
        self.study = study
        self.storage = storage_backend(study._storage)
        self.sid = study._study_id
        self.rdb = isinstance(self.storage, RDBStorage)
        self.mem = optuna.create_study(storage=InMemoryStorage(), directions=study.directions, sampler=study.sampler)
        self.to_mem: dict[int, int] = {}  # storage trial id -> mirror trial id
        self.to_store: dict[int, int] = {}  # mirror trial id -> storage trial id
        self.mine: set[int] = set()  # storage ids this worker writes
        self.open: set[int] = set()  # other workers' storage ids mirrored unfinished (re-read at each sync)
        self.waiting: dict[int, FrozenTrial] = {}  # queued storage trials not claimed yet
        self.claimed: dict[int, FrozenTrial] = {}  # mirror id -> the queued storage trial it was claimed as
        self.last = -1

    def _delta(self) -> list[FrozenTrial]:
        """The storage trials added since the last sync, plus the re-read unfinished and queued ones."""
        again = self.open | set(self.waiting)
        if self.rdb:
            if self.last < 0:  # the first sync reads the whole study
                return list(self.storage._get_trials(self.sid, None, again, self.last))
            new = _new_trial_ids(self.storage, self.sid, self.last)
            others = {tid for tid in new if tid not in self.mine}  # this worker's own trials are not re-read
            self.last = max([self.last, *new])
            if not (others or again):
                return []
            return list(self.storage._get_trials(self.sid, None, again | others, self.last))
        return [
            t
            for t in self.storage.get_all_trials(self.sid, deepcopy=False)
            if t._trial_id > self.last or t._trial_id in again
        ]

    def sync(self) -> None:
        """Mirror other workers' new and progressed trials; remember the queued ones."""
        for t in sorted(self._delta(), key=lambda t: t._trial_id):
            tid = t._trial_id
            self.last = max(self.last, tid)
            self.waiting.pop(tid, None)
            if tid in self.mine:
                continue
            if t.state == TrialState.WAITING:
                self.waiting[tid] = t
                continue
            if tid in self.to_mem:
                mid = self.to_mem[tid]
                mirrored = copy.deepcopy(t)
                mirrored.number, mirrored._trial_id = self.mem._storage.get_trial(mid).number, mid
                self.mem._storage._set_trial(mid, mirrored)  # type: ignore[attr-defined]
            else:
                mid = self.mem._storage.create_new_trial(self.mem._study_id, template_trial=t)
                self.to_mem[tid], self.to_store[mid] = mid, tid
            if t.state.is_finished():
                self.open.discard(tid)
            else:
                self.open.add(tid)

    def claim(self, k: int) -> None:
        """Claim up to ``k`` queued storage trials (atomically, as Optuna pops its queue) into the mirror's queue."""
        for tid in sorted(self.waiting)[:k] if k > 0 else []:
            t = self.waiting.pop(tid)
            try:
                if not self.storage.set_trial_state_values(tid, state=TrialState.RUNNING):
                    continue
            except optuna.exceptions.UpdateFinishedTrialError:
                continue
            queued = copy.deepcopy(t)
            queued.state, queued.datetime_start = TrialState.WAITING, None
            mid = self.mem._storage.create_new_trial(self.mem._study_id, template_trial=queued)
            self.to_mem[tid], self.to_store[mid] = mid, tid
            self.claimed[mid] = t
            self.mine.add(tid)

    def queued(self) -> int:
        """Claimed trials waiting in the mirror's queue."""
        return len(self.mem._storage.get_all_trials(self.mem._study_id, deepcopy=False, states=(TrialState.WAITING,)))

    def start(self, trials: Sequence[FrozenTrial]) -> list[int]:
        """Write the asked trials to the storage as RUNNING with their parameters; their storage ids."""
        new = [t for t in trials if t._trial_id not in self.to_store]
        claimed = [t for t in trials if t._trial_id in self.to_store]
        ids = (
            _rdb_start(self.storage, self.sid, new, claimed, self.to_store, self.claimed)
            if self.rdb
            else _api_start(self.storage, self.sid, new, claimed, self.to_store, self.claimed)
        )
        for t, tid in zip(new, ids, strict=True):
            self.to_mem[tid], self.to_store[t._trial_id] = t._trial_id, tid
            self.mine.add(tid)
        return [self.to_store[t._trial_id] for t in trials]

    def finish(self, asked: Sequence[FrozenTrial], trials: Sequence[FrozenTrial]) -> None:
        """Write the finished mirror trials (attributes, values, state) to the storage; ``asked``: the same
        trials as :meth:`start` wrote them."""
        items = [(self.to_store[t._trial_id], a, t) for a, t in zip(asked, trials, strict=True)]
        if self.rdb:
            _rdb_finish(self.storage, self.sid, items)
        else:
            _api_finish(self.storage, [(tid, t) for tid, _, t in items])


def _new_trial_ids(storage: Any, sid: int, last: int) -> list[int]:
    """Ids of the study's stored trials above ``last`` (one query of ids only)."""
    import sqlalchemy
    from optuna.storages._rdb import models
    from optuna.storages._rdb.storage import _create_scoped_session

    trials = models.TrialModel
    query = sqlalchemy.select(trials.trial_id).where(trials.study_id == sid, trials.trial_id > last)
    with _create_scoped_session(storage.scoped_session) as session:
        return [int(i) for i in session.execute(query).scalars().all()]


def _param_rows(tid: int, t: FrozenTrial) -> list[dict[str, Any]]:
    from optuna.distributions import distribution_to_json

    return [
        {
            "trial_id": tid,
            "param_name": name,
            "param_value": t.distributions[name].to_internal_repr(value),
            "distribution_json": distribution_to_json(t.distributions[name]),
        }
        for name, value in t.params.items()
    ]


def _attr_rows(tid: int, attrs: dict[str, Any]) -> list[dict[str, Any]]:
    return [{"trial_id": tid, "key": k, "value_json": json.dumps(v)} for k, v in attrs.items()]


def _insert(session: Any, model: Any, rows: list[dict[str, Any]]) -> None:
    if rows:
        import sqlalchemy

        session.execute(sqlalchemy.insert(model), rows)


def _rdb_start(
    storage: Any,
    sid: int,
    new: Sequence[FrozenTrial],
    claimed: Sequence[FrozenTrial],
    to_store: dict[int, int],
    stored: dict[int, FrozenTrial],
) -> list[int]:
    """One transaction: insert the new trials RUNNING (parameters, attributes, heartbeat); give the claimed
    ones their parameters. Parameters are inserted in bulk: the mirror has checked their distributions."""
    from optuna.storages._rdb import models
    from optuna.storages._rdb.storage import _create_scoped_session

    hb = storage.get_heartbeat_interval() is not None
    ids = []
    params: list[dict[str, Any]] = []
    user: list[dict[str, Any]] = []
    system: list[dict[str, Any]] = []
    with _create_scoped_session(storage.scoped_session) as session:
        models.StudyModel.find_or_raise_by_id(sid, session, for_update=True)
        for t in new:
            row = models.TrialModel(
                study_id=sid, number=None, state=TrialState.RUNNING, datetime_start=t.datetime_start
            )
            session.add(row)
            session.flush()
            row.number = row.count_past_trials(session)
            ids.append(row.trial_id)
            params += _param_rows(row.trial_id, t)
            user += _attr_rows(row.trial_id, t.user_attrs)
            system += _attr_rows(row.trial_id, t.system_attrs)
        for t in claimed:
            tid, was = to_store[t._trial_id], stored[t._trial_id]
            params += [r for r in _param_rows(tid, t) if r["param_name"] not in was.params]  # a retry has its own
            for attrs, old, model, rows in (
                (t.user_attrs, was.user_attrs, models.TrialUserAttributeModel, user),
                (t.system_attrs, was.system_attrs, models.TrialSystemAttributeModel, system),
            ):
                for k, v in attrs.items():
                    if k in old and old[k] != v:
                        storage._set_trial_attr_without_commit(session, model, tid, k, v)
                rows += _attr_rows(tid, {k: v for k, v in attrs.items() if k not in old})
        session.flush()
        _insert(session, models.TrialParamModel, params)
        _insert(session, models.TrialUserAttributeModel, user)
        _insert(session, models.TrialSystemAttributeModel, system)
        if hb:
            _insert(session, models.TrialHeartbeatModel, [{"trial_id": tid} for tid in ids])
    return ids


def _rdb_finish(storage: Any, sid: int, items: Sequence[tuple[int, FrozenTrial, FrozenTrial]]) -> None:
    """One transaction: final state, values and the attributes set since the start of the batch's trials still
    RUNNING in the storage (a trial another worker failed as stale meanwhile is left as it is)."""
    import sqlalchemy
    from optuna.storages._rdb import models
    from optuna.storages._rdb.storage import _create_scoped_session

    now = datetime.datetime.now()
    trials = models.TrialModel.__table__
    values: list[dict[str, Any]] = []
    user: list[dict[str, Any]] = []
    system: list[dict[str, Any]] = []
    with _create_scoped_session(storage.scoped_session) as session:
        for tid, before, t in items:
            claim = (
                sqlalchemy.update(trials)
                .where(trials.c.trial_id == tid, trials.c.state == TrialState.RUNNING)
                .values(state=t.state, datetime_complete=now)
            )
            if session.execute(claim).rowcount != 1:
                continue
            for k, v in enumerate(t.values or ()):
                stored, kind = models.TrialValueModel.value_to_stored_repr(v)
                values.append({"trial_id": tid, "objective": k, "value": stored, "value_type": kind})
            for rows, attrs, old, model in (
                (user, t.user_attrs, before.user_attrs, models.TrialUserAttributeModel),
                (system, t.system_attrs, before.system_attrs, models.TrialSystemAttributeModel),
            ):
                table = model.__table__
                for k, v in attrs.items():
                    if k in old and old[k] != v:  # rare: an attribute the batch changed
                        change = sqlalchemy.update(table).where(table.c.trial_id == tid, table.c.key == k)
                        session.execute(change.values(value_json=json.dumps(v)))
                rows += _attr_rows(tid, {k: v for k, v in attrs.items() if k not in old})
        _insert(session, models.TrialValueModel, values)
        _insert(session, models.TrialUserAttributeModel, user)
        _insert(session, models.TrialSystemAttributeModel, system)


def _api_start(
    storage: Any,
    sid: int,
    new: Sequence[FrozenTrial],
    claimed: Sequence[FrozenTrial],
    to_store: dict[int, int],
    stored: dict[int, FrozenTrial],
) -> list[int]:
    """:func:`_rdb_start` through the public storage calls (storages without sessions)."""
    ids = [storage.create_new_trial(sid, template_trial=t) for t in new]
    for t in claimed:
        tid, was = to_store[t._trial_id], stored[t._trial_id]
        for name, value in t.params.items():
            if name in was.params:  # a retried trial is queued with its parameters
                continue
            dist = t.distributions[name]
            storage.set_trial_param(tid, name, dist.to_internal_repr(value), dist)
    return ids


def _api_finish(storage: Any, items: Sequence[tuple[int, FrozenTrial]]) -> None:
    """:func:`_rdb_finish` through the public storage calls."""
    for tid, t in items:
        try:
            for key, value in t.user_attrs.items():
                storage.set_trial_user_attr(tid, key, value)
            for key, value in t.system_attrs.items():
                storage.set_trial_system_attr(tid, key, value)
            storage.set_trial_state_values(tid, t.state, t.values)
        except optuna.exceptions.UpdateFinishedTrialError:
            continue


class _Heartbeat:
    """A thread that records the heartbeat of the batch's RUNNING trials while they are scored."""

    def __init__(self, storage: Any) -> None:
        self.storage = storage
        self.interval = storage.get_heartbeat_interval() if isinstance(storage, RDBStorage) else None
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
                    self.storage.record_heartbeat(tid)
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


def _budget(mirror: _Mirror, batch_size: int, left: int | None, max_trials: int | None) -> int:
    """Trials the next batch may ask: the batch size, capped by this run's trials left and ``max_trials``."""
    k = batch_size if left is None else min(batch_size, left)
    if max_trials is not None:
        k = min(k, max_trials - mirror.storage.get_n_trials(mirror.sid, TrialState.COMPLETE))
    return k


def _over_max_trials(mirror: _Mirror, ids: Sequence[int], max_trials: int | None) -> list[bool]:
    """For each of the batch's stored trials: whether the COMPLETE trials and the RUNNING or queued trials numbered
    before it already reach ``max_trials`` (the rule of :func:`~scara_gym.tuning.study.optimize`)."""
    if max_trials is None:
        return [False] * len(ids)
    return [n >= max_trials for n in reserved_before(mirror.storage, mirror.sid, ids)]


@dataclass
class _Batch:
    """Trials asked and written RUNNING, the constant sets of those within ``max_trials`` submitted."""

    trials: list[optuna.Trial]
    asked: list[FrozenTrial]  # as :meth:`_Mirror.start` wrote them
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


def _ask(
    mirror: _Mirror, objective: Objective, k: int, beat: _Heartbeat, max_trials: int | None, threads: int | None
) -> _Batch:
    """Ask ``k`` trials, write them RUNNING and submit their constant sets: each as soon as it is asked, so that
    its episodes run while the next trials are asked (``threads`` None), or all together once the batch is
    asked, on ``threads`` numba threads."""
    if beat.stale_check_due():
        optuna.storages.fail_stale_trials(mirror.study)
    mirror.sync()
    mirror.claim(k)
    cores = _Cores() if threads is None else None
    trials, raws, pending = [], [], []
    for i in range(k):
        trials.append(mirror.mem.ask())
        raws.append(objective.space.sample(trials[-1]))
        if cores is not None:
            cores.asking = i < k - 1
            pending.append(objective.submit([objective.space.to_params(raws[-1])], cores))
    asked = [copy.deepcopy(mirror.mem._storage.get_trial(t._trial_id)) for t in trials]
    ids = mirror.start(asked)
    beat.ids = [*beat.ids, *ids]
    over = _over_max_trials(mirror, ids, max_trials)
    run = [i for i, o in enumerate(over) if not o]
    if cores is not None:  # a trial over max_trials had its episodes run for nothing: it is PRUNED unevaluated
        pending = [pending[i] for i in run]
    elif run:
        pending = [objective.submit([objective.space.to_params(raws[i]) for i in run], threads)]
    return _Batch(trials, asked, ids, over, pending)


def _tell(
    mirror: _Mirror, objective: Objective, b: _Batch, intr: Interrupt, beat: _Heartbeat, max_trials: int | None
) -> list[FrozenTrial]:
    """Score, record, tell and store finished the trials of ``b``; the told trials. A trial over the common total
    ``max_trials`` is PRUNED unevaluated (user attribute ``over_max_trials``), an interrupted one FAIL."""
    run, sc = b.run, None
    try:
        sc = gather(b.pending) if b.pending else None
    except KeyboardInterrupt:  # the second signal: the batch is recorded as interrupted all the same
        if intr.signum is None:
            raise
    for i, t in enumerate(b.trials):
        if b.over[i]:
            t.set_user_attr(RESERVED_ATTR, max_trials)
            mirror.mem.tell(t, state=TrialState.PRUNED)
        elif intr.signum is not None:
            t.set_user_attr("interrupted", signal.Signals(intr.signum).name)
            mirror.mem.tell(t, state=TrialState.FAIL)
        else:
            mirror.mem.tell(t, objective.record(t, sc, run.index(i)))
    told = [mirror.mem._storage.get_trial(t._trial_id) for t in b.trials]
    mirror.finish(b.asked, told)
    beat.ids = [i for i in beat.ids if i not in b.ids]
    return told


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
    """
    check_batch_size(batch_size)
    threads = max(1, numba.get_num_threads() - 1) if pipeline else None
    mirror = _Mirror(study)
    counts: dict[str, int] = {}
    t0 = time.perf_counter()
    beat = _Heartbeat(mirror.storage)

    def tally(told: list[FrozenTrial]) -> bool:
        """Count the told trials; whether one found ``max_trials`` reached."""
        for t in told:
            counts[t.state.name] = counts.get(t.state.name, 0) + 1
            if progress is not None:
                progress.callback(mirror.mem, t)
        return any(RESERVED_ATTR in t.user_attrs for t in told)

    try:
        with Interrupt() as intr, warnings.catch_warnings(), _switch_interval(SWITCH_INTERVAL_S):
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            done, stop, flight = 0, False, None
            while True:
                stop = stop or intr.signum is not None or (timeout is not None and time.perf_counter() - t0 >= timeout)
                left = None if n_trials is None else n_trials - done
                k = 0 if stop else _budget(mirror, batch_size, left, max_trials)
                nxt = _ask(mirror, objective, k, beat, max_trials, threads) if k > 0 else None
                done += max(k, 0)
                if not pipeline and nxt is not None:
                    flight, nxt = nxt, None
                if flight is not None:
                    stop = tally(_tell(mirror, objective, flight, intr, beat, max_trials)) or stop
                elif nxt is None:
                    break
                flight = nxt
            return RunResult(counts, intr.signum, time.perf_counter() - t0)
    finally:
        beat.close()


__all__ = ["BATCH_SIZE_MAX", "DEFAULT_BATCH_SIZE", "SWITCH_INTERVAL_S", "check_batch_size", "optimize_batched"]
