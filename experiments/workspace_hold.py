"""Every hold of the workspace: the cell cover (:func:`scara_gym.stability.setpoint.workspace.cover_workspace`) of set
points [0, 90]^2 deg x payload [0, 1] kg for the CDM I-PD, the main job's best preset and (optionally) the thesis
neighbourhood's sets locally stable at every set point of [0, 90]^2 at 0 and 1 kg; whether a cover's verdicts
depend on the BLAS thread count; how far a last-bit change of the input moves a certificate's margin (the
reproducibility threshold); writes docs/results/workspace_hold.md from the stored JSON
(docs/results/workspace_hold/*.json).

    python experiments/workspace_hold.py --run ipd
    python experiments/workspace_hold.py --run best --best rep/best_preset.json
    python experiments/workspace_hold.py --run threads --best rep/best_preset.json   # both presets, 1 and 2 threads
    python experiments/workspace_hold.py --run noise --best rep/best_preset.json
    python experiments/workspace_hold.py --run neighbourhood --max-cells 8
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
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from scara_gym.files import open_atomic
from scara_gym.presets import THESIS_IPD, resolve_preset, thesis_neighbourhood
from scara_gym.stability.setpoint.workspace import (
    DEFAULT_MAX_CELLS,
    DEFAULT_MIN_PAYLOAD_KG,
    DEFAULT_MIN_Q2_DEG,
    DEFAULT_MIN_Q_DEG,
    DEFAULT_Q0_MAX_DEG,
    Cell,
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
    threads = os.environ.get("OPENBLAS_NUM_THREADS")
    cmd = ("" if threads is None else f"OPENBLAS_NUM_THREADS={threads} ") + "python experiments/workspace_hold.py "
    cmd += " ".join(sys.argv[1:])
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
        "min_q2_deg": args.min_q2_deg,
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


PROBE_CELLS = (
    ((0.0, 11.25), (33.75, 45.0), (0.375, 0.5)),
    ((0.0, 11.25), (56.25, 67.5), (0.875, 1.0)),
    ((78.75, 90.0), (45.0, 56.25), (0.125, 0.25)),
    ((78.75, 90.0), (22.5, 33.75), (0.75, 0.875)),
)
"""Minimum-size cells (11.25 deg x 11.25 deg x 0.125 kg) where the main job's best cover failed at larger sizes:
the middle of the q2 range and the heavy payloads."""


def _probe(args: argparse.Namespace) -> None:
    """Minimum-size cells where the main job's best cover fails: can the smallest cell certify, and if not, why?"""
    from concurrent.futures import ProcessPoolExecutor

    from scara_gym.params import THESIS_ARM
    from scara_gym.stability.setpoint.workspace import EDGE_MARGIN, CellJob, default_workers

    if not args.best:
        raise SystemExit("--best FILE.json is needed for --run probe")
    laws = resolve_preset(args.best)
    minimum = (args.min_q_deg, args.min_q2_deg, args.min_payload_kg)
    job = CellJob(laws, DEFAULT_Q0_MAX_DEG, "bounded", THESIS_ARM, minimum, EDGE_MARGIN)
    cells = [Cell(*b) for b in PROBE_CELLS]
    with ProcessPoolExecutor(default_workers()) as pool:
        results = list(pool.map(job, cells))
    for r in results:
        print(f"{r.cell.bounds}: certified {r.certified}, {r.seconds:.0f} s, {r.reason}", flush=True)
    _save(
        "probe", "main job's best, minimum cells where its cover fails", {"cells": [r.to_dict() for r in results]}, args
    )


def _child(args: argparse.Namespace) -> None:
    """One cover in this process, for --run threads (the parent sets the thread count); with ``--child-cells``,
    only those cells, each as the cover's worker certifies it (its quick or full search, the edge margin)."""
    if args.child_cells is None:
        c = cover_workspace(resolve_preset(args.best), **_budget(args))
        Path(args.child_out).write_text(json.dumps(c.to_json(), allow_nan=False))
        return
    from scara_gym.params import THESIS_ARM
    from scara_gym.stability.setpoint.workspace import EDGE_MARGIN, CellJob

    minimum = (args.min_q_deg, args.min_q2_deg, args.min_payload_kg)
    job = CellJob(resolve_preset(args.best), DEFAULT_Q0_MAX_DEG, "bounded", THESIS_ARM, minimum, EDGE_MARGIN)
    cells = [Cell(tuple(c["q1_deg"]), tuple(c["q2_deg"]), tuple(c["payload_kg"])) for c in json.loads(args.child_cells)]
    out = [job(c).to_dict() for c in cells]
    Path(args.child_out).write_text(json.dumps({"cells_certified": [], "cells_not_certified": out, "certified": None}))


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
    if args.run in SINGLE:
        SINGLE[args.run](args)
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


def _child_cover(
    preset: str, threads: int, args: argparse.Namespace, cells: list[dict] | None = None
) -> tuple[dict, float]:
    """One cover (or only ``cells``) in a fresh process with ``threads`` BLAS threads (the variable is read when
    numpy loads)."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cover.json"
        env = {**os.environ, "OPENBLAS_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)}
        cmd = [sys.executable, __file__, "--run", "child", "--best", preset, "--child-out", str(out)]
        cmd += ["--max-cells", str(args.max_cells), "--min-q-deg", str(args.min_q_deg)]
        cmd += ["--min-payload-kg", str(args.min_payload_kg), "--min-q2-deg", str(args.min_q2_deg)]
        if cells is not None:
            cmd += ["--child-cells", json.dumps(cells)]
        if args.time_limit is not None:
            cmd += ["--time-limit", str(args.time_limit)]
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, check=True)
        return json.loads(out.read_text()), time.perf_counter() - t0


def _cells(cv: dict) -> dict[tuple, dict]:
    return {
        (tuple(c["q1_deg"]), tuple(c["q2_deg"]), tuple(c["payload_kg"])): c
        for c in cv["cells_certified"] + cv["cells_not_certified"] + cv.get("cells_split", [])
        if c.get("attempted", True)
    }


def threads_sample(cover: dict, n_certified: int) -> list[dict]:
    """The cells of a stored cover that :func:`_threads` re-certifies when a whole cover is too dear: every leaf
    not certified (failed, near the edge) and ``n_certified`` certified leaves spread over the list."""
    ok = cover["cells_certified"]
    step = max(1, len(ok) // max(1, n_certified))
    return [c for c in cover["cells_not_certified"] if c.get("attempted", True)] + ok[::step][:n_certified]


def _threads(args: argparse.Namespace) -> None:
    """Each preset's cover with 1 and with 2 BLAS threads: the verdict of every cell both attempted (with
    ``--threads-sample N``, the main job's best's stored cover is sampled instead: :func:`threads_sample`)."""
    presets = [("cdm_ipd", "cdm-ipd")] + ([("main_best", args.best)] if args.best else [])
    runs = {}
    for name, preset in presets:
        cells = None
        if name == "main_best" and args.threads_sample:
            cells = threads_sample(json.loads((STORE / "main_best.json").read_text())["cover"], args.threads_sample)
        a, ta = _child_cover(preset, 1, args, cells)
        b, tb = _child_cover(preset, 2, args, cells)
        ca, cb = _cells(a), _cells(b)
        common = sorted(set(ca) & set(cb))
        same = [k for k in common if ca[k]["certified"] == cb[k]["certified"]]
        runs[name] = {
            "preset": preset,
            "seconds": [round(ta, 1), round(tb, 1)],
            "certified": [a["certified"], b["certified"]],
            "cells_compared": len(common),
            "same_verdict": len(same),
            "same_margin": sum(ca[k]["margin"] == cb[k]["margin"] for k in common),
            "differing": [_fmt_cell(ca[k]) for k in common if k not in same],
            "scope": "whole cover" if cells is None else f"{len(cells)} cells of the stored cover (threads_sample)",
        }
        print(f"{name}: {len(same)} of {len(common)} cells with the same verdict", flush=True)
    _save("threads", "the cover's verdicts with 1 and with 2 BLAS threads", {}, args, {"runs": runs})


NOISE_REL = (1e-13, -1e-13, 2e-13, -2e-13, 3e-13, -3e-13, 5e-13, -5e-13, 1e-12, -1e-12)
"""Relative changes of m2 and T1 that :func:`_noise` makes: a few units in the last place of the inputs."""


def _noise(args: argparse.Namespace) -> None:
    """How far a last-bit change of the arm moves a certified cell's margin: the basis of EDGE_MARGIN."""
    import dataclasses

    from scara_gym.params import THESIS_ARM
    from scara_gym.stability.setpoint.certify import certify_setpoint

    cases = [("CDM I-PD", THESIS_IPD, Cell((0.0, 90.0), (0.0, 90.0), (0.0, 0.25)))]
    if args.best:
        cases.append(("main job's best", resolve_preset(args.best), Cell((0.0, 90.0), (0.0, 22.5), (0.25, 0.5))))
    rows = []
    for label, laws, cell in cases:
        margins, rhos = [], []
        for rel in (0.0, *NOISE_REL):
            arm = dataclasses.replace(THESIS_ARM, m2=THESIS_ARM.m2 * (1 + rel), T1=THESIS_ARM.T1 * (1 - rel))
            c = certify_setpoint(laws, cell.family(DEFAULT_Q0_MAX_DEG), method="lpv", kp="bounded", arm=arm)
            margins.append(c.margin)
            rhos.append(c.rho_total)
            print(f"{label} rel {rel:g}: certified {c.certified}, margin {c.margin:.4f}", flush=True)
        rows.append(
            {"label": label, "cell": cell.to_dict(), "rel": [0.0, *NOISE_REL], "margin": margins, "rho_total": rhos}
        )
    _save("noise", "a certified cell's margin under last-bit changes of the arm (m2, T1)", {}, args, {"rows": rows})


def _fmt_cell(c: dict) -> str:
    q1, q2, m = c["q1_deg"], c["q2_deg"], c["payload_kg"]
    return f"[{q1[0]:g}, {q1[1]:g}] x [{q2[0]:g}, {q2[1]:g}] deg, [{m[0]:g}, {m[1]:g}] kg"


def _table(head: tuple[str, ...], rows: Iterable[Iterable[object]]) -> list[str]:
    """A Markdown table: the header, the separator and one line per row."""
    return [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(map(str, row)) + " |" for row in rows),
    ]


def _provenance(r: dict) -> list[str]:
    """A record's command, date and machine, one bullet each."""
    return [f"- command: `{r['command']}`", f"- date: {r['date']}", f"- machine: {r['machine']}"]


def _margin(c: dict) -> str:
    return "-" if c["margin"] is None else f"{c['margin']:.3g}"


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def _cover_section(cv: dict) -> list[str]:
    out = [
        f'- verdict: **{"certified" if cv["certified"] else "not certified"}** (`"certified": '
        f"{str(cv['certified']).lower()}`); {cv['n_certified']} of {cv['n_cells']} cells certified, "
        f"{100.0 * cv['certified_fraction']:.1f} % of the box's volume; {cv['certificates']} certificates in "
        f"{cv['seconds']:.0f} s; budget {cv['budget']}{' (ran out)' if cv['budget_exhausted'] else ''}",
        "",
    ]
    env = cv.get("environment")
    if env:
        libs = ", ".join(f"{k} {v}" for k, v in env["libraries"].items())
        blas = "; ".join(f"{b['api']} {b['version']} ({b['threads']} threads loaded)" for b in env["blas"])
        out[-1:-1] = [
            f"- {cv.get('workers', 1)} worker processes; each certificate single-threaded (BLAS and solver: "
            f"{env['certificate_threads']} and {env['solver_threads']} threads); libraries: {libs}; BLAS: {blas}; "
            f"thread variables: {env['threads_env']}; {env['machine']}",
            f"- a cell is called certified only with a margin of at least {cv.get('edge_margin')} "
            f"(the reproducibility threshold: section 'Reproducibility' below); near the edge: "
            f"{cv.get('n_near_edge', 0)}; failed at the minimum size: {cv.get('n_failed_at_minimum', 0)} "
            f"({', '.join(f'{n} {k}' for k, n in cv.get('failures_by_kind', {}).items()) or 'none'})",
        ]
    tally: dict[str, int] = {}
    for c in cv["cells_not_certified"] + cv.get("cells_split", []):
        why = c["reason"].split(" (no counterexample")[0]
        why = "near the edge" if why.startswith("near the edge") else why
        tally[why] = tally.get(why, 0) + 1
    if tally:
        out += ["Why cells failed (cells not certified and cells halved, by the certificate's reason):", ""]
        out += [f"- {n} x {why}" for why, n in sorted(tally.items(), key=lambda kv: -kv[1])] + [""]
    out += _table(
        ("cell (q1*, q2*, payload)", "certified", "margin", "reason"),
        [
            (_fmt_cell(c), _yes(c["certified"]), _margin(c), c.get("reason", ""))
            for c in cv["cells_certified"] + cv["cells_not_certified"]
        ],
    )
    if cv.get("cells_split"):
        out += ["", "Cells that failed and were halved (not part of the cover):", ""]
        out += _table(
            ("cell", "halved along", "seconds", "reason"),
            [(_fmt_cell(c), c["split_along"], f"{c['seconds']:.0f}", c.get("reason", "")) for c in cv["cells_split"]],
        )
    return out


def _reproducibility(recs: dict) -> list[str]:
    """The page's section on the BLAS thread count and the last-bit noise of the margins."""
    if "threads" not in recs and "noise" not in recs:
        return []
    out = ["## Reproducibility", ""]
    if "threads" in recs:
        r = recs["threads"]
        out += [
            f"The same cover in two fresh processes, with `OPENBLAS_NUM_THREADS=1` and `=2` (command `{r['command']}`, "
            f"{r['date']}, {r['machine']}):",
            "",
        ]
        out += _table(
            (
                "preset",
                "what was re-run",
                "cells attempted by both",
                "same verdict",
                "same margin (bitwise)",
                "verdict 1 / 2 threads",
                "seconds",
            ),
            [
                (
                    name,
                    x.get("scope", "whole cover"),
                    x["cells_compared"],
                    x["same_verdict"],
                    x["same_margin"],
                    " / ".join("-" if v is None else str(v) for v in x["certified"]),
                    f"{x['seconds'][0]:.0f} / {x['seconds'][1]:.0f}",
                )
                for name, x in r["runs"].items()
            ],
        )
        out.append("")
    if "noise" in recs:
        r = recs["noise"]
        out += [
            "A certified cell's margin when the arm's m2 and T1 change by a few units in the last place (relative "
            f"changes {NOISE_REL}), as another BLAS, CPU kernel or solver release could change an intermediate "
            f"result (command `{r['command']}`, {r['date']}):",
            "",
        ]
        rows = []
        for row in r["rows"]:
            m = [x for x in row["margin"][1:] if x is not None]
            spread = max([*m, row["margin"][0]]) - min([*m, row["margin"][0]])
            rows.append(
                (
                    row["label"],
                    _fmt_cell(row["cell"]),
                    f"{row['margin'][0]:.4f}",
                    f"{min(m):.4f}, {max(m):.4f}",
                    f"{spread:.4f}",
                )
            )
        out += _table(("preset", "cell", "margin unchanged", "margins perturbed (min, max)", "spread"), rows)
        out += [
            "",
            "The SDP's candidate P moves with such changes (its objective is flat near the optimum), and the margin "
            "with it; the cover therefore calls a cell certified only when its margin exceeds "
            "`scara_gym.stability.setpoint.workspace.EDGE_MARGIN`, which is above the spread measured here, and "
            "reports cells proved with less as near the edge. Within one machine the verdicts do not depend on the "
            "thread count: each certificate runs with one BLAS thread and one solver thread.",
            "",
        ]
    return out


def _refined(recs: dict) -> list[str]:
    """Where the coarse cover's minimum cells failed: are they covered by certified cells of the default cover?"""
    if "main_best" not in recs or "main_best_coarse" not in recs:
        return []
    fine = recs["main_best"]["cover"]["cells_certified"]
    coarse = recs["main_best_coarse"]["cover"]
    failed = [c for c in coarse["cells_not_certified"] if c.get("attempted", True)]

    def overlap(a: dict, b: dict) -> float:
        return float(
            np.prod(
                [max(0.0, min(a[k][1], b[k][1]) - max(a[k][0], b[k][0])) for k in ("q1_deg", "q2_deg", "payload_kg")]
            )
        )

    def width(c: dict, k: str) -> float:
        return c[k][1] - c[k][0]

    over = [c for f in failed for c in fine if overlap(c, f) > 0.0]
    filled = sum(abs(sum(overlap(c, f) for c in fine) - overlap(f, f)) <= 1e-9 * overlap(f, f) for f in failed)
    kinds: dict[str, int] = {}
    for f in failed:
        k = (f.get("evidence") or {}).get("kind", "near the edge" if f["reason"].startswith("near") else "none")
        kinds[k] = kinds.get(k, 0) + 1
    if not over:
        return []
    q1 = sorted({width(c, "q1_deg") for c in over})
    q2 = sorted({width(c, "q2_deg") for c in over})
    pm = sorted({width(c, "payload_kg") for c in over})
    b = coarse["budget"]
    q2_min = b.get("min_q2_deg", b["min_q_deg"])
    why = (
        ": what failed was the cell's width in q2*, the angle that sets the inertia, not the controller"
        if filled == len(failed) and max(q2) < q2_min
        else ""
    )
    return [
        f"The coarse cover's {len(failed)} cells that were not certified at its minimum size ({b['min_q_deg']:g} deg x "
        f"{q2_min:g} deg x {b['min_payload_kg']:g} kg; evidence: "
        + ", ".join(f"{n} {k}" for k, n in kinds.items())
        + f") are, {filled} of {len(failed)}, covered in the default cover by certified cells "
        f"{', '.join(f'{w:g}' for w in q2)} deg wide in q2* (and {', '.join(f'{w:g}' for w in q1)} deg in q1*, "
        f"{', '.join(f'{w:g}' for w in pm)} kg){why}.",
        "",
    ]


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
    rows = [(recs[k]["label"], recs[k]["cover"]) for k in COVERS if k in recs]
    if "neighbourhood" in recs:
        rows += [(f"neighbourhood set {i}", cv) for i, cv in recs["neighbourhood"]["covers"].items()]
    if rows:
        lines += _table(
            (
                "preset",
                "certified",
                "cells certified",
                "share of the box",
                "certificates",
                "seconds",
                "budget ran out",
            ),
            [
                (
                    lab,
                    _yes(cv["certified"]),
                    f"{cv['n_certified']} of {cv['n_cells']}",
                    f"{100.0 * cv['certified_fraction']:.1f} %",
                    cv["certificates"],
                    f"{cv['seconds']:.0f}",
                    _yes(cv["budget_exhausted"]),
                )
                for lab, cv in rows
            ],
        )
        lines.append("")
    lines += _refined(recs)
    for key in COVERS:
        if key not in recs:
            continue
        r = recs[key]
        lines += [f"## {r['label']}", "", *_provenance(r), f"- offsets up to {r['cover']['q0_max_deg']:g} deg"]
        if "preset" in r:
            lines.append(f"- preset: `{json.dumps(r['preset'].get('joints'))}`")
        lines += [*_cover_section(r["cover"]), ""]
    lines += _reproducibility(recs)
    if "probe" in recs:
        r = recs["probe"]
        lines += ["## The main job's best: minimum cells where its cover fails", "", *_provenance(r), ""]
        lines += _table(
            ("cell (q1*, q2*, payload)", "certified", "margin", "seconds", "reason"),
            [
                (_fmt_cell(c), _yes(c["certified"]), _margin(c), f"{c['seconds']:.0f}", c.get("reason", ""))
                for c in r["cover"]["cells"]
            ],
        )
        lines.append("")
    if "neighbourhood" in recs:
        r = recs["neighbourhood"]
        lines += [
            f"## {r['label']}",
            "",
            *_provenance(r),
            f"- ceiling: {len(r['ceiling_indices'])} of 300 sets (indices {r['ceiling_indices']}; "
            f"{r['ceiling_seconds']:.0f} s); covered (coarsely, within the budget): {len(r['covers'])}, "
            f"certified: {sum(cv['certified'] for cv in r['covers'].values())}",
            "",
        ]
        for i, cv in r["covers"].items():
            lines += [f"### set {i}", "", *_cover_section(cv), ""]
    with open_atomic(PAGE, "w") as fh:
        fh.write("\n".join(lines).rstrip() + "\n")


COVERS = ("cdm_ipd", "main_best", "main_best_coarse")
"""The stored covers the page shows, in its order."""


def _store(args: argparse.Namespace) -> None:
    """Store a cover made by ``scara stability --preset FILE --family workspace-hold --json`` (``--cover``) as the
    main job's best, with the command that made it (``--cover-command``)."""
    cover = json.loads(Path(args.cover).read_text())
    cover.pop("preset", None)
    rec = {"preset": json.loads(Path(args.best).read_text())} if args.best else {}
    rec["command"] = args.cover_command  # the command that made the cover, not this script's (extra keys win)
    name = args.store_name
    label = f"main job's best ({args.best_label})" + ("" if name == "main_best" else f", {args.store_label}")
    _save(name, label, cover, args, rec)


SINGLE = {"probe": _probe, "child": _child, "threads": _threads, "noise": _noise, "store": _store}
"""The runs that do one job each."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--run",
        choices=("none", "ipd", "best", "neighbourhood", "all", *SINGLE),
        default="none",
    )
    ap.add_argument("--child-out", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child-cells", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--threads-sample", type=int, default=0, help="--run threads: sample N certified cells")
    ap.add_argument("--cover", default=None, help="--run store: a cover's JSON from scara stability --json")
    ap.add_argument("--cover-command", default=None, help="--run store: the command that made it")
    ap.add_argument("--store-name", default="main_best", choices=COVERS[1:], help="--run store: which record")
    ap.add_argument("--store-label", default="", help="--run store: what tells this record from main_best")
    ap.add_argument("--best", default=None, help="the main job's best_preset.json")
    ap.add_argument("--best-label", default="scara tune --n-trials 500 --seed 0, scara report's best_preset.json")
    ap.add_argument("--max-cells", type=int, default=DEFAULT_MAX_CELLS)
    ap.add_argument("--min-q-deg", type=float, default=DEFAULT_MIN_Q_DEG)
    ap.add_argument("--min-q2-deg", type=float, default=DEFAULT_MIN_Q2_DEG)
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
