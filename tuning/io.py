"""The CLI's file handling: atomic writes that honour the umask, output checks made before the work, inputs.

* :func:`open_atomic` (from :mod:`scara_gym.files`) is the one way the workbench writes a file: a temporary
  file in the same folder, renamed over the target when complete (all or nothing), with the permissions a
  plain ``open()`` would give (``0666 & ~umask``). :func:`make_dir` is its folder twin.
* :func:`check_output_file` / :func:`check_output_dir` run before any work: the output is not one of the
  inputs (paths resolved), is a file where a file goes and a folder where a folder goes, its folder is
  writable, and a folder is empty, ours (it holds :data:`RUN_MARKER`) or ``--force`` was given.
* :func:`read_text` / :func:`read_json_object` turn unreadable, binary or non-UTF-8 input into one line.
* :func:`save_figure` is the one place a figure is written; :data:`FIGURE_HOOKS` see every figure first.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from scara_gym import files
from scara_gym.errors import ParameterError, UsageError
from scara_gym.files import open_atomic, umask, write_text_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure

RUN_MARKER = ".scara-run"
"""File that marks a folder written by ``scara`` (so later runs may write into it without ``--force``)."""

FIGURE_HOOKS: list[Callable[[Figure, Path], None]] = []
"""Called with (figure, path) by :func:`save_figure` before it writes (the figure checks of the tests)."""


def _json_default(obj: object) -> object:
    """NumPy scalars and arrays, and paths, as JSON values."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def write_json_atomic(path: str | Path, data: Any, default: Callable[[Any], Any] = _json_default) -> None:
    """Write ``data`` as indented JSON (NumPy values and paths converted) to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        The file written.
    data : object
        What JSON can hold, with NumPy scalars and arrays and paths among the values.
    default : callable
        Converts a value JSON cannot hold (``json.dumps``'s ``default``).

    Raises
    ------
    TypeError
        If a value cannot be converted.
    OSError
        If the file cannot be written (it is then unchanged).
    """
    write_text_atomic(path, json.dumps(data, indent=2, default=default) + "\n")


def write_csv_atomic(path: str | Path, header: Sequence[str], table: np.ndarray, fmt: str = "%.10g") -> None:
    """Write a numeric table as CSV (header line, comma-separated) atomically.

    Parameters
    ----------
    path : str or Path
        The file written.
    header : sequence of str
        The column names.
    table : ndarray
        The rows, one column per name.
    fmt : str
        The numbers' format (``numpy.savetxt``'s).

    Raises
    ------
    OSError
        If the file cannot be written (it is then unchanged).
    """
    with open_atomic(path, "w") as fh:
        np.savetxt(fh, table, delimiter=",", header=",".join(header), comments="", fmt=fmt)


def make_dir(path: str | Path) -> Path:
    """Create a folder (and its parents) with the permissions of a plain mkdir (0777 & ~umask).

    Parameters
    ----------
    path : str or Path
        The folder; an existing one is kept.

    Returns
    -------
    Path
        ``path`` as a Path, the folder now existing.

    Raises
    ------
    OSError
        When the folder cannot be created (a file in its way, a read-only or full file system).
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    return path


def make_temp_dir(parent: str | Path, prefix: str) -> Path:
    """A new temporary folder (to be renamed into place) with a plain mkdir's permissions (``mkdtemp`` alone makes
    0700, which a colleague or a service cannot read).

    Parameters
    ----------
    parent : str or Path
        The folder it is made in.
    prefix : str
        The start of its name.

    Returns
    -------
    Path
        The new folder.
    """
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    os.chmod(tmp, 0o777 & ~umask())
    return tmp


def mark_run_dir(path: str | Path, command: str) -> Path:
    """Create a run folder and mark it as ours (:data:`RUN_MARKER`).

    Parameters
    ----------
    path : str or Path
        The run folder.
    command : str
        The command that writes it, named in the marker.

    Returns
    -------
    Path
        ``path``.
    """
    path = make_dir(path)
    marker = path / RUN_MARKER
    if not marker.exists():
        write_text_atomic(marker, f"written by scara {command}\n")
    return path


@contextlib.contextmanager
def undo_on_failure(path: str | Path) -> Iterator[Path]:
    """Run the block that writes the output folder ``path``; if it fails (an exception, Ctrl-C included), remove
    what the block created: the whole folder if it did not exist before, else the files and folders that were
    not there (a failed command leaves nothing behind; what existed is never touched).

    Parameters
    ----------
    path : str or Path
        The output folder.

    Yields
    ------
    Path
        ``path``.
    """
    path = Path(path)
    existed = path.is_dir()
    before = {p for p in path.rglob("*")} if existed else set()
    try:
        yield path
    except BaseException:
        if not existed:
            shutil.rmtree(path, ignore_errors=True)
        else:
            for p in sorted(set(path.rglob("*")) - before, key=lambda q: len(q.parts), reverse=True):
                with contextlib.suppress(OSError):
                    shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        raise


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` atomically in the format its suffix names (PNG for the CLI's figures), after
    the :data:`FIGURE_HOOKS` have seen it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure the hooks check, then written by :func:`scara_gym.files.save_figure`.
    path : str or Path
        The CLI's output file (checked before the work by :func:`check_output_file`).
    dpi : int
        Resolution [dots per inch].

    Returns
    -------
    Path
        The file written, as a Path.

    Raises
    ------
    OSError
        If the disk refuses the write (the file is then unchanged).
    """
    path = Path(path)
    for hook in FIGURE_HOOKS:
        hook(fig, path)
    return files.save_figure(fig, path, dpi)


def _resolved(p: Path) -> Path:
    return Path(os.path.realpath(p))


def _nearest_existing(p: Path) -> Path:
    p = _resolved(p)
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_not_input(flag: str, out: Path, inputs: Iterable[tuple[str, Path | None]]) -> None:
    r = _resolved(out)
    for in_flag, p in inputs:
        if p is None:
            continue
        q = _resolved(Path(p))
        if r == q or (q.exists() and r.exists() and os.path.samefile(r, q)):
            raise UsageError(
                f"{flag} {out} is the same path as {in_flag} {p}; give another output path (nothing "
                "given as input is overwritten)"
            )


def _check_names(flag: str, path: Path) -> None:
    """Every component of ``path`` fits the file system's name limit (checked before the work, not at the write)."""
    from scara_gym.tuning.commands.common import NAME_MAX

    for part in path.parts:
        size = len(part.encode("utf-8", "surrogateescape"))
        if size > NAME_MAX:
            raise UsageError(
                f"{flag}: the name {part[:40]}... is {size} bytes long; file names hold at most {NAME_MAX}"
            )


def _check_writable(flag: str, folder: Path) -> None:
    base = _nearest_existing(folder)
    if not base.is_dir():
        raise UsageError(f"{flag}: {base} is a file, not a folder (needed as folder of {folder})")
    with contextlib.suppress(OSError):
        if os.statvfs(base).f_flag & os.ST_RDONLY:
            raise UsageError(f"{flag}: folder {base} is on a read-only file system")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UsageError(f"{flag}: folder {base} is not writable")


def check_output_file(
    flag: str, path: Path, *, inputs: Iterable[tuple[str, Path | None]] = (), suffixes: Sequence[str] = ()
) -> Path:
    """Check an output file path before the work: not an input, not a folder, folder writable, suffix.

    Parameters
    ----------
    flag : str
        The option that names the file, for the error message (``--plot``).
    path : Path
        The output file.
    inputs : iterable of (str, Path or None)
        The command's input files by option: the output may not be one of them.
    suffixes : sequence of str
        The accepted suffixes without the dot (none: any).

    Returns
    -------
    Path
        The output file, as a Path.

    Raises
    ------
    UsageError
        Naming ``flag`` and what is wrong with the file, before anything is written.
    """
    path = Path(path)
    _check_names(flag, path)
    if suffixes and path.suffix.lower().lstrip(".") not in suffixes:
        raise UsageError(
            f"{flag} {path}: unsupported file type {path.suffix or '(none)'!r}; accepted: "
            f"{', '.join('.' + s for s in suffixes)}"
        )
    _check_not_input(flag, path, inputs)
    if path.is_dir():
        raise UsageError(f"{flag} {path} is a folder; give a file path")
    if path.exists() and not path.is_file():
        raise UsageError(f"{flag} {path} is not a regular file")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{flag} {path}: file is not writable")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        base = _nearest_existing(folder)
        if base.exists() and not base.is_dir():
            raise UsageError(f"{flag} {path}: {base} is a file, not a folder")
        raise UsageError(f"{flag} {path}: folder {folder} does not exist")
    _check_writable(flag, folder)
    return path


def check_output_dir(
    flag: str, path: Path, *, force: bool = False, inputs: Iterable[tuple[str, Path | None]] = ()
) -> Path:
    """Check an output folder before the work: not an input, not a file, writable, empty or ours (or --force).

    Parameters
    ----------
    flag, path, inputs
        As for :func:`check_output_file`, with ``path`` the output folder.
    force : bool
        Accept a non-empty folder that scara did not write (``--force``).

    Returns
    -------
    Path
        ``path`` as a Path: a new folder to create, or one scara may write into.

    Raises
    ------
    UsageError
        As :func:`check_output_file` does, and for a non-empty folder without the run marker (unless ``force``).
    """
    path = Path(path)
    _check_names(flag, path)
    _check_not_input(flag, path, inputs)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path} is a file; give a folder path")
    if path.is_dir() and not force and not (path / RUN_MARKER).is_file() and any(path.iterdir()):
        raise UsageError(
            f"{flag} {path} is a non-empty folder not written by scara (no {RUN_MARKER}); give a new "
            "or empty folder, or --force to write into it"
        )
    _check_writable(flag, path)
    return path


def check_within(flag: str, base: Path, path: Path) -> Path:
    """``path`` unless it resolves outside ``base`` (a name with / or .. in it).

    Parameters
    ----------
    flag : str
        The option, as the message names it.
    base : Path
        The folder the path must lie in.
    path : Path
        The path to check (relative paths are taken from the working directory).

    Returns
    -------
    Path
        ``path`` itself, unchanged, when it lies in ``base``.

    Raises
    ------
    UsageError
        Naming ``flag`` if it lies outside ``base``.
    """
    if _resolved(base) not in (_resolved(path), *_resolved(path).parents):
        raise UsageError(f"{flag}: {path} lies outside {base}")
    return path


def figure_suffixes() -> tuple[str, ...]:
    """File suffixes matplotlib's Agg canvas can write.

    Returns
    -------
    tuple of str
        png, pdf, svg, ..., sorted.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return tuple(sorted(FigureCanvasAgg(Figure()).get_supported_filetypes()))


def read_text(flag: str, path: Path, what: str, max_bytes: int | None = None) -> str:
    """The UTF-8 text of an input file.

    Parameters
    ----------
    flag : str
        The option, as the message names it.
    path : Path
        The file.
    what : str
        What the file should hold, as the message names it.
    max_bytes : int or None
        The largest size accepted [bytes], checked before reading (None:
        :data:`scara_gym.files.INPUT_MAX_BYTES`).

    Returns
    -------
    str
        Its text.

    Raises
    ------
    UsageError
        Naming ``flag`` if the file is missing, not a regular file (a device, a fifo), larger, unreadable or
        binary.
    """
    from scara_gym.files import read_input

    path = Path(path)
    if max_bytes is not None and path.is_file() and (size := path.stat().st_size) > max_bytes:
        raise UsageError(f"{flag}: {path} holds {size} bytes, more than the {max_bytes} accepted (expected {what})")
    try:
        data = read_input(path, flag)
    except ParameterError as exc:
        raise UsageError(f"{exc} (expected {what})") from None
    if b"\0" in data:
        raise UsageError(f"{flag}: {path} is a binary file, not {what}")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UsageError(f"{flag}: {path} is not UTF-8 text (byte {exc.start}); expected {what}") from None


def read_json_object(flag: str, path: Path, what: str) -> dict[str, Any]:
    """An input JSON file whose top level is an object, parsed strictly (:func:`scara_gym.files.parse_json`: no
    duplicate keys, no NaN, bounded depth).

    Parameters
    ----------
    flag, path, what
        As for :func:`read_text` (its size limit is :data:`scara_gym.files.INPUT_MAX_BYTES`).

    Returns
    -------
    dict
        The file's top-level object, its keys in the file's order.

    Raises
    ------
    UsageError
        Naming ``flag`` if the file cannot be read (:func:`read_text`), is not strict JSON, or is not an object.
    """
    from scara_gym.files import parse_json

    text = read_text(flag, path, what)
    try:
        data = parse_json(text, f"{flag} {path}")
    except ParameterError as exc:
        raise UsageError(f"{exc}; expected {what}") from None
    if not isinstance(data, dict):
        raise UsageError(f"{flag}: {path} holds a JSON {type(data).__name__}; expected {what} (a JSON object)")
    return data


__all__ = [
    "FIGURE_HOOKS",
    "RUN_MARKER",
    "check_output_dir",
    "check_output_file",
    "check_within",
    "figure_suffixes",
    "make_dir",
    "make_temp_dir",
    "mark_run_dir",
    "open_atomic",
    "read_json_object",
    "read_text",
    "save_figure",
    "umask",
    "undo_on_failure",
    "write_csv_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
