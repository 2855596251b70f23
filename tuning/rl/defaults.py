"""The RL workbench's defaults, each defined here once: names, seeds, files, task randomisation, hyperparameters.

The hyperparameters and the training budget (``n_timesteps``, ``n_envs``) of every algorithm on every env are
the RL Zoo files ``hyperparams/<algo>.yml`` beside this module (``rl_zoo3.train --conf-file`` reads them as
they are); :func:`default_hyperparams` turns an entry into the JSON form a run stores. This module imports
neither SB3 nor torch, so the command line can show these defaults without loading them.
"""

from __future__ import annotations

import ast
import copy
import json
from collections.abc import Mapping
from functools import cache
from pathlib import Path

import yaml

from scara_gym.envs import ONESHOT_ID, SCHEDULE_V0_ID, SCHEDULE_V1_ID, SCHEDULED_ID, canonical_id
from scara_gym.errors import ParameterError
from scara_gym.tuning.space import DEFAULT_RATIO

JSONValue = None | bool | int | float | str | list["JSONValue"] | dict[str, "JSONValue"]
"""A JSON value (what a run stores of its hyperparameters and env options)."""
Hyperparams = dict[str, JSONValue]
"""An algorithm's hyperparameters in the JSON form stored with every run (see :func:`default_hyperparams`)."""

ALGOS = ("ppo", "sac", "td3")
"""Supported SB3 algorithms."""
ON_POLICY = ("ppo",)
PROJECT_ENVS = (ONESHOT_ID, SCHEDULED_ID, SCHEDULE_V0_ID, SCHEDULE_V1_ID)
"""The project's env ids: the one-shot gain proposer (default), the per-interval constants env and the gain
scheduler (plain, bumpless). The scheduler's former ids map to these (:func:`scara_gym.envs.canonical_id`)."""
ENV_HELP = (
    f"{ONESHOT_ID} (default: one-shot gain proposal), {SCHEDULED_ID} (the constants of every 20 ms), "
    f"{SCHEDULE_V1_ID} (gain scheduler, bumpless) or {SCHEDULE_V0_ID} (gain scheduler)"
)
"""The project's env ids in words, for the command line's ``--env`` help."""
DEFAULT_ALGO = ALGOS[0]
DEFAULT_ENV = PROJECT_ENVS[0]
VEC_ENVS = ("subproc", "dummy")
"""'subproc': one worker process per env (:class:`~.vec_env.WorkerVecEnv`); 'dummy': all envs in this process."""
DEFAULT_VEC_ENV = VEC_ENVS[0]
DEFAULT_SEED = 0
DEFAULT_EVAL_EPISODES = 32
"""Tasks per periodic evaluation."""
EVAL_FREQ_FRACTION = 10
"""Default evaluation (and checkpoint) period: the budget / 10, a multiple of n_envs."""
TORCH_THREADS = 1
"""PyTorch CPU threads during training and evaluation: one, for bit-exact reproducibility (the nets are small)."""
DEFAULT_EVAL_SEED = 1_000_003
"""Seed of the periodic-evaluation task set (distinct from the training streams seed + i)."""
HELD_OUT_SEED = 2_000_003
"""Seed of the held-out randomised task set of :func:`~.eval_report.evaluate_run`."""
HELD_OUT_EPISODES = 100
"""Held-out tasks of :func:`~.eval_report.evaluate_run`."""
TUNE_TIMESTEPS, TUNE_N_TRIALS, TUNE_EVAL_EPISODES, TUNE_VEC_ENV = 4096, 20, 64, "dummy"
"""Hyperparameter search defaults: training steps, trials, evaluation tasks per trial, vector env."""
KEEP_CHECKPOINTS = 2
CONFIG_FILE, HYPERPARAMS_FILE, META_FILE = "config.json", "hyperparams.json", "meta.json"
MONITOR_FILE, EVAL_FILE = "monitor.csv", "evaluations.csv"
CHECKPOINTS_DIR, FINAL_DIR, BEST_DIR, TB_DIR = "checkpoints", "model", "best", "tb"
LATEST = "LATEST"
STATE_FILE, MODEL_FILE, BUFFER_FILE, VECNORM_FILE = "state.pkl", "model.zip", "replay_buffer.pkl", "vecnormalize.pkl"

ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU"}
"""Activation names of the stored hyperparameters -> their ``torch.nn`` class names."""
OWN_KEYS = ("normalize", "action_noise_std")
"""Hyperparameter keys that are not SB3 constructor arguments (VecNormalize options; TD3/SAC Gaussian noise std)."""
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
"""The RL Zoo hyperparameter files, one per algorithm."""
_RUN_KEYS = ("n_timesteps", "n_envs")

DEFAULT_ENV_KWARGS: dict[str, dict[str, JSONValue]] = {
    env_id: {"payload": [0.0, 1.0], "goal_deg": [20.0, 120.0], "move_duration": [0.5, 1.5], "ratio": DEFAULT_RATIO}
    for env_id in PROJECT_ENVS
}
"""Env options the agents train on by default (``--env-kwargs`` overrides key by key): payload 0-1 kg, goal
angles 20-120 deg per joint, move durations 0.5-1.5 s on the 2 s horizon, so the agent must propose
constants per context (the thesis tasks, no load or 0.8 kg and 90 deg in 1 s, lie inside); and the action
box x/4 .. 4x around the thesis preset, the search space of ``scara tune`` (tuning.space.DEFAULT_RATIO),
so agents and studies search the same constants."""


def check_algo(algo: str) -> None:
    """ParameterError unless ``algo`` is one of :data:`ALGOS`.

    Parameters
    ----------
    algo : str
        The algorithm's name, as the user gave it.

    Raises
    ------
    ParameterError
        Naming ``algo`` and the choices.
    """
    if algo not in ALGOS:
        raise ParameterError(f"algo must be one of {', '.join(ALGOS)}; got {algo!r}")


@cache
def _zoo_file(algo: str) -> dict[str, dict[str, JSONValue]]:
    with open(HYPERPARAMS_DIR / f"{algo}.yml") as fh:
        return yaml.safe_load(fh)


def zoo_entry(algo: str, env_id: str) -> dict[str, JSONValue]:
    """The RL Zoo entry of an algorithm for an env.

    Parameters
    ----------
    algo : str
        One of :data:`ALGOS`.
    env_id : str
        The env's id.

    Returns
    -------
    dict
        A copy of the entry (the ``default`` entry for an env the file does not name).

    Raises
    ------
    ParameterError
        If ``algo`` is not one of :data:`ALGOS`.
    """
    check_algo(algo)
    table = _zoo_file(algo)
    return copy.deepcopy(table.get(canonical_id(env_id), table["default"]))


def training_budget(algo: str, env_id: str) -> tuple[int, int]:
    """The default budget of an algorithm on an env: the Zoo entry's n_timesteps and n_envs.

    Parameters
    ----------
    algo, env_id : str
        The algorithm (one of :data:`ALGOS`) and the env's id, as :func:`zoo_entry` takes them.

    Returns
    -------
    timesteps : int
        Env steps over all sub-envs.
    n_envs : int
        Sub-envs.
    """
    entry = zoo_entry(algo, env_id)
    return int(entry["n_timesteps"]), int(entry.get("n_envs", 1))


def default_eval_freq(timesteps: int, n_envs: int) -> int:
    """Steps between evaluations by default: a tenth of the budget, a multiple of ``n_envs`` (at least one step).

    Parameters
    ----------
    timesteps : int
        The budget [env steps].
    n_envs : int
        Sub-envs.

    Returns
    -------
    int
        The period [env steps].
    """
    return max(n_envs, timesteps // EVAL_FREQ_FRACTION // n_envs * n_envs)


def parse_kwargs(text: str) -> dict[str, JSONValue]:
    """An RL Zoo keyword string, ``"dict(a=1, activation_fn=nn.Tanh)"`` or ``"{'a': 1}"``, as a JSON object.

    ``nn.<Class>`` becomes its activation name (:data:`ACTIVATIONS`); anything else must be a literal. Parsed,
    never evaluated.

    Parameters
    ----------
    text : str
        The keyword string.

    Returns
    -------
    dict
        The JSON object.

    Raises
    ------
    ParameterError
        If the string is not a dict of literals and ``nn.<Class>`` activations.
    """
    try:
        node = ast.parse(text, mode="eval").body
    except SyntaxError as exc:
        raise ParameterError(f"not a keyword dict: {text!r} ({exc.msg})") from None
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        return {str(kw.arg): _literal(kw.value, text) for kw in node.keywords}
    value = _literal(node, text)
    if not isinstance(value, dict):
        raise ParameterError(f"not a keyword dict: {text!r}")
    return value


def _literal(node: ast.expr, text: str) -> JSONValue:
    names = {cls: name for name, cls in ACTIVATIONS.items()}
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "nn":
        if node.attr not in names:
            raise ParameterError(
                f"activation nn.{node.attr} in {text!r}: use one of {', '.join('nn.' + c for c in names)}"
            )
        return names[node.attr]
    try:
        return ast.literal_eval(node)
    except ValueError:
        raise ParameterError(f"not a literal in {text!r}: {ast.unparse(node)}") from None


def from_zoo(entry: Mapping[str, JSONValue]) -> Hyperparams:
    """An RL Zoo entry in the stored JSON form: kwargs strings parsed, ``noise_type: normal`` + ``noise_std`` as
    ``action_noise_std``, ``normalize`` false or VecNormalize options with the algorithm's gamma (as RL Zoo
    does), the run keys (n_timesteps, n_envs) left out.

    Parameters
    ----------
    entry : Mapping
        An RL Zoo entry.

    Returns
    -------
    Hyperparams
        The stored form.
    """
    hp = {k: copy.deepcopy(v) for k, v in entry.items() if k not in _RUN_KEYS}
    if isinstance(hp.get("policy_kwargs"), str):
        hp["policy_kwargs"] = parse_kwargs(hp["policy_kwargs"])
    noise = hp.pop("noise_type", None)
    std = hp.pop("noise_std", None)
    if noise is not None:
        if noise != "normal":
            raise ParameterError(f"noise_type {noise!r}: only 'normal' action noise is supported")
        hp["action_noise_std"] = std
    norm = hp.get("normalize", False)
    if isinstance(norm, str):
        norm = parse_kwargs(norm)
    if norm is True:
        norm = {}
    if isinstance(norm, dict) and "gamma" in hp:
        norm["gamma"] = hp["gamma"]
    hp["normalize"] = norm
    return hp


def default_hyperparams(algo: str, env_id: str = DEFAULT_ENV) -> Hyperparams:
    """The default hyperparameters of an algorithm on an env in the stored JSON form (see ``hyperparams/*.yml``).

    Parameters
    ----------
    algo, env_id : str
        The algorithm (one of :data:`ALGOS`) and the env's id (default :data:`DEFAULT_ENV`), as :func:`zoo_entry`
        takes them.

    Returns
    -------
    Hyperparams
        :func:`from_zoo` of its :func:`zoo_entry`.
    """
    return from_zoo(zoo_entry(algo, env_id))


def resolved_env_kwargs(env_id: str, env_kwargs: Mapping[str, JSONValue] | None) -> dict[str, JSONValue]:
    """The project default task randomisation of an env updated with given options.

    Parameters
    ----------
    env_id : str
        The env's id.
    env_kwargs : Mapping or None
        Options replacing the defaults key by key.

    Returns
    -------
    dict
        The options, as JSON values.
    """
    out = copy.deepcopy(DEFAULT_ENV_KWARGS.get(canonical_id(env_id), {}))
    out.update(json.loads(json.dumps(dict(env_kwargs or {}))))
    return out


__all__ = [
    "ACTIVATIONS",
    "ALGOS",
    "BEST_DIR",
    "BUFFER_FILE",
    "CHECKPOINTS_DIR",
    "CONFIG_FILE",
    "DEFAULT_ALGO",
    "DEFAULT_ENV",
    "DEFAULT_ENV_KWARGS",
    "DEFAULT_EVAL_EPISODES",
    "DEFAULT_EVAL_SEED",
    "DEFAULT_SEED",
    "DEFAULT_VEC_ENV",
    "ENV_HELP",
    "EVAL_FILE",
    "FINAL_DIR",
    "HELD_OUT_EPISODES",
    "HELD_OUT_SEED",
    "HYPERPARAMS_DIR",
    "HYPERPARAMS_FILE",
    "KEEP_CHECKPOINTS",
    "LATEST",
    "META_FILE",
    "MODEL_FILE",
    "MONITOR_FILE",
    "ON_POLICY",
    "OWN_KEYS",
    "PROJECT_ENVS",
    "STATE_FILE",
    "TB_DIR",
    "TORCH_THREADS",
    "TUNE_EVAL_EPISODES",
    "TUNE_N_TRIALS",
    "TUNE_TIMESTEPS",
    "TUNE_VEC_ENV",
    "VECNORM_FILE",
    "VEC_ENVS",
    "Hyperparams",
    "JSONValue",
    "check_algo",
    "default_eval_freq",
    "default_hyperparams",
    "from_zoo",
    "parse_kwargs",
    "resolved_env_kwargs",
    "training_budget",
    "zoo_entry",
]
