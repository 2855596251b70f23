"""Episodes started at a set point's equilibrium and their signals measured against a set-point region: the one
region-ratio stack of the checks (:func:`~scara_gym.stability.checks.empirical.family_check` and the attacks on a
workspace cell).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from scara_gym.controllers import IPDGains, JointLaw
from scara_gym.fuzzy.thesis import thesis_map
from scara_gym.kernel import (
    REC_DQ,
    REC_Q,
    REC_REF,
    REC_UI,
    REC_UPD,
    S_EP,
    S_UI,
    S_YP,
    EpisodeBatch,
    Scenario,
)


def _steady_memory(law: JointLaw, y0: float) -> float:
    """u_PD(y0, Dy = 0) [V]: the integral state of the equilibrium at y0 (v = 0)."""
    if isinstance(law, IPDGains):
        return law.digital[2] * y0
    return float(thesis_map(law.K3 * y0, law.L_y, 0.0, law.L_Dy, law.H_PD))


def load_at_equilibrium(
    eb: EpisodeBatch, b: int, scenario: Scenario, laws: tuple[JointLaw, JointLaw], start_deg: Sequence[float]
) -> None:
    """Load ``scenario`` into episode ``b`` of ``eb`` with the controller memory at the equilibrium of the start.

    Parameters
    ----------
    eb : EpisodeBatch
        The batch, built with ``record=True`` where the episode's signals are to be checked.
    b : int
        The episode's index in the batch.
    scenario : Scenario
        The task; its arm starts at rest at its ``q0_deg``.
    laws : tuple of JointLaw
        The two joints' laws.
    start_deg : sequence of float
        The angles the memory is at rest at, per joint [deg]: y(-1) = start, e(-1) = 0, u_I(-1) = u_PD(start)
        (for start 0 the kernel's own zero memory).
    """
    eb.load(b, scenario)
    for j in (0, 1):
        eb.state[b, S_UI + j] = _steady_memory(laws[j], start_deg[j])
        eb.state[b, S_YP + j] = start_deg[j]
        eb.state[b, S_EP + j] = 0.0


def region_ratio(rec: np.ndarray, start_deg: Sequence[float], region: np.ndarray) -> float:
    """The largest signal of a recorded episode over its bound in a set-point region.

    Parameters
    ----------
    rec : ndarray, shape (n, REC_N)
        The kernel's record of the episode's n ticks.
    start_deg : sequence of float
        The memory's angles before the first tick (y(-1), with e(-1) = 0), per joint [deg].
    region : ndarray, shape (5, 2)
        The bounds of |e| [deg], |Dy| and |De| [deg per tick], |q'| [deg/s] and |u_I - u_PD| [V] per joint, as
        :meth:`~scara_gym.stability.setpoint.family.Region.as_array`.

    Returns
    -------
    float
        max over the ticks, signals and joints of signal / bound: at most 1 when every tick is in the region;
        inf when a signal is not finite.
    """
    e = rec[:, REC_REF] - rec[:, REC_Q]
    y = np.vstack([start_deg, rec[:, REC_Q]])
    ep = np.vstack([[0.0, 0.0], e])
    sig = np.stack(
        [
            np.abs(e),
            np.abs(np.diff(y, axis=0)),
            np.abs(np.diff(ep, axis=0)),
            np.abs(rec[:, REC_DQ]),
            np.abs(rec[:, REC_UI] - rec[:, REC_UPD]),
        ],
        axis=1,
    )  # (n, 5, 2)
    return float(np.max(sig / region[None])) if np.all(np.isfinite(sig)) else math.inf


__all__ = [
    "load_at_equilibrium",
    "region_ratio",
]
