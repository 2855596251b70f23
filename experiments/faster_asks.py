"""Cheaper asks on the main job: faster, but does the sampler still find as good constants at every seed?

What is left of the main job's time outside the compute is Optuna's TPE, asked serially. Two ways to take it
off the critical path change what the sampler sees: pipelined asks (the next batch is asked while a batch's
episodes run, :func:`~scara_gym.tuning.batch.optimize_batched` with ``pipeline=True``) and a cheaper ask (TPE
with half of Optuna's 24 candidates of the expected improvement, ``n_ei_candidates=12``). For every seed of
``--seeds``, the main job's problem (``scara tune``'s defaults: the sound certificate and the operating
envelope, batches of 4) is run on a fresh SQLite study in this process as ``scara tune`` runs it and in each
way, in an order that rotates from seed to seed. Each best gets the empirical re-check (seed 0) and the fresh
envelope tasks of :func:`~scara_gym.tuning.constraints.generalisation_check`. Writes
``docs/results/faster_asks.md``.

    python -m experiments.faster_asks [--seeds 0,1,2,3,4] [--n-trials 500]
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
from scara_gym.tuning.study import CONSTRAINT_SAMPLERS, make_sampler
from scara_gym.tuning.workers import WorkerSpec, setup_study

CHEAP_EI_CANDIDATES = 12
"""``n_ei_candidates`` of the cheaper ask (Optuna's default is 24)."""

MODES = (("as scara tune", False, None), ("pipelined", True, None), ("TPE, 12 candidates", False, CHEAP_EI_CANDIDATES))
"""(row label, ``pipeline``, TPE's ``n_ei_candidates``: None keeps ``scara tune``'s sampler) of every seed's runs."""


def main_job_problem() -> Problem:
    """The problem ``scara tune`` solves with every option at its default."""
    return problem_from_args(build_parser().parse_args(["tune"]), None)


def run(problem: Problem, seed: int, n_trials: int, pipeline: bool, candidates: int | None) -> dict[str, Any]:
    """One study on a fresh SQLite file: seconds of trials, the best trial and its checks."""
    with tempfile.TemporaryDirectory(prefix="faster_asks_") as tmp:
        spec = WorkerSpec(storage=f"sqlite:///{Path(tmp)}/s.db", study_name="s", seed=seed, n_trials=n_trials)
        study, problem, _ = setup_study(spec, problem)
        if candidates is not None:  # scara tune's TPE with fewer candidates
            study.sampler = make_sampler(spec.sampler, seed, ei_candidates=candidates)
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
    rows: dict[str, list[dict[str, Any]]] = {label: [] for label, *_ in MODES}
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns) as bar:
        task = bar.add_task("studies", total=len(seeds) * len(MODES))
        for k, seed in enumerate(seeds):
            for label, pipeline, candidates in MODES[k % len(MODES) :] + MODES[: k % len(MODES)]:  # rotate
                bar.update(task, description=f"seed {seed}, {label}")
                rows[label].append({"seed": seed, **run(problem, seed, args.n_trials, pipeline, candidates)})
                bar.advance(task)
    with printed_report() as report:
        header = ("seed", "trials [s]", "best", "objective", "feasible", "re-check", "settled of 64")
        for label, *_ in MODES:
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
        plain = rows[MODES[0][0]]
        t_plain = sum(r["trials_s"] for r in plain)
        print("## Summary\n")
        print(
            f"- {len(seeds)} seeds, {args.n_trials} trials each, {numba.get_num_threads()} numba threads, batches of "
            f"{DEFAULT_BATCH_SIZE}; best over the seeds as `scara tune`: {min(r['value'] for r in plain):.4f}"
        )
        for label, *_ in MODES[1:]:
            rs = rows[label]
            t = sum(r["trials_s"] for r in rs)
            worse = sum(p["value"] > q["value"] for p, q in zip(rs, plain, strict=True))
            print(
                f"- {label}: time of trials {t / t_plain:.2f}x that of `scara tune` ({t:.0f} s against "
                f"{t_plain:.0f} s); best over the seeds {min(r['value'] for r in rs):.4f}; its best is worse at "
                f"{worse} of {len(seeds)} seeds"
            )
        print(
            "- pipelined, the sampler asks each batch before the previous batch's results are told: it sees up to "
            f"{2 * DEFAULT_BATCH_SIZE - 1} trials in flight instead of {DEFAULT_BATCH_SIZE - 1} "
            "(the constant liar's running trials)"
        )
    title = "Cheaper asks: the main job's time and bests at every seed"
    path = write_results_page(
        "faster_asks", title, report.getvalue(), seed=args.seeds, wall_s=time.perf_counter() - t_start
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
