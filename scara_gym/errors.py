"""Error types shared by every layer.

``ParameterError`` is what all input validation raises: it is a ``ValueError`` (so callers that catch
``ValueError`` keep working) whose message names the parameter and the accepted range. The CLI turns it
into one line on stderr and exit status 2.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar


class ParameterError(ValueError):
    """A parameter is outside its accepted range; the message names both."""


class UsageError(Exception):
    """A bad command line or input file (value, path, file content): one line on stderr, exit status 2."""


_F = TypeVar("_F", bound=Callable[..., Any])


def _float_check(rule: str, bounds: str = "") -> Callable[[_F], _F]:
    """Decorator giving a float check (``check_finite``, ``check_positive``, ...) its docstring.

    The checks take a name and a value and return the value as a float, so their numpydoc sections are one text,
    written here once: ``rule`` says when the check raises (``"unless it is finite and > 0"``); ``bounds`` is the
    Parameters entry of any further arguments (the range of :func:`check_within`).
    """

    def document(func: _F) -> _F:
        func.__doc__ = f"""``value`` as a float, or ParameterError {rule}.

    Parameters
    ----------
    name : str
        The parameter's name, as the message names it.
    value : float
        Its value.{bounds}

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    ParameterError
        Naming ``name`` and what it must be, {rule}.
    """
        return func

    return document


@_float_check("if it is NaN or infinite")
def check_finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    return v


@_float_check("unless it is finite and > 0")
def check_positive(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {value!r}")
    return v


@_float_check("unless it is finite and >= 0")
def check_nonnegative(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v < 0.0:
        raise ParameterError(f"{name} must be >= 0, got {value!r}")
    return v


@_float_check(
    "unless it is finite and within [lo, hi]",
    bounds="""
    lo, hi : float
        The accepted range, both ends included (in the value's units).""",
)
def check_within(name: str, value: float, lo: float, hi: float) -> float:
    v = check_finite(name, value)
    if not lo <= v <= hi:
        raise ParameterError(f"{name} must be within [{lo:g}, {hi:g}], got {value!r}")
    return v


def check_choice(name: str, value: str, choices: tuple[str, ...] | list[str]) -> str:
    """``value``, or ParameterError listing the accepted choices.

    Parameters
    ----------
    name : str
        The parameter's name, as the message names it.
    value : str
        Its value.
    choices : tuple of str or list of str
        The accepted values.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    ParameterError
        Naming ``name`` and every choice if ``value`` is not one of ``choices``.
    """
    if value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(map(str, choices))}; got {value!r}")
    return value


def check_keys(
    what: str, data: object, accepted: tuple[str, ...] | list[str] | set[str], kind: str = "key"
) -> dict[str, Any]:
    """``data`` as a dict, or ParameterError if it is not a mapping (JSON object) or has keys outside ``accepted``.

    The one unknown-key check of every ``from_dict`` and option parser.

    Parameters
    ----------
    what : str
        What ``data`` is, as the message names it (a file, an option group).
    data : object
        The value read.
    accepted : tuple, list or set of str
        The keys it may have.
    kind : str
        What the keys are called in the message: ``"key"``, ``"option"``.

    Returns
    -------
    dict
        A copy of ``data`` as a dict.

    Raises
    ------
    ParameterError
        Naming ``what`` if ``data`` is not a mapping, or naming the unknown keys and listing ``accepted``.
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"{what} must be a JSON object {{...}}; got {type(data).__name__}")
    unknown = sorted(set(data) - set(accepted))
    if unknown:
        raise ParameterError(
            f"{what}: unknown {kind}(s) {', '.join(map(repr, unknown))}; accepted: {', '.join(sorted(accepted))}"
        )
    return dict(data)


def check_meta(what: str, data: dict[str, Any]) -> None:
    """ParameterError unless ``data``'s ``meta`` (free-form provenance of an arm or preset file), if present, is a JSON
    object: the one rule for the ``meta`` of every file format.

    Parameters
    ----------
    what : str
        The file, as the message names it.
    data : dict
        Its parsed content.

    Raises
    ------
    ParameterError
        Naming ``what`` if ``data["meta"]`` is present and not a mapping.
    """
    if not isinstance(data.get("meta", {}), Mapping):
        raise ParameterError(f"{what} 'meta' must be a JSON object {{...}}; got {type(data['meta']).__name__}")


class SimulationError(RuntimeError):
    """An episode whose state turned non-finite (the model's numbers left the float range): exit status 1, one
    line naming the episode and the tick; never reported with metrics."""


__all__ = [
    "ParameterError",
    "SimulationError",
    "UsageError",
    "check_choice",
    "check_finite",
    "check_keys",
    "check_meta",
    "check_nonnegative",
    "check_positive",
    "check_within",
]
