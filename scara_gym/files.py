"""Atomic file writes that honour the umask, and the one reader of input files and JSON every layer uses.

A temporary file in the target's folder is renamed over the target when complete, so a reader sees the old
file or the whole new one; it gets the permissions a plain ``open()`` would give (``0666 & ~umask``;
``mkstemp`` alone makes ``0600``). The CLI's file handling (``scara_gym.tuning.io``) builds on it.

Input files are read by :func:`read_input` (a regular file of at most :data:`INPUT_MAX_BYTES`: a device such as
``/dev/zero``, a fifo or a huge sparse file is refused before a byte is read) and JSON is parsed by
:func:`parse_json` (strict JSON: no duplicate keys, no NaN or Infinity, at most :data:`JSON_DEPTH_MAX` levels), so
every JSON input (arm files, presets, search spaces, model metadata, ``--env-kwargs``) refuses the same things
with a :class:`~scara_gym.errors.ParameterError` naming the input.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from scara_gym.errors import ParameterError


def umask() -> int:
    """The process umask (read without changing it where /proc allows).

    Returns
    -------
    int
        The mask, e.g. 0o022.
    """
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


TEMP_NAME_MAX = 255
"""Longest temporary file name [bytes] (the file name limit of ext4, tmpfs, APFS, NTFS)."""


def _temp_prefix(name: str) -> str:
    """``.NAME.`` for the temporary file beside NAME, shortened so that prefix, random part and ``.tmp`` fit
    :data:`TEMP_NAME_MAX` (a legal 255-byte target name must not fail because its temporary name is longer)."""
    room = TEMP_NAME_MAX - len(".") - len(".") - 8 - len(".tmp")  # mkstemp adds 8 random characters
    raw = name.encode("utf-8", "surrogateescape")
    if len(raw) > room:
        name = raw[:room].decode("utf-8", "ignore")
    return f".{name}."


@contextlib.contextmanager
def open_atomic(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` for writing; renamed onto ``path`` (0666 & ~umask) when the block
    ends without error. A reader sees the old file or the whole new one; on an error the temporary is removed.

    Parameters
    ----------
    path : str or Path
        The file to write; its folder is created.
    mode : str
        The mode of :func:`open` for writing: ``"w"`` (text) or ``"wb"`` (bytes).

    Returns
    -------
    contextmanager of file object
        The temporary file, open for writing.

    Raises
    ------
    OSError
        If the folder cannot be created or the file written or renamed; ``path`` is then unchanged.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path.name), suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.chmod(tmp, 0o666 & ~umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`open_atomic`).

    Parameters
    ----------
    path : str or Path
        The file to write.
    text : str
        Its whole content.

    Raises
    ------
    OSError
        If the file cannot be written; ``path`` is then unchanged.
    """
    with open_atomic(path, "w") as fh:
        fh.write(text)


INPUT_MAX_BYTES = 256 * 2**20
"""Largest input file [bytes] (256 MiB: a 1 kHz log of several hours; every JSON input is far smaller)."""

JSON_DEPTH_MAX = 64
"""Deepest nesting of a JSON input [levels] (the deepest this project writes is 4)."""


def check_input(path: str | Path, what: str) -> int:
    """The size [bytes] of the input file ``path``, checked without reading it.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is, as the messages name it (``"arm file"``, ``"--voltages"``); the path follows it.

    Returns
    -------
    int
        Its size in bytes.

    Raises
    ------
    ParameterError
        If it does not exist, is not a regular file (a folder, a device such as ``/dev/zero``, a fifo) or is
        larger than :data:`INPUT_MAX_BYTES`.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise ParameterError(f"{what} {p}: no such file") from None
    except (OSError, ValueError) as exc:
        raise ParameterError(f"{what} {p} cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a device, fifo or socket"
        raise ParameterError(f"{what} {p} is {kind}, not a file")
    if st.st_size > INPUT_MAX_BYTES:
        raise ParameterError(
            f"{what} {p} is {st.st_size} bytes long; at most {INPUT_MAX_BYTES} ({INPUT_MAX_BYTES >> 20} MiB)"
        )
    return st.st_size


def read_input(path: str | Path, what: str) -> bytes:
    """The bytes of the input file ``path``: a regular file of at most :data:`INPUT_MAX_BYTES`.

    Parameters
    ----------
    path, what
        As :func:`check_input`, which checks the file first.

    Returns
    -------
    bytes
        The whole file.

    Raises
    ------
    ParameterError
        As :func:`check_input` (nothing is read from a device or fifo), or if it cannot be read.
    """
    p = Path(path)
    check_input(p, what)
    try:
        with open(p, "rb") as fh:
            data = fh.read(INPUT_MAX_BYTES + 1)
    except OSError as exc:
        raise ParameterError(f"{what} {p} cannot be read: {exc.strerror or exc}") from None
    if len(data) > INPUT_MAX_BYTES:  # grew while read
        raise ParameterError(f"{what} {p} is longer than {INPUT_MAX_BYTES} bytes")
    return data


class _JSONRefused(ParameterError):
    """Raised inside the JSON decoder's hooks (a duplicate key, a NaN or Infinity)."""


def _object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _JSONRefused(f"the key {k!r} appears twice in one object (JSON keys must be unique)")
        out[k] = v
    return out


def _constant(name: str) -> Any:
    raise _JSONRefused(f"{name} is not a JSON number (write a finite number)")


def _float(text: str) -> float:
    v = float(text)
    if v != v or v in (float("inf"), float("-inf")):
        raise _JSONRefused(f"the number {text[:40]} is beyond the float range (at most about 1.8e308)")
    return v


def _depth(data: Any) -> int:
    """Nesting depth of a parsed JSON value (iterative: a deep value must not exhaust the stack)."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict | list):
            deepest = max(deepest, d)
            if d <= JSON_DEPTH_MAX:
                stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


def parse_json(text: str, what: str) -> Any:
    """``text`` parsed as strict JSON: every JSON input of the project goes through here.

    Parameters
    ----------
    text : str
        The JSON text.
    what : str
        What it is, as the messages name it (``"arm file a.json"``, ``"--env-kwargs"``).

    Returns
    -------
    object
        The parsed value (objects as dicts).

    Raises
    ------
    ParameterError
        Naming ``what``: text that is not JSON, a key that appears twice in one object (Python's reader keeps
        the last silently), ``NaN``/``Infinity`` (not JSON), a number beyond the float range, an integer too
        long for Python to read, nesting deeper than :data:`JSON_DEPTH_MAX`.
    """
    try:
        data = json.loads(text, object_pairs_hook=_object, parse_constant=_constant, parse_float=_float)
    except _JSONRefused as exc:
        raise ParameterError(f"{what}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{what} is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    except RecursionError:
        raise ParameterError(f"{what} nests deeper than {JSON_DEPTH_MAX} levels") from None
    except ValueError as exc:  # an integer longer than sys.get_int_max_str_digits()
        raise ParameterError(f"{what} holds a number Python cannot read ({exc})") from None
    if _depth(data) > JSON_DEPTH_MAX:
        raise ParameterError(f"{what} nests deeper than {JSON_DEPTH_MAX} levels")
    return data


def read_json(path: str | Path, what: str) -> Any:
    """The parsed JSON of the input file ``path`` (:func:`read_input` then :func:`parse_json`).

    Parameters
    ----------
    path : str or Path
        The JSON file (UTF-8, an optional byte-order mark).
    what : str
        What the file is (``"arm file"``); the messages say ``"{what} {path} ..."``.

    Returns
    -------
    object
        The parsed value.

    Raises
    ------
    ParameterError
        If the file is not a readable regular file, not UTF-8 text or not strict JSON (see :func:`parse_json`).
    """
    data = read_input(path, what)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{what} {path} is not UTF-8 text (byte {exc.start}); expected a JSON file") from None
    return parse_json(text, f"{what} {path}")


def save_figure(fig: Any, path: str | Path, dpi: int = 110, fmt: str | None = None) -> Path:
    """Write a matplotlib figure to ``path`` atomically (through :func:`open_atomic`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        The file written; its folder is created.
    dpi : int
        Resolution [dots per inch].
    fmt : str or None
        The image format; ``None`` takes the one ``path``'s suffix names (PNG without a suffix).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        If the folder cannot be created or the file cannot be written (the target is then unchanged).
    ValueError
        If matplotlib does not know the format.
    """
    path = Path(path)
    with open_atomic(path, "wb") as fh:
        fig.savefig(fh, format=fmt or path.suffix.lstrip(".").lower() or "png", dpi=dpi)
    return path


__all__ = [
    "INPUT_MAX_BYTES",
    "JSON_DEPTH_MAX",
    "TEMP_NAME_MAX",
    "check_input",
    "open_atomic",
    "parse_json",
    "read_input",
    "read_json",
    "save_figure",
    "umask",
    "write_text_atomic",
]
