"""The docstrings of the command protocol's functions (``parents``, ``add_arguments``, ``run``), written once.

Every module of :mod:`scara_gym.tuning.commands` defines the functions of :class:`scara_gym.tuning.cli.Command`;
:func:`command_doc` gives each its summary and the numpydoc sections its role shares with every other command's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

_F = TypeVar("_F", bound=Callable[..., Any])

_COMMAND_SECTIONS = {
    "parents": """
Returns
-------
list of argparse.ArgumentParser
    The parent parsers (their options come first in ``--help``).
""",
    "add_arguments": """
Parameters
----------
p : argparse.ArgumentParser
    The command's parser.
""",
    "run": """
Parameters
----------
args : argparse.Namespace
    The parsed options.

Returns
-------
int
    The exit status (0 on success).

Raises
------
UsageError
    For a bad option value or input file (the CLI prints it as one line and exits 2).
""",
}
"""The numpydoc sections of the command protocol's functions (:class:`scara_gym.tuning.cli.Command`), by role."""


def command_doc(summary: str) -> Callable[[_F], _F]:
    """Decorator giving a command module's ``parents``, ``add_arguments`` or ``run*`` function its docstring.

    The docstring is ``summary`` followed by the numpydoc sections every command's function of that role
    shares (a function whose name starts with ``run`` is a handler), so that they are written once.

    Parameters
    ----------
    summary : str
        The function's own first line(s).

    Returns
    -------
    callable
        The decorator; it returns the function it is given, with ``__doc__`` set.

    Raises
    ------
    KeyError
        When the decorated function is not one of the protocol's (``parents``, ``add_arguments``, ``run*``).
    """

    def document(func: _F) -> _F:
        role = "run" if func.__name__.startswith("run") else func.__name__
        func.__doc__ = f"{summary}\n{_COMMAND_SECTIONS[role]}"
        return func

    return document


__all__ = [
    "command_doc",
]
