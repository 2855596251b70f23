"""Certified tuning on the main job: ``scara tune --n-trials 500 --seed 0 --certify FAMILY`` and the certified best
beside the best feasible trial; writes docs/results/certified_tuning.md from the stored runs
(docs/results/certified_tuning/*.json).

    NUMBA_NUM_THREADS=1 python experiments/certified_tuning.py --family thesis-scenarios
    NUMBA_NUM_THREADS=1 python experiments/certified_tuning.py --family thesis-moves --certify-time 7200
    python experiments/certified_tuning.py --from-db scara_tune.db --family thesis-scenarios   # a finished run
    python experiments/certified_tuning.py            # only rewrites the page from the stored runs
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

from scara_gym.files import open_atomic

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results" / "certified_tuning.md"
STORE = ROOT / "docs" / "results" / "certified_tuning"
TUNE = ["tune", "--n-trials", "500", "--seed", "0", "--no-progress", "--no-table"]
"""The main job (README's quickstart) with its defaults."""


def machine() -> str:
    """The machine in words."""
    return f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def record(db: Path, family: str, command: str) -> dict:
    """The stored study's certified best and its trials' summary."""
    import optuna

    from scara_gym.tuning.certified import CERTIFIED_ATTR

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.load_study(study_name="scara-fuzzy", storage=f"sqlite:///{db}")
    cert = study.user_attrs.get(CERTIFIED_ATTR)
    if cert is None or cert["family"] != family:
        raise SystemExit(f"{db}: no certified-tuning result for {family!r} (run scara tune --certify {family})")
    return {
        "family": family,
        "certified": cert,
        "n_trials": len(study.trials),
        "command": command,
        "machine": machine(),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }


def compare(db: Path, ref: Path) -> dict:
    """Trial by trial (state, values, parameters) against a reference run of the main job."""
    import optuna

    a = optuna.load_study(study_name="scara-fuzzy", storage=f"sqlite:///{db}").get_trials(deepcopy=False)
    b = optuna.load_study(study_name="scara-fuzzy", storage=f"sqlite:///{ref}").get_trials(deepcopy=False)
    same = sum(x.state == y.state and x.values == y.values and x.params == y.params for x, y in zip(a, b, strict=False))
    return {"reference": ref.name, "trials": len(a), "reference_trials": len(b), "identical": same}


def run(args: argparse.Namespace) -> dict:
    """Run the main job with ``--certify`` in a fresh folder and record it."""
    extra = ["--certify", args.family, "--certify-time", str(args.certify_time)]
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "scara_gym.tuning.cli", *TUNE, *extra], cwd=tmp, check=True)
        return record(Path(tmp) / "scara_tune.db", args.family, "scara " + " ".join(TUNE + extra))


def page() -> str:
    """The results page from the stored runs."""
    lines = [
        "# Certified tuning: the main job's best, proven on the thesis' tasks",
        "",
        "Written by `experiments/certified_tuning.py` (do not edit by hand). `scara tune --certify FAMILY` certifies "
        "the study's feasible trials with the task certificate (docs/stability/task.md) on a task family, in the "
        "order of their objective, until one is certified (docs/tuning.md, Certified tuning).",
        "",
    ]
    for f in sorted(STORE.glob("*.json")):
        rec = json.loads(f.read_text())
        c = rec["certified"]
        best = c["certified_trial"]
        rel = (c["certified_value"] - c["best_value"]) / c["best_value"] if best is not None else None
        lines += [
            f"## {rec['family']}",
            "",
            f"- command: `{rec['command']}`",
            f"- date: {rec['date']}",
            f"- machine: {rec['machine']}{'; ' + rec['note'] if rec.get('note') else ''}",
            f"- trials: {rec['n_trials']}; the best feasible trial's objective {c['best_value']:.6g}"
            + (
                f"; {rec['compared_with']['identical']} of {rec['compared_with']['trials']} trials identical (state, "
                f"values, parameters) to the reference run `{rec['compared_with']['reference']}`"
                if rec.get("compared_with")
                else ""
            ),
            (
                f"- certified best: **trial #{best}, objective {c['certified_value']:.6g}** "
                f"({100 * rel:+.3g} % against the best feasible trial)"
                if best is not None
                else "- certified best: **none** within the budget"
            ),
            f"- certification: {len(c['candidates'])} candidate(s) in {c['seconds']:.0f} s, budget {c['budget']}",
            "",
            "| trial | objective | certified | certified fraction | seconds | reason |",
            "|---|---|---|---|---|---|",
        ]
        for k in c["candidates"]:
            lines.append(
                f"| {k['trial']} | {k['value']:.6g} | {'yes' if k['certified'] else 'no'} | "
                f"{100 * k['certified_fraction']:.3g} % | {k['seconds']:.0f} | {k['reason']} |"
            )
        lines.append("")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--family", choices=("thesis-scenarios", "thesis-moves", "hold-offset", "home-moves"))
    ap.add_argument("--certify-time", type=float, default=3600.0)
    ap.add_argument("--from-db", type=Path, help="record a finished `scara tune --certify` run's SQLite file")
    ap.add_argument("--command", default=None, help="with --from-db: the command that made it")
    ap.add_argument("--note", default="", help="the conditions of the run (load), on the page")
    ap.add_argument("--compare-db", type=Path, help="a reference run's SQLite file: its trials compared one by one")
    args = ap.parse_args()
    if args.family is not None:
        if args.from_db is not None:
            cmd = args.command or f"scara {' '.join(TUNE)} --certify {args.family}"
            rec = record(args.from_db, args.family, cmd)
        else:
            rec = run(args)
        rec["note"] = args.note
        if args.compare_db is not None:
            rec["compared_with"] = compare(args.from_db or Path(), args.compare_db)
        STORE.mkdir(parents=True, exist_ok=True)
        with open_atomic(STORE / f"{args.family}.json", "w") as fh:
            fh.write(json.dumps(rec, indent=1, allow_nan=False))
    with open_atomic(PAGE, "w") as fh:
        fh.write(page())


if __name__ == "__main__":
    main()
