"""The identified model on a log the fit did not see: :func:`predict` and its :class:`Prediction`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_gym.errors import ParameterError
from scara_gym.identify.logs import ArmLog, _same_data
from scara_gym.identify.model import held_dropped
from scara_gym.identify.result import Identification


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


__all__ = ["Prediction", "predict"]
