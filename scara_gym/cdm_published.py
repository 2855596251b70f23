"""The thesis' published CDM I-PD gains against the indices it states for them (chapter 5.2, appendix B).

:func:`report_published` designs the I-PD again from the stated indices (:func:`scara_gym.cdm.ipd.design_ipd`) on
each joint model and gives the indices the published gains (:data:`scara_gym.presets.THESIS_IPD`) really
have. The names are also reachable as ``scara_gym.cdm.report_published`` etc.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from scara_gym.cdm import (
    PLANTS,
    CDMIndices,
    IPDDesign,
    cdm_indices,
    characteristic_polynomial,
    design_ipd,
    plant_polynomials,
)
from scara_gym.controllers import IPDGains
from scara_gym.params import THESIS_ARM, ArmParams
from scara_gym.presets import THESIS_IPD


@dataclass(frozen=True)
class StatedIndices:
    """The CDM indices as the thesis states them for one joint.

    Attributes
    ----------
    tau : float
        Equivalent time constant [s].
    gammas : tuple of float
        gamma_1, gamma_2, ...
    source : str
        Where the thesis states them (``"chapter 5.2"``, ``"appendix B"``).
    """

    tau: float
    gammas: tuple[float, ...]
    source: str


THESIS_STATED: tuple[StatedIndices, StatedIndices] = (
    StatedIndices(0.75, (3.5, 3.9809, 1.7717), "chapter 5.2"),
    StatedIndices(0.9, (3.5, 4.6377, 6.7118), "chapter 5.2"),
)
"""The indices chapter 5.2 says give the published I-PD gains (presets.THESIS_IPD)."""

APPENDIX_B_STATED: tuple[StatedIndices, StatedIndices] = (
    StatedIndices(0.45, (2.0, 4.0, 1.5917), "appendix B"),
    StatedIndices(0.45, (2.0, 4.0, 3.5923), "appendix B"),
)
"""The other indices appendix B quotes for the same design."""


@dataclass(frozen=True)
class PublishedJointReport:
    """For one joint: the published gains, the stated indices, and what the gains really give.

    Attributes
    ----------
    joint : int
        1 or 2.
    gains : IPDGains
        The published gains.
    stated : StatedIndices
        The indices chapter 5.2 states.
    appendix_b : StatedIndices
        The indices appendix B states.
    achieved : Mapping of str to CDMIndices
        ``achieved[plant]``: the indices of the published gains on each joint model of
        :data:`~scara_gym.cdm.ipd.PLANTS`.
    redesign : Mapping of str to Mapping of str to IPDDesign
        ``redesign[plant]``: the I-PD designed from the chapter-5.2 indices: ``"least squares"`` uses all
        stated gammas (the first n-1 for the decoupled model, which has only two), ``"gamma_1 free"`` keeps
        tau, gamma_2, gamma_3 exact and solves for gamma_1 (square; on the coupled P_11 it gives SPEC's
        Ki = 1.956, Kp = 1.161, Kd = 0.0432).
    """

    joint: int
    gains: IPDGains
    stated: StatedIndices
    appendix_b: StatedIndices
    achieved: Mapping[str, CDMIndices]
    redesign: Mapping[str, Mapping[str, IPDDesign]]


def report_published(params: ArmParams = THESIS_ARM) -> tuple[PublishedJointReport, PublishedJointReport]:
    """The indices the published CDM I-PD gains really give, next to the indices the thesis states.

    Found with it: the four stated indices over-determine the three gains; on the unloaded arm they are
    inconsistent (least-squares residual 0.09 joint 1, 0.03 joint 2), on the arm with the 0.8 kg payload
    consistent to 4e-4 (gamma_1 comes out 3.50 when left free), yet the gains they give there (Ki 1.74,
    Kp 0.733, Kd 0.0335; joint 2: 1.92, 0.935, 0.0552) are still not the published ones.

    Parameters
    ----------
    params : ArmParams
        The arm the coupled and decoupled models are computed from.

    Returns
    -------
    (PublishedJointReport, PublishedJointReport)
        The reports of joints 1 and 2.
    """
    out = []
    for j in (1, 2):
        gains, stated = THESIS_IPD[j - 1], THESIS_STATED[j - 1]
        achieved: dict[str, CDMIndices] = {}
        redesign: dict[str, dict[str, IPDDesign]] = {}
        for plant in PLANTS:
            Ap, Bp = plant_polynomials(j, plant, params)
            achieved[plant] = cdm_indices(characteristic_polynomial(Ap, Bp, gains.Ki, gains.Kp, gains.Kd))
            n_g = achieved[plant].degree - 1
            readings = {"least squares": design_ipd(Ap, Bp, stated.tau, stated.gammas[:n_g])}
            if n_g == len(stated.gammas):
                readings["gamma_1 free"] = design_ipd(Ap, Bp, stated.tau, (None, *stated.gammas[1:]))
            redesign[plant] = readings
        out.append(
            PublishedJointReport(
                joint=j,
                gains=gains,
                stated=stated,
                appendix_b=APPENDIX_B_STATED[j - 1],
                achieved=achieved,
                redesign=redesign,
            )
        )
    return out[0], out[1]


__all__ = ["APPENDIX_B_STATED", "THESIS_STATED", "PublishedJointReport", "StatedIndices", "report_published"]
