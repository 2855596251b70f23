"""Every hold of the workspace: the cell cover (:func:`scara_gym.stability.workspace.cover_workspace`) of set points
[0, 90]^2 deg x payload [0, 1] kg for the CDM I-PD, the main job's best preset and (optionally) the thesis
neighbourhood's sets locally stable at every set point of [0, 90]^2 at 0 and 1 kg; writes
docs/results/workspace_hold.md from the covers' JSON (docs/results/workspace_hold/*.json).

    NUMBA_NUM_THREADS=1 python experiments/workspace_hold.py --run ipd --time-limit 1500
    NUMBA_NUM_THREADS=1 python experiments/workspace_hold.py --run best --best rep/best_preset.json
    NUMBA_NUM_THREADS=1 python experiments/workspace_hold.py --run neighbourhood --max-cells 8
    python experiments/workspace_hold.py            # only rewrites the page from the stored covers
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

import numpy as np

from scara_gym.files import open_atomic
from scara_gym.presets import THESIS_IPD, resolve_preset, thesis_neighbourhood
from scara_gym.stability.workspace import (
    DEFAULT_MAX_CELLS,
    DEFAULT_MIN_PAYLOAD_KG,
    DEFAULT_MIN_Q_DEG,
    DEFAULT_Q0_MAX_DEG,
    Cell,
    certify_cell,
    cover_workspace,
)

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results" / "workspace_hold.md"
STORE = ROOT / "docs" / "results" / "workspace_hold"
GRID_DEG = tuple(float(x) for x in np.arange(0.0, 91.0, 10.0))
"""The 10 deg grid of the neighbourhood's ceiling (locally stable at every set point, 0 and 1 kg)."""


def machine() -> str:
    """The machine in words."""
    return f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def _save(name: str, label: str, cover: dict, args: argparse.Namespace, extra: dict | None = None) -> None:
    STORE.mkdir(parents=True, exist_ok=True)
    cmd = "NUMBA_NUM_THREADS=1 python experiments/workspace_hold.py " + " ".join(sys.argv[1:])
    rec = {
        "name": name,
        "label": label,
        "cover": cover,
        "command": cmd,
        "machine": machine(),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        **(extra or {}),
    }
    with open_atomic(STORE / f"{name}.json", "w") as fh:
        fh.write(json.dumps(rec, indent=1, allow_nan=False))


def _budget(args: argparse.Namespace) -> dict:
    return {
        "max_cells": args.max_cells,
        "min_q_deg": args.min_q_deg,
        "min_payload_kg": args.min_payload_kg,
        "time_limit_s": args.time_limit,
    }


def ceiling_sets(n: int, seed: int) -> list[int]:
    """Indices of the neighbourhood's sets locally stable at every set point of the 10 deg grid at 0 and 1 kg."""
    from scara_gym.stability import local_stability

    sets = thesis_neighbourhood(n, seed)
    out = []
    for i, s in enumerate(sets):
        if all(local_stability(s, (a, b), payload=m).stable for m in (0.0, 1.0) for a in GRID_DEG for b in GRID_DEG):
            out.append(i)
    return out


def run(args: argparse.Namespace) -> None:
    """Compute the covers asked for and store their JSON."""
    if args.run in ("ipd", "all"):
        c = cover_workspace(THESIS_IPD, progress=True, **_budget(args))
        _save("cdm_ipd", "CDM I-PD (scara_gym.presets.THESIS_IPD)", c.to_json(), args)
    if args.run in ("best", "all"):
        if not args.best:
            raise SystemExit("--best FILE.json is needed for --run best")
        c = cover_workspace(resolve_preset(args.best), progress=True, **_budget(args))
        _save(
            "main_best",
            f"main job's best ({args.best_label})",
            c.to_json(),
            args,
            {"preset": json.loads(Path(args.best).read_text())},
        )
    if args.run == "probe":  # minimum-size cells at the workspace's corners: can the smallest cell certify?
        if not args.best:
            raise SystemExit("--best FILE.json is needed for --run probe")
        laws = resolve_preset(args.best)
        w, m = args.min_q_deg, args.min_payload_kg
        cells = [
            Cell((0.0, w), (0.0, w), (0.0, m)),
            Cell((90.0 - w, 90.0), (90.0 - w, 90.0), (1.0 - m, 1.0)),
            Cell((0.0, w), (90.0 - w, 90.0), (1.0 - m, 1.0)),
        ][args.probe]
        res = certify_cell(laws, cells, DEFAULT_Q0_MAX_DEG, "bounded")
        _save(
            f"probe_{args.probe}",
            f"main job's best, one minimum cell (probe {args.probe})",
            {"cell": res.to_dict()},
            args,
        )
    if args.run in ("neighbourhood", "all"):
        t0 = time.perf_counter()
        idx = ceiling_sets(300, 1)
        t_ceiling = time.perf_counter() - t0
        sets = thesis_neighbourhood(300, 1)
        covers = {}
        for i in idx[: args.n_neighbours]:
            if args.total_time is not None and time.perf_counter() - t0 >= args.total_time:
                break
            c = cover_workspace(sets[i], progress=True, **_budget(args))
            covers[str(i)] = c.to_json()
            print(f"neighbourhood set {i}: certified {c.certified}, {c.certified_fraction:.3f} of the box", flush=True)
        _save(
            "neighbourhood",
            "thesis neighbourhood (300 sets, seed 1): the sets locally stable at every set point "
            "of the 10 deg grid of [0, 90]^2 at 0 and 1 kg",
            {},
            args,
            {"ceiling_indices": idx, "ceiling_seconds": round(t_ceiling, 1), "covers": covers},
        )


def _fmt_cell(c: dict) -> str:
    q1, q2, m = c["q1_deg"], c["q2_deg"], c["payload_kg"]
    return f"[{q1[0]:g}, {q1[1]:g}] x [{q2[0]:g}, {q2[1]:g}] deg, [{m[0]:g}, {m[1]:g}] kg"


def _cover_section(cv: dict) -> list[str]:
    out = [
        f'- verdict: **{"certified" if cv["certified"] else "not certified"}** (`"certified": '
        f"{str(cv['certified']).lower()}`); {cv['n_certified']} of {cv['n_cells']} cells certified, "
        f"{100.0 * cv['certified_fraction']:.1f} % of the box's volume; {cv['certificates']} certificates in "
        f"{cv['seconds']:.0f} s; budget {cv['budget']}{' (ran out)' if cv['budget_exhausted'] else ''}",
        "",
    ]
    tally: dict[str, int] = {}
    for c in cv["cells_not_certified"] + cv.get("cells_split", []):
        tally[c["reason"]] = tally.get(c["reason"], 0) + 1
    if tally:
        out += ["Why cells failed (cells not certified and cells halved, by the certificate's reason):", ""]
        out += [f"- {n} x {why}" for why, n in sorted(tally.items(), key=lambda kv: -kv[1])] + [""]
    out += ["| cell (q1*, q2*, payload) | certified | margin | reason |", "|---|---|---|---|"]
    for c in cv["cells_certified"] + cv["cells_not_certified"]:
        m = "-" if c["margin"] is None else f"{c['margin']:.3g}"
        out.append(f"| {_fmt_cell(c)} | {'yes' if c['certified'] else 'no'} | {m} | {c.get('reason', '')} |")
    if cv.get("cells_split"):
        out += [
            "",
            "Cells that failed and were halved (not part of the cover):",
            "",
            "| cell | halved along | seconds | reason |",
            "|---|---|---|---|",
        ]
        out += [
            f"| {_fmt_cell(c)} | {c['split_along']} | {c['seconds']:.0f} | {c.get('reason', '')} |"
            for c in cv["cells_split"]
        ]
    return out


def write_page() -> None:
    """docs/results/workspace_hold.md from the stored covers."""
    recs = {p.stem: json.loads(p.read_text()) for p in sorted(STORE.glob("*.json"))} if STORE.exists() else {}
    lines = [
        "# Every hold of the workspace: the cell cover",
        "",
        "Written by `experiments/workspace_hold.py` (do not edit by hand). Each cell of (q1*, q2*, payload) "
        "carries one 'lpv' set-point certificate of every hold of a set point in the cell from rest within "
        "the stated offset, any payload of the cell's range, no load (docs/stability/workspace.md).",
        "",
    ]
    rows = [(recs[k]["label"], recs[k]["cover"]) for k in ("cdm_ipd", "main_best") if k in recs]
    if "neighbourhood" in recs:
        rows += [(f"neighbourhood set {i}", cv) for i, cv in recs["neighbourhood"]["covers"].items()]
    if rows:
        head = "| preset | certified | cells certified | share of the box | certificates | seconds | budget ran out |"
        lines += [head, "|---|---|---|---|---|---|---|"]
        lines += [
            f"| {lab} | {'yes' if cv['certified'] else 'no'} | {cv['n_certified']} of {cv['n_cells']} | "
            f"{100.0 * cv['certified_fraction']:.1f} % | {cv['certificates']} | {cv['seconds']:.0f} | "
            f"{'yes' if cv['budget_exhausted'] else 'no'} |"
            for lab, cv in rows
        ]
        lines.append("")
    for key in ("cdm_ipd", "main_best"):
        if key not in recs:
            continue
        r = recs[key]
        lines += [
            f"## {r['label']}",
            "",
            f"- command: `{r['command']}`",
            f"- date: {r['date']}",
            f"- machine: {r['machine']}",
            f"- offsets up to {r['cover']['q0_max_deg']:g} deg",
        ]
        if "preset" in r:
            lines.append(f"- preset: `{json.dumps(r['preset'].get('joints'))}`")
        lines += [*_cover_section(r["cover"]), ""]
    probes = [recs[k] for k in sorted(recs) if k.startswith("probe_")]
    if probes:
        lines += [
            "## The main job's best: minimum cells at the workspace's corners",
            "",
            f"- command: `{probes[0]['command']}` (and `--probe 1`, `--probe 2`)",
            f"- date: {probes[0]['date']}",
            f"- machine: {probes[0]['machine']}",
            "",
            "| cell (q1*, q2*, payload) | certified | seconds | reason |",
            "|---|---|---|---|",
        ]
        for r in probes:
            c = r["cover"]["cell"]
            lines.append(
                f"| {_fmt_cell(c)} | {'yes' if c['certified'] else 'no'} | {c['seconds']:.0f} | {c.get('reason', '')} |"
            )
        lines.append("")
    if "neighbourhood" in recs:
        r = recs["neighbourhood"]
        lines += [
            f"## {r['label']}",
            "",
            f"- command: `{r['command']}`",
            f"- date: {r['date']}",
            f"- machine: {r['machine']}",
            f"- ceiling: {len(r['ceiling_indices'])} of 300 sets (indices {r['ceiling_indices']}; "
            f"{r['ceiling_seconds']:.0f} s); covered (coarsely, within the budget): {len(r['covers'])}, "
            f"certified: {sum(cv['certified'] for cv in r['covers'].values())}",
            "",
        ]
        for i, cv in r["covers"].items():
            lines += [f"### set {i}", "", *_cover_section(cv), ""]
    with open_atomic(PAGE, "w") as fh:
        fh.write("\n".join(lines).rstrip() + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", choices=("none", "ipd", "best", "neighbourhood", "all", "probe"), default="none")
    ap.add_argument("--probe", type=int, choices=(0, 1, 2), default=0, help="which minimum cell --run probe certifies")
    ap.add_argument("--best", default=None, help="the main job's best_preset.json")
    ap.add_argument("--best-label", default="scara tune --n-trials 500 --seed 0, scara report's best_preset.json")
    ap.add_argument("--max-cells", type=int, default=DEFAULT_MAX_CELLS)
    ap.add_argument("--min-q-deg", type=float, default=DEFAULT_MIN_Q_DEG)
    ap.add_argument("--min-payload-kg", type=float, default=DEFAULT_MIN_PAYLOAD_KG)
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per cover")
    ap.add_argument("--n-neighbours", type=int, default=12, help="ceiling sets to cover")
    ap.add_argument("--total-time", type=float, default=None, help="no new neighbourhood cover after S seconds")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    if args.run != "none":
        run(args)
    write_page()


if __name__ == "__main__":
    main()
