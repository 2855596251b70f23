"""The operators of the Mamdani engine (:mod:`scara_gym.fuzzy.engine`, thesis chapter 2): the AND of a rule's
antecedent degrees, the implication of Table 2.1, and the generalised defuzzifier (2.24), with the names of the
accepted methods. The engine's module docstring gives their semantics.
"""

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scara_gym.errors import ParameterError, check_choice

AND_METHODS = ("min", "product")
INFERENCE_METHODS = ("mamdani_min", "larsen_product", "drastic_product", "bounded_product")
AGGREGATIONS = ("rule", "term")

MOM_RTOL = 1e-12
"""Relative tolerance that decides which points share the maximum for alpha = inf (mean of maximum)."""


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


__all__ = [
    "AGGREGATIONS",
    "AND_METHODS",
    "INFERENCE_METHODS",
    "MOM_RTOL",
    "and_combine",
    "generalized_defuzzify",
    "implication",
]
