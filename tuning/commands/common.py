"""What the ``scara`` subcommands share: the one-line argparse, parent parsers of the shared options, types.

Optuna's CLI shape: every shared option (``--debug``, ``--storage``/``--study-name``, ``--seed``, ``--out``,
``--force``) is defined once here, as a parent parser a command lists in ``parents=``; a command's own
default goes in through the factory's arguments. This module imports nothing heavy, so that building the
parsers (``scara --help``) stays fast.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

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
    """argparse that reports usage errors as one line (``scara <cmd>: error: ...``) and exit 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _parent() -> ArgumentParser:
    return ArgumentParser(add_help=False)


def debug_parent() -> ArgumentParser:
    """``--debug``: show the traceback of an error (also ``SCARA_DEBUG=1``)."""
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
    """argparse type of ``--study-name``: non-empty, and usable inside a folder name (no / \\ or leading .)."""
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
    """``--storage URL`` and ``--study-name NAME``, shared by ``tune``, ``report`` and ``rl tune|eval``."""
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
    """``--seed S`` (an integer >= 0)."""
    p = _parent()
    p.add_argument("--seed", type=seed_int, default=default, metavar="S", help=help)
    return p


def out_parent(
    kind: str, help: str, *, default: Path | None = None, required: bool = False, metavar: str | None = None
) -> ArgumentParser:
    """``--out PATH`` of a command writing one file (``kind='file'``) or a run folder (``kind='dir'``)."""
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


def plant_parent() -> ArgumentParser:
    """``--payload KG``, ``--plant PLANT`` and ``--substeps N``, shared by ``simulate`` and ``replay``.

    --plant is checked when the command runs, by the envs' own option definitions (``check_task``), not by
    argparse choices: naming them here would import numba to print --help."""
    p = _parent()
    p.add_argument(
        "--payload",
        type=nonnegative_float,
        default=0.0,
        metavar="KG",
        help="end-effector mass [kg] (default 0; the envs' range)",
    )
    p.add_argument(
        "--plant", default="nonlinear", metavar="PLANT", help="plant model: nonlinear (default), linear or decoupled"
    )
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
    :mod:`scara_gym.armfile`. ``args.arm`` is the ArmParams (None: the thesis arm), ``args.arm_file`` its path."""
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
    given once (``--payload`` 0 takes the arm file's), two different non-zero values are a usage error."""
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
    """``--force``: write into an existing folder that is not a scara run folder."""
    p = _parent()
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an existing non-empty folder that is not a scara run folder (inputs are never overwritten)",
    )
    return p


def _number(kind: Callable[[str], Any], accepted: str, ok: Callable[[Any], bool]) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {accepted}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"expected {accepted}, got {text}")
        return v

    parse.__name__ = accepted  # argparse names the type in its messages
    return parse


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: an integer in [lo, hi]."""
    return _number(int, f"an integer in [{lo}, {hi}]", lambda v: lo <= v <= hi)


def float_in(lo: float, hi: float, *, lo_open: bool = False) -> Callable[[str], float]:
    """argparse type: a finite number in [lo, hi] (in (lo, hi] with ``lo_open``)."""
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
    stable_baselines3); for the rl extra it says how to get PyTorch's CPU build first."""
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
    """A ``journal:PATH`` storage that exists must be an Optuna journal (JSON lines with an ``op_code``)."""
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
    most :data:`PRESET_SCALE_MAX` times the thesis preset's value of that field (the CDM I-PD's for I-PD gains)."""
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

    ``options`` are env option names (``payload``, ``horizon``, ``noise_std_deg``, ``substeps``, ...).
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
    "arm_parent",
    "check_preset_scale",
    "check_storage_file",
    "check_task",
    "count_int",
    "debug_parent",
    "finite_float",
    "float_in",
    "force_parent",
    "int_in",
    "jobs_int",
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
