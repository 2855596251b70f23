"""The data of a Mamdani engine (:mod:`scara_gym.fuzzy.engine`): its linguistic variables and rules, and the
records its introspection returns (:class:`RuleActivations`, MATLAB's ruleview; :class:`Surface`, gensurf).
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scara_gym.errors import ParameterError
from scara_gym.fuzzy.membership import MembershipFunction, check_membership, is_singleton

ANY = "any"
"""Antecedent entry meaning "this input does not matter for the rule"."""


@dataclass(frozen=True, eq=False)
class LinguisticVariable:
    """A named variable with named terms (membership functions).

    Attributes
    ----------
    name : str
        The variable's name, non-empty.
    terms : Mapping of str to MembershipFunction
        At least one term, by name (non-empty, not ``ANY``).
    universe : (float, float) or None
        (lo, hi), hi > lo: the range shown in plots and, for an output with set-valued terms, the
        defuzzification grid's span (None: the union of the terms' extents).

    Raises
    ------
    ParameterError
        If the name, a term name, a term's membership function or the universe is not accepted.
    """

    name: str
    terms: Mapping[str, MembershipFunction]
    universe: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"LinguisticVariable.name must be a non-empty string, got {self.name!r}")
        terms = dict(self.terms)
        if not terms:
            raise ParameterError(f"LinguisticVariable.terms of {self.name!r} must name at least one term")
        for t, mf in terms.items():
            if not isinstance(t, str) or not t or t == ANY:
                raise ParameterError(
                    f"term names of {self.name!r} must be non-empty strings other than {ANY!r}, got {t!r}"
                )
            check_membership(f"{self.name}.terms[{t!r}]", mf)
        object.__setattr__(self, "terms", MappingProxyType(terms))
        if self.universe is not None:
            lo, hi = (float(v) for v in self.universe)
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                raise ParameterError(
                    f"LinguisticVariable.universe of {self.name!r} must be finite (lo, hi) "
                    f"with hi > lo, got {self.universe!r}"
                )
            object.__setattr__(self, "universe", (lo, hi))

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(self.terms)

    @property
    def singleton_valued(self) -> bool:
        """True when every term is a Singleton (point-mass consequents)."""
        return all(is_singleton(mf) for mf in self.terms.values())

    def span(self) -> tuple[float, float]:
        """The variable's range for plots.

        Returns
        -------
        (float, float)
            ``universe`` if given, else the union of the terms' extents.
        """
        if self.universe is not None:
            return self.universe
        ext = [mf.extent() for mf in self.terms.values()]
        return (min(e[0] for e in ext), max(e[1] for e in ext))

    def fuzzify(self, x: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Degree of every term at crisp value(s).

        Parameters
        ----------
        x : float or array_like
            The crisp value(s).

        Returns
        -------
        dict of str to ndarray
            Each term's degrees, the shape of ``x``.
        """
        return {t: np.asarray(mf(x), dtype=np.float64) for t, mf in self.terms.items()}


@dataclass(frozen=True)
class Rule:
    """IF input_1 is antecedent[0] AND ... THEN output_1 is consequent[0], ... (eq. 2.24 form).

    Attributes
    ----------
    antecedent : tuple of str
        One term name (or ``ANY``) per engine input, in input order.
    consequent : tuple of (str or None)
        One term name (or None: no statement) per output, in output order.
    """

    antecedent: tuple[str, ...]
    consequent: tuple[str | None, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "antecedent", tuple(self.antecedent))
        object.__setattr__(self, "consequent", tuple(self.consequent))


@dataclass(frozen=True)
class RuleActivations:
    """What the engine does at one input point (MATLAB ruleview): per-rule degrees and outputs.

    Attributes
    ----------
    x : tuple of float
        The input point.
    degrees : ndarray
        (rules, inputs): rule r's antecedent degree for input i (1.0 for "any").
    strength : ndarray
        (rules,): the AND of a row (firing strength).
    per_output : Mapping of str to ndarray
        The strength with which rule r acts on each output (0 where the rule has no consequent for it).
    outputs : Mapping of str to float
        The crisp outputs.
    """

    x: tuple[float, ...]
    degrees: NDArray[np.float64]
    strength: NDArray[np.float64]
    per_output: Mapping[str, NDArray[np.float64]]
    outputs: Mapping[str, float]


@dataclass(frozen=True)
class Surface:
    """Control surface of a two-input map (MATLAB gensurf): z[j, i] = F(x1[i], x2[j]).

    Attributes
    ----------
    x1, x2 : ndarray
        The grids of the two inputs.
    z : ndarray
        The output, shape (len(x2), len(x1)).
    output : str
        The output's name.
    """

    x1: NDArray[np.float64]
    x2: NDArray[np.float64]
    z: NDArray[np.float64]
    output: str


__all__ = [
    "ANY",
    "LinguisticVariable",
    "Rule",
    "RuleActivations",
    "Surface",
]
