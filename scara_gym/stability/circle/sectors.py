"""The circle criterion's hypotheses: the signal region and the gain sectors of the fuzzy maps and the
saturation within it (each sector as centre + radius for the loop transformation)."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np

from scara_gym.controllers import FuzzyIPDConstants, IPDGains, JointLaw, check_joint_law
from scara_gym.errors import check_positive
from scara_gym.params import SAMPLE_TIME
from scara_gym.stability.circle.plant import DiscretePlant
from scara_gym.stability.published.gains import sector_bounds

Center = Literal["sector", "linear"]


@dataclass(frozen=True)
class SectorRegion:
    """Signal bounds (every controlled joint) under which the certificate's sectors hold.

    The defaults cover the thesis move 0 -> 90 deg with room for offsets and overshoot.

    Attributes
    ----------
    y_max_deg : float
        Bound of |y| [deg], > 0.
    e_max_deg : float
        Bound of |e| [deg], > 0.
    dy_max_deg : float or None
        Bound of |Dy| [deg per tick], > 0; None: the a-priori bound of the linear plant at rest without load
        torque, |Dy_j| <= v_sat * sum_i ||h_ji||_1 (the l1 norm of the impulse response from v_i to Dy_j, i.e.
        its peak-to-peak gain), valid whatever the controller does.
    de_max_deg : float or None
        Bound of |De| [deg per tick], > 0; None: dy_max plus the steepest thesis reference step
        (1.5 * 90 deg/s * T).

    Raises
    ------
    ParameterError
        Naming a bound that is not finite and > 0.
    """

    y_max_deg: float = 135.0
    e_max_deg: float = 225.0
    dy_max_deg: float | None = None
    de_max_deg: float | None = None

    def __post_init__(self) -> None:
        check_positive("y_max_deg", self.y_max_deg)
        check_positive("e_max_deg", self.e_max_deg)
        if self.dy_max_deg is not None:
            check_positive("dy_max_deg", self.dy_max_deg)
        if self.de_max_deg is not None:
            check_positive("de_max_deg", self.de_max_deg)


DEFAULT_REGION = SectorRegion()
"""The default hypotheses: |y| <= 135 deg, |e| <= 225 deg, a-priori rate bounds."""

REFERENCE_STEP_DEG = 1.5 * 90.0 * SAMPLE_TIME
"""Largest per-tick step of the thesis reference (the cubic's peak speed 135 deg/s times T) [deg]."""


@functools.lru_cache(maxsize=64)
def rate_bounds(plant: DiscretePlant, v_sat: float) -> tuple[float, ...]:
    """a-priori |Dy_j| bound per controlled joint: v_sat times the l1 norm of v -> Dy (linear plant).

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    v_sat : float
        The actuator's saturation [V].

    Returns
    -------
    tuple of float
        The bound per controlled joint [deg per tick].
    """
    A, B, C = plant.A, plant.B, plant.C
    # Dy(n) = C (x(n) - x(n-1)): impulse response C (A - I) A^(k-1) B for k >= 1, C B at k = 0
    n = A.shape[0]
    total = np.abs(C @ B).copy()
    X = (A - np.eye(n)) @ B
    for _ in range(200000):
        term = np.abs(C @ X)
        total += term
        X = A @ X
        if term.max() < 1e-16 * max(total.max(), 1e-300):
            break
    return tuple(float(v_sat * total[i].sum()) for i in range(C.shape[0]))


def region_ratios(
    law: FuzzyIPDConstants, j: int, region: SectorRegion, plant: DiscretePlant, v_sat: float
) -> tuple[tuple[float, float], tuple[float, float], dict[str, float]]:
    """(R_e, R_De) of the I map, (R_y, R_Dy) of the PD map (bounds of |x / L|) and the bounds used [deg].

    Parameters
    ----------
    law : FuzzyIPDConstants
        The joint's constants.
    j : int
        The joint (0, 1), one of ``plant.joints``.
    region : SectorRegion
        The signal bounds.
    plant : DiscretePlant
        The plant (for the a-priori rate bounds).
    v_sat : float
        The actuator's saturation [V].

    Returns
    -------
    ratios_I : tuple of float
        (R_e, R_De) [-].
    ratios_PD : tuple of float
        (R_y, R_Dy) [-].
    bounds : dict of str to float
        The bounds of y, e [deg] and Dy, De [deg per tick] used.
    """
    k = plant.joints.index(j)
    dy = region.dy_max_deg if region.dy_max_deg is not None else rate_bounds(plant, v_sat)[k]
    de = region.de_max_deg if region.de_max_deg is not None else dy + REFERENCE_STEP_DEG
    bounds = {"y": region.y_max_deg, "e": region.e_max_deg, "Dy": dy, "De": de}
    return (
        (law.K1 * region.e_max_deg / law.L_e, law.K2 * de / law.L_De),
        (law.K3 * region.y_max_deg / law.L_y, law.K4 * dy / law.L_Dy),
        bounds,
    )


@dataclass(frozen=True)
class Sector:
    """A gain sector [lower, upper] of one nonlinearity channel and the centre/radius the test used.

    Attributes
    ----------
    channel : str
        The channel ('I1', 'PD2', 'sat1', ...).
    lower, upper : float
        The sector's ends, in ``unit``.
    center, radius : float
        The loop transformation's centre and radius, in ``unit``.
    unit : str
        'V' for a fuzzy map (per unit of its channel sigma), '-' for the saturation or a linear law.
    """

    channel: str
    lower: float
    upper: float
    center: float
    radius: float
    unit: str


def centred(name: str, lo: float, hi: float, lin: float, center: Center, unit: str) -> Sector:
    """The sector [lo, hi] with its centre and radius: the midpoint (``center="sector"``) or ``lin`` (the
    linearisation at the origin, ``"linear"``) and the largest deviation from it.

    Parameters
    ----------
    name : str
        The channel.
    lo, hi : float
        The sector's ends, in ``unit``.
    lin : float
        The slope at the origin, in ``unit`` (the centre with ``center="linear"``).
    center : {"sector", "linear"}
        Where the centre lies.
    unit : str
        The sector's unit.

    Returns
    -------
    Sector
        The sector with its centre and radius.
    """
    if center == "sector":
        return Sector(name, lo, hi, 0.5 * (lo + hi), 0.5 * (hi - lo), unit)
    return Sector(name, lo, hi, lin, max(hi - lin, lin - lo), unit)


def channel_coefficients(law: JointLaw) -> tuple[float, float, float, float]:
    """(a1, a2, b1, b2) of a law's channels sigma_I = a1 e + a2 De, sigma_PD = b1 y + b2 Dy (SPEC section 3-4):
    K1 / L_e, s K2 / L_De, K3 / L_y, K4 / L_Dy with s = +1 for the published De sign and -1 for the
    linear-consistent one; for a linear I-PD its digital gains (K1, -K2, K3, K4), the channels of a unit sector.

    Parameters
    ----------
    law : FuzzyIPDConstants or IPDGains
        The joint's law.

    Returns
    -------
    tuple of float
        (a1, a2, b1, b2) [1/deg] (the linear gains [V/deg] for an I-PD).

    Raises
    ------
    ParameterError
        If ``law`` is neither IPDGains nor FuzzyIPDConstants.
    """
    if isinstance(check_joint_law(law), IPDGains):
        K1, K2, K3, K4 = law.digital
        return (K1, -K2, K3, K4)
    s = 1.0 if law.de_sign == "published" else -1.0
    return (law.K1 / law.L_e, s * law.K2 / law.L_De, law.K3 / law.L_y, law.K4 / law.L_Dy)


def joint_channels(
    law: JointLaw, j: int, region: SectorRegion | None, center: Center, plant: DiscretePlant, v_sat: float
) -> tuple[tuple[float, float, float, float], list[Sector], dict[str, float]]:
    """(a1, a2, b1, b2) of sigma_I = a1 e + a2 De, sigma_PD = b1 y + b2 Dy, the I and PD sectors and the
    region bounds (with the map ratios R).

    Parameters
    ----------
    law : FuzzyIPDConstants or IPDGains
        The law whose channels are written.
    j : int
        Its joint (0, 1), one of ``plant.joints``.
    region : SectorRegion or None
        The signal bounds (None: all signals).
    center : {"sector", "linear"}
        Where the sectors' centres lie.
    plant, v_sat
        As :func:`region_ratios`.

    Returns
    -------
    coefs : tuple of float
        The law's :func:`channel_coefficients`.
    sectors : list of Sector
        The I and the PD map's sectors.
    info : dict of str to float
        The region bounds and map ratios by name (empty for an I-PD or without a region).

    Raises
    ------
    ParameterError
        If ``law`` is neither IPDGains nor FuzzyIPDConstants.
    """
    coef = channel_coefficients(law)
    if isinstance(law, IPDGains):
        return coef, [Sector(f"I{j + 1}", 1.0, 1.0, 1.0, 0.0, "-"), Sector(f"PD{j + 1}", 1.0, 1.0, 1.0, 0.0, "-")], {}
    info: dict[str, float] = {}
    if region is None:
        rI = rP = (None, None)
    else:
        rI, rP, bounds = region_ratios(law, j, region, plant, v_sat)
        for key, val in bounds.items():
            info[f"|{key}{j + 1}| max [deg{'/tick' if key.startswith('D') else ''}]"] = val
        for key, val in zip(("R_e", "R_De", "R_y", "R_Dy"), (*rI, *rP), strict=True):
            info[f"{key}{j + 1}"] = val
    out = []
    for name, H, (R1, R2) in ((f"I{j + 1}", law.H_I, rI), (f"PD{j + 1}", law.H_PD, rP)):
        lo, hi = sector_bounds(H, R1, R2)
        out.append(centred(name, lo, hi, H / 4.0, center, "V"))
    return coef, out, info


def sat_sector(j: int, eps: float, center: Center) -> Sector:
    """The saturation channel of joint j: sat(z) = psi z with psi in [eps, 1], centred per ``center``.

    Parameters
    ----------
    j : int
        The joint (0, 1).
    eps : float
        The sector's lower end, in [0, 1] [-].
    center : {"sector", "linear"}
        Where the centre lies.

    Returns
    -------
    Sector
        The channel 'sat<j+1>'.
    """
    return centred(f"sat{j + 1}", eps, 1.0, 1.0, center, "-")


@dataclass(frozen=True)
class LoopSectors:
    """The circle criterion's channels of one loop at one saturation sector.

    Attributes
    ----------
    coefs : list of tuple of float
        (a1, a2, b1, b2) of :func:`joint_channels` per controlled joint.
    sectors : tuple of Sector
        [I..., PD..., sat...].
    centers, radii : ndarray
        The sectors' centres and radii, in their order.
    info : dict of str to float
        The region bounds (with the map ratios R).
    """

    coefs: list[tuple[float, float, float, float]]
    sectors: tuple[Sector, ...]
    centers: np.ndarray
    radii: np.ndarray
    info: dict[str, float]


def loop_sectors(
    laws: tuple[JointLaw, ...],
    plant: DiscretePlant,
    region: SectorRegion | None,
    center: Center,
    v_sat: float,
    eps: float,
    hi: tuple[JointLaw, ...] | None = None,
) -> LoopSectors:
    """Every channel of the loop of ``laws`` with ``plant``: the maps' sectors in ``region`` and the saturation's
    [eps, 1]. With ``hi`` (the upper corner of a box of H_I, H_PD) each map's sector is the union of the two
    corners' (the channels, the region bounds and the coefficients are the lower corner's).

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2 (the box's lower corner with ``hi``).
    plant : DiscretePlant
        The plant.
    region : SectorRegion or None
        The signal bounds (None: all signals).
    center : {"sector", "linear"}
        Where the sectors' centres lie.
    v_sat : float
        The actuator's saturation [V].
    eps : float
        The saturation sector's lower end [-].
    hi : tuple of JointLaw or None
        The box's upper corner.

    Returns
    -------
    LoopSectors
        The channels.

    Raises
    ------
    ParameterError
        If a law is neither IPDGains nor FuzzyIPDConstants.
    """
    coefs, secs_I, secs_P = [], [], []
    info: dict[str, float] = {}
    for j in plant.joints:
        c, (sI, sP), inf_j = joint_channels(laws[j], j, region, center, plant, v_sat)
        if hi is not None:
            _, (hI, hP), _ = joint_channels(hi[j], j, region, center, plant, v_sat)
            sI, sP = _union(sI, hI, center), _union(sP, hP, center)
        coefs.append(c)
        secs_I.append(sI)
        secs_P.append(sP)
        info.update(inf_j)
    sectors = (*secs_I, *secs_P, *(sat_sector(j, eps, center) for j in plant.joints))
    return LoopSectors(
        coefs, sectors, np.array([s.center for s in sectors]), np.array([s.radius for s in sectors]), info
    )


def _union(a: Sector, b: Sector, center: Center) -> Sector:
    """The sector of a channel whose gain may lie in a's or in b's (a box's two corners)."""
    lin = 0.5 * (a.center + b.center) if center == "linear" else 0.0
    return centred(a.channel, min(a.lower, b.lower), max(a.upper, b.upper), lin, center, a.unit)


__all__ = [
    "DEFAULT_REGION",
    "REFERENCE_STEP_DEG",
    "Center",
    "LoopSectors",
    "Sector",
    "SectorRegion",
    "centred",
    "channel_coefficients",
    "joint_channels",
    "loop_sectors",
    "rate_bounds",
    "region_ratios",
    "sat_sector",
]
