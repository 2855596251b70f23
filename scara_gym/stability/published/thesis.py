"""The thesis' small-gain test of section 4.5 exactly as published: Table 4.4, Table 5.1 and (4.25).

The thesis bounds each fuzzy increment as ||Du|| <= alpha ||e|| + beta per input region (IC group) and
calls the closed loop BIBO stable when (alpha_I + alpha_PD) ||P|| < 1 (4.25), with ||P|| = 0.0179 (5.11)
and the largest alpha_I + alpha_PD of Table 5.1 (26.4813, joint 2, IC5/IC9): "0.4747 < 1".

Three readings of Table 4.4 (``mode``):

* ``"printed"``: the formulas as printed. IC1-IC4: alpha_I = |H_I (L_De K1 + L_e K2) / (4 L_e L_De)|,
  alpha_PD = |H_PD (L_Dy K3 + L_y K4) / (4 L_y L_Dy)|; IC5/IC9: H_I K2 / (2 L_De), H_PD K4 / (2 L_Dy);
  IC7/IC11: H_I K2 / (2 L_e), H_PD K4 / (2 L_y); the corners IC6/8/10/12: 0.
* ``"thesis"``: what reproduces the published Table 5.1 to its 4th decimal: the printed formulas except
  alpha_PD = H_PD K4 / (4 L_y) in IC7/IC11 (the printed /(2 L_y) gives 27.1733 for joint 1, not 13.5880).
  Joint 1's IC5/IC9 computes to 21.4512 (printed 21.4511: the last digit is rounding).
* ``"derived"``: our own derivation, with the thesis' bookkeeping (the coefficient of x1 = K1 e, resp.
  K3 y, counts K1, resp. K3, and that of x2 = K2 De, resp. K4 Dy, counts K2, resp. K4). With a = x1/L1,
  b = x2/L2 the map is F = H (a + b) / (2 (2 - max(|a|, |b|))) on the inner square (IC1-IC4), so
  |F| <= (H/2)(|a| + |b|), tight at the square's edges: alpha = H (K1/L1 + K2/L2) / 2, twice the printed
  value (the thesis evaluates the bound at K1 e = 0, where the IC1 denominator 4 - 2a is largest, i.e. the
  bound smallest). In IC5/IC9 (x1 saturated) F = +-H (1 +- b)/2: alpha = H K2 / (2 L2), as printed. In
  IC7/IC11 (x2 saturated) F = +-H (1 +- a)/2: alpha = H K1 / (2 L1) (and H_PD K3 / (2 L_y)), i.e. K1 and
  K3, where the printed table has K2 and K4. The corners have constant outputs (alpha 0).

None of this certifies anything: ||P|| = sup_{|z|=1} |P(z)| is infinite for the integrating arm
(:mod:`scara_gym.stability.published.norms`), so (4.25) can never hold; see
:mod:`scara_gym.stability.circle.certificate` for a sound test. The thesis test is kept for reproduction and as the
tuning constraint users asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from scara_gym.controllers import IPDGains, JointLaw, check_joint_law
from scara_gym.errors import ParameterError, check_choice, check_positive

Mode = Literal["thesis", "printed", "derived"]
MODES: tuple[str, ...] = ("thesis", "printed", "derived")
"""Readings of Table 4.4 (see the module docstring)."""

IC_GROUPS: tuple[str, ...] = ("IC1-IC4", "IC5,IC9", "IC7,IC11", "IC6,IC8,IC10,IC12")
"""The four rows of Table 4.4 / Table 5.1."""

THESIS_PLANT_NORM = 0.0179
"""||P(z)|| of (5.11) as printed."""
THESIS_PRODUCT = 0.4747
"""The product (alpha_I + alpha_PD) ||P|| the thesis prints below (5.11)."""
THESIS_TABLE_51: tuple[tuple[float, float, float, float], tuple[float, float, float, float]] = (
    (10.9395, 21.4511, 13.5880, 0.0),
    (13.4396, 26.4813, 12.8945, 0.0),
)
"""Table 5.1 as printed: alpha_I + alpha_PD per IC group (IC_GROUPS order), joint 1 and joint 2."""
THESIS_CONTROLLER_NORM = 26.4813
"""max alpha_I + alpha_PD of Table 5.1 (joint 2, IC5/IC9)."""


@dataclass(frozen=True)
class GroupAlphas:
    """alpha_I and alpha_PD [V/deg] of one IC group of Table 4.4.

    Attributes
    ----------
    group : str
        The IC group (one of :data:`IC_GROUPS`, or 'linear' for an I-PD).
    alpha_I, alpha_PD : float
        The I map's and the PD map's alpha [V/deg].
    """

    group: str
    alpha_I: float
    alpha_PD: float

    @property
    def total(self) -> float:
        """alpha_I + alpha_PD (one entry of Table 5.1)."""
        return self.alpha_I + self.alpha_PD


def table44(law: JointLaw, mode: Mode = "thesis") -> tuple[GroupAlphas, ...]:
    """alpha_I, alpha_PD per IC group for one joint's constants (the rows of Table 4.4, in IC_GROUPS order).

    For a linear I-PD (IPDGains) the same bookkeeping gives one group, 'linear': alpha_I = K1 + K2,
    alpha_PD = K3 + K4 (every mode).

    Parameters
    ----------
    law : FuzzyIPDConstants or IPDGains
        The joint's law.
    mode : {"thesis", "printed", "derived"}
        The reading of Table 4.4 (module docstring).

    Returns
    -------
    tuple of GroupAlphas
        The four groups' alphas [V/deg] (one for an I-PD).

    Raises
    ------
    ParameterError
        If ``mode`` is none of :data:`MODES` or ``law`` is neither kind.
    """
    check_choice("mode", mode, MODES)
    if isinstance(check_joint_law(law), IPDGains):
        K1, K2, K3, K4 = law.digital
        return (GroupAlphas("linear", K1 + K2, K3 + K4),)
    c = law
    HI, HPD = c.H_I, c.H_PD
    if mode == "derived":
        inner = GroupAlphas(
            IC_GROUPS[0],
            abs(HI * (c.K1 / c.L_e + c.K2 / c.L_De) / 2.0),
            abs(HPD * (c.K3 / c.L_y + c.K4 / c.L_Dy) / 2.0),
        )
        strip_a = GroupAlphas(IC_GROUPS[1], abs(HI * c.K2 / (2.0 * c.L_De)), abs(HPD * c.K4 / (2.0 * c.L_Dy)))
        strip_b = GroupAlphas(IC_GROUPS[2], abs(HI * c.K1 / (2.0 * c.L_e)), abs(HPD * c.K3 / (2.0 * c.L_y)))
    else:
        inner = GroupAlphas(
            IC_GROUPS[0],
            abs(HI * (c.L_De * c.K1 + c.L_e * c.K2) / (4.0 * c.L_e * c.L_De)),
            abs(HPD * (c.L_Dy * c.K3 + c.L_y * c.K4) / (4.0 * c.L_y * c.L_Dy)),
        )
        strip_a = GroupAlphas(IC_GROUPS[1], abs(HI * c.K2 / (2.0 * c.L_De)), abs(HPD * c.K4 / (2.0 * c.L_Dy)))
        pd_div = 2.0 if mode == "printed" else 4.0
        strip_b = GroupAlphas(IC_GROUPS[2], abs(HI * c.K2 / (2.0 * c.L_e)), abs(HPD * c.K4 / (pd_div * c.L_y)))
    return inner, strip_a, strip_b, GroupAlphas(IC_GROUPS[3], 0.0, 0.0)


def controller_norm(law: JointLaw, mode: Mode = "thesis") -> float:
    """max over the IC groups of alpha_I + alpha_PD for one joint [V/deg].

    Parameters
    ----------
    law : FuzzyIPDConstants or IPDGains
        The joint's law.
    mode : {"thesis", "printed", "derived"}
        The reading of Table 4.4.

    Returns
    -------
    float
        The joint's controller norm [V/deg].

    Raises
    ------
    ParameterError
        As :func:`table44`.
    """
    return max(g.total for g in table44(law, mode))


@dataclass(frozen=True)
class ThesisTest:
    """The thesis' condition (4.25) for a pair of joint laws.

    Attributes
    ----------
    mode : str
        The reading of Table 4.4.
    plant_norm : float
        ||P|| used [deg/V].
    tables : tuple of tuple of GroupAlphas
        ``tables[j]``: joint j+1's Table 4.4 rows.
    joint_norms : tuple of float
        Their maxima [V/deg].
    controller_norm : float
        The maximum over both joints [V/deg] (the thesis' 26.4813).
    product : float
        controller_norm * plant_norm [-].
    joint_products : tuple of float
        The same per joint [-].
    satisfied : bool
        product < 1 (the thesis' verdict, not a proof).
    """

    mode: str
    plant_norm: float
    tables: tuple[tuple[GroupAlphas, ...], tuple[GroupAlphas, ...]]
    joint_norms: tuple[float, float]
    controller_norm: float
    product: float
    joint_products: tuple[float, float]
    satisfied: bool

    @property
    def implied_plant_norm(self) -> float:
        """The ||P|| that the printed product 0.4747 implies for this controller norm (about 0.01793)."""
        return THESIS_PRODUCT / self.controller_norm if self.controller_norm > 0 else float("nan")


def thesis_test(
    laws: tuple[JointLaw, JointLaw], mode: Mode = "thesis", plant_norm: float = THESIS_PLANT_NORM
) -> ThesisTest:
    """Evaluate (alpha_I + alpha_PD) ||P|| < 1 with Table 4.4 in the given reading and ||P|| = plant_norm.

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2.
    mode : {"thesis", "printed", "derived"}
        The reading of Table 4.4.
    plant_norm : float
        ||P|| [deg/V], > 0 (default the printed 0.0179).

    Returns
    -------
    ThesisTest
        The tables, norms, products and the verdict.

    Raises
    ------
    ParameterError
        If ``plant_norm`` is not > 0, ``laws`` is not a pair, or as :func:`table44`.
    """
    check_positive("plant_norm", plant_norm)
    if len(laws) != 2:
        raise ParameterError(f"laws must be a pair (joint 1, joint 2), got {len(laws)} laws")
    tables = (table44(laws[0], mode), table44(laws[1], mode))
    norms = (max(g.total for g in tables[0]), max(g.total for g in tables[1]))
    cn = max(norms)
    return ThesisTest(
        mode=mode,
        plant_norm=plant_norm,
        tables=tables,
        joint_norms=norms,
        controller_norm=cn,
        product=cn * plant_norm,
        joint_products=(norms[0] * plant_norm, norms[1] * plant_norm),
        satisfied=cn * plant_norm < 1.0,
    )


__all__ = [
    "IC_GROUPS",
    "MODES",
    "THESIS_CONTROLLER_NORM",
    "THESIS_PLANT_NORM",
    "THESIS_PRODUCT",
    "THESIS_TABLE_51",
    "GroupAlphas",
    "Mode",
    "ThesisTest",
    "controller_norm",
    "table44",
    "thesis_test",
]
