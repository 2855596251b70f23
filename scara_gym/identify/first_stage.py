"""The fit's first stage: linear least squares of the model's regressor form on filtered derivatives.

The equations (3.28) divided by each torque constant are linear in the identified quantities (and mL/K), so
Savitzky-Golay derivatives of the logged angles give a start that needs none, at every delay.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scara_gym.identify.logs import ArmLog
from scara_gym.identify.model import applied_voltages
from scara_gym.params import DEG, ArmParams

FILTER_WINDOW_S = 0.05
"""Window of the Savitzky-Golay derivatives of the first stage [s] (cubic; a third of the faster time constant)."""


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


__all__ = ["FILTER_WINDOW_S"]
