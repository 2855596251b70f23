"""The argparse types of the ``scara`` options and their bounds: ranged integers and numbers, seeds, study names.

Each type raises :class:`argparse.ArgumentTypeError` with the accepted range, which argparse prints as a one-line
usage error (exit 2). This module imports nothing heavy (``scara --help`` builds the parsers).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

NAME_MAX = 255
"""Longest file or folder name the common file systems (ext4, APFS, NTFS, tmpfs) accept [bytes]."""
STUDY_NAME_MAX = NAME_MAX - len("report-")
"""Longest ``--study-name`` [bytes]: ``scara report`` names its folder ``report-<study-name>``."""
SEED_MAX = 2**32 - 1
"""Largest ``--seed``: the samplers and NumPy's legacy seeding take 32-bit seeds."""
N_JOBS_MAX = 256
"""Most worker processes (``--n-jobs``) or parallel envs (``--n-envs``) one command starts."""


def study_name(text: str) -> str:
    """argparse type of ``--study-name``: non-empty, and usable inside a folder name (no / \\ or leading .).

    ``scara report`` names its output folder ``report-<study-name>``, so the name must fit a file name.

    Parameters
    ----------
    text : str
        The ``--study-name`` (or ``--versus``) value as given.

    Returns
    -------
    str
        The name, stripped of surrounding white space.

    Raises
    ------
    argparse.ArgumentTypeError
        When it is empty, holds / \\ NUL or a control character, starts with '.', or is longer than
        :data:`STUDY_NAME_MAX` bytes.
    """
    name = text.strip()
    if not name:
        raise argparse.ArgumentTypeError("must not be empty (leave the option out for the default study)")
    if any(c in name for c in "/\\\0") or name.startswith("."):
        raise argparse.ArgumentTypeError(
            f"must not contain / or \\ or start with '.' (it names output folders); got {text!r}"
        )
    if any(not c.isprintable() for c in name):
        raise argparse.ArgumentTypeError(f"must not contain control characters (newline, tab, ...); got {text!r}")
    size = len(name.encode("utf-8", "surrogateescape"))
    if size > STUDY_NAME_MAX:
        raise argparse.ArgumentTypeError(
            f"is {size} bytes long; at most {STUDY_NAME_MAX} (the report folder report-NAME must fit a file name)"
        )
    return name


def _number(kind: Callable[[str], Any], accepted: str, ok: Callable[[Any], bool]) -> Callable[[str], Any]:
    """An argparse type: ``kind(text)`` where ``ok`` accepts it, else a message saying it expected ``accepted``."""

    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {accepted}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"expected {accepted}, got {text}")
        return v

    parse.__name__ = accepted  # argparse names the type in its messages
    parse.__doc__ = f"""argparse type: {accepted}.

    Parameters
    ----------
    text : str
        What the command line gave.

    Returns
    -------
    {kind.__name__}
        ``{kind.__name__}(text)``, checked.

    Raises
    ------
    argparse.ArgumentTypeError
        When it is not {accepted}: argparse prints it as a one-line usage error (exit 2).
    """
    return parse


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: an integer in [lo, hi].

    Parameters
    ----------
    lo, hi : int
        The accepted range, both ends included.

    Returns
    -------
    callable
        The type (``str -> int``; argparse.ArgumentTypeError outside the range).
    """
    return _number(int, f"an integer in [{lo}, {hi}]", lambda v: lo <= v <= hi)


def float_in(lo: float, hi: float, *, lo_open: bool = False) -> Callable[[str], float]:
    """argparse type: a finite number in [lo, hi] (in (lo, hi] with ``lo_open``).

    Parameters
    ----------
    lo, hi : float
        The accepted range.
    lo_open : bool
        Whether ``lo`` itself is refused.

    Returns
    -------
    callable
        The type (``str -> float``; argparse.ArgumentTypeError outside the range).
    """
    accepted = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    return _number(float, accepted, lambda v: (lo < v if lo_open else lo <= v) and v <= hi)


positive_int = _number(int, "an integer >= 1", lambda v: v >= 1)
"""argparse type: an integer >= 1."""
nonnegative_int = _number(int, "an integer >= 0", lambda v: v >= 0)
"""argparse type: an integer >= 0."""
positive_float = _number(float, "a finite number > 0", lambda v: math.isfinite(v) and v > 0)
"""argparse type: a finite number > 0."""
nonnegative_float = _number(float, "a finite number >= 0", lambda v: math.isfinite(v) and v >= 0)
"""argparse type: a finite number >= 0."""
finite_float = _number(float, "a finite number", math.isfinite)
"""argparse type: a finite number."""
seed_int = _number(int, f"an integer in [0, {SEED_MAX}]", lambda v: 0 <= v <= SEED_MAX)
"""argparse type of ``--seed``: an integer in [0, 2**32 - 1]."""
SECONDS_MAX = 86_400
"""Longest heartbeat interval or grace period [s] (one day)."""
seconds_int = _number(int, f"an integer number of seconds in [1, {SECONDS_MAX}]", lambda v: 1 <= v <= SECONDS_MAX)
"""argparse type of a heartbeat interval or grace period [s]."""
jobs_int = _number(int, f"an integer in [1, {N_JOBS_MAX}]", lambda v: 1 <= v <= N_JOBS_MAX)
"""argparse type of a process or env count: an integer in [1, :data:`N_JOBS_MAX`]."""
COUNT_MAX = 100_000
"""Most simulations, observations or certificates one option may ask for (each is allocated up front)."""
count_int = _number(int, f"an integer in [1, {COUNT_MAX}]", lambda v: 1 <= v <= COUNT_MAX)
"""argparse type of a count of simulations, observations or certificates: an integer in [1, :data:`COUNT_MAX`]."""
SUBSTEPS_MAX = 100
"""Most RK4 substeps per 1 ms period (the envs' own bound)."""
substeps_int = _number(int, f"an integer in [1, {SUBSTEPS_MAX}]", lambda v: 1 <= v <= SUBSTEPS_MAX)


__all__ = [
    "COUNT_MAX",
    "NAME_MAX",
    "N_JOBS_MAX",
    "SECONDS_MAX",
    "SEED_MAX",
    "STUDY_NAME_MAX",
    "SUBSTEPS_MAX",
    "count_int",
    "finite_float",
    "float_in",
    "int_in",
    "jobs_int",
    "nonnegative_float",
    "nonnegative_int",
    "positive_float",
    "positive_int",
    "seconds_int",
    "seed_int",
    "study_name",
    "substeps_int",
]
