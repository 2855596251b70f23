"""The thesis' two-input fuzzy map (section 4.3) as a fast jitted function.

F(x1, L1; x2, L2; H): each input has two ramp sets, mu_p(x) = clip((L + x)/(2L), 0, 1), mu_n = 1 - mu_p;
rules (n,n) -> -H, (n,p) -> 0, (p,n) -> 0, (p,p) -> +H; AND = min; output by the rule-wise weighted average
of the singletons (eq. 4.14-4.15). Near the origin F ~ (H/4)(x1/L1 + x2/L2). The general engine in
:mod:`scara_gym.fuzzy.engine` reproduces this map to 1e-12; this one is what the kernels call.
"""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, inline="always", error_model="numpy")
def thesis_map(x1: float, L1: float, x2: float, L2: float, H: float) -> float:
    """Output of the thesis fuzzy map: two ramp inputs, four rules, min inference, singleton outputs.

    Parameters
    ----------
    x1, x2 : float
        The scaled inputs [V].
    L1, L2 : float
        Their ramp half-widths [V], > 0 (not checked here: the controllers validate them).
    H : float
        The output singleton [V].

    Returns
    -------
    float
        The map's output [V], in [-H, H].
    """
    p1 = min(max((L1 + x1) / (2.0 * L1), 0.0), 1.0)
    p2 = min(max((L2 + x2) / (2.0 * L2), 0.0), 1.0)
    n1 = 1.0 - p1
    n2 = 1.0 - p2
    mu_nn = min(n1, n2)
    mu_np = min(n1, p2)
    mu_pn = min(p1, n2)
    mu_pp = min(p1, p2)
    return H * (mu_pp - mu_nn) / (mu_nn + mu_np + mu_pn + mu_pp)


__all__ = ["thesis_map"]
