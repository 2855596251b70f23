"""A trained policy as ONNX (``scara rl export``): the deterministic actor with its observation normaliser.

The graph maps a batch of raw observations (as the env emits them, float32, shape (batch, obs_dim)) to the
action :meth:`Agent.act` takes: the VecNormalize statistics (if the run normalised observations) are
built in, then for PPO the Gaussian's mean clipped to the action space as SB3's ``predict`` clips it, for
SAC the tanh-squashed mean and for TD3 the actor's tanh output, both mapped from [-1, 1] to the action
space as ``predict`` unscales them. :func:`export_onnx` checks the file with onnxruntime against the same
torch module and against ``Agent.act`` on held-out observations drawn from the env before it writes it.
"""

from __future__ import annotations

import io
import logging
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from scara_gym.errors import ParameterError
from scara_gym.files import open_atomic

from .agent import Agent, load_agent
from .defaults import HELD_OUT_SEED, MODEL_FILE

EXPORT_TOL = 1e-5
"""Largest accepted |ONNX - torch| and |ONNX - Agent.act| on the held-out observations (action units)."""
CHECK_OBSERVATIONS = 256
"""Held-out observations the export is checked on."""
INPUT_NAME, OUTPUT_NAME = "obs", "action"
OPSET = 18
"""ONNX opset of the exported graph."""


class ExportCheckError(RuntimeError):
    """The ONNX graph does not reproduce the torch policy within the tolerance (nothing was written)."""


class DeterministicActor(torch.nn.Module):
    """Raw observation batch -> the deterministic action of an SB3 PPO, SAC or TD3 policy (float32).

    Parameters
    ----------
    agent : Agent
        The agent (its policy and observation normaliser are copied into the module).

    Raises
    ------
    ParameterError
        If its observation or action space is not a Box.
    """

    def __init__(self, agent: Agent) -> None:
        super().__init__()
        model = agent.model
        if not isinstance(model.observation_space, spaces.Box) or not isinstance(model.action_space, spaces.Box):
            raise ParameterError(
                f"{agent.path}: only Box observation and action spaces export to ONNX; got "
                f"{type(model.observation_space).__name__} and {type(model.action_space).__name__}"
            )
        self.algo = agent.algo
        self.policy = model.policy
        self.policy.set_training_mode(False)
        norm = agent.normalizer
        self.norm_obs = bool(norm is not None and norm.norm_obs)
        f32 = torch.float32
        if self.norm_obs:
            assert norm is not None
            self.register_buffer("obs_mean", torch.as_tensor(norm.obs_rms.mean, dtype=f32))
            self.register_buffer("obs_scale", torch.as_tensor(np.sqrt(norm.obs_rms.var + norm.epsilon), dtype=f32))
            self.clip_obs = float(norm.clip_obs)
        low, high = model.action_space.low, model.action_space.high
        self.register_buffer("low", torch.as_tensor(low, dtype=f32))
        self.register_buffer("high", torch.as_tensor(high, dtype=f32))
        self.eval()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic actions of a batch of raw observations.

        Parameters
        ----------
        obs : torch.Tensor
            (batch, obs_dim).

        Returns
        -------
        torch.Tensor
            (batch, action_dim), float32, within the action space's bounds.
        """
        x = obs.float()
        if self.norm_obs:
            x = torch.clamp((x - self.obs_mean) / self.obs_scale, -self.clip_obs, self.clip_obs)
        p = self.policy
        if self.algo == "ppo":
            latent = p.mlp_extractor.forward_actor(p.pi_features_extractor(x))
            return torch.maximum(torch.minimum(p.action_net(latent), self.high), self.low)
        if self.algo == "sac":
            mean, _, _ = p.actor.get_action_dist_params(x)
            squashed = torch.tanh(mean)
        else:
            squashed = p.actor(x)
        return self.low + 0.5 * (squashed + 1.0) * (self.high - self.low)


@dataclass(frozen=True)
class OnnxExport:
    """What :func:`export_onnx` wrote and its check.

    Attributes
    ----------
    path : Path
        The ONNX file.
    algo : str
        The agent's algorithm.
    env_id : str
        Its env.
    obs_dim, action_dim : int
        The sizes of the model's input and output.
    observations : int
        Observations the check ran on.
    seed : int
        Seed of their resets.
    max_abs_torch : float
        max |ONNX - torch| (action units).
    max_abs_predict : float
        max |ONNX - Agent.act| (action units).
    """

    path: Path
    algo: str
    env_id: str
    obs_dim: int
    action_dim: int
    observations: int
    seed: int
    max_abs_torch: float
    max_abs_predict: float

    def summary(self) -> dict[str, Any]:
        """JSON-friendly fields.

        Returns
        -------
        dict
            Every field, the path as a string.
        """
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in self.__dict__.items()}


def load_for_export(path: str | Path) -> Agent:
    """:func:`load_agent`, with a model that is not a scara run's or that cannot be read refused as one line.

    Parameters
    ----------
    path
        As :func:`~tuning.rl.agent.load_agent`.

    Returns
    -------
    Agent
        The agent, as :func:`~tuning.rl.agent.load_agent` loads it.

    Raises
    ------
    ParameterError
        Naming ``--model`` if it cannot be loaded.
    """
    try:
        return load_agent(path)
    except ParameterError:
        raise
    except Exception as exc:  # a corrupt or foreign zip fails inside SB3/torch/zipfile with any of many types
        msg = str(exc).splitlines()[0] if str(exc) else ""
        raise ParameterError(
            f"--model {path}: its {MODEL_FILE} cannot be loaded as a scara rl model "
            f"({type(exc).__name__}{': ' + msg[:120] if msg else ''})"
        ) from None


def held_out_observations(agent: Agent, n: int, seed: int) -> np.ndarray:
    """Observations of the agent's env: its reset observations at seeds seed, seed + 1, ...

    Parameters
    ----------
    agent : Agent
        The agent.
    n : int
        Number of observations.
    seed : int
        The first reset's seed.

    Returns
    -------
    ndarray
        (n, obs_dim), float32.
    """
    env = agent.make_env()
    try:
        return np.stack([np.asarray(env.reset(seed=seed + i)[0], dtype=np.float32) for i in range(n)])
    finally:
        env.close()


def to_onnx_bytes(actor: DeterministicActor, obs_dim: int) -> bytes:
    """The ONNX model of an actor (dynamic batch size, input ``obs``, output ``action``) as bytes.

    Parameters
    ----------
    actor : DeterministicActor
        The module.
    obs_dim : int
        The observation's size.

    Returns
    -------
    bytes
        The serialised ONNX model.
    """
    import onnx

    example = torch.zeros((2, obs_dim), dtype=torch.float32)
    batch = torch.export.Dim("batch", min=1)
    quiet = logging.getLogger("torch.onnx")  # the exporter logs each optional torchvision op it skips
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # torch.export's own pytree deprecations
            program = torch.onnx.export(
                actor,
                (example,),
                input_names=[INPUT_NAME],
                output_names=[OUTPUT_NAME],
                dynamic_shapes=({0: batch},),
                opset_version=OPSET,
                external_data=False,
                dynamo=True,
                optimize=False,
                verbose=False,
            )
    finally:
        quiet.setLevel(level)
    assert program is not None
    proto = program.model_proto
    onnx.checker.check_model(proto)
    buf = io.BytesIO()
    onnx.save_model(proto, buf)
    return buf.getvalue()


def export_onnx(
    model: str | Path,
    out: str | Path,
    *,
    observations: int = CHECK_OBSERVATIONS,
    seed: int = HELD_OUT_SEED,
    tol: float = EXPORT_TOL,
) -> OnnxExport:
    """Export the policy of the run or model folder ``model`` to the ONNX file ``out``, checked first.

    The check runs onnxruntime on ``observations`` held-out observations of the agent's env (reset at
    ``seed``, ``seed + 1``, ...) against the torch module and against ``Agent.act``; a difference above ``tol``
    raises :class:`ExportCheckError` and nothing is written.

    Parameters
    ----------
    model : str or Path
        The run or model folder.
    out : str or Path
        The ONNX file written (atomically).
    observations : int
        Observations the check runs on.
    seed : int
        Seed of their resets.
    tol : float
        The largest difference accepted (action units).

    Returns
    -------
    OnnxExport
        The file and its check.

    Raises
    ------
    ParameterError
        If the model cannot be loaded or exported.
    ExportCheckError
        If the exported model differs from the agent by more than ``tol``.
    """
    import onnxruntime as ort

    agent = load_for_export(model)
    actor = DeterministicActor(agent)
    obs_dim = int(np.prod(agent.model.observation_space.shape))
    act_dim = int(np.prod(agent.model.action_space.shape))
    data = to_onnx_bytes(actor, obs_dim)
    obs = held_out_observations(agent, observations, seed).reshape(observations, obs_dim)
    session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    got = session.run([OUTPUT_NAME], {INPUT_NAME: obs})[0]
    with torch.no_grad():
        want = actor(torch.as_tensor(obs)).numpy()
    predicted = np.stack([agent.act(o) for o in obs]).reshape(got.shape)
    d_torch = float(np.max(np.abs(got - want)))
    d_predict = float(np.max(np.abs(got - predicted)))
    if not (d_torch <= tol and d_predict <= tol) or not math.isfinite(d_torch + d_predict):
        raise ExportCheckError(
            f"the ONNX policy differs from torch by {d_torch:.3g} and from Agent.act by {d_predict:.3g} "
            f"(tolerance {tol:g}); nothing written"
        )
    out = Path(out)
    with open_atomic(out, "wb") as fh:
        fh.write(data)
    return OnnxExport(out, agent.algo, agent.env_id, obs_dim, act_dim, observations, seed, d_torch, d_predict)


__all__ = [
    "CHECK_OBSERVATIONS",
    "EXPORT_TOL",
    "INPUT_NAME",
    "OPSET",
    "OUTPUT_NAME",
    "DeterministicActor",
    "ExportCheckError",
    "OnnxExport",
    "export_onnx",
    "held_out_observations",
    "load_for_export",
    "to_onnx_bytes",
]
