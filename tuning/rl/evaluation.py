"""Returns of a policy and of the references on a fixed, seeded task set (the periodic evaluation's figures).

The agent's deterministic return sits next to the thesis preset's (action 0 is the nominal set, i.e. the
thesis preset by default) and the CDM I-PD baseline's (:func:`cdm_returns`; 0 on the one-shot env by
construction of its reward). The task sequence depends on the seed only, so every policy sees the same tasks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from scara_gym.envs.base import SingleEnv
from scara_gym.envs.fuzzy_ipd_tune import ScaraFuzzyIPDTuneEnv
from scara_gym.kernel import Scenario, simulate
from scara_gym.presets import THESIS_IPD

Policy = Callable[[np.ndarray], np.ndarray]
"""A deterministic policy: raw observation -> action."""


@dataclass(frozen=True)
class EvalResult:
    """Returns of the agent and of the references on the same seeded tasks (one entry per episode).

    Attributes
    ----------
    agent : ndarray
        The returns of the agent's actions.
    thesis : ndarray
        The returns of the nominal constants held (action 0; the thesis preset by default).
    cdm : ndarray
        The CDM I-PD baseline's returns (:func:`cdm_returns`; NaN on envs other than the project's).
    infos : tuple of dict
        The last step's info of each agent episode.
    """

    agent: np.ndarray
    thesis: np.ndarray
    cdm: np.ndarray
    infos: tuple[dict[str, Any], ...] = ()

    def summary(self) -> dict[str, float]:
        """Means and the agent's margins over the references.

        Returns
        -------
        dict of str to float
            The means, the agent's standard deviation, its mean margin over the thesis preset and the fraction
            of tasks it beats it on.
        """
        return {
            "agent_mean": float(self.agent.mean()),
            "agent_std": float(self.agent.std()),
            "thesis_mean": float(self.thesis.mean()),
            "cdm_mean": float(np.mean(self.cdm)),
            "agent_minus_thesis": float((self.agent - self.thesis).mean()),
            "agent_beats_thesis_frac": float(np.mean(self.agent > self.thesis)),
        }


@dataclass(frozen=True)
class HeldOut:
    """Every controller's return on the held-out tasks (by name), the tasks' contexts, the agent's proposals.

    Attributes
    ----------
    returns : dict of str to ndarray
        Each controller's returns, by name.
    contexts : list of dict
        The tasks' contexts.
    constants : list of dict
        Per task, the constants the agent proposed (one-shot env; empty for a scheduler).
    summary : dict
        The statistics and win rates of ``scara rl eval`` (JSON).
    """

    returns: dict[str, np.ndarray]
    contexts: list[dict[str, float | str]]
    constants: list[dict[str, dict[str, float]]]
    summary: dict[str, object]


def nominal_policy(env: gym.Env) -> Policy:
    """The policy that always plays action 0: the env's nominal constants (the thesis preset by default).

    Parameters
    ----------
    env : gymnasium.Env
        The env (its action space's shape).

    Returns
    -------
    callable
        obs -> the zero action.
    """
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    return lambda _obs: zero


def rollout_returns(policy: Policy, env: gym.Env, episodes: int, seed: int) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Return of ``policy`` (obs -> action) on ``episodes`` tasks: reset(seed), then plain resets.

    Parameters
    ----------
    policy : callable
        obs -> action.
    env : gymnasium.Env
        The env.
    episodes : int
        Number of tasks.
    seed : int
        Seed of the first reset (the others are plain resets).

    Returns
    -------
    returns : ndarray
        (episodes,).
    infos : list of dict
        The last step's info of every episode.
    """
    returns = np.zeros(episodes)
    infos: list[dict[str, Any]] = []
    obs, _ = env.reset(seed=seed)
    for i in range(episodes):
        if i:
            obs, _ = env.reset()
        done, total, info = False, 0.0, {}
        while not done:
            obs, r, terminated, truncated, info = env.step(policy(obs))
            total += float(r)
            done = terminated or truncated
        returns[i] = total
        infos.append(info)
    return returns, infos


def task_scenarios(env: gym.Env, episodes: int, seed: int) -> list[Scenario]:
    """The kernel scenarios of the tasks :func:`rollout_returns` runs with the same ``seed``.

    Parameters
    ----------
    env : gymnasium.Env
        A project env.
    episodes, seed
        As :func:`rollout_returns`.

    Returns
    -------
    list of Scenario
        The tasks.
    """
    base = env.unwrapped
    if not isinstance(base, SingleEnv):
        raise TypeError(f"task_scenarios needs one of the project's envs, not {type(base).__name__}")
    out = []
    env.reset(seed=seed)
    for i in range(episodes):
        if i:
            env.reset()
        scenario = base.current_scenario()
        assert scenario is not None  # the env was reset
        out.append(scenario)
    return out


def cdm_returns(env: gym.Env, episodes: int, seed: int) -> np.ndarray:
    """The CDM I-PD baseline's return on the tasks of :func:`rollout_returns` with the same ``seed``.

    On the one-shot env it is 0 by construction (reward log(J_CDM / J)). On the gain scheduler it is -J_CDM,
    J = sum over the controlled joints of IAE + tv_weight * TV (the scheduler's return without failures),
    from the kernel on the same scenarios. NaN on an env that is not the project's.

    Parameters
    ----------
    env, episodes, seed
        As :func:`rollout_returns`.

    Returns
    -------
    ndarray
        (episodes,).
    """
    base = env.unwrapped
    if isinstance(base, ScaraFuzzyIPDTuneEnv):
        return np.zeros(episodes)
    if not isinstance(base, SingleEnv):
        return np.full(episodes, np.nan)
    tvw = float(base.options.tv_weight)
    costs = [
        sum(m["iae_deg_s"] + tvw * m["tv_v"] for m in simulate(THESIS_IPD, sc).metrics.values())
        for sc in task_scenarios(env, episodes, seed)
    ]
    return -np.array(costs, dtype=float)


__all__ = ["EvalResult", "HeldOut", "Policy", "cdm_returns", "nominal_policy", "rollout_returns", "task_scenarios"]
