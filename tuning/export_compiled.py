"""A generated controller (:mod:`scara_gym.codegen`) compiled and driven through ctypes.

:class:`CompiledExport` compiles ``NAME.c`` with the strict C99 flags (:data:`CFLAGS`) and a small batch harness
into a shared library and runs its map, its tick and its closed loop (the compiled tick inside the Python plant,
the kernel's tick loop); :func:`to_c`, :func:`from_c` and :func:`as_seen` convert to and from the tick's numbers.
:mod:`scara_gym.tuning.export_check` measures through it.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scara_gym.codegen import (
    Q16,
    CSource,
)
from scara_gym.controllers import (
    MEM_N,
    MEM_UI,
)
from scara_gym.dynamics import params_tuple, rk4
from scara_gym.errors import ParameterError
from scara_gym.files import write_text_atomic
from scara_gym.kernel import Scenario, compile_scenarios
from scara_gym.params import DEG

CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
"""The flags every generated source must compile with (warnings are errors)."""


OPT = ("-O2",)
"""Optimisation of the checked build (ISO C mode: GCC contracts no a*b+c into an FMA)."""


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
    """Values [deg, V] as the tick of ``precision`` takes them (fixed: Q16.16 int32, rounded, clipped).

    Parameters
    ----------
    precision : {"double", "float", "fixed"}
        The generated tick's number format.
    x : np.ndarray
        Angles [deg] or voltages [V].

    Returns
    -------
    np.ndarray
        ``x`` as float64, float32 or Q16.16 int32.
    """
    x = np.asarray(x, dtype=np.float64)
    if precision == "fixed":
        return np.clip(np.rint(x * Q16), -(2**31 - 1), 2**31 - 1).astype(np.int32)
    return np.ascontiguousarray(x, dtype=_DTYPES[precision])


def from_c(precision: str, x: np.ndarray) -> np.ndarray:
    """The tick's numbers of ``precision`` back as float64 [deg, V].

    Parameters
    ----------
    precision
        As :func:`to_c`.
    x : np.ndarray
        The tick's numbers (Q16.16 int32 for fixed).

    Returns
    -------
    np.ndarray
        ``x`` as float64 [deg, V].
    """
    return np.asarray(x, dtype=np.float64) / (Q16 if precision == "fixed" else 1.0)


def as_seen(precision: str, x: np.ndarray) -> np.ndarray:
    """``x`` rounded to what the tick of ``precision`` receives, as float64 (the reference law's inputs).

    Parameters
    ----------
    precision, x
        As :func:`to_c`.

    Returns
    -------
    np.ndarray
        ``x`` rounded to the precision, as float64 [deg, V].
    """
    return from_c(precision, to_c(precision, x))


def find_cc() -> str | None:
    """The C compiler ``cc`` on PATH, or None.

    Returns
    -------
    str or None
        The compiler's path (None: no ``cc`` on PATH).
    """
    return shutil.which("cc")


class CompiledExport:
    """The generated pair compiled (strict flags) with the batch harness into a shared library in ``folder``.

    Parameters
    ----------
    code : CSource
        The generated header and source (:func:`scara_gym.codegen.generate_c`).
    folder : str or Path
        Where the sources, the harness and the library are written (created if missing).
    cc : str or None
        The C compiler (None: ``cc`` on PATH).
    opt : sequence of str
        Optimisation flags added to :data:`CFLAGS`.

    Attributes
    ----------
    name : str
        The generated code's name (its header's stem).
    fuzzy : bool
        The code holds the fuzzy map.
    precisions : tuple of str
        The generated ticks' precisions, of "double", "float", "fixed".
    dll : ctypes.CDLL
        The compiled library.

    Raises
    ------
    ParameterError
        If no C compiler is found.
    RuntimeError
        If the compilation fails (its first error line).
    """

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
        ``NAME_init_at`` (bumpless at rest there).

        Parameters
        ----------
        precision : str
            One of :attr:`precisions`.
        y0 : sequence of float or None
            The two joint angles [deg] to start at rest at (None: ``NAME_init``).

        Returns
        -------
        np.ndarray
            The state's bytes (uint8).

        Raises
        ------
        ParameterError
            If ``precision`` was not generated.
        """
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
        held[2], primed[2].

        Parameters
        ----------
        precision : str
            One of :attr:`precisions`.
        state : np.ndarray
            A state of that precision (:meth:`new_state`).

        Returns
        -------
        mem : np.ndarray
            (MEM_N,) the memory [V, deg] in MEM_* order.
        info : np.ndarray
            (6,) int: fault[2], held[2], primed[2].
        """
        mem = np.zeros(MEM_N, dtype=_DTYPES[precision])
        info = np.zeros(6, dtype=np.int_)
        getattr(self.dll, f"h_read{_SFX[precision]}")(state, mem, info)
        return from_c(precision, mem), info

    def run(
        self, precision: str, state: np.ndarray, ref: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tick ``state`` (updated) once per row of ref, y (n, 2) [deg]: v (n, 2) [V], fault (n, 2) and the
        integral state u_I after each tick (n, 2) [V].

        Parameters
        ----------
        precision : str
            One of :attr:`precisions`.
        state : np.ndarray
            A state of that precision (:meth:`new_state`), updated in place.
        ref, y : np.ndarray
            (n, 2) reference and measured angles [deg] of n consecutive ticks.

        Returns
        -------
        v : np.ndarray
            (n, 2) voltages [V].
        fault : np.ndarray
            (n, 2) fault flags (codegen.FAULT_*).
        u_i : np.ndarray
            (n, 2) integral state after each tick [V].

        Raises
        ------
        ParameterError
            If ``precision`` was not generated.
        """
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
        """The compiled map at every (x1, L1, x2, L2, H) (1-D arrays of one length; double or float).

        Parameters
        ----------
        precision : {"double", "float"}
            One of :attr:`precisions` (the fixed-point map is internal to its tick).
        x1, l1, x2, l2, h : np.ndarray
            As :func:`~tuning.export_check.map_batch` takes them.

        Returns
        -------
        np.ndarray
            The map's outputs [V], in the precision's numbers.

        Raises
        ------
        ParameterError
            If ``precision`` is fixed or was not generated.
        """
        if precision == "fixed":
            raise ParameterError("the fixed-point map is internal to its tick (inputs in Q30): check the tick")
        args = self._arrays(precision, x1, l1, x2, l2, h)
        out = np.empty_like(args[0])
        getattr(self.dll, f"h_map{_SFX[precision]}")(len(out), *args, out)
        return out

    def law(self, precision: str, ref: np.ndarray, y: np.ndarray, mem: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One tick from each row: ref, y (n, 2) [deg], mem (n, MEM_N) -> v (n, 2) [V] and the memory after it
        (float64, converted from and to the precision's numbers).

        Parameters
        ----------
        precision : str
            One of :attr:`precisions`.
        ref, y : np.ndarray
            (n, 2) reference and measured angles [deg].
        mem : np.ndarray
            (n, MEM_N) the memory before the tick [V, deg] (not changed).

        Returns
        -------
        v : np.ndarray
            (n, 2) voltages [V].
        mem : np.ndarray
            (n, MEM_N) the memory after the tick [V, deg].

        Raises
        ------
        ParameterError
            If ``precision`` was not generated.
        """
        r, yy, m = self._arrays(precision, ref, y, mem)
        m = m.copy()
        v = np.empty_like(r)
        getattr(self.dll, f"h_law{_SFX[precision]}")(len(r), r, yy, m, v)
        return from_c(precision, v), from_c(precision, m)

    def closed_loop(self, precision: str, scenario: Scenario) -> np.ndarray:
        """The kernel's tick loop (:func:`scara_gym.kernel.advance`) with the compiled tick: v (N, 2) [V].

        Parameters
        ----------
        precision, scenario
            As :meth:`closed_loop_trace`.

        Returns
        -------
        np.ndarray
            (N, 2) voltages [V] per tick.

        Raises
        ------
        ParameterError
            If ``precision`` was not generated.
        """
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

        Parameters
        ----------
        precision : str
            One of :attr:`precisions`.
        scenario : Scenario
            The task.
        y0 : sequence of float or None
            Start the controller with ``NAME_init_at(y0)`` [deg] instead of ``NAME_init``.
        corrupt : mapping or None
            Tick -> (joint 1, joint 2) measured angles [deg] that replace the measurement there (None keeps it), for
            glitches and NaN the sensor might deliver.

        Returns
        -------
        LoopTrace
            Per tick the voltage, the true angle, the fault flag and the integral state.

        Raises
        ------
        ParameterError
            If ``precision`` was not generated.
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
    before the tick, the tick's fault flag and the integral state u_I after it [V].

    Attributes
    ----------
    v : np.ndarray
        (N, 2) voltages [V].
    q : np.ndarray
        (N, 2) true joint angles before each tick [deg].
    fault : np.ndarray
        (N, 2) fault flags (codegen.FAULT_*).
    u_i : np.ndarray
        (N, 2) integral state after each tick [V].
    """

    v: np.ndarray
    q: np.ndarray
    fault: np.ndarray
    u_i: np.ndarray


__all__ = [
    "CFLAGS",
    "OPT",
    "CompiledExport",
    "LoopTrace",
    "as_seen",
    "find_cc",
    "from_c",
    "to_c",
]
