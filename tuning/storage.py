"""Optuna storages of the workbench: ``--storage`` URLs parsed, checked before anything is created, opened, and
their failures while in use turned into one line.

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

Opening a storage and creating a study retry the table-creation races of many workers starting at once
(:func:`_retry`, which :func:`~scara_gym.tuning.study.create_or_load_study` uses too).
"""

from __future__ import annotations

import contextlib
import os
import random
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
from optuna.storages import RetryHeartbeatStaleTrialCallback

from scara_gym.errors import ParameterError
from scara_gym.tuning.batch.storage import SqliteConnector, WorkbenchRDBStorage

DEFAULT_STORAGE = "sqlite:///scara_tune.db"
"""Default ``--storage``: a SQLite file in the working directory."""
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


def open_checked_storage(
    storage: str | None,
    *,
    create: bool,
    heartbeat_interval: int | None = DEFAULT_HEARTBEAT_S,
    grace_period: int | None = DEFAULT_GRACE_S,
) -> optuna.storages.BaseStorage:
    """A ``--storage`` value parsed (:func:`parse_storage`), checked (:func:`check_storage`) and opened
    (:func:`open_storage`): nothing is created before the checks pass.

    Parameters
    ----------
    storage : str or None
        The ``--storage`` value (None: :data:`DEFAULT_STORAGE`).
    create : bool
        The storage may be created (else it must exist).
    heartbeat_interval, grace_period
        As :func:`open_storage` [s].

    Returns
    -------
    optuna.storages.BaseStorage
        The storage.

    Raises
    ------
    ParameterError
        Naming ``--storage`` and what is wrong.
    """
    spec = parse_storage(storage)
    check_storage(spec, create=create)
    return open_storage(spec, heartbeat_interval=heartbeat_interval, grace_period=grace_period)


__all__ = [
    "CONNECT_TIMEOUT_S",
    "DEFAULT_GRACE_S",
    "DEFAULT_HEARTBEAT_S",
    "DEFAULT_STORAGE",
    "StorageFailure",
    "StorageSpec",
    "check_storage",
    "open_checked_storage",
    "open_storage",
    "parse_storage",
    "storage_errors",
    "storage_files",
]
