"""Figures of an identification: measured against fitted angles (:func:`plot_fit`) and against predicted
angles on logs the fit did not see (:func:`plot_validation`), with their differences.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scara_gym.identify.logs import ArmLog
from scara_gym.identify.result import Identification
from scara_gym.identify.validation import Prediction

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _response_rows(fig: Figure, rows: Sequence[tuple[ArmLog, np.ndarray, str, str]]) -> None:
    """Measured vs model angles and their difference per log and joint, with one legend below the panels (a
    legend inside a panel would sit on its trace)."""
    axes = fig.subplots(2 * len(rows), 2, squeeze=False)
    for i, (log, q_model, label, what) in enumerate(rows):
        for j in range(2):
            ax = axes[2 * i, j]
            ax.plot(log.t, log.q[:, j], color="#7f7f7f", lw=2.2, label="measured")
            ax.plot(log.t, q_model[:, j], color="#d62728", lw=1.0, ls="--", label=label)
            ax.set_ylabel(f"q{j + 1} [deg]")
            ax.set_xlabel("t [s]")
            ax.set_title(f"{Path(log.name).name or 'log'} ({what}): joint {j + 1}", fontsize=9)
            ax.grid(alpha=0.3)
            ex = axes[2 * i + 1, j]
            ex.plot(log.t, log.q[:, j] - q_model[:, j], color="#1f77b4", lw=0.8, label=f"measured - {label}")
            ex.set_ylabel("error [deg]")
            ex.set_xlabel("t [s]")
            ex.grid(alpha=0.3)
    handles = [*axes[0, 0].get_legend_handles_labels()[0], *axes[1, 0].get_legend_handles_labels()[0]]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)


def plot_fit(result: Identification, title: str = "") -> Figure:
    """Measured vs fitted angles of every log (one row per log, one column per joint) and the residuals, with one
    legend below the panels (a legend inside a panel would sit on its trace).

    Parameters
    ----------
    result : Identification
        The fit.
    title : str
        The figure's title (empty: the residual).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    logs = result.logs
    fig = Figure(figsize=(10, 2.6 * 2 * len(logs) + 0.6), layout="constrained")
    _response_rows(fig, [(log, q, "fitted model", "fitted") for log, q in zip(logs, result.fitted(), strict=True)])
    fig.suptitle(
        title
        or f"identified arm: measured and fitted responses (rms {result.rms_deg[0]:.2g}, {result.rms_deg[1]:.2g} deg)"
    )
    return fig


def plot_validation(predictions: Sequence[Prediction], title: str = "") -> Figure:
    """Measured vs predicted angles of every validation log and the prediction errors [deg].

    Parameters
    ----------
    predictions : sequence of Prediction
        The predictions, at least one.
    title : str
        The figure's title (empty: the largest rms error).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 2.6 * 2 * len(predictions) + 0.6), layout="constrained")
    _response_rows(fig, [(p.log, p.predicted, "predicted", "not fitted") for p in predictions])
    worst = max(max(p.rms_deg) for p in predictions)
    fig.suptitle(title or f"identified arm on logs the fit did not see: prediction error rms up to {worst:.2g} deg")
    return fig


__all__ = ["plot_fit", "plot_validation"]
