"""Identify an arm from voltage-to-angle logs: nonlinear least squares on the full model (3.28) and its loop.

A voltage-to-angle experiment determines each joint's equation of motion only up to that joint's torque
constant, so the fitted quantities are the combinations it can determine (SI units, angles in rad):

* ``I1/K1`` = (J_M1 + J1 + J2 + 2 r) / K_M1, the joint-1 inertia at q2 = 0 over its torque constant [V s^2/rad];
* ``I2/K2`` = (J_M2 + J2) / K_M2 [V s^2/rad];
* ``B1/K1``, ``B2/K2``: damping over torque constant [V s/rad];
* ``r/K1``, ``r/K2``: the coupling inertia over each torque constant [V s^2/rad];
* ``payload``: the end-effector mass [kg], which sets J2 apart from r.

The published K_M1 and the geometry (l1, l2, a1, a2, m1) of the base arm fix the scale; from the fit follow
K_M2, m2, J_M1, J_M2 and the time constants T1, T2, i.e. a full :class:`ArmParams`.

Asked for (``friction="coulomb"``), each joint's Coulomb friction torque is fitted too, over its torque
constant: ``Fc1/K1``, ``Fc2/K2`` [V] (:data:`FRICTION_PARAMETERS`), the voltage that balances the friction,
with the smooth sign tanh(q' / v_s) of :mod:`scara_gym.dynamics` at the base arm's ``fc_speed`` (fixed: the
term is then linear in the friction, in the first stage's regressor as in the damping's column). Without it
(the default) the model has viscous damping only and every output is as before the term existed.

Besides the arm, a real log shows its measurement chain (:class:`~scara_gym.params.LoopParams`): a loop delay
of whole sampling periods (the voltage logged at row k reaches the arm ``delay`` periods later; before the
first row it receives the first row's voltage) and an encoder zero offset (logged angle = true angle +
offset). Joint 2's offset is estimated (the dynamics depend on the true q2 through cos q2); joint 1's zero is
arbitrary (nothing depends on q1), so it is not identifiable and is reported as 0. Each log's initial angles
and speeds are fitted too, so a log need not start at rest.

The fit: (1) a global first stage that needs no start, linear least squares of the model's regressor form on
Savitzky-Golay derivatives of the logged angles (the equations (3.28) divided by each torque constant are
linear in the quantities above and mL/K); (2) nonlinear least squares (:func:`scipy.optimize.least_squares`,
Levenberg-Marquardt) of the logged angles against the model driven by the logged voltages (the kernel's RK4,
each voltage held until the next row; on the log's grid with the voltages of its dropped rows fitted too, or on
its own time stamps when they are jittered), from each start: the first stage's, the
thesis' own identification (figures 5.2-5.3) and the caller's; the lowest-cost physical answer is kept. The
delay is scanned (or given): the fit is repeated at neighbouring delays and the 95 % interval of the delay is
the set of delays the likelihood-ratio test (chi^2, 1 degree of freedom) does not reject. The other intervals
are 95 % (Student t) from the Jacobian at the solution and the residual variance, each joint's residuals
weighted by its own scatter.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from scara_gym.dynamics import PLANT_NONLINEAR, rk4_step
from scara_gym.errors import ParameterError, check_choice
from scara_gym.params import (
    DEG,
    FRICTION_MODELS,
    MAX_DELAY_TICKS,
    N_PACKED,
    P_B1,
    P_B2,
    P_FC1,
    P_FC2,
    P_INV_VS,
    P_J1,
    P_J2,
    P_JM1,
    P_JM2,
    P_K1,
    P_K2,
    P_R,
    THESIS_ARM,
    V_SAT,
    ArmParams,
    LoopParams,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

LOG_COLUMNS = ("t", "v1", "v2", "q1", "q2")
"""Columns a log must have (header names, any order, case ignored): s, V, V, deg, deg."""

KNOWN_EXTRA_COLUMNS = ("ref",)
"""Columns a log may have that the fit does not use and need no mention (``scara simulate --out`` writes ref)."""

MAX_LOG_BYTES = 64 * 2**20
"""Largest log file read [bytes] (a 1 kHz log of ten minutes is about 40 MB); larger ones are refused unread."""

MAX_PERIOD_S = 0.05
"""Largest median sampling period of a log [s]; a larger one is taken for time in milliseconds and refused."""

MAX_GAP_PERIODS = 20
"""Largest step between two rows [median sampling periods]: dropped rows up to this are bridged (see
:data:`GRID_TOLERANCE`); a longer gap is refused (the voltage over it is unknown)."""

GRID_TOLERANCE = 0.01
"""A log whose every time stamp lies within this fraction of a period of the grid t0 + k T is on that grid: the
ticks it lacks are dropped rows, whose voltages the fit estimates; other logs are simulated on their own time
stamps, each voltage held until the next row."""

MAX_DROPPED_ROWS = 50
"""Most rows a log on a grid may lack (each dropped row's two voltages are fitted)."""

RADIAN_SPAN_DEG = 2.0 * math.pi
"""A file log whose angles both span less than this [deg] is taken for angles in radians and refused."""

V_SAT_TOLERANCE = 1e-9
"""Relative margin above :data:`~scara_gym.params.V_SAT` still accepted as the saturated value."""

PARAMETERS = ("I1/K1", "I2/K2", "B1/K1", "B2/K2", "r/K1", "r/K2", "payload")
"""The identified quantities, in the order of :attr:`Identification.values`."""

FRICTION_PARAMETERS = ("Fc1/K1", "Fc2/K2")
"""The Coulomb friction torques over each torque constant [V], identified after :data:`PARAMETERS` when asked."""

FRICTION_SCALE_V = 1.0
"""A friction quantity counts as not identified when its 95 % half-width exceeds this voltage [V] (an eighth of
the saturation)."""

UNITS = {
    "I1/K1": "V s^2/rad",
    "I2/K2": "V s^2/rad",
    "B1/K1": "V s/rad",
    "B2/K2": "V s/rad",
    "r/K1": "V s^2/rad",
    "r/K2": "V s^2/rad",
    "payload": "kg",
    "Fc1/K1": "V",
    "Fc2/K2": "V",
}
"""Unit of each identified quantity."""

JOINT_PARAMETERS = {1: ("I1/K1", "B1/K1", "r/K1"), 2: ("I2/K2", "B2/K2", "r/K2")}
"""The quantities a joint's own voltage determines (refused, by name, when that joint is not excited)."""

MIN_EXCITATION_V = 1e-6
"""A joint whose logged voltage never exceeds this [V] is not excited."""

CONDITION_LIMIT = 1e-9
"""Smallest ratio of the scaled Jacobian's singular values below which a parameter is not identifiable."""

CONFIDENCE = 0.95
"""Level of the printed intervals."""

PAYLOAD_SCALE_KG = THESIS_ARM.m2
"""The payload counts as not identified when its 95 % half-width exceeds this mass [kg] (link 2's)."""

FILTER_WINDOW_S = 0.05
"""Window of the Savitzky-Golay derivatives of the first stage [s] (cubic; a third of the faster time constant)."""


@dataclass(frozen=True)
class ArmLog:
    """One experiment: sample times, voltages and angles.

    Attributes
    ----------
    t : ndarray
        Sample times [s], (N,), increasing.
    v : ndarray
        Voltages [V], (N, 2).
    q : ndarray
        Angles [deg], (N, 2).
    name : str
        The log's name in messages (its file).
    lines : tuple of int or None
        The file's line numbers of the rows (for messages; None: rows counted from 0).
    ignored : tuple of str
        The header's columns the fit does not use (beyond :data:`KNOWN_EXTRA_COLUMNS`).
    """

    t: np.ndarray
    v: np.ndarray
    q: np.ndarray
    name: str = ""
    lines: tuple[int, ...] | None = field(default=None, repr=False)
    ignored: tuple[str, ...] = ()

    @property
    def period(self) -> float:
        """Nominal sampling period [s]: the median step of ``t``."""
        return float(np.median(np.diff(self.t)))

    @property
    def uniform(self) -> bool:
        """Whether every step of ``t`` is the nominal period (to 1e-6 relative)."""
        dt = np.diff(self.t)
        return bool(np.ptp(dt) <= 1e-6 * self.period)

    @property
    def ticks(self) -> np.ndarray | None:
        """Each row's tick on the grid t0 + k period (``arange(N)`` for a uniform log), or None when the time stamps
        are off any grid by more than :data:`GRID_TOLERANCE` periods (jitter)."""
        k = (self.t - self.t[0]) / self.period
        r = np.round(k)
        return r.astype(np.int64) if np.abs(k - r).max() <= GRID_TOLERANCE else None

    @property
    def dropped(self) -> np.ndarray:
        """The grid ticks the log lacks (dropped rows; empty for a uniform or jittered log)."""
        ticks = self.ticks
        if ticks is None:
            return np.zeros(0, np.int64)
        return np.setdiff1d(np.arange(ticks[-1] + 1), ticks)

    def where(self, row: int) -> str:
        """Where a row is, for messages.

        Parameters
        ----------
        row : int
            The row index.

        Returns
        -------
        str
            ``"line N"`` of the file, or ``"row N"`` of an array log.
        """
        return f"line {self.lines[row]}" if self.lines is not None else f"row {row}"


def _csv_fields(line: str) -> list[str]:
    return next(csv.reader([line]))


def parse_log(text: str, name: str = "log") -> ArmLog:
    """The log of a CSV text (see :func:`read_log`).

    A leading UTF-8 BOM, blank lines and CRLF line ends are accepted; a duplicated column, a row with more or
    fewer fields than the header, a non-number, time in milliseconds and angles in radians are refused.

    Parameters
    ----------
    text : str
        The CSV text.
    name : str
        The log's name in messages.

    Returns
    -------
    ArmLog
        The log.

    Raises
    ------
    ParameterError
        Naming the line and what is wrong.
    """
    text = text.removeprefix("\ufeff")
    records = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip()]
    if not records:
        raise ParameterError(f"log {name} is empty; expected a CSV header with columns {', '.join(LOG_COLUMNS)}")
    header = [h.strip().lower() for h in _csv_fields(records[0][1])]
    for k, h in enumerate(header):
        if h in header[:k]:
            raise ParameterError(
                f"log {name}: column {h!r} appears twice in its header (columns {header.index(h) + 1} and "
                f"{k + 1}); give each column once"
            )
    missing = [c for c in LOG_COLUMNS if c not in header]
    if missing:
        raise ParameterError(
            f"log {name} lacks column(s) {', '.join(missing)} (its header: {', '.join(header)}); "
            f"expected t, v1, v2, q1, q2 (s, V, V, deg, deg)"
        )
    idx = [header.index(c) for c in LOG_COLUMNS]
    data = np.empty((len(records) - 1, len(LOG_COLUMNS)))
    for i, (lineno, line) in enumerate(records[1:]):
        row = _csv_fields(line)
        if len(row) != len(header):
            more = "more" if len(row) > len(header) else "fewer"
            raise ParameterError(
                f"log {name} line {lineno} has {len(row)} fields, {more} than the header's {len(header)} "
                f"({', '.join(header)}); got {line.strip()!r}"
            )
        try:
            data[i] = [float(row[k]) for k in idx]
        except ValueError:
            raise ParameterError(
                f"log {name} line {lineno}: expected numbers in columns {', '.join(LOG_COLUMNS)}; got {line.strip()!r}"
            ) from None
    ignored = tuple(h for h in header if h not in LOG_COLUMNS and h not in KNOWN_EXTRA_COLUMNS)
    log = make_log(data[:, 0], data[:, 1:3], data[:, 3:5], name=f"log {name}", lines=tuple(r[0] for r in records[1:]))
    log = dataclasses.replace(log, name=name, ignored=ignored)
    check_units(log)
    return log


def check_file(path: str | Path, max_bytes: int = MAX_LOG_BYTES) -> Path:
    """``path`` if it is a regular file of at most ``max_bytes`` bytes (checked before reading: a device such as
    /dev/zero or a fifo would never end).

    Parameters
    ----------
    path : str or Path
        The log file.
    max_bytes : int
        The largest size accepted [bytes].

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ParameterError
        If it does not exist, is not a regular file, or is larger.
    """
    path = Path(path)
    if not path.exists():
        raise ParameterError(f"log {path} cannot be read: no such file")
    if not path.is_file():
        raise ParameterError(f"log {path} is not a regular file (a device or a fifo); expected a CSV log")
    if (size := path.stat().st_size) > max_bytes:
        raise ParameterError(f"log {path} holds {size} bytes, more than the {max_bytes} accepted")
    return path


def read_log(path: str | Path) -> ArmLog:
    """A log CSV with a header naming at least t, v1, v2, q1, q2 (s, V, V, deg, deg).

    The file must be regular and at most :data:`MAX_LOG_BYTES` (checked before reading); see :func:`parse_log`
    and :func:`make_log` for what its rows must hold.

    Parameters
    ----------
    path : str or Path
        The log file.

    Returns
    -------
    ArmLog
        The log, named by its path.

    Raises
    ------
    ParameterError
        Naming the file (and the line) if it cannot be read, is not UTF-8, or its content is refused.
    """
    path = check_file(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"log {path} is not UTF-8 text (byte {exc.start}); expected a CSV log") from None
    except OSError as exc:
        raise ParameterError(f"log {path} cannot be read: {exc.strerror or exc}") from None
    return parse_log(text, str(path))


def make_log(
    t: np.ndarray, v: np.ndarray, q: np.ndarray, name: str = "log", lines: tuple[int, ...] | None = None
) -> ArmLog:
    """A validated :class:`ArmLog`; ParameterError naming the row (``lines``: its file line numbers).

    Parameters
    ----------
    t : array (N,)
        Sample times [s], strictly increasing; dropped rows are accepted up to gaps of :data:`MAX_GAP_PERIODS`
        median periods and :data:`MAX_DROPPED_ROWS` in all (their voltages are fitted).
    v : array (N, 2)
        Logged voltages [V], within the saturation +-:data:`~scara_gym.params.V_SAT`.
    q : array (N, 2)
        Logged angles [deg] (q2 = 0 the straight arm).
    name, lines
        The log's name and its rows' line numbers, for messages.

    Returns
    -------
    ArmLog
        At least 10 finite samples.

    Raises
    ------
    ParameterError
        On any of the above, naming the row.
    """
    t, v, q = np.asarray(t, float), np.asarray(v, float), np.asarray(q, float)
    if t.ndim != 1 or len(t) < 10 or v.shape != (len(t), 2) or q.shape != (len(t), 2):
        raise ParameterError(f"{name}: need at least 10 samples of t, v1, v2, q1, q2; got {len(t)}")
    log = ArmLog(t=t, v=v, q=q, name=name, lines=lines)
    table = np.column_stack([t, v, q])
    bad = np.argwhere(~np.isfinite(table))
    if bad.size:
        k, c = bad[0]
        raise ParameterError(
            f"{name} {log.where(k)}: {LOG_COLUMNS[c]} = {table[k, c]}; t, v1, v2, q1, q2 must be finite numbers"
        )
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise ParameterError(
            f"{name} {log.where(k)}: t = {t[k]:.9g} s does not increase (the row before: {t[k - 1]:.9g} s); "
            f"rows must be in time order, each time once"
        )
    period = float(np.median(dt))
    gaps = np.flatnonzero(dt > MAX_GAP_PERIODS * period)
    if gaps.size:
        k = int(gaps[0]) + 1
        raise ParameterError(
            f"{name} {log.where(k)}: a gap of {dt[k - 1]:.6g} s after t = {t[k - 1]:.9g} s ({dt[k - 1] / period:.0f} "
            f"sampling periods of {period:.6g} s, more than {MAX_GAP_PERIODS}); the voltage over it is unknown: "
            f"split the log there"
        )
    if (n_dropped := len(log.dropped)) > MAX_DROPPED_ROWS:
        first = int(np.searchsorted(log.ticks, log.dropped[0]))
        raise ParameterError(
            f"{name}: {n_dropped} rows of its {period:.6g} s grid are missing (the first before {log.where(first)}); "
            f"at most {MAX_DROPPED_ROWS} dropped rows are bridged (their voltages are estimated): split the log"
        )
    over = np.argwhere(np.abs(v) > V_SAT * (1.0 + V_SAT_TOLERANCE))
    if over.size:
        k, j = over[0]
        raise ParameterError(
            f"{name} {log.where(k)}: v{j + 1} = {v[k, j]:.6g} V is beyond the amplifier's saturation "
            f"(+-{V_SAT:g} V), so the arm cannot have received it; log the voltage after the saturation"
        )
    return log


def check_units(log: ArmLog) -> None:
    """ParameterError if a log's time looks like milliseconds or its angles like radians (both measured by name).

    Time: a median sampling period above :data:`MAX_PERIOD_S`. Angles: both joints spanning less than
    :data:`RADIAN_SPAN_DEG` (a log in degrees moving so little cannot identify the coupling anyway).

    Parameters
    ----------
    log : ArmLog
        The log.

    Raises
    ------
    ParameterError
        Naming the log and the suspected unit.
    """
    period = log.period
    if period > MAX_PERIOD_S:
        raise ParameterError(
            f"log {log.name}: t steps by {period:.6g} (median): milliseconds? this needs seconds (a sampling "
            f"period of at most {MAX_PERIOD_S:g} s)"
        )
    span = np.ptp(log.q, axis=0)
    if (span < RADIAN_SPAN_DEG).all():
        j = int(np.argmax(span))
        raise ParameterError(
            f"log {log.name}: q{j + 1} spans {span[j]:.3g} (q{2 - j} {span[1 - j]:.3g}): radians? this needs "
            f"degrees (a log in degrees must move a joint by more than {RADIAN_SPAN_DEG:.3g} deg)"
        )


# --- the parameterisation -------------------------------------------------------------------------------
def theta_of(arm: ArmParams) -> np.ndarray:
    """The identified quantities of an arm.

    Parameters
    ----------
    arm : ArmParams
        The arm.

    Returns
    -------
    ndarray
        Its values of :data:`PARAMETERS` (units :data:`UNITS`).
    """
    p = arm.packed()
    k1, k2 = p[P_K1], p[P_K2]
    return np.array(
        [
            (p[P_JM1] + p[P_J1] + p[P_J2] + 2.0 * p[P_R]) / k1,
            (p[P_JM2] + p[P_J2]) / k2,
            p[P_B1] / k1,
            p[P_B2] / k2,
            p[P_R] / k1,
            p[P_R] / k2,
            arm.payload,
        ]
    )


def friction_of(arm: ArmParams) -> np.ndarray:
    """The identified friction quantities (:data:`FRICTION_PARAMETERS`) of an arm.

    Parameters
    ----------
    arm : ArmParams
        The arm.

    Returns
    -------
    ndarray
        [fc1 / K_M1, fc2 / K_M2]: each joint's Coulomb torque over its torque constant [V], shape (2,).
    """
    return np.array([arm.fc1 / arm.K_M1, arm.fc2 / arm.K_M2])


def _packed_of(theta: np.ndarray, base: ArmParams) -> np.ndarray:
    """The packed vector of (3.28) for ``theta`` on the base arm's geometry, K_M1 and fc_speed (no validation):
    :data:`PARAMETERS`, then :data:`FRICTION_PARAMETERS` when fitted (no friction otherwise)."""
    i1, i2, b1, b2, rk1, rk2, m_l = theta[: len(PARAMETERS)]
    k1 = base.K_M1
    r = rk1 * k1
    k2 = r / rk2
    l1, l2, a1, a2 = base.l1, base.l2, base.a1, base.a2
    m2 = (r - m_l * l1 * l2) / (l1 * a2)
    j2 = m2 * a2**2 + m_l * l2**2
    j1 = base.m1 * base.mass_scale * a1**2 + m2 * l1**2 + m_l * l1**2
    p = np.empty(N_PACKED)
    p[P_J1], p[P_J2], p[P_R] = j1, j2, r
    p[P_JM1] = i1 * k1 - j1 - j2 - 2.0 * r
    p[P_JM2] = i2 * k2 - j2
    p[P_B1], p[P_B2] = b1 * k1, b2 * k2
    p[P_K1], p[P_K2] = k1, k2
    fc = theta[len(PARAMETERS) :]
    p[P_FC1], p[P_FC2] = (fc[0] * k1, fc[1] * k2) if len(fc) else (0.0, 0.0)
    p[P_INV_VS] = 1.0 / base.fc_speed
    return p


def arm_of(theta: Sequence[float], base: ArmParams = THESIS_ARM) -> ArmParams:
    """The :class:`ArmParams` whose identified quantities are ``theta``.

    Parameters
    ----------
    theta : sequence of float
        Values of :data:`PARAMETERS` (units :data:`UNITS`), then optionally of :data:`FRICTION_PARAMETERS`
        (without them the arm has no friction).
    base : ArmParams
        The arm whose geometry, m1, K_M1 and fc_speed are kept.

    Returns
    -------
    ArmParams
        The arm. A friction fitted below 0 (noise on an arm with none) gives an arm with none on that joint.

    Raises
    ------
    ParameterError
        If they imply a non-physical arm (negative link mass or rotor inertia).
    """
    theta = np.asarray(theta, float)
    friction = theta[len(PARAMETERS) :]
    base = dataclasses.replace(base, payload=0.0, damping_scale=1.0, torque_scale=1.0)
    p = _packed_of(theta, base)
    m_l = float(theta[6])
    m2 = (p[P_R] - m_l * base.l1 * base.l2) / (base.l1 * base.a2) / base.mass_scale
    bad = {
        "m2": m2,
        "J_M1": p[P_JM1],
        "J_M2": p[P_JM2],
        "K_M2": p[P_K2],
        "B_M1": p[P_B1],
        "B_M2": p[P_B2],
        "payload": m_l + 1e-12,
    }
    for name, value in bad.items():
        if not value > 0:
            raise ParameterError(
                f"the identified quantities imply {name} = {value:.4g}, which is not physical "
                f"(must be > 0); check the logs' units (s, V, deg) and excitation"
            )
    arm = dataclasses.replace(
        base, m2=float(m2), J_M1=float(p[P_JM1]), J_M2=float(p[P_JM2]), K_M2_deg=float(p[P_K2] / DEG), T1=1.0, T2=1.0
    )
    no_load = arm.packed()  # T only scales B: derive T from the fitted damping at no load
    t1 = (no_load[P_JM1] + no_load[P_J1] + no_load[P_J2] + 2.0 * no_load[P_R]) / p[P_B1]
    t2 = (no_load[P_JM2] + no_load[P_J2]) / p[P_B2]
    fc1, fc2 = (max(float(p[P_FC1]), 0.0), max(float(p[P_FC2]), 0.0)) if len(friction) else (0.0, 0.0)
    return dataclasses.replace(arm, T1=float(t1), T2=float(t2), payload=max(m_l, 0.0), fc1=fc1, fc2=fc2)


def thesis_start() -> np.ndarray:
    """The starting point: the thesis' own identification (first-order fits of figures 5.2-5.3, no payload).

    Returns
    -------
    ndarray
        :func:`theta_of` the thesis arm.
    """
    return theta_of(THESIS_ARM)


# --- the model of a log ------------------------------------------------------------------------------------
@nb.njit(cache=True, error_model="numpy")
def _replay_steps(x0: np.ndarray, v: np.ndarray, dts: np.ndarray, substeps: int, p: np.ndarray) -> np.ndarray:
    """Angles [rad] (N+1, 2) from x0 under the voltages v (N, 2) held over the steps dts (N,) [s]."""
    n = v.shape[0]
    out = np.empty((n + 1, 2))
    x = x0.copy()
    out[0, 0], out[0, 1] = x[0], x[1]
    for k in range(n):
        rk4_step(x, v[k, 0], v[k, 1], 0.0, 0.0, dts[k], substeps, p, PLANT_NONLINEAR)
        out[k + 1, 0], out[k + 1, 1] = x[0], x[1]
    return out


def applied_voltages(log: ArmLog, delay: int = 0) -> np.ndarray:
    """The voltages (N-1, 2) [V] the arm receives over each step [t_k, t_k+1) with a loop delay of ``delay`` ticks,
    on the log's own time stamps.

    Without delay, row k's own; with one, the latest row logged at least ``delay`` nominal periods before t_k
    (row k - delay of a uniform log), and the first row's before it (the log does not say what came before; an
    arm at rest under no voltage logs 0 V there, a moving one about its last voltage).

    Parameters
    ----------
    log : ArmLog
        The log.
    delay : int
        The loop delay [ticks], >= 0.

    Returns
    -------
    ndarray
        The voltages [V], (N-1, 2).
    """
    if delay == 0:
        return np.ascontiguousarray(log.v[:-1])
    period = log.period
    src = np.searchsorted(log.t, log.t[:-1] - delay * period + 1e-6 * period, side="right") - 1
    return np.ascontiguousarray(log.v[np.maximum(src, 0)])


def held_dropped(log: ArmLog) -> np.ndarray:
    """The voltages of a log's dropped rows held from the row before each (the fit's start).

    Parameters
    ----------
    log : ArmLog
        The log.

    Returns
    -------
    ndarray
        The voltages [V], (n_dropped, 2).
    """
    ticks = log.ticks
    if ticks is None or not len(log.dropped):
        return np.zeros((0, 2))
    return log.v[np.searchsorted(ticks, log.dropped) - 1]


def _grid_inputs(
    log: ArmLog, delay: int, dropped_v: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(applied voltages (M-1, 2) [V], steps (M-1,) [s], the rows' indices among the M simulated instants).

    A log on a grid is simulated on the whole grid, its dropped rows' voltages ``dropped_v`` (default held from
    the row before), the voltage of tick k reaching the arm at tick k + delay; a jittered log on its own time
    stamps (:func:`applied_voltages`)."""
    ticks = log.ticks
    if ticks is None:
        return applied_voltages(log, delay), np.diff(log.t), np.arange(len(log.t))
    m = int(ticks[-1]) + 1
    v = np.empty((m, 2))
    v[ticks] = log.v
    if m > len(ticks):
        v[log.dropped] = held_dropped(log) if dropped_v is None else np.asarray(dropped_v, float).reshape(-1, 2)
    src = np.maximum(np.arange(m - 1) - delay, 0)
    return np.ascontiguousarray(v[src]), np.full(m - 1, log.period), ticks


def replay(
    log: ArmLog,
    packed: np.ndarray,
    q0_deg: Sequence[float] | None = None,
    substeps: int = 1,
    *,
    w0_deg: Sequence[float] | None = None,
    delay: int = 0,
    offset_deg: Sequence[float] | None = None,
    dropped_v: np.ndarray | None = None,
) -> np.ndarray:
    """The angles the log would show [deg] (N, 2) for the model: the arm ``packed`` driven by the log's voltages.

    Parameters
    ----------
    log : ArmLog
        The log (its voltages and time stamps).
    packed : array (N_PACKED,)
        :meth:`ArmParams.packed`.
    q0_deg, w0_deg : pairs, optional
        The logged angles [deg] and the speeds [deg/s] at the first row (default the log's first angles, at rest).
    substeps : int
        RK4 steps per log step.
    delay : int
        Loop delay [ticks] (:func:`applied_voltages`).
    offset_deg : pair, optional
        Encoder zero offsets [deg]: logged = true + offset (default none).
    dropped_v : array (n_dropped, 2), optional
        The voltages of the log's dropped rows [V] (:attr:`ArmLog.dropped`; default held from the row before).

    Returns
    -------
    array (N, 2)
        The logged angles of the model [deg].
    """
    off = np.zeros(2) if offset_deg is None else np.asarray(offset_deg, float)
    q0 = log.q[0] if q0_deg is None else np.asarray(q0_deg, float)
    w0 = np.zeros(2) if w0_deg is None else np.asarray(w0_deg, float)
    x0 = np.concatenate([(q0 - off) * DEG, w0 * DEG])
    volts, steps, rows = _grid_inputs(log, delay, dropped_v)
    return _replay_steps(x0, volts, steps, substeps, packed)[rows] / DEG + off


# --- the first stage: linear least squares on filtered derivatives ------------------------------------------
@dataclass(frozen=True)
class _LinearStage:
    theta: np.ndarray
    rss: float
    w0_deg: tuple[np.ndarray, ...]


def _filtered(log: ArmLog, delay: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Savitzky-Golay q, q', q'' [rad, rad/s, rad/s^2] and the applied voltage [V] on a uniform grid (a log with
    dropped rows interpolated onto it), smoothed alike, and the filter's window [samples]."""
    from scipy.signal import savgol_filter

    period = log.period
    volts = applied_voltages(log, delay)
    if log.uniform:
        q = log.q * DEG
        idx = np.arange(len(log.t))
    else:
        grid = np.arange(log.t[0], log.t[-1], period)
        q = np.column_stack([np.interp(grid, log.t, log.q[:, j]) for j in range(2)]) * DEG
        idx = np.searchsorted(log.t, grid, side="right") - 1
    step = np.minimum(idx, len(volts) - 1)
    u = 0.5 * (volts[step] + volts[np.maximum(step - 1, 0)])  # the hold before and after each sample
    n = len(q)
    window = min(2 * round(FILTER_WINDOW_S / period / 2) + 1, n - (1 - n % 2))
    window = max(window, 5)
    args = {"window_length": window, "polyorder": 3, "axis": 0, "delta": period}
    out = [savgol_filter(q, deriv=d, **args) for d in range(3)]
    return out[0], out[1], out[2], savgol_filter(u, deriv=0, **args), window


def _linear_stage(logs: Sequence[ArmLog], base0: ArmParams, delay: int, friction: bool = False) -> _LinearStage:
    """The quantities from (3.28) divided by each torque constant, linear in (I1/K1, r/K1, mL/K1, B1/K1) for joint 1
    and (I2/K2, r/K2, mL/K2, B2/K2) for joint 2 (J2 = (a2/l1) r + mL l2 (l2 - a2)), on filtered derivatives; with
    ``friction`` also in Fc1/K1 and Fc2/K2 (a column tanh(q' / v_s) beside the damping's q')."""
    l1, l2, a2 = base0.l1, base0.l2, base0.a2
    g = l2 * (l2 - a2)
    rows1, rows2, y1, y2, w0 = [], [], [], [], []
    for log in logs:
        q, qd, qdd, u, window = _filtered(log, delay)
        c, s = np.cos(q[:, 1]), np.sin(q[:, 1])
        a1_, a2_ = qdd[:, 0], qdd[:, 1]
        w1, w2 = qd[:, 0], qd[:, 1]
        cut = slice(window // 2, len(q) - window // 2)
        cols1 = [a1_, 2 * (c - 1) * a1_ + (a2 / l1 + c) * a2_ - s * (2 * w1 * w2 + w2**2), g * a2_, w1]
        cols2 = [a2_, (a2 / l1 + c) * a1_ + s * w1**2, g * a1_, w2]
        if friction:
            cols1.append(np.tanh(w1 / base0.fc_speed))
            cols2.append(np.tanh(w2 / base0.fc_speed))
        rows1.append(np.column_stack(cols1)[cut])
        rows2.append(np.column_stack(cols2)[cut])
        y1.append(u[cut, 0])
        y2.append(u[cut, 1])
        w0.append(qd[0] / DEG)
    rss = 0.0
    sol = []
    for rows, y in ((rows1, y1), (rows2, y2)):
        a, b = np.concatenate(rows), np.concatenate(y)
        scale = np.linalg.norm(a, axis=0)
        scale[scale == 0] = 1.0
        x = np.linalg.lstsq(a / scale, b, rcond=None)[0] / scale
        rss += float(np.sum((a @ x - b) ** 2) / max(np.sum(b**2), 1e-300))
        sol.append(x)
    (i1, rk1, psi, b1, *f1), (i2, rk2, _, b2, *f2) = sol
    theta = np.array([i1, i2, b1, b2, rk1, rk2, max(psi * base0.K_M1, 0.0), *(max(f, 0.0) for f in (*f1, *f2))])
    return _LinearStage(theta=theta, rss=rss, w0_deg=tuple(w0))


# --- the fit ------------------------------------------------------------------------------------------------
N_LOOP = 1
"""Loop parameters of the fit after :data:`PARAMETERS`: joint 2's encoder offset [deg]."""
N_STATE = 4
"""Per-log parameters of the fit: the logged angles [deg] and speeds [deg/s] at the first row."""


class _Problem:
    """The residuals of the logs for x = (PARAMETERS, q2 offset, per log: q1(0), q2(0), q1'(0), q2'(0), then per log
    the voltages of its dropped rows)."""

    def __init__(self, logs: tuple[ArmLog, ...], base0: ArmParams, substeps: int, friction: bool = False) -> None:
        self.logs, self.base0, self.substeps = logs, base0, substeps
        self.names = PARAMETERS + FRICTION_PARAMETERS if friction else PARAMETERS
        self.n_theta = len(self.names)
        self.weights = np.ones(2)
        n0 = self.n_theta + N_LOOP + N_STATE * len(logs)
        sizes = [2 * len(log.dropped) for log in logs]
        ends = n0 + np.cumsum(sizes)
        self.dropped_slices = [slice(int(e - k), int(e)) for e, k in zip(ends, sizes, strict=True)]
        self._inputs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def tail(self, w0: Sequence[np.ndarray]) -> np.ndarray:
        """The per-log part of a start: the logged first angles, the speeds ``w0`` and the held dropped voltages."""
        states = [np.concatenate([log.q[0], w]) for log, w in zip(self.logs, w0, strict=True)]
        return np.concatenate([*states, *(held_dropped(log).ravel() for log in self.logs)])

    def inputs(self, i: int, delay: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sl = self.dropped_slices[i]
        if sl.stop > sl.start:
            return _grid_inputs(self.logs[i], delay, x[sl])
        key = (i, delay)
        if key not in self._inputs:
            self._inputs[key] = _grid_inputs(self.logs[i], delay)
        return self._inputs[key]

    def angles(self, x: np.ndarray, delay: int) -> list[np.ndarray]:
        """Each log's model angles [deg]."""
        n0 = self.n_theta + N_LOOP
        p = _packed_of(x[: self.n_theta], self.base0)
        off = np.array([0.0, x[self.n_theta]])
        out = []
        for i in range(len(self.logs)):
            k = n0 + N_STATE * i
            x0 = np.concatenate([(x[k : k + 2] - off) * DEG, x[k + 2 : k + 4] * DEG])
            volts, steps, rows = self.inputs(i, delay, x)
            out.append(_replay_steps(x0, volts, steps, self.substeps, p)[rows] / DEG + off)
        return out

    def residuals(self, x: np.ndarray, delay: int) -> np.ndarray:
        res = np.concatenate(
            [((q - log.q) * self.weights).ravel() for q, log in zip(self.angles(x, delay), self.logs, strict=True)]
        )
        return np.where(np.isfinite(res), res, 1e6)

    def fit(self, x0: np.ndarray, delay: int) -> object:
        from scipy.optimize import least_squares

        return least_squares(
            self.residuals, x0, args=(delay,), x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12
        )

    def raw_rms(self, fit: object) -> np.ndarray:
        raw = fit.fun.reshape(-1, 2) / self.weights
        return np.sqrt(np.mean(raw**2, axis=0))


@dataclass(frozen=True)
class StartOutcome:
    """One start of the fit.

    Attributes
    ----------
    name : str
        The start's name.
    cost : float
        The cost it reached (least squares: half the sum of squared residuals, each joint weighted by its scatter).
    error : str or None
        Why its answer is not physical (None: it is).
    """

    name: str
    cost: float
    error: str | None


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`: the arm's identified quantities and the loop.

    Attributes
    ----------
    values, stderr, low, high : ndarray
        Values, standard errors and 95 % intervals of the quantities ``names`` (units :data:`UNITS`).
    arm : ArmParams
        The identified arm.
    rms_deg : (float, float)
        Root-mean-square residual per joint [deg].
    n_samples : int
        Samples fitted, over all logs.
    cost : float
        The final cost (least squares: half the sum of squared residuals, each joint weighted by its scatter).
    q0_deg : ndarray
        Each log's first-row angles [deg], (n_logs, 2).
    logs : tuple of ArmLog
        The logs fitted.
    substeps : int
        RK4 steps per sample.
    delay : int
        The loop delay [ticks].
    delay_low, delay_high : int
        Its 95 % set [ticks].
    delay_given : bool
        The delay was given, not fitted.
    delays_fitted : tuple of int
        The delays the likelihood ratio compared [ticks].
    offset_deg, offset_stderr : float
        Joint 2's encoder offset and its standard error [deg].
    offset_low, offset_high : float
        Its 95 % interval [deg].
    w0_deg, w0_stderr : ndarray
        Each log's initial speeds and their standard errors [deg/s], (n_logs, 2).
    starts : tuple of StartOutcome
        The starts of the fit.
    dropped_v : tuple of ndarray
        The fitted voltages of each log's dropped rows [V].
    names : tuple of str
        The quantities fitted: :data:`PARAMETERS`, then :data:`FRICTION_PARAMETERS` when friction was fitted.
    """

    values: np.ndarray
    stderr: np.ndarray
    low: np.ndarray
    high: np.ndarray
    arm: ArmParams
    rms_deg: tuple[float, float]
    n_samples: int
    cost: float
    q0_deg: np.ndarray
    logs: tuple[ArmLog, ...]
    substeps: int
    delay: int = 0
    delay_low: int = 0
    delay_high: int = 0
    delay_given: bool = False
    delays_fitted: tuple[int, ...] = (0,)
    offset_deg: float = 0.0
    offset_stderr: float = 0.0
    offset_low: float = 0.0
    offset_high: float = 0.0
    w0_deg: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    w0_stderr: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    starts: tuple[StartOutcome, ...] = ()
    dropped_v: tuple[np.ndarray, ...] = ()
    names: tuple[str, ...] = PARAMETERS

    @property
    def loop(self) -> LoopParams:
        """The identified measurement chain (the arm file's ``loop``)."""
        return LoopParams(delay_ticks=self.delay, q1_offset_deg=0.0, q2_offset_deg=self.offset_deg)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (the ``meta`` an arm file records; ``friction`` only when it was fitted).

        Returns
        -------
        dict
            The method, the parameters with their intervals and units, the loop, the starts and the residual.
        """
        out: dict[str, object] = {
            "method": "linear least squares on filtered derivatives, then nonlinear least squares on (3.28) from "
            "each start (scipy.optimize.least_squares); delay by likelihood ratio",
            "parameters": {
                name: {"value": float(v), "ci95": [float(lo), float(hi)], "unit": UNITS[name]}
                for name, v, lo, hi in zip(self.names, self.values, self.low, self.high, strict=True)
            },
            "delay_ticks": {
                "value": self.delay,
                "ci95": [self.delay_low, self.delay_high],
                "given": self.delay_given,
                "fitted": list(self.delays_fitted),
            },
            "q2_offset_deg": {"value": self.offset_deg, "ci95": [self.offset_low, self.offset_high]},
            "q1_offset_deg": "not identifiable (the dynamics do not depend on q1): 0",
            "initial_speed_deg_s": {
                log.name: [float(w) for w in w0] for log, w0 in zip(self.logs, self.w0_deg, strict=True)
            },
            "starts": [{"name": s.name, "cost": s.cost, "not_physical": s.error} for s in self.starts],
            "rms_residual_deg": list(self.rms_deg),
            "samples": self.n_samples,
            "logs": [log.name for log in self.logs],
        }
        if self.names != PARAMETERS:
            out["friction"] = {
                "model": "coulomb: -fc tanh(dq / fc_speed), fc_speed fixed at the base arm's",
                "fc_speed_rad_s": self.arm.fc_speed,
                "fc_N_m": [self.arm.fc1, self.arm.fc2],
            }
        return out

    def table(self) -> str:
        """The values with their intervals, the loop terms and the residual, one line each.

        Returns
        -------
        str
            The lines.
        """
        lines = [
            f"{name:8s} = {v:.6g} {UNITS[name]}   95% [{lo:.6g}, {hi:.6g}]"
            for name, v, lo, hi in zip(self.names, self.values, self.low, self.high, strict=True)
        ]
        if self.names != PARAMETERS:
            lines.append(
                f"friction = {self.arm.fc1:.4g}, {self.arm.fc2:.4g} N m (joints 1, 2: Fc/K times the torque "
                f"constant; smooth sign tanh(dq / {self.arm.fc_speed:g} rad/s))"
            )
        how = "given" if self.delay_given else f"likelihood ratio over delays {', '.join(map(str, self.delays_fitted))}"
        lines.append(f"delay    = {self.delay} ticks   95% [{self.delay_low}, {self.delay_high}]   ({how})")
        lines.append(
            f"q2 offset = {self.offset_deg:.4g} deg   95% [{self.offset_low:.4g}, {self.offset_high:.4g}]   "
            f"(logged - true angle; joint 1's zero is not identifiable: nothing depends on q1)"
        )
        for log, w0 in zip(self.logs, self.w0_deg, strict=True):
            lines.append(f"initial speed of {Path(log.name).name or 'log'}: {w0[0]:.3g}, {w0[1]:.3g} deg/s")
        lines.append(
            "starts: "
            + "; ".join(f"{s.name}: cost {s.cost:.4g}" + (" (not physical)" if s.error else "") for s in self.starts)
        )
        lines.append(
            f"residual: rms {self.rms_deg[0]:.3g} deg (joint 1), {self.rms_deg[1]:.3g} deg (joint 2) "
            f"over {self.n_samples} samples"
        )
        return "\n".join(lines)

    def model_angles(
        self, log: ArmLog, q0_deg: Sequence[float], w0_deg: Sequence[float], dropped_v: np.ndarray | None = None
    ) -> np.ndarray:
        """The fitted model's logged angles for a log.

        Parameters
        ----------
        log : ArmLog
            The log.
        q0_deg : sequence of float
            First-row angles [deg].
        w0_deg : sequence of float
            First-row speeds [deg/s].
        dropped_v : ndarray or None
            Voltages of its dropped rows [V] (None: held from the row before).

        Returns
        -------
        ndarray
            The angles [deg], (N, 2).
        """
        return replay(
            log,
            self.arm.packed(),
            q0_deg,
            self.substeps,
            w0_deg=w0_deg,
            delay=self.delay,
            offset_deg=self.loop.offsets_deg,
            dropped_v=dropped_v,
        )

    def fitted(self) -> list[np.ndarray]:
        """The fitted model's angles for each log.

        Returns
        -------
        list of ndarray
            The angles [deg], (N, 2) each.
        """
        dropped = self.dropped_v or (None,) * len(self.logs)
        return [
            self.model_angles(log, q0, w0, d)
            for log, q0, w0, d in zip(self.logs, self.q0_deg, self.w0_deg, dropped, strict=True)
        ]


def _check_excitation(logs: Sequence[ArmLog]) -> None:
    for j in (1, 2):
        if all(np.abs(log.v[:, j - 1]).max() <= MIN_EXCITATION_V for log in logs):
            names = ", ".join(JOINT_PARAMETERS[j])
            where = "the log" if len(logs) == 1 else "every log"
            raise ParameterError(
                f"joint {j} is not excited: v{j} is zero throughout {where} "
                f"({', '.join(lg.name for lg in logs)}), so {names} cannot be identified; give a "
                f"log in which joint {j} is driven"
            )


def _same_data(a: ArmLog, b: ArmLog) -> bool:
    return a.t.shape == b.t.shape and all(np.array_equal(x, y) for x, y in ((a.t, b.t), (a.v, b.v), (a.q, b.q)))


def _check_distinct(logs: Sequence[ArmLog], what: str = "logs") -> None:
    for i, a in enumerate(logs):
        for b in logs[:i]:
            if _same_data(a, b):
                raise ParameterError(
                    f"{what} {b.name} and {a.name} hold the same data: give each experiment once (a log given "
                    f"twice counts its samples twice and narrows the intervals)"
                )


def _check_delay(delay: int | None) -> None:
    if delay is not None and (isinstance(delay, bool) or not isinstance(delay, int | np.integer)):
        raise ParameterError(f"delay must be an integer in [0, {MAX_DELAY_TICKS}] [ticks] or None; got {delay!r}")
    if delay is not None and not 0 <= delay <= MAX_DELAY_TICKS:
        raise ParameterError(f"delay must be an integer in [0, {MAX_DELAY_TICKS}] [ticks] or None; got {delay!r}")


def _name_of(k: int, logs: Sequence[ArmLog], names: tuple[str, ...] = PARAMETERS) -> str:
    n_theta = len(names)
    if k < n_theta:
        return names[k]
    if k == n_theta:
        return "joint 2's encoder offset"
    i, j = divmod(k - n_theta - N_LOOP, N_STATE)
    if i < len(logs):
        what = "initial angle" if j < 2 else "initial speed"
        return f"the {what} of joint {j % 2 + 1} in {logs[i].name}"
    return "the voltage of a dropped row"


def _intervals(prob: _Problem, fit: object) -> tuple[np.ndarray, float]:
    """Standard errors of every fitted number and the Student-t factor of :data:`CONFIDENCE`; ParameterError naming
    a quantity the logs cannot determine (a rank-deficient Jacobian, or an interval wider than the value).

    A dropped row's voltage the logs cannot determine (one near the end, that reaches the arm too late to show) is
    a nuisance: it leaves the covariance (its standard error inf), it is not refused."""
    from scipy.stats import t as student_t

    n_theta, names = prob.n_theta, prob.names
    first_dropped = n_theta + N_LOOP + N_STATE * len(prob.logs)
    keep = np.arange(fit.x.size)
    while True:
        jac = fit.jac[:, keep]
        scale = np.linalg.norm(jac, axis=0)
        scale[scale == 0] = 1.0
        _, sv, vt = np.linalg.svd(jac / scale, full_matrices=False)
        if sv[-1] > CONDITION_LIMIT * sv[0]:
            break
        k = int(keep[np.argmax(np.abs(vt[-1]))])
        if k < first_dropped:
            raise ParameterError(
                f"the logs cannot identify {_name_of(k, prob.logs, names)}: the fit is insensitive to it (condition "
                f"{sv[-1] / sv[0]:.2g}); give a log with more motion of both joints (q2 sweeping "
                f"an angle, both joints driven)"
            )
        keep = keep[keep != k]
    n, m = fit.fun.size, fit.x.size
    s2 = float(fit.fun @ fit.fun) / max(n - m, 1)
    inv = (vt.T / sv**2) @ vt
    stderr = np.full(m, np.inf)
    stderr[keep] = np.sqrt(np.diag(inv / np.outer(scale, scale) * s2))
    tq = float(student_t.ppf(0.5 + CONFIDENCE / 2.0, max(n - m, 1)))
    values = fit.x[:n_theta]
    scale_of = np.append(np.abs(values[: len(PARAMETERS) - 1]), PAYLOAD_SCALE_KG)  # half-width beyond: not identified
    scale_of = np.append(scale_of, [FRICTION_SCALE_V] * (n_theta - len(PARAMETERS)))
    for k in np.flatnonzero(tq * stderr[:n_theta] > scale_of):
        raise ParameterError(
            f"the logs cannot identify {names[k]}: its 95 % interval would be "
            f"{values[k]:.3g} +- {tq * stderr[k]:.3g} {UNITS[names[k]]}; give a log with more "
            f"motion of both joints (q2 sweeping an angle, both joints driven)"
        )
    return stderr, tq


def _best_start(
    prob: _Problem, base: ArmParams, lin: _LinearStage, start: Sequence[float] | None, delay: int
) -> tuple[object, tuple[StartOutcome, ...]]:
    """The fit from each start (the caller's, the first stage's, the thesis'): the lowest-cost physical one and the
    outcome of every start; ParameterError naming the quantity when none is physical."""
    n_theta = len(PARAMETERS)
    starts = [] if start is None else [("your start", np.asarray(start, float))]
    starts += [("first stage (linear least squares)", lin.theta[:n_theta]), ("thesis identification", thesis_start())]
    tail = prob.tail(lin.w0_deg)
    outcomes, fits = [], []
    for name, theta0 in starts:
        if theta0.shape != (n_theta,) or not np.isfinite(theta0).all():
            raise ParameterError(f"start must be {n_theta} finite numbers ({', '.join(PARAMETERS)}); got {theta0!r}")
        friction0 = lin.theta[n_theta:]  # every start takes the first stage's friction (none when not fitted)
        fit = prob.fit(np.concatenate([theta0, friction0, [0.0], tail]), delay)
        try:
            arm_of(fit.x[: prob.n_theta], base)
            error = None
        except ParameterError as exc:
            error = str(exc)
        outcomes.append(StartOutcome(name=name, cost=float(fit.cost), error=error))
        fits.append(fit)
    good = [k for k, o in enumerate(outcomes) if o.error is None]
    if not good:
        k = int(np.argmin([o.cost for o in outcomes]))
        _intervals(prob, fits[k])  # an undetermined quantity is the cause to name, if there is one
        raise ParameterError(
            f"from every start ({', '.join(o.name for o in outcomes)}) {outcomes[k].error}; the lowest cost, "
            f"{outcomes[k].cost:.4g}, is the {outcomes[k].name}'s"
        )
    return fits[min(good, key=lambda k: outcomes[k].cost)], tuple(outcomes)


def _lr(fitted: dict[int, object], d: int) -> float:
    """The likelihood-ratio statistic of delay ``d`` against the best fitted delay: n log(RSS_d / RSS_min)."""
    rss = {e: float(f.fun @ f.fun) for e, f in fitted.items()}
    return fitted[d].fun.size * math.log(rss[d] / min(rss.values()))


def _scan_delay(prob: _Problem, x: np.ndarray, d0: int, scan: bool) -> dict[int, object]:
    """The fits at ``d0`` and (``scan``) at the delays around it: down the cost from d0, then on each side of the
    best until the likelihood-ratio test rejects (each fit warm-started from its neighbour's)."""
    from scipy.stats import chi2

    limit = float(chi2.ppf(CONFIDENCE, 1))
    fitted = {d0: prob.fit(x, d0)}
    if not scan:
        return fitted
    for _ in range(MAX_DELAY_TICKS + 1):  # walk to the best, then one rejected delay beyond it on each side
        d_best = min(fitted, key=lambda d: float(fitted[d].fun @ fitted[d].fun))
        grown = False
        for direction in (-1, 1):
            d = d_best
            while 0 <= d + direction <= MAX_DELAY_TICKS:
                d += direction
                if d not in fitted:
                    fitted[d] = prob.fit(fitted[d - direction].x, d)
                    grown = True
                if _lr(fitted, d) > limit:
                    break
        if not grown:
            break
    return fitted


def identify(
    logs: Sequence[ArmLog],
    base: ArmParams = THESIS_ARM,
    start: Sequence[float] | None = None,
    substeps: int = 1,
    delay: int | None = None,
    friction: str = "none",
) -> Identification:
    """Fit :data:`PARAMETERS` and the loop to the logs (see the module docstring).

    Parameters
    ----------
    logs : sequence of ArmLog
        One or more experiments (distinct), fitted together; each has its own initial angles and speeds.
    base : ArmParams
        The geometry (l1, l2, a1, a2), m1 and K_M1 the fit keeps.
    start : sequence of 7 floats, optional
        A start of your own (:data:`PARAMETERS`, e.g. ``theta_of(arm)``), tried with the first stage's and the
        thesis'.
    substeps : int
        RK4 steps per log step.
    delay : int, optional
        The loop delay [ticks] (0 to :data:`~scara_gym.params.MAX_DELAY_TICKS`); None scans it.
    friction : {"none", "coulomb"}
        "coulomb" fits each joint's Coulomb friction too (:data:`FRICTION_PARAMETERS`, at the base arm's
        ``fc_speed``); "none" (the default) fits the model with viscous damping only, as before the term existed.

    Returns
    -------
    Identification
        The lowest-cost physical answer over the starts, with its intervals.

    Raises
    ------
    ParameterError
        No log, a log given twice, a joint never driven, a quantity the logs cannot determine, or an answer
        that is not physical from every start (naming the quantity).
    """
    from scipy.stats import chi2

    logs = tuple(logs)
    if not logs:
        raise ParameterError("identify needs at least one log")
    _check_excitation(logs)
    _check_distinct(logs)
    _check_delay(delay)
    coulomb = check_choice("friction", friction, FRICTION_MODELS) == "coulomb"
    base0 = dataclasses.replace(base, payload=0.0, damping_scale=1.0, torque_scale=1.0)
    prob = _Problem(logs, base0, substeps, coulomb)
    n_theta = prob.n_theta

    # 1. the first stage at every delay: a start that needs none, and the delay to begin the scan with
    delays = list(range(MAX_DELAY_TICKS + 1)) if delay is None else [int(delay)]
    linear = {d: _linear_stage(logs, base0, d, coulomb) for d in delays}
    d0 = min(linear, key=lambda d: linear[d].rss)
    # 2. nonlinear least squares from each start at that delay; the lowest-cost physical answer wins
    best, outcomes = _best_start(prob, base, linear[d0], start, d0)
    prob.weights = 1.0 / np.maximum(prob.raw_rms(best), 1e-12)
    # 3. the delay: the fit at neighbouring delays (warm-started), the likelihood-ratio set of the best
    fitted = _scan_delay(prob, best.x, d0, scan=delay is None)
    d_hat = min(fitted, key=lambda d: float(fitted[d].fun @ fitted[d].fun))
    inside = [d for d in fitted if _lr(fitted, d) <= chi2.ppf(CONFIDENCE, 1)]

    # 4. the final fit at that delay, each joint weighted by its own scatter, and the intervals
    fit = fitted[d_hat]
    prob.weights = 1.0 / np.maximum(prob.raw_rms(fit), 1e-12)
    fit = prob.fit(fit.x, d_hat)
    stderr_all, tq = _intervals(prob, fit)
    stderr = stderr_all[:n_theta]
    values = fit.x[:n_theta]
    n = fit.fun.size
    arm = arm_of(values, base)
    offset, offset_se = float(fit.x[n_theta]), float(stderr_all[n_theta])
    try:
        LoopParams(delay_ticks=d_hat, q2_offset_deg=offset)
    except ParameterError:
        raise ParameterError(
            f"the fit puts joint 2's encoder offset at {offset:.4g} deg (logged - true), beyond the "
            f"accepted range: check that q2 = 0 is the straight arm in the logs (degrees)"
        ) from None
    n_states = n_theta + N_LOOP + N_STATE * len(logs)
    states = fit.x[n_theta + N_LOOP : n_states].reshape(-1, N_STATE)
    states_se = stderr_all[n_theta + N_LOOP : n_states].reshape(-1, N_STATE)
    dropped_v = tuple(fit.x[sl].reshape(-1, 2).copy() for sl in prob.dropped_slices)
    rms = tuple(float(v) for v in prob.raw_rms(fit))
    return Identification(
        values=values,
        stderr=stderr,
        low=values - tq * stderr,
        high=values + tq * stderr,
        arm=arm,
        rms_deg=rms,
        n_samples=n // 2,
        cost=float(fit.cost),
        q0_deg=states[:, :2].copy(),
        logs=logs,
        substeps=substeps,
        delay=int(d_hat),
        delay_low=int(min(inside)),
        delay_high=int(max(inside)),
        delay_given=delay is not None,
        delays_fitted=tuple(sorted(fitted)),
        offset_deg=offset,
        offset_stderr=offset_se,
        offset_low=offset - tq * offset_se,
        offset_high=offset + tq * offset_se,
        w0_deg=states[:, 2:].copy(),
        w0_stderr=states_se[:, 2:].copy(),
        starts=tuple(outcomes),
        dropped_v=dropped_v,
        names=prob.names,
    )


# --- validation on logs the fit did not see -----------------------------------------------------------------
@dataclass(frozen=True)
class Prediction:
    """The identified model's prediction of a log the fit did not see.

    Attributes
    ----------
    log : ArmLog
        The log.
    predicted : ndarray
        The predicted angles [deg], (N, 2).
    q0_deg : ndarray
        The fitted first-row angles [deg].
    w0_deg : ndarray
        The fitted first-row speeds [deg/s].
    """

    log: ArmLog
    predicted: np.ndarray
    q0_deg: np.ndarray
    w0_deg: np.ndarray

    @property
    def error(self) -> np.ndarray:
        """Logged minus predicted angles [deg] (N, 2)."""
        return self.log.q - self.predicted

    @property
    def rms_deg(self) -> tuple[float, float]:
        """Root-mean-square prediction error per joint [deg]."""
        return tuple(float(v) for v in np.sqrt(np.mean(self.error**2, axis=0)))

    @property
    def max_deg(self) -> tuple[float, float]:
        """Largest absolute prediction error per joint [deg]."""
        return tuple(float(v) for v in np.abs(self.error).max(axis=0))

    def line(self) -> str:
        """One line: the log and its errors.

        Returns
        -------
        str
            The log's name, rms and largest error per joint [deg] and its number of samples.
        """
        r, mx = self.rms_deg, self.max_deg
        return (
            f"validation {self.log.name}: prediction error rms {r[0]:.3g} deg (joint 1), {r[1]:.3g} deg (joint 2); "
            f"max {mx[0]:.3g}, {mx[1]:.3g} deg over {len(self.log.t)} samples"
        )


def predict(result: Identification, log: ArmLog) -> Prediction:
    """The identified arm and loop driven by a log's voltages: its angles, the model fixed.

    Only the log's initial state (angles and speeds at the first row, four numbers) and the voltages of its
    dropped rows are fitted; the arm, the delay and the offset are the identification's.

    Parameters
    ----------
    result : Identification
        The fit.
    log : ArmLog
        A log the fit did not see.

    Returns
    -------
    Prediction

    Raises
    ------
    ParameterError
        If the log is one of the fitted ones.
    """
    from scipy.optimize import least_squares

    for seen in result.logs:
        if _same_data(seen, log):
            raise ParameterError(
                f"validation log {log.name} holds the same data as the fitted log {seen.name}: validate on data "
                f"the fit did not see"
            )
    weights = 1.0 / np.maximum(np.asarray(result.rms_deg), 1e-12)

    def angles(x: np.ndarray) -> np.ndarray:
        return result.model_angles(log, x[:2], x[2:4], x[4:] if x.size > 4 else None)

    def residuals(x: np.ndarray) -> np.ndarray:
        res = ((angles(x) - log.q) * weights).ravel()
        return np.where(np.isfinite(res), res, 1e6)

    x0 = np.concatenate([log.q[0], np.zeros(2), held_dropped(log).ravel()])
    x = least_squares(residuals, x0, x_scale="jac", method="lm").x
    return Prediction(log=log, predicted=angles(x), q0_deg=x[:2], w0_deg=x[2:4])


def _response_rows(fig: Figure, rows: Sequence[tuple[ArmLog, np.ndarray, str, str]]) -> None:
    """Measured vs model angles and their difference per log and joint, with one legend below the panels (a
    legend inside a panel would sit on its trace)."""
    axes = fig.subplots(2 * len(rows), 2, squeeze=False)
    for i, (log, q_model, label, what) in enumerate(rows):
        for j in range(2):
            ax = axes[2 * i, j]
            ax.plot(log.t, log.q[:, j], color="#7f7f7f", lw=2.2, label="measured")
            ax.plot(log.t, q_model[:, j], color="#d62728", lw=1.0, ls="--", label=label)
            ax.set_ylabel(f"q{j + 1} [deg]")
            ax.set_xlabel("t [s]")
            ax.set_title(f"{Path(log.name).name or 'log'} ({what}): joint {j + 1}", fontsize=9)
            ax.grid(alpha=0.3)
            ex = axes[2 * i + 1, j]
            ex.plot(log.t, log.q[:, j] - q_model[:, j], color="#1f77b4", lw=0.8, label=f"measured - {label}")
            ex.set_ylabel("error [deg]")
            ex.set_xlabel("t [s]")
            ex.grid(alpha=0.3)
    handles = [*axes[0, 0].get_legend_handles_labels()[0], *axes[1, 0].get_legend_handles_labels()[0]]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)


def plot_fit(result: Identification, title: str = "") -> Figure:
    """Measured vs fitted angles of every log (one row per log, one column per joint) and the residuals, with one
    legend below the panels (a legend inside a panel would sit on its trace).

    Parameters
    ----------
    result : Identification
        The fit.
    title : str
        The figure's title (empty: the residual).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    logs = result.logs
    fig = Figure(figsize=(10, 2.6 * 2 * len(logs) + 0.6), layout="constrained")
    _response_rows(fig, [(log, q, "fitted model", "fitted") for log, q in zip(logs, result.fitted(), strict=True)])
    fig.suptitle(
        title
        or f"identified arm: measured and fitted responses (rms {result.rms_deg[0]:.2g}, {result.rms_deg[1]:.2g} deg)"
    )
    return fig


def plot_validation(predictions: Sequence[Prediction], title: str = "") -> Figure:
    """Measured vs predicted angles of every validation log and the prediction errors [deg].

    Parameters
    ----------
    predictions : sequence of Prediction
        The predictions, at least one.
    title : str
        The figure's title (empty: the largest rms error).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 2.6 * 2 * len(predictions) + 0.6), layout="constrained")
    _response_rows(fig, [(p.log, p.predicted, "predicted", "not fitted") for p in predictions])
    worst = max(max(p.rms_deg) for p in predictions)
    fig.suptitle(title or f"identified arm on logs the fit did not see: prediction error rms up to {worst:.2g} deg")
    return fig


def quantise(q_deg: np.ndarray, step_deg: float) -> np.ndarray:
    """Angles rounded to an encoder step (a synthetic log's quantisation).

    Parameters
    ----------
    q_deg : ndarray
        Angles [deg].
    step_deg : float
        The encoder step [deg], > 0.

    Returns
    -------
    ndarray
        The rounded angles [deg].

    Raises
    ------
    ParameterError
        If ``step_deg`` is not finite and > 0.
    """
    if not step_deg > 0 or not math.isfinite(step_deg):
        raise ParameterError(f"step_deg must be > 0, got {step_deg!r}")
    return np.round(np.asarray(q_deg) / step_deg) * step_deg


__all__ = [
    "CONDITION_LIMIT",
    "CONFIDENCE",
    "FILTER_WINDOW_S",
    "FRICTION_MODELS",
    "FRICTION_PARAMETERS",
    "FRICTION_SCALE_V",
    "GRID_TOLERANCE",
    "JOINT_PARAMETERS",
    "KNOWN_EXTRA_COLUMNS",
    "LOG_COLUMNS",
    "MAX_DROPPED_ROWS",
    "MAX_GAP_PERIODS",
    "MAX_LOG_BYTES",
    "MAX_PERIOD_S",
    "MIN_EXCITATION_V",
    "N_LOOP",
    "N_STATE",
    "PARAMETERS",
    "PAYLOAD_SCALE_KG",
    "RADIAN_SPAN_DEG",
    "UNITS",
    "V_SAT_TOLERANCE",
    "ArmLog",
    "Identification",
    "Prediction",
    "StartOutcome",
    "applied_voltages",
    "arm_of",
    "check_file",
    "check_units",
    "friction_of",
    "held_dropped",
    "identify",
    "make_log",
    "parse_log",
    "plot_fit",
    "plot_validation",
    "predict",
    "quantise",
    "read_log",
    "replay",
    "thesis_start",
    "theta_of",
]
