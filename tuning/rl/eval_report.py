"""``scara rl eval``: a trained agent in the ``scara report`` table, on held-out tasks, as figures and presets.

The agent is scored by the study objective's own scoring (:meth:`Objective.score_metrics` on its episodes of
the thesis scenarios), next to the CDM I-PD baseline, the thesis fuzzy preset and, given a study, its best
constants; then every controller's return on a seeded, randomised held-out task set.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import optuna

from scara_gym.baselines.scenarios import THESIS_SCENARIOS
from scara_gym.envs import SCHEDULER_IDS, canonical_id
from scara_gym.envs.base import SingleEnv
from scara_gym.envs.spaces import laws_from_ctrl
from scara_gym.errors import ParameterError
from scara_gym.kernel import JOINT_SETS, Scenario, SimulationResult, simulate
from scara_gym.metrics import KERNEL_METRICS
from scara_gym.plotting import plot_responses, scenario_title
from scara_gym.presets import save_preset
from scara_gym.tuning.constraints import constraint_values, empirical_check
from scara_gym.tuning.io import save_figure, write_json_atomic, write_text_atomic
from scara_gym.tuning.objectives import Objective, Problem
from scara_gym.tuning.report import (
    TABLE_METRICS,
    VERDICT_MODES,
    Comparison,
    Entry,
    baseline_entries,
    compare,
    format_table,
    study_problem,
    tuned_entry,
)

from .agent import Agent, Laws, load_agent, project_env, propose, schedule
from .defaults import HELD_OUT_EPISODES, HELD_OUT_SEED, PROJECT_ENVS
from .evaluation import HeldOut
from .held_out import heldout
from .plots import plot_constants, plot_heldout, write_heldout_csv, write_schedule_csv

PRESET_SCENARIO = "both-0kg"
"""The thesis task whose constants become ``agent_preset.json`` (the first scenario evaluated if it is skipped)."""


@dataclass(frozen=True)
class RunEvaluation:
    """What :func:`evaluate_run` produced.

    Attributes
    ----------
    table : str
        The comparison table.
    report : dict
        The JSON report.
    out : Path
        The folder written.
    """

    table: str
    report: dict[str, Any]
    out: Path


@dataclass
class AgentRuns:
    """The agent on each thesis scenario.

    Attributes
    ----------
    results : dict of str to SimulationResult
        Its episode, by scenario name.
    laws : dict of str to (JointLaw, JointLaw)
        The constants it proposed (one-shot env), by scenario name.
    schedules : dict of str to ndarray
        The schedule it ran (gain scheduler), (steps, 2, CTRL_N), by scenario name.
    """

    results: dict[str, SimulationResult] = field(default_factory=dict)
    laws: dict[str, Laws] = field(default_factory=dict)
    schedules: dict[str, np.ndarray] = field(default_factory=dict)


def _fits(sc: Scenario, joints: str, scheduler: bool) -> bool:
    """Whether the agent can run ``sc``: a scheduler its own joints only, a proposer any subset of them."""
    if scheduler:
        return sc.joints == joints
    return all(not c or e for c, e in zip(sc.controlled, JOINT_SETS[joints], strict=True))


def thesis_scenarios_for(env: SingleEnv, scheduler: bool) -> tuple[list[Scenario], list[str]]:
    """The thesis scenarios the agent can be evaluated on, and notes on those it cannot.

    Parameters
    ----------
    env : SingleEnv
        The agent's env (its joints and horizon).
    scheduler : bool
        The agent is a gain scheduler (it runs its own joints only).

    Returns
    -------
    scenarios : list of Scenario
        The scenarios that fit.
    notes : list of str
        Why each other one is skipped.

    Raises
    ------
    ParameterError
        If none fits.
    """
    joints, horizon = env.options.layout.joints, env.options.tasks.horizon
    chosen, notes = [], []
    for name, sc in THESIS_SCENARIOS.items():
        if not _fits(sc, joints, scheduler):
            notes.append(f"{name}: skipped (the agent controls joints {joints!r})")
        elif abs(sc.horizon - horizon) > 1e-12:
            notes.append(f"{name}: skipped (horizon {sc.horizon:g} s, the agent's env has {horizon:g} s)")
        else:
            chosen.append(sc)
    if not chosen:
        raise ParameterError("none of the thesis scenarios fits the agent's env: " + "; ".join(notes))
    return chosen, notes


def _problem(names: tuple[str, ...], study: optuna.Study | None, study_label: str) -> tuple[Problem, list[Entry]]:
    """The problem (the study's, on these scenarios, or the default objective) and the reference entries."""
    entries = baseline_entries()
    if study is None:
        return Problem(objective=dataclasses.replace(Problem().objective, scenarios=names)), entries
    sp = study_problem(study)
    entries.append(tuned_entry(study, sp, label=study_label))
    return dataclasses.replace(sp, objective=dataclasses.replace(sp.objective, scenarios=names, weights=())), entries


def run_agent(agent: Agent, env: gym.Env, scenarios: list[Scenario], scheduler: bool) -> AgentRuns:
    """The agent's episode on every scenario (a scheduler's replayed in the kernel with full trajectories).

    Parameters
    ----------
    agent : Agent
        The agent.
    env : gymnasium.Env
        Its env.
    scenarios : list of Scenario
        The scenarios.
    scheduler : bool
        The agent is a gain scheduler.

    Returns
    -------
    AgentRuns
        The episodes, and the constants or schedules run.
    """
    runs = AgentRuns()
    for sc in scenarios:
        if scheduler:
            runs.results[sc.name], runs.schedules[sc.name], _ = schedule(agent, env, sc)
        else:
            laws, _, _ = propose(agent, env, sc)
            runs.laws[sc.name] = laws
            runs.results[sc.name] = simulate(laws, sc)
    return runs


def _kernel_metrics(res: SimulationResult) -> np.ndarray:
    """(2, N_METRICS) kernel metrics of an episode (zeros for a joint it does not control)."""
    return np.array(
        [
            [res.metrics[f"joint{j + 1}"][k] for k in KERNEL_METRICS] if on else [0.0] * len(KERNEL_METRICS)
            for j, on in enumerate(res.scenario.controlled)
        ]
    )


def _feasible(law_sets: list[Laws], mode: str) -> bool | None:
    """Whether every constant set meets the stability condition ``mode`` (None: none to check, or unavailable)."""
    try:
        return all(max(constraint_values(laws, mode), default=0.0) <= 0.0 for laws in law_sets) if law_sets else None
    except ParameterError:
        return None


def _constraints(law_sets: list[Laws], mode: str) -> np.ndarray:
    """(1, C): the worst value of each constraint over the constant sets (C = 0 without any)."""
    values = [constraint_values(laws, mode) for laws in law_sets]
    return np.max(np.array(values, dtype=float), axis=0, keepdims=True) if values and values[0] else np.zeros((1, 0))


def _empirical(law_sets: list[Laws]) -> dict[str, Any]:
    """The empirical re-check of every distinct constant set the agent proposed."""
    checks = [empirical_check(laws) for laws in law_sets]
    return {
        "passed": all(c["passed"] for c in checks),
        "bounded": all(c["bounded"] for c in checks),
        "settled": all(c["settled"] for c in checks),
        "worst": next((c["worst"] for c in checks if not c["passed"]), {}),
        "n_constant_sets": len(checks),
    }


def _distinct(laws: list[Laws]) -> list[Laws]:
    """The constant sets without repeats (in order)."""
    keys = {json.dumps([law.as_dict() for law in ls], sort_keys=True): ls for ls in laws}
    return list(keys.values())


def agent_controller(
    objective: Objective, label: str, runs: AgentRuns, scenarios: list[Scenario], *, empirical: bool
) -> dict[str, Any]:
    """The agent's summary row, scored by an objective from its episodes (the form of report.compare's rows).

    Parameters
    ----------
    objective : Objective
        The objective of the comparison.
    label : str
        The agent's label.
    runs : AgentRuns
        The agent's episodes.
    scenarios : list of Scenario
        The scenarios.
    empirical : bool
        Re-check the constants it ran with the randomised disturbed simulations.

    Returns
    -------
    dict
        The row.
    """
    metrics = np.stack([_kernel_metrics(runs.results[sc.name]) for sc in scenarios])[None]
    diverged = np.array([[runs.results[sc.name].diverged for sc in scenarios]])
    law_sets = _distinct(list(runs.laws.values()))
    scores = objective.score_metrics(metrics, diverged, _constraints(law_sets, objective.config.constraint))
    per_scenario = {
        sc.name: {
            "tracking": float(scores.scenario_tracking[0, s]),
            "smoothness": float(scores.scenario_smoothness[0, s]),
            "diverged": bool(diverged[0, s]),
        }
        for s, sc in enumerate(scenarios)
    }
    return {
        "label": label,
        "study": None,
        "trial": None,
        "values": [float(v) for v in scores.values[0]],
        "tracking": float(scores.tracking[0]),
        "smoothness": float(scores.smoothness[0]),
        "status": scores.status(0),
        "per_scenario": per_scenario,
        "stability": {m: {"feasible": _feasible(law_sets, m)} for m in VERDICT_MODES},
        "empirical": _empirical(law_sets) if empirical and law_sets else None,
    }


def _agent_rows(label: str, sc: Scenario, res: SimulationResult, j: int) -> dict[str, Any]:
    return {
        "scenario": sc.name,
        "joint": j + 1,
        "controller": label,
        **{k: float(res.metrics[f"joint{j + 1}"][k]) for k, _ in TABLE_METRICS},
        "diverged": bool(res.diverged),
    }


def with_agent(
    full: Comparison, agent_entry: Entry, controller: dict[str, Any], runs: AgentRuns, scenarios: list[Scenario]
) -> Comparison:
    """A comparison with the agent added: its row after the others' in every (scenario, joint) block.

    Parameters
    ----------
    full : Comparison
        The comparison of the other controllers.
    agent_entry : Entry
        The agent's entry.
    controller : dict
        Its summary row (:func:`agent_controller`).
    runs : AgentRuns
        The agent's episodes.
    scenarios : list of Scenario
        The scenarios.

    Returns
    -------
    Comparison
        The comparison with the agent.
    """
    rows: list[dict[str, Any]] = []
    for sc in scenarios:
        for j in range(2):
            if sc.controlled[j]:
                rows += [r for r in full.rows if r["scenario"] == sc.name and r["joint"] == j + 1]
                rows.append(_agent_rows(agent_entry.label, sc, runs.results[sc.name], j))
    results = {**full.results, **{(agent_entry.label, n): r for n, r in runs.results.items()}}
    return Comparison(
        problem=full.problem,
        entries=(*full.entries, agent_entry),
        rows=rows,
        controllers=[*full.controllers, controller],
        results=results,
    )


def schedule_preset(env: SingleEnv, ctrls: np.ndarray) -> Laws:
    """The geometric mean over the decisions of each constant of a schedule, as joint laws.

    Parameters
    ----------
    env : SingleEnv
        The scheduler's env (its nominal laws).
    ctrls : ndarray
        The schedule, (steps, 2, CTRL_N).

    Returns
    -------
    (FuzzyIPDConstants, FuzzyIPDConstants)
        The laws.
    """
    mean = np.exp(np.log(np.abs(ctrls) + 1e-300).mean(axis=0)) * np.sign(ctrls[0])
    return laws_from_ctrl(env.options.layout.nominal_laws, mean)


def _write_files(
    out: Path,
    cmp: Comparison,
    held: HeldOut,
    runs: AgentRuns,
    env: SingleEnv,
    meta: dict[str, Any],
    preset_laws: Laws,
    first: str,
) -> dict[str, Any]:
    """Figures, presets, the schedules and the held-out table; returns the report's ``files`` entry."""
    files: dict[str, Any] = {"responses": {}}
    for name in cmp.problem.objective.scenarios:
        res = {e.label: cmp.results[(e.label, name)] for e in cmp.entries}
        title = f"{' vs '.join(res)}: {scenario_title(next(iter(res.values())).scenario)}"
        save_figure(plot_responses(res, title=title), out / f"responses_{name}.png")
        files["responses"][name] = f"responses_{name}.png"
    plot_heldout(held, out / "heldout_returns.png")
    files["heldout_returns"] = "heldout_returns.png"
    (out / "presets").mkdir(exist_ok=True)
    for name, ctrls in runs.schedules.items():
        write_schedule_csv(env.options.layout, env.options.decision_interval, ctrls, out / f"schedule_{name}.csv")
        save_preset(
            out / "presets" / f"{name}.json",
            schedule_preset(env, ctrls),
            meta={**meta, "scenario": name, "note": "geometric mean of the agent's schedule"},
        )
    for name, laws in runs.laws.items():
        save_preset(out / "presets" / f"{name}.json", laws, meta={**meta, "scenario": name})
    if runs.laws:
        plot_constants(held, out / "constants.png")
        files["constants"] = "constants.png"
    save_preset(out / "agent_preset.json", preset_laws, meta={**meta, "scenario": first})
    write_heldout_csv(held, out / "heldout.csv")
    files.update({"preset": "agent_preset.json", "presets": "presets/", "table": "table.txt", "heldout": "heldout.csv"})
    return files


def evaluate_run(
    model: str | Path,
    out: str | Path | None = None,
    *,
    episodes: int = HELD_OUT_EPISODES,
    seed: int = HELD_OUT_SEED,
    study: optuna.Study | None = None,
    study_label: str = "Optuna best",
    empirical: bool = True,
) -> RunEvaluation:
    """Evaluate a trained agent: the ``scara report`` table on the thesis scenarios, a held-out task set, figures.

    Writes into ``out`` (default ``<model>/eval``): ``table.txt`` (CDM I-PD, thesis fuzzy, the study's best
    if ``study`` is given, the agent), ``eval.json``, ``heldout.csv`` (per held-out task: context, returns of
    every controller), ``responses_<scenario>.png``, ``heldout_returns.png``, ``constants.png`` and the
    agent's constants as preset files: ``agent_preset.json`` (the thesis task without load) and
    ``presets/<scenario>.json``. For a gain scheduler the preset is the geometric mean of its constants
    over the episode (a schedule is not a constant set; ``schedule_<scenario>.csv`` holds the schedule).

    Parameters
    ----------
    model : str or Path
        The agent (as :func:`~.agent.resolve_model_dir` takes it).
    out : str, Path or None
        The folder written (None: ``<model>/eval``).
    episodes : int
        Held-out tasks, >= 1.
    seed : int
        Seed of the held-out tasks.
    study : optuna.Study or None
        A study whose best constants are compared too.
    study_label : str
        Their label.
    empirical : bool
        Re-check tuned constants with the randomised disturbed simulations.

    Returns
    -------
    RunEvaluation
        The table, the report and the folder.

    Raises
    ------
    ParameterError
        If ``episodes`` is not accepted, the agent cannot be loaded, or it is not an agent of the project's envs.
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ParameterError(f"episodes must be an integer >= 1; got {episodes!r}")
    agent = load_agent(model)
    if canonical_id(agent.env_id) not in PROJECT_ENVS:
        raise ParameterError(f"evaluate_run needs an agent of {', '.join(PROJECT_ENVS)}; this one is {agent.env_id}")
    scheduler = canonical_id(agent.env_id) in SCHEDULER_IDS
    out = Path(out) if out is not None else Path(model) / "eval"
    out.mkdir(parents=True, exist_ok=True)
    label = f"agent ({agent.algo}{', scheduled' if scheduler else ''})"
    meta = {"agent": str(agent.path), "algo": agent.algo, "env_id": agent.env_id, "timesteps": agent.timesteps}
    env = agent.make_env()
    try:
        base = project_env(env)
        scenarios, notes = thesis_scenarios_for(base, scheduler)
        names = tuple(sc.name for sc in scenarios)
        problem, entries = _problem(names, study, study_label)
        objective = problem.build()
        full = compare(problem, entries, empirical=empirical, objective=objective)
        runs = run_agent(agent, env, scenarios, scheduler)
        first = PRESET_SCENARIO if PRESET_SCENARIO in names else names[0]
        preset_laws = schedule_preset(base, runs.schedules[first]) if scheduler else runs.laws[first]
        controller = agent_controller(objective, label, runs, scenarios, empirical=empirical and not scheduler)
        cmp = with_agent(full, Entry(label, preset_laws), controller, runs, scenarios)
        table = "\n".join([format_table(cmp), *(f"note: {n}" for n in notes)])
        held = heldout(agent, env, episodes, seed, entries[2].laws if study is not None else None, scheduler)
        files = _write_files(out, cmp, held, runs, base, meta, preset_laws, first)
    finally:
        env.close()
    write_text_atomic(out / "table.txt", table + "\n")
    report = {
        "agent": meta,
        "comparison": cmp.to_dict(),
        "notes": notes,
        "heldout": {"seed": seed, "episodes": episodes, "summary": held.summary},
        "files": files,
    }
    write_json_atomic(out / "eval.json", report)
    return RunEvaluation(table, report, out)


__all__ = [
    "PRESET_SCENARIO",
    "AgentRuns",
    "RunEvaluation",
    "agent_controller",
    "evaluate_run",
    "run_agent",
    "schedule_preset",
    "thesis_scenarios_for",
    "with_agent",
]
