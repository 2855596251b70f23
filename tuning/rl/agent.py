"""Trained agents: loading one, and what it proposes (constants for a task, or a schedule of constants).

Everything here talks to the envs through their public API: ``options`` (the action layout, the decision
interval), ``current_scenario()`` and ``applied_controllers()``.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from scara_gym.controllers import JointLaw, pack_controllers
from scara_gym.envs.base import SingleEnv
from scara_gym.envs.options import ScheduledOptions
from scara_gym.envs.spaces import ActionLayout, laws_from_ctrl
from scara_gym.errors import ParameterError
from scara_gym.files import read_json
from scara_gym.kernel import JOINT_SETS, EpisodeBatch, Scenario, SimulationResult

from .checkpoints import latest_checkpoint, read_state, set_threads
from .config import algo_class
from .defaults import ALGOS, CONFIG_FILE, FINAL_DIR, META_FILE, MODEL_FILE, VECNORM_FILE, JSONValue
from .vec_env import make_env

Laws = tuple[JointLaw, JointLaw]
"""The two joint laws of a controller (joint 1, joint 2)."""


@dataclass(frozen=True)
class Agent:
    """A trained policy with what it needs to act: the SB3 model, its observation normaliser, its env.

    Attributes
    ----------
    model : stable_baselines3.common.base_class.BaseAlgorithm
        The SB3 model.
    normalizer : VecNormalize or None
        Its observation normaliser (None: observations used raw).
    algo : str
        The algorithm's name (:data:`ALGOS`).
    env_id : str
        The env it was trained on.
    env_kwargs : Mapping
        That env's options.
    path : Path
        The model folder.
    timesteps : int
        Environment steps it was trained for.
    """

    model: BaseAlgorithm
    normalizer: VecNormalize | None
    algo: str
    env_id: str
    env_kwargs: Mapping[str, JSONValue]
    path: Path
    timesteps: int

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one raw observation.

        Parameters
        ----------
        obs : ndarray
            The env's observation (normalised here when the agent has a normaliser).

        Returns
        -------
        ndarray
            The action.
        """
        x = self.normalizer.normalize_obs(obs) if self.normalizer is not None else obs
        action, _ = self.model.predict(x, deterministic=True)
        return np.asarray(action)

    def make_env(self, **overrides: JSONValue) -> gym.Env:
        """A fresh env of the kind the agent was trained on.

        Parameters
        ----------
        **overrides
            Env options replacing those it was trained with.

        Returns
        -------
        gymnasium.Env
            The env.
        """
        return make_env(self.env_id, {**dict(self.env_kwargs), **overrides})


def resolve_model_dir(path: str | Path) -> Path:
    """The folder holding model.zip.

    Parameters
    ----------
    path : str or Path
        A model folder, or the ``--out`` folder of ``scara rl train``.

    Returns
    -------
    Path
        ``path`` itself, the run's final model, or else its newest checkpoint.

    Raises
    ------
    ParameterError
        Naming ``--model`` if there is no such folder or no model in it.
    """
    p = Path(path)
    if not p.is_dir():
        raise ParameterError(
            f"--model {p}: no such folder (give the --out folder of `scara rl train` or a model "
            "folder holding model.zip)"
        )
    for cand in (p, p / FINAL_DIR):
        if (cand / MODEL_FILE).is_file():
            return cand
    ck = latest_checkpoint(p)
    if ck is not None:
        return ck
    raise ParameterError(f"--model {p}: no {MODEL_FILE} there, in {p / FINAL_DIR} or in a checkpoint")


def _meta(d: Path) -> dict[str, JSONValue]:
    """A model folder's meta.json, or for a checkpoint folder (run/checkpoints/step_N) the run's config."""
    if (d / META_FILE).is_file():
        return read_json(d / META_FILE, "model metadata")
    cfg = d.parent.parent / CONFIG_FILE
    if not cfg.is_file():
        raise ParameterError(f"{d}: no {META_FILE} and no run {CONFIG_FILE} two levels up")
    meta = read_json(cfg, "run config")
    if not isinstance(meta, dict):
        raise ParameterError(f"run config {cfg} holds a JSON {type(meta).__name__}; expected an object")
    meta["timesteps"] = int(read_state(d)["num_timesteps"])
    return meta


def load_agent(path: str | Path) -> Agent:
    """Load an agent for prediction on the CPU.

    Parameters
    ----------
    path : str or Path
        As :func:`resolve_model_dir` takes it.

    Returns
    -------
    Agent
        The agent.

    Raises
    ------
    ParameterError
        If the folder, its metadata, its model or its normaliser cannot be read, or the model's spaces are not
        its env's.
    """
    d = resolve_model_dir(path)
    try:
        meta = _meta(d)
    except (OSError, ValueError, KeyError, TypeError) as exc:  # JSONDecodeError is a ValueError
        raise ParameterError(f"--model {d}: its metadata cannot be read ({type(exc).__name__}: {exc})") from None
    algo = meta.get("algo") if isinstance(meta, dict) else None
    if algo not in ALGOS:
        raise ParameterError(f"{d}: unknown algo {algo!r} in its metadata")
    env_id = str(meta.get("env_id"))
    env_kwargs = meta.get("env_kwargs", {})
    set_threads()
    try:
        model = algo_class(str(algo)).load(d / MODEL_FILE, device="cpu")
    except Exception as exc:  # a corrupt or foreign zip: SB3 raises what zipfile, torch or pickle raise
        raise ParameterError(
            f"--model {d / MODEL_FILE} is not a readable {algo} model of Stable-Baselines3 "
            f"({type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else 'no detail'})"
        ) from None
    env = make_env(env_id, dict(env_kwargs) if isinstance(env_kwargs, Mapping) else {})
    try:
        want = (env.observation_space.shape, env.action_space.shape)
    finally:
        env.close()
    got = (model.observation_space.shape, model.action_space.shape)
    if got != want:
        raise ParameterError(
            f"--model {d / MODEL_FILE} was trained for other spaces (observation, action shapes {got}) than its "
            f"metadata's env {env_id} has ({want}): the model belongs to another env or run"
        )
    normalizer = None
    if (d / VECNORM_FILE).is_file():
        try:
            with open(d / VECNORM_FILE, "rb") as fh:
                normalizer = pickle.load(fh)  # normalize_obs needs only the statistics, not the wrapped env
        except Exception as exc:
            raise ParameterError(f"--model {d / VECNORM_FILE} is not a readable VecNormalize file ({exc})") from None
        normalizer.training = False
    return Agent(
        model,
        normalizer,
        str(algo),
        env_id,
        dict(env_kwargs),
        d,
        int(meta.get("timesteps", model.num_timesteps)),
    )


def laws_to_action(layout: ActionLayout, laws: Laws) -> tuple[np.ndarray, float]:
    """The action a with c = c_nominal * ratio**a for every constant of ``layout``, and max |a| before clipping.

    The inverse of the env's action mapping, for putting given constants (e.g. an Optuna study's best) through
    the same env.

    Parameters
    ----------
    layout : ActionLayout
        The env's action layout.
    laws : (JointLaw, JointLaw)
        The constants.

    Returns
    -------
    action : ndarray
        float32, clipped to [-1, 1].
    max_abs : float
        max |a| before clipping (> 1: the constants lie outside the action's box).

    Raises
    ------
    ParameterError
        If a constant the layout does not tune differs from the nominal one.
    """
    ctrl = pack_controllers(tuple(laws))
    nominal, amap = layout.nominal, layout.amap
    tuned = {(int(j), int(f)) for j, f in amap}
    for j in range(2):
        if not JOINT_SETS[layout.joints][j]:
            continue
        for f in range(ctrl.shape[1]):
            if (j, f) not in tuned and not np.isclose(ctrl[j, f], nominal[j, f], rtol=1e-9, atol=0.0):
                raise ParameterError(
                    f"constants differ from the env's nominal set in a field the action does not "
                    f"set (joint {j + 1}, packed index {f}); make the env with tune_gains=True"
                )
    a = np.array([math.log(ctrl[j, f] / nominal[j, f]) / math.log(layout.ratio) for j, f in amap])
    return np.clip(a, -1.0, 1.0).astype(np.float32), float(np.abs(a).max(initial=0.0))


def project_env(env: gym.Env) -> SingleEnv:
    """The project env under an env's wrappers.

    Parameters
    ----------
    env : gymnasium.Env
        A wrapped env.

    Returns
    -------
    SingleEnv
        The project env it wraps.

    Raises
    ------
    ParameterError
        For another env.
    """
    base = env.unwrapped
    if not isinstance(base, SingleEnv):
        raise ParameterError(f"this needs one of the project's envs, not {type(base).__name__}")
    return base


def propose(agent: Agent, env: gym.Env, scenario: Scenario) -> tuple[Laws, float, dict[str, object]]:
    """One-shot env: the constants the agent proposes for ``scenario``'s context, its return and the step info.

    The scenario is run with the env's joints (its context is what the agent sees); the constants returned
    are those the env ran (after projection, if the env projects onto the stability constraint).

    Parameters
    ----------
    agent : Agent
        The trained agent.
    env : gymnasium.Env
        An env of the project (wrappers allowed), a one-shot env.
    scenario : Scenario
        The task.

    Returns
    -------
    laws : (FuzzyIPDConstants, FuzzyIPDConstants)
        The constants run.
    reward : float
        The episode's return.
    info : dict
        The step's info.

    Raises
    ------
    ParameterError
        If ``env`` is not one of the project's envs.
    """
    base = project_env(env)
    layout = base.options.layout
    obs, _ = env.reset(options={"scenario": dataclasses.replace(scenario, joints=layout.joints)})
    _, r, _, _, info = env.step(agent.act(obs))
    return laws_from_ctrl(layout.nominal_laws, base.applied_controllers()), float(r), info


def schedule(agent: Agent, env: gym.Env, scenario: Scenario) -> tuple[SimulationResult, np.ndarray, float]:
    """Gain scheduler: the agent's episode on ``scenario`` replayed in the kernel with full trajectories.

    Returns the :class:`~scara_gym.kernel.SimulationResult`, the (steps, 2, CTRL_N) controller arrays the env
    ran at each decision and the env's return. The replay runs the same controller arrays over the same
    slices, so its metrics are the env's (checked in the tests).

    Parameters
    ----------
    agent, env, scenario
        As :func:`propose`, ``env`` a gain-scheduling env.

    Returns
    -------
    result : SimulationResult
        The replayed episode.
    ctrls : ndarray
        (steps, 2, CTRL_N): the controllers run at each decision.
    total : float
        The env's return.

    Raises
    ------
    ParameterError
        If ``env`` is not a gain-scheduling env of the project.
    """
    base = project_env(env)
    if not isinstance(base.options, ScheduledOptions):
        raise ParameterError(f"schedule needs a gain-scheduling env, not {type(base).__name__}")
    obs, _ = env.reset(options={"scenario": scenario})
    ctrls, total, done = [], 0.0, False
    while not done:
        obs, r, terminated, truncated, _ = env.step(agent.act(obs))
        ctrls.append(base.applied_controllers())
        total += float(r)
        done = terminated or truncated
    batch = EpisodeBatch(1, scenario.n_ticks, record=True)
    batch.load(0, scenario)
    for c in ctrls:
        batch.advance(c[None], base.options.interval_ticks)
    return batch.result(0, scenario), np.stack(ctrls), total


__all__ = ["Agent", "Laws", "laws_to_action", "load_agent", "project_env", "propose", "resolve_model_dir", "schedule"]
