"""``scara rl``: train SB3 agents that propose the fuzzy constants (``train``), evaluate them (``eval``), tune them.

``scara rl train --algo ppo`` trains a contextual gain proposer on ScaraFuzzyIPDTune-v0 (the default env)
with the project's default task randomisation; ``--env ScaraFuzzyIPD-v0`` trains a gain scheduler. The run
folder (``--out``) holds config.json, hyperparams.json, monitor.csv (episode rewards), evaluations.csv
(agent vs thesis preset vs CDM I-PD), TensorBoard logs (tb/), checkpoints/ (``--resume`` continues exactly),
best/ and model/. ``scara rl eval --model DIR`` prints the ``scara report`` table of the agent against the
baselines (and a study's best with ``--study-name``) and writes figures and the agent's preset files.
``scara rl tune`` searches an algorithm's hyperparameters with Optuna (storages as in ``scara tune``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shlex
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from scara_gym.errors import ParameterError, UsageError
from scara_gym.tuning.commands.common import (
    ArgumentParser,
    arm_parent,
    command_doc,
    debug_parent,
    force_parent,
    jobs_int,
    out_parent,
    seed_parent,
    storage_parent,
)
from scara_gym.tuning.io import check_output_dir, mark_run_dir

HELP = "train / evaluate RL agents that propose the fuzzy constants (SB3)"

_TRAIN_OPTIONS = (
    "algo",
    "env",
    "n_envs",
    "seed",
    "out",
    "env_kwargs",
    "hyperparams",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "vec_env",
)
"""Options that define a run; with --resume they come from the stored config (only --timesteps may change)."""


@command_doc("Add the ``scara rl`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    # the RL defaults (tuning.rl.defaults imports numba through the search space) load only when `scara rl` is
    # the command being run, so `scara --help` stays fast; SB3 and torch load in the run functions
    from scara_gym.tuning.rl import defaults as d

    budget, n_envs = d.training_budget(d.DEFAULT_ALGO, d.DEFAULT_ENV)
    zoo = f"tuning/rl/hyperparams/<algo>.yml; {d.DEFAULT_ALGO} on {d.DEFAULT_ENV}:"  # where the budgets live
    rl_sub = p.add_subparsers(dest="rl_command", metavar="ACTION", parser_class=ArgumentParser)
    rl_sub.required = True

    t = rl_sub.add_parser(
        "train",
        help="train an agent (PPO, SAC or TD3) on a project env",
        description="Train an SB3 agent; --resume DIR continues a run exactly.",
        parents=[
            debug_parent(),
            seed_parent(None, f"seed of everything (default {d.DEFAULT_SEED})"),
            out_parent("dir", "run folder (default runs/<algo>-<env>-s<seed>)"),
            force_parent(),
            arm_parent(),
        ],
    )
    t.add_argument("--algo", choices=d.ALGOS, help=f"algorithm (default {d.DEFAULT_ALGO})")
    t.add_argument(
        "--env",
        metavar="ID",
        help=f"{d.ENV_HELP}; only the project's env ids are accepted",
    )
    t.add_argument(
        "--timesteps",
        type=int,
        metavar="N",
        help="env steps over all envs (one-shot env: simulated "
        f"episodes); default: n_timesteps of {zoo} {budget}); with --resume, the new total",
    )
    t.add_argument("--n-envs", type=jobs_int, metavar="N", help=f"parallel envs (default: n_envs of {zoo} {n_envs})")
    t.add_argument(
        "--env-kwargs",
        metavar="JSON",
        help="env options as a JSON object, over the default task "
        'randomisation, e.g. \'{"payload": [0, 0.8], "stability": "sound"}\'',
    )
    t.add_argument(
        "--hyperparams",
        metavar="JSON",
        help="hyperparameters as a JSON object over the defaults "
        "(stored in hyperparams.json), e.g. '{\"learning_rate\": 1e-4}'",
    )
    t.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR from its newest checkpoint")
    t.add_argument(
        "--eval-freq",
        type=int,
        metavar="N",
        help=f"evaluate every N steps (default timesteps/{d.EVAL_FREQ_FRACTION}; 0: only at the end)",
    )
    t.add_argument(
        "--eval-episodes", type=int, metavar="N", help=f"tasks per evaluation (default {d.DEFAULT_EVAL_EPISODES})"
    )
    t.add_argument(
        "--checkpoint-freq",
        type=int,
        metavar="N",
        help="checkpoint every N steps (default: the evaluation frequency; a final checkpoint is always written)",
    )
    t.add_argument(
        "--vec-env",
        choices=d.VEC_ENVS,
        help=f"subproc: one worker process per env, dummy: all envs in this process (default {d.DEFAULT_VEC_ENV})",
    )
    bar = t.add_mutually_exclusive_group()
    bar.add_argument(
        "--progress",
        dest="progress",
        action="store_true",
        default=None,
        help="show a progress bar (default when stderr is a terminal)",
    )
    bar.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    t.add_argument("--json", action="store_true", help="print the final summary as JSON")
    t.set_defaults(func=run_train)

    h = rl_sub.add_parser(
        "tune",
        help="tune an agent's hyperparameters with Optuna (RL-Zoo style)",
        description="Optuna study over the hyperparameters: each trial trains an agent and "
        "scores its final evaluation; storages and resume by name as in `scara tune`.",
        parents=[
            debug_parent(),
            storage_parent("study to create or resume (default scara-rl-<algo>)"),
            seed_parent(d.DEFAULT_SEED, f"seed of every trial's run and of the sampler (default {d.DEFAULT_SEED})"),
            out_parent("dir", "trial runs folder (default runs/hp-<study-name>)"),
            force_parent(),
            arm_parent(),
        ],
    )
    h.add_argument("--algo", choices=d.ALGOS, default=d.DEFAULT_ALGO, help=f"algorithm (default {d.DEFAULT_ALGO})")
    h.add_argument("--env", metavar="ID", help=f"env id (default {d.DEFAULT_ENV})")
    h.add_argument("--env-kwargs", metavar="JSON", help="env options over the default task randomisation")
    _count_option(h, "--timesteps", d.TUNE_TIMESTEPS, "training steps per trial")
    _count_option(h, "--n-trials", d.TUNE_N_TRIALS, "trials of this run")
    h.add_argument("--n-envs", type=jobs_int, metavar="N", help=f"parallel envs (default: n_envs of {zoo} {n_envs})")
    _count_option(h, "--eval-episodes", d.TUNE_EVAL_EPISODES, "eval tasks per trial")
    h.add_argument("--sampler", choices=("tpe", "random"), default="tpe", help="Optuna sampler (default tpe)")
    h.add_argument(
        "--vec-env", choices=d.VEC_ENVS, default=d.TUNE_VEC_ENV, help=f"vector env (default {d.TUNE_VEC_ENV})"
    )
    h.add_argument("--no-progress", action="store_true", help="no progress bar")
    h.set_defaults(func=run_tune)

    e = rl_sub.add_parser(
        "eval",
        help="evaluate a trained agent against the baselines (table, figures, preset)",
        description="Evaluate a trained agent on the thesis scenarios and a held-out task set.",
        parents=[
            debug_parent(),
            storage_parent("add the best constants of this `scara tune` study"),
            seed_parent(None, f"seed of the held-out tasks (default {d.HELD_OUT_SEED})"),
            out_parent("dir", "output folder (default <model>/eval)"),
            force_parent(),
        ],
    )
    e.add_argument(
        "--model",
        type=Path,
        required=True,
        metavar="DIR",
        help="run folder of `scara rl train` (or a model/checkpoint folder)",
    )
    _count_option(e, "--episodes", d.HELD_OUT_EPISODES, "held-out randomised tasks")
    e.add_argument("--no-empirical", action="store_true", help="skip the empirical re-check of tuned constants")
    e.add_argument("--json", action="store_true", help="print the held-out summary as JSON after the table")
    e.set_defaults(func=run_eval)

    from scara_gym.tuning.commands import rl_export

    rl_export.add_parser(rl_sub)


def _count_option(p: argparse.ArgumentParser, flag: str, default: int, what: str) -> None:
    """Add the whole-number option ``flag`` (metavar N) whose help is ``what`` and its default."""
    p.add_argument(flag, type=int, default=default, metavar="N", help=f"{what} (default {default})")


@command_doc("Run the chosen action (train, tune, eval).")
def run(args: argparse.Namespace) -> int:
    return int(args.func(args))


def _json_object(flag: str, text: str | None) -> dict[str, Any]:
    if text is None:
        return {}
    from scara_gym.files import parse_json

    try:
        value = parse_json(text, flag)
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
    if not isinstance(value, dict):
        raise UsageError(f'{flag} must be a JSON object {{"name": value, ...}}; got {type(value).__name__}')
    return value


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``--env-kwargs`` with ``--arm`` as the env option ``arm`` (the arm file's JSON object, which the run folder
    then holds). The tasks' payloads come from the task randomisation, as in `scara tune`, so the arm's own is
    dropped."""
    env_kwargs = _json_object("--env-kwargs", args.env_kwargs)
    if args.arm is not None:
        if "arm" in env_kwargs:
            raise UsageError("--arm is given twice: also as arm in --env-kwargs")
        from scara_gym.armfile import arm_to_dict

        env_kwargs["arm"] = arm_to_dict(args.arm.with_payload(0.0))
    return env_kwargs


EVAL_EPISODES_MAX = 100_000
"""Largest ``--eval-episodes``: the evaluation's tasks are drawn as one array (a larger count cannot be held)."""


def _nonneg(flag: str, value: int | None, lo: int = 0) -> None:
    if value is not None and value < lo:
        raise UsageError(f"{flag} must be an integer >= {lo}, got {value}")


def _episodes(value: int | None) -> None:
    """``--eval-episodes`` in [1, EVAL_EPISODES_MAX]."""
    if value is not None and not 1 <= value <= EVAL_EPISODES_MAX:
        raise UsageError(f"--eval-episodes must be an integer in [1, {EVAL_EPISODES_MAX}], got {value}")


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM ends training like Ctrl-C: workers closed, the newest checkpoint kept, exit status 130."""

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@command_doc("Run ``scara rl train`` (SIGTERM ends it as Ctrl-C does).")
def run_train(args: argparse.Namespace) -> int:
    with _sigterm_as_interrupt():
        return _train(args)


def _train(args: argparse.Namespace) -> int:
    from scara_gym.tuning import rl
    from scara_gym.tuning.rl import defaults as d

    _nonneg("--timesteps", args.timesteps, 1)
    _nonneg("--n-envs", args.n_envs, 1)
    _nonneg("--seed", args.seed)
    _nonneg("--eval-freq", args.eval_freq)
    _episodes(args.eval_episodes)
    _nonneg("--checkpoint-freq", args.checkpoint_freq)
    if args.arm is not None and args.resume is not None:
        raise UsageError("--arm cannot change a run: --resume keeps the run's arm")
    env_kwargs = _env_kwargs(args)
    hyperparams = _json_object("--hyperparams", args.hyperparams)
    command = ["scara", *sys.argv[1:]] if sys.argv and Path(sys.argv[0]).name == "scara" else ["scara", "rl", "train"]
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    if args.resume is not None:
        given = [f"--{o.replace('_', '-')}" for o in _TRAIN_OPTIONS if getattr(args, o) is not None]
        if given:
            raise UsageError(
                f"--resume takes the run's stored options; drop {', '.join(given)} (only --timesteps "
                "may change the budget)"
            )
        try:
            result = rl.resume(args.resume, timesteps=args.timesteps, progress_bar=progress, command=command)
        except KeyboardInterrupt:
            return _interrupted(args.resume)
        return _report_train(result, args.json)
    if args.env is not None:
        rl.check_env_id(args.env)
    given = {
        "algo": args.algo,
        "env_id": args.env,
        "timesteps": args.timesteps,
        "n_envs": args.n_envs,
        "seed": args.seed,
        "vec_env": args.vec_env,
        "eval_freq": args.eval_freq,
        "eval_episodes": args.eval_episodes,
        "checkpoint_freq": args.checkpoint_freq,
    }
    config = rl.RunConfig(
        **{k: v for k, v in given.items() if v is not None},
        env_kwargs=env_kwargs,
        hyperparams=hyperparams,
        progress_bar=progress,
    )  # what is not given: the defaults
    out = args.out or Path("runs") / f"{config.algo}-{config.env_id.split('-')[0]}-s{config.seed}"
    if not (out / d.CONFIG_FILE).is_file():  # an existing run: rl.train says to --resume it
        check_output_dir("--out", out, force=args.force)
    try:
        result = rl.train(config, out, command=command)
    except KeyboardInterrupt:
        return _interrupted(out)
    finally:
        if out.is_dir():  # rl.train validates everything before it creates the folder
            mark_run_dir(out, "rl train")
    return _report_train(result, args.json)


def _interrupted(run_dir: Path) -> int:
    from scara_gym.tuning import rl

    ck = rl.latest_checkpoint(run_dir)
    where = f"newest checkpoint: {ck.name}" if ck is not None else "no checkpoint yet"
    sys.stderr.write(f"scara rl train: interrupted ({where}); continue with: scara rl train --resume {run_dir}\n")
    return 130


def _report_train(result: Any, as_json: bool) -> int:
    s = result.summary()
    if as_json:
        print(json.dumps(s))
        return 0
    total, untrained = int(s["timesteps"]), int(s["untrained_steps"])
    if not untrained:
        print(f"trained {total} steps; model in {s['model_dir']}")
    else:  # the budget ended inside a rollout: say what was collected and what was trained on, once
        print(
            f"collected {total} steps and trained on {total - untrained} of them; model in {s['model_dir']} (the "
            f"last {untrained} ended inside a rollout; use a multiple of n_steps x n_envs to train on every step)"
        )
    ev = s["final_eval"]
    if ev is not None:
        print(
            f"final evaluation: agent {ev['agent_mean']:.4f} +- {ev['agent_std']:.4f}, thesis preset "
            f"{ev['thesis_mean']:.4f}, CDM I-PD {ev['cdm_mean']:.4f} (agent beats the thesis preset on "
            f"{100 * ev['agent_beats_thesis_frac']:.0f}% of the tasks)"
        )
    return 0


@command_doc("Run ``scara rl tune``.")
def run_tune(args: argparse.Namespace) -> int:
    import optuna

    from scara_gym.tuning import rl
    from scara_gym.tuning.rl import defaults as d

    _nonneg("--timesteps", args.timesteps, 1)
    _nonneg("--n-trials", args.n_trials, 1)
    _nonneg("--n-envs", args.n_envs, 1)
    _episodes(args.eval_episodes)
    _nonneg("--seed", args.seed)
    env_id = args.env or d.DEFAULT_ENV
    rl.check_env_id(env_id)
    base = rl.RunConfig(
        algo=args.algo,
        env_id=env_id,
        env_kwargs=_env_kwargs(args),
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        seed=args.seed,
        vec_env=args.vec_env,
        eval_freq=0,
        eval_episodes=args.eval_episodes,
    )
    rl.make_env(env_id, base.env_kwargs).close()  # bad env options are a usage error before any study exists
    name = args.study_name or f"scara-rl-{args.algo}"
    out = args.out or Path("runs") / f"hp-{name}"
    check_output_dir("--out", out, force=args.force)
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    try:
        study = rl.tune_hyperparams(
            base,
            out,
            storage=args.storage,
            study_name=name,
            n_trials=args.n_trials,
            sampler=args.sampler,
            seed=args.seed,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
    finally:
        if out.is_dir():
            mark_run_dir(out, "rl tune")
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        sys.stderr.write("scara rl tune: no trial completed\n")
        return 1
    best = study.best_trial
    overrides = {k: v for k, v in best.user_attrs["hyperparams"].items() if base.hyperparams.get(k) != v}
    print(
        f"study {name}: {len(done)} complete trial(s); best #{best.number}: mean eval return {best.value:.4f} "
        f"(run {best.user_attrs['run_dir']})"
    )
    hint = ["scara", "rl", "train", "--algo", args.algo]
    for flag, value in (("--env", args.env), ("--env-kwargs", args.env_kwargs), ("--arm", args.arm_file)):
        if value is not None:  # the env the hyperparameters were tuned on
            hint += [flag, str(value)]
    print(f"train with it: {shlex.join([*hint, '--hyperparams', json.dumps(overrides)])}")
    return 0


@command_doc("Run ``scara rl eval``.")
def run_eval(args: argparse.Namespace) -> int:
    from scara_gym.tuning import rl
    from scara_gym.tuning.rl import defaults as d

    _nonneg("--episodes", args.episodes, 1)
    _nonneg("--seed", args.seed)
    if args.storage is not None and args.study_name is None:
        raise UsageError("--storage needs --study-name (the study whose best constants to compare)")
    model_dir = rl.resolve_model_dir(args.model)  # a missing model is a usage error before anything is loaded
    out = args.out if args.out is not None else (args.model / "eval" if args.model.is_dir() else None)
    if out is not None:
        check_output_dir("--out", out, force=args.force, inputs=[("--model", args.model), ("--model", model_dir)])
    study = None
    if args.study_name is not None:
        import warnings

        import optuna

        from scara_gym.tuning.study import load_study, open_checked_storage

        optuna.logging.set_verbosity(optuna.logging.ERROR)
        warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
        storage = open_checked_storage(args.storage, create=False, heartbeat_interval=None)
        study = load_study(storage, args.study_name)
    try:
        ev = rl.evaluate_run(
            args.model,
            out,
            episodes=args.episodes,
            seed=args.seed if args.seed is not None else d.HELD_OUT_SEED,
            study=study,
            empirical=not args.no_empirical,
        )
    finally:
        if out is not None and out.is_dir():
            mark_run_dir(out, "rl eval")
    print(ev.table)
    held = ev.report["heldout"]["summary"]
    print()
    print(f"held-out tasks ({args.episodes}, seed {ev.report['heldout']['seed']}): {held['reward']}")
    for name in ("agent", "thesis", "optuna", "cdm"):
        if name in held:
            h = held[name]
            print(f"  {name:<7} mean {h['mean']:9.4f}  median {h['median']:9.4f}  min {h['min']:9.4f}")
    print(f"  the agent beats the thesis preset on {100 * held['agent_beats_thesis_frac']:.0f}% of the tasks")
    if args.json:
        print(json.dumps(held))
    sys.stderr.write(
        f"scara rl eval: wrote {ev.out}/ (table.txt, eval.json, heldout.csv, agent_preset.json, figures)\n"
    )
    return 0


__all__ = ["HELP", "add_arguments", "run", "run_eval", "run_train", "run_tune"]
