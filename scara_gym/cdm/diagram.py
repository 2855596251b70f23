"""Manabe's coefficient diagram of a polynomial (:func:`coefficient_diagram`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from scara_gym.cdm.indices import _poly, cdm_indices

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def coefficient_diagram(
    a: Sequence[float] | np.ndarray,
    ax: Axes | None = None,
    components: Mapping[str, Sequence[float]] | None = None,
    title: str | None = None,
) -> Figure:
    """Manabe's coefficient diagram: a_i on a log scale against i (highest order on the left), gamma_i and
    gamma_i* on a second log axis, tau in the title.

    Parameters
    ----------
    a : sequence of float or ndarray
        The polynomial, highest power first (degree >= 1).
    ax : matplotlib.axes.Axes or None
        Draw into it (the legend goes where it covers the fewest of the coefficients), or None: a new figure
        with the legend below the panel (inside it, the legend of the two axes' lines would sit on one of them).
    components : Mapping of str to sequence of float, or None
        Named polynomials (e.g. s Ap, Ki Bp) overlaid by |coefficient|.
    title : str or None
        The axes title (default "coefficient diagram" with tau [s]).

    Returns
    -------
    matplotlib.figure.Figure
        The (Agg) figure.

    Raises
    ------
    ParameterError
        If ``a`` is not a polynomial of degree >= 1 with finite, nonzero coefficients.
    """
    arr = _poly("a", a, min_len=2)
    ind = cdm_indices(arr)
    own = ax is None
    if ax is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure as _Figure

        fig = _Figure(figsize=(6.4, 4.8), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
    n = ind.degree
    i = np.arange(n, -1, -1)
    ax.semilogy(i, np.abs(arr), "o-", color="tab:blue", label="$a_i$")
    palette = ("tab:green", "tab:purple", "tab:brown", "tab:gray", "tab:olive", "tab:cyan")
    for k, (name, p) in enumerate((components or {}).items()):
        c = _poly(name, p)
        ax.semilogy(
            np.arange(c.size - 1, -1, -1)[c != 0], np.abs(c[c != 0]), "x:", color=palette[k % len(palette)], label=name
        )
    ax.set_xlabel("order $i$ [-]")
    ax.set_ylabel("coefficient $a_i$ [-]")
    ax.set_xticks(np.arange(n + 1))
    ax.set_xlim(n + 0.3, -0.3)
    ax.grid(True, which="both", alpha=0.3)
    ax2 = ax.twinx()
    gi = np.arange(1, n)
    if gi.size:
        ax2.semilogy(gi, ind.gammas, "s-", color="tab:red", label=r"$\gamma_i$")
        ax2.semilogy(gi, ind.gamma_limits, "v--", color="tab:orange", label=r"$\gamma_i^*$")
        ax2.set_ylabel(r"stability index $\gamma_i$, limit $\gamma_i^*$ [-]")
        from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

        ax2.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax2.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))
        ax2.yaxis.set_minor_formatter(NullFormatter())
    ax2.set_xlim(n + 0.3, -0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    if own:
        ax.figure.legend(h1 + h2, l1 + l2, loc="outside lower center", ncol=min(len(h1 + h2), 3), fontsize="small")
    else:
        ax.legend(h1 + h2, l1 + l2, loc="best", fontsize="small")
    ax.set_title(title or rf"coefficient diagram, $\tau$ = {ind.tau:.4g} s")
    return ax.figure  # type: ignore[return-value]


__all__ = [
    "coefficient_diagram",
]
