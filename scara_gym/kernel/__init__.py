"""The closed loop, jitted: controller + ZOH + plant for whole episodes or for slices of one.

One tick n (t = nT), exactly as SPEC section 4: measure y(n) = q(nT) [deg] (optionally quantised by the
encoder and with additive noise), compute v(n) = sat(u_I(n) - u_PD(n)) per controlled joint (an
uncontrolled joint gets 0 V), hold v over [nT, (n+1)T) and advance the plant by T with ``substeps`` RK4
steps, a load torque d(n) opposing the motors. Metrics (:data:`scara_gym.metrics.KERNEL_METRICS`) use the
true angle, e(n) = ref(n) - q(nT); with noise and quantisation off that is the controller's own error.

A divergence guard stops an episode whose state turns non-finite or leaves the physical bounds
(|q| > ``Q_MAX_RAD`` or |dq| > ``DQ_MAX_RAD_S``); it is reported by ``diverged`` and the tick, never as
NaN metrics (the metrics then cover the ticks before it).

Layers: :class:`Scenario` (the task data, from :mod:`scara_gym.scenario`) -> :func:`compile_scenarios` (the
stacked arrays, one :class:`CompiledScenarios` named tuple that crosses into numba as one argument) -> the
jitted ``advance`` core -> :func:`simulate` (one episode, full trajectory, :class:`SimulationResult`),
:func:`evaluate` (many constant sets x scenarios in parallel, metrics only) and :class:`EpisodeBatch` (B episodes
advanced slice by slice in one call: the envs' engine).
"""

from __future__ import annotations

from scara_gym.dynamics import PLANTS
from scara_gym.kernel import core
from scara_gym.kernel.batch import EpisodeBatch
from scara_gym.kernel.core import *  # noqa: F403  (the face re-exports every public name of the core)
from scara_gym.kernel.episode import DEFAULT_SCENARIO, SimulationResult, simulate
from scara_gym.kernel.evaluation import BatchResult, evaluate
from scara_gym.scenario import JOINT_SETS as JOINT_SETS  # re-exported: the tasks' names are reachable from the kernel
from scara_gym.scenario import CompiledScenarios as CompiledScenarios
from scara_gym.scenario import Disturbance as Disturbance
from scara_gym.scenario import Scenario as Scenario
from scara_gym.scenario import compile_scenarios as compile_scenarios

__all__ = [
    "DEFAULT_SCENARIO",
    "PLANTS",
    "BatchResult",
    "EpisodeBatch",
    "SimulationResult",
    "evaluate",
    "simulate",
    *core.__all__,
]
