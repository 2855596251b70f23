"""Small file helpers shared by the CLI subcommands and the RL workbench: every file is written all or nothing."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np


@contextlib.contextmanager
def open_atomic(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` for writing; renamed onto ``path`` when the block ends without error.

    A reader sees the old file or the whole new one, never a part; on an error the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_csv_atomic(path: Path, header: Sequence[str], table: np.ndarray, fmt: str = "%.10g") -> None:
    """Write a numeric table as CSV via a temporary file in the same folder, then rename (all or nothing)."""
    with open_atomic(path) as fh:
        np.savetxt(fh, table, delimiter=",", header=",".join(header), comments="", fmt=fmt)


def _json_default(obj: object) -> object:
    """NumPy scalars and arrays, and paths, as JSON values."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def write_json_atomic(path: str | Path, data: object) -> None:
    """Write ``data`` as indented JSON (NumPy values and paths converted), all or nothing."""
    with open_atomic(path) as fh:
        json.dump(data, fh, indent=2, default=_json_default)
        fh.write("\n")


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text``, all or nothing."""
    with open_atomic(path) as fh:
        fh.write(text)


__all__ = ["open_atomic", "write_csv_atomic", "write_json_atomic", "write_text_atomic"]
