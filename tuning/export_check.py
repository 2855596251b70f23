"""Compile a generated controller (:mod:`scara_gym.codegen`) and measure it against the kernel's law.

:class:`CompiledExport` compiles ``NAME.c`` with the strict C99 flags and a small batch harness into a shared
library and drives it through ctypes; :func:`check_export` measures, per precision, the largest difference of
the compiled fuzzy map from the jitted thesis map, of the tick from :func:`~scara_gym.controllers.law_step` on
random inputs over the maps' ranges, and of the voltages of the closed loop (compiled tick inside the Python
plant, the kernel's tick loop) from :func:`~scara_gym.kernel.simulate` on the thesis scenarios. ``scara export
--check``, the tests and ``experiments/export_equivalence.py`` all measure through here.
"""

from __future__ import annotations

import ctypes
import dataclasses
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

from scara_gym.codegen import (
    DEFAULT_MAX_JUMP_DEG,
    FAULT_JUMP,
    FAULT_NONE,
    FAULT_NONFINITE,
    HELD_MAX,
    Q16,
    CSource,
)
from scara_gym.controllers import (
    C_DESIGN,
    C_HI,
    C_HPD,
    C_K1,
    C_K2,
    C_K3,
    C_K4,
    C_KIND,
    C_LDE,
    C_LDY,
    C_LE,
    C_LY,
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
from scara_gym.dynamics import params_tuple, rk4
from scara_gym.errors import ParameterError
from scara_gym.files import write_text_atomic
from scara_gym.fuzzy.thesis import thesis_map
from scara_gym.kernel import Scenario, compile_scenarios, simulate
from scara_gym.params import DEG, V_SAT

CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
"""The flags every generated source must compile with (warnings are errors)."""
OPT = ("-O2",)
"""Optimisation of the checked build (ISO C mode: GCC contracts no a*b+c into an FMA)."""
DEFAULT_SAMPLES = 1_000_000
"""Random inputs of a check: map evaluations, and joint steps of the tick (two per tick)."""

_HARNESS_MAP = """
void h_map{s}(long n, const {t} *x1, const {t} *l1, const {t} *x2, const {t} *l2, const {t} *h, {t} *out)
{{
    long i;
    for (i = 0; i < n; ++i) {{
        out[i] = {name}_fuzzy_map{s}(x1[i], l1[i], x2[i], l2[i], h[i]);
    }}
}}
"""
_HARNESS_LAW = """
/* mem: n rows of 8 (u_i[2], e_prev[2], y_prev[2], u_pd[2]: scara_gym.controllers.MEM_*), updated in place; each
   row starts unprimed (no jump test), as the tick's state after init, so the tick is law_step on finite inputs */
void h_law{s}(long n, const {t} *ref, const {t} *y, {t} *mem, {t} *v)
{{
    long i;
    int k;
    {name}_state{s} st;
    for (i = 0; i < n; ++i) {{
        {t} *m = mem + 8 * i;
        {name}_init{s}(&st);
        for (k = 0; k < 2; ++k) {{
            st.u_i[k] = m[k];
            st.e_prev[k] = m[2 + k];
            st.y_prev[k] = m[4 + k];
            st.u_pd[k] = m[6 + k];
        }}
        {name}_tick{s}(&st, ref + 2 * i, y + 2 * i, v + 2 * i);
        for (k = 0; k < 2; ++k) {{
            m[k] = st.u_i[k];
            m[2 + k] = st.e_prev[k];
            m[4 + k] = st.y_prev[k];
            m[6 + k] = st.u_pd[k];
        }}
    }}
}}

long h_size{s}(void)
{{
    return (long)sizeof({name}_state{s});
}}

/* the state's numbers: mem (8, MEM_* order) and info (6: fault[2], held[2], primed[2]) */
void h_read{s}(const {name}_state{s} *st, {t} *mem, long *info)
{{
    int k;
    for (k = 0; k < 2; ++k) {{
        mem[k] = st->u_i[k];
        mem[2 + k] = st->e_prev[k];
        mem[4 + k] = st->y_prev[k];
        mem[6 + k] = st->u_pd[k];
        info[k] = st->fault[k];
        info[2 + k] = st->held[k];
        info[4 + k] = st->primed[k];
    }}
}}
"""
_DTYPES = {"double": np.float64, "float": np.float32, "fixed": np.int32}
_SFX = {"double": "", "float": "_f", "fixed": "_q"}
_CTYPE = {"double": "double", "float": "float", "fixed": "int32_t"}


def to_c(precision: str, x: np.ndarray) -> np.ndarray:
    """Values [deg, V] as the tick of ``precision`` takes them (fixed: Q16.16 int32, rounded, clipped)."""
    x = np.asarray(x, dtype=np.float64)
    if precision == "fixed":
        return np.clip(np.rint(x * Q16), -(2**31 - 1), 2**31 - 1).astype(np.int32)
    return np.ascontiguousarray(x, dtype=_DTYPES[precision])


def from_c(precision: str, x: np.ndarray) -> np.ndarray:
    """The tick's numbers of ``precision`` back as float64 [deg, V]."""
    return np.asarray(x, dtype=np.float64) / (Q16 if precision == "fixed" else 1.0)


def as_seen(precision: str, x: np.ndarray) -> np.ndarray:
    """``x`` rounded to what the tick of ``precision`` receives, as float64 (the reference law's inputs)."""
    return from_c(precision, to_c(precision, x))


def find_cc() -> str | None:
    """The C compiler ``cc`` on PATH, or None."""
    return shutil.which("cc")


class CompiledExport:
    """The generated pair compiled (strict flags) with the batch harness into a shared library in ``folder``."""

    def __init__(self, code: CSource, folder: str | Path, cc: str | None = None, opt: Sequence[str] = OPT) -> None:
        cc = cc or find_cc()
        if cc is None:
            raise ParameterError("no C compiler: cc is not on PATH")
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for fname, text in code.files().items():
            write_text_atomic(folder / fname, text)
        self.name = code.header_name[:-2]
        self.fuzzy = f"{self.name}_fuzzy_map(" in code.header or f"{self.name}_fuzzy_map_f(" in code.header
        self.precisions = tuple(p for p in _SFX if f"{self.name}_tick{_SFX[p]}(" in code.header)
        harness = f'#include "{code.header_name}"\n'
        for p in self.precisions:
            fmt = {"s": _SFX[p], "t": _CTYPE[p], "name": self.name}
            harness += (_HARNESS_MAP.format(**fmt) if self.fuzzy and p != "fixed" else "") + _HARNESS_LAW.format(**fmt)
        write_text_atomic(folder / "harness.c", harness)
        lib = folder / f"lib{self.name}_check.so"
        cmd = [
            cc,
            *CFLAGS,
            *opt,
            "-fPIC",
            "-shared",
            "-I",
            str(folder),
            str(folder / code.source_name),
            str(folder / "harness.c"),
            "-o",
            str(lib),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["(no message)"])[0]
            raise RuntimeError(f"{' '.join(cmd[:7])} ... failed: {first}")
        self.dll = ctypes.CDLL(str(lib))
        self._tick: dict[str, Any] = {}
        self._state_bytes: dict[str, int] = {}
        state_arg = np.ctypeslib.ndpointer(dtype=np.uint8, flags="C_CONTIGUOUS")
        info = np.ctypeslib.ndpointer(dtype=np.int_, flags="C_CONTIGUOUS")  # C long
        for p in self.precisions:
            sfx = _SFX[p]
            arr = np.ctypeslib.ndpointer(dtype=_DTYPES[p], flags="C_CONTIGUOUS")
            if self.fuzzy and p != "fixed":
                getattr(self.dll, f"h_map{sfx}").argtypes = [ctypes.c_long, *[arr] * 6]
            getattr(self.dll, f"h_law{sfx}").argtypes = [ctypes.c_long, *[arr] * 4]
            getattr(self.dll, f"h_read{sfx}").argtypes = [state_arg, arr, info]
            size = getattr(self.dll, f"h_size{sfx}")
            size.restype = ctypes.c_long
            self._state_bytes[p] = int(size())
            getattr(self.dll, f"{self.name}_init{sfx}").argtypes = [state_arg]
            getattr(self.dll, f"{self.name}_init_at{sfx}").argtypes = [state_arg, arr]
            tick = getattr(self.dll, f"{self.name}_tick{sfx}")
            tick.argtypes = [state_arg, arr, arr, arr]
            self._tick[p] = tick

    def new_state(self, precision: str, y0: Sequence[float] | None = None) -> np.ndarray:
        """A state of the tick of ``precision`` (its bytes), set by ``NAME_init`` or, given ``y0`` [deg] (2,), by
        ``NAME_init_at`` (bumpless at rest there)."""
        self._arrays(precision)
        state = np.zeros(self._state_bytes[precision], dtype=np.uint8)
        sfx = _SFX[precision]
        if y0 is None:
            getattr(self.dll, f"{self.name}_init{sfx}")(state)
        else:
            (y0_c,) = self._arrays(precision, np.asarray(y0, dtype=np.float64).reshape(2))
            getattr(self.dll, f"{self.name}_init_at{sfx}")(state, y0_c)
        return state

    def read_state(self, precision: str, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mem, info) of a state: mem (MEM_N,) float64 [V, deg] in MEM_* order, info (6,) int: fault[2],
        held[2], primed[2]."""
        mem = np.zeros(MEM_N, dtype=_DTYPES[precision])
        info = np.zeros(6, dtype=np.int_)
        getattr(self.dll, f"h_read{_SFX[precision]}")(state, mem, info)
        return from_c(precision, mem), info

    def run(
        self, precision: str, state: np.ndarray, ref: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tick ``state`` (updated) once per row of ref, y (n, 2) [deg]: v (n, 2) [V], fault (n, 2) and the
        integral state u_I after each tick (n, 2) [V]."""
        r, yy = self._arrays(precision, ref, y)
        v = np.zeros((len(r), 2))
        fault = np.zeros((len(r), 2), dtype=int)
        u_i = np.zeros((len(r), 2))
        v_c = np.zeros(2, dtype=_DTYPES[precision])
        tick = self._tick[precision]
        for n in range(len(r)):
            tick(state, np.ascontiguousarray(r[n]), np.ascontiguousarray(yy[n]), v_c)
            mem, info = self.read_state(precision, state)
            v[n], fault[n], u_i[n] = from_c(precision, v_c), info[:2], mem[MEM_UI : MEM_UI + 2]
        return v, fault, u_i

    def _arrays(self, precision: str, *arrays: np.ndarray) -> list[np.ndarray]:
        if precision not in self.precisions:
            raise ParameterError(f"precision {precision!r} was not generated; have {', '.join(self.precisions)}")
        return [np.ascontiguousarray(to_c(precision, a)) for a in arrays]

    def fuzzy_map(
        self, precision: str, x1: np.ndarray, l1: np.ndarray, x2: np.ndarray, l2: np.ndarray, h: np.ndarray
    ) -> np.ndarray:
        """The compiled map at every (x1, L1, x2, L2, H) (1-D arrays of one length; double or float)."""
        if precision == "fixed":
            raise ParameterError("the fixed-point map is internal to its tick (inputs in Q30): check the tick")
        args = self._arrays(precision, x1, l1, x2, l2, h)
        out = np.empty_like(args[0])
        getattr(self.dll, f"h_map{_SFX[precision]}")(len(out), *args, out)
        return out

    def law(self, precision: str, ref: np.ndarray, y: np.ndarray, mem: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One tick from each row: ref, y (n, 2) [deg], mem (n, MEM_N) -> v (n, 2) [V] and the memory after it
        (float64, converted from and to the precision's numbers)."""
        r, yy, m = self._arrays(precision, ref, y, mem)
        m = m.copy()
        v = np.empty_like(r)
        getattr(self.dll, f"h_law{_SFX[precision]}")(len(r), r, yy, m, v)
        return from_c(precision, v), from_c(precision, m)

    def closed_loop(self, precision: str, scenario: Scenario) -> np.ndarray:
        """The kernel's tick loop (:func:`scara_gym.kernel.advance`) with the compiled tick: v (N, 2) [V]."""
        return self.closed_loop_trace(precision, scenario).v

    def closed_loop_trace(
        self,
        precision: str,
        scenario: Scenario,
        *,
        y0: Sequence[float] | None = None,
        corrupt: Mapping[int, Sequence[float | None]] | None = None,
    ) -> LoopTrace:
        """The kernel's tick loop with the compiled tick, as :meth:`closed_loop`, with its trace.

        ``y0`` [deg]: start the controller with ``NAME_init_at(y0)`` instead of ``NAME_init``; ``corrupt``: tick
        -> (joint 1, joint 2) measured angles [deg] that replace the measurement there (None keeps it), for
        glitches and NaN the sensor might deliver.
        """
        state = self.new_state(precision, y0)
        scale = Q16 if precision == "fixed" else 1.0
        tick = self._tick[precision]
        cs = compile_scenarios([scenario])
        arm = params_tuple(cs.arm[0])
        T, substeps, plant, mask = float(cs.T[0]), int(cs.substeps[0]), int(cs.plant[0]), cs.mask[0]
        q1, q2, w1, w2 = float(cs.q0[0, 0]), float(cs.q0[0, 1]), 0.0, 0.0
        ref_c, y_c, v_c = (np.zeros(2, dtype=_DTYPES[precision]) for _ in range(3))
        ref_all = to_c(precision, cs.ref[0])
        n_ticks = int(cs.n_ticks[0])
        v, q, fault, u_i = (
            np.zeros((n_ticks, 2)),
            np.zeros((n_ticks, 2)),
            np.zeros((n_ticks, 2), int),
            np.zeros((n_ticks, 2)),
        )
        corrupt = corrupt or {}
        has_noise, has_dist = cs.noise.shape[1] > 0, cs.dist.shape[1] > 0
        for n in range(n_ticks):
            for j, qj in enumerate((q1, q2)):
                y = qj / DEG
                q[n, j] = y
                if cs.counts[0, j] > 0.0:
                    y = round(y * cs.counts[0, j] / 360.0) * 360.0 / cs.counts[0, j]
                if has_noise:
                    y += cs.noise[0, n, j]
                bad = corrupt.get(n, (None, None))[j]
                if bad is not None:
                    y = bad
                y_c[j] = to_c(precision, np.array([y]))[0]
                ref_c[j] = ref_all[n, j]
            tick(state, ref_c, y_c, v_c)
            mem, info = self.read_state(precision, state)
            fault[n], u_i[n] = info[:2], mem[MEM_UI : MEM_UI + 2]
            v1 = float(v_c[0]) / scale if mask[0] else 0.0
            v2 = float(v_c[1]) / scale if mask[1] else 0.0
            v[n] = v1, v2
            d1 = float(cs.dist[0, n, 0]) if has_dist else 0.0
            d2 = float(cs.dist[0, n, 1]) if has_dist else 0.0
            q1, q2, w1, w2 = rk4(q1, q2, w1, w2, v1, v2, d1, d2, T, substeps, arm, plant)
            if not (np.isfinite(q1) and np.isfinite(q2)):
                v[n + 1 :] = np.nan
                q[n + 1 :] = np.nan
                break
        return LoopTrace(v, q, fault, u_i)


@dataclass(frozen=True)
class LoopTrace:
    """One closed loop with the compiled tick: per tick (N, 2) the voltage v [V], the true joint angle q [deg]
    before the tick, the tick's fault flag and the integral state u_I after it [V]."""

    v: np.ndarray
    q: np.ndarray
    fault: np.ndarray
    u_i: np.ndarray


@nb.njit(cache=True, error_model="numpy")
def law_batch(ref: np.ndarray, y: np.ndarray, mem: np.ndarray, ctrl: np.ndarray, v_sat: float) -> np.ndarray:
    """:func:`law_step` of both joints on every row (mem (n, MEM_N) updated in place): v (n, 2) [V]."""
    v = np.empty_like(ref)
    for i in range(ref.shape[0]):
        for j in range(2):
            v[i, j] = law_step(j, ref[i, j], y[i, j], mem[i], ctrl[j], v_sat)
    return v


@nb.njit(cache=True, error_model="numpy")
def map_batch(x1: np.ndarray, l1: np.ndarray, x2: np.ndarray, l2: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The jitted thesis map on every row."""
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
    (the linear core near 0 as well as the saturated strips), an eighth exactly on the boundaries -1, 0, 1."""
    x = rng.choice([-1.0, 1.0], n) * 3.0 * 10.0 ** rng.uniform(-3.5, 0.0, n)
    on = rng.random(n) < 0.125
    x[on] = rng.choice([-1.0, 0.0, 1.0], int(on.sum()))
    return x


def random_map_inputs(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """(x1, L1, x2, L2, H): n random maps (L log-uniform 1e-2..1e3, H 1e-1..1e3) at inputs over their regions."""
    rng = np.random.default_rng(seed)
    l1, l2 = 10.0 ** rng.uniform(-2, 3, n), 10.0 ** rng.uniform(-2, 3, n)
    h = 10.0 ** rng.uniform(-1, 3, n)
    return normalised_draws(rng, n) * l1, l1, normalised_draws(rng, n) * l2, l2, h


def random_law_inputs(
    ctrl: np.ndarray, n: int, seed: int, v_sat: float = V_SAT
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ref, y, mem) of n ticks whose map inputs K1 e / L_e, s K2 De / L_De, K3 y / L_y, K4 Dy / L_Dy cover
    [-3, 3] (I-PD: e, De, y, Dy up to +-150 deg) and whose integral states span +-3 v_sat."""
    rng = np.random.default_rng(seed)
    ref, y, mem = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, MEM_N))
    for j in range(2):
        c = ctrl[j]
        if c[C_KIND] == KIND_FUZZY:
            scale = [c[C_LE] / c[C_K1], c[C_LDE] / (c[C_DESIGN] * c[C_K2]), c[C_LY] / c[C_K3], c[C_LDY] / c[C_K4]]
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
    """(n,) bool: the rows whose angles, errors and previous samples [deg] all lie inside Q16.16 (< 32767 deg)."""
    return np.all(np.abs(np.concatenate([ref, y, ref - y, mem[:, 2:6]], axis=1)) < 32767.0, axis=1)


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
    beyond |a| = 1 the map no longer depends on a)."""
    m = min(max(float(m), 0.0), 1.0)
    return h * (2.0 + m) / (2.0 * (2.0 - m) ** 2)


@dataclass(frozen=True)
class LawMagnitudes:
    """The largest magnitudes one joint's law meets over a set of ticks: the normalised map inputs (fuzzy:
    K1 e / L_e, s K2 De / L_De, K3 y / L_y, K4 Dy / L_Dy; I-PD: the products K1 e, K2 De, K3 y, K4 Dy [V]), the
    angles |y|, |ref| [deg], and the integral state before the tick, its increment and u_PD [V]."""

    inputs: tuple[float, float, float, float]
    angle: float
    u_i: float
    du_i: float
    u_pd: float
    freeze: bool = False
    """True when the anti-windup freeze engaged over these ticks (see :func:`loop_bound`)."""

    @classmethod
    def of(
        cls, c: np.ndarray, ref: np.ndarray, y: np.ndarray, e_prev: np.ndarray, y_prev: np.ndarray, u_i: np.ndarray
    ) -> LawMagnitudes:
        """From one joint's per-tick ref, y, e(n-1), y(n-1) [deg] and u_I(n-1) [V] (1-D arrays), packed law ``c``."""
        e = ref - y
        de, dy = e - e_prev, y - y_prev
        if c[C_KIND] == KIND_FUZZY:
            xs = (c[C_K1] * e / c[C_LE], c[C_DESIGN] * c[C_K2] * de / c[C_LDE], c[C_K3] * y / c[C_LY])
            xs = (*xs, c[C_K4] * dy / c[C_LDY])
            du_max, pd_max = float(c[C_HI]), float(c[C_HPD])
            a_i, b_i, a_pd, b_pd = (float(np.max(np.abs(x), initial=0.0)) for x in xs)
            du_max = min(du_max, slope_bound(c[C_HI], max(a_i, b_i)) * (a_i + b_i))
            pd_max = min(pd_max, slope_bound(c[C_HPD], max(a_pd, b_pd)) * (a_pd + b_pd))
            inputs = (a_i, b_i, a_pd, b_pd)
        else:
            ps = (c[C_K1] * e, c[C_K2] * de, c[C_K3] * y, c[C_K4] * dy)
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
    """
    fuzzy = c[C_KIND] == KIND_FUZZY
    if precision == "fixed":
        if fuzzy:
            return 2.0**-15 + (c[C_HI] + c[C_HPD]) * (2.5 * 2.0**-29 + 2.0**-31)
        return 4 * 2.0**-17 + 2.0**-29 * sum(mag.inputs)
    u = UNIT_ROUNDOFF[precision]
    if fuzzy:
        a_i, b_i, a_pd, b_pd = mag.inputs
        slopes = slope_bound(c[C_HI], max(a_i, b_i)) * (min(a_i, 1.0) + min(b_i, 1.0))
        slopes += slope_bound(c[C_HPD], max(a_pd, b_pd)) * (min(a_pd, 1.0) + min(b_pd, 1.0))
        return u * (8.0 * (mag.du_i + mag.u_pd) + 4.0 * slopes + 2.0 * (mag.u_i + mag.du_i + mag.u_pd))
    return u * (6.0 * sum(mag.inputs) + 2.0 * mag.u_i)


def input_sensitivity(c: np.ndarray, mag: LawMagnitudes) -> float:
    """G [V/deg]: the largest change of one joint's v(n) when each of ref(n), y(n), ref(n-1), y(n-1) moves by at
    most 1 deg (to first order): 2 g_e + 4 g_De + g_y + 2 g_Dy, g the law's gain on each input (fuzzy: the
    slope bound over the visited inputs times K / L; I-PD: K1, K2, K3, K4)."""
    if c[C_KIND] == KIND_FUZZY:
        a_i, b_i, a_pd, b_pd = mag.inputs
        s_i, s_pd = slope_bound(c[C_HI], max(a_i, b_i)), slope_bound(c[C_HPD], max(a_pd, b_pd))
        g = (s_i * c[C_K1] / c[C_LE], s_i * c[C_K2] / c[C_LDE], s_pd * c[C_K3] / c[C_LY], s_pd * c[C_K4] / c[C_LDY])
    else:
        g = (c[C_K1], c[C_K2], c[C_K3], c[C_K4])
    return float(2.0 * g[0] + 4.0 * g[1] + g[2] + 2.0 * g[3])


def input_rounding(precision: str, angle: float) -> float:
    """Largest rounding [deg] of an angle of magnitude up to ``angle`` [deg] put into the precision's numbers."""
    if precision == "fixed":
        return Q16_HALF_STEP
    return 0.0 if precision == "double" else UNIT_ROUNDOFF[precision] * angle


def loop_bound(precision: str, c: np.ndarray, mag: LawMagnitudes) -> float:
    """Bound [V] on the closed loop's per-tick |v_C - v_kernel| of one joint: LOOP_MARGIN G delta +
    LOOP_ARITH_MARGIN A, with G :func:`input_sensitivity`, delta :func:`input_rounding` of the largest angle and
    A :func:`tick_arithmetic_bound` over the loop's ticks; where the anti-windup freeze engaged (``mag.freeze``),
    plus LOOP_MARGIN |du_I| for the float and fixed point, whose rounding can take the other branch of the
    freeze's test than the double kernel (the freeze is a switch, not covered by a first-order bound)."""
    delta = input_rounding(precision, mag.angle)
    bound = LOOP_MARGIN * input_sensitivity(c, mag) * delta
    bound += LOOP_ARITH_MARGIN * tick_arithmetic_bound(precision, c, mag)
    if mag.freeze and precision != "double":  # a rounding can flip the freeze's branch: u_I moves by one du_I
        bound += LOOP_MARGIN * mag.du_i
    return bound


def map_bound(precision: str) -> float:
    """Bound on max |F_C - F| / H of the compiled map (floating point sets): MAP_ROUNDINGS u."""
    return MAP_ROUNDINGS * UNIT_ROUNDOFF[precision]


def trajectory_magnitudes(laws: tuple[JointLaw, JointLaw], scenario: Scenario) -> list[tuple[int, LawMagnitudes]]:
    """(joint, magnitudes) of each controlled joint over the kernel's run of ``scenario``."""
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
    no map), ``tick`` [V] on the random ticks, ``loop`` [V] per scenario name."""

    map: float | None
    tick: float
    loop: Mapping[str, float] = field(default_factory=dict)

    @property
    def loop_max(self) -> float:
        """The largest closed-loop bound over the scenarios [V]."""
        return max(self.loop.values(), default=0.0)


@dataclass(frozen=True)
class Equivalence:
    """Measured differences of one precision: ``map`` max |F_C - F| / H, ``tick`` max |v_C - v| [V] on the
    random ticks, ``loop`` max |v_C - v_kernel| [V] per scenario name; ``bounds`` what each is checked against."""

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
        """One phrase per measured difference above its bound (empty: all within)."""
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


FIXED_RANGE = 32768.0
"""Magnitude limit of a Q16.16 int32 value [deg or V]."""


@dataclass(frozen=True)
class FixedHeadroom:
    """How far a preset's fixed-point numbers stay inside Q16.16 (+-32768) over the thesis scenarios: the largest
    |y|, |ref| [deg], |e| [deg], |u_I| and |u_PD| [V] met, their ratio to the range (``headroom``), and the
    largest |y0| [deg] at which ``init_at``'s u_I = u_PD(y0) still fits (inf: any angle)."""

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
    """:class:`FixedHeadroom` of ``laws`` over the kernel's runs of ``scenarios`` (controlled joints)."""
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
    if ctrl[0, C_KIND] == KIND_FUZZY:
        init_max = float("inf")  # |u_PD| <= H_PD, which the generator checked fits Q16.16
    else:
        k3 = float(np.max(ctrl[:, C_K3]))
        init_max = float("inf") if k3 <= 1.0 else FIXED_RANGE / k3  # |K3 y0| < 32768 for every |y0| < 32768
    return FixedHeadroom(angle, error, u_i, u_pd, init_max)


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
    six thesis tasks."""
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
    "CFLAGS",
    "DEFAULT_SAMPLES",
    "FIXED_RANGE",
    "LOOP_ARITH_MARGIN",
    "LOOP_MARGIN",
    "MAP_ROUNDINGS",
    "OPT",
    "Q16_HALF_STEP",
    "UNIT_ROUNDOFF",
    "Bounds",
    "CompiledExport",
    "Equivalence",
    "FixedHeadroom",
    "LawMagnitudes",
    "LoopTrace",
    "as_seen",
    "check_export",
    "find_cc",
    "fits_q16",
    "fixed_headroom",
    "from_c",
    "guarded_run",
    "input_rounding",
    "input_sensitivity",
    "law_batch",
    "loop_bound",
    "map_batch",
    "map_bound",
    "normalised_draws",
    "random_law_inputs",
    "random_map_inputs",
    "slope_bound",
    "tick_arithmetic_bound",
    "to_c",
    "trajectory_magnitudes",
]
