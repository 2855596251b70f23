"""Hyperparameter search with Optuna (RL Zoo's split: sample here, train with the result), in ``scara tune``'s storages.

Each trial trains the base :class:`RunConfig` with sampled overrides; its value (maximised) is the trial's
final evaluation, the agent's mean return on the run's fixed eval tasks.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import optuna

from scara_gym.errors import ParameterError
from scara_gym.tuning.study import (
    Progress,
    create_or_load_study,
    make_sampler,
    open_checked_storage,
    optimize,
    wait_for_study_attr,
)

from .config import RunConfig
from .defaults import Hyperparams
from .exp_manager import train

HP_STUDY_ATTR = "scara_rl_base_config"
"""Study user attribute holding the base :class:`RunConfig` (what every trial trains, before its overrides)."""


def sample_hyperparams(algo: str, trial: optuna.Trial) -> Hyperparams:
    """Hyperparameter overrides for one Optuna trial.

    PPO: learning rate, rollout length, minibatch, epochs, clip range, initial exploration (log std), width.
    SAC/TD3: learning rate, minibatch, warm-up, tau, width; TD3 also its exploration noise.

    Parameters
    ----------
    algo : str
        ``"ppo"``, ``"sac"`` or ``"td3"``.
    trial : optuna.Trial
        The trial that samples them.

    Returns
    -------
    Hyperparams
        The overrides.
    """
    width = trial.suggest_categorical("width", [32, 64, 128])
    if algo == "ppo":
        return {
            "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
            "n_steps": trial.suggest_categorical("n_steps", [32, 64, 128, 256]),
            "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128]),
            "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
            "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
            "policy_kwargs": {
                "net_arch": [width, width],
                "activation_fn": "tanh",
                "log_std_init": trial.suggest_float("log_std_init", -3.5, -1.0),
            },
        }
    hp: Hyperparams = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
        "learning_starts": trial.suggest_categorical("learning_starts", [100, 200, 500, 1000]),
        "tau": trial.suggest_categorical("tau", [0.005, 0.01, 0.02]),
        "policy_kwargs": {"net_arch": [width, width], "activation_fn": "relu"},
    }
    if algo == "td3":
        hp["action_noise_std"] = trial.suggest_float("action_noise_std", 0.05, 0.4)
    return hp


class TrialObjective:
    """Trains ``base`` with a trial's sampled hyperparameters into ``out/trial_NNNN``; returns its mean eval return.

    Parameters
    ----------
    base : RunConfig
        The run each trial varies.
    out : Path
        The folder of the trial runs.
    """

    def __init__(self, base: RunConfig, out: Path) -> None:
        self.base = base
        self.out = out

    def __call__(self, trial: optuna.Trial) -> float:
        hp = sample_hyperparams(self.base.algo, trial)
        cfg = dataclasses.replace(self.base, hyperparams={**dict(self.base.hyperparams), **hp}, progress_bar=False)
        run_dir = self.out / f"trial_{trial.number:04d}"
        if run_dir.exists():  # a retried trial (its worker died): start that run again
            shutil.rmtree(run_dir)
        res = train(cfg, run_dir)
        assert res.final_eval is not None  # a fresh run's final evaluation always runs
        s = res.final_eval.summary()
        trial.set_user_attr("run_dir", str(run_dir))
        trial.set_user_attr("hyperparams", dict(cfg.hyperparams))
        trial.set_user_attr("eval", s)
        return s["agent_mean"]


def tune_hyperparams(
    base: RunConfig,
    out: str | Path,
    *,
    storage: str | None,
    study_name: str,
    n_trials: int,
    sampler: str = "tpe",
    seed: int = 0,
    progress: bool = False,
) -> optuna.Study:
    """An Optuna study over ``base.algo``'s hyperparameters: each trial trains ``base`` with sampled overrides.

    Storage URLs, safe creation, resume by name, heartbeats and SIGINT handling are those of ``scara tune``
    (:mod:`scara_gym.tuning.study`). Trial runs go to ``out/trial_NNNN``.

    Parameters
    ----------
    base : RunConfig
        The run each trial varies.
    out : str or Path
        The folder of the trial runs.
    storage : str or None
        The ``--storage`` of the study (None: the default SQLite file).
    study_name : str
        The study's name (created, or resumed when it exists).
    n_trials : int
        Trials of this call.
    sampler : str
        The sampler (:data:`~scara_gym.tuning.study.SAMPLERS`).
    seed : int
        The sampler's seed.
    progress : bool
        Show a progress bar.

    Returns
    -------
    optuna.Study
        The hyperparameter study, new or resumed.

    Raises
    ------
    ParameterError
        If the storage or the sampler is not accepted, or a resumed study tunes another run.
    """
    opened = open_checked_storage(storage, create=True)
    stored = base.to_dict()
    study, created = create_or_load_study(
        opened,
        study_name,
        ["maximize"],
        make_sampler(sampler, seed),
        on_create=lambda s: s.set_user_attr(HP_STUDY_ATTR, stored),
    )
    if not created and wait_for_study_attr(study, HP_STUDY_ATTR) != json.loads(json.dumps(stored)):
        raise ParameterError(
            f"study {study_name!r} searches another base configuration; use another --study-name or the same options"
        )
    bar = Progress(n_trials, enabled=progress, desc=f"{base.algo} hyperparameter trials")
    try:  # the bar's 'best' display assumes minimisation: feed it the count only
        optimize(study, TrialObjective(base, Path(out)), n_trials=n_trials, callbacks=[lambda _s, _t: bar.update(1)])
    finally:
        bar.close()
    return study


__all__ = ["HP_STUDY_ATTR", "TrialObjective", "sample_hyperparams", "tune_hyperparams"]
