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

The cells, their verdicts and the cover's defaults live in :mod:`scara_gym.stability.setpoint.cells`, the evidence of a
cell that fails at the minimum size in :mod:`scara_gym.stability.checks.workspace_diagnosis`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from scara_gym.errors import ParameterError, check_nonnegative
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, V_SAT, ArmParams, check_no_coulomb
from scara_gym.stability.checks.workspace_diagnosis import diagnose_cell, evidence_reason
from scara_gym.stability.setpoint.cells import (
    BUDGET_REASON,
    DEFAULT_MAX_CELLS,
    DEFAULT_MIN_PAYLOAD_KG,
    DEFAULT_MIN_Q2_DEG,
    DEFAULT_MIN_Q_DEG,
    DEFAULT_Q0_MAX_DEG,
    DIMENSIONS,
    EDGE_MARGIN,
    NEAR_EDGE_REASON,
    WORKSPACE_BOX,
    Cell,
    CellResult,
    WorkspaceCover,
    check_budget,
)

if TYPE_CHECKING:
    from scara_gym.controllers import JointLaw


QUICK_NOTE = " (quick search: the cell is split rather than searched further)"
"""Appended to the reason of a cell that failed the quick search (:class:`scara_gym.stability.setpoint.methods.LPV`'s
``quick``): a cell that can still be split is halved after the SDP's first form fails, since a failing cell's
full search solves several more SDPs; a cell at the minimum size always gets the full search."""


def _check_box(
    box: tuple[tuple[float, float], ...],
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """The box as three (lo, hi) float pairs, checked as a :class:`Cell` is."""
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
    for a linear I-PD), at the certificate's starting region. The cheap score that picks the split.

    Parameters
    ----------
    laws : tuple of JointLaw
        The two joint laws.
    cell : Cell
        The cell (set points [deg], payload [kg]).
    q0_max_deg : float
        Initial offset of every hold [deg].

    Returns
    -------
    float
        The sum of the relative widths (dimensionless, >= 0; 0 for point sets).
    """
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
    I-PD) only when no other is left; ties go to the widest relative to the box's unit (90 deg, 1 kg).

    Parameters
    ----------
    cell : Cell
        The cell to halve (set points [deg], payload [kg]).
    dims : list of int
        The dimensions it may be halved along (indices of :data:`DIMENSIONS`).
    laws, q0_max_deg
        As :func:`spread`.

    Returns
    -------
    int
        The dimension chosen, one of ``dims``.

    Raises
    ------
    ParameterError
        ``dims`` empty, or a dimension not 0, 1 or 2.
    """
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
    split); an arithmetic failure inside it is a 'not certified' with its reason.

    Parameters
    ----------
    laws, cell, q0_max_deg
        As :func:`spread`.
    kp : {'bounded', 'vertices'}
        The certificate's PD-gradient treatment.
    arm : ArmParams
        The arm certified (its own payload ignored: the cell's payload range is the family's).
    quick : bool
        The LPV method's fast search (:data:`QUICK_NOTE` is appended to a failure's reason).

    Returns
    -------
    CellResult
        The verdict, the certificate's margin and contraction per tick (NaN when the certificate failed), the
        reason of a failure and the seconds spent [s].

    Raises
    ------
    ParameterError
        A law, ``kp`` or arm the certificate refuses.
    """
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
    cell at the minimum size that fails, :func:`~scara_gym.stability.checks.workspace_diagnosis.diagnose_cell`."""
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
    """One cell's job with the cover's settings bound (picklable, for the worker processes): :func:`_cell_job`.

    Calling it with a :class:`Cell` returns that cell's :class:`CellResult`.

    Attributes
    ----------
    laws : tuple of JointLaw
        The two joint laws.
    q0_max_deg : float
        Initial offset of every hold [deg].
    kp : {'bounded', 'vertices'}
        The certificate's PD-gradient treatment.
    arm : ArmParams
        The arm certified (its own payload ignored).
    minimum : (float, float, float)
        The narrowest cell widths: q1* [deg], q2* [deg], payload [kg].
    edge : float
        The smallest margin at which a cell is called certified (:data:`EDGE_MARGIN`).
    """

    laws: tuple[JointLaw, JointLaw]
    q0_max_deg: float
    kp: str
    arm: ArmParams
    minimum: tuple[float, float, float]
    edge: float

    def __call__(self, cell: Cell) -> CellResult:
        return _cell_job(self.laws, cell, self.q0_max_deg, self.kp, self.arm, self.minimum, self.edge)


def default_workers() -> int:
    """Processes a cover uses by default: one per core this process may run on.

    Returns
    -------
    int
        The cores in this process's affinity mask (the CPU count where there is none), at least 1.
    """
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
    is a midpoint the halving itself would make), in breadth-first order.

    Parameters
    ----------
    box : three (lo, hi) pairs
        q1* [deg], q2* [deg], payload [kg].
    grid : three powers of two
        The number of cells per dimension (q1*, q2*, payload).

    Returns
    -------
    list of Cell
        ``grid[0] * grid[1] * grid[2]`` cells whose union is ``box``.

    Raises
    ------
    ParameterError
        ``grid`` not three integers >= 1 that are powers of two, or a range of ``box`` outside its limits.
    """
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
        carries :func:`~scara_gym.stability.checks.workspace_diagnosis.diagnose_cell`'s evidence.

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
    "QUICK_NOTE",
    "CellJob",
    "certify_cell",
    "cover_workspace",
    "default_workers",
    "split_dimension",
    "spread",
    "start_cells",
]
