"""Compile a generated controller (:mod:`scara_gym.codegen`) and measure it against the kernel's law.

:class:`CompiledExport` compiles ``NAME.c`` with the strict C99 flags and a small batch harness into a shared
library and drives it through ctypes; :func:`check_export` measures, per precision, the largest difference of
the compiled fuzzy map from the jitted thesis map, of the tick from :func:`~scara_gym.controllers.law_step` on
random inputs over the maps' ranges, and of the voltages of the closed loop (compiled tick inside the Python
plant, the kernel's tick loop) from :func:`~scara_gym.kernel.simulate` on the thesis scenarios. ``scara export
--check``, the tests and ``experiments/export_equivalence.py`` all measure through here.

The compilation is in :mod:`scara_gym.tuning.export_compiled` and the bounds in
:mod:`scara_gym.tuning.export_bounds`; their names are re-exported here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numba as nb
import numpy as np

from scara_gym.codegen import (
    DEFAULT_MAX_JUMP_DEG,
    FAULT_JUMP,
    FAULT_NONE,
    FAULT_NONFINITE,
    HELD_MAX,
    CSource,
)
from scara_gym.controllers import (
    C_KIND,
    KIND_FUZZY,
    MEM_N,
    MEM_UI,
    MEM_UPD,
    MEM_YP,
    JointLaw,
    law_step,
    pack_controllers,
    pd_output,
)
from scara_gym.fuzzy.thesis import thesis_map
from scara_gym.kernel import Scenario, simulate
from scara_gym.params import V_SAT
from scara_gym.tuning.export_bounds import FIXED_RANGE as FIXED_RANGE
from scara_gym.tuning.export_bounds import LOOP_ARITH_MARGIN as LOOP_ARITH_MARGIN
from scara_gym.tuning.export_bounds import LOOP_MARGIN as LOOP_MARGIN
from scara_gym.tuning.export_bounds import MAP_ROUNDINGS as MAP_ROUNDINGS
from scara_gym.tuning.export_bounds import Q16_HALF_STEP as Q16_HALF_STEP
from scara_gym.tuning.export_bounds import UNIT_ROUNDOFF as UNIT_ROUNDOFF
from scara_gym.tuning.export_bounds import (
    Bounds,
    LawMagnitudes,
    input_scales,
    loop_bound,
    map_bound,
    tick_arithmetic_bound,
    trajectory_magnitudes,
)
from scara_gym.tuning.export_bounds import FixedHeadroom as FixedHeadroom
from scara_gym.tuning.export_bounds import fixed_headroom as fixed_headroom
from scara_gym.tuning.export_bounds import input_rounding as input_rounding
from scara_gym.tuning.export_bounds import input_sensitivity as input_sensitivity
from scara_gym.tuning.export_bounds import slope_bound as slope_bound
from scara_gym.tuning.export_compiled import CFLAGS as CFLAGS
from scara_gym.tuning.export_compiled import OPT as OPT
from scara_gym.tuning.export_compiled import (
    CompiledExport,
    as_seen,
)
from scara_gym.tuning.export_compiled import LoopTrace as LoopTrace
from scara_gym.tuning.export_compiled import find_cc as find_cc
from scara_gym.tuning.export_compiled import from_c as from_c
from scara_gym.tuning.export_compiled import to_c as to_c

DEFAULT_SAMPLES = 1_000_000
"""Random inputs of a check: map evaluations, and joint steps of the tick (two per tick)."""


@nb.njit(cache=True, error_model="numpy")
def law_batch(ref: np.ndarray, y: np.ndarray, mem: np.ndarray, ctrl: np.ndarray, v_sat: float) -> np.ndarray:
    """:func:`law_step` of both joints on every row (mem (n, MEM_N) updated in place): v (n, 2) [V].

    Parameters
    ----------
    ref, y : np.ndarray
        (n, 2) reference and measured angles [deg].
    mem : np.ndarray
        (n, MEM_N) the memory of each row [V, deg], updated in place.
    ctrl : np.ndarray
        (2, CTRL_N) the packed laws (:func:`~scara_gym.controllers.pack_controllers`).
    v_sat : float
        Saturation [V].

    Returns
    -------
    np.ndarray
        (n, 2) voltages [V].
    """
    v = np.empty_like(ref)
    for i in range(ref.shape[0]):
        for j in range(2):
            v[i, j] = law_step(j, ref[i, j], y[i, j], mem[i], ctrl[j], v_sat)
    return v


@nb.njit(cache=True, error_model="numpy")
def map_batch(x1: np.ndarray, l1: np.ndarray, x2: np.ndarray, l2: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The jitted thesis map on every row.

    Parameters
    ----------
    x1, l1, x2, l2 : np.ndarray
        The map's two inputs and their scales, one length.
    h : np.ndarray
        The output singleton [V], the same length.

    Returns
    -------
    np.ndarray
        The map's outputs [V].
    """
    out = np.empty_like(x1)
    for i in range(x1.shape[0]):
        out[i] = thesis_map(x1[i], l1[i], x2[i], l2[i], h[i])
    return out


def guarded_run(
    laws: tuple[JointLaw, JointLaw],
    ref: np.ndarray,
    y: np.ndarray,
    *,
    v_sat: float = V_SAT,
    max_jump: float = DEFAULT_MAX_JUMP_DEG,
    y0: Sequence[float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the generated tick does, in Python: the measurement guard, then :func:`law_step` (the reference of
    the tests of the guard and of ``init_at``).

    Parameters
    ----------
    laws
        The two joint laws.
    ref, y
        (n, 2) reference and measured angles [deg] of n consecutive ticks (y may hold NaN, inf, glitches).
    v_sat
        Saturation [V].
    max_jump
        The guard's limit [deg per tick].
    y0
        None: start as ``NAME_init`` (zero memory, no jump test before the first good angle); (2,) [deg]: as
        ``NAME_init_at(y0)`` (y(-1) = y0, e(-1) = 0, u_I = u_PD(y0, 0)).

    Returns
    -------
    tuple of np.ndarray
        v (n, 2) [V], fault (n, 2) (codegen.FAULT_*), u_I after each tick (n, 2) [V].
    """
    ctrl = pack_controllers(laws)
    mem = np.zeros(MEM_N)
    primed, held = [False, False], [0, 0]
    if y0 is not None:
        for j in range(2):
            if np.isfinite(y0[j]):
                u = pd_output(ctrl[j], float(y0[j]), 0.0)
                mem[MEM_YP + j], mem[MEM_UI + j], mem[MEM_UPD + j], primed[j] = y0[j], u, u, True
    n = len(ref)
    v, fault, u_i = np.zeros((n, 2)), np.zeros((n, 2), dtype=int), np.zeros((n, 2))
    for i in range(n):
        for j in range(2):
            yy = float(y[i, j])
            f = FAULT_NONE
            if not np.isfinite(yy):
                f = FAULT_NONFINITE
            elif primed[j] and abs(yy - mem[MEM_YP + j]) > max_jump * (held[j] + 1):
                f = FAULT_JUMP
            if f != FAULT_NONE:
                yy = float(mem[MEM_YP + j])
                held[j] = min(held[j] + 1, HELD_MAX)
            else:
                held[j], primed[j] = 0, True
            v[i, j] = law_step(j, float(ref[i, j]), yy, mem, ctrl[j], v_sat)
            fault[i, j], u_i[i, j] = f, mem[MEM_UI + j]
    return v, fault, u_i


def normalised_draws(rng: np.random.Generator, n: int) -> np.ndarray:
    """n values over [-3, 3], so a map input x/L meets all twelve regions: magnitudes log-uniform from 1e-3.5
    (the linear core near 0 as well as the saturated strips), an eighth exactly on the boundaries -1, 0, 1.

    Parameters
    ----------
    rng : np.random.Generator
        The random source.
    n : int
        How many values.

    Returns
    -------
    np.ndarray
        (n,) the values (dimensionless).
    """
    x = rng.choice([-1.0, 1.0], n) * 3.0 * 10.0 ** rng.uniform(-3.5, 0.0, n)
    on = rng.random(n) < 0.125
    x[on] = rng.choice([-1.0, 0.0, 1.0], int(on.sum()))
    return x


def random_map_inputs(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """(x1, L1, x2, L2, H): n random maps (L log-uniform 1e-2..1e3, H 1e-1..1e3) at inputs over their regions.

    Parameters
    ----------
    n : int
        How many maps.
    seed : int
        Seed of the draws.

    Returns
    -------
    tuple of np.ndarray
        x1, L1, x2, L2 and H [V], each (n,).
    """
    rng = np.random.default_rng(seed)
    l1, l2 = 10.0 ** rng.uniform(-2, 3, n), 10.0 ** rng.uniform(-2, 3, n)
    h = 10.0 ** rng.uniform(-1, 3, n)
    return normalised_draws(rng, n) * l1, l1, normalised_draws(rng, n) * l2, l2, h


def random_law_inputs(
    ctrl: np.ndarray, n: int, seed: int, v_sat: float = V_SAT
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ref, y, mem) of n ticks whose map inputs K1 e / L_e, s K2 De / L_De, K3 y / L_y, K4 Dy / L_Dy cover
    [-3, 3] (I-PD: e, De, y, Dy up to +-150 deg) and whose integral states span +-3 v_sat.

    Parameters
    ----------
    ctrl : np.ndarray
        (2, CTRL_N) the packed laws.
    n : int
        How many ticks.
    seed : int
        Seed of the draws.
    v_sat : float
        Saturation [V].

    Returns
    -------
    ref, y : np.ndarray
        (n, 2) reference and measured angles [deg].
    mem : np.ndarray
        (n, MEM_N) the memory before each tick [V, deg].
    """
    rng = np.random.default_rng(seed)
    ref, y, mem = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, MEM_N))
    for j in range(2):
        c = ctrl[j]
        if c[C_KIND] == KIND_FUZZY:
            scale = [s / gain for gain, s in input_scales(c)]
            scale = [s if np.isfinite(s) else 50.0 for s in scale]  # a zero gain: its input is always 0
        else:
            scale = [50.0] * 4
        e, de, yy, dy = (normalised_draws(rng, n) * s for s in scale)
        y[:, j] = yy
        ref[:, j] = e + yy
        mem[:, 2 + j] = e - de
        mem[:, 4 + j] = yy - dy
        mem[:, j] = rng.uniform(-3.0 * v_sat, 3.0 * v_sat, n)
    return ref, y, mem


def fits_q16(ref: np.ndarray, y: np.ndarray, mem: np.ndarray) -> np.ndarray:
    """(n,) bool: the rows whose angles, errors and previous samples [deg] all lie inside Q16.16 (< 32767 deg).

    Parameters
    ----------
    ref, y : np.ndarray
        (n, 2) reference and measured angles [deg].
    mem : np.ndarray
        (n, MEM_N) the memory [V, deg].

    Returns
    -------
    np.ndarray
        (n,) bool, True where the row fits.
    """
    return np.all(np.abs(np.concatenate([ref, y, ref - y, mem[:, 2:6]], axis=1)) < 32767.0, axis=1)


@dataclass(frozen=True)
class Equivalence:
    """Measured differences of one precision: ``map`` max |F_C - F| / H, ``tick`` max |v_C - v| [V] on the
    random ticks, ``loop`` max |v_C - v_kernel| [V] per scenario name; ``bounds`` what each is checked against.

    Attributes
    ----------
    precision : str
        "double", "float" or "fixed".
    map : float or None
        Max |F_C - F| / H (None: no map measured).
    tick : float
        Max |v_C - v| on the random ticks [V].
    loop : mapping of str to float
        Max |v_C - v_kernel| of the closed loop per scenario name [V].
    bounds : Bounds or None
        What each is checked against (None: nothing).
    """

    precision: str
    map: float | None
    tick: float
    loop: Mapping[str, float] = field(default_factory=dict)
    bounds: Bounds | None = None

    @property
    def loop_max(self) -> float:
        """The largest closed-loop difference over the scenarios [V]."""
        return max(self.loop.values(), default=0.0)

    def exceeded(self) -> list[str]:
        """One phrase per measured difference above its bound (empty: all within).

        Returns
        -------
        list of str
            The phrases.
        """
        b = self.bounds
        if b is None:
            return []
        out = []
        if self.map is not None and b.map is not None and not self.map <= b.map:
            out.append(f"{self.precision} map max|dF|/H {self.map:.3g} > bound {b.map:.3g}")
        if not self.tick <= b.tick:
            out.append(f"{self.precision} tick max|dv| {self.tick:.3g} V > bound {b.tick:.3g} V")
        for k, d in self.loop.items():
            if not d <= b.loop[k]:
                out.append(f"{self.precision} closed loop ({k}) max|dv| {d:.3g} V > bound {b.loop[k]:.3g} V")
        return out


def check_export(
    code: CSource,
    laws: tuple[JointLaw, JointLaw],
    folder: str | Path,
    *,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    scenarios: Mapping[str, Scenario] | None = None,
    v_sat: float = V_SAT,
    cc: str | None = None,
) -> list[Equivalence]:
    """Compile ``code`` (generated from ``laws``) in ``folder`` and measure it per precision (see the module
    docstring), each with its :class:`Bounds` (from the laws' gains and the magnitudes the draws and the
    kernel's runs meet). ``samples`` random map inputs and joint steps (samples / 2 ticks of both joints); the
    float code is compared with the double law at the same float-rounded inputs. ``scenarios`` default to the
    six thesis tasks.

    Parameters
    ----------
    code : CSource
        The generated code (:func:`scara_gym.codegen.generate_c`).
    laws : (JointLaw, JointLaw)
        The laws it was generated from.
    folder : str or Path
        Where it is compiled (:class:`CompiledExport`).
    samples : int
        Random map inputs and joint steps.
    seed : int
        Seed of the random inputs.
    scenarios : mapping of str to Scenario or None
        The closed-loop tasks, by name (None: the six thesis tasks).
    v_sat : float
        Saturation [V] of the law and the tasks.
    cc : str or None
        The C compiler (None: ``cc`` on PATH).

    Returns
    -------
    list of Equivalence
        One per generated precision, with its bounds.

    Raises
    ------
    ParameterError
        If no C compiler is found.
    RuntimeError
        If the compilation fails.
    """
    if scenarios is None:
        from scara_gym.baselines.scenarios import THESIS_SCENARIOS

        scenarios = THESIS_SCENARIOS
    scenarios = {k: dataclasses.replace(s, v_sat=v_sat) for k, s in scenarios.items()}
    compiled = CompiledExport(code, folder, cc=cc)
    ctrl = pack_controllers(laws)
    map_in = random_map_inputs(samples, seed) if compiled.fuzzy else None
    ref, y, mem = random_law_inputs(ctrl, max(samples // 2, 1), seed + 1, v_sat)
    kernel_v = {k: np.where(s.controlled, simulate(laws, s).v, 0.0) for k, s in scenarios.items()}
    loop_mags = {k: trajectory_magnitudes(laws, s) for k, s in scenarios.items()}
    out = []
    for p in compiled.precisions:
        cast = [as_seen(p, a) for a in (ref, y, mem)]  # the inputs the C code sees
        map_err = None
        if map_in is not None and p != "fixed":
            x = [as_seen(p, a) for a in map_in]
            map_err = float(np.max(np.abs(compiled.fuzzy_map(p, *x) - map_batch(*x)) / x[4]))
        mem_py = cast[2].copy()
        v_py = law_batch(cast[0], cast[1], mem_py, ctrl, v_sat)
        v_c, _ = compiled.law(p, *cast)
        diff = np.abs(v_c - v_py)
        rows = np.ones(len(diff), dtype=bool)
        if p == "fixed":  # only the rows whose angles and errors fit Q16.16 (|x| < 32768 deg)
            rows = fits_q16(*cast)
            diff = diff[rows]
        r_in, y_in, m_in = (a[rows] for a in cast)
        tick_bound = max(
            tick_arithmetic_bound(
                p,
                ctrl[j],
                LawMagnitudes.of(ctrl[j], r_in[:, j], y_in[:, j], m_in[:, 2 + j], m_in[:, 4 + j], m_in[:, j]),
            )
            for j in range(2)
        )
        loop = {k: float(np.max(np.abs(compiled.closed_loop(p, s) - kernel_v[k]))) for k, s in scenarios.items()}
        loop_b = {k: max((loop_bound(p, ctrl[j], m) for j, m in loop_mags[k]), default=0.0) for k in scenarios}
        bounds = Bounds(None if map_err is None else map_bound(p), tick_bound, loop_b)
        out.append(Equivalence(p, map_err, float(np.max(diff, initial=0.0)), loop, bounds))
    return out


__all__ = [
    "DEFAULT_SAMPLES",
    "Equivalence",
    "check_export",
    "fits_q16",
    "guarded_run",
    "law_batch",
    "map_batch",
    "normalised_draws",
    "random_law_inputs",
    "random_map_inputs",
]
