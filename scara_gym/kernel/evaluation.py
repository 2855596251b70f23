"""Many constant sets on many scenarios in parallel, metrics only: :func:`evaluate` and its
:class:`BatchResult`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from scara_gym.controllers import CTRL_N, JointLaw, pack_controllers
from scara_gym.errors import ParameterError
from scara_gym.kernel.core import N_METRICS, REC_N, S_DIV, STATE_N, advance, reset_state
from scara_gym.metrics import KERNEL_METRICS
from scara_gym.scenario import CompiledScenarios, Scenario, compile_scenarios


@nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _evaluate(ctrls: np.ndarray, tasks: CompiledScenarios, met: np.ndarray, div: np.ndarray) -> None:
    M = ctrls.shape[0]
    S = tasks.plant.shape[0]
    rec = np.zeros((0, REC_N))
    for k in nb.prange(M * S):
        i = k // S
        s = k % S
        st = np.empty(STATE_N)
        reset_state(st, tasks.q0[s])
        advance(tasks, s, st, met[i, s], False, rec, ctrls[i], tasks.n_ticks[s])
        div[i, s] = st[S_DIV]


@dataclass(frozen=True)
class BatchResult:
    """Metrics of M constant sets on S scenarios.

    Attributes
    ----------
    metrics : ndarray
        Shape (M, S, 2, N_METRICS), in the order of :data:`~scara_gym.metrics.KERNEL_METRICS`; zero for an
        uncontrolled joint.
    diverged_tick : ndarray
        Shape (M, S): the tick the divergence guard stopped the episode at, -1 where none.
    scenarios : tuple of Scenario
        The S tasks.
    """

    metrics: np.ndarray
    diverged_tick: np.ndarray
    scenarios: tuple[Scenario, ...]

    @property
    def diverged(self) -> np.ndarray:
        """(M, S) bool: the episode hit the divergence guard."""
        return self.diverged_tick >= 0

    def metric(self, name: str) -> np.ndarray:
        """One metric by name.

        Parameters
        ----------
        name : str
            One of :data:`~scara_gym.metrics.KERNEL_METRICS`.

        Returns
        -------
        ndarray
            Its values, shape (M, S, 2).

        Raises
        ------
        ParameterError
            Naming the choices if ``name`` is not a kernel metric.
        """
        if name not in KERNEL_METRICS:
            raise ParameterError(f"metric must be one of {', '.join(KERNEL_METRICS)}; got {name!r}")
        return self.metrics[..., KERNEL_METRICS.index(name)]


def evaluate(
    ctrls: np.ndarray | Sequence[tuple[JointLaw, JointLaw]],
    scenarios: Sequence[Scenario],
    compiled: CompiledScenarios | None = None,
) -> BatchResult:
    """Metrics of every constant set on every scenario, in parallel over all cores (numba prange).

    Parameters
    ----------
    ctrls : ndarray or sequence of (JointLaw, JointLaw)
        M constant sets: an (M, 2, CTRL_N) array or a sequence of joint-law pairs.
    scenarios : sequence of Scenario
        The S tasks.
    compiled : CompiledScenarios or None
        :func:`~scara_gym.scenario.compile_scenarios` of the same scenarios, to skip re-stacking them in a hot loop.

    Returns
    -------
    BatchResult
        The metrics (M, S, 2, N_METRICS) and the tick of divergence (M, S) (-1: none) of every pair.

    Raises
    ------
    ParameterError
        If ``ctrls`` is an array of another shape, or ``scenarios`` is empty.
    """
    if isinstance(ctrls, np.ndarray):
        arr = np.ascontiguousarray(ctrls, dtype=np.float64)
        if arr.ndim != 3 or arr.shape[1:] != (2, CTRL_N):
            raise ParameterError(f"ctrls must have shape (M, 2, {CTRL_N}), got {arr.shape}")
    else:
        arr = np.stack([pack_controllers(tuple(c)) for c in ctrls])  # type: ignore[arg-type]
    cs = compiled if compiled is not None else compile_scenarios(scenarios)
    M, S = arr.shape[0], cs.size
    met = np.zeros((M, S, 2, N_METRICS))
    div = np.full((M, S), -1, dtype=np.int64)
    _evaluate(arr, cs, met, div)
    return BatchResult(metrics=met, diverged_tick=div, scenarios=tuple(scenarios))


__all__ = [
    "BatchResult",
    "evaluate",
]
