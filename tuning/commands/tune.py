"""``scara tune``: an Optuna study over the fuzzy I-PD constants (or the I-PD gains) against the CDM baseline.

The study (default: ``scara-fuzzy`` in ``sqlite:///scara_tune.db`` in the working directory) records its
problem (search space, objective, scenarios, constraint) when it is created; running ``scara tune`` again
with the same ``--study-name`` resumes it (options that would change the stored problem are an error). The
first trial of a new study is the centre preset (thesis fuzzy constants / CDM gains). At the end the
comparison table (CDM I-PD, thesis fuzzy, best tuned) is printed; ``scara report`` writes the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import shlex
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from scara_gym.errors import ParameterError, UsageError
from scara_gym.tuning.commands.common import (
    SEED_MAX,
    arm_parent,
    command_doc,
    count_int,
    int_in,
    jobs_int,
    nonnegative_float,
    positive_float,
    positive_int,
    seconds_int,
    seed_parent,
    storage_parent,
)

if TYPE_CHECKING:
    from scara_gym.tuning.objectives import ObjectiveConfig, Problem
    from scara_gym.tuning.workers import WorkerSpec

HELP = "tune the fuzzy I-PD constants (or the I-PD gains) with Optuna"
DEFAULT_N_TRIALS = 500
"""Trials of a run that gives neither --n-trials, --timeout nor --max-trials (about a minute on 2 cores)."""


@command_doc("The shared option groups of ``scara tune`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        storage_parent("study to create or resume (default scara-<controller>, with -pareto for --objective pareto)"),
        seed_parent(
            0,
            "sampler seed (default 0); worker k of --n-jobs uses seed+k; give every machine "
            "sharing a study its own seed",
        ),
        arm_parent(),
    ]


@command_doc("Add the ``scara tune`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    # --objective, --cost, --tv-weight and --constraint are checked by ObjectiveConfig when the command runs, and
    # their help names the choices and defaults in words (tests/test_cli_errors.py checks them against
    # tuning.objectives): importing the objectives loads the stability package (python-control), 1-2 s
    from scara_gym.baselines.scenarios import THESIS_SCENARIOS
    from scara_gym.tuning.batch import BATCH_SIZE_MAX, DEFAULT_BATCH_SIZE
    from scara_gym.tuning.space import CONTROLLER_KINDS, DEFAULT_RATIO, SOUND_RATIO
    from scara_gym.tuning.study import DEFAULT_GRACE_S, DEFAULT_HEARTBEAT_S, SAMPLERS

    g = p.add_argument_group("search space")
    g.add_argument(
        "--controller",
        choices=CONTROLLER_KINDS,
        help="fuzzy (default): the fuzzy I-PD constants; ipd: the linear I-PD gains Ki, Kp, Kd (the fair comparison)",
    )
    g.add_argument(
        "--params",
        metavar="LIST",
        help="comma-separated constants per joint: L_e,L_De,L_y,L_Dy,H_I,"
        "H_PD,K1..K4 or the groups fuzzy, gains, loop (K1..K4,H_I,H_PD), all (default loop under "
        "--constraint sound, else fuzzy); for ipd: Ki,Kp,Kd",
    )
    g.add_argument(
        "--ratio",
        type=positive_float,
        help=f"log range x0/R .. x0*R around the centre preset (default {SOUND_RATIO:g} for fuzzy constants "
        f"under --constraint sound, else {DEFAULT_RATIO:g})",
    )
    g.add_argument(
        "--space",
        type=Path,
        metavar="FILE.json",
        help="search space file (keys controller, params, "
        "ratio, joints, bounds {name: [low, high]}, centre (preset name, file or object))",
    )
    g = p.add_argument_group("objective")
    g.add_argument(
        "--objective",
        metavar="KIND",
        help="weighted (default): cost + tv-weight * TV, "
        "both relative to the CDM baseline; pareto: tracking vs smoothness (NSGA-II)",
    )
    g.add_argument("--cost", metavar="COST", help="tracking cost: iae (default), itae or ise")
    g.add_argument("--tv-weight", type=nonnegative_float, help="weight of the smoothness term (default 0.01)")
    g.add_argument(
        "--scenarios",
        metavar="LIST",
        help=f"comma-separated NAME[:WEIGHT] of {', '.join(THESIS_SCENARIOS)} (default all six, equal weights)",
    )
    g.add_argument(
        "--constraint",
        metavar="MODE",
        help="stability constraint: sound (default): the certificate; thesis: the published test, not a proof; none",
    )
    g.add_argument(
        "--no-envelope",
        action="store_true",
        help="drop the operating-envelope constraint (random "
        "goals, offsets, payloads, load pulses, holds near 0 deg must settle)",
    )
    g = p.add_argument_group("study")
    g.add_argument(
        "--sampler", choices=SAMPLERS, help="tpe (default; nsga2 for --objective pareto), cmaes, nsga2, random"
    )
    g.add_argument(
        "--n-trials",
        type=positive_int,
        help=f"trials this run (default {DEFAULT_N_TRIALS} unless --timeout or --max-trials is given)",
    )
    g.add_argument("--timeout", type=positive_float, metavar="S", help="stop starting trials after S seconds")
    g.add_argument(
        "--max-trials",
        type=positive_int,
        metavar="N",
        help="stop once the study holds N COMPLETE trials (all workers, all machines together: a trial that would "
        "exceed N is recorded PRUNED unevaluated, so the total is never above N)",
    )
    g.add_argument("--n-jobs", type=jobs_int, default=1, help="worker processes on this machine (default 1)")
    g.add_argument(
        "--batch-size",
        type=int_in(1, BATCH_SIZE_MAX),
        default=DEFAULT_BATCH_SIZE,
        metavar="K",
        help=f"trials asked and scored together, over every core with one worker (default {DEFAULT_BATCH_SIZE}; "
        "1 draws the trials of one-at-a-time optimisation)",
    )
    g.add_argument(
        "--heartbeat",
        type=seconds_int,
        default=DEFAULT_HEARTBEAT_S,
        metavar="S",
        help=f"heartbeat interval on SQLite/PostgreSQL (default {DEFAULT_HEARTBEAT_S} s)",
    )
    g.add_argument(
        "--grace",
        type=seconds_int,
        default=DEFAULT_GRACE_S,
        metavar="S",
        help=f"a trial without heartbeat for S s is failed and retried (default {DEFAULT_GRACE_S} s)",
    )
    g = p.add_argument_group("output")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--no-table", action="store_true", help="do not print the comparison table at the end")
    g.add_argument("--no-empirical", action="store_true", help="skip the empirical re-check of the best trial")
    g.add_argument("--json", action="store_true", help="print the summary and comparison as JSON")
    from scara_gym.tuning.certified import DEFAULT_CANDIDATE_TIME_S, DEFAULT_CANDIDATES, DEFAULT_CERTIFY_TIME_S
    from scara_gym.tuning.commands.stability import TASK_FAMILIES

    g = p.add_argument_group("certified tuning (the task certificate of the best feasible trials, after the study)")
    g.add_argument(
        "--certify",
        choices=TASK_FAMILIES,
        metavar="FAMILY",
        help="certify the feasible trials in the order of their objective on a task family "
        f"({', '.join(TASK_FAMILIES)}) until one is certified: the certified best (stored in the study; "
        "`scara report` names it)",
    )
    g.add_argument(
        "--certify-candidates",
        type=count_int,
        default=DEFAULT_CANDIDATES,
        metavar="N",
        help=f"feasible trials certified at most (default {DEFAULT_CANDIDATES})",
    )
    g.add_argument(
        "--certify-time",
        type=positive_float,
        default=DEFAULT_CERTIFY_TIME_S,
        metavar="S",
        help=f"time for the whole certification [s] (default {DEFAULT_CERTIFY_TIME_S:g})",
    )
    g.add_argument(
        "--certify-candidate-time",
        type=positive_float,
        default=DEFAULT_CANDIDATE_TIME_S,
        metavar="S",
        help=f"time for one candidate at most [s] (default {DEFAULT_CANDIDATE_TIME_S:g})",
    )


def parse_scenarios(text: str) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """Parse ``--scenarios``: ``a,b:2,c`` -> names and weights.

    Parameters
    ----------
    text : str
        The option's value.

    Returns
    -------
    names : tuple of str
        The scenario names.
    weights : tuple of float
        Their weights (empty when none is given; 1 where one is missing).

    Raises
    ------
    ParameterError
        Naming ``--scenarios`` if a weight is not a number or no scenario is named.
    """
    names, weights, any_w = [], [], False
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        name, _, w = item.partition(":")
        names.append(name.strip())
        if w:
            any_w = True
            try:
                weights.append(float(w))
            except ValueError:
                raise ParameterError(f"--scenarios: weight of {name!r} must be a number, got {w!r}") from None
        else:
            weights.append(1.0)
    if not names:
        raise ParameterError("--scenarios must name at least one scenario")
    return tuple(names), tuple(weights) if any_w else ()


def _parses(parse: Any, data: dict[str, Any]) -> bool:
    """Whether ``parse(data)`` succeeds (a ParameterError counts as parsed: the type was right)."""
    try:
        parse(data)
    except ParameterError:
        return True
    except (TypeError, ValueError):
        return False
    return True


def _space_dict(args: argparse.Namespace, base: Problem | None) -> dict[str, Any]:
    """The search space (as a dict) that --space, --controller, --params and --ratio describe over ``base``."""
    from scara_gym.tuning.objectives import DEFAULT_CONSTRAINT
    from scara_gym.tuning.space import SearchSpace, default_params, default_ratio

    if args.space is not None:
        from scara_gym.tuning.io import read_json_object

        raw = read_json_object("--space", args.space, "a search space JSON file")
        try:
            space_d: dict[str, Any] = SearchSpace.from_dict(raw).to_dict()
        except ParameterError as exc:
            raise UsageError(f"--space {args.space}: {exc}") from None
        except (TypeError, ValueError) as exc:  # a value of the wrong type: name its key
            key = next((k for k in raw if not _parses(SearchSpace.from_dict, {k: raw[k]})), None)
            what = f"{key!r} = {raw[key]!r} has the wrong type" if key is not None else "a value has the wrong type"
            raise UsageError(f"--space {args.space}: {what} ({exc})") from None
        if args.controller not in (None, space_d.get("controller")):
            raise ParameterError(
                f"--controller {args.controller} contradicts the space file's controller {space_d.get('controller')!r}"
            )
    elif base is not None and args.controller in (None, base.space.controller):
        space_d = base.space.to_dict()
    else:
        space_d = {"controller": args.controller or "fuzzy"}
    if args.space is None and "params" not in space_d:  # a new space: the default depends on the constraint
        mode = args.constraint or (base.objective.constraint if base is not None else DEFAULT_CONSTRAINT)
        space_d["params"] = list(default_params(str(space_d["controller"]), mode))
        space_d["ratio"] = default_ratio(str(space_d["controller"]), mode)
    if args.params is not None:
        space_d["params"] = [s.strip() for s in args.params.split(",") if s.strip()]
        space_d.pop("bounds", None)
    if args.ratio is not None:
        space_d["ratio"] = args.ratio
    return space_d


_OBJECTIVE_FLAGS = {"kind": "--objective", "cost": "--cost", "tv_weight": "--tv-weight", "constraint": "--constraint"}
"""ObjectiveConfig field -> the option that sets it."""


def _objective(args: argparse.Namespace, base: Problem | None) -> ObjectiveConfig:
    """The objective the options describe over ``base``; a bad value is a UsageError naming its option."""
    from scara_gym.tuning.objectives import ObjectiveConfig

    obj_d: dict[str, Any] = base.objective.to_dict() if base is not None else {}
    given = {"kind": args.objective, "cost": args.cost, "tv_weight": args.tv_weight, "constraint": args.constraint}
    obj_d.update({k: v for k, v in given.items() if v is not None})
    if args.no_envelope:
        obj_d["envelope"] = False
    if args.scenarios is not None:
        obj_d["scenarios"], obj_d["weights"] = parse_scenarios(args.scenarios)
    try:
        return ObjectiveConfig.from_dict(obj_d)
    except ParameterError as exc:
        msg = str(exc)
        for name, flag in (("objective", "--objective"), *_OBJECTIVE_FLAGS.items()):
            if msg.startswith(name + " must"):
                raise UsageError(flag + msg[len(name) :]) from None
        raise


def problem_from_args(args: argparse.Namespace, base: Problem | None) -> Problem:
    """The problem the options describe.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    base : Problem or None
        A stored problem to start from (None: the defaults).

    Returns
    -------
    Problem
        The problem.
    """
    from scara_gym.params import THESIS_ARM
    from scara_gym.tuning.objectives import Problem
    from scara_gym.tuning.space import SearchSpace

    arm = getattr(args, "arm", None)  # --arm, else the stored study's arm (None: the thesis arm)
    arm = (base.arm if base is not None else None) if arm is None else (None if arm == THESIS_ARM else arm)
    return Problem(SearchSpace.from_dict(_space_dict(args, base)), _objective(args, base), arm)


def _differences(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: stored {va!r}, given {vb!r}")
    return out


def _worker_spec(args: argparse.Namespace, fresh: Problem) -> WorkerSpec:
    """Study name, sampler and budget of this run (validated before any storage is touched)."""
    from scara_gym.tuning.workers import WorkerSpec

    n_obj = fresh.objective.n_objectives
    if args.seed is not None and args.seed + args.n_jobs - 1 > SEED_MAX:
        raise UsageError(
            f"--seed {args.seed} with --n-jobs {args.n_jobs}: worker k seeds its sampler with seed+k, which must "
            f"stay <= {SEED_MAX}; give --seed <= {SEED_MAX - args.n_jobs + 1}"
        )
    sampler = args.sampler or ("nsga2" if n_obj > 1 else "tpe")
    if sampler == "cmaes" and n_obj > 1:
        raise UsageError("--sampler cmaes is single-objective; use nsga2 or tpe with --objective pareto")
    name = args.study_name or f"scara-{fresh.space.controller}" + ("-pareto" if n_obj > 1 else "")
    n_trials = args.n_trials
    if n_trials is None and args.timeout is None and args.max_trials is None:
        n_trials = DEFAULT_N_TRIALS
    return WorkerSpec(
        storage=args.storage,
        study_name=name,
        sampler=sampler,
        seed=args.seed,
        n_trials=n_trials,
        timeout=args.timeout,
        max_trials=args.max_trials,
        heartbeat_interval=args.heartbeat,
        grace_period=args.grace,
        batch_size=args.batch_size,
        numba_threads=None if args.n_jobs == 1 else 1,  # one worker: its batches' kernel calls use every core
    )


def _open_study(args: argparse.Namespace, spec: WorkerSpec, fresh: Problem) -> tuple[Any, Problem, bool]:
    """Create or resume the study; a resumed study must hold the problem the options describe."""
    from scara_gym.tuning.workers import open_spec_storage, setup_study
    from scara_gym.tuning.workers import stored_problem as get_stored

    name = spec.study_name
    storage = open_spec_storage(spec, create=True)
    stored = get_stored(storage, name)
    problem = fresh if stored is None else problem_from_args(args, stored)
    if stored is not None and problem.arm != stored.arm:
        from scara_gym.armfile import describe_arm
        from scara_gym.params import THESIS_ARM

        raise UsageError(
            f"study {name!r} was tuned for the {describe_arm(stored.arm or THESIS_ARM)}, not the "
            f"{describe_arm(problem.arm or THESIS_ARM)}: resume it with its own arm or pick a new --study-name"
        )
    if stored is not None and problem.to_dict() != stored.to_dict():
        diff = "; ".join(_differences(stored.to_dict(), problem.to_dict()))
        raise UsageError(
            f"study {name!r} exists with another problem ({diff[:300]}); resume it without those "
            "options or pick a new --study-name"
        )
    study, held, created = setup_study(spec, problem, storage)
    if held.to_dict() != problem.to_dict():
        raise UsageError(f"study {name!r} was just created by another worker with another problem")
    return study, problem, created


def _run_trials(args: argparse.Namespace, spec: WorkerSpec, study: Any, problem: Problem) -> Any:
    """Run this run's trials in one or ``--n-jobs`` worker processes, with a progress bar."""
    import optuna

    from scara_gym.tuning.study import Progress
    from scara_gym.tuning.workers import run_worker, run_workers

    total = spec.n_trials
    if total is None and args.max_trials is not None:
        done = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
        total = max(0, args.max_trials - done)
    progress = Progress(total, enabled=False if (args.no_progress or args.json) else None)
    try:
        if args.n_jobs == 1:
            return run_worker(spec, study, problem, progress=progress)
        return run_workers(spec, args.n_jobs, progress=progress)
    finally:
        progress.close()


def _certify(args: argparse.Namespace, study: Any, problem: Problem) -> Any:
    """``--certify``: the certified best (:func:`scara_gym.tuning.certified.certify_study`), None without a feasible
    trial; one line per candidate on stderr as it comes (unless ``--json``)."""
    from scara_gym.tuning.certified import certify_study
    from scara_gym.tuning.trials import has_feasible

    if not has_feasible(study):
        if not args.json:
            sys.stderr.write(f"scara tune: --certify {args.certify}: no feasible trial to certify\n")
        return None

    def show(c: Any) -> None:
        if not args.json:
            verdict = "certified" if c.certified else f"not certified ({100 * c.certified_fraction:.3g} %: {c.reason})"
            sys.stderr.write(
                f"scara tune: {args.certify}: trial #{c.trial} (objective {c.value:.6g}) {verdict}, {c.seconds:.0f} s\n"
            )

    return certify_study(
        study,
        problem,
        args.certify,
        max_candidates=args.certify_candidates,
        time_limit_s=args.certify_time,
        candidate_time_s=args.certify_candidate_time,
        on_candidate=show,
    )


def _print_result(
    args: argparse.Namespace, spec: WorkerSpec, study: Any, problem: Problem, res: Any, certified: Any = None
) -> None:
    """The run's summary (stderr), the comparison table (stdout), or one JSON object (with ``certified``, the
    certified best, when ``--certify`` was given)."""
    from scara_gym.tuning.report import baseline_entries, compare, format_table, study_summary, tuned_entry

    summary = study_summary(study, problem)
    entries = [*baseline_entries(), tuned_entry(study, problem)]
    cmp = None if args.no_table and not args.json else compare(problem, entries, empirical=not args.no_empirical)
    if cmp is not None and cmp.controllers[2]["empirical"] is not None:
        # the verdict travels with the study (optuna-dashboard shows study user attributes)
        study.set_user_attr(f"empirical_check_trial_{entries[2].trial}", cmp.controllers[2]["empirical"])
    if args.json:
        run = {"states": res.states, "interrupted": res.interrupted, "elapsed_s": res.elapsed_s}
        out = {"run": run, "summary": summary, "comparison": cmp.to_dict() if cmp else None}
        if args.certify is not None:
            out["certified"] = None if certified is None else certified.to_dict()
        print(json.dumps(out, default=str))
        return
    ran = ", ".join(f"{v} {k}" for k, v in sorted(res.states.items())) or "no trials"
    vals = ", ".join(f"{v:.6g}" for v in summary["best"]["values"])
    what = "objective" if problem.objective.n_objectives == 1 else "tracking, smoothness"
    from scara_gym.tuning.report import has_feasible

    best = "best trial" if has_feasible(study) else "no feasible trial yet; least infeasible trial"
    number = summary["best"]["number"]
    sys.stderr.write(f"scara tune: {ran} in {res.elapsed_s:.1f} s; {best} #{number}: {what} {vals}\n")
    if certified is not None:
        sys.stderr.write(f"scara tune: {certified.describe()}\n")
    if cmp is not None:
        print(format_table(cmp))
    where = "" if args.storage is None else f" --storage {shlex.quote(args.storage)}"
    sys.stderr.write(f"figures and preset: scara report --study-name {shlex.quote(spec.study_name)}{where}\n")


def _remove_if_empty(storage_spec: Any, study: Any, files_before: set[Path]) -> None:
    """Delete ``study`` unless it holds a COMPLETE trial, and the storage files this run created unless another
    study lives in them (the cleanup of a run that failed; best effort: the failure is what gets reported)."""
    import optuna

    with contextlib.suppress(Exception):
        if study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
            return
        from scara_gym.tuning.batch.storage import study_storage

        storage = study_storage(study)
        optuna.delete_study(study_name=study.study_name, storage=storage)
        if optuna.get_all_study_summaries(storage, include_best_trial=False):
            return
        from scara_gym.tuning.study import storage_files

        for p in storage_files(storage_spec):
            if p not in files_before:
                p.unlink(missing_ok=True)


@command_doc("Run ``scara tune``.")
def run(args: argparse.Namespace) -> int:
    import optuna

    from scara_gym.tuning.commands.common import check_storage_file
    from scara_gym.tuning.study import parse_storage, storage_errors, storage_files

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    gc.freeze()  # the modules loaded so far live as long as the run: the collector need not scan them again
    fresh = problem_from_args(args, None)  # validates every option before any storage is touched
    spec = _worker_spec(args, fresh)
    storage_spec = parse_storage(args.storage)
    check_storage_file(storage_spec)
    files_before = {p for p in storage_files(storage_spec) if p.exists()}
    try:
        with storage_errors(storage_spec, creating=True):
            study, problem, created = _open_study(args, spec, fresh)
    except Exception:  # whatever failed while the study was set up: the storage files this run made go too
        for p in storage_files(storage_spec):
            if p not in files_before:
                with contextlib.suppress(OSError):  # a read-only file system: the failure is what is reported
                    p.unlink(missing_ok=True)
        raise
    if not args.json:
        before = len(study.get_trials(deepcopy=False))
        verb = "created" if created else f"resumed ({before} trials so far)"
        sys.stderr.write(
            f"scara tune: study {spec.study_name!r} {verb} in {storage_spec.display}; sampler {spec.sampler}, "
            f"seed {args.seed}, {args.n_jobs} worker(s)\n"
        )
    gc.freeze()  # nor the storage, the problem and the kernels' code, which live as long too
    try:
        with storage_errors(storage_spec):
            res = _run_trials(args, spec, study, problem)
    except Exception:
        if created:  # a study this run created and that failed before any trial completed leaves nothing behind
            _remove_if_empty(storage_spec, study, files_before)
        raise
    certified = None
    if args.certify is not None and res.interrupted is None:
        with storage_errors(storage_spec):
            certified = _certify(args, study, problem)
    with storage_errors(storage_spec):
        _print_result(args, spec, study, problem, res, certified)
    if res.interrupted is not None:
        sys.stderr.write(
            f"scara tune: interrupted by signal {res.interrupted}; the trials in flight were recorded as FAIL\n"
        )
        return 128 + res.interrupted
    return 0


__all__ = ["DEFAULT_N_TRIALS", "HELP", "add_arguments", "parents", "parse_scenarios", "problem_from_args", "run"]
