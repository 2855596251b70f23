"""Benchmark of the tuning workbench's main job: prints figures, asserts nothing.

1. The objective's batch speed-up: K distinct constant sets (drawn at random from the default space) scored
   one at a time on one numba thread against all K in one ``Objective.score`` call on every core, with the
   split of one set's cost into the kernel episodes, the stability certificate and the rest.
2. The sampler's cost: milliseconds of ``ask`` + ``suggest`` of the default TPE sampler (multivariate, constant
   liar) per trial around the 100th, 300th and 500th trial of an in-memory study with a constant objective.
3. The share of a trial spent on compute on the default storage (a SQLite file with heartbeats, the default
   problem): the time during which the objective computes (a kernel call on the episode thread or a
   certificate on the asking thread, their union) over the wall time of ``--trials`` trials, batched as
   ``scara tune`` runs them (and, with ``--sequential``, one at a time on one core as the previous release).
4. The README main job, ``scara tune --n-trials N`` in an empty folder: wall time, best value; with
   ``--peer DIR`` (a checkout of another release, e.g. ``git worktree add /tmp/peer e0ef740``) the same
   job of that checkout in the same run, alternating, and this checkout's time over the peer's.

Run: ``python benchmarks/bench_tuning.py [--trials 300] [--main-job-trials 500] [--peer /tmp/peer]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
import optuna

import scara_gym
from scara_gym.tuning.batch import DEFAULT_BATCH_SIZE
from scara_gym.tuning.objectives import Problem
from scara_gym.tuning.study import make_sampler
from scara_gym.tuning.workers import WorkerSpec, run_worker, setup_study

CORES = numba.config.NUMBA_NUM_THREADS

_BOOT = """
import importlib.util, sys
root = sys.argv.pop(1)
sys.path.insert(0, root)
import scara_gym
for name, rel in (("scara_gym.tuning", "tuning"), ("scara_gym.baselines", "baselines")):
    spec = importlib.util.spec_from_file_location(name, f"{root}/{rel}/__init__.py",
                                                  submodule_search_locations=[f"{root}/{rel}"])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    setattr(scara_gym, rel, mod)
from scara_gym.tuning.cli import main
sys.stderr.write("scara_gym from " + scara_gym.__file__ + "\\n")
sys.exit(main())
"""
"""Runs ``scara`` of the checkout ROOT (argv[1]) whatever the installed package maps its subpackages to."""


def random_sets(problem: Problem, k: int, seed: int = 0) -> list[Any]:
    """``k`` constant sets drawn at random from the problem's space."""
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed))
    return [problem.space.to_params(problem.space.sample(study.ask())) for _ in range(k)]


def best_of(fn: Callable[[], Any], repeats: int) -> float:
    """Shortest wall time of ``repeats`` calls [s]."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def batch_speedup(k: int, repeats: int) -> dict[str, float]:
    """Seconds per set: one at a time on one thread, and K in one call on every core; one set's split."""
    from scara_gym.controllers import pack_controllers
    from scara_gym.kernel import evaluate
    from scara_gym.tuning.constraints import constraint_values

    problem = Problem()
    obj = problem.build()
    sets = random_sets(problem, k)
    obj.score(sets[:1])
    numba.set_num_threads(1)
    one = best_of(lambda: [obj.score([s]) for s in sets], repeats) / k
    ctrls = np.stack([pack_controllers(s) for s in sets])
    kernel = best_of(lambda: evaluate(ctrls, obj.scenarios, compiled=obj.compiled), repeats) / k
    env = obj.envelope
    envelope = best_of(lambda: env.values(sets), repeats) / k if env is not None else 0.0
    cert = best_of(lambda: [constraint_values(s, obj.config.constraint) for s in sets], repeats) / k
    numba.set_num_threads(CORES)
    many = best_of(lambda: obj.score(sets), repeats) / k
    numba.set_num_threads(1)
    return {"one": one, "many": many, "kernel": kernel, "envelope": envelope, "cert": cert}


def sampler_cost(marks: tuple[int, ...], window: int = 20) -> dict[int, float]:
    """Mean seconds of ask + suggest per trial over the ``window`` trials before each mark (constant objective)."""
    problem = Problem()
    study = optuna.create_study(sampler=make_sampler("tpe", 0))
    study.enqueue_trial(problem.space.centre_raw())
    times = []
    for _ in range(max(marks)):
        t0 = time.perf_counter()
        trial = study.ask()
        problem.space.sample(trial)
        times.append(time.perf_counter() - t0)
        study.tell(trial, 0.0)
    return {m: float(np.mean(times[m - window : m])) for m in marks}


def compute_share(folder: Path, tag: str, n_trials: int, batch: int | None) -> tuple[float, float, float]:
    """(share of the wall time during which the objective computes, share of it inside the objective's calls on
    the asking thread, seconds per trial) of a default-storage run.

    The objective computes while the episode thread runs a kernel call (episodes and envelope) or while the
    asking thread computes a certificate; the first share is the length of the union of those intervals over
    the wall time of the trials. The sets' episodes run while the sampler asks the next trials, so the second
    share (``Objective.submit`` and ``gather``, the previous release's measure) leaves those out."""
    from scara_gym.tuning import objectives
    from scara_gym.tuning.batch import loop as batch_loop

    threads = None if batch is not None else 1
    spec = WorkerSpec(
        storage=f"sqlite:///{folder}/{tag}.db",
        study_name=tag,
        n_trials=n_trials,
        batch_size=batch,
        numba_threads=threads,
    )
    study, problem, _ = setup_study(spec, Problem())
    spans: list[tuple[float, float]] = []
    calls: list[tuple[float, float]] = []
    patched = [
        (objectives.Objective, "_episodes", spans),
        (objectives, "constraint_values", spans),  # the name gather calls
        (objectives.Objective, "submit", calls),
        (objectives, "gather", calls),  # PendingScores.result's
        (batch_loop, "gather", calls),  # the batch loop's
    ]
    saved = [getattr(owner, name) for owner, name, _ in patched]

    def timed(fn: Callable[..., Any], into: list[tuple[float, float]]) -> Callable[..., Any]:
        def run(*args: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                into.append((t0, time.perf_counter()))  # list.append is atomic: two threads record here

        return run

    for (owner, name, into), fn in zip(patched, saved, strict=True):
        setattr(owner, name, timed(fn, into))
    try:
        res = run_worker(spec, study, problem)
    finally:
        for (owner, name, _), fn in zip(patched, saved, strict=True):
            setattr(owner, name, fn)
        numba.set_num_threads(1)
    wall = res.elapsed_s
    return _union(spans) / wall, _union(calls) / wall, wall / n_trials


def _union(spans: list[tuple[float, float]]) -> float:
    """Total length of the union of intervals [s]."""
    total, end = 0.0, -np.inf
    for a, b in sorted(spans):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def main_job(root: Path, n_trials: int) -> dict[str, Any]:
    """Run ``scara tune --n-trials N`` of checkout ``root`` in an empty folder; wall time and best value."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        env = {**os.environ, "PYTHONWARNINGS": "ignore"}
        proc = subprocess.run(
            [sys.executable, "-c", _BOOT, str(root), "tune", "--n-trials", str(n_trials), "--no-progress", "--json"],
            cwd=tmp,
            capture_output=True,
            text=True,
            env=env,
        )
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"main job of {root} failed:\n{proc.stderr[-2000:]}")
    where = [ln for ln in proc.stderr.splitlines() if ln.startswith("scara_gym from ")][-1].split(" ", 2)[2]
    if not Path(where).resolve().is_relative_to(root.resolve()):
        raise SystemExit(f"{root}: its subprocess imported scara_gym from {where}")
    out = json.loads(proc.stdout)
    ctrls = {c["label"]: c for c in out["comparison"]["controllers"]}
    best = out["comparison"]["controllers"][2]
    return {
        "wall_s": wall,
        "optimize_s": out["run"]["elapsed_s"],
        "best": out["summary"]["best"]["values"][0],
        "thesis": ctrls["thesis fuzzy"]["values"][0],
        "status": best["status"],
        "empirical": "-" if best["empirical"] is None else ("pass" if best["empirical"]["passed"] else "FAIL"),
    }


def main_jobs(n_trials: int, repeats: int, peers: list[Path], emit: Callable[[str], None]) -> None:
    """The main job of this checkout and of each peer, alternating ``repeats`` times after one warm-up each."""
    here = Path(scara_gym.__file__).resolve().parents[1]
    roots = [here, *peers]
    for root in roots:  # compile (or load) each checkout's numba cache outside the timed runs
        main_job(root, 2)
    runs: dict[Path, list[dict[str, Any]]] = {root: [] for root in roots}
    for _ in range(repeats):
        for root in roots[::-1]:
            runs[root].append(main_job(root, n_trials))
    for root, rs in runs.items():
        for r in rs:
            emit(
                f"main job `scara tune --n-trials {n_trials}` ({'this' if root == here else 'peer'}: "
                f"{_describe(root)}): {r['wall_s']:.1f} s wall ({r['optimize_s']:.1f} s of trials); best "
                f"{r['best']:.4f} ({r['status']}, re-check {r['empirical']}) vs thesis fuzzy {r['thesis']:.4f}"
            )
    mine = min(r["wall_s"] for r in runs[here])
    for root in peers:
        ratio = mine / min(r["wall_s"] for r in runs[root])
        emit(f"main job wall time, this checkout / {_describe(root)}, same run: {ratio:.2f}x (target <= 0.25x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=300, help="trials of the compute-share run (default 300)")
    ap.add_argument("--batch", type=int, default=16, help="sets of the batch speed-up (default 16)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the speed-up timings (best kept)")
    ap.add_argument("--sequential", action="store_true", help="also the compute share of one-at-a-time trials")
    ap.add_argument("--main-job-trials", type=int, default=500, help="--n-trials of the README main job")
    ap.add_argument("--main-job-repeats", type=int, default=1, help="alternating runs of this checkout and the peers")
    ap.add_argument(
        "--peer", type=Path, action="append", default=[], help="another checkout whose main job runs in the same run"
    )
    ap.add_argument("--skip-main-job", action="store_true")
    ap.add_argument("--out", type=Path, default=None, help="also write the figures to this Markdown page")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    numba.set_num_threads(1)
    load = os.getloadavg()[0]
    lines: list[str] = []

    def emit(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    b = batch_speedup(args.batch, args.repeats)
    emit(
        f"objective, one set at a time on 1 thread: {b['one'] * 1e3:.2f} ms a set (kernel episodes "
        f"{b['kernel'] * 1e3:.2f}, envelope {b['envelope'] * 1e3:.2f} of which episodes, certificate "
        f"{b['cert'] * 1e3:.2f}); {args.batch} sets in one call on {CORES} cores: {b['many'] * 1e3:.2f} ms a set "
        f"-> batch speed-up {b['one'] / b['many']:.2f}x (target >= 1.7x on 2 cores)"
    )
    marks = (100, 300, 500)
    sc = sampler_cost(marks)
    emit(
        "sampler (TPE multivariate, constant liar) ask + suggest: "
        + ", ".join(f"{sc[m] * 1e3:.1f} ms a trial at {m}" for m in marks)
    )
    with tempfile.TemporaryDirectory() as tmp:
        share, inside, per = compute_share(Path(tmp), "batched", args.trials, DEFAULT_BATCH_SIZE)
        emit(
            f"default storage (SQLite), {args.trials} trials in batches of {DEFAULT_BATCH_SIZE} on {CORES} cores: "
            f"{per * 1e3:.1f} ms a trial, {share:.2f} of it computing (target >= 0.7; {inside:.2f} inside the "
            "objective's calls on the asking thread)"
        )
        if args.sequential:
            share, inside, per = compute_share(Path(tmp), "sequential", args.trials, None)
            emit(
                f"default storage (SQLite), {args.trials} trials one at a time on 1 core: {per * 1e3:.1f} ms a "
                f"trial, {share:.2f} of it computing ({inside:.2f} inside the objective's calls)"
            )
    if not args.skip_main_job:
        main_jobs(args.main_job_trials, args.main_job_repeats, args.peer, emit)
    emit(
        f"(python {sys.version.split()[0]}, optuna {optuna.__version__}, {CORES} numba threads, "
        f"load average {load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end)"
    )
    if args.out is not None:
        _write_page(args.out, lines)


def _describe(root: Path) -> str:
    """A checkout as 'PATH (commit)'."""
    proc = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return f"{root} ({proc.stdout.strip() or 'not a git checkout'})"


def _write_page(path: Path, lines: list[str]) -> None:
    """The figures as a Markdown results page: the command, the date, the machine."""
    import datetime
    import platform

    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    text = [
        "# The main job's compute: batches, storage, sampler",
        "",
        "Written by `benchmarks/bench_tuning.py` (do not edit by hand); docs/tuning-speed.md says what it measures.",
        "",
        f"- command: `python benchmarks/bench_tuning.py {' '.join(sys.argv[1:])}`",
        f"- date: {when}",
        f"- machine: {platform.platform()}, {platform.machine()}, {os.cpu_count()} cores",
        "",
        *[f"- {ln}" for ln in lines],
        "",
    ]
    path.write_text("\n".join(text))


if __name__ == "__main__":
    main()
