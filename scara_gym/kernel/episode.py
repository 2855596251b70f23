"""One recorded episode: :func:`simulate` runs two joint laws on one scenario and returns its trajectory and
metrics as :class:`SimulationResult`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scara_gym.controllers import CTRL_N, JointLaw, pack_controllers
from scara_gym.errors import ParameterError, SimulationError
from scara_gym.kernel.core import (
    N_METRICS,
    REC_DQ,
    REC_N,
    REC_Q,
    REC_UI,
    REC_UPD,
    REC_V,
    S_DIV,
    S_X,
    STATE_N,
    advance,
    reset_state,
)
from scara_gym.metrics import KERNEL_METRICS, joint_metrics
from scara_gym.scenario import Scenario, compile_scenarios

DEFAULT_SCENARIO = Scenario()
"""The default task of :func:`simulate`: ``Scenario()``, both joints without payload on the thesis move for 2 s."""


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop episode (like python-control's TimeResponseData): arrays per tick and metrics.

    Arrays have shape (N,) or (N, 2) (columns: joint 1, joint 2). After a divergence the arrays hold NaN from
    ``diverged_at`` on; metrics stay finite.

    Attributes
    ----------
    scenario : Scenario
        The task.
    t : ndarray
        Tick times [s], shape (N,).
    ref : ndarray
        References [deg], shape (N, 2).
    q : ndarray
        Joint angles [deg], shape (N, 2).
    dq : ndarray
        Joint rates [deg/s], shape (N, 2).
    v : ndarray
        Saturated voltages [V], shape (N, 2).
    u_I, u_PD : ndarray
        Integral state and PD output [V], shape (N, 2).
    metrics : dict
        ``"joint1"``/``"joint2"`` (controlled joints only) to the kernel metrics by name.
    diverged : bool
        The divergence guard stopped the episode.
    diverged_at : float or None
        When it did [s].
    nonfinite : bool
        The state itself turned non-finite (inf or NaN: the model's numbers left the float range, not a
        controller that drove the arm past its bounds); such an episode has no result to report, and
        :meth:`check_finite` raises for it.
    """

    scenario: Scenario
    t: np.ndarray
    ref: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    v: np.ndarray
    u_I: np.ndarray
    u_PD: np.ndarray
    metrics: dict[str, dict[str, float]]
    diverged: bool
    diverged_at: float | None
    nonfinite: bool = False

    def check_finite(self, what: str = "the episode") -> SimulationResult:
        """This result, or SimulationError if its state turned non-finite (checked on the result, outside the
        jitted loop).

        Parameters
        ----------
        what : str
            What the episode is, as the message names it.

        Returns
        -------
        SimulationResult
            ``self``.

        Raises
        ------
        SimulationError
            Naming ``what`` and the time [s] of the tick whose step left the float range.
        """
        if self.nonfinite:
            at = self.diverged_at if self.diverged_at is not None else self.t[-1]
            raise SimulationError(
                f"{what}: the state turned non-finite (inf or NaN) in the step after t = {at:.3f} s; the arm's or "
                "the controller's numbers leave the float range, so there is no result to report"
            )
        return self

    @property
    def e(self) -> np.ndarray:
        """Tracking error ref - q [deg], shape (N, 2)."""
        return self.ref - self.q

    def full_metrics(self) -> dict[str, dict[str, float]]:
        """Every metric of :func:`scara_gym.metrics.joint_metrics` (overshoot, settling time ...) per joint.

        Returns
        -------
        dict
            ``"joint1"``/``"joint2"`` (controlled joints only) to its metrics by name, from the finite rows.
        """
        out = {}
        for j, on in enumerate(self.scenario.controlled):
            if on:
                ok = np.isfinite(self.q[:, j])
                goal = float(self.scenario.references()[j].position(self.scenario.horizon))
                out[f"joint{j + 1}"] = joint_metrics(
                    self.t[ok], self.ref[ok, j], self.q[ok, j], self.v[ok, j], goal=goal
                )
        return out


def _metric_dict(met: np.ndarray, mask: Sequence[bool]) -> dict[str, dict[str, float]]:
    return {f"joint{j + 1}": dict(zip(KERNEL_METRICS, map(float, met[j]), strict=True)) for j in range(2) if mask[j]}


def _as_ctrl(laws: tuple[JointLaw, JointLaw] | np.ndarray) -> np.ndarray:
    arr = laws if isinstance(laws, np.ndarray) else pack_controllers(laws)
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if arr.shape != (2, CTRL_N):
        raise ParameterError(f"controller array must have shape (2, {CTRL_N}), got {arr.shape}")
    return arr


def simulate(laws: tuple[JointLaw, JointLaw] | np.ndarray, scenario: Scenario = DEFAULT_SCENARIO) -> SimulationResult:
    """Run one episode of the two joint laws on ``scenario`` and return its trajectory and metrics.

    Parameters
    ----------
    laws : (JointLaw, JointLaw) or ndarray
        The laws of joints 1 and 2 (an uncontrolled joint's law is ignored), or their packed (2, CTRL_N) array.
    scenario : Scenario
        The task (default :data:`DEFAULT_SCENARIO`).

    Returns
    -------
    SimulationResult
        Every tick's reference, angles [deg], rates [deg/s], voltages and controller terms [V], the metrics of
        each controlled joint, and whether and when [s] the divergence guard stopped the episode.

    Raises
    ------
    ParameterError
        If the packed array does not have the shape (2, CTRL_N).
    """
    ctrl = _as_ctrl(laws)
    cs = compile_scenarios([scenario])
    N = int(cs.n_ticks[0])
    st = np.empty(STATE_N)
    reset_state(st, cs.q0[0])
    met = np.zeros((2, N_METRICS))
    rec = np.full((N, REC_N), np.nan)
    advance(cs, 0, st, met, True, rec, ctrl, N)
    return _result(scenario, cs.ref[0, :N].copy(), rec, met, int(st[S_DIV]), st)


def _result(
    scenario: Scenario, ref: np.ndarray, rec: np.ndarray, met: np.ndarray, div: int, state: np.ndarray
) -> SimulationResult:
    """The SimulationResult of one recorded episode: ref (N, 2), the rows of
    :func:`~scara_gym.kernel.core.advance` (N, REC_N), metrics; ``state`` its final state (non-finite where a step
    left the float range)."""
    return SimulationResult(
        scenario=scenario,
        t=np.arange(len(ref)) * scenario.T,
        ref=ref,
        q=rec[:, REC_Q],
        dq=rec[:, REC_DQ],
        v=rec[:, REC_V],
        u_I=rec[:, REC_UI],
        u_PD=rec[:, REC_UPD],
        metrics=_metric_dict(met, scenario.controlled),
        diverged=div >= 0,
        diverged_at=(div * scenario.T) if div >= 0 else None,
        nonfinite=bool(div >= 0 and not np.all(np.isfinite(state[S_X : S_X + 4]))),
    )


__all__ = [
    "DEFAULT_SCENARIO",
    "SimulationResult",
    "simulate",
]
