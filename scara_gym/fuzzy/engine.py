"""A general Mamdani fuzzy inference engine (thesis chapter 2) with the thesis map as a special case.

Pieces, in evaluation order:

1. Fuzzification: each input ``LinguisticVariable`` maps a crisp value to one degree per named term.
2. Rule strength: a ``Rule`` names one term per input (or ``ANY`` = "any", don't care) and one term per
   output (or ``None``: the rule says nothing about that output). The antecedent degrees are combined by
   ``and_method`` = "min" or "product"; the result is the rule's firing strength w_r.
3. Implication (thesis Table 2.1) of w_r with the consequent set B_r(y):
   "mamdani_min" min(w, mu_B), "larsen_product" w * mu_B,
   "drastic_product" w where mu_B = 1, mu_B where w = 1, else 0, and
   "bounded_product" max(0, w + mu_B - 1).
   For a singleton consequent (mu_B = 1 at its point) all four give w (thesis figure 2.7).
4. Aggregation, an explicit choice (no default): "rule" keeps each rule's outcome separately and sums
   them in the defuzzifier (eq. 4.14: the thesis' rule-wise weighted average of singletons; for sets the
   "centre of sums"); "term" is the classic Mamdani max-union: for singletons the outcome at each distinct
   output point is the max over the rules that point to it, for sets O(y) = max_r O_r(y).
5. Defuzzification by the generalised defuzzifier (2.24): z = sum_k m_k^alpha y_k / sum_k m_k^alpha over
   the points k of the aggregated outcome. alpha = 1 is the centroid (weighted average), alpha = inf is
   its limit, the mean of maximum (points with m_k >= (1 - 1e-12) max m, counted with multiplicity).
   Points with m_k = 0 take no part, also for alpha = 0 (0^0 := 0), so alpha = 0 is the plain mean of the
   points that fired. Where nothing fires (sum of m is 0) the output is NaN.

Set-valued consequents are evaluated on the output grid ``numpy.linspace(lo, hi, grid_points)`` over the
output variable's ``universe = (lo, hi)``; integrals become sums over the uniform grid (the spacing
cancels), which is exact for the centroid of sets that are symmetric about a grid point and O(dy^2)
otherwise. An output's terms must be all singletons or all sets.

Evaluation is vectorised: inputs are arrays that broadcast together. NaN inputs give NaN outputs. The
jitted :func:`scara_gym.fuzzy.thesis.thesis_map` is the fast path of :func:`thesis_engine`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scara_gym.errors import ParameterError, check_choice, check_nonnegative, check_positive
from scara_gym.fuzzy.membership import MembershipFunction, Ramp, Singleton, check_membership, is_singleton

ANY = "any"
"""Antecedent entry meaning "this input does not matter for the rule"."""

AND_METHODS = ("min", "product")
INFERENCE_METHODS = ("mamdani_min", "larsen_product", "drastic_product", "bounded_product")
AGGREGATIONS = ("rule", "term")

MOM_RTOL = 1e-12
"""Relative tolerance that decides which points share the maximum for alpha = inf (mean of maximum)."""

_CHUNK_ELEMENTS = 2_000_000
"""Largest rules x grid x points block evaluated at once for set-valued outputs (memory bound)."""


# --------------------------------------------------------------------------------------------- operators
def implication(method: str, w: ArrayLike, mu_b: ArrayLike) -> NDArray[np.float64]:
    """Rule outcome of a firing strength and a consequent degree by a Table 2.1 method.

    Parameters
    ----------
    method : str
        One of :data:`INFERENCE_METHODS`.
    w : array_like
        Firing strengths in [0, 1].
    mu_b : array_like
        Consequent degrees in [0, 1] (broadcast against ``w``).

    Returns
    -------
    ndarray
        The outcome degrees, the broadcast shape.

    Raises
    ------
    ParameterError
        Naming ``inference`` if ``method`` is not one of the choices.
    """
    check_choice("inference", method, INFERENCE_METHODS)
    w_ = np.asarray(w, dtype=np.float64)
    b_ = np.asarray(mu_b, dtype=np.float64)
    if method == "mamdani_min":
        return np.minimum(w_, b_)
    if method == "larsen_product":
        return w_ * b_
    if method == "bounded_product":
        return np.maximum(0.0, w_ + b_ - 1.0)
    # drastic product: w where mu_B = 1, mu_B where w = 1, 0 where both are < 1
    return np.where(b_ == 1.0, w_, np.where(w_ == 1.0, b_, 0.0))


def and_combine(method: str, degrees: Sequence[NDArray[np.float64]], shape: tuple[int, ...]) -> NDArray:
    """AND of antecedent degrees; the empty AND (all inputs "any") is 1.

    Parameters
    ----------
    method : str
        One of :data:`AND_METHODS` (``"min"``, ``"product"``).
    degrees : sequence of ndarray
        The antecedent degrees, each broadcastable to ``shape``.
    shape : tuple of int
        The shape of the result.

    Returns
    -------
    ndarray
        The combined degrees, shape ``shape``.

    Raises
    ------
    ParameterError
        Naming ``and_method`` if ``method`` is not one of the choices.
    """
    check_choice("and_method", method, AND_METHODS)
    if not degrees:
        return np.ones(shape)
    out = np.broadcast_to(degrees[0], shape).astype(np.float64, copy=True)
    for d in degrees[1:]:
        out = np.minimum(out, d) if method == "min" else out * d
    return out


def generalized_defuzzify(m: ArrayLike, y: ArrayLike, alpha: float) -> NDArray[np.float64]:
    """Eq. (2.24) over axis 0: sum m^alpha y / sum m^alpha; alpha = inf gives the mean of maximum.

    Points with m = 0 are left out; an all-zero column gives NaN.

    Parameters
    ----------
    m : array_like
        The degrees of K points, shape (K, ...), K >= 1.
    y : array_like
        The points' positions (the output's unit): shape (K,), expanded against ``m``, or the shape of ``m``.
    alpha : float
        The exponent, >= 0, or inf for the mean of maximum (1: centroid).

    Returns
    -------
    ndarray
        The crisp outputs, shape ``m.shape[1:]``.

    Raises
    ------
    ParameterError
        If ``alpha`` is negative or NaN, or ``m`` has no points.
    """
    alpha = _check_alpha(alpha)
    m_ = np.asarray(m, dtype=np.float64)
    y_ = np.asarray(y, dtype=np.float64)
    if y_.ndim == 1 and m_.ndim > 1:
        y_ = y_.reshape(y_.shape + (1,) * (m_.ndim - 1))
    if m_.ndim == 0 or m_.shape[0] == 0:
        raise ParameterError("generalized_defuzzify needs at least one point (m must have shape (K, ...), K >= 1)")
    with np.errstate(invalid="ignore", divide="ignore"):
        if alpha == 1.0:
            wts = m_
        else:
            mx = np.max(m_, axis=0)
            if math.isinf(alpha):
                wts = np.where((m_ > 0.0) & (m_ >= mx * (1.0 - MOM_RTOL)), 1.0, 0.0)
            else:
                wts = np.where(m_ > 0.0, (m_ / mx) ** alpha, 0.0)
        den = np.sum(wts, axis=0)
        num = np.sum(wts * y_, axis=0)
        return np.where(den > 0.0, num / den, np.nan)


def _check_alpha(alpha: float) -> float:
    a = float(alpha)
    if math.isnan(a) or a < 0.0:
        raise ParameterError(f"alpha must be >= 0 (or inf for the mean of maximum), got {alpha!r}")
    return a


# ------------------------------------------------------------------------------------------- structures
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


@dataclass(frozen=True, eq=False)
class MamdaniEngine:
    """Mamdani rule base with explicit operators; see the module docstring for the semantics.

    Attributes
    ----------
    inputs, outputs : tuple of LinguisticVariable
        The input and output variables.
    rules : tuple of Rule
        The rule base.
    and_method : str
        One of :data:`AND_METHODS`.
    inference : str
        One of :data:`INFERENCE_METHODS` (Table 2.1).
    aggregation : str
        One of :data:`AGGREGATIONS` (``"rule"`` = eq. 4.14, ``"term"`` = max-union).
    alpha : float
        The defuzzifier's exponent, >= 0 or inf (eq. 2.24).
    grid_points : int
        Output grid size for set-valued outputs, >= 3 (unused for singleton outputs).

    Raises
    ------
    ParameterError
        Naming the field if a method is not one of its choices, a number is out of range, or a rule does not
        match the variables.
    """

    inputs: tuple[LinguisticVariable, ...]
    outputs: tuple[LinguisticVariable, ...]
    rules: tuple[Rule, ...]
    and_method: str
    inference: str
    aggregation: str
    alpha: float
    grid_points: int = 1001
    _rule_index: tuple[tuple[int, ...], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "outputs", tuple(self.outputs))
        object.__setattr__(self, "rules", tuple(self.rules))
        check_choice("and_method", self.and_method, AND_METHODS)
        check_choice("inference", self.inference, INFERENCE_METHODS)
        check_choice("aggregation", self.aggregation, AGGREGATIONS)
        object.__setattr__(self, "alpha", _check_alpha(self.alpha))
        if isinstance(self.grid_points, bool) or not isinstance(self.grid_points, int) or self.grid_points < 3:
            raise ParameterError(f"grid_points must be an integer >= 3, got {self.grid_points!r}")
        self._check_variables()
        if not self.rules:
            raise ParameterError("rules must hold at least one Rule")
        for k, r in enumerate(self.rules):
            self._check_rule(k, r)
        index = []
        for j, v in enumerate(self.outputs):
            idx = tuple(k for k, r in enumerate(self.rules) if r.consequent[j] is not None)
            if not idx:
                raise ParameterError(f"no rule has a consequent for output {v.name!r}")
            index.append(idx)
        object.__setattr__(self, "_rule_index", tuple(index))

    def _check_variables(self) -> None:
        """Inputs and outputs: non-empty, LinguisticVariable, unique names; each output of one term kind."""
        for kind, vs in (("inputs", self.inputs), ("outputs", self.outputs)):
            if not vs or not all(isinstance(v, LinguisticVariable) for v in vs):
                raise ParameterError(f"{kind} must be a non-empty tuple of LinguisticVariable")
        names = [v.name for v in self.inputs + self.outputs]
        if len(set(names)) != len(names):
            raise ParameterError(f"variable names must be unique, got {names}")
        for v in self.outputs:
            kinds = {is_singleton(mf) for mf in v.terms.values()}
            if len(kinds) > 1:
                raise ParameterError(f"output {v.name!r} mixes singleton and set-valued terms; use one kind")
            if not v.singleton_valued and v.universe is None:
                raise ParameterError(
                    f"output {v.name!r} has set-valued terms and needs universe=(lo, hi) for the defuzzification grid"
                )

    def _check_rule(self, k: int, r: object) -> None:
        """rules[k]: a Rule with one known term (or ANY) per input and one known term (or None) per output."""
        if not isinstance(r, Rule):
            raise ParameterError(f"rules[{k}] must be a Rule, got {r!r}")
        if len(r.antecedent) != len(self.inputs) or len(r.consequent) != len(self.outputs):
            raise ParameterError(
                f"rules[{k}] must have {len(self.inputs)} antecedent and "
                f"{len(self.outputs)} consequent entries, got {r}"
            )
        for v, t in zip(self.inputs, r.antecedent, strict=True):
            if t != ANY and t not in v.terms:
                raise ParameterError(
                    f"rules[{k}]: input {v.name!r} has no term {t!r}; accepted: {', '.join((*v.term_names, ANY))}"
                )
        for v, t in zip(self.outputs, r.consequent, strict=True):
            if t is not None and t not in v.terms:
                raise ParameterError(
                    f"rules[{k}]: output {v.name!r} has no term {t!r}; accepted: {', '.join(v.term_names)} or None"
                )

    # ------------------------------------------------------------------------------------- evaluation
    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.outputs)

    def output_grid(self, output: str) -> NDArray[np.float64]:
        """The defuzzification grid of a set-valued output.

        Parameters
        ----------
        output : str
            The output's name.

        Returns
        -------
        ndarray
            linspace(lo, hi, grid_points) over the output's span.

        Raises
        ------
        ParameterError
            If the output is singleton-valued or not one of the engine's.
        """
        v = self.outputs[self._output_index(output)]
        if v.singleton_valued:
            raise ParameterError(f"output {output!r} is singleton-valued and has no grid")
        lo, hi = v.span()
        return np.linspace(lo, hi, self.grid_points)

    def _output_index(self, output: str | None) -> int:
        if output is None:
            if len(self.outputs) != 1:
                raise ParameterError(
                    f"output must be named for a multi-output engine; accepted: {', '.join(self.output_names)}"
                )
            return 0
        check_choice("output", output, self.output_names)
        return self.output_names.index(output)

    def _broadcast(self, xs: Sequence[ArrayLike]) -> list[NDArray[np.float64]]:
        if len(xs) != len(self.inputs):
            raise ParameterError(
                f"the engine takes {len(self.inputs)} inputs ({', '.join(v.name for v in self.inputs)}), got {len(xs)}"
            )
        return list(np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in xs)))

    def _degrees(self, xs: list[NDArray[np.float64]]) -> list[dict[str, NDArray[np.float64]]]:
        return [v.fuzzify(x) for v, x in zip(self.inputs, xs, strict=True)]

    def _strengths(self, fz: list[dict[str, NDArray[np.float64]]], shape: tuple[int, ...]) -> NDArray:
        w = np.empty((len(self.rules), *shape))
        for k, r in enumerate(self.rules):
            ds = [fz[i][t] for i, t in enumerate(r.antecedent) if t != ANY]
            w[k] = and_combine(self.and_method, ds, shape)
        return w

    def firing_strengths(self, *xs: ArrayLike) -> NDArray[np.float64]:
        """Firing strength of every rule.

        Parameters
        ----------
        *xs : array_like
            One array per input, broadcast together.

        Returns
        -------
        ndarray
            Shape (n_rules, broadcast shape of the inputs).

        Raises
        ------
        ParameterError
            If the number of inputs is wrong.
        """
        b = self._broadcast(xs)
        return self._strengths(self._degrees(b), b[0].shape)

    def evaluate(self, *xs: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Crisp value of every output at the input arrays.

        Parameters
        ----------
        *xs : array_like
            One array per input, broadcast together.

        Returns
        -------
        dict of str to ndarray
            Each output's values, the broadcast shape.

        Raises
        ------
        ParameterError
            If the number of inputs is wrong.
        """
        b = self._broadcast(xs)
        shape = b[0].shape
        w = self._strengths(self._degrees(b), shape)
        return {v.name: self._defuzzify(j, w) for j, v in enumerate(self.outputs)}

    def __call__(self, *xs: ArrayLike) -> NDArray[np.float64]:
        """Crisp value of the single output (ParameterError for multi-output engines)."""
        j = self._output_index(None)
        return self.evaluate(*xs)[self.outputs[j].name]

    def _defuzzify(self, j: int, w: NDArray[np.float64]) -> NDArray[np.float64]:
        out = self.outputs[j]
        idx = self._rule_index[j]
        terms = [self.rules[k].consequent[j] for k in idx]
        wj = w[list(idx)]
        if out.singleton_valued:
            y, m = self._singleton_points(out, terms, wj)
            return generalized_defuzzify(m, y, self.alpha)
        return self._set_defuzzify(out, terms, wj)

    def _singleton_points(
        self, out: LinguisticVariable, terms: list[str | None], wj: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points (y_k) and degrees (m_k) of a singleton output after implication and aggregation."""
        pos = np.array([out.terms[t].value for t in terms])  # type: ignore[union-attr,index]
        m = implication(self.inference, wj, 1.0)
        if self.aggregation == "rule":
            return pos, m
        uniq = np.unique(pos)
        agg = np.stack([np.max(m[pos == u], axis=0) for u in uniq])
        return uniq, agg

    def _set_defuzzify(
        self, out: LinguisticVariable, terms: list[str | None], wj: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        grid = self.output_grid(out.name)
        bvals = np.stack([out.terms[t](grid) for t in terms])  # type: ignore[index]  # (R, G)
        shape = wj.shape[1:]
        flat = wj.reshape(wj.shape[0], -1)  # (R, N)
        n = flat.shape[1]
        res = np.empty(n)
        step = max(1, _CHUNK_ELEMENTS // (bvals.size or 1))
        for s in range(0, n, step):
            wc = flat[:, s : s + step]  # (R, c)
            o = implication(self.inference, wc[:, :, None], bvals[:, None, :])  # (R, c, G)
            if self.aggregation == "term":
                m = np.moveaxis(np.max(o, axis=0), -1, 0)  # (G, c)
                y = grid
            else:
                m = np.moveaxis(o, -1, 1).reshape(-1, o.shape[1])  # (R*G, c)
                y = np.tile(grid, o.shape[0])
            res[s : s + step] = generalized_defuzzify(m, y, self.alpha)
        return res.reshape(shape)

    # ---------------------------------------------------------------------------------- introspection
    def rule_outputs(
        self, x: Sequence[float], output: str | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each rule's implied outcome for ``output`` at one input point, before aggregation.

        Parameters
        ----------
        x : sequence of float
            The input point, one value per input.
        output : str or None
            The output's name (None for a single-output engine).

        Returns
        -------
        y : ndarray
            Singleton output: the positions (R_o,); set output: the grid (G,).
        m : ndarray
            The degrees, (R_o,) or (R_o, G), R_o being the rules with a consequent for that output, in rule
            order.

        Raises
        ------
        ParameterError
            If ``output`` is not one of the engine's (or None for a multi-output engine).
        """
        j = self._output_index(output)
        out = self.outputs[j]
        w = self.firing_strengths(*[float(v) for v in x])
        idx = self._rule_index[j]
        terms = [self.rules[k].consequent[j] for k in idx]
        wj = w[list(idx)]
        if out.singleton_valued:
            pos = np.array([out.terms[t].value for t in terms])  # type: ignore[union-attr,index]
            return pos, implication(self.inference, wj, 1.0)
        grid = self.output_grid(out.name)
        bvals = np.stack([out.terms[t](grid) for t in terms])  # type: ignore[index]
        return grid, implication(self.inference, wj[:, None], bvals)

    def aggregated_output(
        self, x: Sequence[float], output: str | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The aggregated outcome that the defuzzifier sees at one input point.

        Parameters
        ----------
        x : sequence of float
            The input point, one value per input.
        output : str or None
            The output's name (None for a single-output engine).

        Returns
        -------
        y : ndarray
            The points y_k.
        m : ndarray
            Their degrees m_k.

        Raises
        ------
        ParameterError
            If ``output`` is not one of the engine's (or None for a multi-output engine).
        """
        j = self._output_index(output)
        out = self.outputs[j]
        y, m = self.rule_outputs(x, out.name)
        if out.singleton_valued:
            if self.aggregation == "rule":
                return y, m
            uniq = np.unique(y)
            return uniq, np.array([np.max(m[y == u]) for u in uniq])
        if self.aggregation == "term":
            return y, np.max(m, axis=0)
        return y, np.sum(m, axis=0)

    def rule_activations(self, x: Sequence[float]) -> RuleActivations:
        """Per-rule antecedent degrees, firing strengths per rule and output, and outputs at one point.

        Parameters
        ----------
        x : sequence of float
            The input point, one value per input.

        Returns
        -------
        RuleActivations
            What the engine does there.
        """
        xs = [float(v) for v in x]
        b = self._broadcast(xs)
        fz = self._degrees(b)
        deg = np.array([[1.0 if t == ANY else float(fz[i][t]) for i, t in enumerate(r.antecedent)] for r in self.rules])
        w = self._strengths(fz, ())
        per = {}
        for j, v in enumerate(self.outputs):
            a = np.zeros(len(self.rules))
            a[list(self._rule_index[j])] = w[list(self._rule_index[j])]
            per[v.name] = a
        outs = {v.name: float(self._defuzzify(j, w)) for j, v in enumerate(self.outputs)}
        return RuleActivations(tuple(xs), deg, w.copy(), MappingProxyType(per), MappingProxyType(outs))

    def surface(self, x1_grid: ArrayLike, x2_grid: ArrayLike, output: str | None = None) -> Surface:
        """Output over a grid of a two-input engine; z[j, i] = F(x1[i], x2[j]).

        Parameters
        ----------
        x1_grid, x2_grid : array_like
            The grids of the two inputs, at least 2 points each.
        output : str or None
            The output's name (None for a single-output engine).

        Returns
        -------
        Surface
            The grids and the output over them.

        Raises
        ------
        ParameterError
            If the engine does not have two inputs, a grid is too short, or ``output`` is not accepted.
        """
        if len(self.inputs) != 2:
            raise ParameterError(f"surface needs a two-input engine, this one has {len(self.inputs)}")
        j = self._output_index(output)
        g1 = np.asarray(x1_grid, dtype=np.float64).ravel()
        g2 = np.asarray(x2_grid, dtype=np.float64).ravel()
        if g1.size < 2 or g2.size < 2:
            raise ParameterError("surface grids x1_grid and x2_grid need at least 2 points each")
        X1, X2 = np.meshgrid(g1, g2, indexing="xy")
        name = self.outputs[j].name
        return Surface(g1, g2, self.evaluate(X1, X2)[name], name)


# ---------------------------------------------------------------------------------------- thesis map
def thesis_engine(L1: float, L2: float, H: float, aggregation: str = "rule") -> MamdaniEngine:
    """The thesis map F(x1, L1; x2, L2; H) of section 4.3 built from the general pieces.

    Inputs "x1", "x2" with terms "n" (falling ramp) and "p" (rising ramp clip((L + x)/(2L), 0, 1));
    output "u" with singleton terms "negative" (-H), "zero" (0), "positive" (+H); rules (n,n)->negative,
    (n,p)->zero, (p,n)->zero, (p,p)->positive; AND = min; centroid (alpha = 1). ``aggregation`` "rule" is
    the thesis' eq. 4.14 (agrees with :func:`thesis_map` to 1e-12); "term" is the max-union variant.

    Parameters
    ----------
    L1, L2 : float
        The ramp half-widths of the inputs, > 0 (the inputs' unit, [V] in the controllers).
    H : float
        The output singleton, >= 0 (the output's unit, [V]).
    aggregation : {"rule", "term"}
        The aggregation.

    Returns
    -------
    MamdaniEngine
        The engine.

    Raises
    ------
    ParameterError
        If a half-width is not > 0, ``H`` is negative, or ``aggregation`` is not a choice.
    """
    L1 = check_positive("L1", L1)
    L2 = check_positive("L2", L2)
    H = check_nonnegative("H", H)

    def ramps(L: float) -> dict[str, MembershipFunction]:
        return {"n": Ramp.thesis_negative(L), "p": Ramp.thesis_positive(L)}

    x1 = LinguisticVariable("x1", ramps(L1), (-2.0 * L1, 2.0 * L1))
    x2 = LinguisticVariable("x2", ramps(L2), (-2.0 * L2, 2.0 * L2))
    u = LinguisticVariable("u", {"negative": Singleton(-H), "zero": Singleton(0.0), "positive": Singleton(H)})
    rules = (
        Rule(("n", "n"), ("negative",)),
        Rule(("n", "p"), ("zero",)),
        Rule(("p", "n"), ("zero",)),
        Rule(("p", "p"), ("positive",)),
    )
    return MamdaniEngine(
        (x1, x2), (u,), rules, and_method="min", inference="mamdani_min", aggregation=aggregation, alpha=1.0
    )


__all__ = [
    "AGGREGATIONS",
    "AND_METHODS",
    "ANY",
    "INFERENCE_METHODS",
    "MOM_RTOL",
    "LinguisticVariable",
    "MamdaniEngine",
    "Rule",
    "RuleActivations",
    "Surface",
    "and_combine",
    "generalized_defuzzify",
    "implication",
    "thesis_engine",
]
