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

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from scara_gym.controllers import CTRL_N, MEM_EP, MEM_N, MEM_UI, MEM_UPD, MEM_YP, JointLaw, law_step, pack_controllers
from scara_gym.dynamics import PLANTS, params_tuple, rk4
from scara_gym.errors import ParameterError, SimulationError
from scara_gym.metrics import KERNEL_METRICS, joint_metrics
from scara_gym.params import DEG, SAMPLE_TIME, THESIS_ARM, V_SAT
from scara_gym.scenario import JOINT_SETS as JOINT_SETS  # re-exported: the tasks' names are reachable from the kernel
from scara_gym.scenario import CompiledScenarios, Scenario, compile_scenarios
from scara_gym.scenario import Disturbance as Disturbance

Q_MAX_RAD = 4.0 * math.pi
"""Divergence bound on |q| [rad] (two turns: far outside any move of the workbench)."""
DQ_MAX_RAD_S = 200.0
"""Divergence bound on |dq| [rad/s] (eight times the saturated no-load speed of joint 1)."""

DEFAULT_SCENARIO = Scenario()
"""The default task of :func:`simulate`: ``Scenario()``, both joints without payload on the thesis move for 2 s."""

N_METRICS = len(KERNEL_METRICS)
M_IAE, M_ISE, M_ITAE, M_MAXE, M_FINAL, M_MAXV, M_TV = range(N_METRICS)

# episode state vector layout
S_X = 0  # 4 plant states [rad, rad/s]
S_MEM = 4  # the controllers' memory (scara_gym.controllers.MEM_*), MEM_N = 8 floats
S_UI = S_MEM + MEM_UI  # 2 integral states [V]
S_EP = S_MEM + MEM_EP  # 2 previous errors e(n-1) [deg]
S_YP = S_MEM + MEM_YP  # 2 previous outputs y(n-1) [deg]
S_UPD = S_MEM + MEM_UPD  # 2 last u_PD [V]
S_VP = S_MEM + MEM_N  # 2 previous voltages v(n-1) [V]
S_TICK = 14  # next tick index
S_DIV = 15  # tick of divergence, -1 if none
STATE_N = 16

# episode record layout: the columns of one recorded tick rec[n, :], each a pair (joint 1, joint 2)
R_REF = 0  # references ref(n) [deg]
R_Q = 2  # angles q(nT) [deg]
R_DQ = 4  # rates dq(nT) [deg/s]
R_V = 6  # voltages v(n) [V]
R_UI = 8  # integral states u_I(n) [V]
R_UPD = 10  # PD outputs u_PD(n) [V]
REC_N = 12
REC_REF, REC_Q, REC_DQ, REC_V, REC_UI, REC_UPD = (slice(c, c + 2) for c in (R_REF, R_Q, R_DQ, R_V, R_UI, R_UPD))
"""The record's column pairs as slices, for reading ``rec[..., REC_Q]`` back (the (N, 2) angles)."""


class BatchArrays(NamedTuple):
    """The arrays of an :class:`EpisodeBatch` as one argument of the jitted code: tasks and episode state.

    Parameters
    ----------
    tasks : CompiledScenarios
        The slots' task arrays.
    state : ndarray
        Every slot's episode state, shape (B, STATE_N).
    met : ndarray
        Every slot's accumulated metrics, shape (B, 2, N_METRICS).
    rec : ndarray
        Every slot's per-tick rows, shape (B, N or 0, REC_N).
    record : bool
        Whether :func:`advance` writes the rows of ``rec``.
    """

    tasks: CompiledScenarios
    state: np.ndarray
    met: np.ndarray
    rec: np.ndarray
    record: bool


@nb.njit(cache=True, error_model="numpy")
def reset_state(st: np.ndarray, q0: np.ndarray) -> None:
    """Set an episode's state vector to the start of an episode.

    Parameters
    ----------
    st : ndarray
        The episode's state vector, shape (STATE_N,); overwritten.
    q0 : ndarray
        The start angles [rad], shape (2,).
    """
    st[:] = 0.0
    st[S_X] = q0[0]
    st[S_X + 1] = q0[1]
    st[S_DIV] = -1.0


# One jitted body on purpose (over the complexity checks' C901/PLR0915 limits): the tick loop is the hot
# path, and a helper that took arrays would pay reference counting per call (see dynamics.params_tuple).
@nb.njit(cache=True, error_model="numpy")
def advance(  # noqa: C901, PLR0915 (the hot loop, above)
    tasks: CompiledScenarios,
    s: int,
    st: np.ndarray,
    met: np.ndarray,
    record: bool,
    rec: np.ndarray,
    ctrl: np.ndarray,
    n_end: int,
) -> int:
    """Run ticks st[S_TICK] .. n_end-1 of one episode in place.

    Parameters
    ----------
    tasks : CompiledScenarios
        The compiled tasks.
    s : int
        The episode's scenario, a row of ``tasks``.
    st : ndarray
        The episode's state vector, shape (STATE_N,); updated in place.
    met : ndarray
        Its metrics, shape (2, N_METRICS); accumulated in place.
    record : bool
        Write the rows of ``rec``.
    rec : ndarray
        With ``record``, row n (shape (N, REC_N)) gets tick n's pairs (joint 1, joint 2) in the columns R_REF,
        R_Q, R_DQ [deg, deg/s], R_V, R_UI, R_UPD [V].
    ctrl : ndarray
        The two joint laws, shape (2, CTRL_N).
    n_end : int
        The tick to stop before.

    Returns
    -------
    int
        The number of ticks run (0 for an episode that has diverged).
    """
    n0 = int(st[S_TICK])
    if st[S_DIV] >= 0.0:
        return 0
    ref, plant, mask = tasks.ref[s], tasks.plant[s], tasks.mask[s]
    noise, dist, counts = tasks.noise[s], tasks.dist[s], tasks.counts[s]
    T, substeps, v_sat = tasks.T[s], tasks.substeps[s], tasks.v_sat[s]
    arm = params_tuple(tasks.arm[s])  # N_PACKED floats (the Coulomb terms too), not an array: no refcounting
    mem = st[S_MEM : S_MEM + MEM_N]
    has_noise = noise.shape[0] > 0
    has_dist = dist.shape[0] > 0
    q1, q2, w1, w2 = st[S_X], st[S_X + 1], st[S_X + 2], st[S_X + 3]  # the plant state lives in registers
    done = n_end
    for n in range(n0, n_end):
        t = n * T
        v1 = 0.0
        v2 = 0.0
        for j in range(2):
            if not mask[j]:
                continue
            q_deg = (q1 if j == 0 else q2) / DEG
            y = q_deg
            if counts[j] > 0.0:
                y = round(q_deg * counts[j] / 360.0) * 360.0 / counts[j]
            if has_noise:
                y += noise[n, j]
            vj = law_step(j, ref[n, j], y, mem, ctrl[j], v_sat)
            e = ref[n, j] - q_deg
            ae = abs(e)
            met[j, M_IAE] += ae * T
            met[j, M_ISE] += e * e * T
            met[j, M_ITAE] += t * ae * T
            if ae > met[j, M_MAXE]:
                met[j, M_MAXE] = ae
            met[j, M_FINAL] = e
            if abs(vj) > met[j, M_MAXV]:
                met[j, M_MAXV] = abs(vj)
            met[j, M_TV] += abs(vj - st[S_VP + j])
            st[S_VP + j] = vj
            if j == 0:
                v1 = vj
            else:
                v2 = vj
        if record:
            rec[n, R_REF] = ref[n, 0]
            rec[n, R_REF + 1] = ref[n, 1]
            rec[n, R_Q] = q1 / DEG
            rec[n, R_Q + 1] = q2 / DEG
            rec[n, R_DQ] = w1 / DEG
            rec[n, R_DQ + 1] = w2 / DEG
            rec[n, R_V] = v1
            rec[n, R_V + 1] = v2
            rec[n, R_UI] = st[S_UI]
            rec[n, R_UI + 1] = st[S_UI + 1]
            rec[n, R_UPD] = st[S_UPD]
            rec[n, R_UPD + 1] = st[S_UPD + 1]
        d1 = dist[n, 0] if has_dist else 0.0
        d2 = dist[n, 1] if has_dist else 0.0
        q1, q2, w1, w2 = rk4(q1, q2, w1, w2, v1, v2, d1, d2, T, substeps, arm, plant)
        if not (
            abs(q1) <= Q_MAX_RAD
            and abs(q2) <= Q_MAX_RAD
            and abs(w1) <= DQ_MAX_RAD_S
            and abs(w2) <= DQ_MAX_RAD_S
            and math.isfinite(v1)
            and math.isfinite(v2)
        ):
            st[S_DIV] = n
            done = n + 1
            break
    st[S_X], st[S_X + 1], st[S_X + 2], st[S_X + 3] = q1, q2, w1, w2
    st[S_TICK] = max(done, n0)
    return max(done - n0, 0)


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
class SimulationResult:
    """One closed-loop episode (like python-control's TimeResponseData): arrays per tick and metrics.

    Arrays have shape (N,) or (N, 2) (columns: joint 1, joint 2). After a divergence the arrays hold NaN from
    ``diverged_at`` on; metrics stay finite.

    Attributes
    ----------
    scenario : Scenario
        The task.
    t : ndarray
        Tick times [s], shape (N,).
    ref : ndarray
        References [deg], shape (N, 2).
    q : ndarray
        Joint angles [deg], shape (N, 2).
    dq : ndarray
        Joint rates [deg/s], shape (N, 2).
    v : ndarray
        Saturated voltages [V], shape (N, 2).
    u_I, u_PD : ndarray
        Integral state and PD output [V], shape (N, 2).
    metrics : dict
        ``"joint1"``/``"joint2"`` (controlled joints only) to the kernel metrics by name.
    diverged : bool
        The divergence guard stopped the episode.
    diverged_at : float or None
        When it did [s].
    nonfinite : bool
        The state itself turned non-finite (inf or NaN: the model's numbers left the float range, not a
        controller that drove the arm past its bounds); such an episode has no result to report, and
        :meth:`check_finite` raises for it.
    """

    scenario: Scenario
    t: np.ndarray
    ref: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    v: np.ndarray
    u_I: np.ndarray
    u_PD: np.ndarray
    metrics: dict[str, dict[str, float]]
    diverged: bool
    diverged_at: float | None
    nonfinite: bool = False

    def check_finite(self, what: str = "the episode") -> SimulationResult:
        """This result, or SimulationError if its state turned non-finite (checked on the result, outside the
        jitted loop).

        Parameters
        ----------
        what : str
            What the episode is, as the message names it.

        Returns
        -------
        SimulationResult
            ``self``.

        Raises
        ------
        SimulationError
            Naming ``what`` and the time [s] of the tick whose step left the float range.
        """
        if self.nonfinite:
            at = self.diverged_at if self.diverged_at is not None else self.t[-1]
            raise SimulationError(
                f"{what}: the state turned non-finite (inf or NaN) in the step after t = {at:.3f} s; the arm's or "
                "the controller's numbers leave the float range, so there is no result to report"
            )
        return self

    @property
    def e(self) -> np.ndarray:
        """Tracking error ref - q [deg], shape (N, 2)."""
        return self.ref - self.q

    def full_metrics(self) -> dict[str, dict[str, float]]:
        """Every metric of :func:`scara_gym.metrics.joint_metrics` (overshoot, settling time ...) per joint.

        Returns
        -------
        dict
            ``"joint1"``/``"joint2"`` (controlled joints only) to its metrics by name, from the finite rows.
        """
        out = {}
        for j, on in enumerate(self.scenario.controlled):
            if on:
                ok = np.isfinite(self.q[:, j])
                goal = float(self.scenario.references()[j].position(self.scenario.horizon))
                out[f"joint{j + 1}"] = joint_metrics(
                    self.t[ok], self.ref[ok, j], self.q[ok, j], self.v[ok, j], goal=goal
                )
        return out


def _metric_dict(met: np.ndarray, mask: Sequence[bool]) -> dict[str, dict[str, float]]:
    return {f"joint{j + 1}": dict(zip(KERNEL_METRICS, map(float, met[j]), strict=True)) for j in range(2) if mask[j]}


def _as_ctrl(laws: tuple[JointLaw, JointLaw] | np.ndarray) -> np.ndarray:
    arr = laws if isinstance(laws, np.ndarray) else pack_controllers(laws)
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if arr.shape != (2, CTRL_N):
        raise ParameterError(f"controller array must have shape (2, {CTRL_N}), got {arr.shape}")
    return arr


def simulate(laws: tuple[JointLaw, JointLaw] | np.ndarray, scenario: Scenario = DEFAULT_SCENARIO) -> SimulationResult:
    """Run one episode of the two joint laws on ``scenario`` and return its trajectory and metrics.

    Parameters
    ----------
    laws : (JointLaw, JointLaw) or ndarray
        The laws of joints 1 and 2 (an uncontrolled joint's law is ignored), or their packed (2, CTRL_N) array.
    scenario : Scenario
        The task (default :data:`DEFAULT_SCENARIO`).

    Returns
    -------
    SimulationResult
        Every tick's reference, angles [deg], rates [deg/s], voltages and controller terms [V], the metrics of
        each controlled joint, and whether and when [s] the divergence guard stopped the episode.

    Raises
    ------
    ParameterError
        If the packed array does not have the shape (2, CTRL_N).
    """
    ctrl = _as_ctrl(laws)
    cs = compile_scenarios([scenario])
    N = int(cs.n_ticks[0])
    st = np.empty(STATE_N)
    reset_state(st, cs.q0[0])
    met = np.zeros((2, N_METRICS))
    rec = np.full((N, REC_N), np.nan)
    advance(cs, 0, st, met, True, rec, ctrl, N)
    return _result(scenario, cs.ref[0, :N].copy(), rec, met, int(st[S_DIV]), st)


def _result(
    scenario: Scenario, ref: np.ndarray, rec: np.ndarray, met: np.ndarray, div: int, state: np.ndarray
) -> SimulationResult:
    """The SimulationResult of one recorded episode: ref (N, 2), the rows of :func:`advance` (N, REC_N), metrics;
    ``state`` its final state (non-finite where a step left the float range)."""
    return SimulationResult(
        scenario=scenario,
        t=np.arange(len(ref)) * scenario.T,
        ref=ref,
        q=rec[:, REC_Q],
        dq=rec[:, REC_DQ],
        v=rec[:, REC_V],
        u_I=rec[:, REC_UI],
        u_PD=rec[:, REC_UPD],
        metrics=_metric_dict(met, scenario.controlled),
        diverged=div >= 0,
        diverged_at=(div * scenario.T) if div >= 0 else None,
        nonfinite=bool(div >= 0 and not np.all(np.isfinite(state[S_X : S_X + 4]))),
    )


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
        :func:`compile_scenarios` of the same scenarios, to skip re-stacking them in a hot loop.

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
    returns the metrics accumulated over that slice. With ``record`` the per-tick rows (see :func:`advance`)
    are kept in ``rec`` (B, max_ticks, REC_N). ``tasks`` holds the slots' task arrays and ``arrays`` all of
    them as the one argument of the jitted code (built once here; ``load`` writes their rows in place).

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
            The slot.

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
    "DEFAULT_SCENARIO",
    "DQ_MAX_RAD_S",
    "PLANTS",
    "Q_MAX_RAD",
    "REC_DQ",
    "REC_N",
    "REC_Q",
    "REC_REF",
    "REC_UI",
    "REC_UPD",
    "REC_V",
    "R_DQ",
    "R_Q",
    "R_REF",
    "R_UI",
    "R_UPD",
    "R_V",
    "BatchArrays",
    "BatchResult",
    "EpisodeBatch",
    "SimulationResult",
    "advance",
    "evaluate",
    "reset_state",
    "simulate",
]
