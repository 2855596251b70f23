"""Figures and tables of an agent's evaluation: held-out returns, proposed constants, schedules (PNG, CSV)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from scara_gym.envs.spaces import ActionLayout
from scara_gym.plotting import controller_colour, fit_title, plain_log_ticks
from scara_gym.presets import THESIS_FUZZY
from scara_gym.tuning.io import open_atomic, save_figure, write_csv_atomic

from .evaluation import HeldOut

HELDOUT_CONTEXT = ("goal1_deg", "goal2_deg", "move_end_s", "payload_kg")
"""Numeric task-context columns of heldout.csv (then the plant, then each controller's return)."""


def write_heldout_csv(held: HeldOut, path: Path) -> None:
    """One row per held-out task: its context and every controller's return.

    Parameters
    ----------
    held : HeldOut
        The held-out evaluation.
    path : Path
        The file written (atomically).
    """
    names = list(held.returns)
    with open_atomic(path, "w") as fh:
        w = csv.writer(fh)
        w.writerow(["task", *HELDOUT_CONTEXT, "plant", *[f"return_{n}" for n in names]])
        for i, ctx in enumerate(held.contexts):
            w.writerow(
                [
                    i,
                    *(f"{ctx[k]:.6g}" for k in HELDOUT_CONTEXT),
                    ctx["plant"],
                    *(f"{held.returns[n][i]:.8g}" for n in names),
                ]
            )


def write_schedule_csv(layout: ActionLayout, decision_interval: float, ctrls: np.ndarray, path: Path) -> None:
    """A gain schedule as CSV: the decision time [s] and each tuned constant (``layout.names``) per decision.

    Parameters
    ----------
    layout : ActionLayout
        The env's action layout.
    decision_interval : float
        Time between decisions [s].
    ctrls : ndarray
        (steps, 2, CTRL_N): the controllers run at each decision.
    path : Path
        The file written (atomically).
    """
    t = np.arange(len(ctrls)) * decision_interval
    table = np.column_stack([t, *[ctrls[:, j, f] for j, f in layout.amap]])
    write_csv_atomic(path, ["t_s", *layout.names], table)


CONTROLLER_NAMES = {"agent": "agent", "thesis": "thesis fuzzy", "optuna": "tuned (study)", "cdm": "CDM I-PD"}
"""Figure names of the held-out controllers (their colours come from :func:`scara_gym.plotting.controller_colour`)."""
CONTEXT_AXES = {
    "payload_kg": "payload [kg]",
    "goal1_deg": "joint 1 goal [deg]",
    "goal2_deg": "joint 2 goal [deg]",
    "move_end_s": "end of the move [s]",
}
"""Task variables a proposal may follow, with their axis labels."""
_GROUPS = (
    ("ramp half-widths L", ("L_e", "L_De", "L_y", "L_Dy"), "V"),
    ("output singletons H", ("H_I", "H_PD"), "V"),
    ("scaling gains K", ("K1", "K2", "K3", "K4"), "V/deg"),
)


def plot_heldout(held: HeldOut, path: Path) -> None:
    """Box plot of every controller's return over the held-out tasks, written to ``path``.

    Parameters
    ----------
    held, path
        As :func:`write_heldout_csv`.
    """
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    data = held.returns
    names = list(data)
    box = ax.boxplot(
        [data[n] for n in names],
        tick_labels=[CONTROLLER_NAMES.get(n, n) for n in names],
        showmeans=True,
        patch_artist=True,
    )
    for i, (patch, n) in enumerate(zip(box["boxes"], names, strict=True)):
        patch.set_facecolor(controller_colour(CONTROLLER_NAMES.get(n, n), i))
        patch.set_alpha(0.6)
    ax.axhline(0.0, color="k", lw=0.6)
    marks = [box["medians"][0], box["means"][0], box["boxes"][0], box["whiskers"][0]]
    if box["fliers"] and len(box["fliers"][0].get_xdata()):
        marks.append(box["fliers"][0])
    words = ["median", "mean", "middle half of the tasks", "whiskers: 1.5 x that range", "outlier tasks"]
    ax.legend(marks, words[: len(marks)], fontsize=7, loc="best")
    ax.set_xlabel("controller")
    ax.set_ylabel("return per task [-]")
    ax.set_title(
        f"Returns on {len(data['agent'])} held-out tasks (higher is better)\n{held.summary['reward']}", fontsize=10
    )
    ax.grid(True, axis="y", alpha=0.3)
    save_figure(fig, path)


def explaining_variable(held: HeldOut, joint: str | None = None) -> str:
    """The task variable (of :data:`CONTEXT_AXES`) that best explains the proposals: the largest mean |rank
    correlation| with the log constants (the payload when nothing varies). With ``joint`` ('joint1'), only that
    joint's constants count, against the variables of that joint's task (its own goal, the payload, the move).

    Parameters
    ----------
    held : HeldOut
        The held-out evaluation (of a one-shot env).
    joint : str or None
        ``"joint1"`` or ``"joint2"`` (None: both).

    Returns
    -------
    str
        The variable's name.
    """
    consts = held.constants
    rows = [[v for name, j in c.items() if joint is None or name == joint for v in j.values()] for c in consts]
    logs = np.log(np.array(rows, dtype=float))
    keys = list(CONTEXT_AXES)
    if joint is not None and joint[-1] in "12":
        keys = [k for k in keys if not k.startswith("goal") or k == f"goal{joint[-1]}_deg"]
    best, score = "payload_kg", -1.0
    for key in keys:
        x = np.array([c[key] for c in held.contexts], dtype=float)
        if np.ptp(x) == 0.0 or len(x) < 3:
            continue
        rx = np.argsort(np.argsort(x))
        cors = [abs(np.corrcoef(rx, np.argsort(np.argsort(col)))[0, 1]) for col in logs.T if np.ptp(col) > 0]
        s = float(np.mean(cors)) if cors else 0.0
        if s > score:
            best, score = key, s
    return best


def plot_constants(held: HeldOut, path: Path) -> None:
    """The agent's proposed constants against the task variable that explains them best, one row per joint and
    one panel per kind of constant (L, H, K: at most three), with the thesis preset's values dashed.

    Parameters
    ----------
    held, path
        As :func:`write_heldout_csv`.
    """
    consts = held.constants
    joints = list(consts[0])
    fields = list(consts[0][joints[0]])
    groups = [(t, [f for f in fs if f in fields], u) for t, fs, u in _GROUPS if any(f in fields for f in fs)]
    fig = Figure(figsize=(4.6 * len(groups), 3.6 * len(joints)), layout="constrained")
    axes = fig.subplots(len(joints), len(groups), squeeze=False)
    keys = []
    for r, j in enumerate(joints):
        key = explaining_variable(held, j)  # a joint's constants against its own task's variable
        keys.append(key)
        x = np.array([c[key] for c in held.contexts], dtype=float)
        order = np.argsort(x)
        thesis = THESIS_FUZZY[int(j[-1]) - 1] if j[-1] in "12" else None
        for c, (title, fs, unit) in enumerate(groups):
            ax = axes[r, c]
            for k, f in enumerate(fs):
                colour = f"C{k}"
                ax.plot(x[order], np.array([t[j][f] for t in consts])[order], "o", ms=3, color=colour, label=f)
                if thesis is not None:
                    ax.axhline(getattr(thesis, f), color=colour, ls="--", lw=0.9)
            ax.set_yscale("log")
            plain_log_ticks(ax)
            ax.set_title(f"{j.replace('joint', 'joint ')}: {title}", fontsize=10)
            ax.set_xlabel(CONTEXT_AXES[key])
            ax.set_ylabel(f"{title.split()[-1]} [{unit}]")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7, ncol=2, title="dashed: thesis", title_fontsize=7)
    against = ", ".join(dict.fromkeys(CONTEXT_AXES[k].split(" [")[0] for k in keys))
    fig.suptitle(fit_title(fig, f"Constants the agent proposes on {len(consts)} held-out tasks, against the {against}"))
    save_figure(fig, path)


__all__ = [
    "CONTEXT_AXES",
    "CONTROLLER_NAMES",
    "HELDOUT_CONTEXT",
    "explaining_variable",
    "plot_constants",
    "plot_heldout",
    "write_heldout_csv",
    "write_schedule_csv",
]
