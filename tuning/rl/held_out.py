"""The held-out comparison of ``scara rl eval``: every controller's return on a seeded, randomised task set.

The agent, the thesis preset (action 0), the CDM I-PD baseline and, given a study, its best constants, each
on the same tasks (the seed fixes them); with the statistics and the agent's win rates.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from scara_gym.envs.tasks import task_context
from scara_gym.errors import ParameterError

from .agent import Agent, Laws, laws_to_action, project_env
from .evaluation import HeldOut, Policy, cdm_returns, nominal_policy, rollout_returns, task_scenarios


def _summary(returns: dict[str, np.ndarray], note: str | None, scheduler: bool) -> dict[str, object]:
    """Statistics of every controller's held-out returns and the agent's win rates."""
    summary: dict[str, object] = {
        name: {
            "mean": float(np.mean(r)),
            "median": float(np.median(r)),
            "min": float(np.min(r)),
            "std": float(np.std(r)),
        }
        for name, r in returns.items()
    }
    a = returns["agent"]
    for other in ("thesis", "cdm", "optuna"):
        if other in returns:
            summary[f"agent_beats_{other}_frac"] = float(np.mean(a > returns[other]))
    if note:
        summary["note"] = note
    summary["reward"] = (
        "log(J_CDM / J) per task (0 = the CDM I-PD baseline)"
        if not scheduler
        else "-(IAE + tv_weight TV) summed over joints, per task"
    )
    return summary


def _study_returns(agent: Agent, env: gym.Env, laws: Laws, episodes: int, seed: int) -> tuple[np.ndarray, list[str]]:
    """The study's best held on the held-out tasks, and notes: on ``env``, or when the constants change fields
    the env's action does not set (the gains), on the same env with ``tune_gains`` (the same tasks by the seed)."""
    notes = []
    target = env
    try:
        action, amax = laws_to_action(project_env(env).options.layout, laws)
    except ParameterError:
        target = agent.make_env(tune_gains=True)
        action, amax = laws_to_action(project_env(target).options.layout, laws)
        notes.append("the study's best also sets the gains: held on the agent's env with tune_gains=True")
    try:
        returns, _ = rollout_returns(lambda _o: action, target, episodes, seed)
    finally:
        if target is not env:
            target.close()
    if amax > 1.0 + 1e-9:
        notes.append(f"the study's best lies outside the env's action box (max |a| = {amax:.3f}); clipped")
    return returns, notes


def heldout(agent: Agent, env: gym.Env, episodes: int, seed: int, optuna_laws: Laws | None, scheduler: bool) -> HeldOut:
    """Returns of the agent, the thesis preset, the CDM baseline and the study's best on seeded held-out tasks.

    Parameters
    ----------
    agent : Agent
        The trained agent.
    env : gymnasium.Env
        The env of the tasks.
    episodes : int
        Number of tasks.
    seed : int
        Seed of the first reset.
    optuna_laws : (JointLaw, JointLaw) or None
        A study's best constants, run through the same env (None: none).
    scheduler : bool
        The env is a gain scheduler (no proposed constants per task).

    Returns
    -------
    HeldOut
        Every controller's returns, the tasks' contexts, the agent's proposals and the summary.
    """
    returns: dict[str, np.ndarray] = {}
    constants: list[dict[str, dict[str, float]]] = []
    policies: dict[str, Policy] = {"agent": agent.act, "thesis": nominal_policy(env)}
    for name, pol in policies.items():
        returns[name], infos = rollout_returns(pol, env, episodes, seed)
        if name == "agent" and not scheduler:
            constants = [i["constants"] for i in infos]
    notes: list[str] = []
    if optuna_laws is not None:
        returns["optuna"], notes = _study_returns(agent, env, optuna_laws, episodes, seed)
    contexts = [task_context(sc) for sc in task_scenarios(env, episodes, seed)]
    returns["cdm"] = cdm_returns(env, episodes, seed)
    return HeldOut(returns, contexts, constants, _summary(returns, "; ".join(notes) or None, scheduler))


__all__ = ["heldout"]
