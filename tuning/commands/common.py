"""What the ``scara`` subcommands share: the one-line argparse, parent parsers of the shared options, types.

Optuna's CLI shape: every shared option (``--debug``, ``--storage``/``--study-name``, ``--seed``, ``--out``,
``--force``, ``--arm``, ``--payload``, ``--plant``) is defined once here, as a parent parser a command lists in
``parents=`` or as an ``add_*_argument`` function where the option stands among the command's own (the order
``--help`` lists them in); a command's own default goes in through the factory's arguments. The sections of the
command protocol's docstrings (``parents``, ``add_arguments``, ``run``) are written once too (:func:`command_doc`),
and so is the loading of a ``--preset`` (:func:`load_preset`). This module imports nothing heavy, so that
building the parsers (``scara --help``) stays fast.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn, TypeVar

from scara_gym.errors import ParameterError, UsageError

DEBUG_ENV = "SCARA_DEBUG"
"""Environment variable: ``SCARA_DEBUG=1`` shows tracebacks like ``--debug``."""

EXTRAS = {
    "optuna": "tuning",
    "sqlalchemy": "tuning",
    "cmaes": "tuning",
    "tqdm": "tuning",
    "rich": "tuning",
    "stable_baselines3": "rl",
    "torch": "rl",
    "tensorboard": "rl",
    "pandas": "rl",
    "yaml": "rl",
    "onnx": "rl",
    "onnxruntime": "rl",
    "onnxscript": "rl",
}
"""Top-level module of an optional dependency -> the extra of pyproject.toml that installs it."""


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
    """``--seed S``: an integer in [0, :data:`SEED_MAX`].

    Parameters
    ----------
    default : int or None
        The default seed (None: the command picks one).
    help : str
        The option's help.

    Returns
    -------
    ArgumentParser
        A parent holding ``--seed``, checked by :data:`seed_int` while parsing.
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
    :func:`check_task` when the command runs) and given once with ``--arm`` (:func:`task_arm`).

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

    --plant is checked when the command runs, by the envs' own option definitions (:func:`check_task`), not by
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


def task_arm(args: argparse.Namespace) -> Any:
    """The arm of ``--arm`` (or the thesis arm) carrying ``--payload`` where the command has one: the payload is
    given once (``--payload`` 0 takes the arm file's), two different non-zero values are a usage error.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``arm`` and ``payload`` where the command has them).

    Returns
    -------
    ArmParams
        The arm with its payload [kg].

    Raises
    ------
    UsageError
        Naming ``--payload``, for two different payloads or one outside the arm's range.
    """
    from scara_gym.params import THESIS_ARM, one_payload

    arm = getattr(args, "arm", None) or THESIS_ARM
    try:
        payload = one_payload(getattr(args, "payload", None), arm, name="--payload")
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
    try:
        return arm.with_payload(float(payload))
    except ParameterError as exc:  # the arm file's own payload was checked when it was read: this is --payload
        raise UsageError(f"--payload{str(exc)[len('payload') :]}") from None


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
"""argparse type of ``--substeps``: an integer in [1, :data:`SUBSTEPS_MAX`]."""


EXTRA_MODULES = {extra: tuple(m for m, e in EXTRAS.items() if e == extra) for extra in dict.fromkeys(EXTRAS.values())}
"""Extra -> the top-level modules it installs (the inverse of :data:`EXTRAS`)."""
CPU_TORCH = "pip install torch --index-url https://download.pytorch.org/whl/cpu"
"""Installs PyTorch's CPU build (the plain ``pip install torch`` on Linux pulls CUDA and its nvidia packages)."""


def missing_extra(exc: ModuleNotFoundError) -> str | None:
    """The one-line 'install the extra' message for a missing optional dependency (None if not optional).

    It names the extra and the module that is missing (torch may be missing under an installed
    stable_baselines3); for the rl extra it says how to get PyTorch's CPU build first.

    Parameters
    ----------
    exc : ModuleNotFoundError
        The import error.

    Returns
    -------
    str or None
        The message, or None when the missing module is not an optional dependency.
    """
    top = (exc.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    if extra is None:
        return None
    msg = (
        f"this command needs {top}, which is not installed (part of the {extra} extra: "
        f'{", ".join(EXTRA_MODULES[extra])}): pip install "scara-gym[{extra}]"'
    )
    if extra == "rl":
        msg += f" (for the CPU-only PyTorch, without the CUDA packages, first: {CPU_TORCH})"
    return msg


def check_storage_file(spec: Any) -> None:
    """A ``journal:PATH`` storage that exists must be an Optuna journal (JSON lines with an ``op_code``).

    Parameters
    ----------
    spec : StorageSpec
        The parsed ``--storage`` (:func:`scara_gym.tuning.study.parse_storage`).

    Raises
    ------
    UsageError
        Naming ``--storage``, when the file's first line is not a journal record.
    """
    import json

    if spec.kind != "journal" or spec.path is None or not Path(spec.path).is_file():
        return
    path = Path(spec.path)
    with path.open("rb") as fh:
        first = fh.readline(1 << 20)
    if not first.strip():
        return
    try:
        record = json.loads(first.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        record = None
    if not (isinstance(record, dict) and "op_code" in record):
        raise UsageError(
            f"--storage {spec.display}: {path} is not an Optuna journal file (its first line is not a "
            "journal record); give a journal file or a new path"
        )


def check_preset_scale(flag: str, laws: Any) -> None:
    """UsageError naming the field unless every numeric constant of ``laws`` (one law per joint) is finite and at
    most :data:`PRESET_SCALE_MAX` times the thesis preset's value of that field (the CDM I-PD's for I-PD gains).

    Parameters
    ----------
    flag : str
        The option the message names.
    laws : sequence of JointLaw
        One law per joint.

    Raises
    ------
    UsageError
        Naming ``flag``, the joint, the field and the accepted range.
    """
    import dataclasses

    from scara_gym.presets import PRESET_SCALE_MAX, THESIS_FUZZY, THESIS_IPD

    for j, law in enumerate(laws):
        ref = next((r[j] for r in (THESIS_FUZZY, THESIS_IPD) if type(r[j]) is type(law)), None)
        if ref is None:
            continue
        for f in dataclasses.fields(law):
            v, r = getattr(law, f.name), getattr(ref, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or isinstance(r, bool):
                continue
            limit = PRESET_SCALE_MAX * abs(float(r))
            if limit > 0 and not (math.isfinite(v) and abs(v) <= limit):
                raise UsageError(
                    f"{flag}: joint {j + 1} {f.name} = {v:g} is outside the accepted range [0, {limit:g}] "
                    f"({PRESET_SCALE_MAX:g} times the thesis value {float(r):g})"
                )


def load_preset(value: str, flag: str = "--preset") -> Any:
    """The control laws of a ``--preset`` value: a named preset or a preset JSON file, each constant within
    :func:`check_preset_scale`'s range.

    Parameters
    ----------
    value : str
        A name of :data:`scara_gym.presets.PRESETS` or the path of a preset JSON file.
    flag : str
        The option the messages name.

    Returns
    -------
    tuple of JointLaw
        One law per joint.

    Raises
    ------
    UsageError
        Naming ``flag``, for an unknown name, an unreadable or malformed file, or a constant out of range.
    """
    from scara_gym.presets import resolve_preset

    try:
        laws = resolve_preset(value)
    except ParameterError as exc:
        raise UsageError(f"{flag}: {exc}") from None
    check_preset_scale(flag, laws)
    return laws


_TASK_FLAGS = {
    "payload": "--payload",
    "horizon": "--horizon",
    "noise_std_deg": "--noise",
    "substeps": "--substeps",
    "plant": "--plant",
    "joints": "--joints",
}


def check_task(**options: Any) -> None:
    """Validate task options through the envs' own definitions (same ranges, same messages, CLI flag names).

    Parameters
    ----------
    **options
        Env option names (``payload`` [kg], ``horizon`` [s], ``noise_std_deg`` [deg], ``substeps``, ``plant``,
        ``joints``, ...) and their values.

    Raises
    ------
    UsageError
        Naming the CLI flag (``--payload``, ``--horizon``, ``--noise``, ...) and its accepted range.
    """
    from scara_gym.envs.options import CommonOptions

    h = options.get("horizon")
    if isinstance(h, float) and 0.0 < h < 1.0:
        options.setdefault("move_duration", h)  # the CLI's thesis move (1 s) may outlast a short horizon
    try:
        CommonOptions(**options)
    except ParameterError as exc:
        msg = str(exc)
        for name, flag in _TASK_FLAGS.items():
            if msg.startswith(name + " "):
                raise UsageError(flag + msg[len(name) :]) from None
        raise UsageError(msg) from None


__all__ = [
    "CPU_TORCH",
    "DEBUG_ENV",
    "EXTRAS",
    "EXTRA_MODULES",
    "NAME_MAX",
    "N_JOBS_MAX",
    "SECONDS_MAX",
    "SEED_MAX",
    "STUDY_NAME_MAX",
    "ArgumentParser",
    "add_payload_argument",
    "add_plant_argument",
    "add_plot_argument",
    "arm_parent",
    "check_preset_scale",
    "check_storage_file",
    "check_task",
    "command_doc",
    "count_int",
    "debug_parent",
    "finite_float",
    "float_in",
    "force_parent",
    "int_in",
    "jobs_int",
    "load_preset",
    "missing_extra",
    "nonnegative_float",
    "nonnegative_int",
    "out_parent",
    "positive_float",
    "positive_int",
    "seconds_int",
    "seed_int",
    "seed_parent",
    "storage_parent",
    "study_name",
    "substeps_int",
    "task_arm",
]
