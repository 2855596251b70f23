"""The result of an identification: :class:`Identification` (the quantities with their intervals, the arm,
the loop, the starts) with its summary, its table and its model's angles, and :class:`StartOutcome`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scara_gym.identify.logs import ArmLog
from scara_gym.identify.model import PARAMETERS, UNITS, replay
from scara_gym.params import ArmParams, LoopParams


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
    """The result of :func:`~scara_gym.identify.fit.identify`: the arm's identified quantities and the loop.

    Attributes
    ----------
    values, stderr, low, high : ndarray
        Values, standard errors and 95 % intervals of the quantities ``names`` (units
        :data:`~scara_gym.identify.model.UNITS`).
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
        The quantities fitted: :data:`~scara_gym.identify.model.PARAMETERS`, then
        :data:`~scara_gym.identify.model.FRICTION_PARAMETERS` when friction was fitted.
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


__all__ = ["Identification", "StartOutcome"]
