"""Pipelined asks on the main job: faster, but does the sampler still find as good constants at every seed?

For every seed of ``--seeds``, the main job's problem (``scara tune``'s defaults: the sound certificate and the
operating envelope, batches of 4) is run twice on a fresh SQLite study in this process, alternating: as
``scara tune`` runs it (a batch is asked once the one before is told) and pipelined (the next batch is asked while
a batch's episodes run, :func:`~scara_gym.tuning.batch.optimize_batched` with ``pipeline=True``). Each best gets
the empirical re-check (seed 0) and the fresh envelope tasks of
:func:`~scara_gym.tuning.constraints.generalisation_check`. Writes ``docs/results/pipelined_asks.md``.

    python -m experiments.pipelined_asks [--seeds 0,1,2,3,4] [--n-trials 500]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numba
import optuna
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from experiments._common import md_table, printed_report, write_results_page
from scara_gym.tuning.batch import DEFAULT_BATCH_SIZE, optimize_batched
from scara_gym.tuning.cli import build_parser
from scara_gym.tuning.commands.tune import problem_from_args
from scara_gym.tuning.constraints import empirical_check, generalisation_check
from scara_gym.tuning.objectives import Problem
from scara_gym.tuning.report import best_trial, is_feasible
from scara_gym.tuning.study import CONSTRAINT_SAMPLERS
from scara_gym.tuning.workers import WorkerSpec, setup_study

MODES = (("as scara tune", False), ("pipelined", True))
"""(row label, ``pipeline``) of the two runs of every seed."""


def main_job_problem() -> Problem:
    """The problem ``scara tune`` solves with every option at its default."""
    return problem_from_args(build_parser().parse_args(["tune"]), None)


def run(problem: Problem, seed: int, n_trials: int, pipeline: bool) -> dict[str, Any]:
    """One study on a fresh SQLite file: seconds of trials, the best trial and its checks."""
    with tempfile.TemporaryDirectory(prefix="pipelined_asks_") as tmp:
        spec = WorkerSpec(storage=f"sqlite:///{Path(tmp)}/s.db", study_name="s", seed=seed, n_trials=n_trials)
        study, problem, _ = setup_study(spec, problem)
        objective = problem.build(set_constraints=spec.sampler in CONSTRAINT_SAMPLERS)
        t0 = time.perf_counter()
        res = optimize_batched(study, objective, batch_size=DEFAULT_BATCH_SIZE, n_trials=n_trials, pipeline=pipeline)
        trials_s = time.perf_counter() - t0
        best = best_trial(study, problem)
        laws = problem.space.to_params(best.params)
    return {
        "trials_s": trials_s,
        "complete": res.states.get("COMPLETE", 0),
        "best": best.number,
        "value": float(best.values[0]),
        "feasible": is_feasible(best),
        "recheck": bool(empirical_check(laws)["passed"]),
        "settled": generalisation_check(laws)["settled"],
    }


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3,4", help="sampler seeds, comma-separated (default 0,1,2,3,4)")
    ap.add_argument("--n-trials", type=int, default=500, help="trials of every study (default 500)")
    return ap.parse_args()


def main() -> None:
    args = parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    problem = main_job_problem()
    t_start = time.perf_counter()
    rows: dict[str, list[dict[str, Any]]] = {label: [] for label, _ in MODES}
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns) as bar:
        task = bar.add_task("studies", total=len(seeds) * len(MODES))
        for k, seed in enumerate(seeds):
            for label, pipeline in MODES if k % 2 == 0 else MODES[::-1]:  # alternate which runs first
                bar.update(task, description=f"seed {seed}, {label}")
                rows[label].append({"seed": seed, **run(problem, seed, args.n_trials, pipeline)})
                bar.advance(task)
    with printed_report() as report:
        header = ("seed", "trials [s]", "best", "objective", "feasible", "re-check", "settled of 64")
        for label, _ in MODES:
            rs = rows[label]
            print(f"## {label}\n")
            table = [
                (
                    r["seed"],
                    f"{r['trials_s']:.1f}",
                    f"#{r['best']}",
                    f"{r['value']:.4f}",
                    "yes" if r["feasible"] else "no",
                    "pass" if r["recheck"] else "FAIL",
                    r["settled"],
                )
                for r in rs
            ]
            print(md_table(header, table) + "\n")
        plain, piped = rows[MODES[0][0]], rows[MODES[1][0]]
        t_plain = sum(r["trials_s"] for r in plain)
        t_piped = sum(r["trials_s"] for r in piped)
        worse = sum(p["value"] > q["value"] for p, q in zip(piped, plain, strict=True))
        print("## Summary\n")
        print(
            f"- time of trials, pipelined over as `scara tune`: {t_piped / t_plain:.2f}x "
            f"({t_piped:.0f} s against {t_plain:.0f} s over {len(seeds)} seeds, {args.n_trials} trials each, "
            f"{numba.get_num_threads()} numba threads, batches of {DEFAULT_BATCH_SIZE})"
        )
        print(
            f"- best over the seeds: {min(r['value'] for r in piped):.4f} pipelined, "
            f"{min(r['value'] for r in plain):.4f} as `scara tune`"
        )
        print(f"- seeds at which the pipelined best is worse: {worse} of {len(seeds)}")
        print(
            "- pipelined, the sampler asks each batch before the previous batch's results are told: it sees up to "
            f"{2 * DEFAULT_BATCH_SIZE - 1} trials in flight instead of {DEFAULT_BATCH_SIZE - 1} "
            "(the constant liar's running trials)"
        )
    title = "Pipelined asks: the main job's time and bests at every seed"
    path = write_results_page(
        "pipelined_asks", title, report.getvalue(), seed=args.seeds, wall_s=time.perf_counter() - t_start
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
