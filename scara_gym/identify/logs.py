"""The logs an identification reads: their columns, units and checks, as :class:`ArmLog`.

A log is a CSV of sample times [s], the two joints' voltages [V] and angles [deg]; :func:`read_log` and
:func:`parse_log` read one from a file or a text, :func:`make_log` validates arrays (time order, gaps, dropped
rows, saturation) and :func:`check_units` refuses time in milliseconds and angles in radians.
:func:`quantise` rounds a synthetic log's angles to an encoder step.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scara_gym.errors import ParameterError
from scara_gym.params import V_SAT

LOG_COLUMNS = ("t", "v1", "v2", "q1", "q2")
"""Columns a log must have (header names, any order, case ignored): s, V, V, deg, deg."""

KNOWN_EXTRA_COLUMNS = ("ref",)
"""Columns a log may have that the fit does not use and need no mention (``scara simulate --out`` writes ref)."""

MAX_LOG_BYTES = 64 * 2**20
"""Largest log file read [bytes] (a 1 kHz log of ten minutes is about 40 MB); larger ones are refused unread."""

MAX_PERIOD_S = 0.05
"""Largest median sampling period of a log [s]; a larger one is taken for time in milliseconds and refused."""

MAX_GAP_PERIODS = 20
"""Largest step between two rows [median sampling periods]: dropped rows up to this are bridged (see
:data:`GRID_TOLERANCE`); a longer gap is refused (the voltage over it is unknown)."""

GRID_TOLERANCE = 0.01
"""A log whose every time stamp lies within this fraction of a period of the grid t0 + k T is on that grid: the
ticks it lacks are dropped rows, whose voltages the fit estimates; other logs are simulated on their own time
stamps, each voltage held until the next row."""

MAX_DROPPED_ROWS = 50
"""Most rows a log on a grid may lack (each dropped row's two voltages are fitted)."""

RADIAN_SPAN_DEG = 2.0 * math.pi
"""A file log whose angles both span less than this [deg] is taken for angles in radians and refused."""

V_SAT_TOLERANCE = 1e-9
"""Relative margin above :data:`~scara_gym.params.V_SAT` still accepted as the saturated value."""


@dataclass(frozen=True)
class ArmLog:
    """One experiment: sample times, voltages and angles.

    Attributes
    ----------
    t : ndarray
        Sample times [s], (N,), increasing.
    v : ndarray
        Voltages [V], (N, 2).
    q : ndarray
        Angles [deg], (N, 2).
    name : str
        The log's name in messages (its file).
    lines : tuple of int or None
        The file's line numbers of the rows (for messages; None: rows counted from 0).
    ignored : tuple of str
        The header's columns the fit does not use (beyond :data:`KNOWN_EXTRA_COLUMNS`).
    """

    t: np.ndarray
    v: np.ndarray
    q: np.ndarray
    name: str = ""
    lines: tuple[int, ...] | None = field(default=None, repr=False)
    ignored: tuple[str, ...] = ()

    @property
    def period(self) -> float:
        """Nominal sampling period [s]: the median step of ``t``."""
        return float(np.median(np.diff(self.t)))

    @property
    def uniform(self) -> bool:
        """Whether every step of ``t`` is the nominal period (to 1e-6 relative)."""
        dt = np.diff(self.t)
        return bool(np.ptp(dt) <= 1e-6 * self.period)

    @property
    def ticks(self) -> np.ndarray | None:
        """Each row's tick on the grid t0 + k period (``arange(N)`` for a uniform log), or None when the time stamps
        are off any grid by more than :data:`GRID_TOLERANCE` periods (jitter)."""
        k = (self.t - self.t[0]) / self.period
        r = np.round(k)
        return r.astype(np.int64) if np.abs(k - r).max() <= GRID_TOLERANCE else None

    @property
    def dropped(self) -> np.ndarray:
        """The grid ticks the log lacks (dropped rows; empty for a uniform or jittered log)."""
        ticks = self.ticks
        if ticks is None:
            return np.zeros(0, np.int64)
        return np.setdiff1d(np.arange(ticks[-1] + 1), ticks)

    def where(self, row: int) -> str:
        """Where a row is, for messages.

        Parameters
        ----------
        row : int
            The row index.

        Returns
        -------
        str
            ``"line N"`` of the file, or ``"row N"`` of an array log.
        """
        return f"line {self.lines[row]}" if self.lines is not None else f"row {row}"


def _csv_fields(line: str) -> list[str]:
    return next(csv.reader([line]))


def parse_log(text: str, name: str = "log") -> ArmLog:
    """The log of a CSV text (see :func:`read_log`).

    A leading UTF-8 BOM, blank lines and CRLF line ends are accepted; a duplicated column, a row with more or
    fewer fields than the header, a non-number, time in milliseconds and angles in radians are refused.

    Parameters
    ----------
    text : str
        The CSV text.
    name : str
        The log's name in messages.

    Returns
    -------
    ArmLog
        The log.

    Raises
    ------
    ParameterError
        Naming the line and what is wrong.
    """
    text = text.removeprefix("\ufeff")
    records = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip()]
    if not records:
        raise ParameterError(f"log {name} is empty; expected a CSV header with columns {', '.join(LOG_COLUMNS)}")
    header = [h.strip().lower() for h in _csv_fields(records[0][1])]
    for k, h in enumerate(header):
        if h in header[:k]:
            raise ParameterError(
                f"log {name}: column {h!r} appears twice in its header (columns {header.index(h) + 1} and "
                f"{k + 1}); give each column once"
            )
    missing = [c for c in LOG_COLUMNS if c not in header]
    if missing:
        raise ParameterError(
            f"log {name} lacks column(s) {', '.join(missing)} (its header: {', '.join(header)}); "
            f"expected t, v1, v2, q1, q2 (s, V, V, deg, deg)"
        )
    idx = [header.index(c) for c in LOG_COLUMNS]
    data = np.empty((len(records) - 1, len(LOG_COLUMNS)))
    for i, (lineno, line) in enumerate(records[1:]):
        row = _csv_fields(line)
        if len(row) != len(header):
            more = "more" if len(row) > len(header) else "fewer"
            raise ParameterError(
                f"log {name} line {lineno} has {len(row)} fields, {more} than the header's {len(header)} "
                f"({', '.join(header)}); got {line.strip()!r}"
            )
        try:
            data[i] = [float(row[k]) for k in idx]
        except ValueError:
            raise ParameterError(
                f"log {name} line {lineno}: expected numbers in columns {', '.join(LOG_COLUMNS)}; got {line.strip()!r}"
            ) from None
    ignored = tuple(h for h in header if h not in LOG_COLUMNS and h not in KNOWN_EXTRA_COLUMNS)
    log = make_log(data[:, 0], data[:, 1:3], data[:, 3:5], name=f"log {name}", lines=tuple(r[0] for r in records[1:]))
    log = dataclasses.replace(log, name=name, ignored=ignored)
    check_units(log)
    return log


def check_file(path: str | Path, max_bytes: int = MAX_LOG_BYTES) -> Path:
    """``path`` if it is a regular file of at most ``max_bytes`` bytes (checked before reading: a device such as
    /dev/zero or a fifo would never end).

    Parameters
    ----------
    path : str or Path
        The log file.
    max_bytes : int
        The largest size accepted [bytes].

    Returns
    -------
    Path
        ``path`` as a Path, checked.

    Raises
    ------
    ParameterError
        If it does not exist, is not a regular file, or is larger.
    """
    path = Path(path)
    if not path.exists():
        raise ParameterError(f"log {path} cannot be read: no such file")
    if not path.is_file():
        raise ParameterError(f"log {path} is not a regular file (a device or a fifo); expected a CSV log")
    if (size := path.stat().st_size) > max_bytes:
        raise ParameterError(f"log {path} holds {size} bytes, more than the {max_bytes} accepted")
    return path


def read_log(path: str | Path) -> ArmLog:
    """A log CSV with a header naming at least t, v1, v2, q1, q2 (s, V, V, deg, deg).

    The file must be regular and at most :data:`MAX_LOG_BYTES` (checked before reading); see :func:`parse_log`
    and :func:`make_log` for what its rows must hold.

    Parameters
    ----------
    path : str or Path
        The log file.

    Returns
    -------
    ArmLog
        The log, named by its path.

    Raises
    ------
    ParameterError
        Naming the file (and the line) if it cannot be read, is not UTF-8, or its content is refused.
    """
    path = check_file(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"log {path} is not UTF-8 text (byte {exc.start}); expected a CSV log") from None
    except OSError as exc:
        raise ParameterError(f"log {path} cannot be read: {exc.strerror or exc}") from None
    return parse_log(text, str(path))


def make_log(
    t: np.ndarray, v: np.ndarray, q: np.ndarray, name: str = "log", lines: tuple[int, ...] | None = None
) -> ArmLog:
    """A validated :class:`ArmLog`; ParameterError naming the row (``lines``: its file line numbers).

    Parameters
    ----------
    t : array (N,)
        Sample times [s], strictly increasing; dropped rows are accepted up to gaps of :data:`MAX_GAP_PERIODS`
        median periods and :data:`MAX_DROPPED_ROWS` in all (their voltages are fitted).
    v : array (N, 2)
        Logged voltages [V], within the saturation +-:data:`~scara_gym.params.V_SAT`.
    q : array (N, 2)
        Logged angles [deg] (q2 = 0 the straight arm).
    name, lines
        The log's name and its rows' line numbers, for messages.

    Returns
    -------
    ArmLog
        At least 10 finite samples.

    Raises
    ------
    ParameterError
        On any of the above, naming the row.
    """
    t, v, q = np.asarray(t, float), np.asarray(v, float), np.asarray(q, float)
    if t.ndim != 1 or len(t) < 10 or v.shape != (len(t), 2) or q.shape != (len(t), 2):
        raise ParameterError(f"{name}: need at least 10 samples of t, v1, v2, q1, q2; got {len(t)}")
    log = ArmLog(t=t, v=v, q=q, name=name, lines=lines)
    table = np.column_stack([t, v, q])
    bad = np.argwhere(~np.isfinite(table))
    if bad.size:
        k, c = bad[0]
        raise ParameterError(
            f"{name} {log.where(k)}: {LOG_COLUMNS[c]} = {table[k, c]}; t, v1, v2, q1, q2 must be finite numbers"
        )
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise ParameterError(
            f"{name} {log.where(k)}: t = {t[k]:.9g} s does not increase (the row before: {t[k - 1]:.9g} s); "
            f"rows must be in time order, each time once"
        )
    period = float(np.median(dt))
    gaps = np.flatnonzero(dt > MAX_GAP_PERIODS * period)
    if gaps.size:
        k = int(gaps[0]) + 1
        raise ParameterError(
            f"{name} {log.where(k)}: a gap of {dt[k - 1]:.6g} s after t = {t[k - 1]:.9g} s ({dt[k - 1] / period:.0f} "
            f"sampling periods of {period:.6g} s, more than {MAX_GAP_PERIODS}); the voltage over it is unknown: "
            f"split the log there"
        )
    if (n_dropped := len(log.dropped)) > MAX_DROPPED_ROWS:
        first = int(np.searchsorted(log.ticks, log.dropped[0]))
        raise ParameterError(
            f"{name}: {n_dropped} rows of its {period:.6g} s grid are missing (the first before {log.where(first)}); "
            f"at most {MAX_DROPPED_ROWS} dropped rows are bridged (their voltages are estimated): split the log"
        )
    over = np.argwhere(np.abs(v) > V_SAT * (1.0 + V_SAT_TOLERANCE))
    if over.size:
        k, j = over[0]
        raise ParameterError(
            f"{name} {log.where(k)}: v{j + 1} = {v[k, j]:.6g} V is beyond the amplifier's saturation "
            f"(+-{V_SAT:g} V), so the arm cannot have received it; log the voltage after the saturation"
        )
    return log


def check_units(log: ArmLog) -> None:
    """ParameterError if a log's time looks like milliseconds or its angles like radians (both measured by name).

    Time: a median sampling period above :data:`MAX_PERIOD_S`. Angles: both joints spanning less than
    :data:`RADIAN_SPAN_DEG` (a log in degrees moving so little cannot identify the coupling anyway).

    Parameters
    ----------
    log : ArmLog
        The log.

    Raises
    ------
    ParameterError
        Naming the log and the suspected unit.
    """
    period = log.period
    if period > MAX_PERIOD_S:
        raise ParameterError(
            f"log {log.name}: t steps by {period:.6g} (median): milliseconds? this needs seconds (a sampling "
            f"period of at most {MAX_PERIOD_S:g} s)"
        )
    span = np.ptp(log.q, axis=0)
    if (span < RADIAN_SPAN_DEG).all():
        j = int(np.argmax(span))
        raise ParameterError(
            f"log {log.name}: q{j + 1} spans {span[j]:.3g} (q{2 - j} {span[1 - j]:.3g}): radians? this needs "
            f"degrees (a log in degrees must move a joint by more than {RADIAN_SPAN_DEG:.3g} deg)"
        )


def _same_data(a: ArmLog, b: ArmLog) -> bool:
    return a.t.shape == b.t.shape and all(np.array_equal(x, y) for x, y in ((a.t, b.t), (a.v, b.v), (a.q, b.q)))


def quantise(q_deg: np.ndarray, step_deg: float) -> np.ndarray:
    """Angles rounded to an encoder step (a synthetic log's quantisation).

    Parameters
    ----------
    q_deg : ndarray
        Angles [deg].
    step_deg : float
        The encoder step [deg], > 0.

    Returns
    -------
    ndarray
        The rounded angles [deg].

    Raises
    ------
    ParameterError
        If ``step_deg`` is not finite and > 0.
    """
    if not step_deg > 0 or not math.isfinite(step_deg):
        raise ParameterError(f"step_deg must be > 0, got {step_deg!r}")
    return np.round(np.asarray(q_deg) / step_deg) * step_deg


__all__ = [
    "GRID_TOLERANCE",
    "KNOWN_EXTRA_COLUMNS",
    "LOG_COLUMNS",
    "MAX_DROPPED_ROWS",
    "MAX_GAP_PERIODS",
    "MAX_LOG_BYTES",
    "MAX_PERIOD_S",
    "RADIAN_SPAN_DEG",
    "V_SAT_TOLERANCE",
    "ArmLog",
    "check_file",
    "check_units",
    "make_log",
    "parse_log",
    "quantise",
    "read_log",
]
