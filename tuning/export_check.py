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

from scara_gym.codegen import Q16, CSource
from scara_gym.controllers import (
    C_DESIGN,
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
    JointLaw,
    law_step,
    pack_controllers,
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
/* mem: n rows of 8 (u_i[2], e_prev[2], y_prev[2], u_pd[2]: scara_gym.controllers.MEM_*), updated in place */
void h_law{s}(long n, const {t} *ref, const {t} *y, {t} *mem, {t} *v)
{{
    long i;
    int k;
    {name}_state{s} st;
    for (i = 0; i < n; ++i) {{
        {t} *m = mem + 8 * i;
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
        for p in self.precisions:
            arr = np.ctypeslib.ndpointer(dtype=_DTYPES[p], flags="C_CONTIGUOUS")
            if self.fuzzy and p != "fixed":
                getattr(self.dll, f"h_map{_SFX[p]}").argtypes = [ctypes.c_long, *[arr] * 6]
            getattr(self.dll, f"h_law{_SFX[p]}").argtypes = [ctypes.c_long, *[arr] * 4]
            tick = getattr(self.dll, f"{self.name}_tick{_SFX[p]}")
            tick.argtypes = [arr, arr, arr, arr]  # the state struct is 8 numbers of the precision, in MEM_* order
            self._tick[p] = tick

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
        (state,) = self._arrays(precision, np.zeros(MEM_N))
        scale = Q16 if precision == "fixed" else 1.0
        tick = self._tick[precision]
        cs = compile_scenarios([scenario])
        arm = params_tuple(cs.arm[0])
        T, substeps, plant, mask = float(cs.T[0]), int(cs.substeps[0]), int(cs.plant[0]), cs.mask[0]
        q1, q2, w1, w2 = float(cs.q0[0, 0]), float(cs.q0[0, 1]), 0.0, 0.0
        ref_c, y_c, v_c = (np.zeros(2, dtype=_DTYPES[precision]) for _ in range(3))
        ref_all = to_c(precision, cs.ref[0])
        n_ticks = int(cs.n_ticks[0])
        v = np.zeros((n_ticks, 2))
        has_noise, has_dist = cs.noise.shape[1] > 0, cs.dist.shape[1] > 0
        for n in range(n_ticks):
            for j, q in enumerate((q1, q2)):
                y = q / DEG
                if cs.counts[0, j] > 0.0:
                    y = round(y * cs.counts[0, j] / 360.0) * 360.0 / cs.counts[0, j]
                if has_noise:
                    y += cs.noise[0, n, j]
                y_c[j] = round(y * Q16) if precision == "fixed" else y
                ref_c[j] = ref_all[n, j]
            tick(state, ref_c, y_c, v_c)
            v1 = float(v_c[0]) / scale if mask[0] else 0.0
            v2 = float(v_c[1]) / scale if mask[1] else 0.0
            v[n] = v1, v2
            d1 = float(cs.dist[0, n, 0]) if has_dist else 0.0
            d2 = float(cs.dist[0, n, 1]) if has_dist else 0.0
            q1, q2, w1, w2 = rk4(q1, q2, w1, w2, v1, v2, d1, d2, T, substeps, arm, plant)
            if not (np.isfinite(q1) and np.isfinite(q2)):
                v[n + 1 :] = np.nan
                break
        return v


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


@dataclass(frozen=True)
class Equivalence:
    """Measured differences of one precision: ``map`` max |F_C - F| / H, ``tick`` max |v_C - v| [V] on the
    random ticks, ``loop`` max |v_C - v_kernel| [V] per scenario name."""

    precision: str
    map: float | None
    tick: float
    loop: Mapping[str, float] = field(default_factory=dict)

    @property
    def loop_max(self) -> float:
        """The largest closed-loop difference over the scenarios [V]."""
        return max(self.loop.values(), default=0.0)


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
    docstring). ``samples`` random map inputs and joint steps (samples / 2 ticks of both joints); the float
    code is compared with the double law at the same float-rounded inputs. ``scenarios`` default to the six
    thesis tasks."""
    if scenarios is None:
        from scara_gym.baselines.scenarios import THESIS_SCENARIOS

        scenarios = THESIS_SCENARIOS
    scenarios = {k: dataclasses.replace(s, v_sat=v_sat) for k, s in scenarios.items()}
    compiled = CompiledExport(code, folder, cc=cc)
    ctrl = pack_controllers(laws)
    map_in = random_map_inputs(samples, seed) if compiled.fuzzy else None
    ref, y, mem = random_law_inputs(ctrl, max(samples // 2, 1), seed + 1, v_sat)
    kernel_v = {k: np.where(s.controlled, simulate(laws, s).v, 0.0) for k, s in scenarios.items()}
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
        if p == "fixed":  # only the rows whose angles and errors fit Q16.16 (|x| < 32768 deg)
            diff = diff[fits_q16(*cast)]
        loop = {k: float(np.max(np.abs(compiled.closed_loop(p, s) - kernel_v[k]))) for k, s in scenarios.items()}
        out.append(Equivalence(p, map_err, float(np.max(diff, initial=0.0)), loop))
    return out


__all__ = [
    "CFLAGS",
    "DEFAULT_SAMPLES",
    "OPT",
    "CompiledExport",
    "Equivalence",
    "as_seen",
    "check_export",
    "find_cc",
    "fits_q16",
    "from_c",
    "law_batch",
    "map_batch",
    "normalised_draws",
    "random_law_inputs",
    "random_map_inputs",
    "to_c",
]
