"""The comparison of a study report: controllers simulated on a problem's scenarios, scored, and tabulated.

For every scenario of the problem and every controlled joint: IAE [deg s], max |e| [deg], final e [deg], max |v|
[V] and TV [V] of each controller; per controller its objective value (and components) under the problem's
objective, the stability verdicts (thesis condition, sound certificate) and, for tuned constants, the empirical
re-check (randomised disturbed simulations; flagged when it fails). :mod:`scara_gym.tuning.report` writes it.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scara_gym.controllers import JointLaw
from scara_gym.errors import ParameterError
from scara_gym.kernel import SimulationResult, simulate
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, preset_to_dict
from scara_gym.tuning.constraints import CONSTRAINT_LABELS, constraint_values, empirical_check
from scara_gym.tuning.objectives import Objective, Problem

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


def baseline_entries() -> list[Entry]:
    """The CDM I-PD baseline and the thesis fuzzy preset.

    Returns
    -------
    list of Entry
        The two entries.
    """
    return [Entry("CDM I-PD", THESIS_IPD), Entry("thesis fuzzy", THESIS_FUZZY)]


__all__ = [
    "SETTLE_BAND",
    "TABLE_METRICS",
    "VERDICT_FOOTNOTE",
    "VERDICT_MODES",
    "Comparison",
    "Entry",
    "arm_lines",
    "baseline_entries",
    "compare",
    "format_table",
]
