"""Arm files: :class:`~scara_gym.params.ArmParams` as JSON, validated field by field.

An arm file is a JSON object ``{"format": "scara-gym-arm", "version": 1, "arm": {...}, "meta": {...}}`` whose
``arm`` object holds any of the :class:`ArmParams` fields (SI units; the torque constants per degree as
published); a field left out takes the thesis value. The Coulomb friction fields (``fc1``, ``fc2``, ``fc_speed``)
are written only when they differ from their defaults (no friction), so a friction-free arm's file, and every
file written before them, reads and writes as before. Unknown fields, non-numbers and values outside a field's
range are refused with a :class:`~scara_gym.errors.ParameterError` that names the field and the range, so an
identified arm (``scara identify``) or a hand-written one can be given to every command (``--arm``), env
(``arm=``) and analysis.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from scara_gym.errors import ParameterError, check_keys, check_meta
from scara_gym.files import open_atomic, read_json
from scara_gym.params import (
    ARM_RANGES,
    ARM_UNITS,
    COULOMB_FIELDS,
    NO_LOOP,
    THESIS_ARM,
    ArmParams,
    LoopParams,
    arm_range,
    check_arm_field,
)

ARM_FORMAT = "scara-gym-arm"
"""The ``format`` key of an arm file."""

ARM_VERSION = 1
"""The ``version`` of the arm-file layout this module writes and reads."""

ARM_FILE_KEYS = ("format", "version", "arm", "meta", "loop")
"""Top-level keys of an arm file (``meta`` is free-form: provenance, fit statistics; ``loop`` optional)."""

LOOP_FIELDS = tuple(f.name for f in dataclasses.fields(LoopParams))
"""Fields of an arm file's optional ``loop`` object (:class:`~scara_gym.params.LoopParams`: the delay and the
encoder offsets ``scara identify`` estimates; each 0 when left out)."""

FIELD_UNITS = ARM_UNITS
"""Unit of each :class:`ArmParams` field (:data:`scara_gym.params.ARM_UNITS`)."""

NONNEGATIVE_FIELDS = tuple(name for name, (lo, _) in ARM_RANGES.items() if lo == 0.0)
"""Fields that may be zero (their range starts at 0); every other field's range starts above 0."""

ArmLike = ArmParams | str | Path | dict[str, Any]
"""What an ``arm=`` argument accepts: the parameters, the path of an arm file, or its JSON object."""


def _field_names() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(ArmParams))


def field_range(name: str) -> str:
    """The accepted range of an arm field, as the error messages state it (:func:`scara_gym.params.arm_range`).

    Parameters
    ----------
    name : str
        An :class:`~scara_gym.params.ArmParams` field.

    Returns
    -------
    str
        Its range with its unit, e.g. ``[0.001, 1000] kg``.
    """
    return arm_range(name)


def arm_to_dict(arm: ArmParams, meta: dict[str, Any] | None = None, loop: LoopParams | None = None) -> dict[str, Any]:
    """The JSON form of ``arm``: every field, with the format key and version (and ``loop`` when given).

    Parameters
    ----------
    arm : ArmParams
        The arm.
    meta : dict or None
        Free-form JSON metadata stored beside the fields.
    loop : LoopParams or None
        The measurement loop's terms (delay, encoder offsets), stored as the ``loop`` object when given.

    Returns
    -------
    dict
        ``{"format", "version", "arm": {field: value}, "meta"}`` (and ``"loop"``), as :func:`save_arm` writes it;
        the Coulomb fields only where they differ from their defaults.

    Raises
    ------
    ParameterError
        If ``arm`` is not an :class:`~scara_gym.params.ArmParams`.
    """
    if not isinstance(arm, ArmParams):
        raise ParameterError(f"arm must be an ArmParams; got {type(arm).__name__}")
    fields = {
        name: value
        for name, value in dataclasses.asdict(arm).items()
        if name not in COULOMB_FIELDS or value != getattr(THESIS_ARM, name)
    }  # without friction the file is as before the Coulomb term existed
    out = {"format": ARM_FORMAT, "version": ARM_VERSION, "arm": fields, "meta": dict(meta or {})}
    if loop is not None:
        out["loop"] = dataclasses.asdict(loop)
    return out


def loop_from_dict(data: object) -> LoopParams:
    """The :class:`LoopParams` of an arm file's JSON form.

    Parameters
    ----------
    data : object
        The JSON object of an arm file.

    Returns
    -------
    LoopParams
        Its ``loop`` object's fields (:data:`NO_LOOP` without a ``loop`` object).

    Raises
    ------
    ParameterError
        Naming an unknown field, or a field out of its range.
    """
    if not isinstance(data, dict) or "loop" not in data:
        return NO_LOOP
    fields = check_keys("arm file 'loop'", data["loop"], LOOP_FIELDS, kind="field")
    try:
        return LoopParams(**fields)
    except ParameterError as exc:
        raise ParameterError(f"arm file 'loop': {exc}") from None


def _check_field(name: str, value: object) -> float:
    try:
        return check_arm_field(name, value)
    except ParameterError as exc:
        raise ParameterError(f"field {name!r}{str(exc)[len(name) :]}") from None


def arm_from_dict(data: object) -> ArmParams:
    """Parse the JSON form of an arm (:func:`arm_to_dict`).

    Parameters
    ----------
    data
        As :func:`loop_from_dict`.

    Returns
    -------
    ArmParams
        The arm; fields the object leaves out are the thesis arm's.

    Raises
    ------
    ParameterError
        Naming the key or field and its accepted range: an unknown key, another format or version, or a value
        out of range.
    """
    data = check_keys("arm file", data, ARM_FILE_KEYS)
    if data.get("format", ARM_FORMAT) != ARM_FORMAT:
        raise ParameterError(f"arm file 'format' must be {ARM_FORMAT!r}; got {data.get('format')!r}")
    version = data.get("version", ARM_VERSION)
    if version != ARM_VERSION or isinstance(version, bool):
        raise ParameterError(
            f"arm file 'version' must be {ARM_VERSION} (this scara-gym reads version {ARM_VERSION}); got {version!r}"
        )
    if "arm" not in data:
        raise ParameterError("arm file must have an 'arm' object of ArmParams fields")
    fields = check_keys("arm file 'arm'", data["arm"], _field_names(), kind="field")
    check_meta("arm file", data)
    values = {name: _check_field(name, value) for name, value in fields.items()}
    loop_from_dict(data)  # a bad 'loop' is refused wherever the file is read
    try:
        return dataclasses.replace(THESIS_ARM, **values)
    except ParameterError as exc:
        raise ParameterError(f"arm file 'arm': {exc}") from None


def arm_meta(data: dict[str, Any]) -> dict[str, Any]:
    """The ``meta`` object of an arm file's JSON form.

    Parameters
    ----------
    data : dict
        The JSON object of an arm file.

    Returns
    -------
    dict
        A copy of its ``meta`` (empty if none).
    """
    meta = data.get("meta", {}) if isinstance(data, dict) else {}
    return dict(meta) if isinstance(meta, dict) else {}


def read_arm_file(path: str | Path) -> dict[str, Any]:
    """The JSON object of an arm file.

    Parameters
    ----------
    path : str or Path
        The arm file.

    Returns
    -------
    dict
        Its JSON object.

    Raises
    ------
    ParameterError
        Naming the file if it is not a readable regular file, not UTF-8 or not strict JSON
        (:func:`scara_gym.files.read_json`), or not an object.
    """
    data = read_json(path, "arm file")
    if not isinstance(data, dict):
        raise ParameterError(f"arm file {path} holds a JSON {type(data).__name__}; expected an object")
    return data


def load_arm(path: str | Path) -> ArmParams:
    """The arm of an arm file.

    Parameters
    ----------
    path : str or Path
        The arm file (JSON, as :func:`save_arm` writes it).

    Returns
    -------
    ArmParams
        The arm the file holds.

    Raises
    ------
    ParameterError
        Naming the file and what is wrong: unreadable, not JSON, unknown keys, or a value out of its range.
    """
    data = read_arm_file(path)
    try:
        return arm_from_dict(data)
    except ParameterError as exc:
        raise ParameterError(f"arm file {path}: {exc}") from None


def save_arm(
    path: str | Path, arm: ArmParams, meta: dict[str, Any] | None = None, loop: LoopParams | None = None
) -> None:
    """Write ``arm`` (and ``loop`` when given) as an arm file, atomically (a reader sees the old file or the whole
    new one).

    Parameters
    ----------
    path : str or Path
        The file written.
    arm : ArmParams
        The arm.
    meta : dict or None
        Free-form JSON metadata stored beside the arm's fields (e.g. how it was identified).
    loop : LoopParams or None
        The measurement loop's terms, stored as the ``loop`` object when given.

    Raises
    ------
    OSError
        If the file cannot be written (it is then unchanged).
    """
    text = json.dumps(arm_to_dict(arm, meta, loop), indent=2) + "\n"
    with open_atomic(path, "w") as fh:
        fh.write(text)


def resolve_arm(arm: ArmLike | None, name: str = "arm") -> ArmParams:
    """``arm`` as :class:`ArmParams`: what every ``--arm`` and ``arm=`` accepts.

    Parameters
    ----------
    arm : ArmParams, str, Path, dict or None
        An arm, the path of an arm file, its JSON object, or None for the thesis arm.
    name : str
        The argument's name in error messages.

    Returns
    -------
    ArmParams
        The arm that ``arm`` gives or names.

    Raises
    ------
    ParameterError
        If ``arm`` is of another type, or the file or object is not a valid arm.
    """
    if arm is None:
        return THESIS_ARM
    if isinstance(arm, ArmParams):
        return arm
    if isinstance(arm, str | Path):
        return load_arm(arm)
    if isinstance(arm, dict):
        try:
            return arm_from_dict(arm)
        except ParameterError as exc:
            raise ParameterError(f"{name}: {exc}") from None
    raise ParameterError(
        f"{name} must be an ArmParams, the path of an arm JSON file or its JSON object; got {type(arm).__name__}"
    )


def describe_arm(arm: ArmParams) -> str:
    """One line naming an arm.

    Parameters
    ----------
    arm : ArmParams
        The arm to name.

    Returns
    -------
    str
        ``"thesis arm"``, or ``"thesis arm with "`` and the fields that differ from it (relative tolerance 1e-6)
        as ``name=value``.
    """
    diff = [
        f"{f.name}={getattr(arm, f.name):.6g}"
        for f in dataclasses.fields(ArmParams)
        if not math.isclose(getattr(arm, f.name), getattr(THESIS_ARM, f.name), rel_tol=1e-6)
    ]
    return "thesis arm" if not diff else "thesis arm with " + ", ".join(diff)


__all__ = [
    "ARM_FILE_KEYS",
    "ARM_FORMAT",
    "ARM_VERSION",
    "FIELD_UNITS",
    "LOOP_FIELDS",
    "NONNEGATIVE_FIELDS",
    "ArmLike",
    "arm_from_dict",
    "arm_meta",
    "arm_to_dict",
    "describe_arm",
    "field_range",
    "load_arm",
    "loop_from_dict",
    "read_arm_file",
    "resolve_arm",
    "save_arm",
]
