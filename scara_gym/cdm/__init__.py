"""Coefficient diagram method (CDM, Manabe) for the thesis' I-PD design (appendix B, SPEC section 6).

Conventions, used everywhere in this module:

* A polynomial is a coefficient array, highest power first, the order of ``numpy.polyval``,
  ``numpy.poly1d`` and python-control's ``tf``: ``[a_n, ..., a_1, a_0]``.
* Indices follow Manabe: ``a_i`` is the coefficient of ``s**i``; ``gammas[0]`` is gamma_1, so a list
  of indices reads gamma_1, gamma_2, ... as the thesis prints them (the reverse of the coefficient order).
* gamma_i = a_i^2 / (a_{i+1} a_{i-1}) for i = 1..n-1, tau = a_1 / a_0 [s], and the stability limits
  gamma_i* = 1/gamma_{i+1} + 1/gamma_{i-1} with gamma_0 = gamma_n = infinity (B.7-B.9).

The I-PD loop u = Ki/s (r - y) - (Kp + Kd s) y around a plant Bp/Ap has the characteristic polynomial
P(s) = s Ap(s) + Bp(s) (Kd s^2 + Kp s + Ki): Manabe's standard form with Ac(s) = s, Bc(s) = Kd s^2 +
Kp s + Ki and pre-filter Ba = Ki. :func:`design` solves the general problem P = Ac Ap + Bc Bp = a_0 P_T
for the free coefficients of Ac and Bc, where P_T(s) is the target polynomial of (B.10-B.11);
:func:`design_ipd` is its I-PD case. Gains are in the controller's units (deg in, V out).
"""

from __future__ import annotations

from scara_gym.cdm.diagram import coefficient_diagram
from scara_gym.cdm.indices import (
    LIPATOV_FACTOR,
    CDMIndices,
    cdm_indices,
    characteristic_polynomial,
    equivalent_time_constant,
    is_hurwitz,
    stability_indices,
    stability_limits,
    target_polynomial,
)
from scara_gym.cdm.ipd import PLANTS, IPDDesign, Plant, design_ipd, plant_polynomials
from scara_gym.cdm.solver import MAX_FREE, CDMDesign, Template, design

_PUBLISHED = ("APPENDIX_B_STATED", "THESIS_STATED", "PublishedJointReport", "StatedIndices", "report_published")
"""Names of :mod:`scara_gym.cdm_published` (the thesis' gains against its stated indices), still reachable here."""


def __getattr__(name: str) -> object:
    if name in _PUBLISHED:  # imported on first use: cdm_published builds on this module
        from scara_gym import cdm_published

        return getattr(cdm_published, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "LIPATOV_FACTOR",
    "MAX_FREE",
    "PLANTS",
    "CDMDesign",
    "CDMIndices",
    "IPDDesign",
    "Plant",
    "Template",
    "cdm_indices",
    "characteristic_polynomial",
    "coefficient_diagram",
    "design",
    "design_ipd",
    "equivalent_time_constant",
    "is_hurwitz",
    "plant_polynomials",
    "stability_indices",
    "stability_limits",
    "target_polynomial",
]
