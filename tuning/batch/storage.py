"""The workbench's wall around Optuna's storages: every private Optuna name and every SQL statement of the project.

Optuna's public storage API costs one transaction per parameter, attribute and state change, has no way to read
the trials added since a given one, and leaves two races open on SQLite. The workbench needs more, and this
module is the one place where it reaches past the public API:

- :class:`WorkbenchRDBStorage`: the RDB storage with heartbeats from the moment a trial is RUNNING and atomic
  state changes on SQLite (it overrides ``RDBStorage._create_new_trial`` and ``_get_stale_trial_ids``);
  :class:`SqliteConnector` opens its SQLite connections (WAL journal, ``synchronous=NORMAL``).
- :class:`StoredStudy`: a study's stored trials as the batch loop reads and writes them (the trials added
  since a trial id, a batch started and finished in one transaction each, the ``--max-trials`` count).
- :class:`MemoryStudy`: the in-memory study the batch loop's sampler works on, with the two writes Optuna's
  public API lacks (a trial replaced in place, a trial added from a template).
- :func:`trial_id`, :func:`study_id`, :func:`storage_backend`, :func:`reserved_before`, :func:`count_trials`.

:data:`PRIVATE_NAMES` lists each private name used here; ``tests/test_tuning_storage.py`` exercises each on the
installed Optuna and names the one that broke. The versions tested are stated with the ``tuning`` extra in
pyproject.toml.
"""

from __future__ import annotations

import bisect
import datetime
import json
import sqlite3
from collections.abc import Sequence
from typing import Any

import optuna
from optuna.storages import InMemoryStorage, RDBStorage
from optuna.trial import FrozenTrial, TrialState

from scara_gym.tuning.batch.records import Claimed as Claimed
from scara_gym.tuning.batch.records import Finished as Finished
from scara_gym.tuning.batch.records import attr_rows, param_rows

PRIVATE_NAMES = (
    "optuna.storages._rdb.storage._create_scoped_session",
    "optuna.storages._rdb.models",
    "optuna.storages._cached_storage._CachedStorage",
    "RDBStorage._create_new_trial",
    "RDBStorage._get_stale_trial_ids",
    "RDBStorage._get_trials",
    "RDBStorage._set_trial_attr_without_commit",
    "InMemoryStorage._set_trial",
    "_CachedStorage._backend",
    "Study._storage",
    "Study._study_id",
    "FrozenTrial._trial_id",
)
"""Every private Optuna name this module uses (and no other module of the project does)."""

SQLITE_TIMEOUT_S = 60.0
"""How long a SQLite connection waits for a lock held by another worker [s]."""


def trial_id(trial: FrozenTrial | optuna.trial.BaseTrial) -> int:
    """The storage id of a trial (Optuna keeps it private; numbers are per study, ids per storage).

    Parameters
    ----------
    trial : FrozenTrial or optuna.trial.BaseTrial
        The trial.

    Returns
    -------
    int
        Its id in the storage.
    """
    return int(trial._trial_id)  # type: ignore[union-attr]


def study_id(study: optuna.Study) -> int:
    """The storage id of a study.

    Parameters
    ----------
    study : optuna.Study
        A study of any storage.

    Returns
    -------
    int
        Its id in the storage.
    """
    return int(study._study_id)


def storage_backend(storage: optuna.storages.BaseStorage) -> optuna.storages.BaseStorage:
    """The storage under Optuna's trial cache (the RDB storage of an RDB-backed study).

    Parameters
    ----------
    storage : optuna.storages.BaseStorage
        A study's storage, cached or not.

    Returns
    -------
    optuna.storages.BaseStorage
        The cache's backend, or ``storage`` itself when it is not a cache.
    """
    from optuna.storages._cached_storage import _CachedStorage

    return storage._backend if isinstance(storage, _CachedStorage) else storage


def study_storage(study: optuna.Study) -> optuna.storages.BaseStorage:
    """The storage of ``study``, under Optuna's trial cache.

    Parameters
    ----------
    study : optuna.Study
        The study, RDB-backed or not.

    Returns
    -------
    optuna.storages.BaseStorage
        :func:`storage_backend` of its storage.
    """
    return storage_backend(study._storage)


def count_trials(study: optuna.Study, state: TrialState) -> int:
    """The number of the study's stored trials in ``state`` (one count query on an RDB storage).

    Parameters
    ----------
    study : optuna.Study
        The study whose stored trials are counted.
    state : TrialState
        The state counted.

    Returns
    -------
    int
        The number of its trials in that state (all workers).
    """
    return int(study._storage.get_n_trials(study._study_id, state))


def reserved_before(storage: optuna.storages.BaseStorage, sid: int, trial_ids: Sequence[int]) -> list[int]:
    """For each RUNNING trial of ``trial_ids`` of the study of id ``sid``: the study's COMPLETE trials plus its RUNNING
    and queued (WAITING) trials numbered before it, read in one snapshot (read apart, a trial that finishes between
    the reads would count in neither); the COMPLETE count alone for a trial that is not RUNNING.

    A queued trial holds its place: it is run by whichever worker claims it, and its claim counts only the trials
    numbered before it. Counting only the RUNNING ones, a trial queued while a later-numbered one was reserved (the
    retry of a trial failed as stale, queued by one worker while another asks new trials) was reserved too once
    claimed, and both ran past ``--max-trials``.

    Parameters
    ----------
    storage : optuna.storages.BaseStorage
        The study's storage (cached or not).
    sid : int
        The study's storage id.
    trial_ids : sequence of int
        Storage ids of trials of that study.

    Returns
    -------
    list of int
        One count per entry of ``trial_ids``, in their order.
    """
    backend = storage_backend(storage)
    states = (TrialState.COMPLETE, TrialState.RUNNING, TrialState.WAITING)
    if isinstance(backend, RDBStorage):
        import sqlalchemy
        from optuna.storages._rdb import models
        from optuna.storages._rdb.storage import _create_scoped_session

        tm = models.TrialModel
        query = sqlalchemy.select(tm.trial_id, tm.number, tm.state).where(tm.study_id == sid, tm.state.in_(states))
        with _create_scoped_session(backend.scoped_session) as session:
            rows = [(int(i), int(n), TrialState(st)) for i, n, st in session.execute(query).all()]
    else:
        rows = [(trial_id(t), t.number, t.state) for t in backend.get_all_trials(sid, deepcopy=False, states=states)]
    complete = sum(1 for _, _, st in rows if st == TrialState.COMPLETE)
    running = {i: n for i, n, st in rows if st == TrialState.RUNNING}
    ahead = sorted(n for _, n, st in rows if st != TrialState.COMPLETE)  # RUNNING or queued
    return [complete + (bisect.bisect_left(ahead, running[i]) if i in running else 0) for i in trial_ids]


class SqliteConnector:
    """Connection factory for SQLite storages: a long busy timeout, WAL journal, synchronous=NORMAL (which triples
    Optuna's trial rate and lets workers on one machine share the file).

    Parameters
    ----------
    path : str
        The SQLite database file; each call opens a new connection to it (busy timeout :data:`SQLITE_TIMEOUT_S` [s]).
    """

    def __init__(self, path: str) -> None:
        self.path = path

    def __call__(self) -> sqlite3.Connection:
        conn = sqlite3.connect(self.path, timeout=SQLITE_TIMEOUT_S, check_same_thread=False)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        return conn


class WorkbenchRDBStorage(RDBStorage):
    """RDBStorage with two fixes for many workers.

    Heartbeats from the moment a trial is RUNNING: upstream Optuna records a trial's first heartbeat only
    when the objective starts, after the sampler has run (tens of ms for TPE), and never fails a RUNNING
    trial that has no heartbeat, so a worker killed in between left it RUNNING forever. Here the heartbeat is
    written right after the trial is created or popped from the queue, and a RUNNING trial that still has
    no heartbeat a grace period after its start is stale too.

    Atomic state changes on SQLite: Python's sqlite3 driver starts a transaction only at the first write, so
    upstream's read-then-write of a trial's state is not atomic there (PostgreSQL uses SELECT ... FOR
    UPDATE): two workers could both pop the same WAITING trial (we saw the enqueued first trial run twice) or
    both fail the same stale trial (and queue two retries). Here those two transitions are single
    conditional UPDATEs (``... WHERE state = 'WAITING'`` / ``'RUNNING'``).
    """

    def _is_sqlite(self) -> bool:
        return self.engine.dialect.name == "sqlite"

    def _create_new_trial(self, study_id: int, template_trial: FrozenTrial | None = None) -> FrozenTrial:
        # the path of both create_new_trial and Optuna's _CachedStorage
        trial = super()._create_new_trial(study_id, template_trial)
        if self.heartbeat_interval is not None and trial.state == TrialState.RUNNING:
            self.record_heartbeat(trial_id(trial))
        return trial

    def _claim(self, trial_id: int, new: TrialState, old: TrialState, stamp: str) -> bool:
        import sqlalchemy

        now = datetime.datetime.now().strftime("%Y-%m-%d %H:%M:%S.%f")
        query = sqlalchemy.text(
            f"UPDATE trials SET state = :new, {stamp} = :now WHERE trial_id = :tid AND state = :old"
        )
        with self.engine.begin() as conn:
            res = conn.execute(query, {"new": new.name, "now": now, "tid": trial_id, "old": old.name})
        return bool(res.rowcount == 1)

    def set_trial_state_values(self, trial_id: int, state: TrialState, values: Sequence[float] | None = None) -> bool:
        """Change a trial's state (and values), atomically on SQLite; record the first heartbeat of a trial set RUNNING.

        Parameters
        ----------
        trial_id : int
            The trial's storage id.
        state : TrialState
            The new state.
        values : sequence of float or None
            The objective values of a finished trial.

        Returns
        -------
        bool
            Whether the state was changed (False: a queued trial another worker has claimed).

        Raises
        ------
        optuna.exceptions.UpdateFinishedTrialError
            If the trial has finished already (on SQLite, failing a trial no longer RUNNING).
        """
        if self._is_sqlite() and state == TrialState.RUNNING:
            ok = self._claim(trial_id, TrialState.RUNNING, TrialState.WAITING, "datetime_start")
        elif self._is_sqlite() and state == TrialState.FAIL and values is None:
            ok = self._claim(trial_id, TrialState.FAIL, TrialState.RUNNING, "datetime_complete")
            if not ok:
                number = self.get_trial(trial_id).number
                raise optuna.exceptions.UpdateFinishedTrialError(
                    f"Trial#{number} has already finished and can not be updated."
                )
        else:
            ok = super().set_trial_state_values(trial_id, state, values)
        if ok and state == TrialState.RUNNING and self.heartbeat_interval is not None:
            self.record_heartbeat(trial_id)
        return ok

    def _get_stale_trial_ids(self, study_id: int) -> list[int]:
        import sqlalchemy

        stale = super()._get_stale_trial_ids(study_id)
        assert self.heartbeat_interval is not None
        grace = self.grace_period if self.grace_period is not None else 2 * self.heartbeat_interval
        cutoff = datetime.datetime.now() - datetime.timedelta(seconds=grace)
        query = sqlalchemy.text(
            "SELECT t.trial_id FROM trials t LEFT JOIN trial_heartbeats h ON h.trial_id = t.trial_id "
            "WHERE t.study_id = :sid AND t.state = 'RUNNING' AND h.trial_id IS NULL AND t.datetime_start < :cutoff"
        )
        with self.engine.connect() as conn:
            orphans = [int(r[0]) for r in conn.execute(query, {"sid": study_id, "cutoff": cutoff})]
        return stale + [t for t in orphans if t not in stale]


class MemoryStudy:
    """An in-memory study (the batch loop's mirror) with the writes its public API lacks.

    Parameters
    ----------
    directions : sequence of optuna.study.StudyDirection
        The study's objective directions.
    sampler : optuna.samplers.BaseSampler
        The sampler the batch loop asks.

    Attributes
    ----------
    study : optuna.Study
        The in-memory study the sampler asks and tells.
    """

    def __init__(self, directions: Sequence[optuna.study.StudyDirection], sampler: optuna.samplers.BaseSampler) -> None:
        self.study = optuna.create_study(storage=InMemoryStorage(), directions=directions, sampler=sampler)
        self._mem: Any = self.study._storage
        self._sid = study_id(self.study)

    def get(self, mid: int) -> FrozenTrial:
        """Trial ``mid`` as the mirror holds it (not a copy: do not change it).

        Parameters
        ----------
        mid : int
            The trial's mirror id.

        Returns
        -------
        FrozenTrial
            The mirror's own trial object.
        """
        return self._mem.get_trial(mid)  # type: ignore[no-any-return]

    def add(self, template: FrozenTrial) -> int:
        """Add a trial made after ``template`` (its state, parameters, attributes).

        Parameters
        ----------
        template : FrozenTrial
            The trial copied.

        Returns
        -------
        int
            The new trial's mirror id.
        """
        return int(self._mem.create_new_trial(self._sid, template_trial=template))

    def replace(self, mid: int, trial: FrozenTrial) -> None:
        """Replace trial ``mid`` by (a copy of) ``trial``, keeping the mirror's number and id.

        Parameters
        ----------
        mid : int
            The mirror id of the trial replaced.
        trial : FrozenTrial
            The trial put in its place (copied).
        """
        import copy

        mirrored = copy.deepcopy(trial)
        mirrored.number, mirrored._trial_id = self._mem.get_trial(mid).number, mid
        self._mem._set_trial(mid, mirrored)


class StoredStudy:
    """A study's stored trials as the batch loop reads and writes them: one query for the trials added since a
    trial id, one transaction to start a batch and one to finish it on RDB storages (SQLite, PostgreSQL);
    Optuna's public storage calls on the others (the journal file).

    Parameters
    ----------
    study : optuna.Study
        The stored study (its storage is read under Optuna's trial cache).
    """

    def __init__(self, study: optuna.Study) -> None:
        self.storage = study_storage(study)
        self.sid = study_id(study)
        self.rdb = isinstance(self.storage, RDBStorage)

    def heartbeat_interval(self) -> int | None:
        """The storage's heartbeat interval.

        Returns
        -------
        int or None
            The interval [s]; None where the storage has no heartbeats.
        """
        return self.storage.get_heartbeat_interval() if isinstance(self.storage, RDBStorage) else None

    def record_heartbeat(self, tid: int) -> None:
        """Record the heartbeat of stored trial ``tid``.

        Parameters
        ----------
        tid : int
            The trial's storage id.
        """
        self.storage.record_heartbeat(tid)  # type: ignore[attr-defined]

    def n_complete(self) -> int:
        """The study's COMPLETE trials (all workers).

        Returns
        -------
        int
            Their number.
        """
        return int(self.storage.get_n_trials(self.sid, TrialState.COMPLETE))

    def reserved_before(self, ids: Sequence[int]) -> list[int]:
        """:func:`reserved_before` of the stored trials ``ids``.

        Parameters
        ----------
        ids : sequence of int
            Storage ids of the study's trials.

        Returns
        -------
        list of int
            One count per id, in their order.
        """
        return reserved_before(self.storage, self.sid, ids)

    def delta(self, last: int, again: set[int], mine: set[int]) -> tuple[list[FrozenTrial], int]:
        """The trials above id ``last`` (all of them when ``last`` < 0) and the trials ``again``, and ``last``
        raised to the ids the read saw. An RDB storage reads ids first and leaves out the new trials of ``mine``
        (this worker's own, which the mirror already holds).

        Parameters
        ----------
        last : int
            The highest storage id read before (-1: none yet).
        again : set of int
            Storage ids to read again whatever their id (trials not finished at the last read).
        mine : set of int
            Storage ids of this worker's own trials.

        Returns
        -------
        trials : list of FrozenTrial
            The trials read.
        last : int
            The highest storage id seen.
        """
        if not self.rdb:
            return [
                t
                for t in self.storage.get_all_trials(self.sid, deepcopy=False)
                if trial_id(t) > last or trial_id(t) in again
            ], last
        rdb: Any = self.storage
        if last < 0:  # the first read is the whole study
            return list(rdb._get_trials(self.sid, None, again, last)), last
        new = self._ids_above(last)
        others = {tid for tid in new if tid not in mine}
        last = max([last, *new])
        if not (others or again):
            return [], last
        return list(rdb._get_trials(self.sid, None, again | others, last)), last

    def _ids_above(self, last: int) -> list[int]:
        """Ids of the study's stored trials above ``last`` (one query of ids only)."""
        import sqlalchemy
        from optuna.storages._rdb import models
        from optuna.storages._rdb.storage import _create_scoped_session

        trials = models.TrialModel
        query = sqlalchemy.select(trials.trial_id).where(trials.study_id == self.sid, trials.trial_id > last)
        with _create_scoped_session(self.storage.scoped_session) as session:  # type: ignore[attr-defined]
            return [int(i) for i in session.execute(query).scalars().all()]

    def claim(self, tid: int) -> bool:
        """Claim queued trial ``tid`` (WAITING -> RUNNING, atomically as Optuna pops its queue).

        Parameters
        ----------
        tid : int
            The queued trial's storage id.

        Returns
        -------
        bool
            True if this worker has it; False if another worker has it.
        """
        try:
            return bool(self.storage.set_trial_state_values(tid, state=TrialState.RUNNING))
        except optuna.exceptions.UpdateFinishedTrialError:
            return False

    def start(self, new: Sequence[FrozenTrial], claimed: Sequence[Claimed]) -> list[int]:
        """Write the ``new`` trials RUNNING with their parameters and attributes, and give the ``claimed`` ones theirs.

        Parameters
        ----------
        new : sequence of FrozenTrial
            The trials asked of the mirror, to be created in the storage.
        claimed : sequence of Claimed
            The queued trials this worker claimed, as asked and as stored.

        Returns
        -------
        list of int
            The new trials' storage ids, in their order.
        """
        if self.rdb:
            return _rdb_start(self.storage, self.sid, new, claimed)
        ids = [self.storage.create_new_trial(self.sid, template_trial=t) for t in new]
        for tid, t, was in claimed:
            for name, value in t.params.items():
                if name in was.params:  # a retried trial is queued with its parameters
                    continue
                dist = t.distributions[name]
                self.storage.set_trial_param(tid, name, dist.to_internal_repr(value), dist)
        return ids

    def finish(self, items: Sequence[Finished]) -> None:
        """Write the finished trials (attributes, values, state) of those still RUNNING in the storage (a trial
        another worker failed as stale meanwhile is left as it is).

        Parameters
        ----------
        items : sequence of Finished
            The batch's trials: storage id, as started, as told.
        """
        if self.rdb:
            _rdb_finish(self.storage, items)
            return
        for tid, _, t in items:
            try:
                for key, value in t.user_attrs.items():
                    self.storage.set_trial_user_attr(tid, key, value)
                for key, value in t.system_attrs.items():
                    self.storage.set_trial_system_attr(tid, key, value)
                self.storage.set_trial_state_values(tid, t.state, t.values)
            except optuna.exceptions.UpdateFinishedTrialError:
                continue


def _insert(session: Any, model: Any, rows: list[dict[str, Any]]) -> None:
    if rows:
        import sqlalchemy

        session.execute(sqlalchemy.insert(model), rows)


def _rdb_start(storage: Any, sid: int, new: Sequence[FrozenTrial], claimed: Sequence[Claimed]) -> list[int]:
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
            params += param_rows(row.trial_id, t)
            user += attr_rows(row.trial_id, t.user_attrs)
            system += attr_rows(row.trial_id, t.system_attrs)
        for tid, t, was in claimed:
            params += [r for r in param_rows(tid, t) if r["param_name"] not in was.params]  # a retry has its own
            for attrs, old, model, rows in (
                (t.user_attrs, was.user_attrs, models.TrialUserAttributeModel, user),
                (t.system_attrs, was.system_attrs, models.TrialSystemAttributeModel, system),
            ):
                for k, v in attrs.items():
                    if k in old and old[k] != v:
                        storage._set_trial_attr_without_commit(session, model, tid, k, v)
                rows += attr_rows(tid, {k: v for k, v in attrs.items() if k not in old})
        session.flush()
        _insert(session, models.TrialParamModel, params)
        _insert(session, models.TrialUserAttributeModel, user)
        _insert(session, models.TrialSystemAttributeModel, system)
        if hb:
            _insert(session, models.TrialHeartbeatModel, [{"trial_id": tid} for tid in ids])
    return ids


def _rdb_finish(storage: Any, items: Sequence[Finished]) -> None:
    """One transaction: final state, values and the attributes set since the start of the batch's trials still
    RUNNING in the storage."""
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
                rows += attr_rows(tid, {k: v for k, v in attrs.items() if k not in old})
        _insert(session, models.TrialValueModel, values)
        _insert(session, models.TrialUserAttributeModel, user)
        _insert(session, models.TrialSystemAttributeModel, system)


__all__ = [
    "PRIVATE_NAMES",
    "SQLITE_TIMEOUT_S",
    "MemoryStudy",
    "SqliteConnector",
    "StoredStudy",
    "WorkbenchRDBStorage",
    "count_trials",
    "reserved_before",
    "storage_backend",
    "study_id",
    "study_storage",
    "trial_id",
]
