"""Figures and tables of an agent's evaluation: held-out returns, proposed constants, schedules (PNG, CSV)."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from scara_gym.envs.spaces import ActionLayout
from scara_gym.tuning.io import open_atomic, write_csv_atomic

HELDOUT_CONTEXT = ("goal1_deg", "goal2_deg", "move_end_s", "payload_kg")
"""Numeric task-context columns of heldout.csv (then the plant, then each controller's return)."""


def write_heldout_csv(held: Mapping[str, Any], path: Path) -> None:
    """One row per held-out task: its context and every controller's return."""
    names = list(held["returns"])
    with open_atomic(path, "w") as fh:
        w = csv.writer(fh)
        w.writerow(["task", *HELDOUT_CONTEXT, "plant", *[f"return_{n}" for n in names]])
        for i, ctx in enumerate(held["contexts"]):
            w.writerow(
                [
                    i,
                    *(f"{ctx[k]:.6g}" for k in HELDOUT_CONTEXT),
                    ctx["plant"],
                    *(f"{held['returns'][n][i]:.8g}" for n in names),
                ]
            )


def write_schedule_csv(layout: ActionLayout, decision_interval: float, ctrls: np.ndarray, path: Path) -> None:
    """A gain schedule as CSV: the decision time [s] and each tuned constant (``layout.names``) per decision."""
    t = np.arange(len(ctrls)) * decision_interval
    table = np.column_stack([t, *[ctrls[:, j, f] for j, f in layout.amap]])
    write_csv_atomic(path, ["t_s", *layout.names], table)


def plot_heldout(held: Mapping[str, Any], path: Path) -> None:
    """Box plot of every controller's return over the held-out tasks."""
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    data = held["returns"]
    names = list(data)
    ax.boxplot([data[n] for n in names], tick_labels=names, showmeans=True)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel("return per task")
    ax.set_title(f"held-out tasks ({len(data['agent'])}): {held['summary']['reward']}", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.savefig(path, dpi=110)


def plot_constants(held: Mapping[str, Any], path: Path) -> None:
    """The agent's proposed constants against the payload of each held-out task (the contextual proposals)."""
    consts = held["constants"]
    payload = np.array([c["payload_kg"] for c in held["contexts"]])
    joints = list(consts[0])
    fields = list(consts[0][joints[0]])
    fig = Figure(figsize=(3.0 * len(fields), 2.8 * len(joints)), layout="constrained")
    axes = fig.subplots(len(joints), len(fields), squeeze=False)
    for r, j in enumerate(joints):
        for c, f in enumerate(fields):
            ax = axes[r, c]
            ax.scatter(payload, [k[j][f] for k in consts], s=8)
            ax.set_yscale("log")
            ax.set_title(f"{j} {f}", fontsize=9)
            ax.set_xlabel("payload [kg]", fontsize=8)
            ax.grid(True, alpha=0.3)
    fig.suptitle("agent's constants per held-out task")
    fig.savefig(path, dpi=100)


__all__ = ["HELDOUT_CONTEXT", "plot_constants", "plot_heldout", "write_heldout_csv", "write_schedule_csv"]
