"""Standalone C99 of a tuned controller (a preset: fuzzy I-PD or I-PD, both joints) for a controller board.

:func:`generate_c` turns the two joint laws into one header and one source that need nothing beyond the C
standard library (not even ``math.h``) and allocate nothing: a state struct, ``NAME_init`` (the simulator's
start), ``NAME_init_at(state, y0_deg[2])`` (a bumpless start at rest at y0: u_I = u_PD(y0, 0)) and the tick
``NAME_tick(state, ref_deg[2], y_deg[2], v_out[2])``, called once per sampling period. The tick first guards
the measurement (a non-finite angle, or one further than ``max_jump * (held + 1)`` from the last good one, is
replaced by the last good one and flagged in the state's ``fault``/``held``), then does what
:func:`scara_gym.controllers.law_step` does, in the same order: e = ref - y, De = e - e(n-1), Dy = y - y(n-1)
(e(-1) = y(-1) = 0), the integral increment, the positional PD path, u_I + du_I - u_PD, the anti-windup
freeze and the saturation at +-v_sat. The fuzzy map is written in its closed form over the twelve regions of
:mod:`scara_gym.fuzzy.regions` (the same expressions as :func:`~scara_gym.fuzzy.regions.closed_form`), so
no table interpolation enters. Each precision is one set of names: ``double`` (``NAME_tick``), ``float``
(``NAME_tick_f``, every operation in single precision, for boards with a single-precision FPU) and ``fixed``
(``NAME_tick_q``: angles and voltages as int32 Q16.16, gains as 29-bit mantissas with shifts, integer
arithmetic with int64 intermediates, rounding to nearest; the only header it includes is ``stdint.h``).

Constants are written as shortest round-trip literals (``repr``), so the compiled double code holds exactly
the preset's packed numbers, and the float code the nearest float of each.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from scara_gym.errors import ParameterError, check_positive
from scara_gym.params import SAMPLE_TIME, V_SAT

if TYPE_CHECKING:  # the controllers (numba) load when code is generated, not with the CLI's option defaults
    from scara_gym.controllers import JointLaw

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


def _joint_fields(law: JointLaw) -> list[tuple[str, int, str]]:
    """(struct field, packed slot, comment) of the constants one joint's tick reads."""
    from scara_gym.controllers import C_HI, C_HPD, C_K1, C_K2, C_K3, C_K4, C_LDE, C_LDY, C_LE, C_LY, FuzzyIPDConstants

    if isinstance(law, FuzzyIPDConstants):
        return [
            ("k1", C_K1, "K1: scales e into the I map [V/deg]"),
            ("k2", C_K2, "s K2: scales De into the I map, s = +1 published rules, -1 linear sign [V/deg]"),
            ("k3", C_K3, "K3: scales y into the PD map [V/deg]"),
            ("k4", C_K4, "K4: scales Dy into the PD map [V/deg]"),
            ("l_e", C_LE, "L_e: ramp half-width of K1 e [V]"),
            ("l_de", C_LDE, "L_De: ramp half-width of s K2 De [V]"),
            ("l_y", C_LY, "L_y: ramp half-width of K3 y [V]"),
            ("l_dy", C_LDY, "L_Dy: ramp half-width of K4 Dy [V]"),
            ("h_i", C_HI, "H_I: output singleton of the I map [V]"),
            ("h_pd", C_HPD, "H_PD: output singleton of the PD map [V]"),
        ]
    return [
        ("k1", C_K1, "K1 = Ki T [V/deg]"),
        ("k2", C_K2, "K2 = Ki T / 2 [V/deg]"),
        ("k3", C_K3, "K3 = Kp [V/deg]"),
        ("k4", C_K4, "K4 = Kd / T [V/deg]"),
    ]


def _packed_value(law: JointLaw, slot: int) -> float:
    from scara_gym.controllers import C_DESIGN, C_K2, FuzzyIPDConstants

    c = law.packed()
    if slot == C_K2 and isinstance(law, FuzzyIPDConstants):
        return float(c[C_DESIGN] * c[C_K2])  # the kernel's factor s K2 (s = +-1: exact)
    return float(c[slot])


def _check_laws(laws: tuple[JointLaw, JointLaw]) -> bool:
    """True for a fuzzy pair, False for an I-PD pair; anything else is refused."""
    from scara_gym.controllers import FuzzyIPDConstants, IPDGains

    if not (isinstance(laws, tuple | list) and len(laws) == 2):
        raise ParameterError("laws must be a pair (joint 1, joint 2) of FuzzyIPDConstants or IPDGains")
    if all(isinstance(law, FuzzyIPDConstants) for law in laws):
        return True
    if all(isinstance(law, IPDGains) for law in laws):
        return False
    raise ParameterError("both joints must be of the same kind: two FuzzyIPDConstants or two IPDGains")


def _law_comment(j: int, law: JointLaw) -> str:
    fields = ", ".join(f"{k}={v!r}" for k, v in law.as_dict().items())
    return f" *   joint {j + 1}: {type(law).__name__}({fields})"


def _map_code(name: str, t: str, lit: Callable[[float], str]) -> str:
    one, two = lit(1.0), lit(2.0)
    return f"""
{t} {name}({t} x1, {t} l1, {t} x2, {t} l2, {t} h)
{{
    const {t} a = x1 / l1;
    const {t} b = x2 / l2;
    const {t} abs_a = a < {lit(0.0)} ? -a : a;
    const {t} abs_b = b < {lit(0.0)} ? -b : b;
    if (a > {one}) {{
        if (b > {one}) {{
            return h; /* IC6 */
        }}
        if (b < -{one}) {{
            return {lit(0.0)}; /* IC12 */
        }}
        return h * ({one} + b) / {two}; /* IC5 */
    }}
    if (a < -{one}) {{
        if (b > {one}) {{
            return {lit(0.0)}; /* IC8 */
        }}
        if (b < -{one}) {{
            return -h; /* IC10 */
        }}
        return -h * ({one} - b) / {two}; /* IC9 */
    }}
    if (b > {one}) {{
        return h * ({one} + a) / {two}; /* IC7 */
    }}
    if (b < -{one}) {{
        return -h * ({one} - a) / {two}; /* IC11 */
    }}
    if (a >= abs_b) {{
        return h * (a + b) / ({two} * ({two} - a)); /* IC1 */
    }}
    if (b >= abs_a) {{
        return h * (a + b) / ({two} * ({two} - b)); /* IC2 */
    }}
    if (-a >= abs_b) {{
        return h * (a + b) / ({two} * ({two} + a)); /* IC3 */
    }}
    return h * (a + b) / ({two} * ({two} + b)); /* IC4 */
}}
"""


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


def _source_part(
    name: str, precision: str, laws: tuple[JointLaw, JointLaw], fuzzy: bool, v_sat: float, max_jump: float
) -> str:
    sfx = _SUFFIX[precision]
    t = precision

    def lit(x: float) -> str:
        return c_literal(x, t)

    from scara_gym.controllers import C_AW

    fields = _joint_fields(laws[0])
    consts = f"{name}_joint_consts{sfx}"
    rows = []
    for j, law in enumerate(laws):
        vals = ", ".join(lit(_packed_value(law, slot)) for _, slot, _ in fields)
        aw = int(law.packed()[C_AW] != 0.0)
        rows.append(f"    {{{vals}, {aw}}} /* joint {j + 1} */")
    struct_fields = "\n".join(f"    {t} {f}; /* {c} */" for f, _, c in fields)
    vs = lit(v_sat)
    zero, one = lit(0.0), lit(1.0)
    if fuzzy:
        mp = f"{name}_fuzzy_map{sfx}"
        du_i = f"{mp}(c->k1 * e, c->l_e, c->k2 * de, c->l_de, c->h_i)"
        u_pd = f"{mp}(c->k3 * y, c->l_y, c->k4 * dy, c->l_dy, c->h_pd)"
        map_code = _map_code(mp, t, lit)
    else:
        du_i = "c->k1 * e - c->k2 * de"
        u_pd = "c->k3 * y + c->k4 * dy"
        map_code = ""
    st = f"{name}_state{sfx}"
    pd = f"{name}_pd{sfx}"
    guard = _guard_code(name, t, lit(max_jump), zero, one, finite=True)
    return f"""
/* ---- {precision} ---- */

typedef struct {{
{struct_fields}
    int anti_windup; /* 1: freeze u_I while it would push further into saturation */
}} {consts};

static const {consts} {name}_joints{sfx}[2] = {{
{("," + chr(10)).join(rows)}
}};
{map_code}
/* u_PD of joint constants c at the angle y and its change dy (the tick's positional path; init_at uses it
   with dy = 0, so the first tick after it computes the same number) */
static {t} {pd}(const {consts} *c, {t} y, {t} dy)
{{
    return {u_pd};
}}

void {name}_init{sfx}({st} *s)
{{
    int j;
    for (j = 0; j < 2; ++j) {{
        s->u_i[j] = {zero};
        s->e_prev[j] = {zero};
        s->y_prev[j] = {zero};
        s->u_pd[j] = {zero};
        s->fault[j] = {name.upper()}_FAULT_NONE;
        s->held[j] = 0;
        s->primed[j] = 0;
    }}
}}

void {name}_init_at{sfx}({st} *s, const {t} y0_deg[2])
{{
    int j;
    {name}_init{sfx}(s);
    for (j = 0; j < 2; ++j) {{
        const {t} y0 = y0_deg[j];
        if (!(y0 - y0 == {zero})) {{ /* not finite: this joint starts as after init */
            s->fault[j] = {name.upper()}_FAULT_NONFINITE;
            continue;
        }}
        s->y_prev[j] = y0;
        s->u_pd[j] = {pd}(&{name}_joints{sfx}[j], y0, {zero});
        s->u_i[j] = s->u_pd[j]; /* u_I - u_PD = 0: the first tick at rest at y0 outputs 0 V */
        s->primed[j] = 1;
    }}
}}

static {t} {name}_joint_step{sfx}({st} *s, int j, {t} ref, {t} y_in)
{{
    const {consts} *c = &{name}_joints{sfx}[j];
{guard}    const {t} e = ref - y;
    const {t} de = e - s->e_prev[j];
    const {t} dy = y - s->y_prev[j];
    const {t} du_i = {du_i};
    const {t} u_pd = {pd}(c, y, dy);
    {t} u_i = s->u_i[j] + du_i;
    {t} raw = u_i - u_pd;
    if (c->anti_windup && (raw > {vs} || raw < -{vs}) && ((du_i > {zero}) == (raw > {zero}))) {{
        u_i = s->u_i[j];
        raw = u_i - u_pd;
    }}
    s->u_i[j] = u_i;
    s->u_pd[j] = u_pd;
    s->e_prev[j] = e;
    s->y_prev[j] = y;
    if (raw > {vs}) {{
        return {vs};
    }}
    if (raw < -{vs}) {{
        return -{vs};
    }}
    return raw;
}}

void {name}_tick{sfx}({st} *s, const {t} ref_deg[2], const {t} y_deg[2], {t} v_out[2])
{{
    v_out[0] = {name}_joint_step{sfx}(s, 0, ref_deg[0], y_deg[0]);
    v_out[1] = {name}_joint_step{sfx}(s, 1, ref_deg[1], y_deg[1]);
}}
"""


_STATE_GUARD_FIELDS = """    int fault[2];  /* this tick's measurement: {up}_FAULT_NONE (used) or why it was held */
    long held[2];  /* ticks in a row the measurement has been held (0 after a good one; stops at {up}_HELD_MAX) */
    int primed[2]; /* 1: y_prev is a measured angle, so the jump test applies (0 after init until a good tick) */"""


def _header_part(name: str, precision: str, fuzzy: bool) -> str:
    sfx = _SUFFIX[precision]
    t = precision
    st = f"{name}_state{sfx}"
    mp = (
        f"""
/* The thesis fuzzy map F(x1, L1; x2, L2; H) in closed form (a = x1/L1, b = x2/L2, twelve regions IC1..IC12);
   L1, L2 > 0; |F| <= H. */
{t} {name}_fuzzy_map{sfx}({t} x1, {t} l1, {t} x2, {t} l2, {t} h);
"""
        if fuzzy
        else ""
    )
    return f"""
/* ---- {precision} ---- */

/* Controller memory of both joints (index 0: joint 1, 1: joint 2). */
typedef struct {{
    {t} u_i[2];    /* integral state u_I(n) [V] */
    {t} e_prev[2]; /* previous error e(n-1) [deg] */
    {t} y_prev[2]; /* previous (last good) measured angle y(n-1) [deg] */
    {t} u_pd[2];   /* last PD output u_PD(n) [V] (telemetry; the tick does not read it) */
{_STATE_GUARD_FIELDS.format(up=name.upper())}
}} {st};

/* Zero the memory: u_I = 0, e(-1) = y(-1) = 0, as the simulator starts (call before the first tick). */
void {name}_init{sfx}({st} *s);

/* Start bumplessly at rest at the angles y0 [deg]: y(-1) = y0, e(-1) = 0, u_I = u_PD(y0, Dy = 0), so the
   first tick at y = ref = y0 outputs 0 V and the jump test applies from it on. */
void {name}_init_at{sfx}({st} *s, const {t} y0_deg[2]);

/* One sampling period of both joints: reference and measured angles [deg] in, saturated voltages [V] out.
   A measured angle that is not finite, or that moved more than {name.upper()}_MAX_JUMP_DEG per tick since the
   last good one, is replaced by the last good one (fault[j] says why, held[j] counts). */
void {name}_tick{sfx}({st} *s, const {t} ref_deg[2], const {t} y_deg[2], {t} v_out[2]);
{mp}"""


Q16 = 1 << 16
"""Scale of the fixed-point angles [deg] and voltages [V]: an int32 holds value * 65536 (Q16.16)."""
_MANT_BITS = 29  # |mantissa| < 2^29, so a mantissa times a 33-bit difference stays inside int64


def fixed_gain(value: float, what: str) -> tuple[int, int]:
    """The fixed-point form of one multiplier.

    Parameters
    ----------
    value : float
        The multiplier.
    what : str
        What it is, as the message names it.

    Returns
    -------
    m, s : int
        m * 2^-s the nearest 29-bit-mantissa value of ``value``, 0 <= s <= 62.

    Raises
    ------
    ParameterError
        Naming ``what`` if the value is outside what the shifts reach (about 1e-10 .. 5e8).
    """
    if value == 0.0:
        return 0, 0
    s = _MANT_BITS - 1 - math.frexp(abs(value))[1] + 1
    m = round(value * 2.0**s)
    if abs(m) >= 1 << _MANT_BITS:
        s -= 1
        m = round(value * 2.0**s)
    if not 0 <= s <= 62:
        raise ParameterError(
            f"fixed point: {what} = {value!r} is out of the range a 29-bit mantissa with a shift of "
            "0..62 reaches (about 1e-10 .. 5e8); use --precision double or float"
        )
    return int(m), s


def _fixed_q16(value: float, what: str) -> int:
    q = round(value * Q16)
    if not abs(q) < 1 << 31:
        raise ParameterError(f"fixed point: {what} = {value!r} does not fit a Q16.16 int32 (|x| < 32768)")
    return int(q)


def fixed_max_jump(max_jump: float) -> int:
    """The guard's limit in Q16.16.

    Parameters
    ----------
    max_jump : float
        The limit [deg per tick], > 0.

    Returns
    -------
    int
        It in Q16.16, at most INT32_MAX (a larger limit accepts every jump an int32 angle can make in one tick).
    """
    return int(min(round(max_jump * Q16), (1 << 31) - 1))


def _fixed_consts(law: JointLaw, fuzzy: bool) -> tuple[list[tuple[int, int]], list[int]]:
    """The four input multipliers (m, s) and the two singletons in Q16 of one joint's fixed-point tick."""
    from scara_gym.controllers import C_DESIGN, C_HI, C_HPD, C_K1, C_K2, C_K3, C_K4, C_LDE, C_LDY, C_LE, C_LY

    c = law.packed()
    if fuzzy:  # Q16 input -> Q30 normalised map input: x * K / L * 2^14
        gains = [c[C_K1] / c[C_LE], c[C_DESIGN] * c[C_K2] / c[C_LDE], c[C_K3] / c[C_LY], c[C_K4] / c[C_LDY]]
        names = ["K1/L_e", "s K2/L_De", "K3/L_y", "K4/L_Dy"]
        mults = [fixed_gain(g * 2.0**14, n + " * 2^14") for g, n in zip(gains, names, strict=True)]
        return mults, [_fixed_q16(c[C_HI], "H_I"), _fixed_q16(c[C_HPD], "H_PD")]
    mults = [fixed_gain(c[k], n) for k, n in ((C_K1, "K1"), (C_K2, "K2"), (C_K3, "K3"), (C_K4, "K4"))]
    return mults, [0, 0]


def _fixed_header(name: str) -> str:
    return f"""
/* ---- fixed point: angles [deg] and voltages [V] as int32 Q16.16 (value * 65536) ---- */

#define {name.upper()}_Q16_ONE 65536

typedef struct {{
    int32_t u_i[2];    /* integral state u_I(n) [V, Q16.16] */
    int32_t e_prev[2]; /* previous error e(n-1) [deg, Q16.16] */
    int32_t y_prev[2]; /* previous (last good) measured angle y(n-1) [deg, Q16.16] */
    int32_t u_pd[2];   /* last PD output u_PD(n) [V, Q16.16] (telemetry) */
{_STATE_GUARD_FIELDS.format(up=name.upper())}
}} {name}_state_q;

void {name}_init_q({name}_state_q *s);

/* Start bumplessly at rest at y0 [deg, Q16.16]: y(-1) = y0, e(-1) = 0, u_I = u_PD(y0, Dy = 0). */
void {name}_init_at_q({name}_state_q *s, const int32_t y0_q16[2]);

/* One sampling period, integer arithmetic only (int64 intermediates): angles and voltages in Q16.16. A measured
   angle that moved more than {name.upper()}_MAX_JUMP_DEG per tick since the last good one is held, as in the
   double tick. */
void {name}_tick_q({name}_state_q *s, const int32_t ref_q16[2], const int32_t y_q16[2], int32_t v_q16[2]);
"""


def _fixed_source(name: str, laws: tuple[JointLaw, JointLaw], fuzzy: bool, v_sat: float, max_jump: float) -> str:
    from scara_gym.controllers import C_AW

    st = f"{name}_state_q"
    consts = f"{name}_joint_consts_q"
    rows = []
    for j, law in enumerate(laws):
        mults, hs = _fixed_consts(law, fuzzy)
        ms = ", ".join(str(m) for m, _ in mults)
        ss = ", ".join(str(s) for _, s in mults)
        aw = int(law.packed()[C_AW] != 0.0)
        rows.append(f"    {{{{{ms}}}, {{{ss}}}, {hs[0]}, {hs[1]}, {aw}}} /* joint {j + 1} */")
    vs = _fixed_q16(v_sat, "v_sat")
    guard = _guard_code(name, "int64_t", str(fixed_max_jump(max_jump)), "0", "1", finite=False)
    pd_c = f"    const {consts} *c = &{name}_joints_q[j];\n" if fuzzy else ""
    gains = "(K1/L_e, s K2/L_De, K3/L_y, K4/L_Dy) * 2^14" if fuzzy else "K1..K4"
    if fuzzy:
        helpers = f"""
/* n / d for d > 0, rounded to nearest (ties away from zero) */
static int64_t {name}_div_q(int64_t n, int64_t d)
{{
    return n >= 0 ? (n + d / 2) / d : -((-n + d / 2) / d);
}}

/* x * m * 2^-s, rounded to nearest (ties away from zero): an input in Q16.16 to a map input in Q30 */
static int64_t {name}_scale_q(int64_t x, int j, int k)
{{
    return {name}_shift_q(x * {name}_joints_q[j].m[k], {name}_joints_q[j].s[k]);
}}

/* The thesis map in closed form on inputs a, b in Q30, clipped to [-1, 1] (beyond it F no longer changes:
   the strips and corners IC5..IC12 continue the edges of the inner square), output in Q16.16; inside the
   square the four triangles IC1..IC4 share F = H (a + b) / (2 (2 - max(|a|, |b|))). */
static int64_t {name}_map_q(int64_t a, int64_t b, int32_t h)
{{
    const int64_t one = (int64_t)1 << 30;
    int64_t abs_a, abs_b, m, den;
    a = a > one ? one : (a < -one ? -one : a);
    b = b > one ? one : (b < -one ? -one : b);
    abs_a = a < 0 ? -a : a;
    abs_b = b < 0 ? -b : b;
    m = abs_a > abs_b ? abs_a : abs_b;
    den = 2 * (2 * one - m);
    return {name}_shift_q({name}_div_q((a + b) * one, den) * h, 30);
}}
"""
        du_i = f"{name}_map_q({name}_scale_q(e, j, 0), {name}_scale_q(de, j, 1), c->h_i)"
        u_pd = f"{name}_map_q({name}_scale_q(y, j, 2), {name}_scale_q(dy, j, 3), c->h_pd)"
    else:
        helpers = f"""
/* x * m * 2^-s, rounded to nearest (ties away from zero): an angle in Q16.16 times a gain, in Q16.16 V */
static int64_t {name}_scale_q(int64_t x, int j, int k)
{{
    return {name}_shift_q(x * {name}_joints_q[j].m[k], {name}_joints_q[j].s[k]);
}}
"""
        du_i = f"{name}_scale_q(e, j, 0) - {name}_scale_q(de, j, 1)"
        u_pd = f"{name}_scale_q(y, j, 2) + {name}_scale_q(dy, j, 3)"
    return f"""
/* ---- fixed point ---- */

typedef struct {{
    int32_t m[4]; /* input multipliers m * 2^-s: {gains} */
    int32_t s[4];
    int32_t h_i;  /* H_I [V, Q16.16] */
    int32_t h_pd; /* H_PD [V, Q16.16] */
    int anti_windup;
}} {consts};

static const {consts} {name}_joints_q[2] = {{
{("," + chr(10)).join(rows)}
}};

/* x * 2^-s rounded to nearest (ties away from zero), without shifting a negative number */
static int64_t {name}_shift_q(int64_t x, int32_t s)
{{
    int64_t half;
    if (s == 0) {{
        return x;
    }}
    half = (int64_t)1 << (s - 1);
    return x >= 0 ? (x + half) >> s : -((-x + half) >> s);
}}

static int32_t {name}_sat32_q(int64_t x)
{{
    return x > INT32_MAX ? INT32_MAX : (x < -INT32_MAX ? -INT32_MAX : (int32_t)x);
}}
{helpers}
/* u_PD of joint j at the angle y and its change dy [Q16.16] (the tick's positional path, and init_at's) */
static int64_t {name}_pd_q(int j, int64_t y, int64_t dy)
{{
{pd_c}    return {name}_sat32_q({u_pd});
}}

void {name}_init_q({st} *s)
{{
    int j;
    for (j = 0; j < 2; ++j) {{
        s->u_i[j] = 0;
        s->e_prev[j] = 0;
        s->y_prev[j] = 0;
        s->u_pd[j] = 0;
        s->fault[j] = {name.upper()}_FAULT_NONE;
        s->held[j] = 0;
        s->primed[j] = 0;
    }}
}}

void {name}_init_at_q({st} *s, const int32_t y0_q16[2])
{{
    int j;
    {name}_init_q(s);
    for (j = 0; j < 2; ++j) {{
        s->y_prev[j] = y0_q16[j];
        s->u_pd[j] = (int32_t){name}_pd_q(j, y0_q16[j], 0);
        s->u_i[j] = s->u_pd[j]; /* u_I - u_PD = 0: the first tick at rest at y0 outputs 0 V */
        s->primed[j] = 1;
    }}
}}

static int32_t {name}_joint_step_q({st} *s, int j, int32_t ref, int32_t y_in)
{{
    const {consts} *c = &{name}_joints_q[j];
{guard}    const int64_t e = {name}_sat32_q((int64_t)ref - y);
    const int64_t de = e - s->e_prev[j];
    const int64_t dy = y - s->y_prev[j];
    const int64_t du_i = {name}_sat32_q({du_i});
    const int64_t u_pd = {name}_pd_q(j, y, dy);
    int64_t u_i = {name}_sat32_q(s->u_i[j] + du_i);
    int64_t raw = u_i - u_pd;
    if (c->anti_windup && (raw > {vs} || raw < -{vs}) && ((du_i > 0) == (raw > 0))) {{
        u_i = s->u_i[j];
        raw = u_i - u_pd;
    }}
    s->u_i[j] = (int32_t)u_i;
    s->u_pd[j] = (int32_t)u_pd;
    s->e_prev[j] = (int32_t)e;
    s->y_prev[j] = (int32_t)y;
    if (raw > {vs}) {{
        return {vs};
    }}
    if (raw < -{vs}) {{
        return -{vs};
    }}
    return (int32_t)raw;
}}

void {name}_tick_q({st} *s, const int32_t ref_q16[2], const int32_t y_q16[2], int32_t v_q16[2])
{{
    v_q16[0] = {name}_joint_step_q(s, 0, ref_q16[0], y_q16[0]);
    v_q16[1] = {name}_joint_step_q(s, 1, ref_q16[1], y_q16[1]);
}}
"""


def generate_c(
    laws: tuple[JointLaw, JointLaw],
    *,
    name: str = DEFAULT_NAME,
    precision: str = DEFAULT_PRECISION,
    v_sat: float = V_SAT,
    max_jump: float = DEFAULT_MAX_JUMP_DEG,
    origin: str = "",
) -> CSource:
    """The header ``NAME.h`` and source ``NAME.c`` of the two joint laws (see the module docstring).

    Parameters
    ----------
    laws
        (joint 1, joint 2): two :class:`~scara_gym.controllers.FuzzyIPDConstants` or two
        :class:`~scara_gym.controllers.IPDGains`.
    name
        Prefix of the file names and of every C identifier (:func:`check_name`).
    precision
        One of :data:`PRECISIONS` ('both': double and float; 'all': also the fixed point).
    v_sat
        The saturation [V] (default the arm's V_SAT).
    max_jump
        The measurement guard's limit [deg per tick]: a measured angle further than ``max_jump * (held + 1)``
        from the last good one is held (default :data:`DEFAULT_MAX_JUMP_DEG`).
    origin
        A line naming where the constants came from (written in the comments).

    Returns
    -------
    CSource
        The two texts; they depend only on these arguments (no date), so the same preset gives the same files.

    Raises
    ------
    ParameterError
        A bad name, precision, v_sat or max_jump, laws of two kinds, or a constant the chosen precision cannot
        hold (named).
    """
    name = check_name(name)
    sets = check_precision(precision)
    v_sat = check_positive("v_sat", v_sat)
    max_jump = check_max_jump(max_jump)
    from scara_gym.controllers import IPDGains

    fuzzy = _check_laws(laws)
    period = laws[0].T if isinstance(laws[0], IPDGains) else SAMPLE_TIME
    if not fuzzy and laws[0].T != laws[1].T:
        raise ParameterError(f"both joints must have the same sampling period T; got {laws[0].T} and {laws[1].T}")
    for t in sets:  # refuse a constant a float or the fixed point cannot hold before writing anything
        if t == "fixed":
            for law in laws:
                _fixed_consts(law, fuzzy)
            _fixed_q16(v_sat, "v_sat")
            continue
        for law in laws:
            for _, slot, _ in _joint_fields(law):
                c_literal(_packed_value(law, slot), t)
        c_literal(v_sat, t)
        c_literal(max_jump, t)
    guard = f"{name.upper()}_H"
    kind = "fuzzy I-PD (Mamdani, thesis section 4.3)" if fuzzy else "digital I-PD (thesis eq. 4.7)"
    laws_text = "\n".join(_law_comment(j, law) for j, law in enumerate(laws))
    origin_line = f" * From: {origin}\n" if origin else ""
    sfx0 = _SUFFIX.get(sets[0], "_q")
    sets_text = ", ".join(
        {
            "double": "double (no suffix)",
            "float": "float (_f)",
            "fixed": "fixed point (_q, int32 Q16.16 angles and voltages)",
        }[t]
        for t in sets
    )
    intro = f"""/*
 * {name}: {kind} of the two SCARA joints, generated by `scara export` (scara-gym).
{origin_line} * Constants:
{laws_text}
 *
 * Contract: call {name}_init{sfx0} (or {name}_init_at{sfx0}, to start at rest where the arm is) once, then
 * {name}_tick{sfx0} every {period:g} s with the references and the measured joint angles [deg]; it returns the
 * voltages [V], saturated at +-{v_sat:g} V. A measured angle that is not finite or jumps more than
 * {max_jump:g} deg per tick is replaced by the last good one and flagged in the state (fault, held).
 * Function sets: {sets_text}.
 * Standard C99, no allocation, no library calls. The law is scara_gym.controllers.law_step:
 * e = ref - y, De = e - e(n-1), Dy = y - y(n-1); u_I += du_I; v = sat(u_I - u_PD).
 */
"""
    header = intro + f"\n#ifndef {guard}\n#define {guard}\n"
    header += f"\n#define {name.upper()}_SAMPLE_TIME_S {period!r} /* call period of the tick [s] */\n"
    header += f"#define {name.upper()}_V_SAT {v_sat!r} /* saturation of the voltages [V] */\n"
    up = name.upper()
    header += (
        f"#define {up}_MAX_JUMP_DEG {max_jump!r} /* largest accepted change of a measured angle per tick [deg] */\n"
        f"#define {up}_FAULT_NONE {FAULT_NONE} /* fault[j]: the tick used the measured angle */\n"
        f"#define {up}_FAULT_NONFINITE {FAULT_NONFINITE} /* fault[j]: not finite (NaN, inf): last good one held */\n"
        f"#define {up}_FAULT_JUMP {FAULT_JUMP} /* fault[j]: moved > MAX_JUMP_DEG * (held + 1): last good one held */\n"
        f"#define {up}_HELD_MAX {HELD_MAX}L /* held[j] stops counting here */\n"
    )
    if "fixed" in sets:
        header += "\n#include <stdint.h> /* int32_t, int64_t of the fixed-point tick */\n"
    header += '\n#ifdef __cplusplus\nextern "C" {\n#endif\n'
    for t in sets:
        header += _fixed_header(name) if t == "fixed" else _header_part(name, t, fuzzy)
    header += f"\n#ifdef __cplusplus\n}}\n#endif\n\n#endif /* {guard} */\n"

    source = intro + f'\n#include "{name}.h"\n'
    for t in sets:
        source += (
            _fixed_source(name, laws, fuzzy, v_sat, max_jump)
            if t == "fixed"
            else _source_part(name, t, laws, fuzzy, v_sat, max_jump)
        )
    return CSource(f"{name}.h", header, f"{name}.c", source)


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
    "Q16",
    "CSource",
    "Precision",
    "c_literal",
    "check_max_jump",
    "check_name",
    "check_precision",
    "fixed_gain",
    "fixed_max_jump",
    "generate_c",
]
