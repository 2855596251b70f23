"""The study report: CDM I-PD vs thesis fuzzy vs best tuned, as a table, JSON, figures and a preset file.

For every scenario of the study's problem and every controlled joint: IAE [deg s], max |e| [deg], final e
[deg], max |v| [V] and TV [V] of each controller; per controller its objective value (and components) under
the study's objective, the stability verdicts (thesis condition, sound certificate) and, for tuned
constants, the empirical re-check (randomised disturbed simulations; flagged when it fails).

The best trial of a single-objective study is the feasible COMPLETE trial (status 'ok': every constraint
<= 0, nothing diverged) of lowest value; of a Pareto study, the trial of the feasible front with the lowest
tracking + tv_weight * smoothness. Without a feasible trial it is the least infeasible one (smallest sum of
constraint violations), and its status says so.

:func:`write_report` writes ``report.json``, ``table.txt``, ``best_preset.json`` (a preset file for
``scara simulate --preset``, the envs and ``scara rl``), ``responses_<scenario>.png`` (response, error and
control signal of the three controllers), ``history.png``, ``importances.png`` and ``pareto.png``.
"""

from __future__ import annotations

import math
import textwrap
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import FrozenTrial, TrialState

from scara_gym.controllers import JointLaw
from scara_gym.errors import ParameterError
from scara_gym.kernel import SimulationResult, simulate
from scara_gym.plotting import controller_colour, fit_title, plain_log_ticks
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, preset_to_dict
from scara_gym.tuning.constraints import CONSTRAINT_LABELS, constraint_values, empirical_check
from scara_gym.tuning.io import mark_run_dir, save_figure, write_json_atomic, write_text_atomic
from scara_gym.tuning.objectives import PROBLEM_ATTR, Objective, Problem
from scara_gym.tuning.workers import ORIGIN_ATTR

TABLE_METRICS = (
    ("iae_deg_s", "IAE[deg s]"),
    ("max_abs_e_deg", "max|e|[deg]"),
    ("final_e_deg", "final e[deg]"),
    ("max_abs_v", "max|v|[V]"),
    ("tv_v", "TV[V]"),
)
"""Per-joint columns of the comparison table: kernel metric name and header (with units)."""
VERDICT_MODES = ("thesis", "sound")
"""Stability constraint modes reported for every controller."""
SETTLE_BAND = 0.02
"""A joint has settled when its final error is within this fraction of the move (2 %: 1.8 deg of 90 deg)."""
VERDICT_FOOTNOTE = (
    "objective: the study's objective, tracking + tv-weight x smoothness, both relative to the CDM I-PD (so the "
    "CDM I-PD itself scores 1 + tv-weight, 1.01 at the default tv-weight 0.01; lower is better); "
    "tracking: cost / CDM cost; smoothness: TV / CDM TV; status: ok, unstable (fails one of the study's "
    "constraints: stability, operating envelope) or diverged; thesis-cond: the thesis' small-gain condition, "
    "the published test (alpha ||P|| < 1; certifies nothing, see `scara stability`); sound: the "
    "circle-criterion certificate; empirical: the re-check, randomised disturbed simulations of the nonlinear "
    "arm (seed 0, other tasks than the envelope's) stay bounded and settle (tuned constants only; - = not run). "
    "'not settled': the final error exceeds 2 % of the move at the end of the horizon."
)
"""What the verdict columns of :func:`format_table` mean (printed under the table)."""


@dataclass(frozen=True)
class Entry:
    """A controller in the comparison.

    Attributes
    ----------
    label : str
        Its name in tables and legends.
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.
    study : str or None
        For tuned constants, the study's name.
    trial : int or None
        For tuned constants, the trial's number.
    """

    label: str
    laws: tuple[JointLaw, JointLaw]
    study: str | None = None
    trial: int | None = None


@dataclass(frozen=True)
class Comparison:
    """Metrics of several controllers on a problem's scenarios (see the module docstring).

    Attributes
    ----------
    problem : Problem
        The problem compared on.
    entries : tuple of Entry
        The controllers.
    rows : list of dict
        One per (scenario, joint, controller), with the metrics.
    controllers : list of dict
        One per controller with the objective, its components, status and stability verdicts.
    results : dict
        (label, scenario name) -> the episode.
    """

    problem: Problem
    entries: tuple[Entry, ...]
    rows: list[dict[str, Any]]
    controllers: list[dict[str, Any]]
    results: dict[tuple[str, str], SimulationResult] = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (without the trajectories).

        Returns
        -------
        dict
            The problem, the rows and the controllers.
        """
        return {"problem": self.problem.to_dict(), "rows": self.rows, "controllers": self.controllers}


def _verdict(laws: tuple[JointLaw, JointLaw], mode: str, arm: Any = None) -> dict[str, Any]:
    try:
        vals = constraint_values(laws, mode, arm=arm)
    except ParameterError as exc:
        return {"feasible": None, "values": [], "note": str(exc)}
    return {"feasible": bool(all(v <= 0.0 for v in vals)), "values": list(vals)}


def compare(
    problem: Problem, entries: Sequence[Entry], *, empirical: bool = True, objective: Objective | None = None
) -> Comparison:
    """Simulate every entry on the problem's scenarios and score it.

    Parameters
    ----------
    problem : Problem
        The problem.
    entries : sequence of Entry
        The controllers.
    empirical : bool
        Re-check tuned entries with the randomised disturbed simulations.
    objective : Objective or None
        The problem's built objective, if the caller has it (None: built here).

    Returns
    -------
    Comparison
        The metrics, scores and episodes.
    """
    obj = objective if objective is not None else problem.build()
    scores = obj.score([e.laws for e in entries])
    rows: list[dict[str, Any]] = []
    results: dict[tuple[str, str], SimulationResult] = {}
    names = scores.scenario_names
    for s_name, sc in zip(names, obj.scenarios, strict=True):
        for e in entries:
            results[(e.label, s_name)] = simulate(e.laws, sc)
        for j in (1, 2):
            if not sc.controlled[j - 1]:
                continue
            for e in entries:
                res = results[(e.label, s_name)]
                m = res.metrics[f"joint{j}"]
                goal = float(res.ref[-1, j - 1])
                rows.append(
                    {
                        "scenario": s_name,
                        "joint": j,
                        "controller": e.label,
                        **{k: float(m[k]) for k, _ in TABLE_METRICS},
                        "diverged": bool(res.diverged),
                        "settled": bool(abs(m["final_e_deg"]) <= SETTLE_BAND * max(abs(goal), 1.0)),
                        "final_q_deg": float(res.q[-1, j - 1]),
                        "goal_deg": goal,
                    }
                )
    controllers = []
    for i, e in enumerate(entries):
        vals = [float(v) for v in scores.values[i]]
        info: dict[str, Any] = {
            "label": e.label,
            "study": e.study,
            "trial": e.trial,
            "values": vals,
            "tracking": float(scores.tracking[i]),
            "smoothness": float(scores.smoothness[i]),
            "status": scores.status(i),
            "envelope": None if np.isnan(scores.envelope[i]) else float(scores.envelope[i]),
            "preset": preset_to_dict(e.laws),
        }
        info["stability"] = {m: _verdict(e.laws, m, problem.arm) for m in VERDICT_MODES}
        if empirical and e.trial is not None:
            chk = empirical_check(e.laws, arm=problem.arm)
            info["empirical"] = chk
        else:
            info["empirical"] = None
        controllers.append(info)
    return Comparison(problem=problem, entries=tuple(entries), rows=rows, controllers=controllers, results=results)


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return str(x)
    a = abs(x)
    if a != 0 and (a < 1e-3 or a >= 1e5):
        return f"{x:.3e}"
    return f"{x:.4f}"


def _yes(v: bool | None) -> str:
    return "n/a" if v is None else ("pass" if v else "FAIL")


def format_table(cmp: Comparison) -> str:
    """The comparison as fixed-width text (one block per scenario, then the per-controller summary).

    Parameters
    ----------
    cmp : Comparison
        The comparison.

    Returns
    -------
    str
        The table.
    """
    cfg = cmp.problem.objective
    wlabel = max(len(e.label) for e in cmp.entries)
    head = f"{'scenario':<14} {'joint':>5}  {'controller':<{wlabel}}" + "".join(f" {h:>13}" for _, h in TABLE_METRICS)
    lines = [
        f"Comparison on {len(cfg.scenarios)} scenario(s); objective {cfg.kind} {cfg.cost.upper()}/CDM"
        + (f" + {cfg.tv_weight:g} TV/CDM" if cfg.kind == "weighted" else " vs TV/CDM")
        + f"; constraint {CONSTRAINT_LABELS[cfg.constraint]}"
        + (" + operating envelope" if cfg.envelope else ""),
        *arm_lines(cmp.problem),
        head,
        "-" * len(head),
    ]
    last = None
    for r in cmp.rows:
        key = (r["scenario"], r["joint"])
        scen = f"{r['scenario']:<14} {r['joint']:>5}" if key != last else " " * 20
        last = key
        vals = "".join(f" {_fmt(r[k]):>13}" for k, _ in TABLE_METRICS)
        flag = (
            "  diverged"
            if r["diverged"]
            else ("" if r.get("settled", True) else f"  not settled ({r['final_q_deg']:.1f} of {r['goal_deg']:g} deg)")
        )
        lines.append(f"{scen}  {r['controller']:<{wlabel}}{vals}{flag}")
    lines.append("")
    vhead = "objective" if cfg.kind == "weighted" else "values"
    h2 = (
        f"{'controller':<{wlabel}} {vhead:>19} {'tracking':>9} {'smoothness':>10} {'status':>9} "
        f"{'thesis-cond':>11} {'sound':>6} {'empirical':>10}"
    )
    lines += [h2, "-" * len(h2)]
    for c in cmp.controllers:
        v = ", ".join(_fmt(x) for x in c["values"])
        emp = c["empirical"]
        e_txt = "-" if emp is None else ("pass" if emp["passed"] else "FAIL")
        lines.append(
            f"{c['label']:<{wlabel}} {v:>19} {_fmt(c['tracking']):>9} {_fmt(c['smoothness']):>10} "
            f"{c['status']:>9} {_yes(c['stability']['thesis']['feasible']):>11} "
            f"{_yes(c['stability']['sound']['feasible']):>6} {e_txt:>10}"
        )
    for c in cmp.controllers:
        emp = c["empirical"]
        if emp is not None and not emp["passed"]:
            lines.append(
                f"WARNING: {c['label']} fails the empirical re-check (bounded={emp['bounded']}, "
                f"settled={emp['settled']}; worst: {emp['worst'].get('scenario')})"
            )
    unsettled = sorted({r["controller"] for r in cmp.rows if not r.get("settled", True) and not r["diverged"]})
    if unsettled:
        horizon = next(iter(cmp.results.values())).scenario.horizon
        lines.append(
            f"note: {', '.join(unsettled)} not settled by the end of the {horizon:g} s horizon in some "
            "scenario (see 'not settled' above)"
        )
    lines += ["", *textwrap.wrap(VERDICT_FOOTNOTE, 118, break_on_hyphens=False)]
    return "\n".join(lines)


def arm_lines(problem: Problem) -> list[str]:
    """The line naming the arm a study is tuned for.

    Parameters
    ----------
    problem : Problem
        The study's problem.

    Returns
    -------
    list of str
        The line (none for the thesis arm).
    """
    if problem.arm is None:
        return []
    from scara_gym.armfile import describe_arm

    return [f"Arm (tuned for, simulated and certified on): {describe_arm(problem.arm)}"]


def study_problem(study: optuna.Study) -> Problem:
    """The problem recorded in a study by ``scara tune``.

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.

    Returns
    -------
    Problem
        The problem.

    Raises
    ------
    ParameterError
        If the study has none.
    """
    data = study.user_attrs.get(PROBLEM_ATTR)
    if data is None:
        raise ParameterError(f"study {study.study_name!r} was not created by `scara tune` (no {PROBLEM_ATTR!r})")
    return Problem.from_dict(data)


def best_trial(study: optuna.Study, problem: Problem) -> FrozenTrial:
    """The study's best trial (see the module docstring).

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.
    problem : Problem
        Its problem (:func:`study_problem`).

    Returns
    -------
    FrozenTrial
        The best feasible trial, else the least infeasible one.

    Raises
    ------
    ParameterError
        If no trial has completed.
    """
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not done:
        raise ParameterError(f"study {study.study_name!r} has no COMPLETE trial yet")
    ok = [t for t in done if t.user_attrs.get("status") == "ok"]
    if not ok:

        def violation(t: FrozenTrial) -> float:
            return sum(max(v, 0.0) for v in t.constraints.values())

        least = min(violation(t) for t in done)
        ok = [t for t in done if violation(t) == least]
    if problem.objective.kind == "weighted":
        return min(ok, key=lambda t: (t.values[0], t.number))
    w = problem.objective.tv_weight
    front = _non_dominated(ok)
    return min(front, key=lambda t: (t.values[0] + w * t.values[1], t.number))


def _non_dominated(trials: Sequence[FrozenTrial]) -> list[FrozenTrial]:
    vals = np.array([t.values for t in trials])
    keep = []
    for i, v in enumerate(vals):
        dominated = np.any(np.all(vals <= v, axis=1) & np.any(vals < v, axis=1))
        if not dominated:
            keep.append(trials[i])
    return keep


def is_feasible(trial: FrozenTrial) -> bool:
    """Whether a COMPLETE trial satisfies every constraint and nothing diverged.

    Parameters
    ----------
    trial : FrozenTrial
        A COMPLETE trial.

    Returns
    -------
    bool
        Its status is ``"ok"``.
    """
    return trial.user_attrs.get("status") == "ok"


def has_feasible(study: optuna.Study) -> bool:
    """Whether the study holds a feasible COMPLETE trial (else :func:`best_trial` is the least infeasible).

    Parameters
    ----------
    study : optuna.Study
        The study.

    Returns
    -------
    bool
        Some COMPLETE trial is feasible.
    """
    return any(is_feasible(t) for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def tuned_entry(study: optuna.Study, problem: Problem, label: str | None = None) -> Entry:
    """The best constants of a study as a comparison entry.

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.
    problem : Problem
        Its problem (:func:`study_problem`).
    label : str or None
        The entry's label (None: ``"tuned"``, or ``"least infeasible"`` without a feasible trial, with the
        controller and the trial's number).

    Returns
    -------
    Entry
        The entry.

    Raises
    ------
    ParameterError
        If no trial has completed.
    """
    t = best_trial(study, problem)
    kind = "tuned" if is_feasible(t) else "least infeasible"
    name = label or f"{kind} {problem.space.controller} #{t.number}"
    return Entry(name, problem.space.to_params(t.params), study=study.study_name, trial=t.number)


def baseline_entries() -> list[Entry]:
    """The CDM I-PD baseline and the thesis fuzzy preset.

    Returns
    -------
    list of Entry
        The two entries.
    """
    return [Entry("CDM I-PD", THESIS_IPD), Entry("thesis fuzzy", THESIS_FUZZY)]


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


def study_summary(study: optuna.Study, problem: Problem) -> dict[str, Any]:
    """Counts by state and status, the best trial and the centre trial of a study.

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.
    problem : Problem
        Its problem (:func:`study_problem`).

    Returns
    -------
    dict
        The summary, JSON-friendly.

    Raises
    ------
    ParameterError
        If no trial has completed.
    """
    trials = study.get_trials(deepcopy=False)
    states: dict[str, int] = {}
    statuses: dict[str, int] = {}
    for t in trials:
        states[t.state.name] = states.get(t.state.name, 0) + 1
        if t.state == TrialState.COMPLETE:
            s = str(t.user_attrs.get("status"))
            statuses[s] = statuses.get(s, 0) + 1
    best = best_trial(study, problem)
    centre = [t.number for t in trials if t.user_attrs.get(ORIGIN_ATTR) == "centre preset"]
    return {
        "study": study.study_name,
        "n_trials": len(trials),
        "states": states,
        "statuses": statuses,
        "best": {
            "number": best.number,
            "values": list(best.values),
            "params": best.params,
            "user_attrs": best.user_attrs,
        },
        "centre_trial": centre[0] if centre else None,
    }


def write_report(
    study: optuna.Study,
    out: str | Path,
    *,
    versus: Sequence[optuna.Study] = (),
    empirical: bool = True,
    storage_display: str = "",
) -> dict[str, Any]:
    """Write the report of a study (and tuned entries of other studies) into a folder.

    Parameters
    ----------
    study : optuna.Study
        A study created by ``scara tune``.
    out : str or Path
        The report folder.
    versus : sequence of optuna.Study
        Studies whose tuned constants are compared too.
    empirical : bool
        Re-check tuned entries with the randomised disturbed simulations.
    storage_display : str
        The storage as the report names it.

    Returns
    -------
    dict
        ``table`` (the text of table.txt), ``report`` (the content of report.json), ``comparison`` and
        ``feasible`` (whether the study holds a feasible trial, and best_preset.json was written).

    Raises
    ------
    ParameterError
        If a study was not created by ``scara tune`` or has no completed trial.
    """
    problem = study_problem(study)
    entries = [*baseline_entries(), tuned_entry(study, problem)]
    for other in versus:
        op = study_problem(other)
        entries.append(tuned_entry(other, op, label=f"tuned {op.space.controller} ({other.study_name})"))
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise ParameterError(f"controller labels must differ, got {labels}")
    feasible = has_feasible(study)
    out = mark_run_dir(out, "report")
    cmp = compare(problem, entries, empirical=empirical)
    table = format_table(cmp)
    write_text_atomic(out / "table.txt", table + "\n")
    files = write_figures(study, cmp, out)
    tuned = entries[2]
    if not feasible:  # no preset claims to be the tuned best; a stale one of an earlier report goes
        (out / "best_preset.json").unlink(missing_ok=True)
    else:
        _write_best_preset(out, study, tuned, cmp, problem, storage_display)
    files["preset"] = "best_preset.json" if feasible else None
    files["table"] = "table.txt"
    report = {
        "storage": storage_display,
        "feasible": feasible,
        "summary": study_summary(study, problem),
        "comparison": cmp.to_dict(),
        "files": files,
    }
    write_json_atomic(out / "report.json", report, default=_json_default)
    return {"table": table, "report": report, "comparison": cmp, "feasible": feasible}


def _write_best_preset(
    out: Path, study: optuna.Study, tuned: Entry, cmp: Comparison, problem: Problem, storage_display: str
) -> None:
    write_json_atomic(
        out / "best_preset.json",
        preset_to_dict(
            tuned.laws,
            meta={
                "study": study.study_name,
                "trial": tuned.trial,
                "storage": storage_display,
                "values": cmp.controllers[2]["values"],
                "problem": problem.to_dict(),
            },
        ),
    )


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Mapping):
        return dict(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


__all__ = [
    "TABLE_METRICS",
    "Comparison",
    "Entry",
    "arm_lines",
    "baseline_entries",
    "best_trial",
    "compare",
    "format_table",
    "has_feasible",
    "is_feasible",
    "study_problem",
    "study_summary",
    "tuned_entry",
    "write_figures",
    "write_report",
]
