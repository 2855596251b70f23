"""What every part of the generated C shares: the options of :func:`~scara_gym.codegen.generate.generate_c`
(name, precision, guard limit) with their checks, the measurement guard's fault codes and its C code, C
literals of a precision, and the generated pair of files (:class:`CSource`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np

from scara_gym.errors import ParameterError

Precision = Literal["double", "float", "fixed", "both", "all"]
PRECISIONS: tuple[str, ...] = ("double", "float", "fixed", "both", "all")
"""Accepted ``precision`` values: one function set in double, float or fixed point (Q16.16), double and float
('both'), or all three."""
_SETS = {"both": ("double", "float"), "all": ("double", "float", "fixed")}
DEFAULT_PRECISION = "both"
DEFAULT_NAME = "scara_ctrl"
"""Default prefix of the generated identifiers and file names."""
NAME_MAX = 20
"""Longest accepted prefix: the longest generated external name (NAME + ``_fuzzy_map_f``) stays within the 31
significant characters C99 guarantees for external identifiers."""
_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile "
    "while _Bool _Complex _Imaginary".split()
)
_SUFFIX = {"double": "", "float": "_f"}
DEFAULT_MAX_JUMP_DEG = 10.0
"""Default largest accepted change of a measured angle per tick [deg]: 10^4 deg/s at T = 1 ms, far above
what the arm reaches at +-8 V (the thesis scenarios move at most 0.2 deg per tick), so only a glitch trips it."""
FAULT_NONE, FAULT_NONFINITE, FAULT_JUMP = 0, 1, 2
"""Values of the state's ``fault[j]``: the tick used the measurement (0), or held the last good one because the
measurement was not finite (1: NaN or infinite, double and float sets) or jumped by more than the limit (2)."""
HELD_MAX = 1_000_000_000
"""The state's ``held[j]`` (ticks in a row the measurement has been held) stops counting here (fits a 32-bit long)."""


@dataclass(frozen=True)
class CSource:
    """The generated pair of C files.

    Attributes
    ----------
    header_name : str
        The header's file name.
    header : str
        Its text.
    source_name : str
        The source's file name.
    source : str
        Its text.
    """

    header_name: str
    header: str
    source_name: str
    source: str

    def files(self) -> dict[str, str]:
        """The two files.

        Returns
        -------
        dict of str to str
            File name -> text.
        """
        return {self.header_name: self.header, self.source_name: self.source}


def check_name(name: str) -> str:
    """``name`` if it is a usable C identifier prefix.

    Parameters
    ----------
    name : str
        The prefix: a letter, then letters, digits, _; at most :data:`NAME_MAX` characters; not a C keyword.

    Returns
    -------
    str
        ``name``.

    Raises
    ------
    ParameterError
        If it is not such an identifier.
    """
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name) or len(name) > NAME_MAX or name in _C_KEYWORDS:
        raise ParameterError(
            f"name must be a C identifier of 1 to {NAME_MAX} characters (a letter, then letters, digits or _; "
            f"not a C keyword); got {name!r}"
        )
    return name


def check_precision(precision: str) -> tuple[str, ...]:
    """The function sets to generate for a precision.

    Parameters
    ----------
    precision : str
        One of :data:`PRECISIONS`.

    Returns
    -------
    tuple of str
        The function sets it names.

    Raises
    ------
    ParameterError
        Listing the choices if ``precision`` is none of them.
    """
    if precision not in PRECISIONS:
        raise ParameterError(f"precision must be one of {', '.join(PRECISIONS)}; got {precision!r}")
    return _SETS.get(precision, (precision,))


def check_max_jump(max_jump: float) -> float:
    """``max_jump`` if it is a finite number > 0 (the measurement guard's limit).

    Parameters
    ----------
    max_jump : float
        The limit [deg per tick].

    Returns
    -------
    float
        ``max_jump``.

    Raises
    ------
    ParameterError
        If it is not a finite number > 0.
    """
    ok = isinstance(max_jump, int | float) and not isinstance(max_jump, bool) and math.isfinite(max_jump)
    if not ok or max_jump <= 0:
        raise ParameterError(f"max_jump must be a finite number > 0 [deg per tick]; got {max_jump!r}")
    return float(max_jump)


def c_literal(x: float, ctype: str) -> str:
    """A C literal that the compiler reads back exactly: shortest round-trip decimal of the double, or, for
    ``float``, of the nearest float (with the ``f`` suffix).

    Parameters
    ----------
    x : float
        The constant.
    ctype : str
        ``"double"`` or ``"float"``.

    Returns
    -------
    str
        The literal.

    Raises
    ------
    ParameterError
        If ``x`` is not finite or overflows a float.
    """
    x = float(x)
    if not math.isfinite(x):
        raise ParameterError(f"constant {x!r} is not finite: no C literal")
    if ctype == "float":
        f = np.float32(x)
        if not np.isfinite(f):
            raise ParameterError(f"constant {x!r} overflows a float (|x| > {np.finfo(np.float32).max:g})")
        text = str(f)  # NumPy's shortest decimal that reads back as this float
    else:
        text = repr(x)
    if not any(ch in text for ch in ".eE"):
        text += ".0"
    return text + ("f" if ctype == "float" else "")


_STATE_GUARD_FIELDS = """    int fault[2];  /* this tick's measurement: {up}_FAULT_NONE (used) or why it was held */
    long held[2];  /* ticks in a row the measurement has been held (0 after a good one; stops at {up}_HELD_MAX) */
    int primed[2]; /* 1: y_prev is a measured angle, so the jump test applies (0 after init until a good tick) */"""


def _guard_code(name: str, t: str, lim: str, zero: str, one: str, finite: bool) -> str:
    """The measurement guard of one joint's tick: ``y`` becomes the last good angle when the measurement is
    not finite (double, float) or moved more than ``lim`` per tick since the last good one."""
    up = name.upper()
    nonfinite = (
        f"""if (!(y - y == {zero})) {{ /* NaN or infinite: y - y is NaN, not 0 */
        fault = {up}_FAULT_NONFINITE;
    }} else """
        if finite
        else ""
    )
    return f"""    {t} y = y_in;
    int fault = {up}_FAULT_NONE;
    {nonfinite}if (s->primed[j]) {{
        const {t} d = y - s->y_prev[j];
        const {t} lim = {lim} * (({t})s->held[j] + {one});
        if (d > lim || d < -lim) {{
            fault = {up}_FAULT_JUMP;
        }}
    }}
    if (fault != {up}_FAULT_NONE) {{
        y = s->y_prev[j]; /* hold the last good angle */
        if (s->held[j] < {up}_HELD_MAX) {{
            ++s->held[j];
        }}
    }} else {{
        s->held[j] = 0;
        s->primed[j] = 1;
    }}
    s->fault[j] = fault;
"""


__all__ = [
    "DEFAULT_MAX_JUMP_DEG",
    "DEFAULT_NAME",
    "DEFAULT_PRECISION",
    "FAULT_JUMP",
    "FAULT_NONE",
    "FAULT_NONFINITE",
    "HELD_MAX",
    "NAME_MAX",
    "PRECISIONS",
    "CSource",
    "Precision",
    "c_literal",
    "check_max_jump",
    "check_name",
    "check_precision",
]
