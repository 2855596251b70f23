"""Figures for fuzzy engines, like MATLAB's plotmf / gensurf / ruleview, plus the IC region map.

Every function builds a ``matplotlib.figure.Figure`` without pyplot (no global state, Agg rendering),
writes it to ``path`` as PNG when a path is given, and returns the Figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from os import PathLike

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from scara_gym.errors import ParameterError, check_choice, check_positive
from scara_gym.files import save_figure
from scara_gym.fuzzy.engine import ANY, LinguisticVariable, MamdaniEngine
from scara_gym.fuzzy.membership import Singleton
from scara_gym.fuzzy.regions import REGION_LABELS, regions

PathArg = str | PathLike[str] | None


def _save(fig: Figure, path: PathArg) -> Figure:
    if path is not None:
        save_figure(fig, path, fmt="png")
    return fig


def _draw_variable(ax: Axes, var: LinguisticVariable, n_points: int) -> None:
    lo, hi = var.span()
    xs = np.linspace(lo, hi, n_points)
    for t, mf in var.terms.items():
        if isinstance(mf, Singleton):
            ax.vlines(mf.value, 0.0, 1.0, lw=2)
            ax.text(mf.value, 1.03, t, ha="center", va="bottom", fontsize=8)
        else:
            (line,) = ax.plot(xs, mf(xs), lw=1.5)
            k = int(np.argmax(mf(xs)))
            ax.text(xs[k], 1.03, t, ha="center", va="bottom", fontsize=8, color=line.get_color())
    ax.set_ylim(-0.02, 1.15)
    ax.set_xlabel(var.name)
    ax.set_ylabel("membership degree [-]")
    ax.grid(alpha=0.3)


def plot_membership(
    variables: LinguisticVariable | Sequence[LinguisticVariable] | MamdaniEngine,
    path: PathArg = None,
    n_points: int = 801,
    title: str | None = None,
) -> Figure:
    """Membership functions of one variable, several, or all of an engine's inputs and outputs (plotmf);
    one panel per variable, titled with its name.

    Parameters
    ----------
    variables : LinguisticVariable, sequence of LinguisticVariable, or MamdaniEngine
        The variables (an engine: its inputs and outputs).
    path : str, Path or None
        Where to write the figure as PNG (None: not written; an existing file is replaced atomically).
    n_points : int
        Points per curve.
    title : str or None
        A title for the whole figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, one panel per variable.

    Raises
    ------
    ParameterError
        If there is no variable.
    """
    if isinstance(variables, MamdaniEngine):
        vs = list(variables.inputs + variables.outputs)
    elif isinstance(variables, LinguisticVariable):
        vs = [variables]
    else:
        vs = list(variables)
    if not vs:
        raise ParameterError("plot_membership needs at least one variable")
    fig = Figure(figsize=(5.0, 2.4 * len(vs)), layout="constrained")
    for i, v in enumerate(vs):
        ax = fig.add_subplot(len(vs), 1, i + 1)
        _draw_variable(ax, v, n_points)
        ax.set_title(f"membership functions of {v.name}", fontsize=9)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_surface(
    engine: MamdaniEngine,
    x1_grid: ArrayLike,
    x2_grid: ArrayLike,
    path: PathArg = None,
    kind: str = "3d",
    output: str | None = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    unit: str = "V",
) -> Figure:
    """Control surface of a two-input engine (gensurf) as a 3-D surface ("3d") or filled contours ("contour").

    Parameters
    ----------
    engine : MamdaniEngine
        A two-input engine.
    x1_grid, x2_grid : array_like
        The grids of the two inputs, at least 2 points each.
    path
        As :func:`plot_membership`.
    kind : {"3d", "contour"}
        A 3-D surface or filled contours.
    output : str or None
        The output's name (None for a single-output engine).
    labels : sequence of str or None
        The axis labels (x1, x2, output); default the variables' names with ``unit``.
    title : str or None
        Default ``"control surface <output> = F(<x1>, <x2>)"``.
    unit : str
        The unit of the default labels (the thesis maps work in volts: scaled inputs K1 e, K2 De or K3 y,
        K4 Dy and the output increment, all [V]).

    Returns
    -------
    matplotlib.figure.Figure
        The figure: the surface or the contours.

    Raises
    ------
    ParameterError
        If ``kind`` is not a choice, ``labels`` is not three strings, or the engine or grids do not fit.
    """
    check_choice("kind", kind, ("3d", "contour"))
    s = engine.surface(x1_grid, x2_grid, output)
    names = (engine.inputs[0].name, engine.inputs[1].name, s.output)
    lab = tuple(labels) if labels is not None else tuple(f"{n} [{unit}]" if unit else n for n in names)
    if len(lab) != 3:
        raise ParameterError(f"labels must be three strings (x1, x2, output); got {labels!r}")
    X1, X2 = np.meshgrid(s.x1, s.x2, indexing="xy")
    fig = Figure(figsize=(6.0, 4.8), layout="constrained")
    if kind == "3d":
        ax = fig.add_subplot(projection="3d")
        ax.plot_surface(X1, X2, s.z, cmap="viridis", linewidth=0, antialiased=True)
        ax.set_zlabel(lab[2])
    else:
        ax = fig.add_subplot()
        cs = ax.contourf(X1, X2, s.z, levels=21, cmap="viridis")
        ax.contour(X1, X2, s.z, levels=11, colors="k", linewidths=0.4)
        fig.colorbar(cs, ax=ax, label=lab[2])
    ax.set_xlabel(lab[0])
    ax.set_ylabel(lab[1])
    ax.set_title(title or f"control surface {names[2]} = F({names[0]}, {names[1]})")
    return _save(fig, path)


def _antecedent_cell(ax: Axes, var: LinguisticVariable, term: str, degree: float, x: float, n_points: int) -> None:
    """One antecedent of the rule view: the term's membership shaded up to its degree, the input as a red line."""
    lo, hi = var.span()
    xs = np.linspace(lo, hi, n_points)
    if term != ANY:
        mu = var.terms[term](xs)
        ax.plot(xs, mu, lw=1)
        ax.fill_between(xs, np.minimum(mu, degree), alpha=0.5)
    ax.axvline(x, color="r", lw=0.8)
    ax.set_ylim(0, 1.05)
    ax.set_yticks([])


def _consequent_cell(ax: Axes, out: LinguisticVariable, term: str, y: np.ndarray, m: np.ndarray) -> None:
    """One rule's implied outcome: a spike of height m at y (singleton output) or the clipped set m(y)."""
    if out.singleton_valued:
        ax.vlines(y, 0.0, m, lw=3)
        lo, hi = out.span()
        ax.set_xlim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
    else:
        ax.plot(y, out.terms[term](y), lw=0.8, color="0.5")
        ax.fill_between(y, m, alpha=0.6)


def plot_rule_view(
    engine: MamdaniEngine, x: Sequence[float], path: PathArg = None, output: str | None = None, n_points: int = 401
) -> Figure:
    """Rule view at one input point (ruleview): one row per rule, antecedents shaded to their degree, the
    rule's implied outcome, and a last row with the aggregated outcome and the crisp output.

    Parameters
    ----------
    engine : MamdaniEngine
        The engine.
    x : sequence of float
        The input point, one value per input.
    path
        As :func:`plot_membership`.
    output : str or None
        The output's name (None for a single-output engine).
    n_points : int
        Points per curve, > 0.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, a row per rule and the aggregated row.

    Raises
    ------
    ParameterError
        If ``n_points`` is not > 0 or ``output`` is not one of the engine's.
    """
    n_points = int(check_positive("n_points", n_points))
    act = engine.rule_activations(x)
    j = engine.output_names.index(output) if output is not None else 0
    out = engine.outputs[j]
    y, m = engine.rule_outputs(x, out.name)
    ya, ma = engine.aggregated_output(x, out.name)
    crisp = act.outputs[out.name]
    n_in, n_r = len(engine.inputs), len(engine.rules)
    fig = Figure(figsize=(2.2 * (n_in + 1), 1.1 * (n_r + 1) + 0.6), layout="constrained")
    grid = fig.add_gridspec(n_r + 1, n_in + 1)
    rows_with_output = [k for k, r in enumerate(engine.rules) if r.consequent[j] is not None]
    for k, rule in enumerate(engine.rules):
        for i, (var, t) in enumerate(zip(engine.inputs, rule.antecedent, strict=True)):
            ax = fig.add_subplot(grid[k, i])
            _antecedent_cell(ax, var, t, float(act.degrees[k, i]), float(act.x[i]), n_points)
            if k < n_r - 1:
                ax.set_xticks([])
            else:
                ax.set_xlabel(var.name, fontsize=8)
            if i == 0:
                ax.set_ylabel(f"R{k + 1}", rotation=0, labelpad=12, fontsize=8)
        ax = fig.add_subplot(grid[k, n_in])
        if k in rows_with_output:
            row = rows_with_output.index(k)
            term = rule.consequent[j]
            assert term is not None
            _consequent_cell(ax, out, term, y[row] if out.singleton_valued else y, m[row])
            ax.set_title(f"{term}  w={act.per_output[out.name][k]:.3g}", fontsize=7)
        ax.set_ylim(0, 1.05)
        ax.set_xticks([])
        ax.set_yticks([])
    ax = fig.add_subplot(grid[n_r, n_in])
    if out.singleton_valued:
        ax.vlines(ya, 0.0, ma, lw=3)
    else:
        ax.fill_between(ya, ma, alpha=0.6)
    ax.axvline(crisp, color="r", lw=1.2)
    ax.set_xlabel(f"{out.name} = {crisp:.4g}", fontsize=8)
    ax.set_yticks([])
    fig.suptitle(
        f"rule view at ({', '.join(f'{v:.4g}' for v in x)}): {n_r} rules, {out.name} = {crisp:.4g}", fontsize=9
    )
    return _save(fig, path)


def plot_regions(L1: float, L2: float, path: PathArg = None, span: float = 2.0, n_points: int = 401) -> Figure:
    """Map of the regions IC1..IC12 of the thesis map over |x_i| <= span * L_i (stands in for figs 4.8-4.9).

    Parameters
    ----------
    L1, L2 : float
        The ramp half-widths [V], > 0.
    path
        As :func:`plot_membership`.
    span : float
        The plotted half-range in half-widths, > 0.
    n_points : int
        Grid points per axis.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, the map of the regions.

    Raises
    ------
    ParameterError
        If a half-width or ``span`` is not > 0.
    """
    L1 = check_positive("L1", L1)
    L2 = check_positive("L2", L2)
    span = check_positive("span", span)
    g1 = np.linspace(-span * L1, span * L1, n_points)
    g2 = np.linspace(-span * L2, span * L2, n_points)
    X1, X2 = np.meshgrid(g1, g2, indexing="xy")
    lab = regions(X1, L1, X2, L2)
    fig = Figure(figsize=(5.5, 5.0), layout="constrained")
    ax = fig.add_subplot()
    cmap = ListedColormap(colormaps["tab20"].colors[:12])
    ax.pcolormesh(X1, X2, lab, cmap=cmap, vmin=0.5, vmax=12.5, shading="auto", alpha=0.45)
    for k in REGION_LABELS:
        sel = lab == k
        ax.text(float(X1[sel].mean()), float(X2[sel].mean()), f"IC{k}", ha="center", va="center", fontsize=9)
    ax.set_xlabel("x1 (e.g. K1 e) [V]")
    ax.set_ylabel("x2 (e.g. K2 De) [V]")
    ax.set_title(f"regions of the thesis map, L1 = {L1:g}, L2 = {L2:g}")
    return _save(fig, path)


__all__ = ["PathArg", "plot_membership", "plot_regions", "plot_rule_view", "plot_surface"]
