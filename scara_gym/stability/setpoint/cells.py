"""The cells of the workspace cover (:func:`scara_gym.stability.setpoint.workspace.cover_workspace`) and their
verdicts: a :class:`Cell` of set points (q1*, q2*) [deg] x payloads [kg], the :class:`CellResult` of its certificate,
the :class:`WorkspaceCover` of a box, the cover's defaults and the check of its compute budget.

A leaf of the package: it imports neither the certificate nor the SDP, so that ``scara stability``'s parser reads the
defaults without loading them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scara_gym.errors import ParameterError, check_positive, check_within
from scara_gym.params import ANGLE_MAX_DEG, PAYLOAD_MAX_KG
from scara_gym.stability.setpoint.family import TaskFamily, hold_box_family

DIMENSIONS = ("q1_deg", "q2_deg", "payload_kg")
"""The cover's dimensions, in the order of :attr:`Cell.bounds`."""
WORKSPACE_BOX: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
    (0.0, 90.0),
    (0.0, 90.0),
    (0.0, 1.0),
)
"""The workspace the cover certifies by default: set points [0, 90]^2 deg, payload [0, 1] kg."""
DEFAULT_Q0_MAX_DEG = 0.05
"""Initial offset of each hold [deg] (that of :data:`scara_gym.stability.setpoint.family.HOLD_FAMILY`)."""
DEFAULT_MAX_CELLS = 256
"""Certificates a cover computes at most (each takes tens of seconds)."""
DEFAULT_MIN_Q_DEG = 11.25
"""Narrowest width of a cell in q1* [deg] (90 / 8)."""
DEFAULT_MIN_Q2_DEG = 5.625
"""Narrowest width of a cell in q2* [deg] (90 / 16): finer than q1*, since q2 sets the arm's inertia and q1 only
the fuzzy PD map's gradient box; the high-payload cells of a high-gain preset need it (docs/results/workspace_hold.md
lists the cells that do)."""
DEFAULT_MIN_PAYLOAD_KG = 0.125
"""Narrowest payload width of a cell [kg] (1 / 8)."""
BUDGET_REASON = "not attempted: the compute budget ran out"
"""The reason of a cell the cover never reached."""
EDGE_MARGIN = 0.05
"""The smallest certificate margin (:attr:`scara_gym.stability.setpoint.certify.SetpointCertificate.margin`, graded in
1/s x 1 s and containment slack) at which the cover calls a cell certified. A cell proved with a smaller margin is
reported as near the edge and split like a failed one: its proof holds on the machine that found it, but a
last-bit change of the inputs (another BLAS, CPU kernel or solver patch release) moves the SDP's candidate and with
it the margin (docs/results/workspace_hold.md measures by how much), so a cell proved with a small margin could be
refused on another machine."""
NEAR_EDGE_REASON = "near the edge: proved with margin {margin:.3g}, below the reproducibility threshold {edge:g}"
"""The reason of a cell proved with a margin below :data:`EDGE_MARGIN`."""


@dataclass(frozen=True)
class Cell:
    """A cell of the cover: set points q1* in ``q1_deg``, q2* in ``q2_deg`` [deg], payload in ``payload_kg``
    [kg]; ``depth``: halvings from the cover's box.

    Attributes
    ----------
    q1_deg : (float, float)
        The range (lo, hi) of the set point q1* [deg], within +-``ANGLE_MAX_DEG``.
    q2_deg : (float, float)
        The range (lo, hi) of the set point q2* [deg], within +-``ANGLE_MAX_DEG``.
    payload_kg : (float, float)
        The range (lo, hi) of the payload [kg], within [0, ``PAYLOAD_MAX_KG``].
    depth : int
        Halvings from the cover's box (0: the box itself).

    Raises
    ------
    ParameterError
        A bound outside its range, or a range with lo > hi.
    """

    q1_deg: tuple[float, float]
    q2_deg: tuple[float, float]
    payload_kg: tuple[float, float]
    depth: int = 0

    def __post_init__(self) -> None:
        limits = ((-ANGLE_MAX_DEG, ANGLE_MAX_DEG), (-ANGLE_MAX_DEG, ANGLE_MAX_DEG), (0.0, PAYLOAD_MAX_KG))
        for name, (lo, hi), (a, b) in zip(DIMENSIONS, self.bounds, limits, strict=True):
            check_within(name, lo, a, b)
            check_within(name, hi, a, b)
            if lo > hi:
                raise ParameterError(f"{name} must be an ordered pair (lo <= hi), got {(lo, hi)}")

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """(q1, q2, payload) ranges, in :data:`DIMENSIONS` order."""
        return (self.q1_deg, self.q2_deg, self.payload_kg)

    def width(self, d: int) -> float:
        """Width of dimension ``d`` (deg or kg).

        Parameters
        ----------
        d : int
            The dimension, an index of :data:`DIMENSIONS` (0: q1*, 1: q2*, 2: payload).

        Returns
        -------
        float
            hi - lo of that range [deg for 0 and 1, kg for 2].
        """
        lo, hi = self.bounds[d]
        return hi - lo

    def split(self, d: int) -> tuple[Cell, Cell]:
        """The two halves along dimension ``d``; they share the midpoint exactly.

        Parameters
        ----------
        d : int
            The dimension to halve, an index of :data:`DIMENSIONS` (0: q1*, 1: q2*, 2: payload).

        Returns
        -------
        (Cell, Cell)
            The lower and the upper half, each one level deeper.

        Raises
        ------
        ParameterError
            ``d`` is not 0, 1 or 2.
        """
        if d not in (0, 1, 2):
            raise ParameterError(f"dimension must be 0, 1 or 2 ({', '.join(DIMENSIONS)}), got {d!r}")
        lo, hi = self.bounds[d]
        mid = 0.5 * (lo + hi)
        b0, b1 = list(self.bounds), list(self.bounds)
        b0[d], b1[d] = (lo, mid), (mid, hi)
        return Cell(*b0, depth=self.depth + 1), Cell(*b1, depth=self.depth + 1)  # type: ignore[misc]

    def family(self, q0_max_deg: float = DEFAULT_Q0_MAX_DEG) -> TaskFamily:
        """The cell's task family: every hold of a set point of the cell
        (:func:`scara_gym.stability.setpoint.family.hold_box_family`).

        Parameters
        ----------
        q0_max_deg : float
            Initial offset of each hold from its set point [deg].

        Returns
        -------
        TaskFamily
            The holds of every set point of the cell's angle box, with any constant payload of its range, no load.

        Raises
        ------
        ParameterError
            ``q0_max_deg`` negative.
        """
        return hold_box_family((self.q1_deg, self.q2_deg), payload=self.payload_kg, q0_max_deg=q0_max_deg)

    def contains(self, point: tuple[float, float, float]) -> bool:
        """Whether (q1*, q2*, payload) lies in the closed cell.

        Parameters
        ----------
        point : (float, float, float)
            Set points q1*, q2* [deg] and payload [kg].

        Returns
        -------
        bool
            True when every coordinate lies in its closed range.
        """
        return all(lo <= x <= hi for x, (lo, hi) in zip(point, self.bounds, strict=True))

    def to_dict(self) -> dict[str, Any]:
        """JSON form: the three ranges and the depth.

        Returns
        -------
        dict
            ``q1_deg``, ``q2_deg`` [deg] and ``payload_kg`` [kg] as [lo, hi] lists, and ``depth``.
        """
        return {
            "q1_deg": list(self.q1_deg),
            "q2_deg": list(self.q2_deg),
            "payload_kg": list(self.payload_kg),
            "depth": self.depth,
        }


@dataclass(frozen=True)
class CellResult:
    """The verdict on one cell: ``certified``, the certificate's ``margin`` and contraction ``rho_total`` per
    tick (NaN when none), ``reason`` (why not, from the certificate's notes; empty when certified),
    ``seconds`` spent, ``attempted`` (False for a cell the budget never reached), ``split_along``: the dimension
    (:data:`DIMENSIONS`) a failed cell was halved along ('' for a leaf).

    Attributes
    ----------
    cell : Cell
        The cell judged.
    certified : bool
        Whether its certificate holds (with a margin of at least the cover's edge margin).
    margin : float
        The certificate's margin (graded in 1/s x 1 s and containment slack); NaN when none was computed.
    rho_total : float
        The certificate's contraction per tick; NaN when none was computed.
    reason : str
        Why the cell is not certified; empty when it is.
    seconds : float
        Wall time spent on the cell [s].
    attempted : bool
        False for a cell the budget never reached (its reason :data:`BUDGET_REASON`).
    split_along : str
        The dimension (:data:`DIMENSIONS`) a failed cell was halved along; '' for a leaf.
    evidence : dict or None
        Why a cell at the minimum size failed
        (:func:`scara_gym.stability.checks.workspace_diagnosis.diagnose_cell`); None otherwise.
    """

    cell: Cell
    certified: bool
    margin: float
    rho_total: float
    reason: str
    seconds: float
    attempted: bool = True
    split_along: str = ""
    evidence: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form (non-finite floats as null).

        Returns
        -------
        dict
            The cell's :meth:`Cell.to_dict` with ``certified``, ``margin``, ``rho_total``, ``seconds`` [s] and
            ``attempted``; ``reason`` when not certified, ``split_along`` and ``evidence`` when set.
        """

        def fin(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        out = self.cell.to_dict()
        out.update(
            certified=self.certified,
            margin=fin(self.margin),
            rho_total=fin(self.rho_total),
            seconds=round(self.seconds, 3),
            attempted=self.attempted,
        )
        if not self.certified:
            out["reason"] = self.reason
        if self.split_along:
            out["split_along"] = self.split_along
        if self.evidence is not None:
            out["evidence"] = self.evidence
        return out


@dataclass(frozen=True)
class WorkspaceCover:
    """Result of :func:`scara_gym.stability.setpoint.workspace.cover_workspace`: the leaf cells (their union is
    ``box``) with their verdicts.

    ``certified``: every cell certified (so every hold of ``box`` is); false when a cell failed at the minimum
    size or the budget ran out (``budget_exhausted``). ``certificates``: certificates computed; ``split``: the
    cells that failed and were halved, with their reasons (not part of the cover).

    Attributes
    ----------
    box : three (lo, hi) pairs
        The box covered: q1* [deg], q2* [deg], payload [kg].
    cells : tuple of CellResult
        The leaf cells with their verdicts; their union is ``box``.
    q0_max_deg : float
        Initial offset of every hold [deg].
    seconds : float
        Wall time of the cover [s].
    certificates : int
        Certificates computed.
    budget_exhausted : bool
        Whether the budget ran out before every cell was reached.
    budget : dict
        The budget the cover ran under (start grid, cell count, minimum widths [deg, kg], time limit [s]).
    split : tuple of CellResult
        The cells that failed and were halved, with their reasons (not part of the cover).
    workers : int
        Processes that certified the cells.
    edge_margin : float
        The smallest margin at which a cell was called certified (:data:`EDGE_MARGIN`).
    """

    box: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    cells: tuple[CellResult, ...]
    q0_max_deg: float
    seconds: float
    certificates: int
    budget_exhausted: bool
    budget: dict[str, float | int | None] = field(default_factory=dict)
    split: tuple[CellResult, ...] = ()
    workers: int = 1
    edge_margin: float = EDGE_MARGIN

    @property
    def certified(self) -> bool:
        """True only when every cell of the box is certified."""
        return bool(self.cells) and not self.budget_exhausted and all(c.certified for c in self.cells)

    @property
    def certified_fraction(self) -> float:
        """Share of the box's volume in certified cells (a degenerate dimension counts as width 1)."""

        def vol(b: tuple[tuple[float, float], ...]) -> float:
            return float(np.prod([(hi - lo) if hi > lo else 1.0 for lo, hi in b]))

        total = vol(self.box)
        return sum(vol(c.cell.bounds) for c in self.cells if c.certified) / total

    def failing(self) -> tuple[CellResult, ...]:
        """The cells not certified (failed at the minimum size, or never reached).

        Returns
        -------
        tuple of CellResult
            The leaf cells whose ``certified`` is False, in the cover's order.
        """
        return tuple(c for c in self.cells if not c.certified)

    def to_json(self) -> dict[str, Any]:
        """The cover as a JSON-friendly dict: ``certified``, the box, the counts, the cells certified and not.

        Returns
        -------
        dict
            ``certified``, the ``box`` [deg, kg], the family, the budget, the solver environment, the counts of
            cells (near the edge, failed at the minimum size by kind, certified), the certified volume fraction,
            and the cells certified, not certified and split (:meth:`CellResult.to_dict`).
        """
        from scara_gym.stability.setpoint.lpv.sdp import solver_environment  # scipy: not at the parser's import

        return {
            "certified": self.certified,
            "box": {k: list(v) for k, v in zip(DIMENSIONS, self.box, strict=True)},
            "q0_max_deg": self.q0_max_deg,
            "family": "holds of every set point of a cell from rest within "
            f"{self.q0_max_deg:g} deg, any payload of its range, no load",
            "method": "lpv",
            "seconds": round(self.seconds, 2),
            "certificates": self.certificates,
            "budget": dict(self.budget),
            "budget_exhausted": self.budget_exhausted,
            "workers": self.workers,
            "edge_margin": self.edge_margin,
            "environment": solver_environment(),
            "n_cells": len(self.cells),
            "n_near_edge": sum(c.reason.startswith("near the edge") for c in self.cells),
            "n_failed_at_minimum": sum(c.evidence is not None for c in self.cells),
            "failures_by_kind": _kinds(self.cells),
            "n_certified": sum(c.certified for c in self.cells),
            "certified_fraction": self.certified_fraction,
            "cells_certified": [c.to_dict() for c in self.cells if c.certified],
            "cells_not_certified": [c.to_dict() for c in self.cells if not c.certified],
            "cells_split": [c.to_dict() for c in self.split],
        }


def _kinds(cells: tuple[CellResult, ...]) -> dict[str, int]:
    """Cells that failed at the minimum size, counted by their evidence's kind."""
    out: dict[str, int] = {}
    for c in cells:
        if c.evidence is not None:
            out[c.evidence["kind"]] = out.get(c.evidence["kind"], 0) + 1
    return out


def check_budget(
    max_cells: int,
    min_q_deg: float,
    min_payload_kg: float,
    time_limit_s: float | None,
    min_q2_deg: float = DEFAULT_MIN_Q2_DEG,
) -> None:
    """The compute budget of :func:`scara_gym.stability.setpoint.workspace.cover_workspace`: a clear error naming
    the parameter and its range.

    Parameters
    ----------
    max_cells : int
        Certificates at most, >= 1.
    min_q_deg : float
        Narrowest width of a cell in q1* [deg], > 0.
    min_payload_kg : float
        Narrowest payload width of a cell [kg], > 0.
    time_limit_s : float or None
        No new certificate after this many seconds [s], > 0; None: no limit.
    min_q2_deg : float
        Narrowest width of a cell in q2* [deg], > 0.

    Raises
    ------
    ParameterError
        A parameter outside its range.
    """
    if isinstance(max_cells, bool) or not isinstance(max_cells, int | np.integer) or max_cells < 1:
        raise ParameterError(f"max_cells must be an integer >= 1, got {max_cells!r}")
    check_positive("min_q_deg", min_q_deg)
    check_positive("min_q2_deg", min_q2_deg)
    check_positive("min_payload_kg", min_payload_kg)
    if time_limit_s is not None:
        check_positive("time_limit_s", time_limit_s)


__all__ = [
    "BUDGET_REASON",
    "DEFAULT_MAX_CELLS",
    "DEFAULT_MIN_PAYLOAD_KG",
    "DEFAULT_MIN_Q2_DEG",
    "DEFAULT_MIN_Q_DEG",
    "DEFAULT_Q0_MAX_DEG",
    "DIMENSIONS",
    "EDGE_MARGIN",
    "NEAR_EDGE_REASON",
    "WORKSPACE_BOX",
    "Cell",
    "CellResult",
    "WorkspaceCover",
    "check_budget",
]
