"""Figures of closed-loop responses, laid out like the thesis' figure 5.4 (a)-(c), and what every figure shares.

Rows: (a) response q with the reference, (b) tracking error, (c) control signal v; one column per
controlled joint; one line per controller. Matplotlib with whatever backend is active (Agg in the CLI).
:data:`CONTROLLER_COLOURS` gives each controller family one colour in every figure of the project;
:func:`figure_problems` lists what a reader would miss in a figure (title, axis labels, legend, a readable range
on every numeric axis, marks left uncovered by the legends, numbers in labels that agree with their data).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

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
    """The colour of a controller label.

    Parameters
    ----------
    label : str
        The label (``"CDM I-PD"``, ``"thesis fuzzy I-PD"``, ``"tuned fuzzy #7"``, ``"agent"``, ...).
    index : int
        Its position among the labels shown, for a label of no known family.

    Returns
    -------
    str
        The colour: its family's from :data:`CONTROLLER_COLOURS`, else one of the others by ``index``.
    """
    low = label.lower()
    for key, family in _KEYWORDS:
        if key in low:
            return CONTROLLER_COLOURS[family]
    return _OTHER_COLOURS[index % len(_OTHER_COLOURS)]


def plain_log_ticks(ax: Axes) -> None:
    """Tick labels of a log y axis as plain numbers (0.2, 0.5, 1, 2) rather than 2 x 10^-1, with enough of them to
    read values in every decade shown (1-2-5 ticks up to about three decades, decades beyond), and at least two
    in any range: a range narrower than 1 to 2 (1.00 to 1.04, the objectives of a study near the CDM I-PD) gets
    evenly spaced ticks (1.01, 1.02, 1.03).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes with a log y axis; its locator and formatters are set.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    class _Locator(LogLocator):
        def tick_values(self, vmin: float, vmax: float) -> np.ndarray:
            lo, hi = sorted((vmin, vmax))
            decades = np.log10(hi / lo) if lo > 0 else np.inf
            self._subs = np.array([1.0, 2.0, 5.0]) if decades <= 3.2 else np.array([1.0])
            if decades < 0.7:
                self._subs = np.arange(1.0, 10.0)
            ticks = super().tick_values(vmin, vmax)
            if lo > 0 and np.count_nonzero((ticks >= lo) & (ticks <= hi)) < 2:
                even = MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
                ticks = even[even > 0]
            return ticks

    ax.yaxis.set_major_locator(_Locator(base=10.0, subs=(1.0, 2.0, 5.0), numticks=30))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def scenario_title(scenario: Scenario) -> str:
    """The scenario as the thesis names it.

    Parameters
    ----------
    scenario : Scenario
        The task.

    Returns
    -------
    str
        ``"1st link (0.8 kg load)"``, ``"both links (no load)"`` (+ the plant if not the nonlinear arm, + the
        horizon [s] if not 2 s).
    """
    links = {"1": "1st link", "2": "2nd link", "both": "both links"}[scenario.joints]
    load = "no load" if scenario.payload == 0 else f"{scenario.payload:g} kg load"
    extra = "" if scenario.plant == "nonlinear" else f", {scenario.plant} plant"
    extra += "" if abs(scenario.horizon - 2.0) < 1e-12 else f", {scenario.horizon:g} s"
    return f"{links} ({load}{extra})"


def plot_responses(results: Mapping[str, SimulationResult], title: str = "", path: str | Path | None = None) -> Figure:
    """Response, error and control signal of each labelled result; saved as PNG when ``path`` is given.

    One legend below the panels (inside a panel it would sit on a response).

    Parameters
    ----------
    results : Mapping of str to SimulationResult
        The results by controller label, at least one, all of the same scenario.
    title : str
        What is compared (controllers and scenario); empty: the controllers and the scenario.
    path : str, Path or None
        Where to write the PNG (atomically), or None.

    Returns
    -------
    matplotlib.figure.Figure
        Angle [deg], error [deg] and control signal [V] against time [s], one column per controlled joint.

    Raises
    ------
    ValueError
        If ``results`` is empty.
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
        ax_e.axhline(0.0, color="k", lw=0.5)
    handles = axes[0, 0].get_legend_handles_labels()[0]  # the reference and every controller, as in every panel
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize=8)
    fig.suptitle(fit_title(fig, title or f"{', '.join(results)}: {scenario_title(first.scenario)}"))
    if path is not None:
        save_figure(fig, path)
    return fig


def fit_title(fig: Figure, text: str, fontsize: float = 12.0) -> str:
    """A title wrapped into lines that fit the figure's width (a suptitle of a one-joint figure would run past
    both edges).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    text : str
        The title.
    fontsize : float
        Its font size [pt].

    Returns
    -------
    str
        ``text`` with line breaks.
    """
    import textwrap

    width = max(20, int(fig.get_figwidth() * 72.0 / (0.6 * fontsize)))
    return "\n".join(textwrap.wrap(text, width, break_on_hyphens=False)) or text


def figure_problems(fig: Figure, values: Mapping[str, float] | None = None) -> list[str]:
    """What a reader would miss in ``fig``, one line each (empty: nothing).

    No title; an axis without a label, or numbered without a unit; a numeric axis with fewer than two numbered
    ticks in its range (no scale to read); several series without a legend, or a labelled series left out of
    it; a legend whose box covers a plotted mark (a point, a line, a bar; lines spanning the whole panel, such
    as a reference level, may run under it); a number a label states (``(= 1)``, ``(1.01)``) that a horizontal
    or vertical line so labelled does not sit at; a title past the canvas.

    Parameters
    ----------
    fig : Figure
        The figure, drawn here on an Agg canvas.
    values : mapping of str to float, optional
        What the data says, by name: every labelled series whose label contains a name (``"CDM I-PD"``) must
        state that value where it states a number, and sit at it where it is a horizontal or vertical line
        (the report's CDM objective, say, against the history's CDM line). Agreement is within 0.5 %.

    Returns
    -------
    list of str
        The problems, each naming its panel (its title, or ``axes k``).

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
    problems += _layout_problems(fig, axes, dict(values or {}))
    return list(dict.fromkeys(problems))  # a problem that a panel and its twin both see, once


def _layout_problems(fig: Figure, axes: list[Axes], values: dict[str, float]) -> list[str]:
    """Drawn on an Agg canvas: every title inside the canvas, every numeric axis with numbered tick labels and a
    unit in its label (``[...]``), every labelled artist in a legend, no mark under a legend, the numbers of
    the labels in agreement with their lines and ``values``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    problems = _title_problems(fig, axes, canvas.get_renderer())
    panels: list[set[int]] = []
    for k, ax in enumerate(axes):
        if getattr(ax, "_colorbar", None) is not None or hasattr(ax, "get_zlabel"):
            continue
        name = ax.get_title() or f"axes {k}"
        problems += _tick_problems(ax, axes, name, "x") + _tick_problems(ax, axes, name, "y")
        problems += _legend_problems(fig, ax, axes, name)
        group = {id(a) for a in _twins(ax, axes)}
        if group not in panels:  # a twin shares its panel's marks and legends: checked once
            panels.append(group)
            problems += _covered_problems(fig, ax, axes, name, canvas.get_renderer())
        problems += _number_problems(ax, name, values)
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
    if numeric and len(numeric) < 2 and len(numeric) == len(shown):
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


AGREEMENT = 0.005
"""Relative difference [-] within which a number a label states agrees with its data (0.5 %: "1.01" names
1.0100, "1" does not)."""
_STATED = r"(?:=\s*|\()([-+\u2212]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+\u2212]?\d+)?)(?=\s*[),;]|\s*$)"


def _stated(label: str) -> list[float]:
    """The numbers a label states as values: after '=' or alone in parentheses ('CDM I-PD (= 1)', '(1.01)'),
    not a count or a name inside words ('unstable (infeasible, 17)', 'joint 1')."""
    import re

    return [float(m.group(1).replace("\u2212", "-")) for m in re.finditer(_STATED, label)]


def _agrees(stated: float, value: float) -> bool:
    return abs(stated - value) <= AGREEMENT * abs(value) or stated == value


def _level(line: object) -> tuple[str, float] | None:
    """('y', y) of a horizontal line, ('x', x) of a vertical one, None otherwise."""
    xy = np.asarray(line.get_xydata(), dtype=float)  # type: ignore[attr-defined]
    xy = xy[np.isfinite(xy).all(axis=1)] if xy.ndim == 2 else xy[:0]
    if len(xy) < 2:
        return None
    if np.ptp(xy[:, 1]) == 0 and np.ptp(xy[:, 0]) > 0:
        return "y", float(xy[0, 1])
    if np.ptp(xy[:, 0]) == 0 and np.ptp(xy[:, 1]) > 0:
        return "x", float(xy[0, 0])
    return None


def _number_problems(ax: Axes, name: str, values: dict[str, float]) -> list[str]:
    """Labels whose stated numbers disagree with the level of their line, or with ``values`` of a name they
    contain."""
    out = []
    for a in (*ax.lines, *ax.collections, *ax.patches):
        label = a.get_label()
        if not label or label.startswith("_"):
            continue
        stated = _stated(label)
        level = _level(a) if hasattr(a, "get_xydata") else None
        if level is not None and stated and not any(_agrees(s, level[1]) for s in stated):
            out.append(f"{name}: {label!r} states {stated} but its line is at {level[0]} = {level[1]:.6g}")
        for key, value in values.items():
            if key not in label:
                continue
            if stated and not any(_agrees(s, value) for s in stated):
                out.append(f"{name}: {label!r} states {stated} but {key} is {value:.6g}")
            elif level is not None and not _agrees(level[1], value):
                out.append(f"{name}: {label!r} is drawn at {level[0]} = {level[1]:.6g} but {key} is {value:.6g}")
    return out


def _covered_problems(fig: Figure, ax: Axes, axes: list[Axes], name: str, renderer: object) -> list[str]:
    """The panel's (and its twins') marks under a legend box: the panel's own legends and the figure's."""
    from matplotlib.transforms import Bbox

    group = _twins(ax, axes)
    legends = [lg for a in group if (lg := a.get_legend()) is not None] + list(fig.legends)
    out = []
    for lg in legends:
        if not lg.get_visible():
            continue
        box = Bbox.intersection(lg.get_window_extent(renderer), ax.bbox)
        if box is None or box.width <= 2 or box.height <= 2:
            continue
        box = Bbox.from_extents(box.x0 + 1, box.y0 + 1, box.x1 - 1, box.y1 - 1)  # a touching edge covers nothing
        under = [_mark_name(m) for a in group for m in _marks(a) if _covers(m, box, fig.dpi)]
        if under:
            where = "the figure's legend" if lg in fig.legends else "the legend"
            out.append(f"{name}: {where} covers plotted data ({', '.join(dict.fromkeys(under))})")
    return out


def _marks(ax: Axes) -> list[object]:
    """The visible data marks of a panel: lines (but those spanning the panel, ``axhline``/``axvline``), point
    collections, bars and other patches."""
    lines = [ln for ln in ax.lines if all(ln.get_transform().contains_branch_seperately(ax.transData))]
    return [a for a in (*lines, *ax.collections, *ax.patches) if a.get_visible()]


def _mark_name(a: object) -> str:
    label = a.get_label()  # type: ignore[attr-defined]
    return label if label and not label.startswith("_") else type(a).__name__


def _inside(pts: np.ndarray, box: object, pad: float) -> bool:
    """Whether a display point (N x 2) lies in ``box`` grown by ``pad`` [px]."""
    x0, y0, x1, y1 = box.extents  # type: ignore[attr-defined]
    return bool(
        np.any((pts[:, 0] >= x0 - pad) & (pts[:, 0] <= x1 + pad) & (pts[:, 1] >= y0 - pad) & (pts[:, 1] <= y1 + pad))
    )


def _line_covers(a: Any, box: object, dpi: float) -> bool:
    """Whether a Line2D draws a marker or a stretch of line inside ``box``."""
    from matplotlib.cbook import STEP_LOOKUP_MAP
    from matplotlib.path import Path as MPath

    xy = np.asarray(a.get_xydata(), dtype=float)
    if xy.ndim != 2 or not len(xy):
        return False
    style = a.get_drawstyle()
    if style in STEP_LOOKUP_MAP and style != "default":
        xy = np.column_stack(STEP_LOOKUP_MAP[style](xy[:, 0], xy[:, 1]))
    pts = a.get_transform().transform(xy)
    ok = np.isfinite(pts).all(axis=1)
    if a.get_marker() not in _NONE and _inside(pts[ok], box, a.get_markersize() * dpi / 144):
        return True
    if a.get_linestyle() in _NONE:
        return False
    for run in np.split(pts, np.flatnonzero(~ok)):
        run = run[np.isfinite(run).all(axis=1)]
        if (len(run) == 1 and _inside(run, box, 0.0)) or (len(run) > 1 and MPath(run).intersects_bbox(box, False)):
            return True
    return False


_NONE = (None, "None", "none", "", " ")


def _covers(a: Any, box: object, dpi: float) -> bool:
    """Whether artist ``a`` (a line, a collection, a patch) draws inside the display-space ``box``."""
    from matplotlib.collections import PathCollection, PolyCollection
    from matplotlib.lines import Line2D

    if isinstance(a, Line2D):
        return _line_covers(a, box, dpi)
    if isinstance(a, PathCollection):  # scatter: markers of area s [pt^2] at the offsets
        offsets = np.asarray(a.get_offsets(), dtype=float)
        pts = a.get_offset_transform().transform(offsets) if len(offsets) else np.zeros((0, 2))
        sizes = a.get_sizes()
        pad = float(np.sqrt(np.max(sizes)) * dpi / 144) if len(sizes) else 0.0
        return _inside(pts[np.isfinite(pts).all(axis=1)], box, pad)
    if hasattr(a, "get_paths"):
        tr, filled = a.get_transform(), isinstance(a, PolyCollection)
        return any(tr.transform_path(p).intersects_bbox(box, filled=filled) for p in a.get_paths())
    if hasattr(a, "get_path"):
        return bool(a.get_transform().transform_path(a.get_path()).intersects_bbox(box, filled=True))
    return False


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
    """Rows (controller, joint, metric values) for a set of labelled results.

    Parameters
    ----------
    results : Mapping of str to SimulationResult
        The results by controller label.
    keys : tuple of str
        The metrics of each row (kernel metric names).

    Returns
    -------
    list of dict
        One row per result and controlled joint, the metrics rounded to 6 decimals.
    """
    rows: list[dict[str, object]] = []
    for label, res in results.items():
        for joint, m in res.metrics.items():
            rows.append({"controller": label, "joint": joint, **{k: float(np.round(m[k], 6)) for k in keys}})
    return rows


__all__ = [
    "AGREEMENT",
    "CONTROLLER_COLOURS",
    "controller_colour",
    "figure_problems",
    "fit_title",
    "plain_log_ticks",
    "plot_responses",
    "response_table",
    "scenario_title",
]
