"""The thesis' I-PD by CDM: Ac = s, Bc = Kd s^2 + Kp s + Ki (:func:`design_ipd`, :class:`IPDDesign` with its
digital gains), and the joint plants it is designed for (:func:`plant_polynomials`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from scara_gym import linear
from scara_gym.cdm.indices import CDMIndices
from scara_gym.cdm.solver import CDMDesign, design
from scara_gym.controllers import IPDGains
from scara_gym.errors import ParameterError, check_choice, check_positive
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, ArmParams

Plant = Literal["coupled", "decoupled", "printed"]
PLANTS: tuple[str, ...] = ("coupled", "decoupled", "printed")
"""Joint models the CDM tool designs for: the diagonal element P_jj of (5.9) computed from the arm
('coupled'), the decoupled model (3.38-3.39) ('decoupled'), and P_jj of (5.9) as printed ('printed')."""


@dataclass(frozen=True)
class IPDDesign:
    """A CDM I-PD design: the continuous gains and the underlying :class:`~scara_gym.cdm.solver.CDMDesign`.

    Attributes
    ----------
    Ki : float
        Integral gain [V/(deg s)].
    Kp : float
        Proportional gain [V/deg].
    Kd : float
        Derivative gain [V s/deg].
    cdm : CDMDesign
        The design behind them.
    """

    Ki: float
    Kp: float
    Kd: float
    cdm: CDMDesign

    @property
    def indices(self) -> CDMIndices:
        """Indices the gains achieve on the design plant."""
        return self.cdm.indices

    def digital(self, T: float = SAMPLE_TIME) -> tuple[float, float, float, float]:
        """The digital gains of (4.7): Ki T, Ki T / 2, Kp, Kd / T.

        Parameters
        ----------
        T : float
            Sampling period [s], > 0.

        Returns
        -------
        (float, float, float, float)
            K1, K2, K3, K4.

        Raises
        ------
        ParameterError
            If ``T`` is not > 0.
        """
        T = check_positive("T", T)
        return self.Ki * T, self.Ki * T / 2.0, self.Kp, self.Kd / T

    def gains(self, T: float = SAMPLE_TIME) -> IPDGains:
        """The controller object.

        Parameters
        ----------
        T
            As :meth:`digital`.

        Returns
        -------
        IPDGains
            The I-PD with these gains.

        Raises
        ------
        ParameterError
            If a designed gain is negative or ``T`` is not > 0.
        """
        return IPDGains(Ki=self.Ki, Kp=self.Kp, Kd=self.Kd, T=T)


def design_ipd(
    Ap: Sequence[float], Bp: Sequence[float], tau: float | None, gammas: Sequence[float | None]
) -> IPDDesign:
    """CDM I-PD for the plant Bp/Ap: Ac = s, Bc = Kd s^2 + Kp s + Ki, see :func:`~scara_gym.cdm.solver.design`.

    For a type-1 third-order plant (the arm's P_jj of (5.9)) P has degree 4: three gammas and tau are four
    conditions on the three gains, so the fit is least squares unless one index is left free (None).

    Parameters
    ----------
    Ap, Bp : sequence of float
        The plant's denominator and numerator, highest power first (:func:`plant_polynomials`).
    tau : float or None
        The equivalent time constant [s]; None leaves it free.
    gammas : sequence of float or None
        gamma_1, gamma_2, ...; a None leaves that index free.

    Returns
    -------
    IPDDesign
        Ki, Kp, Kd (deg in, V out) and the underlying :class:`~scara_gym.cdm.solver.CDMDesign`.

    Raises
    ------
    ParameterError
        If an index is out of range, or the conditions cannot determine the gains.
    """
    d = design(Ap, Bp, Ac=[1.0, 0.0], Bc=[None, None, None], tau=tau, gammas=gammas)
    Kd, Kp, Ki = (float(v) for v in d.Bc)
    return IPDDesign(Ki=Ki, Kp=Kp, Kd=Kd, cdm=d)


def plant_polynomials(
    joint: int, plant: Plant = "coupled", params: ArmParams = THESIS_ARM
) -> tuple[np.ndarray, np.ndarray]:
    """The plant polynomials of one joint.

    Parameters
    ----------
    joint : int
        1 or 2.
    plant : {"coupled", "decoupled", "printed"}
        P_jj of (5.9) computed from ``params`` (``"coupled"``) or as the thesis prints it (``"printed"``), or
        the decoupled model (3.38-3.39).
    params : ArmParams
        The arm (unused for ``"printed"``).

    Returns
    -------
    Ap, Bp : ndarray
        Denominator and numerator, highest power first [deg/V].

    Raises
    ------
    ParameterError
        If ``joint`` is not 1 or 2 or ``plant`` is not a choice.
    """
    if joint not in (1, 2):
        raise ParameterError(f"joint must be 1 or 2, got {joint!r}")
    check_choice("plant", plant, PLANTS)
    j = joint - 1
    if plant == "coupled":
        g = linear.transfer_matrix(params)[j][j]
    elif plant == "printed":
        g = linear.printed_transfer_matrix()[j][j]
    else:
        g = linear.decoupled_models(params)[j]
    return np.ravel(g.den[0][0]).astype(float), np.ravel(g.num[0][0]).astype(float)


__all__ = [
    "PLANTS",
    "IPDDesign",
    "Plant",
    "design_ipd",
    "plant_polynomials",
]
