"""Tracking and control-effort metrics of one joint's response (SPEC section 4), with units in the names.

Over ticks n = 0..N-1 with period T and error e(n) = ref(n) - y(n) [deg], control v(n) [V]:

* ``iae_deg_s`` = sum |e| T;  ``ise_deg2_s`` = sum e^2 T;  ``itae_deg_s2`` = sum (nT) |e| T
* ``max_abs_e_deg`` = max |e|;  ``final_e_deg`` = e(N-1)
* ``max_abs_v`` = max |v| [V];  ``tv_v`` = sum |v(n) - v(n-1)| with v(-1) = 0 [V]
* ``overshoot_deg`` = max(0, max over n of sign(step)(y - goal)) for a move to ``goal``
* ``settling_time_s``: first time after which |y - goal| stays within 2 % of |step| (inf if never)
* ``steady_state_e_deg``: mean of e over the last ``tail`` seconds (default 0.1 s, at least one tick)

The kernel computes the first seven inside its loop (:data:`KERNEL_METRICS`, same definitions);
:func:`joint_metrics` is the array version used for the others and to cross-check the kernel.
"""

from __future__ import annotations

import numpy as np

KERNEL_METRICS = ("iae_deg_s", "ise_deg2_s", "itae_deg_s2", "max_abs_e_deg", "final_e_deg", "max_abs_v", "tv_v")
"""Metrics accumulated by the kernels, in the order of their metric arrays."""

CANONICAL_METRICS = ("max_abs_e_deg", "final_e_deg", "iae_deg_s", "max_abs_v", "tv_v")
"""The five metrics of the thesis scenarios (and of bench/reference.sh)."""


def joint_metrics(
    t: np.ndarray,
    ref: np.ndarray,
    y: np.ndarray,
    v: np.ndarray,
    *,
    start: float | None = None,
    goal: float | None = None,
    tail: float = 0.1,
) -> dict[str, float]:
    """All metrics of one joint: those of :data:`KERNEL_METRICS`, overshoot, settling time, steady-state error.

    Parameters
    ----------
    t : ndarray
        Uniform tick times [s], shape (N,).
    ref : ndarray
        Reference [deg], shape (N,).
    y : ndarray
        Joint angle [deg], shape (N,).
    v : ndarray
        Voltage [V], shape (N,).
    start : float or None
        Start of the move [deg] (default ref[0]).
    goal : float or None
        Goal of the move [deg] (default ref[-1]); overshoot and the 2 % settling band are taken about it.
    tail : float
        Length of the end window whose mean error is the steady-state error [s].

    Returns
    -------
    dict of str to float
        Each metric by name (units in the names: deg, deg s, s; settling time inf if the episode ends
        outside the band).
    """
    t, ref, y, v = (np.asarray(a, dtype=float) for a in (t, ref, y, v))
    T = float(t[1] - t[0]) if t.size > 1 else 1.0
    e = ref - y
    start = float(ref[0]) if start is None else start
    goal = float(ref[-1]) if goal is None else goal
    step = goal - start
    out = {
        "iae_deg_s": float(np.sum(np.abs(e)) * T),
        "ise_deg2_s": float(np.sum(e * e) * T),
        "itae_deg_s2": float(np.sum(t * np.abs(e)) * T),
        "max_abs_e_deg": float(np.max(np.abs(e))),
        "final_e_deg": float(e[-1]),
        "max_abs_v": float(np.max(np.abs(v))),
        "tv_v": float(np.sum(np.abs(np.diff(v, prepend=0.0)))),
    }
    sgn = 1.0 if step >= 0 else -1.0
    out["overshoot_deg"] = float(max(0.0, np.max(sgn * (y - goal)))) if step != 0 else 0.0
    band = 0.02 * abs(step) if step != 0 else 0.02
    outside = np.nonzero(np.abs(y - goal) > band)[0]
    if outside.size == 0:
        out["settling_time_s"] = float(t[0])
    elif outside[-1] == y.size - 1:
        out["settling_time_s"] = float("inf")
    else:
        out["settling_time_s"] = float(t[outside[-1] + 1])
    k = max(1, round(tail / T))
    out["steady_state_e_deg"] = float(np.mean(e[-k:]))
    return out


__all__ = ["CANONICAL_METRICS", "KERNEL_METRICS", "joint_metrics"]
