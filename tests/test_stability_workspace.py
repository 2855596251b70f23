"""The workspace cover: cells whose union is the box for any splitting, the verdict true iff every cell is
certified, the budget's errors, the box family's soundness (its boxes contain every set point's), the CLI's JSON,
and a certified cell attacked with nonlinear simulations."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from scara_gym.errors import ParameterError
from scara_gym.params import THESIS_ARM
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.stability.setpoint.cells import BUDGET_REASON, WORKSPACE_BOX, Cell, CellResult
from scara_gym.stability.setpoint.family import Region, TaskFamily, hold_box_family, local_family
from scara_gym.stability.setpoint.ldi import coefficient_intervals
from scara_gym.stability.setpoint.workspace import cover_workspace
from scara_gym.tuning.cli import main

BOX = WORKSPACE_BOX


def _volume(b: tuple[tuple[float, float], ...]) -> float:
    return float(np.prod([hi - lo for lo, hi in b]))


def _overlap(a: Cell, b: Cell) -> float:
    return float(
        np.prod([max(0.0, min(x[1], y[1]) - max(x[0], y[0])) for x, y in zip(a.bounds, b.bounds, strict=True)])
    )


def assert_partition(cells: list[Cell], box: tuple[tuple[float, float], ...], rng: np.random.Generator) -> None:
    """The cells' union is the box with overlaps on boundaries only: volumes add up, no pair overlaps in
    volume, every sampled point (inside, on faces and corners) lies in a cell, and no cell leaves the box."""
    assert math.isclose(sum(_volume(c.bounds) for c in cells), _volume(box), rel_tol=1e-12)
    for a, b in itertools.combinations(cells, 2):
        assert _overlap(a, b) == 0.0
    for c in cells:
        assert all(bl <= lo <= hi <= bh for (lo, hi), (bl, bh) in zip(c.bounds, box, strict=True))
    pts = [tuple(rng.uniform(lo, hi) for lo, hi in box) for _ in range(300)]
    pts += list(itertools.product(*box))
    pts += [tuple(float(x) for x in p) for c in cells for p in itertools.product(*c.bounds)]  # every cell corner
    for p in pts:
        assert any(c.contains(p) for c in cells), p


def _random_splitting(rng: np.random.Generator, n_splits: int) -> list[Cell]:
    cells = [Cell(*BOX)]
    for _ in range(n_splits):
        i = int(rng.integers(len(cells)))
        cells[i : i + 1] = list(cells[i].split(int(rng.integers(3))))
    return cells


@pytest.mark.parametrize("seed", range(6))
def test_any_splitting_partitions_the_box(seed: int) -> None:
    rng = np.random.default_rng(seed)
    assert_partition(_random_splitting(rng, int(rng.integers(0, 40))), BOX, rng)


def _fake(fails: set[int] | None = None, seed: int = 0):
    """A stand-in certificate for the splitting logic: certifies a cell by a seeded coin, or fails every cell."""
    rng = np.random.default_rng(seed)

    def certify(cell: Cell) -> CellResult:
        ok = bool(rng.random() < 0.4) if fails is None else False
        return CellResult(cell, ok, 1.0 if ok else -1.0, 0.999, "" if ok else "because", 0.0)

    return certify


@pytest.mark.parametrize("seed", range(4))
def test_the_cover_partitions_the_box_and_is_certified_iff_every_cell_is(seed: int) -> None:
    cover = cover_workspace(
        THESIS_IPD, max_cells=200, min_q_deg=22.5, min_q2_deg=22.5, min_payload_kg=0.25, certify=_fake(seed=seed)
    )
    cells = [c.cell for c in cover.cells]
    assert_partition(cells, BOX, np.random.default_rng(seed))
    assert not cover.budget_exhausted
    assert cover.certified == all(c.certified for c in cover.cells)
    for c in cover.failing():  # a failing cell is at the minimum size in every dimension
        assert c.reason == "because" and c.cell.width(0) == c.cell.width(1) == 22.5 and c.cell.width(2) == 0.25
    frac = sum(_volume(c.cell.bounds) for c in cover.cells if c.certified) / _volume(BOX)
    assert math.isclose(cover.certified_fraction, frac)
    js = cover.to_json()
    assert js["certified"] is cover.certified and js["n_cells"] == len(cells)
    assert len(js["cells_certified"]) + len(js["cells_not_certified"]) == len(cells)
    assert all("reason" in c for c in js["cells_not_certified"])
    assert len(js["cells_split"]) == len(cover.split) and all(c["split_along"] for c in js["cells_split"])
    assert len(cells) == 1 + len(cover.split)  # each halving adds one cell


def test_all_certified_is_certified_and_a_budget_that_runs_out_is_not() -> None:
    def yes(cell: Cell) -> CellResult:
        return CellResult(cell, True, 1.0, 0.999, "", 0.0)

    assert cover_workspace(THESIS_IPD, certify=yes).certified is True
    cover = cover_workspace(THESIS_IPD, max_cells=5, certify=_fake(fails=set()))
    assert cover.budget_exhausted and cover.certified is False and cover.certificates == 5
    assert_partition([c.cell for c in cover.cells], BOX, np.random.default_rng(0))  # the pending cells included
    assert {c.reason for c in cover.cells if not c.attempted} == {BUDGET_REASON}
    assert cover_workspace(THESIS_IPD, time_limit_s=1e-9, certify=yes).certified is True  # one cell covers it
    cover = cover_workspace(THESIS_IPD, time_limit_s=1e-9, certify=_fake(fails=set()))
    assert cover.certificates == 1 and cover.budget_exhausted and not cover.certified


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"max_cells": 0}, "max_cells"),
        ({"max_cells": 2.5}, "max_cells"),
        ({"max_cells": True}, "max_cells"),
        ({"min_q_deg": 0.0}, "min_q_deg"),
        ({"min_q2_deg": 0.0}, "min_q2_deg"),
        ({"min_payload_kg": -1.0}, "min_payload_kg"),
        ({"time_limit_s": 0.0}, "time_limit_s"),
        ({"time_limit_s": math.nan}, "time_limit_s"),
        ({"q0_max_deg": -0.1}, "q0_max_deg"),
        ({"kp": "no"}, "kp"),
        ({"box": ((0.0, 90.0), (90.0, 0.0), (0.0, 1.0))}, "q2_deg"),
        ({"box": ((0.0, 90.0), (0.0, 1.0))}, "box"),
        ({"box": ((0.0, 90.0), (0.0, 90.0), (-1.0, 1.0))}, "payload"),
    ],
)
def test_bad_budget_or_box_is_a_clear_error(kwargs: dict, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle):
        cover_workspace(THESIS_IPD, **kwargs)


def test_the_box_family_covers_every_set_point_of_its_box() -> None:
    fam = hold_box_family(((10.0, 40.0), (50.0, 80.0)), payload=(0.2, 0.6), q0_max_deg=0.05)
    assert fam.setpoint_range(0) == (10.0, 40.0) and fam.setpoint_range(1) == (50.0, 80.0)
    assert fam.goal_deg == ((25.0, 25.0), (65.0, 65.0)) and fam.start_deg == (25.0, 65.0)  # a hold: no move
    assert TaskFamily().setpoint_range(0) == (0.0, 90.0)  # without a box: unchanged
    assert local_family(30.0, 1.0).setpoint_range(1) == (29.0, 31.0)
    with pytest.raises(ParameterError, match="start_box_deg"):
        TaskFamily(start_box_deg=((10.0, 20.0), (0.0, 1.0)))  # start 0 outside the box
    region = Region((0.5, 0.5), (0.05, 0.05), (0.05, 0.05), (20.0, 20.0), (2.0, 2.0))
    for sp in (10.0, 17.3, 40.0):  # the box's gradient intervals contain every single hold's in it
        for j in (0, 1):
            box_iv = coefficient_intervals(THESIS_FUZZY[j], j, fam, region)
            one = coefficient_intervals(THESIS_FUZZY[j], j, local_family(sp + 40.0 * j, 0.0), region)
            for k in box_iv:
                assert box_iv[k][0] <= one[k][0] + 1e-15 and one[k][1] <= box_iv[k][1] + 1e-15


def test_cli_prints_the_cover_as_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", "--preset", "thesis", "--family", "workspace-hold", "--max-cells", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["certified"] is False and out["budget_exhausted"] is True and out["preset"] == "thesis"
    assert out["box"] == {"q1_deg": [0.0, 90.0], "q2_deg": [0.0, 90.0], "payload_kg": [0.0, 1.0]}
    assert out["certificates"] == 1 and out["n_certified"] == 0 and out["cells_certified"] == []
    cells = out["cells_not_certified"]
    assert len(cells) == 2 and all(c["reason"] == BUDGET_REASON and not c["attempted"] for c in cells)
    assert_partition(
        [Cell(tuple(c["q1_deg"]), tuple(c["q2_deg"]), tuple(c["payload_kg"])) for c in cells],
        BOX,
        np.random.default_rng(0),
    )
    assert set(out["budget"]) == {
        "start_grid",
        "max_cells",
        "min_q_deg",
        "min_q2_deg",
        "min_payload_kg",
        "time_limit_s",
    }
    (root,) = out["cells_split"]  # the whole box: not certified, its reason kept, halved along the payload
    assert root["split_along"] == "payload_kg" and "Schur" in root["reason"]


@pytest.mark.parametrize(
    "argv", [["--max-cells", "0"], ["--min-q-deg", "-1"], ["--time-limit", "0"], ["--joint", "1"], ["--family", "nope"]]
)
def test_cli_bad_budget_exits_2_with_one_line(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", "--family", "workspace-hold", *argv]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and len(cap.err.strip().splitlines()) == 1 and "Traceback" not in cap.err


ATTACK_CELL = Cell((0.0, 22.5), (67.5, 90.0), (0.75, 1.0))
ATTACK_REGION = Region(
    e_deg=(0.5, 0.5), dy_deg=(0.0905, 0.06), de_deg=(0.2274, 0.1831), w_deg_s=(20.0, 20.0), z_volt=(3.691, 2.711)
)
"""A cell of the CDM I-PD's cover and a region its certificate proves invariant (one SDP, no iteration)."""


@pytest.mark.slow
def test_a_certified_cell_survives_nonlinear_holds_inside_it() -> None:
    from scara_gym.stability.checks.workspace_attack import attack_cell, hold_tasks
    from scara_gym.stability.setpoint.certify import certify_setpoint

    q0 = 0.05
    cert = certify_setpoint(THESIS_IPD, ATTACK_CELL.family(q0), method="lpv", kp="bounded", region=ATTACK_REGION)
    assert cert.certified, cert.notes
    tasks = hold_tasks(ATTACK_CELL, 40, seed=3, q0_max_deg=q0)
    assert all(ATTACK_CELL.contains((*t.setpoint_deg, t.payload)) for t in tasks)
    res = attack_cell(THESIS_IPD, tasks, cert.region)
    assert not res.diverged.any()
    assert res.inside.all(), float(res.max_ratio.max())  # every tick inside the certified region
    assert np.all(res.final_error <= 1e-3 * q0)  # and each hold converges to its own set point
    assert np.all(res.final_error < res.initial_error)


class _Hashed:
    """A stand-in certificate that does not depend on the order of the calls (so it can run in worker processes):
    a cell is certified when a hash of its bounds says so."""

    def __call__(self, cell: Cell) -> CellResult:
        ok = hash(tuple(round(x, 9) for b in cell.bounds for x in b)) % 5 < 2
        return CellResult(cell, ok, 1.0 if ok else -1.0, 0.999, "" if ok else "because", 0.0)


def test_a_cover_in_worker_processes_is_the_cover_in_one() -> None:
    kw = {"max_cells": 200, "min_q_deg": 22.5, "min_q2_deg": 22.5, "min_payload_kg": 0.25, "certify": _Hashed()}
    one, two = cover_workspace(THESIS_IPD, workers=1, **kw), cover_workspace(THESIS_IPD, workers=2, **kw)
    assert two.workers == 2 and one.workers == 1
    assert [(c.cell, c.certified) for c in one.cells] == [(c.cell, c.certified) for c in two.cells]
    assert [c.cell for c in one.split] == [c.cell for c in two.split] and one.certificates == two.certificates
    assert_partition([c.cell for c in two.cells], BOX, np.random.default_rng(0))


@pytest.mark.parametrize(
    "box, needle",
    [
        (((0.0, 90.0), (-1e4, 1e4), (0.0, 1.0)), "q2_deg must be within \\[-180, 180\\]"),
        (((0.0, 90.0), (0.0, 90.0), (0.0, 1e6)), "payload_kg must be within \\[0, 5\\]"),
    ],
)
def test_an_absurd_box_names_the_input_and_its_range(box: tuple, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle):
        cover_workspace(THESIS_IPD, box=box)
    with pytest.raises(ParameterError, match="must be within"):
        hold_box_family(box[:2], payload=box[2])


def test_a_cell_proved_below_the_edge_margin_is_near_the_edge_and_not_certified() -> None:
    from scara_gym.stability.setpoint.workspace import CellJob

    cell = Cell((40.0, 45.0), (40.0, 45.0), (0.0, 0.1))
    job = CellJob(THESIS_IPD, 0.05, "bounded", THESIS_ARM, (1.0, 1.0, 0.01), 0.0)
    proved = job(cell)
    assert proved.certified and 0.0 < proved.margin < 1.0
    strict = dataclasses.replace(job, edge=1.0)(cell)  # a threshold above any margin of this cell
    assert not strict.certified and strict.reason.startswith("near the edge") and strict.margin == proved.margin


def test_a_failing_cell_at_the_minimum_size_carries_the_evidence_that_it_is_unstable() -> None:
    from scara_gym.stability.setpoint.workspace import CellJob

    cell = Cell((0.0, 1.0), (0.0, 1.0), (0.0, 0.1))  # the thesis preset is unstable at rest at 0 deg
    res = CellJob(THESIS_FUZZY, 0.05, "bounded", THESIS_ARM, (1.0, 1.0, 0.1), 0.05)(cell)
    assert not res.certified and res.evidence is not None
    assert res.evidence["kind"] == "unstable linearisation" and res.evidence["max_spectral_radius"] > 1.0
    assert res.reason.startswith("not stable: the loop linearised at the hold")
    assert json.loads(json.dumps(res.to_dict()))["evidence"]["kind"] == "unstable linearisation"


def test_a_cover_from_a_start_grid_partitions_the_box_and_bad_grids_are_refused() -> None:
    from scara_gym.stability.setpoint.workspace import start_cells

    first = start_cells(BOX, (1, 4, 8))
    assert len(first) == 32 and all(c.depth == 5 for c in first)
    assert_partition(first, BOX, np.random.default_rng(1))
    cover = cover_workspace(
        THESIS_IPD, start_grid=(2, 2, 4), min_q_deg=22.5, min_q2_deg=22.5, min_payload_kg=0.125, certify=_fake(seed=2)
    )
    assert_partition([c.cell for c in cover.cells], BOX, np.random.default_rng(2))
    assert all(c.cell.width(0) <= 45.0 and c.cell.width(2) <= 0.25 for c in cover.cells)
    for grid, needle in (((1, 3, 1), "powers of two"), ((1, 0, 1), "three integers"), ((1, 1), "three integers")):
        with pytest.raises(ParameterError, match=needle):
            cover_workspace(THESIS_IPD, start_grid=grid, certify=_fake())  # type: ignore[arg-type]


def test_the_quick_search_proves_what_the_full_one_proves_with_the_same_numbers() -> None:
    from scara_gym.stability.setpoint.workspace import QUICK_NOTE, certify_cell

    cell = Cell((0.0, 90.0), (0.0, 90.0), (0.0, 0.25))  # a cell of the CDM I-PD's cover (the SDP's first form)
    quick, full = (certify_cell(THESIS_IPD, cell, 0.05, "bounded", quick=q) for q in (True, False))
    assert quick.certified and full.certified
    assert (quick.margin, quick.rho_total) == (full.margin, full.rho_total)  # the same P: the same numbers
    whole = certify_cell(THESIS_IPD, Cell(*BOX), 0.05, "bounded", quick=True)  # fails: the cover halves it
    assert not whole.certified and whole.reason.endswith(QUICK_NOTE)
    with pytest.raises(ParameterError, match="quick must be True or False"):
        from scara_gym.stability.setpoint.methods import LPV

        LPV(quick="yes")  # type: ignore[arg-type]
