"""Fuzzy inference: a general Mamdani engine, the thesis map (jitted fast path), its regions and gains.

- :mod:`.membership`: Ramp, Triangle, Trapezoid, Gaussian, Singleton.
- :mod:`.engine`: MamdaniEngine (Table 2.1 inference, eq. 2.24 defuzzifier,
  rule-wise or term-wise aggregation), thesis_engine.
- :mod:`.operators`: the AND of the antecedents, the Table 2.1 implications, the eq. 2.24 defuzzifier.
- :mod:`.variables`: LinguisticVariable, Rule, and the records RuleActivations and Surface.
- :mod:`.thesis`: the jitted ``thesis_map`` the kernels call.
- :mod:`.regions`: IC1..IC12, closed forms, exact slopes and sector bounds (max_gains).
- :mod:`.plots`: membership, surface, rule-view and region figures (import it explicitly; it loads matplotlib).
"""

from scara_gym.fuzzy.engine import (
    AGGREGATIONS,
    AND_METHODS,
    ANY,
    INFERENCE_METHODS,
    LinguisticVariable,
    MamdaniEngine,
    Rule,
    RuleActivations,
    Surface,
    and_combine,
    generalized_defuzzify,
    implication,
    thesis_engine,
)
from scara_gym.fuzzy.membership import Gaussian, MembershipFunction, Ramp, Singleton, Trapezoid, Triangle
from scara_gym.fuzzy.regions import (
    REGION_DESCRIPTIONS,
    REGION_LABELS,
    MapGains,
    closed_form,
    closed_form_memberships,
    max_gains,
    region_of,
    regions,
)
from scara_gym.fuzzy.thesis import thesis_map

__all__ = [
    "AGGREGATIONS",
    "AND_METHODS",
    "ANY",
    "INFERENCE_METHODS",
    "REGION_DESCRIPTIONS",
    "REGION_LABELS",
    "Gaussian",
    "LinguisticVariable",
    "MamdaniEngine",
    "MapGains",
    "MembershipFunction",
    "Ramp",
    "Rule",
    "RuleActivations",
    "Singleton",
    "Surface",
    "Trapezoid",
    "Triangle",
    "and_combine",
    "closed_form",
    "closed_form_memberships",
    "generalized_defuzzify",
    "implication",
    "max_gains",
    "region_of",
    "regions",
    "thesis_engine",
    "thesis_map",
]
