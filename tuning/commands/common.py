"""What the ``scara`` subcommands share: the one-line argparse and the parent parsers of the shared options.

Optuna's CLI shape: every shared option (``--debug``, ``--storage``/``--study-name``, ``--seed``, ``--out``,
``--force``, ``--arm``, ``--payload``, ``--plant``) is defined once here, as a parent parser a command lists in
``parents=`` or as an ``add_*_argument`` function where the option stands among the command's own (the order
``--help`` lists them in); a command's own default goes in through the factory's arguments. Beside it:
:mod:`.argtypes` (the options' argparse types and bounds), :mod:`.checks` (the checks a command runs before any
work, and the loading of a ``--preset``), :mod:`.extras` (the optional dependencies) and :mod:`.protocol` (the
sections of the command protocol's docstrings, :func:`~.protocol.command_doc`); their names are importable from
here too. This module imports nothing heavy, so that building the parsers (``scara --help``) stays fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, NoReturn

from scara_gym.errors import ParameterError
from scara_gym.tuning.commands.argtypes import COUNT_MAX as COUNT_MAX
from scara_gym.tuning.commands.argtypes import N_JOBS_MAX as N_JOBS_MAX
from scara_gym.tuning.commands.argtypes import NAME_MAX as NAME_MAX
from scara_gym.tuning.commands.argtypes import SECONDS_MAX as SECONDS_MAX
from scara_gym.tuning.commands.argtypes import SEED_MAX as SEED_MAX
from scara_gym.tuning.commands.argtypes import STUDY_NAME_MAX as STUDY_NAME_MAX
from scara_gym.tuning.commands.argtypes import SUBSTEPS_MAX as SUBSTEPS_MAX
from scara_gym.tuning.commands.argtypes import count_int as count_int
from scara_gym.tuning.commands.argtypes import finite_float as finite_float
from scara_gym.tuning.commands.argtypes import float_in as float_in
from scara_gym.tuning.commands.argtypes import int_in as int_in
from scara_gym.tuning.commands.argtypes import jobs_int as jobs_int
from scara_gym.tuning.commands.argtypes import nonnegative_float as nonnegative_float
from scara_gym.tuning.commands.argtypes import nonnegative_int as nonnegative_int
from scara_gym.tuning.commands.argtypes import positive_float as positive_float
from scara_gym.tuning.commands.argtypes import positive_int as positive_int
from scara_gym.tuning.commands.argtypes import seconds_int as seconds_int
from scara_gym.tuning.commands.argtypes import seed_int as seed_int
from scara_gym.tuning.commands.argtypes import study_name as study_name
from scara_gym.tuning.commands.argtypes import substeps_int as substeps_int
from scara_gym.tuning.commands.checks import check_preset_scale as check_preset_scale
from scara_gym.tuning.commands.checks import check_storage_file as check_storage_file
from scara_gym.tuning.commands.checks import check_task as check_task
from scara_gym.tuning.commands.checks import load_preset as load_preset
from scara_gym.tuning.commands.checks import task_arm as task_arm
from scara_gym.tuning.commands.extras import CPU_TORCH as CPU_TORCH
from scara_gym.tuning.commands.extras import EXTRA_MODULES as EXTRA_MODULES
from scara_gym.tuning.commands.extras import EXTRAS as EXTRAS
from scara_gym.tuning.commands.extras import missing_extra as missing_extra
from scara_gym.tuning.commands.protocol import command_doc as command_doc

DEBUG_ENV = "SCARA_DEBUG"
"""Environment variable: ``SCARA_DEBUG=1`` shows tracebacks like ``--debug``."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line (``scara <cmd>: error: ...``) and exit 2.

    Parameters
    ----------
    *args, **kwargs
        As :class:`argparse.ArgumentParser`.
    """

    def error(self, message: str) -> NoReturn:
        """Write ``<prog>: error: <message>`` as one line on stderr and exit 2.

        Parameters
        ----------
        message : str
            argparse's message.

        Raises
        ------
        SystemExit
            Always, with status 2.
        """
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _parent() -> ArgumentParser:
    """An argparse parent: a parser without its own ``-h``."""
    return ArgumentParser(add_help=False)


def debug_parent() -> ArgumentParser:
    """``--debug``: show the traceback of an error (also ``SCARA_DEBUG=1``).

    Returns
    -------
    ArgumentParser
        A parent holding ``--debug`` (absent from the namespace unless given).
    """
    p = _parent()
    p.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help=f"show the traceback of an error (or set {DEBUG_ENV}=1)",
    )
    return p


def storage_parent(study_help: str) -> ArgumentParser:
    """``--storage URL`` and ``--study-name NAME``, shared by ``tune``, ``report`` and ``rl tune|eval``.

    Parameters
    ----------
    study_help : str
        The help of ``--study-name`` (what the study is for and its default).

    Returns
    -------
    ArgumentParser
        A parent holding ``--storage`` and ``--study-name`` (both None unless given).
    """
    from scara_gym.tuning.study import DEFAULT_STORAGE

    p = _parent()
    p.add_argument(
        "--storage",
        metavar="URL",
        help=f"Optuna storage (default {DEFAULT_STORAGE} in the working "
        "directory; postgresql://USER@HOST[:PORT]/DB; journal:PATH)",
    )
    p.add_argument("--study-name", metavar="NAME", type=study_name, help=study_help)
    return p


def seed_parent(default: int | None, help: str) -> ArgumentParser:
    """``--seed S``: an integer in [0, :data:`~.argtypes.SEED_MAX`].

    Parameters
    ----------
    default : int or None
        The default seed (None: the command picks one).
    help : str
        The option's help.

    Returns
    -------
    ArgumentParser
        A parent holding ``--seed``, checked by :data:`~.argtypes.seed_int` while parsing.
    """
    p = _parent()
    p.add_argument("--seed", type=seed_int, default=default, metavar="S", help=help)
    return p


def out_parent(
    kind: str, help: str, *, default: Path | None = None, required: bool = False, metavar: str | None = None
) -> ArgumentParser:
    """``--out PATH`` of a command writing one file (``kind='file'``) or a run folder (``kind='dir'``).

    Parameters
    ----------
    kind : {'file', 'dir'}
        What the command writes (it picks the metavar FILE or DIR).
    help : str
        The option's help.
    default : Path or None
        The default path.
    required : bool
        Whether the option must be given.
    metavar : str or None
        The metavar instead of FILE or DIR.

    Returns
    -------
    ArgumentParser
        A parent holding ``--out`` as a Path (checked by the command, before any work).
    """
    p = _parent()
    p.add_argument(
        "--out",
        type=Path,
        default=default,
        required=required,
        metavar=metavar or ("DIR" if kind == "dir" else "FILE"),
        help=help,
    )
    return p


def add_payload_argument(p: argparse.ArgumentParser, what: str = "end-effector mass") -> None:
    """Add ``--payload KG``: the end-effector payload [kg] (default 0), in the envs' range (checked by
    :func:`~.checks.check_task` when the command runs) and given once with ``--arm`` (:func:`~.checks.task_arm`).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser (or argument group) to add it to.
    what : str
        What the payload is, as its help says it (the unit and the default follow).
    """
    p.add_argument(
        "--payload",
        type=nonnegative_float,
        default=0.0,
        metavar="KG",
        help=f"{what} [kg] (default 0; the envs' range)",
    )


def add_plant_argument(p: argparse.ArgumentParser) -> None:
    """Add ``--plant PLANT``: the simulated plant model, nonlinear (default), linear or decoupled.

    --plant is checked when the command runs, by the envs' own option definitions (:func:`~.checks.check_task`), not by
    argparse choices: naming them here would import numba to print --help.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser (or argument group) to add it to.
    """
    p.add_argument(
        "--plant", default="nonlinear", metavar="PLANT", help="plant model: nonlinear (default), linear or decoupled"
    )


def add_plot_argument(p: argparse.ArgumentParser, what: str, metavar: str = "OUT.png") -> None:
    """Add ``--plot OUT.png``: a figure file of any suffix matplotlib writes (checked by the command against
    :func:`scara_gym.tuning.io.figure_suffixes` before any work).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser (or argument group) to add it to.
    what : str
        What the figure shows, as its help says it (``write <what> (...)``).
    metavar : str
        The file's name in the help.
    """
    p.add_argument(
        "--plot", type=Path, metavar=metavar, help=f"write {what} (any suffix matplotlib writes: png, pdf, svg, ...)"
    )


def plant_parent() -> ArgumentParser:
    """``--payload KG``, ``--plant PLANT`` and ``--substeps N``, shared by ``simulate`` and ``replay``.

    Returns
    -------
    ArgumentParser
        A parent holding ``--payload``, ``--plant`` and ``--substeps``, in this order.
    """
    p = _parent()
    add_payload_argument(p)
    add_plant_argument(p)
    p.add_argument("--substeps", type=positive_int, default=1, help="RK4 substeps per period (default 1)")
    return p


class _ArmAction(argparse.Action):
    """``--arm FILE``: loads and validates the arm file while parsing (a bad one is a one-line usage error before
    any work), storing the ArmParams in ``args.arm`` and the path in ``args.arm_file``."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        from scara_gym.armfile import load_arm

        path = Path(values)
        if not path.exists():
            raise argparse.ArgumentError(self, f"{path} is not a file; give an arm JSON file (`scara identify --out`)")
        try:
            arm = load_arm(path)
        except ParameterError as exc:
            raise argparse.ArgumentError(self, str(exc)) from None
        namespace.arm = arm
        namespace.arm_file = path


def arm_parent(
    help: str = "arm file (from `scara identify` or written by hand; default the thesis arm)",
) -> ArgumentParser:
    """``--arm ARM.json``: the arm to simulate, certify or tune for (default the thesis arm); see
    :mod:`scara_gym.armfile`. ``args.arm`` is the ArmParams (None: the thesis arm), ``args.arm_file`` its path.

    Parameters
    ----------
    help : str
        The option's help.

    Returns
    -------
    ArgumentParser
        The parent parser; a missing or invalid arm file is a one-line usage error while parsing.
    """
    p = _parent()
    p.add_argument(
        "--arm",
        action=_ArmAction,
        default=None,
        metavar="ARM.json",
        help=help,
    )
    p.set_defaults(arm_file=None)
    return p


def force_parent() -> ArgumentParser:
    """``--force``: write into an existing folder that is not a scara run folder.

    Returns
    -------
    ArgumentParser
        A parent holding ``--force`` (False unless given).
    """
    p = _parent()
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an existing non-empty folder that is not a scara run folder (inputs are never overwritten)",
    )
    return p


__all__ = [
    "DEBUG_ENV",
    "ArgumentParser",
    "add_payload_argument",
    "add_plant_argument",
    "add_plot_argument",
    "arm_parent",
    "debug_parent",
    "force_parent",
    "out_parent",
    "seed_parent",
    "storage_parent",
]
