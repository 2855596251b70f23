"""Identify an arm from voltage-to-angle logs: nonlinear least squares on the full model (3.28).

A voltage-to-angle experiment determines each joint's equation of motion only up to that joint's torque
constant, so the fitted quantities are the combinations it can determine (SI units, angles in rad):

* ``I1/K1`` = (J_M1 + J1 + J2 + 2 r) / K_M1, the joint-1 inertia at q2 = 0 over its torque constant [V s^2/rad];
* ``I2/K2`` = (J_M2 + J2) / K_M2 [V s^2/rad];
* ``B1/K1``, ``B2/K2``: damping over torque constant [V s/rad];
* ``r/K1``, ``r/K2``: the coupling inertia over each torque constant [V s^2/rad];
* ``payload``: the end-effector mass [kg], which sets J2 apart from r.

The published K_M1 and the geometry (l1, l2, a1, a2, m1) of the base arm fix the scale; from the fit follow
K_M2, m2, J_M1, J_M2 and the time constants T1, T2, i.e. a full :class:`ArmParams`. The logged voltages are
replayed through the model (the kernel's RK4, input held over each period) from the logged initial angles
(the arm at rest; the initial angles are fitted too), and the angles compared with the logged ones by
:func:`scipy.optimize.least_squares`, starting from the thesis' identification (the first-order fits of its
figures 5.2-5.3: B/K = 1/slope, I/K = T/slope, no payload). Intervals are 95 % (Student t) from the
Jacobian at the solution and the residual variance, each joint's residuals weighted by its own scatter.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scara_gym.dynamics import PLANT_NONLINEAR, simulate_open_loop
from scara_gym.errors import ParameterError
from scara_gym.params import DEG, N_PACKED, P_B1, P_B2, P_J1, P_J2, P_JM1, P_JM2, P_K1, P_K2, P_R, THESIS_ARM, ArmParams

if TYPE_CHECKING:
    from matplotlib.figure import Figure

LOG_COLUMNS = ("t", "v1", "v2", "q1", "q2")
"""Columns a log must have (header names, any order; others are ignored): s, V, V, deg, deg."""

PARAMETERS = ("I1/K1", "I2/K2", "B1/K1", "B2/K2", "r/K1", "r/K2", "payload")
"""The identified quantities, in the order of :attr:`Identification.values`."""

UNITS = {
    "I1/K1": "V s^2/rad",
    "I2/K2": "V s^2/rad",
    "B1/K1": "V s/rad",
    "B2/K2": "V s/rad",
    "r/K1": "V s^2/rad",
    "r/K2": "V s^2/rad",
    "payload": "kg",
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


@dataclass(frozen=True)
class ArmLog:
    """One experiment: sample times ``t`` [s] (uniform), voltages ``v`` (N, 2) [V], angles ``q`` (N, 2) [deg]."""

    t: np.ndarray
    v: np.ndarray
    q: np.ndarray
    name: str = ""

    @property
    def period(self) -> float:
        """Sampling period [s]."""
        return float(self.t[1] - self.t[0])


def read_log(path: str | Path) -> ArmLog:
    """A log CSV with a header naming at least t, v1, v2, q1, q2 (s, V, V, deg, deg); ParameterError otherwise."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"log {path} is not UTF-8 text (byte {exc.start}); expected a CSV log") from None
    except OSError as exc:
        raise ParameterError(f"log {path} cannot be read: {exc.strerror or exc}") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise ParameterError(f"log {path} is empty; expected a CSV header with columns {', '.join(LOG_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in LOG_COLUMNS if c not in header]
    if missing:
        raise ParameterError(
            f"log {path} lacks column(s) {', '.join(missing)} (its header: {', '.join(header)}); "
            f"expected t, v1, v2, q1, q2 (s, V, V, deg, deg)"
        )
    idx = [header.index(c) for c in LOG_COLUMNS]
    data = np.empty((len(rows) - 1, len(LOG_COLUMNS)))
    for i, row in enumerate(rows[1:]):
        try:
            data[i] = [float(row[k]) for k in idx]
        except (ValueError, IndexError):
            raise ParameterError(
                f"log {path} line {i + 2}: expected numbers in columns {', '.join(LOG_COLUMNS)}; got {','.join(row)!r}"
            ) from None
    return make_log(data[:, 0], data[:, 1:3], data[:, 3:5], name=str(path))


def make_log(t: np.ndarray, v: np.ndarray, q: np.ndarray, name: str = "log") -> ArmLog:
    """A validated :class:`ArmLog` (uniform time steps, finite values, at least 10 samples)."""
    t, v, q = np.asarray(t, float), np.asarray(v, float), np.asarray(q, float)
    if len(t) < 10 or v.shape != (len(t), 2) or q.shape != (len(t), 2):
        raise ParameterError(f"{name}: need at least 10 samples of t, v1, v2, q1, q2; got {len(t)}")
    if not (np.isfinite(t).all() and np.isfinite(v).all() and np.isfinite(q).all()):
        raise ParameterError(f"{name}: t, v1, v2, q1, q2 must be finite numbers (the log holds NaN or inf)")
    dt = np.diff(t)
    if not (dt.min() > 0 and np.ptp(dt) <= 1e-6 * dt.mean()):
        raise ParameterError(
            f"{name}: t must be uniformly spaced and increasing (steps from {dt.min():g} to {dt.max():g} s)"
        )
    return ArmLog(t=t, v=v, q=q, name=name)


# --- the parameterisation -------------------------------------------------------------------------------
def theta_of(arm: ArmParams) -> np.ndarray:
    """The identified quantities (:data:`PARAMETERS`) of an arm."""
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


def _packed_of(theta: np.ndarray, base: ArmParams) -> np.ndarray:
    """The packed vector of (3.28) for ``theta`` on the base arm's geometry and K_M1 (no validation)."""
    i1, i2, b1, b2, rk1, rk2, m_l = theta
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
    return p


def arm_of(theta: Sequence[float], base: ArmParams = THESIS_ARM) -> ArmParams:
    """The :class:`ArmParams` whose identified quantities are ``theta`` (base geometry, m1 and K_M1).

    ParameterError if they imply a non-physical arm (negative link mass or rotor inertia)."""
    theta = np.asarray(theta, float)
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
    return dataclasses.replace(arm, T1=float(t1), T2=float(t2), payload=max(m_l, 0.0))


def thesis_start() -> np.ndarray:
    """The starting point: the thesis' own identification (first-order fits of figures 5.2-5.3, no payload)."""
    return theta_of(THESIS_ARM)


# --- the fit --------------------------------------------------------------------------------------------
def replay(log: ArmLog, packed: np.ndarray, q0_deg: Sequence[float] | None = None, substeps: int = 1) -> np.ndarray:
    """Angles [deg] (N, 2) of the model driven by the log's voltages, from rest at ``q0_deg`` (the log's first)."""
    q0 = log.q[0] if q0_deg is None else np.asarray(q0_deg, float)
    x0 = np.array([q0[0] * DEG, q0[1] * DEG, 0.0, 0.0])
    x = simulate_open_loop(x0, np.ascontiguousarray(log.v[:-1]), log.period, substeps, packed, PLANT_NONLINEAR)
    return x[:, :2] / DEG


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`: values, standard errors and 95 % intervals of :data:`PARAMETERS`."""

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

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (the ``meta`` an arm file records)."""
        return {
            "method": "nonlinear least squares on (3.28), scipy.optimize.least_squares",
            "parameters": {
                name: {"value": float(v), "ci95": [float(lo), float(hi)], "unit": UNITS[name]}
                for name, v, lo, hi in zip(PARAMETERS, self.values, self.low, self.high, strict=True)
            },
            "rms_residual_deg": list(self.rms_deg),
            "samples": self.n_samples,
            "logs": [log.name for log in self.logs],
        }

    def table(self) -> str:
        """The values with their intervals and the residual, one line each."""
        lines = [
            f"{name:8s} = {v:.6g} {UNITS[name]}   95% [{lo:.6g}, {hi:.6g}]"
            for name, v, lo, hi in zip(PARAMETERS, self.values, self.low, self.high, strict=True)
        ]
        lines.append(
            f"residual: rms {self.rms_deg[0]:.3g} deg (joint 1), {self.rms_deg[1]:.3g} deg (joint 2) "
            f"over {self.n_samples} samples"
        )
        return "\n".join(lines)

    def fitted(self) -> list[np.ndarray]:
        """The fitted model's angles [deg] for each log."""
        p = self.arm.packed()
        return [replay(log, p, q0, self.substeps) for log, q0 in zip(self.logs, self.q0_deg, strict=True)]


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


def identify(
    logs: Sequence[ArmLog], base: ArmParams = THESIS_ARM, start: Sequence[float] | None = None, substeps: int = 1
) -> Identification:
    """Fit :data:`PARAMETERS` to the logs (see the module docstring); ParameterError if one is not identifiable."""
    from scipy.optimize import least_squares
    from scipy.stats import t as student_t

    logs = tuple(logs)
    if not logs:
        raise ParameterError("identify needs at least one log")
    _check_excitation(logs)
    n_theta = len(PARAMETERS)
    x0 = np.concatenate(
        [thesis_start() if start is None else np.asarray(start, float), np.concatenate([log.q[0] for log in logs])]
    )
    base0 = dataclasses.replace(base, payload=0.0, damping_scale=1.0, torque_scale=1.0)
    weights = np.ones(2)

    def residuals(x: np.ndarray) -> np.ndarray:
        p = _packed_of(x[:n_theta], base0)
        out = []
        for i, log in enumerate(logs):
            q = replay(log, p, x[n_theta + 2 * i : n_theta + 2 * i + 2], substeps)
            r = (q - log.q) * weights
            out.append(r.ravel())
        res = np.concatenate(out)
        return np.where(np.isfinite(res), res, 1e6)

    fit = least_squares(residuals, x0, x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    raw = fit.fun.reshape(-1, 2) / weights
    weights = 1.0 / np.maximum(np.sqrt(np.mean(raw**2, axis=0)), 1e-12)
    fit = least_squares(residuals, fit.x, x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    jac = fit.jac
    scale = np.linalg.norm(jac, axis=0)
    scale[scale == 0] = 1.0
    _, sv, vt = np.linalg.svd(jac / scale, full_matrices=False)
    if sv[-1] <= CONDITION_LIMIT * sv[0]:
        k = int(np.argmax(np.abs(vt[-1])))
        name = PARAMETERS[k] if k < n_theta else f"the initial angle of joint {(k - n_theta) % 2 + 1}"
        raise ParameterError(
            f"the logs cannot identify {name}: the fit is insensitive to it (condition "
            f"{sv[-1] / sv[0]:.2g}); give a log with more motion of both joints (q2 sweeping "
            f"an angle, both joints driven)"
        )
    n, m = fit.fun.size, fit.x.size
    s2 = float(fit.fun @ fit.fun) / max(n - m, 1)
    inv = (vt.T / sv**2) @ vt
    cov = inv / np.outer(scale, scale) * s2
    stderr = np.sqrt(np.diag(cov))[:n_theta]
    tq = float(student_t.ppf(0.5 + CONFIDENCE / 2.0, max(n - m, 1)))
    values = fit.x[:n_theta]
    scale_of = np.append(np.abs(values[:-1]), PAYLOAD_SCALE_KG)  # half-width beyond this: not identified
    for k in np.flatnonzero(tq * stderr > scale_of):
        raise ParameterError(
            f"the logs cannot identify {PARAMETERS[k]}: its 95 % interval would be "
            f"{values[k]:.3g} +- {tq * stderr[k]:.3g} {UNITS[PARAMETERS[k]]}; give a log with more "
            f"motion of both joints (q2 sweeping an angle, both joints driven)"
        )
    raw = fit.fun.reshape(-1, 2) / weights
    rms = tuple(float(v) for v in np.sqrt(np.mean(raw**2, axis=0)))
    return Identification(
        values=values,
        stderr=stderr,
        low=values - tq * stderr,
        high=values + tq * stderr,
        arm=arm_of(values, base),
        rms_deg=rms,
        n_samples=n // 2,
        cost=float(fit.cost),
        q0_deg=fit.x[n_theta:].reshape(-1, 2),
        logs=logs,
        substeps=substeps,
    )


def plot_fit(result: Identification, title: str = "") -> Figure:
    """Measured vs fitted angles of every log (one row per log, one column per joint) and the residuals, with one
    legend below the panels (a legend inside a panel would sit on its trace)."""
    from matplotlib.figure import Figure

    logs = result.logs
    fig = Figure(figsize=(10, 2.6 * 2 * len(logs) + 0.6), layout="constrained")
    axes = fig.subplots(2 * len(logs), 2, squeeze=False)
    for i, (log, q_fit) in enumerate(zip(logs, result.fitted(), strict=True)):
        for j in range(2):
            ax = axes[2 * i, j]
            ax.plot(log.t, log.q[:, j], color="#7f7f7f", lw=2.2, label="measured")
            ax.plot(log.t, q_fit[:, j], color="#d62728", lw=1.0, ls="--", label="fitted model")
            ax.set_ylabel(f"q{j + 1} [deg]")
            ax.set_xlabel("t [s]")
            ax.set_title(f"{Path(log.name).name or 'log'}: joint {j + 1}", fontsize=9)
            ax.grid(alpha=0.3)
            ex = axes[2 * i + 1, j]
            ex.plot(log.t, log.q[:, j] - q_fit[:, j], color="#1f77b4", lw=0.8, label="measured - fitted")
            ex.set_ylabel("residual [deg]")
            ex.set_xlabel("t [s]")
            ex.grid(alpha=0.3)
    handles = [*axes[0, 0].get_legend_handles_labels()[0], *axes[1, 0].get_legend_handles_labels()[0]]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    fig.suptitle(
        title
        or f"identified arm: measured and fitted responses (rms {result.rms_deg[0]:.2g}, {result.rms_deg[1]:.2g} deg)"
    )
    return fig


def quantise(q_deg: np.ndarray, step_deg: float) -> np.ndarray:
    """Angles rounded to an encoder step [deg] (a synthetic log's quantisation)."""
    if not step_deg > 0 or not math.isfinite(step_deg):
        raise ParameterError(f"step_deg must be > 0, got {step_deg!r}")
    return np.round(np.asarray(q_deg) / step_deg) * step_deg


__all__ = [
    "CONDITION_LIMIT",
    "CONFIDENCE",
    "JOINT_PARAMETERS",
    "LOG_COLUMNS",
    "MIN_EXCITATION_V",
    "PARAMETERS",
    "PAYLOAD_SCALE_KG",
    "UNITS",
    "ArmLog",
    "Identification",
    "arm_of",
    "identify",
    "make_log",
    "plot_fit",
    "quantise",
    "read_log",
    "replay",
    "thesis_start",
    "theta_of",
]
