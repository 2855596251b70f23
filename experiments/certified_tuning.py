"""Certified tuning on the main job: ``scara tune --n-trials 500 --seed 0 --certify FAMILY`` and the certified best
beside the best feasible trial; writes docs/results/certified_tuning.md from the stored runs
(docs/results/certified_tuning/*.json).

    NUMBA_NUM_THREADS=1 python experiments/certified_tuning.py --family thesis-scenarios
    NUMBA_NUM_THREADS=1 python experiments/certified_tuning.py --family thesis-moves --certify-candidates 300 \
        --certify-time 3600 --certify-candidate-time 900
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


FREE_Q_HW_DEG = 0.01
"""Half-width of the interval Q of the diagnosis' free holds [deg], around joint 2's final angle."""
DIAGNOSED = 8
"""The first candidates diagnosed (and the certified one, if any)."""
SMALLEST_LEAF_KG = 0.0625
"""The payload width of the task certificate's smallest leaf [kg] (``certify_task``'s ``min_payload_kg``)."""


def diagnose(db: Path, trials: list[int]) -> list[dict]:
    """Why a joint-1 move with joint 2 free is hard for a law: joint 2's swing on the thesis move (the kernel, 0 and
    1 kg, 10 s) and the free hold of joint 1 at 90 deg with joint 2 near its final angle (1 kg), at a point payload
    and over the smallest leaf's payload range; for the CDM I-PD and the given trials."""
    import math
    import warnings

    import numpy as np
    import optuna

    from scara_gym.kernel import Scenario, simulate
    from scara_gym.params import DEG, SAMPLE_TIME, THESIS_ARM, V_SAT
    from scara_gym.presets import THESIS_IPD
    from scara_gym.stability.task.arm import arm_constants
    from scara_gym.stability.task.free_hold import free_hold_step
    from scara_gym.trajectory import Move
    from scara_gym.tuning.trials import study_problem

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.load_study(study_name="scara-fuzzy", storage=f"sqlite:///{db}")
    problem = study_problem(study)
    who = [("CDM I-PD", THESIS_IPD)] + [(f"#{n}", problem.space.to_params(study.trials[n].params)) for n in trials]
    k = arm_constants(THESIS_ARM)
    out = []
    for name, laws in who:
        q2 = []
        for m in (0.0, 1.0):
            sc = Scenario(joints="1", reference=(Move(0.0, 90.0, 1.0), Move(0.0, 90.0, 1.0)), horizon=10.0, payload=m)
            q2.append(np.asarray(simulate(laws, sc).q)[:, 1])
        end = float(q2[1][-1])
        q = ((end - FREE_Q_HW_DEG) * DEG, (end + FREE_Q_HW_DEG) * DEG)
        rho = []
        for pay in ((1.0, 1.0), (1.0 - SMALLEST_LEAF_KG, 1.0)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                h = free_hold_step(laws[0], 1, 90.0, pay, q, k, SAMPLE_TIME, V_SAT)
            rho.append(None if isinstance(h, str) else h.rho)
        out.append(
            {
                "who": name,
                "q2_range_deg": [float(min(a.min() for a in q2)), float(max(a.max() for a in q2))],
                "q2_end_deg": [float(a[-1]) for a in q2],
                "free_hold_rho": {"point": rho[0], "smallest_leaf": rho[1]},
                "time_constant_s": [None if r is None else SAMPLE_TIME / -math.log(r) for r in rho],
            }
        )
    return out


def run(args: argparse.Namespace) -> dict:
    """Run the main job with ``--certify`` in a fresh folder and record it."""
    extra = ["--certify", args.family, "--certify-time", f"{args.certify_time:g}"]
    extra += ["--certify-candidates", str(args.certify_candidates)]
    extra += ["--certify-candidate-time", f"{args.certify_candidate_time:g}"]
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "scara_gym.tuning.cli", *TUNE, *extra], cwd=tmp, check=True)
        return with_diagnosis(
            record(Path(tmp) / "scara_tune.db", args.family, "scara " + " ".join(TUNE + extra)),
            Path(tmp) / "scara_tune.db",
        )


def with_diagnosis(rec: dict, db: Path) -> dict:
    """``rec`` with the diagnosis of the first candidates and of the certified one (the thesis' families)."""
    if rec["family"] in ("thesis-moves", "thesis-scenarios"):
        cands = rec["certified"]["candidates"]
        some = [c["trial"] for c in cands[:DIAGNOSED]] + [c["trial"] for c in cands[DIAGNOSED:] if c["certified"]]
        rec["diagnosis"] = diagnose(db, some)
    return rec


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
        if rec.get("diagnosis"):
            lines += _diagnosis(rec["diagnosis"])
    return "\n".join(lines) + "\n"


def _diagnosis(rows: list[dict]) -> list[str]:
    """The diagnosis table (:func:`diagnose`)."""
    out = [
        "### Joint 1's move with joint 2 free: the swing and the free hold",
        "",
        "Joint 2's angle on the thesis move of joint 1 with joint 2 at 0 V (the kernel, 10 s), and the free hold of "
        f"joint 1 at 90 deg (`free_hold_step`) with joint 2's angle within {FREE_Q_HW_DEG:g} deg of its final angle "
        f"at 1 kg: its verified rate per tick at the point payload 1 kg and over [{1 - SMALLEST_LEAF_KG:g}, 1] kg, "
        "the task certificate's smallest payload leaf ('none': no region gave a verified contraction).",
        "",
        "| law | q2 range [deg] | q2 at 10 s, 0 / 1 kg [deg] | rho, 1 kg | rho, smallest leaf | time constant [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        rho = r["free_hold_rho"]
        f = [f"{x:.6f}" if x is not None else "none" for x in (rho["point"], rho["smallest_leaf"])]
        tc = " / ".join(f"{x:.3g}" if x is not None else "-" for x in r["time_constant_s"])
        lo, hi = r["q2_range_deg"]
        e0, e1 = r["q2_end_deg"]
        out.append(f"| {r['who']} | [{lo:.1f}, {hi:.1f}] | {e0:.1f} / {e1:.1f} | {f[0]} | {f[1]} | {tc} |")
    out.append("")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--family", choices=("thesis-scenarios", "thesis-moves", "hold-offset", "home-moves"))
    ap.add_argument("--certify-time", type=float, default=3600.0)
    ap.add_argument("--certify-candidates", type=int, default=5)
    ap.add_argument("--certify-candidate-time", type=float, default=1200.0)
    ap.add_argument("--from-db", type=Path, help="record a finished `scara tune --certify` run's SQLite file")
    ap.add_argument("--command", default=None, help="with --from-db: the command that made it")
    ap.add_argument("--note", default="", help="the conditions of the run (load), on the page")
    ap.add_argument("--compare-db", type=Path, help="a reference run's SQLite file: its trials compared one by one")
    args = ap.parse_args()
    if args.family is not None:
        if args.from_db is not None:
            cmd = args.command or f"scara {' '.join(TUNE)} --certify {args.family}"
            rec = with_diagnosis(record(args.from_db, args.family, cmd), args.from_db)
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
