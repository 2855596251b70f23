"""The figures of a study report: responses per scenario, the optimisation history, the constants' importances
and the Pareto plot (``responses_<scenario>.png``, ``history.png``, ``importances.png``, ``pareto.png``).
"""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import TrialState

from scara_gym.plotting import controller_colour, fit_title, plain_log_ticks
from scara_gym.tuning.comparison import Comparison, baseline_entries
from scara_gym.tuning.io import save_figure
from scara_gym.tuning.objectives import Problem
from scara_gym.tuning.trials import _non_dominated, is_feasible


def _optuna_figure(
    plot: Any, path: Path, title: str, xlabel: str | None = None, ylabel: str | None = None, **kwargs: Any
) -> None:
    """Draw one of Optuna's matplotlib plots, retitle and relabel it in the project's words, save it.

    Optuna switches the global style to ggplot; the rc context keeps that from leaking into later figures.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    with matplotlib.rc_context():
        ax = plot(**kwargs)
        fig = ax.figure if not isinstance(ax, np.ndarray) else ax.ravel()[0].figure
        ax0 = ax if not isinstance(ax, np.ndarray) else ax.ravel()[0]
        for loc in ("left", "right"):
            ax0.set_title("", loc=loc)  # Optuna's own ('Hyperparameter Importances', ...)
        ax0.set_title(title)
        ax0.set_yticks(ax0.get_yticks(), [_constant_label(t.get_text()) for t in ax0.get_yticklabels()])
        if xlabel is not None:
            ax0.set_xlabel(xlabel)
        if ylabel is not None:
            ax0.set_ylabel(ylabel)
        fig.set_size_inches(8, 5)
        fig.tight_layout()
        save_figure(fig, path)
        plt.close("all")


def _constant_label(name: str) -> str:
    """'j1_L_e' (a search-space name) -> 'joint 1 L_e'; anything else unchanged."""
    if len(name) > 3 and name[0] == "j" and name[1] in "12" and name[2] == "_":
        return f"joint {name[1]} {name[3:]}"
    return name


def _history_figure(study: optuna.Study, problem: Problem, path: Path, cdm: float) -> None:
    """Objective of every feasible trial (log scale) with the best so far and the CDM I-PD's value ``cdm`` (its
    objective, 1 + tv-weight, or its tracking, 1, in a Pareto study: the comparison table's number); infeasible
    trials (a constraint violated, or a diverged episode, whose value sits at the bound) are drawn apart in a strip
    above, so that they do not squash the useful decades. One legend below both panels, where it covers no
    trial."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    multi = problem.objective.kind == "pareto"
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    ok = [t for t in done if t.user_attrs.get("status", "ok") == "ok"]
    bad = [t for t in done if t.user_attrs.get("status", "ok") != "ok"]
    tname = "tracking (cost / CDM cost) [-]" if multi else "objective (relative to the CDM I-PD) [-]"
    fig = Figure(figsize=(8, 5.4), layout="constrained")
    ax_bad, ax = fig.subplots(2, 1, sharex=True, height_ratios=(1, 5))
    if ok:
        n = np.array([t.number for t in ok])
        v = np.array([t.values[0] for t in ok])
        ax.scatter(n, v, s=10, color=controller_colour("tuned"), alpha=0.6, label="feasible trials")
        order = np.argsort(n)
        ax.step(n[order], np.minimum.accumulate(v[order]), where="post", color="k", lw=1.2, label="best so far")
    if bad:
        statuses = sorted({str(t.user_attrs.get("status")) for t in bad})
        for k, st in enumerate(statuses):
            nb = [t.number for t in bad if t.user_attrs.get("status") == st]
            ax_bad.scatter(
                nb,
                np.full(len(nb), k),
                marker="x",
                s=14,
                color="0.45" if k == 0 else "C3",
                label=f"{st} (infeasible, {len(nb)})",
            )
        ax_bad.set_yticks(range(len(statuses)), statuses)
        ax_bad.set_ylim(-0.7, len(statuses) - 0.3)
    else:
        ax_bad.set_yticks([])
        ax_bad.text(0.5, 0.5, "no infeasible trial", transform=ax_bad.transAxes, ha="center", va="center", fontsize=8)
    ax_bad.set_ylabel("infeasible")
    ax_bad.set_xlabel("trial number")
    ax_bad.set_title("infeasible trials (a constraint violated or an episode diverged)", fontsize=9)
    ax.set_yscale("log")
    plain_log_ticks(ax)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    numbers = [t.number for t in done]
    if numbers and min(numbers) == max(numbers):
        ax.set_xlim(min(numbers) - 1, max(numbers) + 1)
    ax.set_xlabel("trial number")
    ax.set_ylabel(tname)
    ax.grid(True, which="both", alpha=0.3)
    ax.axhline(cdm, color=controller_colour("CDM I-PD"), lw=0.8, ls="--", label=f"CDM I-PD ({cdm:.4g})")
    handles = [h for a in (ax, ax_bad) for h in a.get_legend_handles_labels()[0]]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 3), fontsize=8)
    fig.suptitle(fit_title(fig, f"Optimisation history of study {study.study_name} ({len(done)} complete trials)"))
    save_figure(fig, path)


def _pareto_scatter(study: optuna.Study, cmp: Comparison, path: Path) -> list[int]:
    """Tracking vs smoothness of every stable trial, its non-dominated set and the baselines; returns the front."""
    from matplotlib.figure import Figure

    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if "scores" in t.user_attrs]
    trials = [t for t in done if is_feasible(t)]
    bad = [t for t in done if not is_feasible(t)]
    fig = Figure(figsize=(7, 5), layout="constrained")
    ax = fig.subplots()
    front: list[int] = []
    if bad:
        pb = np.array([[t.user_attrs["scores"]["tracking"], t.user_attrs["scores"]["smoothness"]] for t in bad])
        ok_pts = np.isfinite(pb).all(axis=1) & (pb > 0).all(axis=1)
        if ok_pts.any():
            ax.scatter(
                pb[ok_pts, 0],
                pb[ok_pts, 1],
                s=10,
                marker="x",
                alpha=0.5,
                color="C3",
                label=f"infeasible trials ({int(ok_pts.sum())})",
            )
    if trials:
        pts = np.array([[t.user_attrs["scores"]["tracking"], t.user_attrs["scores"]["smoothness"]] for t in trials])
        ax.scatter(pts[:, 0], pts[:, 1], s=8, alpha=0.35, color="0.5", label=f"stable trials ({len(trials)})")

        class _T:
            def __init__(self, n: int, v: np.ndarray) -> None:
                self.number, self.values = n, list(v)

        nd = _non_dominated([_T(t.number, p) for t, p in zip(trials, pts, strict=True)])  # type: ignore[arg-type]
        front = sorted(int(t.number) for t in nd)
        fp = np.array(sorted((t.values for t in nd), key=lambda v: v[0]))
        ax.step(fp[:, 0], fp[:, 1], where="post", color="k", lw=1.2, label="non-dominated")
    for i, (c, mk) in enumerate(zip(cmp.controllers, ("s", "^", "*", "D", "P"), strict=False)):
        ax.scatter(
            [c["tracking"]],
            [c["smoothness"]],
            marker=mk,
            s=90,
            edgecolor="k",
            zorder=3,
            label=c["label"],
            color=controller_colour(c["label"], i),
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import FuncFormatter

    for axis in (ax.xaxis, ax.yaxis):  # plain numbers (0.2, 4), not 2 x 10^-1
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    ax.set_xlabel("tracking (cost / CDM cost) [-]")
    ax.set_ylabel("smoothness (TV / CDM TV) [-]")
    what = "the stable trials" if trials else "its trials (none is stable)"
    ax.set_title("\n".join(textwrap.wrap(f"Study {study.study_name}: tracking vs smoothness of {what}", 60)))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)
    return front


def write_figures(study: optuna.Study, cmp: Comparison, out: Path) -> dict[str, Any]:
    """Response figures per scenario, the optimisation history, the constants' importances, the Pareto plot.

    Parameters
    ----------
    study : optuna.Study
        The study.
    cmp : Comparison
        Its comparison.
    out : Path
        The report folder the PNG files are written to (atomically).

    Returns
    -------
    dict
        The file names written, by figure.
    """
    import optuna.visualization.matplotlib as ovm

    from scara_gym.plotting import plot_responses, scenario_title

    files: dict[str, Any] = {"responses": {}}
    for s_name in cmp.problem.objective.scenarios:
        res = {e.label: cmp.results[(e.label, s_name)] for e in cmp.entries}
        p = out / f"responses_{s_name}.png"
        title = f"{' vs '.join(res)}: {scenario_title(next(iter(res.values())).scenario)}"
        save_figure(plot_responses(res, title=title), p)
        files["responses"][s_name] = p.name
    multi = cmp.problem.objective.kind == "pareto"
    target = (lambda t: t.values[0]) if multi else None
    tname = "tracking" if multi else "objective"
    n_done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    cdm = next(c for c in cmp.controllers if c["label"] == baseline_entries()[0].label)["values"][0]
    _history_figure(study, cmp.problem, out / "history.png", cdm)
    files["history"] = "history.png"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        files["importances"] = None
        n_params = len(cmp.problem.space.names)
        if n_done >= 2 and n_params >= 2:
            warnings.filterwarnings("ignore", message="PedAnovaImportanceEvaluator computes", category=UserWarning)
            # PED-ANOVA: deterministic
            _optuna_figure(
                ovm.plot_param_importances,
                out / "importances.png",
                f"Study {study.study_name}: importance of each constant for the {tname}",
                xlabel=f"importance for the {tname} (PED-ANOVA) [-]",
                ylabel="controller constant",
                study=study,
                target=target,
                target_name=tname,
            )
            files["importances"] = "importances.png"
        if multi:
            _optuna_figure(
                ovm.plot_pareto_front,
                out / "pareto.png",
                f"Study {study.study_name}: Pareto front, tracking vs smoothness",
                xlabel="tracking (cost / CDM cost) [-]",
                ylabel="smoothness (TV / CDM TV) [-]",
                study=study,
                target_names=["tracking", "smoothness"],
            )
            files["pareto_front"] = sorted(t.number for t in study.best_trials)
        else:
            files["pareto_front"] = _pareto_scatter(study, cmp, out / "pareto.png")
        files["pareto"] = "pareto.png"
    return files


__all__ = [
    "write_figures",
]
