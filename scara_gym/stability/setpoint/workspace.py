"""Every hold of the workspace: a cover of the box of set points (q1*, q2*) [deg] x payloads [kg] by cells, each
with its own verified set-point certificate (:func:`scara_gym.stability.setpoint.certify.certify_setpoint`, method
'lpv').

A cell's family (:func:`scara_gym.stability.setpoint.family.hold_box_family`) is every hold of a set point inside the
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
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from scara_gym.errors import ParameterError, check_nonnegative, check_positive, check_within
from scara_gym.params import (
    ANGLE_MAX_DEG,
    PAYLOAD_MAX_KG,
    SAMPLE_TIME,
    THESIS_ARM,
    V_SAT,
    ArmParams,
    check_no_coulomb,
)
from scara_gym.stability.setpoint.family import TaskFamily, hold_box_family
from scara_gym.stability.setpoint.lpv.sdp import solver_environment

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
QUICK_NOTE = " (quick search: the cell is split rather than searched further)"
"""Appended to the reason of a cell that failed the quick search (:class:`scara_gym.stability.setpoint.methods.LPV`'s
``quick``): a cell that can still be split is halved after the SDP's first form fails, since a failing cell's
full search solves several more SDPs; a cell at the minimum size always gets the full search."""


@dataclass(frozen=True)
class Cell:
    """A cell of the cover: set points q1* in ``q1_deg``, q2* in ``q2_deg`` [deg], payload in ``payload_kg``
    [kg]; ``depth``: halvings from the cover's box."""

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
    evidence: dict[str, Any] | None = None
    """Why a cell at the minimum size failed (:func:`diagnose_cell`); None otherwise."""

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
        if self.evidence is not None:
            out["evidence"] = self.evidence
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
    """The compute budget of :func:`cover_workspace`: a clear error naming the parameter and its range."""
    if isinstance(max_cells, bool) or not isinstance(max_cells, int | np.integer) or max_cells < 1:
        raise ParameterError(f"max_cells must be an integer >= 1, got {max_cells!r}")
    check_positive("min_q_deg", min_q_deg)
    check_positive("min_q2_deg", min_q2_deg)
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
    from scara_gym.stability.setpoint.certify import SMALL_REGION
    from scara_gym.stability.setpoint.ldi import coefficient_intervals
    from scara_gym.stability.setpoint.lpv.plant import inertia_box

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
    laws: tuple[JointLaw, JointLaw],
    cell: Cell,
    q0_max_deg: float,
    kp: str,
    arm: ArmParams = THESIS_ARM,
    quick: bool = False,
) -> CellResult:
    """One cell's set-point certificate (the LPV method; ``quick``: its fast search, for a cell the cover can still
    split); an arithmetic failure inside it is a 'not certified' with its reason."""
    from scara_gym.stability.setpoint.certify import certify_setpoint
    from scara_gym.stability.setpoint.methods import LPV

    t0 = time.perf_counter()
    try:
        c = certify_setpoint(laws, cell.family(q0_max_deg), method=LPV(kp=kp, quick=quick), arm=arm.with_payload(0.0))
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
    if reason and quick:
        reason += QUICK_NOTE
    return CellResult(cell, bool(c.certified), float(c.margin), float(c.rho_total), reason, time.perf_counter() - t0)


DIAGNOSIS_HOLDS = 24
"""Holds :func:`diagnose_cell` simulates in a failed cell (its 8 corners with both signs of offset, then seeded)."""
DIAGNOSIS_HORIZON_S = 10.0
"""How long each of them is simulated [s] (the slowest certified mode's time constant is 3-5 s)."""
UNSTABLE_RADIUS = 1.0 + 1e-9
"""A linearisation whose spectral radius exceeds this is unstable beyond the eigensolver's error."""


def diagnose_cell(
    laws: tuple[JointLaw, JointLaw], cell: Cell, q0_max_deg: float = DEFAULT_Q0_MAX_DEG, arm: ArmParams = THESIS_ARM
) -> dict[str, Any]:
    """Why a cell at the minimum size is not certified: evidence that the failure is real, or that none was found.

    The loop is linearised at rest at the holds of the cell's 8 corners and its centre (the exact local verdict,
    :func:`scara_gym.stability.circle.certificate.local_stability` with the linearised arm at that q2 and payload), and
    :data:`DIAGNOSIS_HOLDS` holds of the cell are simulated on the nonlinear arm for :data:`DIAGNOSIS_HORIZON_S`
    (:func:`scara_gym.stability.checks.workspace_attack.attack_cell`).

    Parameters
    ----------
    laws : tuple of JointLaw
        The two joint laws.
    cell : Cell
        The cell (set points [deg], payload [kg]).
    q0_max_deg : float
        The holds' initial offset [deg].
    arm : ArmParams
        The arm (its own payload ignored).

    Returns
    -------
    dict
        ``kind``: 'unstable linearisation' (a hold of the cell is locally unstable: no certificate can exist),
        'simulated hold diverges' (one of the simulated holds diverged or grew), or 'no counterexample' (every
        linearisation is stable and every simulated hold stayed bounded: the SDP found no proof, which does not
        show that none exists); ``max_spectral_radius`` and the hold ``at`` which it occurs (q1, q2 [deg], payload
        [kg]); ``holds_simulated``, ``holds_diverged``, ``holds_grew`` (final error above the initial one);
        ``worst_final_error_deg``; ``horizon_s``.
    """
    from scara_gym.stability.checks.workspace_attack import attack_cell, hold_tasks
    from scara_gym.stability.circle.certificate import local_stability
    from scara_gym.stability.setpoint.certify import REGION_CAP

    (a0, a1), (b0, b1), (m0, m1) = cell.bounds
    points = [(a, b, m) for a in (a0, a1) for b in (b0, b1) for m in (m0, m1)]
    points.append((0.5 * (a0 + a1), 0.5 * (b0 + b1), 0.5 * (m0 + m1)))
    worst, at = -math.inf, points[0]
    for q1, q2, m in points:
        r = local_stability(laws, (q1, q2), "linear", payload=m, arm=arm.with_payload(0.0)).spectral_radius
        if r > worst:
            worst, at = float(r), (q1, q2, m)
    tasks = hold_tasks(cell, DIAGNOSIS_HOLDS, seed=0, q0_max_deg=max(q0_max_deg, 1e-6))
    with np.errstate(all="ignore"):  # a diverging hold overflows: that is its verdict, not a warning
        res = attack_cell(laws, tasks, REGION_CAP, horizon=DIAGNOSIS_HORIZON_S)
    fin = np.where(res.diverged, np.inf, res.final_error)
    grew = ~res.diverged & (res.final_error > res.initial_error)
    if worst > UNSTABLE_RADIUS:
        kind = "unstable linearisation"
    elif bool(res.diverged.any() or grew.any()):
        kind = "simulated hold diverges"
    else:
        kind = "no counterexample"
    return {
        "kind": kind,
        "max_spectral_radius": worst,
        "at": {"q1_deg": at[0], "q2_deg": at[1], "payload_kg": at[2]},
        "holds_simulated": len(tasks),
        "holds_diverged": int(res.diverged.sum()),
        "holds_grew": int(grew.sum()),
        "worst_final_error_deg": float(np.max(fin)) if np.all(np.isfinite(fin)) else None,
        "horizon_s": DIAGNOSIS_HORIZON_S,
    }


def evidence_reason(evidence: dict[str, Any], reason: str) -> str:
    """The reason of a cell that failed at the minimum size, with its :func:`diagnose_cell` evidence in words."""
    at = evidence["at"]
    where = f"({at['q1_deg']:g}, {at['q2_deg']:g}) deg, {at['payload_kg']:g} kg"
    if evidence["kind"] == "unstable linearisation":
        r = evidence["max_spectral_radius"]
        return f"not stable: the loop linearised at the hold {where} has spectral radius {r:.6f} > 1"
    if evidence["kind"] == "simulated hold diverges":
        return (
            f"not stable: {evidence['holds_diverged']} of {evidence['holds_simulated']} simulated holds diverged and "
            f"{evidence['holds_grew']} ended farther from their set point than they started"
        )
    return (
        f"{reason} (no counterexample: linearisations stable, largest spectral radius "
        f"{evidence['max_spectral_radius']:.6f} at {where}; {evidence['holds_simulated']} simulated holds bounded)"
    )


def _cell_job(
    laws: tuple[JointLaw, JointLaw],
    cell: Cell,
    q0_max_deg: float,
    kp: str,
    arm: ArmParams,
    minimum: tuple[float, float, float],
    edge: float,
) -> CellResult:
    """One cell, as a worker of the cover runs it: the certificate (its quick search while the cell can still be
    split, the full one at the minimum size), the reproducibility threshold (:data:`EDGE_MARGIN`), and, for a
    cell at the minimum size that fails, :func:`diagnose_cell`."""
    res = certify_cell(laws, cell, q0_max_deg, kp, arm, quick=bool(_splittable(cell, minimum)))
    if res.certified and res.margin < edge:
        res = dataclasses.replace(res, certified=False, reason=NEAR_EDGE_REASON.format(margin=res.margin, edge=edge))
    if not res.certified and not _splittable(cell, minimum):
        t0 = time.perf_counter()
        ev = diagnose_cell(laws, cell, q0_max_deg, arm)
        res = dataclasses.replace(
            res, evidence=ev, reason=evidence_reason(ev, res.reason), seconds=res.seconds + time.perf_counter() - t0
        )
    return res


@dataclass(frozen=True)
class CellJob:
    """One cell's job with the cover's settings bound (picklable, for the worker processes): :func:`_cell_job`."""

    laws: tuple[JointLaw, JointLaw]
    q0_max_deg: float
    kp: str
    arm: ArmParams
    minimum: tuple[float, float, float]
    edge: float

    def __call__(self, cell: Cell) -> CellResult:
        return _cell_job(self.laws, cell, self.q0_max_deg, self.kp, self.arm, self.minimum, self.edge)


def default_workers() -> int:
    """Processes a cover uses by default: one per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


class _Runner:
    """Runs cell jobs: in this process (``workers`` = 1, or a caller's own certificate) or in a pool of spawned
    processes (the SDPs are independent; spawn, since a forked child would inherit the parent's BLAS and numba
    thread pools mid-state). ``submit`` returns a handle; ``wait`` the handles done, in submission order."""

    def __init__(self, workers: int, job: Callable[[Cell], CellResult]) -> None:
        self.job, self.workers = job, workers
        self.pool: Any = None
        self.pending: list[tuple[int, Cell, Any]] = []
        self.count = 0
        if workers > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))

    @property
    def free(self) -> int:
        return (self.workers if self.pool is not None else 1) - len(self.pending)

    def submit(self, cell: Cell) -> None:
        self.count += 1
        fut = self.pool.submit(self.job, cell) if self.pool is not None else self.job(cell)
        self.pending.append((self.count, cell, fut))

    def wait(self) -> list[CellResult]:
        if self.pool is None:
            out = [r for _, _, r in self.pending]
            self.pending = []
            return out
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait([f for _, _, f in self.pending], return_when=FIRST_COMPLETED)
        out = [f.result() for _, _, f in self.pending if f in done]
        self.pending = [p for p in self.pending if p[2] not in done]
        return out

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


def start_cells(box: tuple[tuple[float, float], ...], grid: tuple[int, int, int]) -> list[Cell]:
    """The cover's first cells: ``box`` halved ``log2(grid[d])`` times along each dimension d (so every boundary
    is a midpoint the halving itself would make), in breadth-first order."""
    if len(grid) != 3 or any(isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1 for n in grid):
        raise ParameterError(f"start_grid must be three integers >= 1 (q1, q2, payload), got {grid!r}")
    if any(n & (n - 1) for n in grid):
        raise ParameterError(f"start_grid must be powers of two (each cell a halving of the box), got {grid!r}")
    cells = [Cell(*box)]  # type: ignore[arg-type]
    for d, n in enumerate(grid):
        while n > 1:
            cells = [h for c in cells for h in c.split(d)]
            n //= 2
    return cells


def _halve(
    runner: _Runner,
    root: list[Cell],
    minimum: tuple[float, float, float],
    pick: Callable[[Cell, list[int]], int],
    max_cells: int,
    time_limit_s: float | None,
    bar: Any,
) -> tuple[list[CellResult], list[CellResult], deque[Cell], bool]:
    """The cover's breadth-first halving: (leaves, halved cells, cells never attempted, budget exhausted)."""
    t0 = time.perf_counter()
    queue: deque[Cell] = deque(root)
    done: list[CellResult] = []
    split: list[CellResult] = []
    exhausted = False
    while queue or runner.pending:
        while queue and runner.free > 0 and not exhausted:
            late = time_limit_s is not None and runner.count > 0 and time.perf_counter() - t0 >= time_limit_s
            exhausted = runner.count >= max_cells or late
            if not exhausted:
                runner.submit(queue.popleft())
        if not runner.pending:
            break
        for res in runner.wait():
            if bar is not None:
                bar.update(1)
                bar.set_postfix(certified=sum(c.certified for c in done) + res.certified, queued=len(queue))
            dims = [] if res.certified else _splittable(res.cell, minimum)
            if not dims:
                done.append(res)
                continue
            d = pick(res.cell, dims)
            split.append(dataclasses.replace(res, split_along=DIMENSIONS[d]))
            queue.extend(res.cell.split(d))
    return done, split, queue, exhausted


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
    min_q2_deg: float = DEFAULT_MIN_Q2_DEG,
    progress: bool = False,
    arm: ArmParams = THESIS_ARM,
    certify: Callable[[Cell], CellResult] | None = None,
    workers: int | None = None,
    edge_margin: float = EDGE_MARGIN,
    start_grid: tuple[int, int, int] = (1, 1, 1),
) -> WorkspaceCover:
    """Cover ``box`` ((q1*, q2*) [deg], payload [kg]) cell by cell (module docstring), breadth first.

    Parameters
    ----------
    laws : tuple of JointLaw
        The two joint laws.
    box : three (lo, hi) pairs
        q1* [deg], q2* [deg], payload [kg].
    q0_max_deg : float
        Initial offset of every hold [deg].
    max_cells, min_q_deg, min_q2_deg, min_payload_kg, time_limit_s
        The budget: at most ``max_cells`` certificates, no cell narrower than ``min_q_deg`` in q1*,
        ``min_q2_deg`` in q2* [deg] and ``min_payload_kg`` [kg], no new certificate after ``time_limit_s``
        seconds (None: no limit). Cells the budget never reached are reported with :data:`BUDGET_REASON` and
        make the cover uncertified.
    kp : {'bounded', 'vertices'}
        The certificate's PD-gradient treatment.
    progress : bool
        A tqdm bar on stderr (the ``tuning`` extra).
    arm : ArmParams
        The arm certified (its own payload ignored: the cell's payload range is the family's).
    certify : callable, optional
        Replaces the certificate of a cell (for tests of the splitting); it then runs in this process in
        breadth-first order unless ``workers`` is given (it must then be picklable), and the split takes the
        widest dimension.
    workers : int, optional
        Processes certifying cells at once (default :func:`default_workers`; 1: in this process). The cover
        (its cells and verdicts) does not depend on it, unless the budget runs out.
    edge_margin : float
        A cell is called certified only with a margin of at least this (:data:`EDGE_MARGIN`).
    start_grid : three powers of two
        The cells the cover starts from, per dimension (:func:`start_cells`; default: the whole box). A finer
        start skips certificates of large cells that would fail anyway.

    Returns
    -------
    WorkspaceCover
        The leaf cells, sorted by their bounds, with their verdicts; a cell that failed at the minimum size
        carries :func:`diagnose_cell`'s evidence.

    Raises
    ------
    ParameterError
        A budget, box, ``kp``, ``workers`` or law outside its range.
    """
    check_no_coulomb(arm, "cover_workspace")
    check_budget(max_cells, min_q_deg, min_payload_kg, time_limit_s, min_q2_deg)
    check_nonnegative("q0_max_deg", q0_max_deg)
    check_nonnegative("edge_margin", edge_margin)
    if kp not in ("vertices", "bounded"):
        raise ParameterError(f"kp must be 'vertices' or 'bounded', got {kp!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1):
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    b = _check_box(box)
    start_cells(b, start_grid)  # validates the grid before any work
    minimum = (float(min_q_deg), float(min_q2_deg), float(min_payload_kg))
    if certify is None:
        from scara_gym.stability.setpoint.certify import check_setpoint_arguments
        from scara_gym.stability.setpoint.methods import LPV

        check_setpoint_arguments(laws, LPV(kp=kp), SAMPLE_TIME, V_SAT, 0.0)
        job: Callable[[Cell], CellResult] = CellJob(laws, float(q0_max_deg), kp, arm, minimum, float(edge_margin))
        n_workers = default_workers() if workers is None else int(workers)
    else:
        job, n_workers = certify, 1 if workers is None else int(workers)
    t0 = time.perf_counter()
    if certify is None:

        def pick(cell: Cell, dims: list[int]) -> int:
            return split_dimension(laws, cell, dims, q0_max_deg=q0_max_deg)
    else:

        def pick(cell: Cell, dims: list[int]) -> int:
            return max(dims, key=lambda k: cell.width(k) / (1.0 if k == 2 else 90.0))

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=max_cells, desc="workspace cells", unit="cert", leave=False)
    runner = _Runner(min(n_workers, max_cells), job)
    try:
        first = start_cells(b, start_grid)
        done, split, queue, exhausted = _halve(runner, first, minimum, pick, max_cells, time_limit_s, bar)
    finally:
        runner.close()
        if bar is not None:
            bar.close()
    done += [CellResult(c, False, math.nan, math.nan, BUDGET_REASON, 0.0, attempted=False) for c in queue]
    budget = {
        "start_grid": [int(n) for n in start_grid],
        "max_cells": int(max_cells),
        "min_q_deg": float(min_q_deg),
        "min_q2_deg": float(min_q2_deg),
        "min_payload_kg": float(min_payload_kg),
        "time_limit_s": None if time_limit_s is None else float(time_limit_s),
    }
    order = (lambda r: r.cell.bounds) if certify is None or workers is not None else None
    return WorkspaceCover(
        box=b,
        cells=tuple(sorted(done, key=order) if order else done),
        q0_max_deg=float(q0_max_deg),
        seconds=time.perf_counter() - t0,
        certificates=runner.count,
        budget_exhausted=exhausted,
        budget=budget,
        split=tuple(sorted(split, key=order) if order else split),
        workers=runner.workers if runner.pool is not None else 1,
        edge_margin=float(edge_margin),
    )


__all__ = [
    "BUDGET_REASON",
    "DEFAULT_MAX_CELLS",
    "DEFAULT_MIN_PAYLOAD_KG",
    "DEFAULT_MIN_Q2_DEG",
    "DEFAULT_MIN_Q_DEG",
    "DEFAULT_Q0_MAX_DEG",
    "DIAGNOSIS_HOLDS",
    "DIAGNOSIS_HORIZON_S",
    "DIMENSIONS",
    "EDGE_MARGIN",
    "NEAR_EDGE_REASON",
    "QUICK_NOTE",
    "WORKSPACE_BOX",
    "Cell",
    "CellJob",
    "CellResult",
    "WorkspaceCover",
    "certify_cell",
    "check_budget",
    "cover_workspace",
    "default_workers",
    "diagnose_cell",
    "evidence_reason",
    "split_dimension",
    "spread",
    "start_cells",
]
