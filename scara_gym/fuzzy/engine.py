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

The operators (steps 2, 3 and 5) are in :mod:`scara_gym.fuzzy.operators`, the variables, rules and the records
of the introspection in :mod:`scara_gym.fuzzy.variables`; their names are re-exported here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scara_gym.errors import ParameterError, check_choice, check_nonnegative, check_positive
from scara_gym.fuzzy.membership import MembershipFunction, Ramp, Singleton, is_singleton
from scara_gym.fuzzy.operators import (
    AGGREGATIONS,
    AND_METHODS,
    INFERENCE_METHODS,
    _check_alpha,
    and_combine,
    generalized_defuzzify,
    implication,
)
from scara_gym.fuzzy.operators import MOM_RTOL as MOM_RTOL
from scara_gym.fuzzy.variables import (
    ANY,
    LinguisticVariable,
    Rule,
    RuleActivations,
    Surface,
)

_CHUNK_ELEMENTS = 2_000_000
"""Largest rules x grid x points block evaluated at once for set-valued outputs (memory bound)."""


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
        """The aggregated outcome that the defuzzifier sees at one input point (errors as :meth:`rule_outputs`).

        Parameters
        ----------
        x, output
            As :meth:`rule_outputs`.

        Returns
        -------
        y : ndarray
            The points y_k.
        m : ndarray
            Their degrees m_k.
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
    "MamdaniEngine",
    "thesis_engine",
]
