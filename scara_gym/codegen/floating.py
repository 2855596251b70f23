"""The double and float function sets of the generated C: the state struct and declarations of a precision
(:func:`_header_part`), and its source (:func:`_source_part`): the joint constants, the fuzzy map in closed
form and the tick of :func:`scara_gym.controllers.law_step`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from scara_gym.codegen.common import _STATE_GUARD_FIELDS, _SUFFIX, _guard_code, c_literal

if TYPE_CHECKING:  # the controllers (numba) load when code is generated, not with the CLI's option defaults
    from scara_gym.controllers import JointLaw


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


__all__: list[str] = []
