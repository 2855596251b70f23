"""The study report: CDM I-PD vs thesis fuzzy vs best tuned, as a table, JSON, figures and a preset file.

For every scenario of the study's problem and every controlled joint: IAE [deg s], max |e| [deg], final e
[deg], max |v| [V] and TV [V] of each controller; per controller its objective value (and components) under
the study's objective, the stability verdicts (thesis condition, sound certificate) and, for tuned
constants, the empirical re-check (randomised disturbed simulations; flagged when it fails).

The best trial of a single-objective study is the *feasible* COMPLETE trial (status 'ok': every constraint
<= 0, nothing diverged) of lowest value; of a Pareto study, the trial of the feasible front with the lowest
tracking + tv_weight * smoothness. Without a feasible trial it is the least infeasible one (smallest sum of
constraint violations), and its status says so.

:func:`write_report` writes ``report.json``, ``table.txt``, ``best_preset.json`` (a preset file for
``scara simulate --preset``, the envs and ``scara rl``), ``responses_<scenario>.png`` (response, error and
control signal of the three controllers), ``history.png``, ``importances.png`` and ``pareto.png``.
"""

from __future__ import annotations

import json
import math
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
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, preset_to_dict, save_preset
from scara_gym.tuning.constraints import CONSTRAINT_LABELS, constraint_values, empirical_check
from scara_gym.tuning.objectives import PROBLEM_ATTR, Objective, Problem
from scara_gym.tuning.workers import ORIGIN_ATTR

TABLE_METRICS = (("iae_deg_s", "IAE[deg s]"), ("max_abs_e_deg", "max|e|[deg]"), ("final_e_deg", "final e[deg]"),
                 ("max_abs_v", "max|v|[V]"), ("tv_v", "TV[V]"))
"""Per-joint columns of the comparison table: kernel metric name and header (with units)."""
VERDICT_MODES = ("thesis", "sound")
"""Stability constraint modes reported for every controller."""


@dataclass(frozen=True)
class Entry:
    """A controller in the comparison: label, the two joint laws and, for tuned constants, the trial."""

    label: str
    laws: tuple[JointLaw, JointLaw]
    study: str | None = None
    trial: int | None = None


@dataclass(frozen=True)
class Comparison:
    """Metrics of several controllers on a problem's scenarios (see the module docstring).

    ``rows``: one dict per (scenario, joint, controller); ``controllers``: one dict per controller with the
    objective, its components, status and stability verdicts; ``results[(label, scenario)]`` the episodes.
    """

    problem: Problem
    entries: tuple[Entry, ...]
    rows: list[dict[str, Any]]
    controllers: list[dict[str, Any]]
    results: dict[tuple[str, str], SimulationResult] = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (without the trajectories)."""
        return {"problem": self.problem.to_dict(), "rows": self.rows, "controllers": self.controllers}


def _verdict(laws: tuple[JointLaw, JointLaw], mode: str) -> dict[str, Any]:
    try:
        vals = constraint_values(laws, mode)
    except ParameterError as exc:
        return {"feasible": None, "values": [], "note": str(exc)}
    return {"feasible": bool(all(v <= 0.0 for v in vals)), "values": list(vals)}


def compare(problem: Problem, entries: Sequence[Entry], *, empirical: bool = True,
            objective: Objective | None = None) -> Comparison:
    """Simulate every entry on the problem's scenarios and score it; ``empirical`` re-checks tuned entries."""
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
                rows.append({"scenario": s_name, "joint": j, "controller": e.label,
                             **{k: float(m[k]) for k, _ in TABLE_METRICS}, "diverged": bool(res.diverged)})
    controllers = []
    for i, e in enumerate(entries):
        vals = [float(v) for v in scores.values[i]]
        info: dict[str, Any] = {"label": e.label, "study": e.study, "trial": e.trial,
                                "values": vals, "tracking": float(scores.tracking[i]),
                                "smoothness": float(scores.smoothness[i]), "status": scores.status(i),
                                "envelope": None if np.isnan(scores.envelope[i]) else float(scores.envelope[i]),
                                "preset": preset_to_dict(e.laws)}
        info["stability"] = {m: _verdict(e.laws, m) for m in VERDICT_MODES}
        if empirical and e.trial is not None:
            chk = empirical_check(e.laws)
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
    """The comparison as fixed-width text (one block per scenario, then the per-controller summary)."""
    cfg = cmp.problem.objective
    wlabel = max(len(e.label) for e in cmp.entries)
    head = f"{'scenario':<14} {'joint':>5}  {'controller':<{wlabel}}" + "".join(f" {h:>13}" for _, h in TABLE_METRICS)
    lines = [f"Comparison on {len(cfg.scenarios)} scenario(s); objective {cfg.kind} {cfg.cost.upper()}/CDM"
             + (f" + {cfg.tv_weight:g} TV/CDM" if cfg.kind == "weighted" else " vs TV/CDM")
             + f"; constraint {CONSTRAINT_LABELS[cfg.constraint]}" + (" + operating envelope" if cfg.envelope else ""),
             head, "-" * len(head)]
    last = None
    for r in cmp.rows:
        key = (r["scenario"], r["joint"])
        scen = f"{r['scenario']:<14} {r['joint']:>5}" if key != last else " " * 20
        last = key
        vals = "".join(f" {_fmt(r[k]):>13}" for k, _ in TABLE_METRICS)
        lines.append(f"{scen}  {r['controller']:<{wlabel}}{vals}" + ("  diverged" if r["diverged"] else ""))
    lines.append("")
    vhead = "objective" if cfg.kind == "weighted" else "values"
    h2 = (f"{'controller':<{wlabel}} {vhead:>19} {'tracking':>9} {'smoothness':>10} {'status':>9} "
          f"{'thesis-cond':>11} {'sound':>6} {'empirical':>10}")
    lines += [h2, "-" * len(h2)]
    for c in cmp.controllers:
        v = ", ".join(_fmt(x) for x in c["values"])
        emp = c["empirical"]
        e_txt = "-" if emp is None else ("pass" if emp["passed"] else "FAIL")
        lines.append(f"{c['label']:<{wlabel}} {v:>19} {_fmt(c['tracking']):>9} {_fmt(c['smoothness']):>10} "
                     f"{c['status']:>9} {_yes(c['stability']['thesis']['feasible']):>11} "
                     f"{_yes(c['stability']['sound']['feasible']):>6} {e_txt:>10}")
    for c in cmp.controllers:
        emp = c["empirical"]
        if emp is not None and not emp["passed"]:
            lines.append(f"WARNING: {c['label']} fails the empirical re-check (bounded={emp['bounded']}, "
                         f"settled={emp['settled']}; worst: {emp['worst'].get('scenario')})")
    return "\n".join(lines)


def study_problem(study: optuna.Study) -> Problem:
    """The problem recorded in a study by ``scara tune`` (ParameterError if it has none)."""
    data = study.user_attrs.get(PROBLEM_ATTR)
    if data is None:
        raise ParameterError(f"study {study.study_name!r} was not created by `scara tune` (no {PROBLEM_ATTR!r})")
    return Problem.from_dict(data)


def best_trial(study: optuna.Study, problem: Problem) -> FrozenTrial:
    """The study's best trial (see the module docstring); ParameterError if nothing has completed."""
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


def tuned_entry(study: optuna.Study, problem: Problem, label: str | None = None) -> Entry:
    """The best constants of a study as a comparison entry."""
    t = best_trial(study, problem)
    name = label or f"tuned {problem.space.controller} #{t.number}"
    return Entry(name, problem.space.to_params(t.params), study=study.study_name, trial=t.number)


def baseline_entries() -> list[Entry]:
    """The CDM I-PD baseline and the thesis fuzzy preset."""
    return [Entry("CDM I-PD", THESIS_IPD), Entry("thesis fuzzy", THESIS_FUZZY)]


def _savefig_axes(ax: Any, path: Path) -> None:
    fig = ax.figure if not isinstance(ax, np.ndarray) else ax.ravel()[0].figure
    fig.set_size_inches(8, 5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _pareto_scatter(study: optuna.Study, cmp: Comparison, path: Path) -> list[int]:
    """Tracking vs smoothness of every stable trial, its non-dominated set and the baselines; returns the front."""
    from matplotlib.figure import Figure

    trials = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
              if t.user_attrs.get("status") == "ok" and "scores" in t.user_attrs]
    fig = Figure(figsize=(7, 5), layout="constrained")
    ax = fig.subplots()
    front: list[int] = []
    if trials:
        pts = np.array([[t.user_attrs["scores"]["tracking"], t.user_attrs["scores"]["smoothness"]] for t in trials])
        ax.scatter(pts[:, 0], pts[:, 1], s=8, alpha=0.35, label="stable trials")

        class _T:
            def __init__(self, n: int, v: np.ndarray) -> None:
                self.number, self.values = n, list(v)

        nd = _non_dominated([_T(t.number, p) for t, p in zip(trials, pts, strict=True)])  # type: ignore[arg-type]
        front = sorted(int(t.number) for t in nd)
        fp = np.array(sorted((t.values for t in nd), key=lambda v: v[0]))
        ax.step(fp[:, 0], fp[:, 1], where="post", color="C3", lw=1.2, label="non-dominated")
    for c, mk in zip(cmp.controllers, ("s", "^", "*", "D", "P"), strict=False):
        ax.scatter([c["tracking"]], [c["smoothness"]], marker=mk, s=90, edgecolor="k", zorder=3, label=c["label"])
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tracking (cost / CDM cost)")
    ax.set_ylabel("smoothness (TV / CDM TV)")
    ax.set_title(f"{study.study_name}: tracking vs smoothness")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return front


def _optuna_png(plot: Any, path: Path, **kwargs: Any) -> Any:
    """Draw one of Optuna's matplotlib plots into ``path``; returns its axes.

    Optuna switches the global style to ggplot; the rc context keeps that from leaking into later figures.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    with matplotlib.rc_context():
        ax = plot(**kwargs)
        _savefig_axes(ax, path)
        plt.close("all")
    return ax


def write_figures(study: optuna.Study, cmp: Comparison, out: Path) -> dict[str, Any]:
    """Response figures per scenario and Optuna's history, importances and Pareto front (PNG)."""
    import optuna.visualization.matplotlib as ovm

    from scara_gym.plotting import plot_responses

    files: dict[str, Any] = {"responses": {}}
    for s_name in cmp.problem.objective.scenarios:
        res = {e.label: cmp.results[(e.label, s_name)] for e in cmp.entries}
        p = out / f"responses_{s_name}.png"
        plot_responses(res, title=f"{s_name}: {', '.join(res)}", path=p)
        files["responses"][s_name] = p.name
    multi = cmp.problem.objective.kind == "pareto"
    target = (lambda t: t.values[0]) if multi else None
    tname = "tracking" if multi else "objective"
    n_done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)

        def history(**kw: Any) -> Any:
            ax = ovm.plot_optimization_history(**kw)
            if not multi:
                ax.set_yscale("log")
            return ax

        _optuna_png(history, out / "history.png", study=study, target=target, target_name=tname)
        files["history"] = "history.png"
        files["importances"] = None
        n_params = len(cmp.problem.space.names)
        if n_done >= 2 and n_params >= 2:
            warnings.filterwarnings("ignore", message="PedAnovaImportanceEvaluator computes", category=UserWarning)
            # PED-ANOVA: deterministic
            _optuna_png(ovm.plot_param_importances, out / "importances.png", study=study, target=target,
                        target_name=tname)
            files["importances"] = "importances.png"
        if multi:
            _optuna_png(ovm.plot_pareto_front, out / "pareto.png", study=study,
                        target_names=["tracking", "smoothness"])
            files["pareto_front"] = sorted(t.number for t in study.best_trials)
        else:
            files["pareto_front"] = _pareto_scatter(study, cmp, out / "pareto.png")
        files["pareto"] = "pareto.png"
    return files


def study_summary(study: optuna.Study, problem: Problem) -> dict[str, Any]:
    """Counts by state and status, the best trial and the centre trial of a study."""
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
    return {"study": study.study_name, "n_trials": len(trials), "states": states, "statuses": statuses,
            "best": {"number": best.number, "values": list(best.values), "params": best.params,
                     "user_attrs": best.user_attrs},
            "centre_trial": centre[0] if centre else None}


def write_report(study: optuna.Study, out: str | Path, *, versus: Sequence[optuna.Study] = (),
                 empirical: bool = True, storage_display: str = "") -> dict[str, Any]:
    """Write the report of ``study`` (and tuned entries of the ``versus`` studies) into folder ``out``."""
    problem = study_problem(study)
    entries = [*baseline_entries(), tuned_entry(study, problem)]
    for other in versus:
        op = study_problem(other)
        entries.append(tuned_entry(other, op, label=f"tuned {op.space.controller} ({other.study_name})"))
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise ParameterError(f"controller labels must differ, got {labels}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cmp = compare(problem, entries, empirical=empirical)
    table = format_table(cmp)
    (out / "table.txt").write_text(table + "\n")
    files = write_figures(study, cmp, out)
    tuned = entries[2]
    save_preset(out / "best_preset.json", tuned.laws,
                meta={"study": study.study_name, "trial": tuned.trial, "storage": storage_display,
                      "values": cmp.controllers[2]["values"], "problem": problem.to_dict()})
    files["preset"] = "best_preset.json"
    files["table"] = "table.txt"
    report = {"storage": storage_display, "summary": study_summary(study, problem),
              "comparison": cmp.to_dict(), "files": files}
    (out / "report.json").write_text(json.dumps(report, indent=2, default=_json_default) + "\n")
    return {"table": table, "report": report, "comparison": cmp}


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Mapping):
        return dict(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


__all__ = ["TABLE_METRICS", "Comparison", "Entry", "baseline_entries", "best_trial", "compare", "format_table",
           "study_problem", "study_summary", "tuned_entry", "write_figures", "write_report"]
