"""The task certificate (reach, then hold; docs/stability/task.md) on the thesis' moves and on holds from large
offsets, for the CDM I-PD and the main job's best (tests/data/main_job_best_preset.json): writes
docs/results/task_certificate.md from the runs' JSON (docs/results/task_certificate/<preset>/*.json).

    NUMBA_NUM_THREADS=1 python experiments/task_certificate.py --run scenarios
    NUMBA_NUM_THREADS=1 python experiments/task_certificate.py --run moves --time-limit 1200
    NUMBA_NUM_THREADS=1 python experiments/task_certificate.py --preset main_best --run moves --time-limit 1200
    NUMBA_NUM_THREADS=1 python experiments/task_certificate.py --run holds
    NUMBA_NUM_THREADS=1 python experiments/task_certificate.py --run hold-offset --max-leaves 512 --time-limit 600
    NUMBA_NUM_THREADS=1 python experiments/task_certificate.py --run home-moves --max-leaves 512 --time-limit 600
    NUMBA_NUM_THREADS=1 python experiments/task_certificate.py --preset main_best --widths
    python experiments/task_certificate.py            # only rewrites the page from the stored runs
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

from scara_gym.files import open_atomic
from scara_gym.presets import THESIS_IPD, resolve_preset
from scara_gym.stability.task import TaskCell, certify_task
from scara_gym.stability.task.cell import upper_corner_leaf
from scara_gym.stability.task.certify import DEFAULT_HORIZON_S, DEFAULT_MAX_LEAVES
from scara_gym.stability.task.families import certify_family, hold_offset, home_moves, thesis_moves, thesis_scenarios


def machine() -> str:
    """The machine in words."""
    return f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def provenance() -> dict:
    """How a run was made: its command, machine, date and the certificate's horizon."""
    return {
        "command": "NUMBA_NUM_THREADS=1 python experiments/task_certificate.py " + " ".join(sys.argv[1:]),
        "machine": machine(),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "horizon_s": DEFAULT_HORIZON_S,
    }


def _provenance_lines(rec: dict) -> list[str]:
    """The command, date and machine lines of a run's section (and its horizon, for the runs that stored it)."""
    horizon = f"; task certificate horizon {rec['horizon_s']:g} s" if "horizon_s" in rec else ""
    return [f"- command: `{rec['command']}`", f"- date: {rec['date']}", f"- machine: {rec['machine']}{horizon}"]


ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results" / "task_certificate.md"
STORE = ROOT / "docs" / "results" / "task_certificate"
PRESETS = {
    "cdm_ipd": ("the CDM I-PD (`scara_gym.presets.THESIS_IPD`)", lambda: THESIS_IPD),
    "main_best": (
        "the main job's best (`scara tune --n-trials 500 --seed 0`, fuzzy I-PD: tests/data/main_job_best_preset.json)",
        lambda: resolve_preset(str(ROOT / "tests" / "data" / "main_job_best_preset.json")),
    ),
}
"""The controllers the page reports, by the name of their folder of runs."""
HOLD_GOALS = ((0.0, 0.0), (45.0, 45.0), (90.0, 90.0))
"""Set points of the large-offset holds [deg]."""
HOLD_OFFSETS = ((-5.0, 5.0),)
"""Offset boxes of the holds [deg] (both joints alike, both signs)."""


def hold_cells() -> list[TaskCell]:
    """Holds at :data:`HOLD_GOALS` from the offsets :data:`HOLD_OFFSETS` on both joints, 0 and 0.8 kg (points)."""
    return [
        TaskCell(
            start_deg=g,
            goal_deg=g,
            payload=(m, m),
            offset_deg=(o, o),
            name=f"hold at {g[0]:g} deg, offsets [{o[0]:g}, {o[1]:g}] deg, {m:g} kg",
        )
        for g in HOLD_GOALS
        for o in HOLD_OFFSETS
        for m in (0.0, 0.8)
    ]


RUNS = {
    "scenarios": ("the six thesis scenarios at their payloads (0, 0.8 kg), offsets +-0.5 deg", thesis_scenarios),
    "moves": ("thesis-moves: the three moves with the payload in [0, 1] kg, offsets +-0.5 deg", thesis_moves),
    "holds": ("holds from offsets up to 5 deg of both signs at 0, 45, 90 deg, 0 and 0.8 kg", None),
    "hold-offset": (
        "hold-offset: holds of every set point of [0, 90]^2 deg from offsets up to 20 deg, payload [0, 1] kg",
        hold_offset,
    ),
    "home-moves": (
        "home-moves: the thesis cubic from rest at (0, 0) deg to every goal of [0, 90]^2 deg, payload [0, 1] kg",
        home_moves,
    ),
}


def run(name: str, args: argparse.Namespace) -> None:
    label, cells_of = RUNS[name]
    cells = hold_cells() if cells_of is None else cells_of()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        laws = PRESETS[args.preset][1]()
        res = certify_family(laws, name, cells, max_leaves=args.max_leaves, time_limit_s=args.time_limit)
    rec = {"name": name, "label": label, "result": res.to_json(), **provenance()}
    (STORE / args.preset).mkdir(parents=True, exist_ok=True)
    with open_atomic(STORE / args.preset / f"{name}.json", "w") as fh:
        fh.write(json.dumps(rec, indent=1, allow_nan=False))


LEAF_WIDTHS = (
    (1 / 16, 1 / 8),
    (1 / 16, 1 / 32),
    (1 / 64, 1 / 8),
    (1 / 128, 1 / 8),
    (1 / 256, 1 / 8),
    (1 / 256, 1 / 32),
)
"""(payload [kg], offset [deg]) widths of the smallest leaf tried on the joint-1 move's upper corner; the first is
:func:`certify_task`'s default."""


def widths(args: argparse.Namespace) -> None:
    """The upper-corner leaf of thesis-moves' joint-1 cell (joint 2 free) at each of :data:`LEAF_WIDTHS`."""
    cell = thesis_moves()[0]
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        laws = PRESETS[args.preset][1]()
        for wm, wo in LEAF_WIDTHS:
            leaf = upper_corner_leaf(cell, (wm, wo, 0.5))[0]
            t0 = time.perf_counter()
            v = certify_task(laws, leaf, max_leaves=1)
            r = v.leaves[0].reach
            rows.append(
                {
                    "payload_width_kg": wm,
                    "offset_width_deg": wo,
                    "leaves_of_the_cell": round(cell.volume() / leaf.volume()),
                    "certified": v.certified,
                    "handoff_tick": None if r is None else r.handoff_tick,
                    "seconds": round(time.perf_counter() - t0, 1),
                    "reason": v.leaves[0].reason,
                }
            )
            print(rows[-1], flush=True)
    rec = {"cell": cell.describe(), "rows": rows, **provenance()}
    (STORE / args.preset).mkdir(parents=True, exist_ok=True)
    with open_atomic(STORE / args.preset / "widths.json", "w") as fh:
        fh.write(json.dumps(rec, indent=1, allow_nan=False))


def _widths_section(rec: dict, who: str) -> list[str]:
    """The leaf-width run's section of the page."""
    lines = [
        f"## The joint-1 move's upper-corner leaf by leaf width: {who}",
        "",
        *_provenance_lines(rec),
        f"- cell: {rec['cell']}",
        "- the leaf at the largest payload and offsets, as small as the widths allow; 'leaves of the cell': how many "
        "leaves of that size the cell holds (what a whole search at these widths could need)",
        "",
        "| payload width [kg] | offset width [deg] | leaves of the cell | certified | handoff tick | s | reason |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rec["rows"]:
        lines.append(
            f"| 1/{round(1 / r['payload_width_kg'])} | 1/{round(1 / r['offset_width_deg'])} | "
            f"{r['leaves_of_the_cell']} | {'yes' if r['certified'] else 'no'} | {r['handoff_tick'] or '-'} | "
            f"{r['seconds']:.0f} | {r['reason']} |"
        )
    lines.append("")
    return lines


def page() -> str:
    lines = [
        "# The task certificate: reach, then hold",
        "",
        "Written by `experiments/task_certificate.py` (do not edit by hand). Each cell is certified by "
        "`scara_gym.stability.task.certify_task` (docs/stability/task.md): a verified enclosure of every task of "
        "the cell, handed over to the invariant ellipsoid of a hold certificate at the goal (the set-point "
        "certificate with both joints under control, the free hold with one).",
        "",
    ]
    for tag, (who, _) in PRESETS.items():
        for name in RUNS:
            f = STORE / tag / f"{name}.json"
            if f.is_file():
                lines += _section(json.loads(f.read_text()), who)
        if (f := STORE / tag / "widths.json").is_file():
            lines += _widths_section(json.loads(f.read_text()), who)
    return "\n".join(lines) + "\n"


def _section(rec: dict, who: str) -> list[str]:
    """One run's section of the page."""
    r = rec["result"]
    lines = [
        f"## {rec['label']}: {who}",
        "",
        *_provenance_lines(rec),
        f'- verdict: **{"certified" if r["certified"] else "not certified"}** (`"certified": '
        f"{str(r['certified']).lower()}`), {100 * r['certified_fraction']:.3g} % of the family's volume, "
        f"{r['seconds']:.0f} s, budget {r['budget']}{' (ran out)' if r['budget_exhausted'] else ''}",
        "",
        "| cell | certified | leaves | handoff tick | seconds | reason |",
        "|---|---|---|---|---|---|",
    ]
    for c in r["cells"]:
        hts = [str(x.get("handoff_tick")) for x in c["leaves"] if x.get("handoff_tick") is not None]
        lines.append(
            f"| {c['cell']} | {'yes' if c['certified'] else 'no'} | {len(c['leaves'])} | "
            f"{', '.join(hts) or '-'} | {c['seconds']:.0f} | {c.get('reason', '')} |"
        )
    lines.append("")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", choices=tuple(RUNS), action="append", default=[])
    ap.add_argument("--preset", choices=tuple(PRESETS), default="cdm_ipd")
    ap.add_argument("--max-leaves", type=int, default=DEFAULT_MAX_LEAVES)
    ap.add_argument("--time-limit", type=float, default=1200.0)
    ap.add_argument("--widths", action="store_true", help="the joint-1 move's upper-corner leaf by leaf width")
    args = ap.parse_args()
    for name in args.run:
        run(name, args)
    if args.widths:
        widths(args)
    with open_atomic(PAGE, "w") as fh:
        fh.write(page())


if __name__ == "__main__":
    main()
