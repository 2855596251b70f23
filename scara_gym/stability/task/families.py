"""Task families of the task certificate: the cells of a family, each certified by :func:`.certify.certify_task`,
and the family's verdict (``scara stability --family thesis-moves``)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from scara_gym.controllers import JointLaw
from scara_gym.errors import check_nonnegative
from scara_gym.params import THESIS_ARM, THESIS_PAYLOAD_KG, ArmParams
from scara_gym.stability.task.certify import DEFAULT_MAX_LEAVES, TaskCell, TaskVerdict, certify_task, not_attempted

THESIS_MOVES_OFFSET_DEG = 0.5
"""Initial offsets of the thesis-moves family [deg], both signs (issue 33)."""
THESIS_MOVES_PAYLOAD = (0.0, 1.0)
"""Payload range of the thesis-moves family [kg] (it holds the thesis' 0 and 0.8 kg)."""


THESIS_JOINTS = ("1", "2", "both")
"""The joints moved in the thesis' scenarios: joint 1 (joint 2 free), joint 2 (joint 1 free), both."""


def _thesis_cell(joints: str, payload: tuple[float, float], offset_deg: float, suffix: str) -> TaskCell:
    """The thesis' cubic 0 -> 90 deg over 1 s of ``joints`` with this payload range and offsets up to
    ``offset_deg`` of both signs, named after the joints and ``suffix``."""
    check_nonnegative("offset_deg", offset_deg)
    o = (-offset_deg, offset_deg)
    name = f"{'joint' + joints if joints != 'both' else 'both'}{suffix}"
    return TaskCell(
        start_deg=(0.0, 0.0), goal_deg=(90.0, 90.0), payload=payload, offset_deg=(o, o), joints=joints, name=name
    )


def thesis_moves(offset_deg: float = THESIS_MOVES_OFFSET_DEG) -> list[TaskCell]:
    """The six thesis scenarios as three cells (joint 1, joint 2, both; the cubic 0 -> 90 deg over 1 s), each
    with the payload in [0, 1] kg (the thesis' 0 and 0.8 kg inside) and initial offsets up to ``offset_deg``.

    Parameters
    ----------
    offset_deg : float
        The largest initial offset per joint, both signs [deg], >= 0.

    Returns
    -------
    list of TaskCell
        The three cells.

    Raises
    ------
    ParameterError
        If ``offset_deg`` is negative or not finite.
    """
    return [_thesis_cell(j, THESIS_MOVES_PAYLOAD, offset_deg, " 0->90 deg") for j in THESIS_JOINTS]


def thesis_scenarios(offset_deg: float = THESIS_MOVES_OFFSET_DEG) -> list[TaskCell]:
    """The six thesis scenarios at their own payloads (joint 1, joint 2, both; 0 and 0.8 kg, a point payload
    each; the cubic 0 -> 90 deg over 1 s), with initial offsets up to ``offset_deg`` [deg] of both signs.

    Parameters
    ----------
    offset_deg : float
        The largest initial offset per joint [deg], both signs, as in :func:`thesis_moves`.

    Returns
    -------
    list of TaskCell
        The six cells.

    Raises
    ------
    ParameterError
        If ``offset_deg`` is negative or not finite (as :func:`thesis_moves`).
    """
    return [_thesis_cell(j, (m, m), offset_deg, f"-{m:g}kg") for j in THESIS_JOINTS for m in (0.0, THESIS_PAYLOAD_KG)]


HOLD_OFFSET_DEG = 20.0
"""Initial offsets of the hold-offset family [deg], both signs (``--offset-deg``; issue 33)."""
WORKSPACE_GRID_DEG = 22.5
"""Width [deg] of the boxes of set points the hold-offset and home-moves families start from (a 4 x 4 grid of
[0, 90]^2 deg); :func:`.certify.certify_task` halves a box that fails."""


HOME_MOVES_OFFSET_DEG = 0.0
"""Initial offsets of the home-moves family [deg] (none: the arm starts exactly at home)."""


def _workspace_cells(offset_deg: float, hold: bool) -> list[TaskCell]:
    """A 4 x 4 grid of boxes of set points over [0, 90]^2 deg (:data:`WORKSPACE_GRID_DEG` wide), one cell each:
    holds of each box (``hold``) or moves from rest at (0, 0) deg to each box of goals; payload [0, 1] kg,
    offsets up to ``offset_deg`` [deg] of both signs."""
    check_nonnegative("offset_deg", offset_deg)
    o = (-offset_deg, offset_deg)
    h = 0.5 * WORKSPACE_GRID_DEG
    centres = [h + WORKSPACE_GRID_DEG * k for k in range(round(90.0 / WORKSPACE_GRID_DEG))]
    return [
        TaskCell(
            start_deg=c if hold else (0.0, 0.0),
            goal_deg=c,
            payload=THESIS_MOVES_PAYLOAD,
            offset_deg=(o, o),
            box_hw_deg=(h, h),
            name=f"{'holds at' if hold else 'home to'} [{c[0] - h:g}, {c[0] + h:g}] x [{c[1] - h:g}, {c[1] + h:g}] deg",
        )
        for c in ((a, b) for a in centres for b in centres)
    ]


def hold_offset(offset_deg: float = HOLD_OFFSET_DEG) -> list[TaskCell]:
    """Holds of every set point of [0, 90]^2 deg from rest at offsets up to ``offset_deg`` [deg] of both signs,
    payload [0, 1] kg: a 4 x 4 grid of boxes of set points, one cell each.

    Parameters
    ----------
    offset_deg : float
        The largest initial offset per joint from the set point [deg], both signs, >= 0.

    Returns
    -------
    list of TaskCell
        The 16 cells, each a box :data:`WORKSPACE_GRID_DEG` wide.

    Raises
    ------
    ParameterError
        If ``offset_deg`` is negative or not finite.
    """
    return _workspace_cells(offset_deg, hold=True)


def home_moves(offset_deg: float = HOME_MOVES_OFFSET_DEG) -> list[TaskCell]:
    """Moves from rest at (0, 0) deg (offsets up to ``offset_deg`` [deg], default none) to every goal of
    [0, 90]^2 deg, the thesis cubic over 1 s, payload [0, 1] kg: a 4 x 4 grid of boxes of goals, one cell each.

    Parameters
    ----------
    offset_deg : float
        The largest initial offset per joint from home [deg], both signs, >= 0 (default 0).

    Returns
    -------
    list of TaskCell
        The 16 cells, as :func:`hold_offset`'s but moves from home.

    Raises
    ------
    ParameterError
        As :func:`hold_offset`.
    """
    return _workspace_cells(offset_deg, hold=False)


FAMILY_CELLS = {
    "thesis-moves": thesis_moves,
    "thesis-scenarios": thesis_scenarios,
    "hold-offset": hold_offset,
    "home-moves": home_moves,
}
"""The task families by name: each a function of the offset [deg] giving its cells."""
FAMILY_OFFSET_DEG = {
    "thesis-moves": THESIS_MOVES_OFFSET_DEG,
    "thesis-scenarios": THESIS_MOVES_OFFSET_DEG,
    "hold-offset": HOLD_OFFSET_DEG,
    "home-moves": HOME_MOVES_OFFSET_DEG,
}
"""Each family's default initial offset [deg] (``--offset-deg``)."""


@dataclass
class FamilyResult:
    """A family's verdicts (:func:`certify_family`), with ``certified`` (every cell certified) and
    ``certified_fraction`` (the mean of the cells' certified volume fractions).

    Attributes
    ----------
    name : str
        The family's name (a key of :data:`FAMILY_CELLS`, or the caller's).
    verdicts : list of TaskVerdict
        One per cell, in the cells' order.
    seconds : float
        Time spent [s].
    budget : dict
        The budget it ran under: ``max_leaves_per_cell`` and ``time_limit_s`` [s] (None: none).
    """

    name: str
    verdicts: list[TaskVerdict]
    seconds: float
    budget: dict[str, Any]

    @property
    def certified(self) -> bool:
        """Every cell certified."""
        return all(v.certified for v in self.verdicts)

    @property
    def certified_fraction(self) -> float:
        """Mean certified fraction of the cells (each cell weighs the same; a point payload cell's volume is its
        offset box)."""
        return sum(v.certified_fraction for v in self.verdicts) / len(self.verdicts) if self.verdicts else 0.0

    def to_json(self) -> dict[str, Any]:
        """JSON-friendly result (docs/stability/task.md lists the keys).

        Returns
        -------
        dict
            The family, its verdict, fraction, time, budget and each cell's :meth:`TaskVerdict.to_json
            <scara_gym.stability.task.certify.TaskVerdict.to_json>`.
        """
        return {
            "family": self.name,
            "certified": self.certified,
            "certified_fraction": self.certified_fraction,
            "seconds": round(self.seconds, 3),
            "budget": self.budget,
            "budget_exhausted": any(v.budget_exhausted for v in self.verdicts),
            "cells": [v.to_json() for v in self.verdicts],
        }


def certify_family(
    laws: tuple[JointLaw, JointLaw],
    name: str,
    cells: list[TaskCell],
    *,
    max_leaves: int = DEFAULT_MAX_LEAVES,
    time_limit_s: float | None = None,
    arm: ArmParams = THESIS_ARM,
    stop_on_failure: bool = False,
) -> FamilyResult:
    """Certify every cell of a family with :func:`.certify.certify_task`.

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2 (as :func:`.certify.certify_task`).
    name : str
        The family's name, for the result.
    cells : list of TaskCell
        Its cells (e.g. from :data:`FAMILY_CELLS`).
    max_leaves : int
        The leaf budget per cell.
    time_limit_s : float or None
        Seconds for the whole family [s] (None: no limit), shared out fairly: each cell may use the time left over
        the cells left, so a hard first cell cannot starve the others, and the time a cell leaves unused passes on.
    arm : ArmParams
        The arm.
    stop_on_failure : bool
        Stop at the first cell not certified (the family is then not certified; the cells after it are "not
        attempted"), and within a cell at the first leaf that fails at the smallest widths
        (:func:`.certify.certify_task`). For a yes-or-no answer (certified tuning).

    Returns
    -------
    FamilyResult
        The cells' verdicts.

    Raises
    ------
    ParameterError
        As :func:`.certify.certify_task`, on the first cell.
    """
    t0 = time.perf_counter()
    out = []
    limit = math.inf if time_limit_s is None else float(time_limit_s)
    for i, cell in enumerate(cells):
        if stop_on_failure and out and not out[-1].certified:
            out += [not_attempted(c, "an earlier cell of the family was not certified") for c in cells[i:]]
            break
        left = max(0.0, limit - (time.perf_counter() - t0)) / (len(cells) - i)
        out.append(
            certify_task(laws, cell, max_leaves=max_leaves, time_limit_s=left, arm=arm, stop_on_failure=stop_on_failure)
        )
    budget = {"max_leaves_per_cell": max_leaves, "time_limit_s": time_limit_s}
    return FamilyResult(name, out, time.perf_counter() - t0, budget)


__all__ = [
    "FAMILY_CELLS",
    "FAMILY_OFFSET_DEG",
    "HOLD_OFFSET_DEG",
    "HOME_MOVES_OFFSET_DEG",
    "THESIS_JOINTS",
    "THESIS_MOVES_OFFSET_DEG",
    "THESIS_MOVES_PAYLOAD",
    "WORKSPACE_GRID_DEG",
    "FamilyResult",
    "certify_family",
    "hold_offset",
    "home_moves",
    "thesis_moves",
    "thesis_scenarios",
]
