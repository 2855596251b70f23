"""The envs' jitted step functions: action scaling, kernel slices, observation and reward in one call.

They run :func:`scara_gym.kernel.advance` on the arrays of a :class:`~scara_gym.kernel.EpisodeBatch`, one
slot per sub-env, so the single env (one slot) and the native vector env (n slots) share one code path.
Every array of a core travels as one :class:`SlotArrays` struct, built once when the core is made.
A single env runs its one slot serially (a 20-tick slice costs a few microseconds, less than numba's
thread launch); the native vector envs use the ``*_parallel`` variants, which spread the slots over the
cores with prange.

Observation of the scheduled env, per controlled joint (at the decision instant t = nT, angles
[deg] / ``ANGLE_SCALE``, error / ``ERROR_SCALE``, rates [deg/s] / ``RATE_SCALE``, volts / v_sat):
reference r(n), position q(n), error e = r - q, error rate r' - q' (r' the backward difference of the
reference), velocity q', last control signal v(n-1), integral state u_I(n-1); then the episode progress
n / N and the move progress min(nT / t_move_end, 1). Every entry is clipped to +-``OBS_BOUND`` (NaN,
which the kernel's divergence guard should never let through, reads 0).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from numba.core import types
from numba.experimental import structref

from scara_gym.controllers import pd_output
from scara_gym.kernel import (
    M_IAE,
    M_TV,
    S_DIV,
    S_TICK,
    S_UI,
    S_UPD,
    S_VP,
    S_YP,
    BatchArrays,
    CompiledScenarios,
    advance,
)
from scara_gym.params import DEG

from .spaces import scale_into
from .tasks import ANGLE_SCALE_DEG as ANGLE_SCALE

ERROR_SCALE = 10.0
RATE_SCALE = 100.0
OBS_BOUND = 100.0
JOINT_FEATURES = ("ref", "q", "e", "e_rate", "dq", "v", "u_I")
"""Observation entries per controlled joint (scheduled env)."""
SCHEDULED_TERMS = ("tracking", "smoothness", "stability", "divergence")
"""Reward terms of the scheduled env, in summation order."""
ONESHOT_TERMS = ("performance", "stability", "divergence")
"""Reward terms of the one-shot env, in summation order."""


@nb.njit(cache=True)
def _clean(x: float) -> float:
    if not math.isfinite(x):
        return 0.0 if math.isnan(x) else math.copysign(OBS_BOUND, x)
    return min(max(x, -OBS_BOUND), OBS_BOUND)


class ScheduledArrays(NamedTuple):
    """The scheduled env's own arrays (the ``env`` field of its :class:`SlotArrays`).

    Parameters
    ----------
    k_ticks : int
        Control ticks per decision interval.
    n_steps : int
        Decision intervals per episode.
    move_end : ndarray
        (B,): end of each slot's move [s].
    steps : ndarray
        (B,) int: decision intervals done.
    obs : ndarray
        (B, D) float32: the observations.
    bumpless : bool
        Whether a change of constants shifts the integral state so that the control signal stays continuous
        (:func:`bumpless_shift`; the gain scheduler's option, off on ScaraFuzzyIPD-v0).
    y_prev2 : ndarray
        (B, 2): the output y(n-2) [deg] of each slot's last slice, which :func:`bumpless_shift` needs.
    """

    k_ticks: int
    n_steps: int
    move_end: np.ndarray
    steps: np.ndarray
    obs: np.ndarray
    bumpless: bool
    y_prev2: np.ndarray


class OneShotArrays(NamedTuple):
    """The one-shot env's own arrays (the ``env`` field of its :class:`SlotArrays`).

    Parameters
    ----------
    need_base : ndarray
        (B,) bool: the slots whose baseline runs at the next step (not cached).
    base_ctrl : ndarray
        (2, CTRL_N): the baseline controller.
    init_state : ndarray
        (B, STATE_N): each slot's state right after loading, where the baseline starts.
    base_state : ndarray
        (B, STATE_N): the baseline's episode state.
    base_met : ndarray
        (B, 2, N_METRICS): the baseline's metrics.
    base_J : ndarray
        (B,): the baseline's cost [deg s].
    J : ndarray
        (B,): the cost of the slot's own episode [deg s].
    """

    need_base: np.ndarray
    base_ctrl: np.ndarray
    init_state: np.ndarray
    base_state: np.ndarray
    base_met: np.ndarray
    base_J: np.ndarray
    J: np.ndarray


@structref.register
class SlotArraysType(types.StructRef):
    """numba type of :class:`SlotArrays` (its fields' types, literals widened)."""

    def preprocess_fields(self, fields: tuple[tuple[str, types.Type], ...]) -> tuple[tuple[str, types.Type], ...]:
        """The fields' types with literal types widened (numba's hook, called when the type is built).

        Parameters
        ----------
        fields : tuple of (str, numba type)
            The fields and their types as numba inferred them.

        Returns
        -------
        tuple of (str, numba type)
            The same fields, each type :func:`numba.types.unliteral`.
        """
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class SlotArrays(structref.StructRefProxy):
    """Every array of a core's B slots, as the one argument of its jitted step (built once per core).

    ``batch`` is the :class:`~scara_gym.kernel.EpisodeBatch`'s :class:`~scara_gym.kernel.BatchArrays`;
    ``skip`` (B,) slots that run no ticks (an infeasible action under termination handling); ``amap`` and
    ``nominal`` the action layout (see :func:`scara_gym.envs.spaces.scale_into`); ``par`` = [ratio,
    tv_weight, failure_penalty]; ``ctrls`` (B, 2, CTRL_N) the laws run; ``stab_term`` (B,) the stability
    reward term; ``terms`` (B, n_terms) the reward terms written; ``reward`` (B,); ``diverged`` (B,) bool;
    ``env`` the env's own arrays (:class:`ScheduledArrays` or :class:`OneShotArrays`). A numba structref
    rather than a tuple: it crosses into numba as one pointer (a tuple of 20 arrays costs microseconds of
    argument typing per call, more than a decision interval's ticks). Python code keeps its own references
    to the same arrays and never reads them through this proxy.
    """

    __slots__ = ()


SLOT_FIELDS = ("batch", "skip", "amap", "nominal", "par", "ctrls", "stab_term", "terms", "reward", "diverged", "env")
structref.define_proxy(SlotArrays, SlotArraysType, SLOT_FIELDS)


@nb.njit(cache=True)
def slot_arrays(
    batch: BatchArrays,
    skip: np.ndarray,
    amap: np.ndarray,
    nominal: np.ndarray,
    par: np.ndarray,
    ctrls: np.ndarray,
    stab_term: np.ndarray,
    terms: np.ndarray,
    reward: np.ndarray,
    diverged: np.ndarray,
    env: ScheduledArrays | OneShotArrays,
) -> SlotArrays:
    """A :class:`SlotArrays` of these arrays.

    Built in jitted, cached code: the proxy's own constructor would compile afresh in every process.

    Parameters
    ----------
    batch : BatchArrays
        The :class:`~scara_gym.kernel.EpisodeBatch`'s arrays.
    skip : ndarray
        (B,) bool: slots that run no ticks (an infeasible action under termination handling).
    amap, nominal : ndarray
        The action layout (see :func:`scara_gym.envs.spaces.scale_into`).
    par : ndarray
        [ratio, tv_weight, failure_penalty].
    ctrls : ndarray
        (B, 2, CTRL_N): the laws run.
    stab_term : ndarray
        (B,): the stability reward term.
    terms : ndarray
        (B, n_terms): the reward terms written.
    reward : ndarray
        (B,): the rewards written.
    diverged : ndarray
        (B,) bool: the divergence flags written.
    env : ScheduledArrays or OneShotArrays
        The env's own arrays.

    Returns
    -------
    SlotArrays
        The struct (it holds the arrays, not copies).
    """
    return SlotArrays(batch, skip, amap, nominal, par, ctrls, stab_term, terms, reward, diverged, env)


@nb.njit(cache=True)
def _observe(b: int, tasks: CompiledScenarios, state: np.ndarray, move_end: np.ndarray, obs: np.ndarray) -> None:
    st = state[b]
    n = int(st[S_TICK])
    ref = tasks.ref
    last = ref.shape[1] - 1
    i = min(n, last)
    ip = min(max(n - 1, 0), last)
    T, v_sat = tasks.T[b], tasks.v_sat[b]
    k = 0
    for j in range(2):
        if not tasks.mask[b, j]:
            continue
        r = ref[b, i, j]
        q = st[j] / DEG
        dq = st[2 + j] / DEG
        dr = (ref[b, i, j] - ref[b, ip, j]) / T if n > 0 else 0.0
        obs[b, k] = _clean(r / ANGLE_SCALE)
        obs[b, k + 1] = _clean(q / ANGLE_SCALE)
        obs[b, k + 2] = _clean((r - q) / ERROR_SCALE)
        obs[b, k + 3] = _clean((dr - dq) / RATE_SCALE)
        obs[b, k + 4] = _clean(dq / RATE_SCALE)
        obs[b, k + 5] = _clean(st[S_VP + j] / v_sat)
        obs[b, k + 6] = _clean(st[S_UI + j] / v_sat)
        k += 7
    obs[b, k] = n / tasks.n_ticks[b]
    obs[b, k + 1] = min(n * T / move_end[b], 1.0) if move_end[b] > 0.0 else 1.0


@nb.njit(cache=True)
def observe_all(a: SlotArrays, which: np.ndarray) -> None:
    """Scheduled-env observation rows of some slots into ``a.env.obs`` (B, D) float32.

    Parameters
    ----------
    a : SlotArrays
        The core's arrays (``env`` a :class:`ScheduledArrays`).
    which : ndarray
        (B,) bool: the slots.
    """
    for b in range(which.shape[0]):
        if which[b]:
            _observe(b, a.batch.tasks, a.batch.state, a.env.move_end, a.env.obs)


# Each step below exists twice, a serial and a prange dispatcher around one jitted slot body: numba fixes
# ``parallel`` when it decorates, and a single env's slot (a few microseconds of ticks) costs less than
# the thread launch that a vector env's many slots repay. The twins are written out rather than built
# from one py_func because numba's cache keys an entry by the function's bytecode, not by its flags: two
# dispatchers of one py_func would share (and overwrite) one cache entry.


@nb.njit(cache=True)
def bumpless_shift(tasks: CompiledScenarios, b: int, st: np.ndarray, ctrl: np.ndarray, y_prev2: np.ndarray) -> None:
    """Bumpless switching to the laws ``ctrl`` (2, CTRL_N) of slot b before its next tick: u_I += u_PD' - u_PD.

    u_PD' is the new laws' positional output at the last tick's y(n-1) and Dy(n-1) = y(n-1) - y(n-2) (``y_prev2``
    (B, 2) [deg]), u_PD the old laws' there (the state's last u_PD), so u_I - u_PD, the control signal before
    saturation, is what the old constants gave; the integral path is incremental and needs no shift. With the
    same constants the shift is exactly 0.

    Parameters
    ----------
    tasks : CompiledScenarios
        The slots' tasks (their controlled joints).
    b : int
        The slot.
    st : ndarray
        Its episode state, shape (STATE_N,); u_I and u_PD updated in place.
    ctrl : ndarray
        The new laws, shape (2, CTRL_N).
    y_prev2 : ndarray
        (B, 2): each slot's output y(n-2) [deg].
    """
    for j in range(2):
        if tasks.mask[b, j]:
            y1 = st[S_YP + j]
            u_new = pd_output(ctrl[j], y1, y1 - y_prev2[b, j])
            st[S_UI + j] += u_new - st[S_UPD + j]
            st[S_UPD + j] = u_new


@nb.njit(cache=True)
def _scheduled_slot(a: SlotArrays, b: int, act: np.ndarray) -> None:
    """One decision interval of slot b: scale the action, run k_ticks, reward, count the step, observe."""
    bt, env = a.batch, a.env
    ratio, tv_weight, fail_penalty = a.par[0], a.par[1], a.par[2]
    steps_left = env.n_steps - 1 - env.steps[b]  # decision intervals after this one
    ctrl = a.ctrls[b]
    scale_into(ctrl, act[b], a.amap, a.nominal, ratio)
    mb = bt.met[b]
    st = bt.state[b]
    iae = 0.0
    tv = 0.0
    if not a.skip[b]:
        before_iae = mb[0, M_IAE] + mb[1, M_IAE]
        before_tv = mb[0, M_TV] + mb[1, M_TV]
        tick = int(st[S_TICK])
        n_end = min(tick + env.k_ticks, bt.tasks.n_ticks[b])
        if env.bumpless:  # shift u_I at the switch; the slice in two parts, to keep y(n-2) for the next one
            if tick > 0:
                bumpless_shift(bt.tasks, b, st, ctrl, env.y_prev2)
            advance(bt.tasks, b, st, mb, bt.record, bt.rec[b], ctrl, max(n_end - 1, tick))
            for j in range(2):
                env.y_prev2[b, j] = st[S_YP + j]
        advance(bt.tasks, b, st, mb, bt.record, bt.rec[b], ctrl, n_end)
        iae = (mb[0, M_IAE] + mb[1, M_IAE]) - before_iae
        tv = (mb[0, M_TV] + mb[1, M_TV]) - before_tv
    div = st[S_DIV] >= 0.0
    a.diverged[b] = div
    terms = a.terms
    terms[b, 0] = -iae
    terms[b, 1] = -tv_weight * tv
    terms[b, 2] = a.stab_term[b]
    terms[b, 3] = -fail_penalty * (steps_left + 1) if div else 0.0
    r = 0.0
    for k in range(4):
        r += terms[b, k]
    a.reward[b] = r
    env.steps[b] += 1
    _observe(b, bt.tasks, bt.state, env.move_end, env.obs)


@nb.njit(cache=True)
def scheduled_step(a: SlotArrays, act: np.ndarray, active: np.ndarray) -> None:
    """One decision interval of every active slot: scale, run k_ticks, observe, reward, count the step.

    ``act`` (B, A) the actions; slots with ``a.skip`` run no ticks (an infeasible action under termination
    handling); ``a.env.steps`` counts the decision intervals done of ``n_steps`` (divergence charge). Serial
    (a single env); :func:`scheduled_step_parallel` spreads the slots over the cores.

    Parameters
    ----------
    a : SlotArrays
        The core's arrays; written in place.
    act : ndarray
        (B, size): the actions.
    active : ndarray
        (B,) bool: the slots that step.
    """
    for b in range(active.shape[0]):
        if active[b]:
            _scheduled_slot(a, b, act)


@nb.njit(cache=True, parallel=True)
def scheduled_step_parallel(a: SlotArrays, act: np.ndarray, active: np.ndarray) -> None:
    """:func:`scheduled_step` with the slots spread over all cores (for many slots: a vector env).

    Parameters
    ----------
    a, act, active
        As :func:`scheduled_step`.
    """
    for b in nb.prange(active.shape[0]):
        if active[b]:
            _scheduled_slot(a, b, act)


@nb.njit(cache=True)
def _cost(met: np.ndarray, mask: np.ndarray, tv_weight: float) -> float:
    """J = sum over controlled joints of IAE + tv_weight * TV [deg s]."""
    c = 0.0
    for j in range(2):
        if mask[j]:
            c += met[j, M_IAE] + tv_weight * met[j, M_TV]
    return c


@nb.njit(cache=True)
def _oneshot_slot(a: SlotArrays, b: int, act: np.ndarray) -> None:
    """The whole episode of slot b, and the baseline's first where ``need_base``; cost and reward."""
    bt, env = a.batch, a.env
    tasks = bt.tasks
    ratio, tv_weight, fail_penalty = a.par[0], a.par[1], a.par[2]
    scale_into(a.ctrls[b], act[b], a.amap, a.nominal, ratio)
    n_ticks = tasks.n_ticks[b]
    mask = tasks.mask[b]
    if env.need_base[b]:
        base_state, base_met = env.base_state, env.base_met
        for i in range(base_state.shape[1]):  # explicit loops: an array assignment compiles numba's
            base_state[b, i] = env.init_state[b, i]  # shape-error formatting, seconds of compile time
        for j in range(2):
            for k in range(base_met.shape[2]):
                base_met[b, j, k] = 0.0
        no_record = bt.record and not bt.record  # False typed bool: a literal False is another specialisation
        advance(tasks, b, base_state[b], base_met[b], no_record, bt.rec[b], env.base_ctrl, n_ticks)
        env.base_J[b] = _cost(base_met[b], mask, tv_weight)
    st = bt.state[b]
    if not a.skip[b]:
        advance(tasks, b, st, bt.met[b], bt.record, bt.rec[b], a.ctrls[b], n_ticks)
    div = st[S_DIV] >= 0.0
    a.diverged[b] = div
    cost = _cost(bt.met[b], mask, tv_weight)
    env.J[b] = cost
    ok = not a.skip[b] and not div
    terms = a.terms
    terms[b, 0] = math.log(env.base_J[b] / max(cost, 1e-300)) if ok else 0.0
    terms[b, 1] = a.stab_term[b]
    terms[b, 2] = -fail_penalty if div else 0.0
    r = 0.0
    for k in range(3):
        r += terms[b, k]
    a.reward[b] = r


@nb.njit(cache=True)
def oneshot_step(a: SlotArrays, act: np.ndarray, active: np.ndarray) -> None:
    """Whole episodes of every active slot, plus the baseline's where ``need_base`` (not cached).

    The baseline (``base_ctrl``) starts from ``init_state`` (the slot's state right after loading) and
    accumulates into ``base_met``/``base_J``; reward terms: log(J_base / J), the stability term, and
    -failure_penalty on divergence (the log term is then 0). Serial (a single env);
    :func:`oneshot_step_parallel` spreads the slots over the cores.

    Parameters
    ----------
    a, act, active
        As :func:`scheduled_step`.
    """
    for b in range(active.shape[0]):
        if active[b]:
            _oneshot_slot(a, b, act)


@nb.njit(cache=True, parallel=True)
def oneshot_step_parallel(a: SlotArrays, act: np.ndarray, active: np.ndarray) -> None:
    """:func:`oneshot_step` with the slots spread over all cores (a vector env).

    Parameters
    ----------
    a, act, active
        As :func:`oneshot_step`.
    """
    for b in nb.prange(active.shape[0]):
        if active[b]:
            _oneshot_slot(a, b, act)


__all__ = [
    "JOINT_FEATURES",
    "OBS_BOUND",
    "ONESHOT_TERMS",
    "SCHEDULED_TERMS",
    "SLOT_FIELDS",
    "OneShotArrays",
    "ScheduledArrays",
    "SlotArrays",
    "SlotArraysType",
    "bumpless_shift",
    "observe_all",
    "oneshot_step",
    "oneshot_step_parallel",
    "scheduled_step",
    "scheduled_step_parallel",
    "slot_arrays",
]
