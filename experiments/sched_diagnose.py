"""Why a gain scheduler does not learn on ScaraFuzzyIPD-v0: the evidence, measured, printed and written to the
results page ``docs/results/sched_diagnose.md``.

On the RL task distribution (:data:`scara_gym.tuning.rl.DEFAULT_ENV_KWARGS`: payload 0-1 kg, goals 20-120
deg, moves 0.5-1.5 s, the constants within x/10 .. 10x of the thesis preset), for a fixed set of held-out
tasks (seeded):

1. Reward scale: the thesis preset's IAE per 20 ms interval [deg s] and its episode cost J, next to the
   divergence charge (failure_penalty x intervals left).
2. Switching: the divergence rate and mean episode length of random policies, (a) a fresh uniform action
   every interval (v0's random exploration), (b) one uniform action held for the whole episode (the same
   constants, no switching), (c) a random walk of +-``step`` per interval in action space (rate-limited).
   (a) against (b) separates "switching destabilises" from "the constants are bad".
3. Training: PPO with the project's default hyperparameters for a few ``--steps``; the held-out mean return
   every ``--eval-every`` steps, the value loss and explained variance of each update, and the constants the
   final policy switches between (per-interval action change, range of each constant as a factor of the
   nominal), its divergence rate.

``--env`` picks the env id (ScaraFuzzyIPD-v0 or ScaraFuzzyIPDSchedule-v0), ``--env-kwargs`` (JSON) updates
the options.
Run: ``nice -n 10 python -m experiments.sched_diagnose [--steps 20000] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import scara_gym  # noqa: F401  (registers the envs)
from scara_gym.envs import SCHEDULED_ID, canonical_id
from scara_gym.tuning import rl
from scara_gym.tuning.rl.vec_env import tuplify

from ._common import HELD_OUT_SEED, printed_report, write_results_page


def make(env_id: str, kwargs: dict[str, Any]) -> gym.Env:
    return gym.make(env_id, **tuplify(kwargs))


def episode(env: gym.Env, policy: Any, seed: int) -> dict[str, Any]:
    """One episode on the task of ``seed``; policy(obs, t, rng) -> action."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 17)
    ret, cost, steps, div, acts, iae = 0.0, 0.0, 0, False, [], []
    terms: dict[str, float] = {}
    while True:
        a = np.asarray(policy(obs, steps, rng), dtype=np.float32)
        obs, r, term, trunc, info = env.step(a)
        t = info["reward_terms"]
        ret += r
        for k, v in t.items():
            terms[k] = terms.get(k, 0.0) + v
        iae.append(-t.get("tracking_iae", t.get("tracking", 0.0)))
        cost += -(t.get("tracking_iae", t.get("tracking", 0.0))) - t.get("smoothness", 0.0)
        acts.append(a)
        steps += 1
        div = div or bool(info.get("diverged", False))
        if term or trunc:
            break
    if "J" in info:  # the scheduler: the reward is relative; the cost is reported
        cost = float(info["J"])
    return {
        "return": ret,
        "cost": cost,
        "steps": steps,
        "diverged": div,
        "actions": np.array(acts),
        "iae": np.array(iae),
        "terms": terms,
    }


def run_policy(env: gym.Env, policy: Any, seeds: list[int]) -> dict[str, Any]:
    eps = [episode(env, policy, s) for s in seeds]
    return {
        "mean_return": float(np.mean([e["return"] for e in eps])),
        "divergence_rate": float(np.mean([e["diverged"] for e in eps])),
        "mean_length": float(np.mean([e["steps"] for e in eps])),
        "episodes": eps,
        "terms": {k: float(np.mean([e["terms"][k] for e in eps])) for k in eps[0]["terms"]},
    }


def scale_figures(env_id: str, kwargs: dict[str, Any], seeds: list[int]) -> None:
    env = make(env_id, kwargs)
    zero = np.zeros(env.action_space.shape)
    res = run_policy(env, lambda o, t, r: zero, seeds)
    iae = np.concatenate([e["iae"] for e in res["episodes"]])
    costs = [e["cost"] for e in res["episodes"]]
    n = res["episodes"][0]["steps"]
    pen = float(env.unwrapped.options.failure_penalty)
    print(f"1. reward scale (thesis preset, action 0; failure_penalty {pen:g})")
    if canonical_id(env_id) == SCHEDULED_ID:
        print(f"   IAE per interval [deg s]: mean {iae.mean():.4f}, median {np.median(iae):.4f}, max {iae.max():.4f}")
    print(
        f"   episode cost J [deg s]: mean {np.mean(costs):.3f} (min {np.min(costs):.3f}, max {np.max(costs):.3f}),"
        f" return {res['mean_return']:.3f}, divergence {res['divergence_rate']:.0%}"
    )
    if canonical_id(env_id) == SCHEDULED_ID:
        print(
            f"   divergence charge: {pen:g} x intervals left = {pen * n:.0f} at the start, {pen * n / 2:.0f} halfway"
            f" ({pen * n / 2 / np.mean(costs):.0f}x the preset's whole-episode cost)"
        )


def switching_figures(env_id: str, kwargs: dict[str, Any], seeds: list[int], step: float) -> None:
    env = make(env_id, kwargs)
    shape = env.action_space.shape
    held: dict[int, np.ndarray] = {}

    def fresh(o: Any, t: int, r: np.random.Generator) -> np.ndarray:
        return r.uniform(-1, 1, shape)

    def hold(o: Any, t: int, r: np.random.Generator) -> np.ndarray:
        if t == 0:
            held[0] = r.uniform(-1, 1, shape)
        return held[0]

    def walk(o: Any, t: int, r: np.random.Generator) -> np.ndarray:
        held[1] = np.zeros(shape) if t == 0 else np.clip(held[1] + r.uniform(-step, step, shape), -1, 1)
        return held[1]

    print("2. switching (random policies; divergence rate, mean episode length, mean return)")
    for name, pol in (
        ("fresh uniform action every interval", fresh),
        ("one uniform action held", hold),
        (f"random walk +-{step:g} per interval", walk),
    ):
        res = run_policy(env, pol, seeds)
        print(
            f"   {name:40s} divergence {res['divergence_rate']:5.0%}  length {res['mean_length']:6.1f}"
            f"  return {res['mean_return']:10.2f}  (" + ", ".join(f"{k} {v:.2f}" for k, v in res["terms"].items()) + ")"
        )


class Losses(BaseCallback):
    """Collects the value loss and explained variance of each PPO update, and a held-out curve."""

    def __init__(self, eval_env: gym.Env, seeds: list[int], every: int, norm: VecNormalize | None) -> None:
        super().__init__()
        self.eval_env, self.seeds, self.every, self.norm = eval_env, seeds, every, norm
        self.rows: list[tuple[int, float, float]] = []
        self.curve: list[tuple[int, float, float, float]] = []
        self._next = 0

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            self.evaluate_now()
        return True

    def evaluate_now(self) -> None:
        """Add the held-out curve's point at the current step."""
        res = run_policy(self.eval_env, self.policy_fn(), self.seeds)
        self.curve.append((self.num_timesteps, res["mean_return"], res["divergence_rate"], res["mean_length"]))

    def _on_rollout_start(self) -> None:
        vals = self.model.logger.name_to_value
        if "train/value_loss" in vals:
            self.rows.append(
                (
                    self.num_timesteps,
                    float(vals["train/value_loss"]),
                    float(vals.get("train/explained_variance", np.nan)),
                )
            )

    def policy_fn(self) -> Any:
        model, norm = self.model, self.norm

        def pol(o: np.ndarray, t: int, r: np.random.Generator) -> np.ndarray:
            x = norm.normalize_obs(o) if norm is not None else o
            return model.predict(x, deterministic=True)[0]

        return pol


def train_figures(
    env_id: str, kwargs: dict[str, Any], seeds: list[int], steps: int, every: int, seed: int, hp_over: dict[str, Any]
) -> None:
    torch.set_num_threads(1)
    hp = rl.default_hyperparams("ppo", env_id if env_id in rl.PROJECT_ENVS else rl.PROJECT_ENVS[1])
    hp.update(hp_over)
    norm_opts = hp.get("normalize")
    venv: Any = DummyVecEnv([lambda: make(env_id, kwargs) for _ in range(2)])
    venv.seed(seed)
    norm = VecNormalize(venv, **norm_opts) if norm_opts else None
    model = PPO(
        env=norm or venv,
        seed=seed,
        verbose=0,
        device="cpu",
        **rl.model_kwargs("ppo", hp, int(np.prod(venv.action_space.shape))),
    )
    cb = Losses(make(env_id, kwargs), seeds, every, norm)
    t0 = time.perf_counter()
    model.learn(steps, callback=cb)
    cb.evaluate_now()  # the curve's last point, after the last update
    wall = time.perf_counter() - t0
    print(f"3. PPO, {steps} steps, seed {seed} ({wall:.0f} s); held-out mean return / divergence / length:")
    for n, ret, div, length in cb.curve:
        print(f"   {n:7d} steps: return {ret:10.3f}  divergence {div:5.0%}  length {length:6.1f}")
    print("   value loss / explained variance per update (every 4th):")
    for n, vl, ev in cb.rows[::4]:
        print(f"   {n:7d}: value loss {vl:12.4g}  explained variance {ev:7.3f}")
    env = make(env_id, kwargs)
    res = run_policy(env, cb.policy_fn(), seeds)
    acts = [e["actions"] for e in res["episodes"]]
    dact = np.concatenate([np.abs(np.diff(a, axis=0)).mean(axis=1) for a in acts if len(a) > 1])
    allact = np.concatenate(acts)
    ratio = float(env.unwrapped.options.ratio)
    layout = env.unwrapped.options.layout
    print(
        f"   final policy: return {res['mean_return']:.3f}, divergence {res['divergence_rate']:.0%},"
        f" length {res['mean_length']:.1f}; mean |change of a| per interval {dact.mean():.3f}"
    )
    lo, hi = ratio ** allact.min(axis=0), ratio ** allact.max(axis=0)
    if getattr(env.unwrapped.options, "action_mode", "absolute") == "delta":
        print("   (delta mode: actions are rate commands; the constants in effect are in the observation)")
    else:
        for name, a, b in zip(layout.names, lo, hi, strict=True):
            print(f"     {name:14s} x{a:.3g} .. x{b:.3g} of nominal")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="ScaraFuzzyIPD-v0")
    p.add_argument("--env-kwargs", default="{}", help="JSON object updating the RL default task options")
    p.add_argument("--tasks", type=int, default=32, help="held-out tasks")
    p.add_argument("--steps", type=int, default=20_000, help="PPO steps (0: skip training)")
    p.add_argument("--eval-every", type=int, default=4_000)
    p.add_argument("--walk-step", type=float, default=0.05)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hp", default="{}", help="JSON object updating the PPO hyperparameters")
    args = p.parse_args()
    kwargs = {**rl.DEFAULT_ENV_KWARGS[rl.PROJECT_ENVS[1]], **json.loads(args.env_kwargs)}
    seeds = [HELD_OUT_SEED + i for i in range(args.tasks)]
    t0 = time.perf_counter()
    with printed_report() as report:
        print(f"{args.env} {kwargs}, {args.tasks} held-out tasks")
        scale_figures(args.env, kwargs, seeds)
        switching_figures(args.env, kwargs, seeds, args.walk_step)
        if args.steps:
            train_figures(args.env, kwargs, seeds[:16], args.steps, args.eval_every, args.seed, json.loads(args.hp))
    body = f"The report as the script prints it:\n\n```text\n{report.getvalue().rstrip()}\n```\n"
    page = write_results_page(
        "sched_diagnose",
        f"Why a scheduler does not learn on {args.env}",
        body,
        seed=f"{args.seed} (PPO); held-out tasks from {HELD_OUT_SEED}",
        wall_s=time.perf_counter() - t0,
    )
    print(f"wrote {page}")


if __name__ == "__main__":
    main()
