"""Atomic file writes that honour the umask: the one way every layer writes a file.

A temporary file in the target's folder is renamed over the target when complete, so a reader sees the old
file or the whole new one; it gets the permissions a plain ``open()`` would give (``0666 & ~umask``;
``mkstemp`` alone makes ``0600``). The CLI's file handling (``scara_gym.tuning.io``) builds on it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any


def umask() -> int:
    """The process umask (read without changing it where /proc allows)."""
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


__all__ = ["TEMP_NAME_MAX", "open_atomic", "save_figure", "umask", "write_text_atomic"]
