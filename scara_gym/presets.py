"""Controller presets of chapter 5.2 and the JSON preset files the CLI, envs and RL exchange.

The CDM I-PD baseline computes K1..K4 from the published Ki, Kp, Kd (so K4 = 40.8 for joint 1); the
thesis fuzzy preset uses the printed K1..K4 (SPEC section 3). A preset file is JSON:
``{"kind": "fuzzy"|"ipd", "joints": [{...joint 1 fields...}, {...joint 2 fields...}], "meta": {...}}``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from scara_gym.controllers import FUZZY_FIELDS, FuzzyIPDConstants, IPDGains, JointLaw
from scara_gym.errors import ParameterError, check_keys, check_meta
from scara_gym.files import read_json, write_text_atomic

THESIS_IPD: tuple[IPDGains, IPDGains] = (
    IPDGains(Ki=0.7678, Kp=0.6332, Kd=0.0408),
    IPDGains(Ki=0.8426, Kp=0.6780, Kd=0.0445),
)
"""CDM-tuned digital I-PD of chapter 5.2 (the baseline)."""

_THESIS_FUZZY_TABLE: dict[str, tuple[float, float]] = {  # field: (joint 1, joint 2)
    "K1": (7.6775e-4, 8.4260e-4),
    "K2": (3.8388e-4, 4.2130e-4),
    "K3": (0.6332, 0.6780),
    "K4": (40.7557, 44.5353),
    "L_e": (14.0, 16.0),
    "L_De": (50.0, 50.0),
    "L_y": (75.0, 95.0),
    "L_Dy": (95.0, 92.5),
    "H_I": (205.0, 205.0),
    "H_PD": (100.0, 110.0),
}

THESIS_FUZZY: tuple[FuzzyIPDConstants, FuzzyIPDConstants] = (
    FuzzyIPDConstants(**{field: pair[0] for field, pair in _THESIS_FUZZY_TABLE.items()}),
    FuzzyIPDConstants(**{field: pair[1] for field, pair in _THESIS_FUZZY_TABLE.items()}),
)
"""The thesis' Mamdani fuzzy I-PD constants of chapter 5.2."""

PRESET_SCALE_MAX = 1e6
"""How many times the thesis preset's value (of the same field and joint; the CDM I-PD's for I-PD gains) a preset
constant or a search range's end may be, either way: beyond it the law's products overflow the float range or the
arm can only saturate, which no measurement would tell apart."""

PRESETS: dict[str, tuple[JointLaw, JointLaw]] = {"thesis": THESIS_FUZZY, "cdm-ipd": THESIS_IPD}
"""Named presets: 'thesis' (fuzzy I-PD) and 'cdm-ipd' (the linear baseline)."""


def thesis_neighbourhood(n: int, seed: int) -> list[tuple[FuzzyIPDConstants, FuzzyIPDConstants]]:
    """The thesis neighbourhood the stability tables use: each of the six fuzzy constants of each joint
    log-uniform x/÷10 around the thesis preset (gains K1..K4 kept).

    Parameters
    ----------
    n : int
        Number of sets, >= 0.
    seed : int
        Seed of the draw (the same seed gives the same sets).

    Returns
    -------
    list of (FuzzyIPDConstants, FuzzyIPDConstants)
        The n pairs of joint laws.

    Raises
    ------
    ParameterError
        If ``n`` is negative.
    """
    if n < 0:
        raise ParameterError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        f = 10.0 ** rng.uniform(-1.0, 1.0, (2, 6))
        laws = [
            THESIS_FUZZY[j].replace(**{k: getattr(c, k) * f[j, i] for i, k in enumerate(FUZZY_FIELDS)})
            for j, c in enumerate(THESIS_FUZZY)
        ]
        out.append((laws[0], laws[1]))
    return out


def preset_to_dict(laws: tuple[JointLaw, JointLaw], meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON form of a pair of joint laws.

    Parameters
    ----------
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    meta : dict or None
        Free-form JSON metadata stored with them.

    Returns
    -------
    dict
        The preset file's object (:func:`preset_from_dict` reads it back).
    """
    kinds = {type(law) for law in laws}
    if len(kinds) != 1:
        raise ParameterError("a preset's two joints must be of the same kind (both fuzzy or both ipd)")
    kind = "fuzzy" if isinstance(laws[0], FuzzyIPDConstants) else "ipd"
    return {"kind": kind, "joints": [law.as_dict() for law in laws], "meta": dict(meta or {})}


PRESET_KEYS = ("kind", "joints", "meta")
"""Top-level keys of a preset file."""


def _check_joint_fields(kind: str, i: int, fields: object) -> dict[str, Any]:
    """One joint's object: known field names and values of the field's type (a number where a number goes)."""
    cls = FuzzyIPDConstants if kind == "fuzzy" else IPDGains
    types = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    data = check_keys(f"preset 'joints'[{i}] ({kind})", fields, tuple(types))
    for name, value in data.items():
        if types[name] == "float" and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise ParameterError(f"preset 'joints'[{i}] field {name!r} must be a number; got {value!r}")
        if types[name] == "float" and isinstance(value, int) and abs(value) > 1e308:
            raise ParameterError(
                f"preset 'joints'[{i}] field {name!r} is an integer of {len(str(abs(value)))} digits, beyond the "
                "float range"
            )
        if types[name] == "bool" and not isinstance(value, bool):
            raise ParameterError(f"preset 'joints'[{i}] field {name!r} must be true or false; got {value!r}")
    return data


def preset_from_dict(data: dict[str, Any]) -> tuple[JointLaw, JointLaw]:
    """Parse the JSON form of a preset (:func:`preset_to_dict`).

    Parameters
    ----------
    data : dict
        The JSON object of a preset file.

    Returns
    -------
    (JointLaw, JointLaw)
        The laws of joints 1 and 2.

    Raises
    ------
    ParameterError
        Naming what is wrong: an unknown key or kind, or a field of the wrong type or out of range.
    """
    data = check_keys("preset", data, PRESET_KEYS)
    kind = data.get("kind")
    joints = data.get("joints")
    if kind not in ("fuzzy", "ipd"):
        raise ParameterError(f"preset 'kind' must be 'fuzzy' or 'ipd', got {kind!r}")
    if not isinstance(joints, list) or len(joints) != 2:
        raise ParameterError("preset 'joints' must be a list of two objects (joint 1, joint 2)")
    check_meta("preset", data)
    cls = FuzzyIPDConstants if kind == "fuzzy" else IPDGains
    try:
        laws = tuple(cls(**_check_joint_fields(kind, i, j)) for i, j in enumerate(joints))
    except TypeError as exc:
        raise ParameterError(f"preset joint fields invalid for kind {kind!r}: {exc}") from None
    return laws  # type: ignore[return-value]


def save_preset(path: str | Path, laws: tuple[JointLaw, JointLaw], meta: dict[str, Any] | None = None) -> None:
    """Write a preset file (atomically, honouring the umask: :func:`scara_gym.files.write_text_atomic`).

    Parameters
    ----------
    path : str or Path
        The file written.
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    meta : dict or None
        Free-form JSON metadata stored with them.

    Raises
    ------
    OSError
        If the file cannot be written (it is then unchanged).
    """
    write_text_atomic(path, json.dumps(preset_to_dict(laws, meta), indent=2) + "\n")


def resolve_preset(name_or_path: str) -> tuple[JointLaw, JointLaw]:
    """The laws of a named preset or of a preset file.

    Parameters
    ----------
    name_or_path : str
        A preset name ('thesis', 'cdm-ipd') or the path of a preset JSON file.

    Returns
    -------
    (JointLaw, JointLaw)
        The laws of joints 1 and 2: the named preset's (:data:`PRESETS`) or the file's (:func:`preset_from_dict`).

    Raises
    ------
    ParameterError
        If it is neither a name nor an existing file, or the file is not a valid preset.
    """
    if name_or_path in PRESETS:
        return PRESETS[name_or_path]
    path = Path(name_or_path)
    if not path.exists():
        raise ParameterError(
            f"preset must be one of {', '.join(PRESETS)} or an existing JSON file; got {name_or_path!r}"
        )
    data = read_json(path, "preset file")  # a folder, device or fifo, a huge or non-JSON file: refused, unread
    try:
        return preset_from_dict(data)
    except ParameterError as exc:
        raise ParameterError(f"preset file {path}: {exc}") from None


__all__ = [
    "PRESETS",
    "PRESET_KEYS",
    "PRESET_SCALE_MAX",
    "THESIS_FUZZY",
    "THESIS_IPD",
    "preset_from_dict",
    "preset_to_dict",
    "resolve_preset",
    "save_preset",
    "thesis_neighbourhood",
]
