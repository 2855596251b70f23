"""Reinforcement-learning agents that propose the fuzzy constants (Stable-Baselines3 PPO, SAC, TD3).

On ``ScaraFuzzyIPDTune-v0`` the agent is a contextual gain proposer: each episode is one step, the
observation is the task context (goal angles, move duration, payload when observable, plant) and the
action is the set of fuzzy constants, rewarded by log(J_CDM / J) against the CDM I-PD baseline on the same
task. On ``ScaraFuzzyIPD-v0`` it is a gain scheduler that resets the constants every decision interval.

The package follows RL Zoo's split, one job a module, each importing only modules listed before it:

* :mod:`.defaults`: every default (names, seeds, files, task randomisation); the hyperparameters and budgets
  are the RL Zoo files ``hyperparams/<algo>.yml`` (``rl_zoo3.train --conf-file`` reads them too);
* :mod:`.config`: :class:`RunConfig`, the hyperparameters checked against SB3;
* :mod:`.checkpoints`: checkpoints and RNG state (exact resume);
* :mod:`.vec_env`: replayable sub-envs and :class:`WorkerVecEnv`, whose worker errors keep their type;
* :mod:`.evaluation`: returns of a policy, the thesis preset and the CDM baseline on seeded tasks;
* :mod:`.session`, :mod:`.callbacks`, :mod:`.exp_manager`: :func:`train` and :func:`resume`;
* :mod:`.agent`: :func:`load_agent`, :func:`propose`, :func:`schedule`;
* :mod:`.plots`, :mod:`.held_out`, :mod:`.eval_report`: :func:`evaluate_run` (``scara rl eval``);
* :mod:`.hyperparams_opt`: :func:`tune_hyperparams` (``scara rl tune``).

Every public name is importable from here; a submodule is imported on first use of one of its names, so
reading the defaults (``scara --help``) does not load SB3 and PyTorch.
"""

from __future__ import annotations

from scara_gym.lazy import lazy_exports

_EXPORTS: dict[str, tuple[str, ...]] = {
    "defaults": (
        "ALGOS",
        "BEST_DIR",
        "BUFFER_FILE",
        "CHECKPOINTS_DIR",
        "CONFIG_FILE",
        "DEFAULT_ENV",
        "DEFAULT_ENV_KWARGS",
        "DEFAULT_EVAL_SEED",
        "EVAL_FILE",
        "FINAL_DIR",
        "HELD_OUT_SEED",
        "HYPERPARAMS_FILE",
        "KEEP_CHECKPOINTS",
        "LATEST",
        "MODEL_FILE",
        "MONITOR_FILE",
        "ON_POLICY",
        "PROJECT_ENVS",
        "STATE_FILE",
        "TB_DIR",
        "TORCH_THREADS",
        "VECNORM_FILE",
        "VEC_ENVS",
        "default_hyperparams",
        "resolved_env_kwargs",
    ),
    "config": ("RunConfig", "check_hyperparams", "model_kwargs"),
    "vec_env": (
        "EnvFactory",
        "RemoteTraceback",
        "ReplayableEnv",
        "WorkerVecEnv",
        "check_env_id",
        "make_env",
        "make_vec_env",
    ),
    "evaluation": ("EvalResult", "HeldOut", "cdm_returns", "rollout_returns"),
    "checkpoints": ("latest_checkpoint",),
    "callbacks": ("EVAL_COLUMNS", "RunCallback"),
    "exp_manager": ("TrainResult", "resume", "train"),
    "agent": ("Agent", "laws_to_action", "load_agent", "propose", "resolve_model_dir", "schedule"),
    "eval_report": ("RunEvaluation", "evaluate_run"),
    "hyperparams_opt": ("HP_STUDY_ATTR", "sample_hyperparams", "tune_hyperparams"),
}
"""Submodule -> the public names it defines that this package hands on."""
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
_ALIASES = {"JOINTS_OF": ("scara_gym.kernel", "JOINT_SETS")}
"""Former names kept working: the joint sets are the kernel's."""

__all__ = sorted([*_WHERE, *_ALIASES])


__getattr__, __dir__ = lazy_exports(
    __name__, {**{n: f".{m}" for n, m in _WHERE.items()}, **{n: f"{m}:{a}" for n, (m, a) in _ALIASES.items()}}
)
