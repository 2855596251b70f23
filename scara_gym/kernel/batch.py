"""B episodes advanced slice by slice in one jitted call: :class:`EpisodeBatch` (the envs' engine), with its
constant-set copies (``copies``/``advance_sets``).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from scara_gym.errors import ParameterError
from scara_gym.kernel.core import (
    M_FINAL,
    M_MAXE,
    M_MAXV,
    N_METRICS,
    REC_N,
    S_DIV,
    S_TICK,
    STATE_N,
    BatchArrays,
    advance,
    reset_state,
)
from scara_gym.kernel.episode import SimulationResult, _result
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, V_SAT
from scara_gym.scenario import CompiledScenarios, Scenario, compile_scenarios


@nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _advance_many(
    tasks: CompiledScenarios,
    state: np.ndarray,
    met: np.ndarray,
    record: bool,
    rec: np.ndarray,
    ctrls: np.ndarray,
    n_end: np.ndarray,
    active: np.ndarray,
) -> None:
    # the parts of BatchArrays one by one: a parfor cannot take a tuple that holds a tuple
    for b in nb.prange(state.shape[0]):
        if active[b]:
            advance(tasks, b, state[b], met[b], record, rec[b], ctrls[b], n_end[b])


@nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _advance_sets(
    tasks: CompiledScenarios,
    state: np.ndarray,
    met: np.ndarray,
    ctrls: np.ndarray,
    n: int,
    active: np.ndarray,
) -> None:
    # copy i of slot s is row i * B + s of state and met, and runs the constant set ctrls[i]
    B = tasks.plant.shape[0]
    rec = np.zeros((0, REC_N))
    for k in nb.prange(state.shape[0]):
        s = k % B
        if active[s]:
            n_end = min(int(state[k, S_TICK]) + n, tasks.n_ticks[s])
            advance(tasks, s, state[k], met[k], False, rec, ctrls[k // B], n_end)


class EpisodeBatch:
    """B closed-loop episodes that are advanced slice by slice in one jitted call (the envs' engine).

    Every slot holds one scenario (its horizon at most ``max_ticks``); ``load`` puts a scenario in a slot and
    resets it; ``advance`` runs the next ``n`` ticks of every active slot with its own controller array and
    returns the metrics accumulated over that slice. With ``record`` the per-tick rows (see
    :func:`~scara_gym.kernel.core.advance`) are kept in ``rec`` (B, max_ticks, REC_N). ``tasks`` holds the slots'
    task arrays and ``arrays`` all of them as the one argument of the jitted code (built once here; ``load`` writes
    their rows in place).

    Parameters
    ----------
    size : int
        The number of slots B, >= 1.
    max_ticks : int
        The longest horizon a slot can hold [ticks], >= 1.
    record : bool
        Keep every tick's row in ``rec``.
    noise, disturbances : bool
        Room for measurement noise and load pulses (without it, a scenario that has them is refused).

    Raises
    ------
    ParameterError
        If ``size`` or ``max_ticks`` is below 1.
    """

    def __init__(
        self, size: int, max_ticks: int, *, record: bool = False, noise: bool = True, disturbances: bool = True
    ) -> None:
        if size < 1 or max_ticks < 1:
            raise ParameterError("EpisodeBatch size and max_ticks must be >= 1")
        self.size, self.max_ticks, self.record = size, max_ticks, record
        B, N = size, max_ticks
        self.tasks = CompiledScenarios(
            ref=np.zeros((B, N, 2)),
            arm=np.tile(THESIS_ARM.packed(), (B, 1)),
            plant=np.zeros(B, dtype=np.int64),
            mask=np.ones((B, 2), dtype=np.bool_),
            n_ticks=np.full(B, N, dtype=np.int64),
            noise=np.zeros((B, N if noise else 0, 2)),
            dist=np.zeros((B, N if disturbances else 0, 2)),
            counts=np.zeros((B, 2)),
            q0=np.zeros((B, 2)),
            T=np.full(B, SAMPLE_TIME),
            substeps=np.ones(B, dtype=np.int64),
            v_sat=np.full(B, V_SAT),
        )
        self.state = np.zeros((B, STATE_N))
        self.met = np.zeros((B, 2, N_METRICS))
        self.rec = np.full((B, N if record else 0, REC_N), np.nan)
        self.arrays = BatchArrays(self.tasks, self.state, self.met, self.rec, record)

    def load(self, b: int, scenario: Scenario) -> None:
        """Put ``scenario`` in slot b and reset its episode to tick 0.

        Parameters
        ----------
        b : int
            The slot, 0 <= b < B.
        scenario : Scenario
            The task.

        Raises
        ------
        ParameterError
            If its horizon exceeds ``max_ticks``, or it has noise or load pulses the batch was built without.
        """
        cs = compile_scenarios([scenario])
        n = int(cs.n_ticks[0])
        if n > self.max_ticks:
            raise ParameterError(f"scenario horizon needs {n} ticks, more than max_ticks={self.max_ticks}")
        tk = self.tasks
        if cs.noise.shape[1] and not tk.noise.shape[1]:
            raise ParameterError("this EpisodeBatch was built with noise=False")
        if cs.dist.shape[1] and not tk.dist.shape[1]:
            raise ParameterError("this EpisodeBatch was built with disturbances=False")
        tk.ref[b] = cs.ref[0, -1]
        tk.ref[b, :n] = cs.ref[0, :n]
        for name in ("noise", "dist"):  # padded to max_ticks, or absent (shape (B, 0, 2))
            into, given = getattr(tk, name), getattr(cs, name)
            if into.shape[1]:
                into[b] = 0.0
                into[b, : given.shape[1]] = given[0]
        for name in ("arm", "plant", "mask", "n_ticks", "counts", "q0", "T", "substeps", "v_sat"):
            getattr(tk, name)[b] = getattr(cs, name)[0]
        reset_state(self.state[b], cs.q0[0])
        self.met[b] = 0.0
        if self.record:
            self.rec[b] = np.nan

    def tick(self, b: int) -> int:
        """Next tick index of a slot.

        Parameters
        ----------
        b : int
            The slot index.

        Returns
        -------
        int
            Its next tick.
        """
        return int(self.state[b, S_TICK])

    def diverged(self) -> np.ndarray:
        """Which slots hit the divergence guard.

        Returns
        -------
        ndarray
            Shape (B,), bool.
        """
        return self.diverged_rows(self.state)

    def advance(self, ctrls: np.ndarray, n: int, active: np.ndarray | None = None) -> np.ndarray:
        """Run the next ``n`` ticks (capped at each slot's horizon) of the active slots.

        Parameters
        ----------
        ctrls : ndarray
            Every slot's joint laws, (B, 2, CTRL_N).
        n : int
            The ticks to run.
        active : ndarray or None
            (B,) bool: the slots to run (default all).

        Returns
        -------
        ndarray
            (B, 2, N_METRICS): the additive metrics (IAE, ISE, ITAE, TV) of this slice alone, and the episode's
            running max |e|, final e and max |v|.
        """
        act = np.ones(self.size, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        before = self.met.copy()
        n_end = np.minimum(self.state[:, S_TICK].astype(np.int64) + n, self.tasks.n_ticks)
        _advance_many(
            self.tasks,
            self.state,
            self.met,
            self.record,
            self.rec,
            np.ascontiguousarray(ctrls, dtype=np.float64),
            n_end,
            act,
        )
        slice_met = self.met - before
        # max-type and last-value metrics do not split into slices: report the episode's running values
        for k in (M_MAXE, M_MAXV, M_FINAL):
            slice_met[..., k] = self.met[..., k]
        return slice_met

    def copies(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """m copies of every slot as loaded, for :meth:`advance_sets` (copy i of slot b is row i * B + b).

        Parameters
        ----------
        m : int
            The number of copies, >= 1.

        Returns
        -------
        state : ndarray
            Shape (m * B, STATE_N).
        met : ndarray
            Shape (m * B, 2, N_METRICS).

        Raises
        ------
        ParameterError
            If ``m`` is below 1.
        """
        if m < 1:
            raise ParameterError(f"copies needs m >= 1, got {m}")
        return np.tile(self.state, (m, 1)), np.tile(self.met, (m, 1, 1))

    def advance_sets(
        self, ctrls: np.ndarray, state: np.ndarray, met: np.ndarray, n: int, active: np.ndarray | None = None
    ) -> None:
        """Run the next ``n`` ticks (capped at each slot's horizon) of the copies :meth:`copies` made, copy i
        of every active slot with the constant set ``ctrls[i]``, in place and in one parallel call: m sets on
        every task cost one launch, not m.

        Parameters
        ----------
        ctrls : ndarray
            The m constant sets, shape (m, 2, CTRL_N).
        state, met : ndarray
            The copies' state and metrics from :meth:`copies`; updated in place.
        n : int
            The ticks to run.
        active : ndarray or None
            (B,) bool: the slots to run (default all).

        Raises
        ------
        ParameterError
            If the number of sets and the rows of ``state`` and ``met`` do not agree.
        """
        m = state.shape[0] // self.size
        if ctrls.shape[0] != m or state.shape[0] != m * self.size or met.shape[0] != state.shape[0]:
            raise ParameterError(
                f"advance_sets needs ctrls (m, 2, CTRL_N) with state and met of m * {self.size} rows, got "
                f"{ctrls.shape[0]} sets, {state.shape[0]} and {met.shape[0]} rows"
            )
        act = np.ones(self.size, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        _advance_sets(self.tasks, state, met, np.ascontiguousarray(ctrls, dtype=np.float64), int(n), act)

    @staticmethod
    def diverged_rows(state: np.ndarray) -> np.ndarray:
        """Which rows of a state array hit the divergence guard.

        Parameters
        ----------
        state : ndarray
            A state array (from :meth:`copies`), shape (rows, STATE_N).

        Returns
        -------
        ndarray
            Shape (rows,), bool.
        """
        return state[:, S_DIV] >= 0.0

    def result(self, b: int, scenario: Scenario) -> SimulationResult:
        """A slot's episode so far.

        Parameters
        ----------
        b : int
            The slot.
        scenario : Scenario
            The scenario loaded in it.

        Returns
        -------
        SimulationResult
            Its recorded rows and metrics.

        Raises
        ------
        ParameterError
            If the batch was built without ``record``.
        """
        if not self.record:
            raise ParameterError("EpisodeBatch.result needs an EpisodeBatch built with record=True")
        n = int(self.tasks.n_ticks[b])
        return _result(
            scenario,
            self.tasks.ref[b, :n].copy(),
            self.rec[b, :n].copy(),
            self.met[b],
            int(self.state[b, S_DIV]),
            self.state[b],
        )


__all__ = [
    "EpisodeBatch",
]
