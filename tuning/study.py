"""Optuna plumbing of the workbench: storage URLs, samplers, safe study creation, interruptible runs, workers.

Storages (``--storage``): a SQLite file (the default, ``sqlite:///scara_tune.db`` in the working directory;
opened in WAL mode with ``synchronous=NORMAL``, which triples Optuna's trial rate and lets workers on one
machine share the file), ``postgresql://user@host/db`` (many machines; plain ``postgresql://`` uses
psycopg2 when psycopg 3 is not installed, as SQLAlchemy 2.1 defaults to the latter) or ``journal:PATH``
(Optuna's journal file, for a shared file system without a server). URLs are checked before anything is
created: a malformed URL, a missing folder or an unreachable server is a :class:`ParameterError` and
leaves no file behind.

RDB storages (SQLite, PostgreSQL) run with heartbeats: a trial whose worker died (SIGKILL, lost machine)
is failed after the grace period by the next worker and re-queued with the same parameters
(``RetryHeartbeatStaleTrialCallback``). The journal storage has no heartbeats in Optuna.

Creating a study is safe when many workers start at once: upstream Optuna lets 3-15 of 16 simultaneous
``create_study(load_if_exists=True)`` calls crash on the table-creation and study-insert races
(IntegrityError on alembic_version or pg_type); :func:`create_or_load_study` retries those with jittered
backoff, and exactly one worker (the one whose insert wins) runs the ``on_create`` set-up.

SIGINT/SIGTERM (:class:`Interrupt`): the running trial is ended cleanly as FAIL (the objective raises at
its next safe point, so no storage write is torn) and no further trial starts; a second signal interrupts
at once.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import signal
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import optuna
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import FrozenTrial, TrialState

from scara_gym.errors import ParameterError
from scara_gym.tuning.batch.storage import SqliteConnector, StoredStudy, WorkbenchRDBStorage, count_trials, trial_id

DEFAULT_STORAGE = "sqlite:///scara_tune.db"
"""Default ``--storage``: a SQLite file in the working directory."""
SAMPLERS = ("tpe", "cmaes", "nsga2", "random")
"""Accepted ``--sampler`` values."""
CONSTRAINT_SAMPLERS = ("tpe", "nsga2", "random")
"""Samplers that accept ``trial.set_constraint`` (CMA-ES ignores constraints and warns; it sees the penalty)."""
DEFAULT_HEARTBEAT_S = 30
"""Default heartbeat interval [s] on RDB storages."""
DEFAULT_GRACE_S = 90
"""Default grace period [s] after which a trial without heartbeat is failed and retried."""
CONNECT_TIMEOUT_S = 5
"""Connection timeout for server storages when checking the URL [s]."""
_SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass(frozen=True)
class StorageSpec:
    """A validated ``--storage``.

    Attributes
    ----------
    kind : {"sqlite", "server", "journal"}
        The kind of storage.
    url : str
        The SQLAlchemy URL (or the journal's path).
    path : Path or None
        The file of a file storage (None for a server).
    display : str
        The storage as messages show it (no password).
    """

    kind: str
    url: str
    path: Path | None
    display: str


def _fix_postgres_driver(url: Any) -> Any:
    """``postgresql://`` -> ``postgresql+psycopg2://`` when psycopg 3 is missing and psycopg2 is present."""
    if url.drivername != "postgresql":
        return url
    try:
        import psycopg  # noqa: F401
    except ImportError:
        try:
            import psycopg2  # noqa: F401
        except ImportError:
            return url
        return url.set(drivername="postgresql+psycopg2")
    return url


def parse_storage(storage: str | None) -> StorageSpec:
    """Parse a ``--storage`` value.

    Parameters
    ----------
    storage : str or None
        ``sqlite:///FILE.db``, a server URL or ``journal:PATH`` (None: :data:`DEFAULT_STORAGE`).

    Returns
    -------
    StorageSpec
        The validated storage.

    Raises
    ------
    ParameterError
        Naming ``--storage`` if the value is empty, malformed, in memory or without a database name.
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    text = DEFAULT_STORAGE if storage is None else storage.strip()
    if not text:
        raise ParameterError("--storage must not be empty")
    if text.startswith("journal:"):
        path = text[len("journal:") :]
        if path.startswith("//"):
            path = path[2:]
        if not path:
            raise ParameterError("--storage journal:PATH needs a file path, e.g. journal:./study.log")
        p = Path(path)
        return StorageSpec("journal", str(p), p, f"journal:{p}")
    try:
        url = make_url(text)
    except ArgumentError:
        raise ParameterError(
            f"--storage {text!r} is not a valid URL; use sqlite:///FILE.db, "
            "postgresql://USER@HOST[:PORT]/DB or journal:PATH"
        ) from None
    backend = url.get_backend_name()
    if backend == "sqlite":
        db = url.database
        if not db or db == ":memory:" or "mode=memory" in str(url.query):
            raise ParameterError("--storage: an in-memory SQLite database would lose the study; use sqlite:///FILE.db")
        p = Path(db)
        return StorageSpec("sqlite", url.render_as_string(hide_password=False), p, f"sqlite:///{p}")
    if backend in ("postgresql", "mysql"):
        if not url.database:
            raise ParameterError(f"--storage {url.render_as_string(hide_password=True)}: no database name")
        url = _fix_postgres_driver(url)
        return StorageSpec(
            "server", url.render_as_string(hide_password=False), None, url.render_as_string(hide_password=True)
        )
    raise ParameterError(
        f"--storage scheme {url.drivername!r} is not supported; use sqlite:///FILE.db, "
        "postgresql://USER@HOST[:PORT]/DB or journal:PATH"
    )


def _check_writable_file(spec: StorageSpec, p: Path, parent: Path) -> None:
    """ParameterError unless the existing storage file ``p`` and its folder (SQLite's -wal and -shm) can be written."""
    with contextlib.suppress(OSError):
        if os.statvfs(p).f_flag & os.ST_RDONLY:
            raise ParameterError(f"--storage {spec.display}: {p} is on a read-only file system")
    if not os.access(p, os.W_OK) or not os.access(parent, os.W_OK):
        raise ParameterError(f"--storage {spec.display}: {p} (or its folder, for SQLite's -wal file) is not writable")


def _check_file_storage(spec: StorageSpec, *, create: bool) -> None:
    """The file part of :func:`check_storage`: an existing file of the right kind, or a writable folder."""
    assert spec.path is not None
    p = spec.path
    parent = p.parent if str(p.parent) else Path(".")
    if p.exists():
        if not p.is_file():
            raise ParameterError(f"--storage {spec.display}: {p} is not a file")
        if spec.kind == "sqlite" and p.stat().st_size > 0:
            with p.open("rb") as fh:
                if fh.read(16) != _SQLITE_MAGIC:
                    raise ParameterError(f"--storage {spec.display}: {p} is not a SQLite database")
        if create:  # a run that adds trials must be able to write the file
            _check_writable_file(spec, p, parent)
        return
    if not create:
        raise ParameterError(f"--storage {spec.display}: no such study file {p}")
    if not parent.is_dir():
        raise ParameterError(f"--storage {spec.display}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ParameterError(f"--storage {spec.display}: folder {parent} is not writable")


def check_storage(spec: StorageSpec, *, create: bool) -> None:
    """Check that ``spec`` can be opened (and, unless ``create``, that it already exists) without creating it.

    File storages: the folder must exist and be writable, an existing file must be of the right kind.
    Servers: one connection is opened (and closed) with a short timeout.

    Parameters
    ----------
    spec : StorageSpec
        The storage (:func:`parse_storage`).
    create : bool
        The storage may be created (else it must exist).

    Raises
    ------
    ParameterError
        Naming ``--storage`` and what is wrong.
    """
    if spec.kind in ("sqlite", "journal"):
        _check_file_storage(spec, create=create)
        return
    import sqlalchemy
    from sqlalchemy.exc import DBAPIError, NoSuchModuleError, SQLAlchemyError

    connect_args = {"connect_timeout": CONNECT_TIMEOUT_S}
    try:
        engine = sqlalchemy.create_engine(spec.url, connect_args=connect_args, poolclass=sqlalchemy.pool.NullPool)
    except (ImportError, NoSuchModuleError) as exc:
        raise ParameterError(f"--storage {spec.display}: database driver not installed ({exc})") from None
    try:
        with engine.connect():
            pass
    except (DBAPIError, SQLAlchemyError) as exc:
        reason = str(getattr(exc, "orig", exc)).strip().splitlines()
        raise ParameterError(
            f"--storage {spec.display}: cannot connect ({reason[0] if reason else type(exc).__name__})"
        ) from None
    finally:
        engine.dispose()


class StorageFailure(OSError):
    """A storage that cannot be written or read while the command runs (a full disk, an immutable or locked
    file, a lost server): one line naming the storage and the reason, exit status 1."""


def _failure_reason(exc: BaseException) -> str:
    """The driver's own words for a storage failure (SQLAlchemy's ``orig``, Optuna's cause), first line only."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    best = str(exc)
    while cur is not None and id(cur) not in seen:
        seen.add(id(cur))
        orig = getattr(cur, "orig", None)
        if orig is not None:
            best = str(orig)
            break
        if isinstance(cur, OSError) and cur.strerror:
            best = cur.strerror
            break
        cur = cur.__cause__ or cur.__context__
    lines = [ln for ln in best.strip().splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__


def storage_files(spec: StorageSpec) -> list[Path]:
    """The files a file storage consists of (SQLite's -wal, -shm and -journal beside the database).

    Parameters
    ----------
    spec : StorageSpec
        The storage (:func:`parse_storage`).

    Returns
    -------
    list of Path
        The files (none for a server).
    """
    if spec.path is None:
        return []
    if spec.kind == "journal":
        return [spec.path, Path(f"{spec.path}.lock")]
    return [spec.path, *(Path(f"{spec.path}{s}") for s in ("-wal", "-shm", "-journal"))]


@contextlib.contextmanager
def storage_errors(spec: StorageSpec, *, creating: bool = False) -> Iterator[None]:
    """Turn a storage that fails while in use (SQLAlchemy, Optuna's StorageInternalError, an OSError of a journal)
    into :class:`StorageFailure`.

    Parameters
    ----------
    spec : StorageSpec
        The storage (:func:`parse_storage`).
    creating : bool
        The block creates the storage, and a failure removes the files it made (files that existed before are
        never touched).

    Yields
    ------
    None
        Inside the block.

    Raises
    ------
    StorageFailure
        If the storage fails inside the block.
    """
    from sqlalchemy.exc import SQLAlchemyError

    before = {p for p in storage_files(spec) if p.exists()}
    kinds: tuple[type[BaseException], ...] = (SQLAlchemyError, optuna.exceptions.StorageInternalError)
    if spec.kind == "journal":
        kinds = (*kinds, OSError)
    try:
        yield
    except (StorageFailure, ParameterError):  # a usage error found while opening (e.g. cannot connect) stays one
        raise
    except Exception as exc:
        cause = _chain_find(exc, kinds)  # Optuna may raise its own error while handling the driver's
        if cause is None:
            raise
        if creating:
            for p in storage_files(spec):
                if p not in before:
                    with contextlib.suppress(OSError):
                        p.unlink()
        raise StorageFailure(
            f"--storage {spec.display}: the storage refused a write or read ({_failure_reason(cause)})"
        ) from exc


def _chain_find(exc: BaseException, kinds: tuple[type[BaseException], ...]) -> BaseException | None:
    """The first exception of ``kinds`` in ``exc``'s cause/context chain (``exc`` included), else None."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, kinds):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


_RACE_ERRORS: tuple[type[BaseException], ...] = ()


def _race_errors() -> tuple[type[BaseException], ...]:
    """The exceptions of concurrent schema/study creation that a retry resolves."""
    global _RACE_ERRORS
    if not _RACE_ERRORS:
        from sqlalchemy.exc import IntegrityError, InternalError, OperationalError, ProgrammingError

        _RACE_ERRORS = (IntegrityError, OperationalError, ProgrammingError, InternalError)
    return _RACE_ERRORS


_LASTING = ("disk is full", "disk i/o error", "readonly database", "read-only", "unable to open database")
"""Words of SQLite's errors that no retry resolves (a full disk, a read-only or immutable file)."""


def _is_lasting(exc: BaseException) -> bool:
    """Whether a storage error is a lasting one (see :data:`_LASTING`), not a creation race."""
    text = str(getattr(exc, "orig", exc)).lower()
    return any(w in text for w in _LASTING)


def _retry(what: str, fn: Callable[[], Any], attempts: int = 12, first_wait: float = 0.05) -> Any:
    """Call ``fn``, retrying the creation races with jittered exponential backoff (about 30 s in all)."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    for k in range(attempts):
        try:
            return fn()
        except _race_errors() as exc:
            if k == attempts - 1 or _is_lasting(exc):
                raise
            time.sleep(min(first_wait * 2**k, 4.0) * (0.5 + rng.random()))
    raise AssertionError(f"unreachable: {what}")


def open_storage(
    spec: StorageSpec,
    *,
    heartbeat_interval: int | None = DEFAULT_HEARTBEAT_S,
    grace_period: int | None = DEFAULT_GRACE_S,
    max_retry: int | None = 3,
) -> optuna.storages.BaseStorage:
    """Open (creating tables if needed) the storage of ``spec``; RDB storages get heartbeats and retries.

    Call :func:`check_storage` first.

    Parameters
    ----------
    spec : StorageSpec
        The storage (:func:`parse_storage`).
    heartbeat_interval : int or None
        Time between a running trial's heartbeats [s] (None: no heartbeats).
    grace_period : int or None
        Time without a heartbeat after which a running trial counts as stale [s].
    max_retry : int or None
        Times a stale trial is retried.

    Returns
    -------
    optuna.storages.BaseStorage
        The storage.
    """
    if spec.kind == "journal":
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        return JournalStorage(JournalFileBackend(spec.url))
    hb: dict[str, Any] = {}
    if heartbeat_interval is not None:
        if heartbeat_interval < 1 or (grace_period is not None and grace_period < 1):
            raise ParameterError("heartbeat interval and grace period must be integers >= 1 [s]")
        hb = {
            "heartbeat_interval": int(heartbeat_interval),
            "grace_period": int(grace_period) if grace_period is not None else 2 * int(heartbeat_interval),
            "heartbeat_stale_trial_callback": None,
        }
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            hb["heartbeat_stale_trial_callback"] = RetryHeartbeatStaleTrialCallback(max_retry=max_retry)
    if spec.kind == "sqlite":
        assert spec.path is not None
        kwargs: dict[str, Any] = {"creator": SqliteConnector(str(spec.path))}
    else:
        kwargs = {"pool_pre_ping": True, "connect_args": {"connect_timeout": CONNECT_TIMEOUT_S}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return _retry("open storage", lambda: WorkbenchRDBStorage(spec.url, engine_kwargs=kwargs, **hb))


def make_sampler(
    name: str, seed: int | None, *, n_objectives: int = 1, ei_candidates: int | None = None
) -> optuna.samplers.BaseSampler:
    """A seeded sampler: 'tpe' (multivariate, constraint-aware), 'cmaes', 'nsga2' or 'random'.

    Parameters
    ----------
    name : str
        One of :data:`SAMPLERS`.
    seed : int or None
        The sampler's seed.
    n_objectives : int
        Objectives of the study (NSGA-II for several).
    ei_candidates : int or None
        TPE's candidates of the expected improvement per ask (None: Optuna's default, 24); fewer make an ask
        cheaper (``experiments/faster_asks.py`` measures what that costs in bests).

    Returns
    -------
    optuna.samplers.BaseSampler
        The sampler.

    Raises
    ------
    ParameterError
        If ``name`` is not a choice, cmaes is asked for several objectives, or ``ei_candidates`` is not an integer
        >= 1 of a TPE sampler.
    """
    if name not in SAMPLERS:
        raise ParameterError(f"sampler must be one of {', '.join(SAMPLERS)}; got {name!r}")
    if name == "cmaes" and n_objectives > 1:
        raise ParameterError("sampler cmaes is single-objective; use nsga2 or tpe for --objective pareto")
    if ei_candidates is not None and (
        name != "tpe" or isinstance(ei_candidates, bool) or not isinstance(ei_candidates, int) or ei_candidates < 1
    ):
        raise ParameterError(f"ei_candidates must be an integer >= 1 and needs sampler tpe; got {ei_candidates!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if name == "tpe":
            extra = {} if ei_candidates is None else {"n_ei_candidates": ei_candidates}
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True, **extra)
        if name == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
        if name == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=seed)
        return optuna.samplers.RandomSampler(seed=seed)


def create_or_load_study(
    storage: optuna.storages.BaseStorage,
    name: str,
    directions: Sequence[str],
    sampler: optuna.samplers.BaseSampler | None = None,
    on_create: Callable[[optuna.Study], None] | None = None,
) -> tuple[optuna.Study, bool]:
    """Create study ``name`` or load it if it exists; returns (study, created). Safe under concurrency.

    Exactly one of many simultaneous callers gets ``created=True`` and runs ``on_create`` (e.g. to record the
    problem and enqueue the centre preset); the others load the study.

    Parameters
    ----------
    storage : optuna.storages.BaseStorage
        The storage.
    name : str
        The study's name.
    directions : sequence of str
        ``"minimize"`` or ``"maximize"`` per objective.
    sampler : optuna.samplers.BaseSampler or None
        The sampler.
    on_create : callable or None
        Run with the study by the caller that creates it.

    Returns
    -------
    study : optuna.Study
        The study.
    created : bool
        This caller created it.

    Raises
    ------
    ParameterError
        If a loaded study has other directions.
    """

    def attempt() -> tuple[optuna.Study, bool]:
        try:
            study = optuna.create_study(
                storage=storage, study_name=name, directions=list(directions), sampler=sampler, load_if_exists=False
            )
        except optuna.exceptions.DuplicatedStudyError:
            study = optuna.load_study(storage=storage, study_name=name, sampler=sampler)
            return study, False
        return study, True

    study, created = _retry("create study", attempt)
    if created and on_create is not None:
        _retry("set up study", lambda: on_create(study))
    want = [
        optuna.study.StudyDirection.MINIMIZE if d == "minimize" else optuna.study.StudyDirection.MAXIMIZE
        for d in directions
    ]
    if list(study.directions) != want:
        raise ParameterError(
            f"study {name!r} exists with {len(study.directions)} objective(s) "
            f"{[d.name.lower() for d in study.directions]}; this run needs {list(directions)}"
        )
    return study, created


def load_study(
    storage: optuna.storages.BaseStorage, name: str, sampler: optuna.samplers.BaseSampler | None = None
) -> optuna.Study:
    """Load an existing study.

    Parameters
    ----------
    storage : optuna.storages.BaseStorage
        The storage.
    name : str
        The study's name.
    sampler : optuna.samplers.BaseSampler or None
        The sampler.

    Returns
    -------
    optuna.Study
        The study.

    Raises
    ------
    ParameterError
        Naming the studies that exist when it does not.
    """
    names = [s.study_name for s in optuna.get_all_study_summaries(storage, include_best_trial=False)]
    if name not in names:
        raise ParameterError(f"no study named {name!r} in this storage; studies: {', '.join(names) or 'none'}")
    return optuna.load_study(storage=storage, study_name=name, sampler=sampler)


def wait_for_study_attr(study: optuna.Study, key: str, timeout: float = 60.0) -> Any:
    """A study user attribute, waiting for the creating worker to write it.

    Parameters
    ----------
    study : optuna.Study
        The study.
    key : str
        The attribute.
    timeout : float
        How long to wait [s].

    Returns
    -------
    object
        Its value.

    Raises
    ------
    ParameterError
        If it is not written within ``timeout``.
    """
    deadline = time.monotonic() + timeout
    wait = 0.02
    while True:
        attrs = study.user_attrs
        if key in attrs:
            return attrs[key]
        if time.monotonic() > deadline:
            raise ParameterError(
                f"study {study.study_name!r} has no {key!r} attribute: it was not created by `scara tune`"
            )
        time.sleep(wait)
        wait = min(wait * 2, 1.0)


class Interrupt:
    """SIGINT/SIGTERM handling for a study run (use as a context manager in the main thread).

    The first signal sets ``signum``: a running objective (wrapped by :meth:`wrap`) raises KeyboardInterrupt
    when it returns, so Optuna records the trial as FAIL, and :meth:`callback` stops the study after the
    trial in flight. A second signal raises KeyboardInterrupt at once.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> Interrupt:
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt(f"signal {signum}")
        self.signum = signum

    def wrap(self, objective: Callable[[optuna.trial.Trial], Any]) -> Callable[[optuna.trial.Trial], Any]:
        """``objective`` that raises KeyboardInterrupt (trial -> FAIL) once a signal has arrived.

        Parameters
        ----------
        objective : callable
            The study's objective.

        Returns
        -------
        callable
            The wrapped objective.
        """

        def run(trial: optuna.trial.Trial) -> Any:
            if self.signum is not None:
                raise KeyboardInterrupt(f"signal {self.signum} before the trial")
            value = objective(trial)
            if self.signum is not None:
                trial.set_user_attr("interrupted", signal.Signals(self.signum).name)
                raise KeyboardInterrupt(f"signal {self.signum} during the trial")
            return value

        return run

    def callback(self, study: optuna.Study, trial: FrozenTrial) -> None:
        """Optuna callback: stop the study once a signal has arrived.

        Parameters
        ----------
        study : optuna.Study
            The study.
        trial : FrozenTrial
            The trial that finished.
        """
        if self.signum is not None:
            study.stop()


class Progress:
    """A tqdm progress bar fed by an Optuna callback (one tick per finished trial, best feasible value shown).

    Parameters
    ----------
    total : int or None
        The trials expected (None: unknown).
    enabled : bool or None
        Show the bar (None: tqdm decides, on a terminal).
    desc : str
        The bar's label.
    """

    def __init__(self, total: int | None, enabled: bool | None = None, desc: str = "trials") -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(
            total=total,
            desc=desc,
            unit="trial",
            disable=(None if enabled is None else not enabled),
            dynamic_ncols=True,
            leave=True,
        )
        self.best = math.inf

    def update(self, n: int = 1, best: float | None = None) -> None:
        """Advance the bar.

        Parameters
        ----------
        n : int
            Trials finished.
        best : float or None
            A new objective value, shown when it is the best so far.
        """
        if best is not None and best < self.best:
            self.best = best
            self.bar.set_postfix(best=f"{best:.5g}", refresh=False)
        self.bar.update(n)

    def callback(self, study: optuna.Study, trial: FrozenTrial) -> None:
        """Optuna callback: one tick, with the trial's value when it is feasible and single-objective.

        Parameters
        ----------
        study : optuna.Study
            The study.
        trial : FrozenTrial
            The trial that finished.
        """
        feasible = trial.user_attrs.get("status", "ok") == "ok"
        best = (
            trial.value if (trial.state == TrialState.COMPLETE and len(trial.values or ()) == 1 and feasible) else None
        )
        self.update(1, best)

    def close(self) -> None:
        """Close the bar."""
        self.bar.close()


@dataclass(frozen=True)
class RunResult:
    """What one optimize call did.

    Attributes
    ----------
    states : dict of str to int
        Trials finished, by state name.
    interrupted : int or None
        The signal that stopped it (None: none).
    elapsed_s : float
        Its duration [s].
    """

    states: dict[str, int]
    interrupted: int | None
    elapsed_s: float


def optimize(
    study: optuna.Study,
    objective: Callable[[optuna.trial.Trial], Any],
    *,
    n_trials: int | None,
    timeout: float | None = None,
    max_trials: int | None = None,
    progress: Progress | None = None,
    callbacks: Sequence[Callable[[optuna.Study, FrozenTrial], None]] = (),
) -> RunResult:
    """Run trials until ``n_trials`` (this call), ``timeout`` [s] or ``max_trials`` COMPLETE in the study.

    ``max_trials`` is a common total of all workers: before its objective runs, a trial counts the COMPLETE trials
    and the RUNNING or queued trials numbered before it (:func:`reserved_before`); if they reach ``max_trials`` it is
    PRUNED unevaluated and this worker stops, so the study never holds more than ``max_trials`` COMPLETE trials
    (fewer only if a reserved trial then fails). SIGINT/SIGTERM end the trial in flight as FAIL and return with
    ``interrupted`` set (no exception).

    Parameters
    ----------
    study : optuna.Study
        The study.
    objective : callable
        The objective.
    n_trials : int or None
        Trials of this call (None: no limit).
    timeout : float or None
        Time limit of this call [s].
    max_trials : int or None
        COMPLETE trials of the study, all workers together.
    progress : Progress or None
        The progress bar fed.
    callbacks : sequence of callable
        Further Optuna callbacks.

    Returns
    -------
    RunResult
        The trials finished by state and the signal, if one stopped it.
    """
    if max_trials is not None:
        objective = _reserving(objective, max_trials)
    cbs: list[Callable[[optuna.Study, FrozenTrial], None]] = list(callbacks)
    if max_trials is not None:
        cbs.append(optuna.study.MaxTrialsCallback(max_trials, states=(TrialState.COMPLETE,)))
    counts: dict[str, int] = {}

    def count(study: optuna.Study, trial: FrozenTrial) -> None:
        counts[trial.state.name] = counts.get(trial.state.name, 0) + 1

    cbs.append(count)
    if progress is not None:
        cbs.append(progress.callback)
    if max_trials is not None and count_trials(study, TrialState.COMPLETE) >= max_trials:
        return RunResult({}, None, 0.0)
    t0 = time.perf_counter()
    with Interrupt() as intr, warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        cbs.append(intr.callback)
        try:
            study.optimize(
                intr.wrap(objective), n_trials=n_trials, timeout=timeout, callbacks=cbs, catch=(), gc_after_trial=False
            )
        except KeyboardInterrupt:
            if intr.signum is None:
                raise
            counts["FAIL"] = counts.get("FAIL", 0) + 1  # the interrupted trial (no callback runs for it)
    return RunResult(counts, intr.signum, time.perf_counter() - t0)


RESERVED_ATTR = "over_max_trials"
"""Trial user attribute of a trial pruned unevaluated because ``--max-trials`` was already reserved."""


def _reserving(objective: Callable[[optuna.trial.Trial], Any], max_trials: int) -> Callable[[optuna.trial.Trial], Any]:
    """``objective`` that first reserves its place under the common total ``max_trials`` (see :func:`optimize`)."""

    def run(trial: optuna.trial.Trial) -> Any:
        study = trial.study
        if StoredStudy(study).reserved_before([trial_id(trial)])[0] >= max_trials:
            trial.set_user_attr(RESERVED_ATTR, max_trials)
            study.stop()
            raise optuna.TrialPruned(f"the study already holds or runs {max_trials} trials (--max-trials)")
        return objective(trial)

    return run


def trials_by_state(study: optuna.Study) -> dict[str, int]:
    """Number of the study's trials per state name.

    Parameters
    ----------
    study : optuna.Study
        The study.

    Returns
    -------
    dict of str to int
        State name -> count.
    """
    out: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] = out.get(t.state.name, 0) + 1
    return out


__all__ = [
    "CONSTRAINT_SAMPLERS",
    "DEFAULT_GRACE_S",
    "DEFAULT_HEARTBEAT_S",
    "DEFAULT_STORAGE",
    "RESERVED_ATTR",
    "SAMPLERS",
    "Interrupt",
    "Progress",
    "RunResult",
    "StorageFailure",
    "StorageSpec",
    "check_storage",
    "create_or_load_study",
    "load_study",
    "make_sampler",
    "open_storage",
    "optimize",
    "parse_storage",
    "storage_errors",
    "storage_files",
    "trials_by_state",
    "wait_for_study_attr",
]
