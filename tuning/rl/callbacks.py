"""The run's SB3 callback: periodic evaluation and checkpoints at clean points, and the exact step budget."""

from __future__ import annotations

import csv
import math

from stable_baselines3.common.callbacks import BaseCallback

from scara_gym.files import open_atomic

from .checkpoints import CallbackState
from .defaults import BEST_DIR, EVAL_FILE, ON_POLICY
from .evaluation import EvalResult
from .session import Session

EVAL_COLUMNS = (
    "timesteps",
    "agent_mean",
    "agent_std",
    "thesis_mean",
    "cdm_mean",
    "agent_minus_thesis",
    "agent_beats_thesis_frac",
)
"""Columns of evaluations.csv (one row per evaluation; the names of :meth:`EvalResult.summary`)."""


class RunCallback(BaseCallback):
    """Periodic evaluation and checkpoints at clean points (before each rollout); the exact step budget.

    Evaluations go to TensorBoard (``eval/*``) and evaluations.csv; the best agent so far is saved in
    ``best/``. With PPO a budget that ends inside a rollout stops exactly there (``stopped_mid_rollout``).

    Parameters
    ----------
    session : Session
        The training run (its config, evaluation env and folders).
    target : int
        The env steps at which training stops.
    """

    def __init__(self, session: Session, target: int) -> None:
        super().__init__(verbose=0)
        self.session = session
        self.target = target
        cfg = session.config
        self.next_eval = 0
        self.next_ckpt = cfg.checkpoint_freq if cfg.checkpoint_freq else -1
        self.last_eval_step = -1
        self.best = -math.inf
        self.eval_rows = 0
        self.stopped_mid_rollout = False

    def state_dict(self) -> CallbackState:
        """The counters to checkpoint.

        Returns
        -------
        CallbackState
            The next evaluation and checkpoint steps, the last evaluation's step, the best return, the rows
            written.
        """
        return CallbackState(
            next_eval=self.next_eval,
            next_ckpt=self.next_ckpt,
            last_eval_step=self.last_eval_step,
            best=self.best,
            eval_rows=self.eval_rows,
        )

    def load_state_dict(self, state: CallbackState) -> None:
        """Restore the counters of :meth:`state_dict`.

        Parameters
        ----------
        state : CallbackState
            As :meth:`state_dict` returned it.
        """
        self.next_eval, self.next_ckpt = state["next_eval"], state["next_ckpt"]
        self.last_eval_step, self.best, self.eval_rows = state["last_eval_step"], state["best"], state["eval_rows"]

    def _on_rollout_start(self) -> None:
        n = self.model.num_timesteps
        cfg = self.session.config
        freq, ckpt = int(cfg.eval_freq or 0), int(cfg.checkpoint_freq or 0)
        if freq and n >= self.next_eval:
            self.evaluate()
            self.next_eval = (n // freq + 1) * freq
        if self.next_ckpt > 0 and n >= self.next_ckpt:
            self.next_ckpt = (n // ckpt + 1) * ckpt
            self.session.save_checkpoint(self.state_dict())

    def evaluate(self) -> EvalResult:
        """Evaluate now, log to TensorBoard and evaluations.csv, keep the best model.

        Returns
        -------
        EvalResult
            The evaluation.
        """
        n = self.model.num_timesteps
        res = self.session.evaluate()
        s = res.summary()
        for k, v in s.items():
            self.logger.record(f"eval/{k}", v)
        new = self.eval_rows == 0
        path = self.session.out / EVAL_FILE
        with open_atomic(path, "w") as fh:  # the file again with one more row: a reader never sees half a row
            if not new and path.is_file():
                with open(path, newline="") as old:
                    fh.write(old.read())
            w = csv.writer(fh)
            if new:
                w.writerow(EVAL_COLUMNS)
            w.writerow([n, *(f"{s[c]:.10g}" for c in EVAL_COLUMNS[1:])])
        self.eval_rows += 1
        self.last_eval_step = n
        if s["agent_mean"] > self.best:
            self.best = s["agent_mean"]
            self.session.save_model(self.session.out / BEST_DIR, {"timesteps": n, "eval": s})
        return res

    def _on_step(self) -> bool:
        if self.session.config.algo in ON_POLICY and self.model.num_timesteps >= self.target:
            # the budget ends inside a rollout: stop exactly here (that partial rollout is not trained on)
            if self.locals["n_steps"] < self.locals["n_rollout_steps"] - 1:
                self.stopped_mid_rollout = True
                return False
        return True


__all__ = ["EVAL_COLUMNS", "RunCallback"]
