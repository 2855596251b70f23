"""The main job over seeds: does the best of ``scara tune`` hold on the operating envelope whatever the seed?

Runs ``scara tune --n-trials N --seed S`` (the default problem: the sound certificate and the operating envelope
with its large-signal corners) for every (N, S) of ``--runs``, each in a fresh temporary folder, and checks the
printed best: its constraints, the empirical re-check (seed 0), the tasks it settles of the fresh envelope tasks
of :func:`~scara_gym.tuning.constraints.generalisation_check` (64, and a 256-task superset drawn from the same
seed) and its tracking on the thesis tasks against the thesis preset's. Writes ``docs/results/robust_seeds.md``
and its figures as ``docs/results/robust_seeds.json`` (``--resume`` keeps the studies already there).

With ``--baseline DIR`` (a source tree of the code before the corners, e.g. ``git archive e0ef740``, with
``scara_gym/tuning`` and ``scara_gym/baselines`` linked to its ``tuning`` and ``baselines``) the first run is
run with that code as well, at the same time as the new code's, for a time figure under the same load.

    NUMBA_NUM_THREADS=1 python experiments/robust_seeds.py [--runs 500:0,500:1,...] [--baseline DIR]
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
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from scara_gym.presets import preset_from_dict
from scara_gym.tuning.constraints import GENERALISATION_N_TASKS, GENERALISATION_SEED, generalisation_check

RUNS = ((500, 0), (500, 1), (500, 2), (500, 3), (500, 4), (300, 0))
"""(trials, seed) of every study: the main job at five seeds and a smaller budget."""
MIN_SETTLED = 63
"""Fresh envelope tasks (of 64) the best must settle."""
TRACKING_GAIN = 0.10
"""The best's tracking must beat the thesis preset's by at least this share."""
WIDE_N_TASKS = 256
"""Size of the wider fresh draw (same seed: its first 64 tasks are the 64 of the check)."""
COMMANDS_KEY = "_commands"
"""Key of the .json's list of the commands that made its figures."""
STUDY_NAME = "scara-fuzzy"
"""The study ``scara tune`` creates by default."""
OUT = Path(__file__).resolve().parents[1] / "docs" / "results" / "robust_seeds.md"


def run_study(
    n_trials: int, seed: int, env: dict[str, str] | None = None, tmp_root: Path | None = None
) -> dict[str, Any]:
    """One ``scara tune`` in a temporary folder: its JSON output, the wall time and the command's CPU time [s]."""
    cmd = [
        sys.executable,
        "-m",
        "scara_gym.tuning.cli",
        "tune",
        "--n-trials",
        str(n_trials),
        "--seed",
        str(seed),
        "--json",
        "--no-progress",
    ]
    with tempfile.TemporaryDirectory(prefix="robust_seeds_", dir=tmp_root) as tmp:
        out, err = Path(tmp) / "out.json", Path(tmp) / "err.txt"
        with out.open("w") as fo, err.open("w") as fe:
            t0 = time.perf_counter()
            proc = subprocess.Popen(cmd, cwd=tmp, stdout=fo, stderr=fe, env=env)
            _, status, usage = os.wait4(proc.pid, 0)  # this child's own CPU time, whatever runs beside it
            wall = time.perf_counter() - t0
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {err.read_text()[-2000:]}")
        data = json.loads(out.read_text())
    data["wall_s"] = wall
    data["cpu_s"] = usage.ru_utime + usage.ru_stime
    return data


def stored_study(path: Path) -> dict[str, Any]:
    """What ``scara tune --json`` prints for a finished study stored in the SQLite file ``path`` (its comparison,
    recomputed), with the time its trials took (first start to last completion) as its wall time."""
    import optuna

    from scara_gym.tuning.objectives import PROBLEM_ATTR, Problem
    from scara_gym.tuning.report import baseline_entries, compare, tuned_entry

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.load_study(study_name=STUDY_NAME, storage=f"sqlite:///{path}")
    problem = Problem.from_dict(study.user_attrs[PROBLEM_ATTR])
    cmp = compare(problem, [*baseline_entries(), tuned_entry(study, problem)], empirical=True)
    trials = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    span = (max(t.datetime_complete for t in trials) - min(t.datetime_start for t in trials)).total_seconds()
    return {
        "run": {"elapsed_s": span},
        "comparison": cmp.to_dict(),
        "wall_s": span,
        "cpu_s": float("nan"),
        "stored": True,
    }


def assess(data: dict[str, Any]) -> dict[str, Any]:
    """The figures of one study's best: constraints, re-check, fresh tasks settled, tracking vs the preset."""
    ctrl = {c["label"]: c for c in data["comparison"]["controllers"]}
    best = data["comparison"]["controllers"][-1]
    thesis = ctrl["thesis fuzzy"]
    laws = preset_from_dict(best["preset"])
    fresh = generalisation_check(laws)
    wide = generalisation_check(laws, n=WIDE_N_TASKS)
    gain = 1.0 - best["tracking"] / thesis["tracking"]
    row = {
        "trial": best["trial"],
        "objective": best["values"][0],
        "tracking": best["tracking"],
        "thesis_tracking": thesis["tracking"],
        "gain": gain,
        "constraints": best["status"] == "ok",
        "recheck": bool(best["empirical"]["passed"]),
        "recheck_worst": best["empirical"]["worst"]["scenario"],
        "settled": fresh["settled"],
        "settled_wide": wide["settled"],
        "failed": fresh["failed"],
        "wall_s": data["wall_s"],
        "cpu_s": data["cpu_s"],
        "trials_s": data["run"]["elapsed_s"],
        "stored": bool(data.get("stored", False)),
    }
    row["ok"] = row["constraints"] and row["recheck"] and row["settled"] >= MIN_SETTLED and gain >= TRACKING_GAIN
    return row


def timing(r: dict[str, Any]) -> str:
    """'wall s (CPU s)' of a study run here, or its trials' span for a stored one."""
    if r.get("stored"):
        return f"{r['trials_s']:.0f} s of trials (stored study)"
    return f"{r['wall_s']:.0f} s ({r['cpu_s']:.0f} s)"


def page(
    rows: list[tuple[int, int, dict[str, Any]]],
    before: dict[tuple[int, int], dict[str, Any]],
    started: str,
    jobs: int,
    commands: list[str],
) -> str:
    """The results page (Markdown)."""
    load = os.getloadavg()
    lines = [
        "# The main job at every seed",
        "",
        "`scara tune` with the default problem (the sound certificate plus the operating envelope, whose tasks",
        "include the envelope's large-signal corners: the largest initial offsets of both signs, the largest payload",
        "and the largest, latest load pulses). For each best: its constraints, the empirical re-check (seed 0,",
        f"tasks the study never saw), the fresh envelope tasks it settles (drawn from seed {GENERALISATION_SEED},",
        f"which no constraint, study or check uses: {GENERALISATION_N_TASKS} tasks, and a {WIDE_N_TASKS}-task",
        "superset of them), and its tracking on the thesis tasks against the thesis preset's (relative to the CDM",
        "I-PD; 'better' is 1 - tuned / preset).",
        f"A row passes when the constraints and the re-check pass, at least {MIN_SETTLED} of",
        f"{GENERALISATION_N_TASKS} fresh tasks settle and the tracking is at least {TRACKING_GAIN:.0%} better.",
        "",
        f"| seed | trials | best | objective | tracking (preset) | better | constraints | re-check | "
        f"settled of {GENERALISATION_N_TASKS} | of {WIDE_N_TASKS} | wall time (CPU) | passes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, seed, r in rows:
        lines.append(
            f"| {seed} | {n} | #{r['trial']} | {r['objective']:.4f} | {r['tracking']:.4f} ({r['thesis_tracking']:.4f})"
            f" | {r['gain']:.0%} | {'pass' if r['constraints'] else 'FAIL'} | {'pass' if r['recheck'] else 'FAIL'}"
            f" | {r['settled']} | {r['settled_wide']} | {timing(r)}"
            f" | {'yes' if r['ok'] else 'NO'} |"
        )
    failed = [(seed, n, f) for n, seed, r in rows for f in r["failed"]]
    if failed:
        lines += ["", "Fresh tasks not settled:", ""]
        lines += [f"- seed {seed}, {n} trials: {f}" for seed, n, f in failed]
    now = {(n, seed): r for n, seed, r in rows}
    pairs = [(key, b, now[key]) for key, b in sorted(before.items()) if key in now]
    if pairs:
        lines += [
            "",
            "Against the code before the corners (the same studies with the earlier code; a study run here ran at the",
            "same time as its pair, on the same machine):",
            "",
            "| seed | trials | code | best | tracking | re-check | settled of 64 | of 256 | time |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for (n, seed), b, r_now in pairs:
            for label, r in (("before (no corners)", b), ("now", r_now)):
                lines.append(
                    f"| {seed} | {n} | {label} | #{r['trial']} | {r['tracking']:.4f} | "
                    f"{'pass' if r['recheck'] else 'FAIL'} | {r['settled']} | {r['settled_wide']} | {timing(r)} |"
                )
        timed = [(b, r) for _, b, r in pairs if not (b.get("stored") or r.get("stored"))]
        for b, r in timed:
            lines += [
                "",
                f"Now / before: wall time {r['wall_s'] / b['wall_s']:.2f}, CPU time {r['cpu_s'] / b['cpu_s']:.2f}"
                " (the CPU time, user + system of the command, depends less on the machine's load).",
            ]
    lines += [
        "",
        "Made by " + ", then ".join(f"`{c}`" for c in commands) + f" (the last started {started}, finished "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC). A 'stored study' row is a study run earlier with"
        " `scara tune --n-trials N --seed S` (and the same code), assessed here from its database; its time is its"
        " trials' span.",
        f"Machine: {platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}; {jobs} studies at a time (the machine"
        " is shared: wall times are loaded, CPU times less so).",
        "",
    ]
    return "\n".join(lines)


def parse_runs(text: str) -> tuple[tuple[int, int], ...]:
    """'500:0,300:0' -> ((500, 0), (300, 0))."""
    out = []
    for item in text.split(","):
        n, _, s = item.partition(":")
        out.append((int(n), int(s)))
    return tuple(out)


def parse_stored(item: str) -> tuple[int, int, bool, Path]:
    """'before:500:1=FILE.db' -> (500, 1, True, FILE.db)."""
    spec, _, path = item.partition("=")
    code, n, seed = spec.split(":")
    return int(n), int(seed), code == "before", Path(path)


def parse_args() -> argparse.Namespace:
    """The command line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=parse_runs, default=RUNS, help="comma-separated TRIALS:SEED (default the six)")
    ap.add_argument("--baseline", type=Path, help="source tree of the earlier code: rerun the first study with it")
    ap.add_argument(
        "--stored",
        action="append",
        default=[],
        metavar="now|before:TRIALS:SEED=FILE.db",
        help="assess a finished study of that code stored in FILE.db instead of running it (times: its trials')",
    )
    ap.add_argument("--merge", type=Path, action="append", default=[], help="also keep the studies of this .json")
    ap.add_argument("--no-run", action="store_true", help="run no study: write the page from what is kept")
    ap.add_argument("--resume", action="store_true", help="keep the studies already in the page's .json file")
    ap.add_argument("--tmp", type=Path, help="where the studies' folders go (e.g. /dev/shm: no disk waits)")
    ap.add_argument("--jobs", type=int, default=1, help="studies run at the same time (default 1)")
    ap.add_argument("--out", type=Path, default=OUT, help=f"results page (default {OUT})")
    return ap.parse_args()


def load_kept(args: argparse.Namespace) -> dict[str, Any]:
    """The studies kept from earlier runs: the page's own .json with ``--resume``, then those of ``--merge``."""
    saved = args.out.with_suffix(".json")
    sources = ([saved] if args.resume and saved.is_file() else []) + list(args.merge)
    cache: dict[str, Any] = {COMMANDS_KEY: []}
    for path in sources:
        data = json.loads(path.read_text())
        cache[COMMANDS_KEY] += [c for c in data.pop(COMMANDS_KEY, []) if c not in cache[COMMANDS_KEY]]
        cache.update({k: v for k, v in data.items() if k not in cache})
    return cache


def all_jobs(args: argparse.Namespace) -> list[tuple[int, int, dict[str, str] | None]]:
    """(trials, seed, environment) of every study: the runs with this code (environment None), and with
    ``--baseline`` the first run with the earlier code, second so that both run at the same time."""
    jobs: list[tuple[int, int, dict[str, str] | None]] = [(n, seed, None) for n, seed in args.runs]
    if args.baseline is not None:
        jobs.insert(1, (*args.runs[0], dict(os.environ, PYTHONPATH=str(args.baseline.resolve()))))
    return jobs


def plan(
    args: argparse.Namespace, cache: dict[str, Any], kept: set[str], keep: Any
) -> list[tuple[int, int, dict[str, str] | None]]:
    """Keep (``keep``) every study of the runs already in ``cache`` and return those left to run."""
    todo = []
    for n, seed, env in all_jobs(args):
        key = f"{'now' if env is None else 'before'} {n}:{seed}"
        if key in kept:
            continue
        if key in cache:
            keep(n, seed, env is not None, cache[key])
        elif not args.no_run:
            todo.append((n, seed, env))
    for n, seed in args.runs:  # earlier code's studies kept from any run, e.g. stored ones
        key = f"before {n}:{seed}"
        if key in cache and key not in kept:
            keep(n, seed, True, cache[key])
    return todo


def main() -> None:
    args = parse_args()
    started = f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC"
    cache = load_kept(args)
    commands = [c for c in cache.pop(COMMANDS_KEY, []) if c]
    threads = os.environ.get("NUMBA_NUM_THREADS")
    env = f"NUMBA_NUM_THREADS={threads} " if threads else ""
    this = " ".join([f"{env}python experiments/robust_seeds.py", *sys.argv[1:]])
    commands += [this] if this not in commands else []
    rows: list[tuple[int, int, dict[str, Any]]] = []
    before: dict[tuple[int, int], dict[str, Any]] = {}
    kept: set[str] = set()

    def keep(n: int, seed: int, earlier: bool, row: dict[str, Any]) -> None:
        if earlier:
            before[(n, seed)] = row
        else:
            rows.append((n, seed, row))
            rows.sort(key=lambda r: args.runs.index((r[0], r[1])))
        key = f"{'before' if earlier else 'now'} {n}:{seed}"
        cache[key] = row
        kept.add(key)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(json.dumps({**cache, COMMANDS_KEY: commands}, indent=1))
        args.out.write_text(page(rows, before, started, args.jobs, commands))

    for n, seed, earlier, path in map(parse_stored, args.stored):
        keep(n, seed, earlier, assess(stored_study(path)))
    todo = plan(args, cache, kept, keep)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns) as bar, ThreadPoolExecutor(max(1, args.jobs)) as pool:
        task = bar.add_task(f"{len(todo)} studies, {args.jobs} at a time", total=len(todo))
        futures = {pool.submit(run_study, n, seed, env, args.tmp): (n, seed, env) for n, seed, env in todo}
        for fut in as_completed(futures):  # assessed here, one at a time (the kernel's threads are not shared)
            n, seed, env = futures[fut]
            keep(n, seed, env is not None, assess(fut.result()))
            bar.advance(task)
    for n, seed, r in rows:
        print(
            f"seed {seed}, {n} trials: #{r['trial']} tracking {r['tracking']:.4f} ({r['gain']:.0%} better), "
            f"re-check {r['recheck']}, settled {r['settled']}/{GENERALISATION_N_TASKS}, passes {r['ok']}"
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
