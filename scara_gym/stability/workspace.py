"""Every hold of the workspace: a cover of the box of set points (q1*, q2*) [deg] x payloads [kg] by cells, each
with its own verified set-point certificate (:func:`scara_gym.stability.setpoint.certify_setpoint`, method 'lpv').

A cell's family (:func:`scara_gym.stability.family.hold_box_family`) is every hold of a set point inside the
cell's angle box, from rest within ``q0_max_deg`` of it (controller memory at its equilibrium), with any constant
payload of the cell's range and no load. The cells come from halving: a cell that no certificate covers is split
in two along the dimension whose wider half has the narrowest uncertainty sets (:func:`spread`: the dimension
that matters; q1 only moves the fuzzy PD map's gradient box, q2 also the inertia, the payload the inertia only),
down to a minimum width per dimension. Halving keeps the cells' union the box exactly (each split shares its midpoint),
with overlaps on boundaries only. ``certified`` is true only when every cell of the box is certified.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from scara_gym.errors import ParameterError, check_finite, check_nonnegative, check_positive
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, V_SAT, ArmParams
from scara_gym.stability.family import TaskFamily, hold_box_family

if TYPE_CHECKING:
    from scara_gym.controllers import JointLaw

DIMENSIONS = ("q1_deg", "q2_deg", "payload_kg")
"""The cover's dimensions, in the order of :attr:`Cell.bounds`."""
WORKSPACE_BOX: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
    (0.0, 90.0),
    (0.0, 90.0),
    (0.0, 1.0),
)
"""The workspace the cover certifies by default: set points [0, 90]^2 deg, payload [0, 1] kg."""
DEFAULT_Q0_MAX_DEG = 0.05
"""Initial offset of each hold [deg] (that of :data:`scara_gym.stability.family.HOLD_FAMILY`)."""
DEFAULT_MAX_CELLS = 64
"""Certificates a cover computes at most (each takes tens of seconds)."""
DEFAULT_MIN_Q_DEG = 11.25
"""Narrowest set-point width of a cell [deg] (90 / 8)."""
DEFAULT_MIN_PAYLOAD_KG = 0.125
"""Narrowest payload width of a cell [kg] (1 / 8)."""
BUDGET_REASON = "not attempted: the compute budget ran out"
"""The reason of a cell the cover never reached."""


@dataclass(frozen=True)
class Cell:
    """A cell of the cover: set points q1* in ``q1_deg``, q2* in ``q2_deg`` [deg], payload in ``payload_kg``
    [kg]; ``depth``: halvings from the cover's box."""

    q1_deg: tuple[float, float]
    q2_deg: tuple[float, float]
    payload_kg: tuple[float, float]
    depth: int = 0

    def __post_init__(self) -> None:
        for name, (lo, hi) in zip(DIMENSIONS, self.bounds, strict=True):
            check_finite(name, lo)
            check_finite(name, hi)
            if lo > hi:
                raise ParameterError(f"{name} must be an ordered pair (lo <= hi), got {(lo, hi)}")
        check_nonnegative("payload_kg[0]", self.payload_kg[0])

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """(q1, q2, payload) ranges, in :data:`DIMENSIONS` order."""
        return (self.q1_deg, self.q2_deg, self.payload_kg)

    def width(self, d: int) -> float:
        """Width of dimension ``d`` (deg or kg)."""
        lo, hi = self.bounds[d]
        return hi - lo

    def split(self, d: int) -> tuple[Cell, Cell]:
        """The two halves along dimension ``d``; they share the midpoint exactly."""
        if d not in (0, 1, 2):
            raise ParameterError(f"dimension must be 0, 1 or 2 ({', '.join(DIMENSIONS)}), got {d!r}")
        lo, hi = self.bounds[d]
        mid = 0.5 * (lo + hi)
        b0, b1 = list(self.bounds), list(self.bounds)
        b0[d], b1[d] = (lo, mid), (mid, hi)
        return Cell(*b0, depth=self.depth + 1), Cell(*b1, depth=self.depth + 1)  # type: ignore[misc]

    def family(self, q0_max_deg: float = DEFAULT_Q0_MAX_DEG) -> TaskFamily:
        """The cell's task family: every hold of a set point of the cell (module docstring)."""
        return hold_box_family((self.q1_deg, self.q2_deg), payload=self.payload_kg, q0_max_deg=q0_max_deg)

    def contains(self, point: tuple[float, float, float]) -> bool:
        """Whether (q1*, q2*, payload) lies in the closed cell."""
        return all(lo <= x <= hi for x, (lo, hi) in zip(point, self.bounds, strict=True))

    def to_dict(self) -> dict[str, Any]:
        """JSON form: the three ranges and the depth."""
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
    (:data:`DIMENSIONS`) a failed cell was halved along ('' for a leaf)."""

    cell: Cell
    certified: bool
    margin: float
    rho_total: float
    reason: str
    seconds: float
    attempted: bool = True
    split_along: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON form (non-finite floats as null)."""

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
        return out


@dataclass(frozen=True)
class WorkspaceCover:
    """Result of :func:`cover_workspace`: the leaf cells (their union is ``box``) with their verdicts.

    ``certified``: every cell certified (so every hold of ``box`` is); false when a cell failed at the minimum
    size or the budget ran out (``budget_exhausted``). ``certificates``: certificates computed; ``split``: the
    cells that failed and were halved, with their reasons (not part of the cover)."""

    box: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    cells: tuple[CellResult, ...]
    q0_max_deg: float
    seconds: float
    certificates: int
    budget_exhausted: bool
    budget: dict[str, float | int | None] = field(default_factory=dict)
    split: tuple[CellResult, ...] = ()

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
        """The cells not certified (failed at the minimum size, or never reached)."""
        return tuple(c for c in self.cells if not c.certified)

    def to_json(self) -> dict[str, Any]:
        """The cover as a JSON-friendly dict: ``certified``, the box, the counts, the cells certified and not."""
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
            "n_cells": len(self.cells),
            "n_certified": sum(c.certified for c in self.cells),
            "certified_fraction": self.certified_fraction,
            "cells_certified": [c.to_dict() for c in self.cells if c.certified],
            "cells_not_certified": [c.to_dict() for c in self.cells if not c.certified],
            "cells_split": [c.to_dict() for c in self.split],
        }


def check_budget(max_cells: int, min_q_deg: float, min_payload_kg: float, time_limit_s: float | None) -> None:
    """The compute budget of :func:`cover_workspace`: a clear error naming the parameter and its range."""
    if isinstance(max_cells, bool) or not isinstance(max_cells, int | np.integer) or max_cells < 1:
        raise ParameterError(f"max_cells must be an integer >= 1, got {max_cells!r}")
    check_positive("min_q_deg", min_q_deg)
    check_positive("min_payload_kg", min_payload_kg)
    if time_limit_s is not None:
        check_positive("time_limit_s", time_limit_s)


def _check_box(
    box: tuple[tuple[float, float], ...],
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    if len(box) != 3:
        raise ParameterError(f"box must give three ranges ({', '.join(DIMENSIONS)}), got {len(box)}")
    b = tuple((float(lo), float(hi)) for lo, hi in box)
    Cell(*b)  # type: ignore[arg-type]  # validates the ranges
    return b  # type: ignore[return-value]


def _splittable(cell: Cell, minimum: tuple[float, float, float]) -> list[int]:
    """Dimensions whose halves are still at least the minimum width."""
    return [d for d in (0, 1, 2) if cell.width(d) / 2.0 >= minimum[d] * (1.0 - 1e-12)]


def spread(laws: tuple[JointLaw, JointLaw], cell: Cell, q0_max_deg: float = DEFAULT_Q0_MAX_DEG) -> float:
    """How wide the cell's uncertainty sets are: the relative widths (width / |centre|) of the inverse-inertia
    box's three entries (q2, payload) plus those of the PD map's gradient intervals per joint (q1, q2; points
    for a linear I-PD), at the certificate's starting region. The cheap score that picks the split."""
    from scara_gym.stability.ldi import coefficient_intervals
    from scara_gym.stability.lpv import inertia_box
    from scara_gym.stability.setpoint import SMALL_REGION

    fam = cell.family(q0_max_deg)
    pad = SMALL_REGION.e_deg[1] + 2.0 * SAMPLE_TIME * SMALL_REGION.w_deg_s[1]
    q2_lo, q2_hi = fam.setpoint_range(1)
    box = inertia_box(THESIS_ARM, q2_lo - pad, q2_hi + pad, *fam.payload, n_grid=33, m_grid=33)
    total = float(np.sum((box.hi - box.lo) / np.maximum(np.abs(0.5 * (box.hi + box.lo)), 1e-300)))
    for j in (0, 1):
        iv = coefficient_intervals(laws[j], j, fam, SMALL_REGION)
        for k in ("kP1", "kP2"):
            lo, hi = iv[k]
            total += (hi - lo) / max(abs(0.5 * (hi + lo)), 1e-300)
    return total


def split_dimension(
    laws: tuple[JointLaw, JointLaw], cell: Cell, dims: list[int], *, q0_max_deg: float = DEFAULT_Q0_MAX_DEG
) -> int:
    """The dimension of ``dims`` to halve ``cell`` along: the one whose wider half has the smallest
    :func:`spread`; a dimension the uncertainty sets do not depend on (both halves as the cell: q1 for a linear
    I-PD) only when no other is left; ties go to the widest relative to the box's unit (90 deg, 1 kg)."""
    if not dims:
        raise ParameterError("dims must name at least one dimension to split")
    parent = spread(laws, cell, q0_max_deg)
    unit = (90.0, 90.0, 1.0)
    scored = []
    for d in dims:
        worst = max(spread(laws, h, q0_max_deg) for h in cell.split(d))
        inert = abs(worst - parent) <= 1e-12 * max(1.0, parent)
        scored.append((inert, worst, -cell.width(d) / unit[d], d))
    return min(scored)[3]


def certify_cell(
    laws: tuple[JointLaw, JointLaw], cell: Cell, q0_max_deg: float, kp: str, arm: ArmParams = THESIS_ARM
) -> CellResult:
    """One cell's set-point certificate (the LPV method); an arithmetic failure inside it is a 'not certified' with
    its reason."""
    from scara_gym.stability.setpoint import certify_setpoint

    t0 = time.perf_counter()
    try:
        c = certify_setpoint(laws, cell.family(q0_max_deg), method="lpv", kp=kp, arm=arm.with_payload(0.0))
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        return CellResult(
            cell,
            False,
            math.nan,
            math.nan,
            f"the certificate failed: {type(exc).__name__}: {exc}",
            time.perf_counter() - t0,
        )
    reason = "" if c.certified else ("; ".join(c.notes) or f"margin {c.margin:.3g} <= 0")
    return CellResult(cell, bool(c.certified), float(c.margin), float(c.rho_total), reason, time.perf_counter() - t0)


def cover_workspace(
    laws: tuple[JointLaw, JointLaw],
    *,
    box: tuple[tuple[float, float], ...] = WORKSPACE_BOX,
    q0_max_deg: float = DEFAULT_Q0_MAX_DEG,
    max_cells: int = DEFAULT_MAX_CELLS,
    min_q_deg: float = DEFAULT_MIN_Q_DEG,
    min_payload_kg: float = DEFAULT_MIN_PAYLOAD_KG,
    time_limit_s: float | None = None,
    kp: str = "bounded",
    progress: bool = False,
    arm: ArmParams = THESIS_ARM,
    certify: Callable[[Cell], CellResult] | None = None,
) -> WorkspaceCover:
    """Cover ``box`` ((q1*, q2*) [deg], payload [kg]) cell by cell (module docstring), breadth first.

    Budget: at most ``max_cells`` certificates, no cell narrower than ``min_q_deg`` / ``min_payload_kg``, no new
    certificate after ``time_limit_s`` seconds (the first always runs; None: no limit); cells the budget never
    reached are reported with :data:`BUDGET_REASON` and make the cover uncertified. ``kp``: the certificate's
    PD-gradient treatment. ``progress``: a tqdm bar on stderr (the ``tuning`` extra). ``arm``: the arm
    certified (its own payload ignored: the cell's payload range is the family's). ``certify``: replaces the
    certificate of a cell (for tests of the splitting); it then also picks the widest dimension to split."""
    check_budget(max_cells, min_q_deg, min_payload_kg, time_limit_s)
    check_nonnegative("q0_max_deg", q0_max_deg)
    if kp not in ("vertices", "bounded"):
        raise ParameterError(f"kp must be 'vertices' or 'bounded', got {kp!r}")
    b = _check_box(box)
    if certify is None:
        from scara_gym.stability.methods import LPV
        from scara_gym.stability.setpoint import check_setpoint_arguments

        check_setpoint_arguments(laws, LPV(kp=kp), SAMPLE_TIME, V_SAT, 0.0)
    minimum = (float(min_q_deg), float(min_q_deg), float(min_payload_kg))
    t0 = time.perf_counter()
    queue: deque[Cell] = deque([Cell(*b)])  # type: ignore[arg-type]
    done: list[CellResult] = []
    split: list[CellResult] = []
    n_cert = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=max_cells, desc="workspace cells", unit="cert", leave=False)
    exhausted = False
    try:
        while queue:
            late = time_limit_s is not None and n_cert > 0 and time.perf_counter() - t0 >= time_limit_s
            if n_cert >= max_cells or late:
                exhausted = True
                break
            cell = queue.popleft()
            res = certify(cell) if certify is not None else certify_cell(laws, cell, q0_max_deg, kp, arm)
            n_cert += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(certified=sum(c.certified for c in done) + res.certified, queued=len(queue))
            dims = [] if res.certified else _splittable(cell, minimum)
            if res.certified or not dims:
                done.append(res)
                continue
            if certify is not None:
                d = max(dims, key=lambda k: cell.width(k) / (1.0 if k == 2 else 90.0))
            else:
                d = split_dimension(laws, cell, dims, q0_max_deg=q0_max_deg)
            split.append(dataclasses.replace(res, split_along=DIMENSIONS[d]))
            queue.extend(cell.split(d))
    finally:
        if bar is not None:
            bar.close()
    done += [CellResult(c, False, math.nan, math.nan, BUDGET_REASON, 0.0, attempted=False) for c in queue]
    budget = {
        "max_cells": int(max_cells),
        "min_q_deg": float(min_q_deg),
        "min_payload_kg": float(min_payload_kg),
        "time_limit_s": None if time_limit_s is None else float(time_limit_s),
    }
    return WorkspaceCover(
        box=b,
        cells=tuple(done),
        q0_max_deg=float(q0_max_deg),
        seconds=time.perf_counter() - t0,
        certificates=n_cert,
        budget_exhausted=exhausted,
        budget=budget,
        split=tuple(split),
    )


__all__ = [
    "BUDGET_REASON",
    "DEFAULT_MAX_CELLS",
    "DEFAULT_MIN_PAYLOAD_KG",
    "DEFAULT_MIN_Q_DEG",
    "DEFAULT_Q0_MAX_DEG",
    "DIMENSIONS",
    "WORKSPACE_BOX",
    "Cell",
    "CellResult",
    "WorkspaceCover",
    "certify_cell",
    "check_budget",
    "cover_workspace",
    "split_dimension",
    "spread",
]
