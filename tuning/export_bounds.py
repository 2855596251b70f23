"""The bounds that the measured differences of a compiled controller are checked against.

From the laws' gains and the magnitudes they meet (:class:`LawMagnitudes`): the compiled map's roundings
(:func:`map_bound`), one tick's arithmetic (:func:`tick_arithmetic_bound`), the closed loop's per-tick difference
(:func:`loop_bound`), gathered per precision in :class:`Bounds`; and how far a preset's fixed-point numbers stay
inside Q16.16 (:func:`fixed_headroom`). :mod:`scara_gym.tuning.export_check` checks against them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from scara_gym.controllers import KIND_FUZZY, JointLaw, pack_controllers
from scara_gym.controllers import LawColumn as C
from scara_gym.kernel import Scenario, simulate

UNIT_ROUNDOFF = {"double": 2.0**-53, "float": 2.0**-24}
"""Unit roundoff u of the floating-point sets: a rounded operation's relative error is at most u."""


Q16_HALF_STEP = 2.0**-17
"""Largest rounding error of a value [deg, V] put into Q16.16 (half its step 2^-16)."""


MAP_ROUNDINGS = 20.0
"""Bound on |F_C - F| / H in units of u: 8 u |F| of the closed form's roundings (of both codes) plus 4 u of each
input's relative rounding times the map's largest slope 3 H / 2, both inputs."""


LOOP_MARGIN = 4.0
"""Factor from the per-tick effect of the input rounding (G delta) to its share of the closed-loop bound."""


LOOP_ARITH_MARGIN = 64.0
"""Factor from the per-tick arithmetic bound A to its share of the closed-loop bound. The two factors are not
derived: the feedback sums the per-tick differences (the integral) and the plant feeds them back, more so for a
difference that keeps its sign over many ticks, as the double code's few-ulp difference between the closed form
and the kernel's map does. Measured shares of the bound are on the results page (docs/export.md)."""


def slope_bound(h: float, m: float) -> float:
    """Largest |dF/da| or |dF/db| of the thesis map with singleton ``h`` [V] over |a|, |b| <= m (per unit of a
    normalised input): H (2 + m) / (2 (2 - m)^2) with m capped at 1 (H / 4 at the origin, 3 H / 2 at a corner;
    beyond |a| = 1 the map no longer depends on a).

    Parameters
    ----------
    h : float
        The map's singleton H [V].
    m : float
        The largest normalised input magnitude (dimensionless).

    Returns
    -------
    float
        The slope bound [V per unit of normalised input].
    """
    m = min(max(float(m), 0.0), 1.0)
    return h * (2.0 + m) / (2.0 * (2.0 - m) ** 2)


def input_scales(c: np.ndarray) -> tuple[tuple[float, float], ...]:
    """The fuzzy law's four map inputs as (gain, scale) pairs, the normalised input being gain x / scale of
    x = e, De, y, Dy: (K1, L_e), (s K2, L_De), (K3, L_y), (K4, L_Dy), s the De sign.

    Parameters
    ----------
    c : np.ndarray
        (CTRL_N,) the joint's packed law.

    Returns
    -------
    tuple of (float, float)
        (gain, scale) of e, De, y and Dy, in that order.
    """
    return (c[C.K1], c[C.LE]), (c[C.DESIGN] * c[C.K2], c[C.LDE]), (c[C.K3], c[C.LY]), (c[C.K4], c[C.LDY])


@dataclass(frozen=True)
class LawMagnitudes:
    """The largest magnitudes one joint's law meets over a set of ticks: the normalised map inputs (fuzzy:
    K1 e / L_e, s K2 De / L_De, K3 y / L_y, K4 Dy / L_Dy; I-PD: the products K1 e, K2 De, K3 y, K4 Dy [V]), the
    angles |y|, |ref| [deg], and the integral state before the tick, its increment and u_PD [V].

    Attributes
    ----------
    inputs : (float, float, float, float)
        The largest |input| of each of the four map inputs (fuzzy: dimensionless; I-PD: [V]).
    angle : float
        The largest |y| or |ref| [deg].
    u_i : float
        The largest |u_I| before a tick [V].
    du_i : float
        The largest |du_I| of a tick [V].
    u_pd : float
        The largest |u_PD| [V].
    freeze : bool
        The anti-windup freeze engaged over these ticks (see :func:`loop_bound`).
    """

    inputs: tuple[float, float, float, float]
    angle: float
    u_i: float
    du_i: float
    u_pd: float
    freeze: bool = False

    @classmethod
    def of(
        cls, c: np.ndarray, ref: np.ndarray, y: np.ndarray, e_prev: np.ndarray, y_prev: np.ndarray, u_i: np.ndarray
    ) -> LawMagnitudes:
        """From one joint's per-tick ref, y, e(n-1), y(n-1) [deg] and u_I(n-1) [V] (1-D arrays), packed law ``c``.

        Parameters
        ----------
        c : np.ndarray
            (CTRL_N,) the joint's packed law.
        ref, y, e_prev, y_prev : np.ndarray
            Per tick the reference, the measured angle, the previous error and the previous measured angle [deg].
        u_i : np.ndarray
            Per tick the integral state before it [V].

        Returns
        -------
        LawMagnitudes
            The magnitudes (``freeze`` False).
        """
        e = ref - y
        de, dy = e - e_prev, y - y_prev
        if c[C.KIND] == KIND_FUZZY:
            xs = tuple(gain * x / scale for (gain, scale), x in zip(input_scales(c), (e, de, y, dy), strict=True))
            du_max, pd_max = float(c[C.HI]), float(c[C.HPD])
            a_i, b_i, a_pd, b_pd = (float(np.max(np.abs(x), initial=0.0)) for x in xs)
            du_max = min(du_max, slope_bound(c[C.HI], max(a_i, b_i)) * (a_i + b_i))
            pd_max = min(pd_max, slope_bound(c[C.HPD], max(a_pd, b_pd)) * (a_pd + b_pd))
            inputs = (a_i, b_i, a_pd, b_pd)
        else:
            ps = (c[C.K1] * e, c[C.K2] * de, c[C.K3] * y, c[C.K4] * dy)
            inputs = tuple(float(np.max(np.abs(x), initial=0.0)) for x in ps)  # type: ignore[assignment]
            du_max, pd_max = inputs[0] + inputs[1], inputs[2] + inputs[3]
        angle = float(np.max(np.abs(np.concatenate([ref, y])), initial=0.0))
        return cls(inputs, angle, float(np.max(np.abs(u_i), initial=0.0)), du_max, pd_max)  # type: ignore[arg-type]


def tick_arithmetic_bound(precision: str, c: np.ndarray, mag: LawMagnitudes) -> float:
    """Bound [V] on |v_C - v| of one tick of one joint from the same inputs and state (the arithmetic only).

    Fuzzy, floating point: u (8 (|du_I| + |u_PD|) + 4 sum over the maps of sigma(m) (min(|a|, 1) + min(|b|, 1))
    + 2 (|u_I| + |du_I| + |u_PD|)): the closed form's roundings, the rounded map inputs times the map's slope
    bound :func:`slope_bound`, and the two sums. I-PD: u (6 (|K1 e| + |K2 De| + |K3 y| + |K4 Dy|) + 2 |u_I|).
    Fixed point: the stated bounds of docs/export.md (fuzzy 2^-15 + (H_I + H_PD)(2.5 2^-29 + 2^-31), I-PD
    4 2^-17 + 2^-29 (|K1 e| + |K2 De| + |K3 y| + |K4 Dy|)).

    Parameters
    ----------
    precision : {"double", "float", "fixed"}
        The generated tick's number format.
    c : np.ndarray
        (CTRL_N,) the joint's packed law.
    mag : LawMagnitudes
        The magnitudes the law meets.

    Returns
    -------
    float
        The bound [V].
    """
    fuzzy = c[C.KIND] == KIND_FUZZY
    if precision == "fixed":
        if fuzzy:
            return 2.0**-15 + (c[C.HI] + c[C.HPD]) * (2.5 * 2.0**-29 + 2.0**-31)
        return 4 * 2.0**-17 + 2.0**-29 * sum(mag.inputs)
    u = UNIT_ROUNDOFF[precision]
    if fuzzy:
        a_i, b_i, a_pd, b_pd = mag.inputs
        slopes = slope_bound(c[C.HI], max(a_i, b_i)) * (min(a_i, 1.0) + min(b_i, 1.0))
        slopes += slope_bound(c[C.HPD], max(a_pd, b_pd)) * (min(a_pd, 1.0) + min(b_pd, 1.0))
        return u * (8.0 * (mag.du_i + mag.u_pd) + 4.0 * slopes + 2.0 * (mag.u_i + mag.du_i + mag.u_pd))
    return u * (6.0 * sum(mag.inputs) + 2.0 * mag.u_i)


def input_sensitivity(c: np.ndarray, mag: LawMagnitudes) -> float:
    """G [V/deg]: the largest change of one joint's v(n) when each of ref(n), y(n), ref(n-1), y(n-1) moves by at
    most 1 deg (to first order): 2 g_e + 4 g_De + g_y + 2 g_Dy, g the law's gain on each input (fuzzy: the
    slope bound over the visited inputs times K / L; I-PD: K1, K2, K3, K4).

    Parameters
    ----------
    c, mag
        As :func:`tick_arithmetic_bound`.

    Returns
    -------
    float
        G [V/deg].
    """
    if c[C.KIND] == KIND_FUZZY:
        a_i, b_i, a_pd, b_pd = mag.inputs
        s_i, s_pd = slope_bound(c[C.HI], max(a_i, b_i)), slope_bound(c[C.HPD], max(a_pd, b_pd))
        g = (s_i * c[C.K1] / c[C.LE], s_i * c[C.K2] / c[C.LDE], s_pd * c[C.K3] / c[C.LY], s_pd * c[C.K4] / c[C.LDY])
    else:
        g = (c[C.K1], c[C.K2], c[C.K3], c[C.K4])
    return float(2.0 * g[0] + 4.0 * g[1] + g[2] + 2.0 * g[3])


def input_rounding(precision: str, angle: float) -> float:
    """Largest rounding [deg] of an angle of magnitude up to ``angle`` [deg] put into the precision's numbers.

    Parameters
    ----------
    precision
        As :func:`tick_arithmetic_bound`.
    angle : float
        The largest angle magnitude [deg].

    Returns
    -------
    float
        The rounding [deg] (0 for double, which the kernel shares).
    """
    if precision == "fixed":
        return Q16_HALF_STEP
    return 0.0 if precision == "double" else UNIT_ROUNDOFF[precision] * angle


def loop_bound(precision: str, c: np.ndarray, mag: LawMagnitudes) -> float:
    """Bound [V] on the closed loop's per-tick |v_C - v_kernel| of one joint: LOOP_MARGIN G delta +
    LOOP_ARITH_MARGIN A, with G :func:`input_sensitivity`, delta :func:`input_rounding` of the largest angle and
    A :func:`tick_arithmetic_bound` over the loop's ticks; where the anti-windup freeze engaged (``mag.freeze``),
    plus LOOP_MARGIN |du_I| for the float and fixed point, whose rounding can take the other branch of the
    freeze's test than the double kernel (the freeze is a switch, not covered by a first-order bound).

    Parameters
    ----------
    precision, c
        As :func:`tick_arithmetic_bound`.
    mag : LawMagnitudes
        The magnitudes the loop's ticks meet.

    Returns
    -------
    float
        The bound [V].
    """
    delta = input_rounding(precision, mag.angle)
    bound = LOOP_MARGIN * input_sensitivity(c, mag) * delta
    bound += LOOP_ARITH_MARGIN * tick_arithmetic_bound(precision, c, mag)
    if mag.freeze and precision != "double":  # a rounding can flip the freeze's branch: u_I moves by one du_I
        bound += LOOP_MARGIN * mag.du_i
    return bound


def map_bound(precision: str) -> float:
    """Bound on max |F_C - F| / H of the compiled map (floating point sets): MAP_ROUNDINGS u.

    Parameters
    ----------
    precision : {"double", "float"}
        The generated map's number format.

    Returns
    -------
    float
        The bound (dimensionless, relative to H).
    """
    return MAP_ROUNDINGS * UNIT_ROUNDOFF[precision]


def trajectory_magnitudes(laws: tuple[JointLaw, JointLaw], scenario: Scenario) -> list[tuple[int, LawMagnitudes]]:
    """(joint, magnitudes) of each controlled joint over the kernel's run of ``scenario``.

    Parameters
    ----------
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    scenario : Scenario
        The task.

    Returns
    -------
    list of (int, LawMagnitudes)
        The joint index (0 or 1) and its magnitudes, per controlled joint.
    """
    ctrl = pack_controllers(laws)
    r = simulate(laws, scenario)
    freeze = [False, False]
    if any(getattr(law, "anti_windup", False) for law in laws):
        plain = tuple(dataclasses.replace(law, anti_windup=False) for law in laws)
        r_plain = simulate(plain, scenario)  # the freeze engaged where the integral differs from the plain law's
        freeze = [bool(np.any(r.u_I[:, j] != r_plain.u_I[:, j])) for j in range(2)]
    out = []
    for j in range(2):
        if not scenario.controlled[j]:
            continue
        ref, y = r.ref[:, j], r.q[:, j]
        e = ref - y
        prev = np.concatenate([[0.0], e[:-1]]), np.concatenate([[0.0], y[:-1]])
        u_prev = np.concatenate([[0.0], r.u_I[:-1, j]])
        ok = np.isfinite(y)
        mag = LawMagnitudes.of(ctrl[j], ref[ok], y[ok], prev[0][ok], prev[1][ok], u_prev[ok])
        out.append((j, dataclasses.replace(mag, freeze=freeze[j])))
    return out


@dataclass(frozen=True)
class Bounds:
    """The bounds a precision's measured differences are checked against: ``map`` on max |F_C - F| / H (None:
    no map), ``tick`` [V] on the random ticks, ``loop`` [V] per scenario name.

    Attributes
    ----------
    map : float or None
        Bound on max |F_C - F| / H (None: no map).
    tick : float
        Bound on the random ticks' max |v_C - v| [V].
    loop : mapping of str to float
        Bound on the closed loop's max |v_C - v_kernel| per scenario name [V].
    """

    map: float | None
    tick: float
    loop: Mapping[str, float] = field(default_factory=dict)

    @property
    def loop_max(self) -> float:
        """The largest closed-loop bound over the scenarios [V]."""
        return max(self.loop.values(), default=0.0)


FIXED_RANGE = 32768.0
"""Magnitude limit of a Q16.16 int32 value [deg or V]."""


@dataclass(frozen=True)
class FixedHeadroom:
    """How far a preset's fixed-point numbers stay inside Q16.16 (+-32768) over the thesis scenarios: the largest
    |y|, |ref| [deg], |e| [deg], |u_I| and |u_PD| [V] met, their ratio to the range (``headroom``), and the
    largest |y0| [deg] at which ``init_at``'s u_I = u_PD(y0) still fits (inf: any angle).

    Attributes
    ----------
    angle : float
        The largest |y| or |ref| [deg].
    error : float
        The largest |e| [deg].
    u_i : float
        The largest |u_I| [V].
    u_pd : float
        The largest |u_PD| [V].
    init_at_max_deg : float
        The largest |y0| at which ``init_at`` fits [deg] (inf: any angle).
    """

    angle: float
    error: float
    u_i: float
    u_pd: float
    init_at_max_deg: float

    @property
    def headroom(self) -> float:
        """32768 over the largest of the magnitudes: how many times larger they could grow before saturating."""
        return FIXED_RANGE / max(self.angle, self.error, self.u_i, self.u_pd, 1e-300)


def fixed_headroom(laws: tuple[JointLaw, JointLaw], scenarios: Mapping[str, Scenario]) -> FixedHeadroom:
    """:class:`FixedHeadroom` of ``laws`` over the kernel's runs of ``scenarios`` (controlled joints).

    Parameters
    ----------
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    scenarios : mapping of str to Scenario
        The tasks, by name.

    Returns
    -------
    FixedHeadroom
        The magnitudes met and the headroom.
    """
    ctrl = pack_controllers(laws)
    angle = error = u_i = u_pd = 0.0
    for s in scenarios.values():
        r = simulate(laws, s)
        for j in range(2):
            if not s.controlled[j]:
                continue
            ok = np.isfinite(r.q[:, j])
            angle = max(angle, float(np.max(np.abs(r.q[ok, j]))), float(np.max(np.abs(r.ref[ok, j]))))
            error = max(error, float(np.max(np.abs(r.ref[ok, j] - r.q[ok, j]))))
            u_i = max(u_i, float(np.max(np.abs(r.u_I[ok, j]))))
            u_pd = max(u_pd, float(np.max(np.abs(r.u_PD[ok, j]))))
    if ctrl[0, C.KIND] == KIND_FUZZY:
        init_max = float("inf")  # |u_PD| <= H_PD, which the generator checked fits Q16.16
    else:
        k3 = float(np.max(ctrl[:, C.K3]))
        init_max = float("inf") if k3 <= 1.0 else FIXED_RANGE / k3  # |K3 y0| < 32768 for every |y0| < 32768
    return FixedHeadroom(angle, error, u_i, u_pd, init_max)


__all__ = [
    "FIXED_RANGE",
    "LOOP_ARITH_MARGIN",
    "LOOP_MARGIN",
    "MAP_ROUNDINGS",
    "Q16_HALF_STEP",
    "UNIT_ROUNDOFF",
    "Bounds",
    "FixedHeadroom",
    "LawMagnitudes",
    "fixed_headroom",
    "input_rounding",
    "input_scales",
    "input_sensitivity",
    "loop_bound",
    "map_bound",
    "slope_bound",
    "tick_arithmetic_bound",
    "trajectory_magnitudes",
]
