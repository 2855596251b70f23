"""The ``scara`` command line: a table of commands (name -> help, options, handler), as in Optuna's CLI.

Each module of ``scara_gym.tuning.commands`` holds one command: ``HELP``, ``parents()`` (the parent parsers
of its shared options, from :mod:`.commands.common`), ``add_arguments(parser)`` and ``run(args) -> int``. Only the
command being run gets its full parser (the others are listed by name and help), and the commands import
the heavy modules (python-control, scipy, matplotlib, torch, optuna) inside ``run``, so ``scara --help``
stays fast.

Errors: a usage error (bad value, bad path, bad input file) prints one line on stderr and exits 2; a
run-time I/O error (a disk that refuses the write), an episode whose state left the float range or a missing
optional extra one line and exit 1; ``--debug`` (or ``SCARA_DEBUG=1``) adds the traceback. A reader that closes
the pipe (``scara cdm --json | head``) ends the command quietly with 141 (128 + SIGPIPE), as Unix tools do. Python
warnings raised while a command runs are collected: a failed command prints only its one line, a command that
succeeds prints each distinct warning as one ``warning:`` line (the commands check their inputs so that none
is raised).
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType

from scara_gym.errors import ParameterError, SimulationError, UsageError
from scara_gym.tuning.commands import cdm, export, identify, replay, report, reproduce, rl, simulate, stability, tune
from scara_gym.tuning.commands.common import DEBUG_ENV, NAME_MAX, ArgumentParser, debug_parent, missing_extra


@dataclass(frozen=True)
class Command:
    """One row of the command table.

    Attributes
    ----------
    help : str
        The command's line in ``scara --help``.
    parents : callable
        Returns the parsers whose options the command shares.
    add_arguments : callable
        Adds the command's own options to its parser.
    run : callable
        Runs the command on the parsed options; returns the exit status.
    description : str
        The first line of the command module's docstring.
    """

    help: str
    parents: Callable[[], list[argparse.ArgumentParser]]
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str

    @classmethod
    def of(cls, module: ModuleType) -> Command:
        """The command defined by a module of ``scara_gym.tuning.commands``.

        Parameters
        ----------
        module : module
            The command's module (its ``HELP``, ``add_arguments``, ``run`` and optional ``parents``).

        Returns
        -------
        Command
            The row.
        """
        return cls(
            module.HELP,
            getattr(module, "parents", list),
            module.add_arguments,
            module.run,
            (module.__doc__ or "").strip().splitlines()[0],
        )


COMMANDS: dict[str, Command] = {
    name: Command.of(m)
    for name, m in (
        ("replay", replay),
        ("simulate", simulate),
        ("reproduce", reproduce),
        ("cdm", cdm),
        ("identify", identify),
        ("stability", stability),
        ("tune", tune),
        ("report", report),
        ("rl", rl),
        ("export", export),
    )
}
"""The commands, in the order ``scara --help`` lists them."""


DESCRIPTION = (
    "scara-gym: simulate the thesis SCARA arm, design its CDM I-PD, analyse stability, tune the fuzzy "
    "I-PD with Optuna and train RL agents that propose its constants."
)
EPILOG = (
    "Exit status: 0 done, 1 a run-time failure (a disk that refuses a write, a missing extra), 2 a usage "
    "error (one line on stderr; nothing written). tune and report need scara-gym[tuning], rl needs "
    "scara-gym[rl]. `scara COMMAND --help` lists a command's options."
)


def build_parser(full: Sequence[str] | None = None) -> ArgumentParser:
    """The top-level parser.

    Parameters
    ----------
    full : sequence of str or None
        The commands that get their options (None: all); the others get only a name.

    Returns
    -------
    ArgumentParser
        The parser.
    """
    from scara_gym import __version__

    parser = ArgumentParser(prog="scara", description=DESCRIPTION, epilog=EPILOG, parents=[debug_parent()])
    parser.add_argument("--version", action="version", version=f"scara-gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    sub.required = True
    for name, cmd in COMMANDS.items():
        if full is None or name in full:
            p = sub.add_parser(
                name, help=cmd.help, description=cmd.description, parents=[debug_parent(), *cmd.parents()]
            )
            cmd.add_arguments(p)
        else:
            sub.add_parser(name, help=cmd.help, add_help=False)
    return parser


def _selected(argv: Sequence[str]) -> list[str]:
    """The command named on the command line (the first word that is not an option), if any."""
    for a in argv:
        if a == "--":
            break
        if not a.startswith("-"):
            return [a] if a in COMMANDS else []
    return []


def _os_error(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    if exc.errno == errno.ENAMETOOLONG:
        return f"{where}a name in this path is too long (file names hold at most {NAME_MAX} bytes)"
    return f"{where}{exc.strerror or exc}"


def _check_no_nul(argv: Sequence[str]) -> None:
    """UsageError for an argument with a NUL byte (no file name or value holds one; only a program can pass it)."""
    bad = next((a for a in argv if "\0" in a), None)
    if bad is not None:
        raise UsageError(f"argument {bad.split(chr(0))[0]!r}... holds a NUL byte, which no file name or value may hold")


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush into a closed pipe raises nothing."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # no real file descriptor (a test's captured stdout)
        pass


def _prog(argv: Sequence[str]) -> str:
    """The name the messages start with: ``scara``, ``scara simulate``, ``scara rl train`` (known before parsing,
    so that an error raised while an option is parsed names its command too)."""
    command = _selected(argv)
    if not command:
        return "scara"
    rest = list(argv[list(argv).index(command[0]) + 1 :])
    sub = f" {rest[0]}" if command[0] == "rl" and rest and not rest[0].startswith("-") else ""
    return f"scara {command[0]}{sub}"


def _run(argv: list[str], prog: str, caught: list[warnings.WarningMessage]) -> int:
    """Parse and run one command; the warnings ``caught`` meanwhile are printed as one line each after it."""
    _check_no_nul(argv)
    parser = build_parser(_selected(argv))
    args = parser.parse_args(argv)
    status = int(COMMANDS[args.command].run(args))
    sys.stdout.flush()  # a closed pipe shows here, inside the handlers, not at the interpreter's exit
    seen = set()
    for w in caught:
        line = f"{prog}: warning: {' '.join(str(w.message).split())} ({w.category.__name__})"
        if line not in seen:
            seen.add(line)
            sys.stderr.write(line + "\n")
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``scara``.

    Parameters
    ----------
    argv : sequence of str or None
        The arguments (None: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 ok, 1 failure, 2 usage error (one line on stderr), 128+N killed by signal N.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = os.environ.get(DEBUG_ENV, "") not in ("", "0") or "--debug" in argv
    prog = _prog(argv)

    def fail(message: str, code: int) -> int:
        if debug:
            traceback.print_exc()
        sys.stderr.write(f"{prog}: error: {' '.join(message.split())}\n")
        return code

    try:
        with warnings.catch_warnings(record=True) as caught:  # the filters in force still apply (ignore, error)
            return _run(argv, prog, caught)
    except SystemExit as exc:  # argparse: --help, --version and its own one-line usage errors
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except (UsageError, ParameterError, SimulationError) as exc:  # a run-time failure of the model: exit 1
        return fail(str(exc), 1 if isinstance(exc, SimulationError) else 2)
    except ModuleNotFoundError as exc:
        return fail(missing_extra(exc) or f"{exc} (a broken installation; run with --debug for the traceback)", 1)
    except BrokenPipeError:  # the reader closed the pipe (`| head`): not an error, stop quietly
        _quiet_stdout()
        return 128 + signal.SIGPIPE
    except OSError as exc:  # a name longer than the file system takes is the caller's to fix: a usage error
        return fail(_os_error(exc), 2 if exc.errno == errno.ENAMETOOLONG else 1)
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130
    except Exception as exc:
        return fail(f"internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)", 1)


__all__ = ["COMMANDS", "Command", "build_parser", "main"]


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
