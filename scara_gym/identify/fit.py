"""The fit: nonlinear least squares of the logged angles against the model from several starts, the delay
scan by likelihood ratio, and the 95 % intervals (:func:`identify`; the method in :mod:`scara_gym.identify`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from scara_gym.errors import ParameterError, check_choice
from scara_gym.identify.first_stage import _linear_stage, _LinearStage
from scara_gym.identify.logs import ArmLog, _same_data
from scara_gym.identify.model import (
    FRICTION_PARAMETERS,
    JOINT_PARAMETERS,
    PARAMETERS,
    UNITS,
    _grid_inputs,
    _packed_of,
    _replay_steps,
    arm_of,
    held_dropped,
    thesis_start,
)
from scara_gym.identify.result import Identification, StartOutcome
from scara_gym.params import DEG, FRICTION_MODELS, MAX_DELAY_TICKS, THESIS_ARM, ArmParams, LoopParams

FRICTION_SCALE_V = 1.0
"""A friction quantity counts as not identified when its 95 % half-width exceeds this voltage [V] (an eighth of
the saturation)."""

MIN_EXCITATION_V = 1e-6
"""A joint whose logged voltage never exceeds this [V] is not excited."""

CONDITION_LIMIT = 1e-9
"""Smallest ratio of the scaled Jacobian's singular values below which a parameter is not identifiable."""

CONFIDENCE = 0.95
"""Level of the printed intervals."""

PAYLOAD_SCALE_KG = THESIS_ARM.m2
"""The payload counts as not identified when its 95 % half-width exceeds this mass [kg] (link 2's)."""

# --- the fit ------------------------------------------------------------------------------------------------
N_LOOP = 1
"""Loop parameters of the fit after :data:`~scara_gym.identify.model.PARAMETERS`: joint 2's encoder offset [deg]."""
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
    """Fit :data:`~scara_gym.identify.model.PARAMETERS` and the loop to the logs (see the module docstring).

    Parameters
    ----------
    logs : sequence of ArmLog
        One or more experiments (distinct), fitted together; each has its own initial angles and speeds.
    base : ArmParams
        The geometry (l1, l2, a1, a2), m1 and K_M1 the fit keeps.
    start : sequence of 7 floats, optional
        A start of your own (:data:`~scara_gym.identify.model.PARAMETERS`, e.g. ``theta_of(arm)``), tried with the
        first stage's and the thesis'.
    substeps : int
        RK4 steps per log step.
    delay : int, optional
        The loop delay [ticks] (0 to :data:`~scara_gym.params.MAX_DELAY_TICKS`); None scans it.
    friction : {"none", "coulomb"}
        "coulomb" fits each joint's Coulomb friction too (:data:`~scara_gym.identify.model.FRICTION_PARAMETERS`, at
        the base arm's ``fc_speed``); "none" (the default) fits the model with viscous damping only, as before the
        term existed.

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


__all__ = [
    "CONDITION_LIMIT",
    "CONFIDENCE",
    "FRICTION_SCALE_V",
    "MIN_EXCITATION_V",
    "N_LOOP",
    "N_STATE",
    "PAYLOAD_SCALE_KG",
    "identify",
]
