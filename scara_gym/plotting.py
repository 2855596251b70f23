"""Figures of closed-loop responses, laid out like the thesis' figure 5.4 (a)-(c), and what every figure shares.

Rows: (a) response q with the reference, (b) tracking error, (c) control signal v; one column per
controlled joint; one line per controller. Matplotlib with whatever backend is active (Agg in the CLI).
:data:`CONTROLLER_COLOURS` gives each controller family one colour in every figure of the project;
:func:`figure_problems` lists what a reader would miss in a figure (title, axis labels, legend).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scara_gym.files import save_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from scara_gym.kernel import Scenario, SimulationResult

CONTROLLER_COLOURS: dict[str, str] = {
    "CDM I-PD": "#1f77b4",
    "thesis fuzzy": "#ff7f0e",
    "tuned": "#2ca02c",
    "agent": "#d62728",
}
"""One colour per controller family (matched by :func:`controller_colour`), the same in every figure."""
_OTHER_COLOURS = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
_KEYWORDS = (
    ("cdm", "CDM I-PD"),
    ("i-pd (linear)", "CDM I-PD"),
    ("thesis", "thesis fuzzy"),
    ("tuned", "tuned"),
    ("optuna", "tuned"),
    ("agent", "agent"),
)


def controller_colour(label: str, index: int = 0) -> str:
    """The colour of a controller label ('CDM I-PD', 'thesis fuzzy I-PD', 'tuned fuzzy #7', 'agent', ...)."""
    low = label.lower()
    for key, family in _KEYWORDS:
        if key in low:
            return CONTROLLER_COLOURS[family]
    return _OTHER_COLOURS[index % len(_OTHER_COLOURS)]


def plain_log_ticks(ax: Axes) -> None:
    """Tick labels of a log y axis as plain numbers (0.2, 0.5, 1, 2) rather than 2 x 10^-1, with enough of them to
    read values in every decade shown (1-2-5 ticks up to about three decades, decades beyond)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    class _Locator(LogLocator):
        def tick_values(self, vmin: float, vmax: float) -> np.ndarray:
            lo, hi = sorted((vmin, vmax))
            decades = np.log10(hi / lo) if lo > 0 else np.inf
            self._subs = np.array([1.0, 2.0, 5.0]) if decades <= 3.2 else np.array([1.0])
            if decades < 0.7:
                self._subs = np.arange(1.0, 10.0)
            return super().tick_values(vmin, vmax)

    ax.yaxis.set_major_locator(_Locator(base=10.0, subs=(1.0, 2.0, 5.0), numticks=30))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def scenario_title(scenario: Scenario) -> str:
    """The scenario as the thesis names it: '1st link (0.8 kg load)', 'both links (no load)' (+ plant if not
    the nonlinear arm, + horizon if not 2 s)."""
    links = {"1": "1st link", "2": "2nd link", "both": "both links"}[scenario.joints]
    load = "no load" if scenario.payload == 0 else f"{scenario.payload:g} kg load"
    extra = "" if scenario.plant == "nonlinear" else f", {scenario.plant} plant"
    extra += "" if abs(scenario.horizon - 2.0) < 1e-12 else f", {scenario.horizon:g} s"
    return f"{links} ({load}{extra})"


def plot_responses(results: Mapping[str, SimulationResult], title: str = "", path: str | Path | None = None) -> Figure:
    """Response, error and control signal of each labelled result; saved as PNG when ``path`` is given.

    ``title`` says what is compared (controllers and scenario); without one the figure is titled with the
    controllers and the scenario.
    """
    from matplotlib.figure import Figure  # here: the tables that share this module's colours load no matplotlib

    if not results:
        raise ValueError("results must hold at least one simulation")
    first = next(iter(results.values()))
    joints = [j for j in range(2) if first.scenario.controlled[j]]
    fig = Figure(figsize=(5.2 * len(joints), 8.6), layout="constrained")
    axes = fig.subplots(3, len(joints), squeeze=False, sharex=True)
    links = ("1st link", "2nd link")
    for c, j in enumerate(joints):
        ax_q, ax_e, ax_v = axes[:, c]
        ax_q.plot(first.t, first.ref[:, j], "k--", lw=1.0, label="reference")
        for i, (label, res) in enumerate(results.items()):
            colour = controller_colour(label, i)
            ax_q.plot(res.t, res.q[:, j], lw=1.2, color=colour, label=label)
            ax_e.plot(res.t, res.e[:, j], lw=1.2, color=colour, label=label)
            ax_v.plot(res.t, res.v[:, j], lw=0.9, color=colour, label=label)
        ax_q.set_title(f"{links[j]}: (a) response")
        ax_e.set_title(f"{links[j]}: (b) tracking error")
        ax_v.set_title(f"{links[j]}: (c) control signal")
        ax_q.set_ylabel("angle [deg]")
        ax_e.set_ylabel("error [deg]")
        ax_v.set_ylabel("control signal [V]")
        for ax in (ax_q, ax_e, ax_v):
            ax.set_xlabel("time [s]")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=7)
        ax_e.axhline(0.0, color="k", lw=0.5)
    fig.suptitle(fit_title(fig, title or f"{', '.join(results)}: {scenario_title(first.scenario)}"))
    if path is not None:
        save_figure(fig, path)
    return fig


def fit_title(fig: Figure, text: str, fontsize: float = 12.0) -> str:
    """``text`` wrapped into lines that fit the figure's width at ``fontsize`` [pt] (a suptitle of a one-joint
    figure would run past both edges)."""
    import textwrap

    width = max(20, int(fig.get_figwidth() * 72.0 / (0.6 * fontsize)))
    return "\n".join(textwrap.wrap(text, width, break_on_hyphens=False)) or text


def figure_problems(fig: Figure) -> list[str]:
    """What a reader would miss: no title, an axis without a label, several lines without a legend.

    A figure title (suptitle) or a title on every panel counts as the title; colour bars are checked for a
    label; hidden axes are skipped.
    """
    problems: list[str] = []
    axes = [ax for ax in fig.get_axes() if ax.get_visible() and ax.axison]
    sup = fig._suptitle.get_text() if fig._suptitle is not None else ""
    if not sup and not all(
        _any_of(_twins(ax, axes), lambda a: a.get_title() or a.get_title(loc="left")) for ax in axes
    ):
        problems.append("no title")
    for k, ax in enumerate(axes):
        problems += _axes_problems(fig, ax, ax.get_title() or f"axes {k}", _twins(ax, axes))
    problems += _layout_problems(fig, axes)
    return problems


def _layout_problems(fig: Figure, axes: list[Axes]) -> list[str]:
    """Drawn on an Agg canvas: every title inside the canvas, every numeric axis with numbered tick labels and a
    unit in its label (``[...]``), every labelled artist in a legend."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    problems = _title_problems(fig, axes, canvas.get_renderer())
    for k, ax in enumerate(axes):
        if getattr(ax, "_colorbar", None) is not None or hasattr(ax, "get_zlabel"):
            continue
        name = ax.get_title() or f"axes {k}"
        problems += _tick_problems(ax, axes, name, "x") + _tick_problems(ax, axes, name, "y")
        problems += _legend_problems(fig, ax, axes, name)
    return problems


def _title_problems(fig: Figure, axes: list[Axes], renderer: object) -> list[str]:
    """Titles (the figure's and the panels') that run past the canvas."""
    W, H = fig.bbox.width, fig.bbox.height
    texts = [fig._suptitle] if fig._suptitle is not None else []
    texts += [ax.title for ax in axes] + [getattr(ax, f"_{loc}_title") for ax in axes for loc in ("left", "right")]
    out = []
    for t in texts:
        if t is None or not t.get_text() or not t.get_visible():
            continue
        bb = t.get_window_extent(renderer)
        if bb.x0 < -0.5 or bb.x1 > W + 0.5 or bb.y0 < -0.5 or bb.y1 > H + 0.5:
            out.append(f"title {t.get_text()[:40]!r} does not fit the canvas")
    return out


def _tick_problems(ax: Axes, axes: list[Axes], name: str, which: str) -> list[str]:
    """An axis without tick labels, numbered at one point only, or numbered without a unit in its label."""
    import re

    axis, label = (ax.xaxis, ax.get_xlabel()) if which == "x" else (ax.yaxis, ax.get_ylabel())
    lo, hi = sorted(ax.get_xlim() if which == "x" else ax.get_ylim())
    tol = 1e-9 * abs(hi - lo)
    shown = [
        t.get_text()
        for t in axis.get_ticklabels(which="both")
        if t.get_visible() and t.get_text().strip() and lo - tol <= _tick_pos(t, which) <= hi + tol
    ]
    if not shown:
        siblings = (ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()).get_siblings(ax)
        if any(s is not ax and s in axes for s in siblings) or not axis.get_visible() or not len(axis.get_ticklocs()):
            return []  # numbered on a shared sibling, or a text strip without ticks on purpose
        return [f"{name}: {which} axis without tick labels"]
    number = re.compile(r"[-+\u2212]?(\d+\.?\d*|\.\d+)([eE][-+\u2212]?\d+)?(\s*%)?")
    numeric = [x for x in shown if number.fullmatch(x.strip().replace("$", "")) or "times" in x or "^" in x]
    out = []
    if numeric and len(numeric) < 2 and len(shown) < 3:
        out.append(f"{name}: {which} axis numbered only {numeric} (no range to read)")
    if numeric and len(numeric) == len(shown) and label and not _has_unit(label):
        out.append(f"{name}: {which} axis label {label!r} without a unit in [...]")
    return out


def _legend_problems(fig: Figure, ax: Axes, axes: list[Axes], name: str) -> list[str]:
    """Labelled artists of a panel with a legend that the legend leaves out."""
    texts = {t.get_text() for a in _twins(ax, axes) if a.get_legend() for t in a.get_legend().get_texts()}
    texts |= {t.get_text() for lg in fig.legends for t in lg.get_texts()}
    if not texts:
        return []
    return [
        f"{name}: {a.get_label()!r} is not in the legend"
        for a in (*ax.lines, *ax.collections, *ax.patches)
        if a.get_label() and not a.get_label().startswith("_") and a.get_label() not in texts
    ]


def _has_unit(label: str) -> bool:
    """A unit in brackets ([deg], [V], [-]), or a count (trial number, episode), which has none."""
    import re

    return bool(re.search(r"\[.*\]", label)) or any(w in label for w in ("number", "count", "episode", "step"))


def _tick_pos(t: object, which: str) -> float:
    x, y = t.get_position()  # type: ignore[attr-defined]
    return float(x if which == "x" else y)


def _twins(ax: Axes, axes: list[Axes]) -> list[Axes]:
    """``ax`` and the twinx/twiny axes of ``axes`` drawn over it."""
    bounds = ax.get_position().bounds
    shared = {*ax.get_shared_x_axes().get_siblings(ax), *ax.get_shared_y_axes().get_siblings(ax)}
    return [ax, *(s for s in axes if s is not ax and s in shared and s.get_position().bounds == bounds)]


def _any_of(group: list[Axes], get: Callable[[Axes], object]) -> bool:
    return any(get(a) for a in group)


def _axes_problems(fig: Figure, ax: Axes, name: str, group: list[Axes]) -> list[str]:
    """Missing axis labels and legend of one panel (``group``: it and its twins; a colour bar: its label)."""
    if getattr(ax, "_colorbar", None) is not None:
        return [] if ax.get_ylabel() or ax.get_xlabel() else [f"{name}: colour bar without a label"]
    problems = []
    if not _any_of(group, lambda a: a.get_xlabel()):
        problems.append(f"{name}: x axis without a label")
    if not ax.get_ylabel():
        problems.append(f"{name}: y axis without a label")
    if hasattr(ax, "get_zlabel") and not ax.get_zlabel():
        problems.append(f"{name}: z axis without a label")
    labelled = [a for a in (*ax.lines, *ax.collections) if a.get_label() and not a.get_label().startswith("_")]
    if len(labelled) >= 2 and not _any_of(group, lambda a: a.get_legend()) and not fig.legends:
        problems.append(f"{name}: {len(labelled)} labelled series without a legend")
    return problems


def response_table(results: Mapping[str, SimulationResult], keys: tuple[str, ...]) -> list[dict[str, object]]:
    """Rows (controller, joint, metric values) for a set of labelled results."""
    rows: list[dict[str, object]] = []
    for label, res in results.items():
        for joint, m in res.metrics.items():
            rows.append({"controller": label, "joint": joint, **{k: float(np.round(m[k], 6)) for k in keys}})
    return rows


__all__ = [
    "CONTROLLER_COLOURS",
    "controller_colour",
    "figure_problems",
    "fit_title",
    "plain_log_ticks",
    "plot_responses",
    "response_table",
    "scenario_title",
]
