"""The jitted tick loop (:func:`advance`) and the layouts it reads and writes: an episode's state vector
(slots ``S_*``), its accumulated metrics (``M_*``), the per-tick record (columns ``R_*``, pairs ``REC_*``) and
the divergence bounds; :func:`reset_state` starts an episode (one tick as :mod:`scara_gym.kernel` describes it).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from scara_gym.controllers import MEM_EP, MEM_N, MEM_UI, MEM_UPD, MEM_YP, law_step
from scara_gym.dynamics import params_tuple, rk4
from scara_gym.metrics import KERNEL_METRICS
from scara_gym.params import DEG
from scara_gym.scenario import CompiledScenarios

Q_MAX_RAD = 4.0 * math.pi
"""Divergence bound on |q| [rad] (two turns: far outside any move of the workbench)."""
DQ_MAX_RAD_S = 200.0
"""Divergence bound on |dq| [rad/s] (eight times the saturated no-load speed of joint 1)."""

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
    """The arrays of an :class:`~scara_gym.kernel.batch.EpisodeBatch` as one argument of the jitted code: tasks and
    episode state.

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


__all__ = [
    "DQ_MAX_RAD_S",
    "M_FINAL",
    "M_IAE",
    "M_ISE",
    "M_ITAE",
    "M_MAXE",
    "M_MAXV",
    "M_TV",
    "N_METRICS",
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
    "STATE_N",
    "S_DIV",
    "S_EP",
    "S_MEM",
    "S_TICK",
    "S_UI",
    "S_UPD",
    "S_VP",
    "S_X",
    "S_YP",
    "BatchArrays",
    "advance",
    "reset_state",
]
