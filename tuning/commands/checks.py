"""The checks a ``scara`` command runs on its options before any work: the task, the arm's payload, a preset, a
journal storage file.

Each raises :class:`scara_gym.errors.UsageError` naming the CLI flag and the accepted range (the CLI prints it as
one line and exits 2). The heavy modules they check against are imported inside the functions.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from scara_gym.errors import ParameterError, UsageError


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
    "check_preset_scale",
    "check_storage_file",
    "check_task",
    "load_preset",
    "task_arm",
]
