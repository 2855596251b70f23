"""The fixed-point function set of the generated C (``NAME_tick_q``): angles and voltages as int32 Q16.16,
gains as 29-bit mantissas with shifts, integer arithmetic with int64 intermediates.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from scara_gym.codegen.common import _STATE_GUARD_FIELDS, _guard_code
from scara_gym.errors import ParameterError

if TYPE_CHECKING:  # the controllers (numba) load when code is generated, not with the CLI's option defaults
    from scara_gym.controllers import JointLaw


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


__all__ = [
    "Q16",
    "fixed_gain",
    "fixed_max_jump",
]
