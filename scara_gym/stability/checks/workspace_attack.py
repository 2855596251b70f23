"""Attacks on a cell of the workspace cover (:mod:`scara_gym.stability.setpoint.workspace`, its cells in
:mod:`scara_gym.stability.setpoint.cells`): nonlinear simulations of holds inside the cell, to check a certificate
rather than trust it. Not part of the proof."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from scara_gym.errors import ParameterError, check_nonnegative, check_positive
from scara_gym.stability.setpoint.cells import Cell

if TYPE_CHECKING:
    from scara_gym.controllers import JointLaw
    from scara_gym.kernel import Scenario
    from scara_gym.stability.setpoint.family import Region


@dataclass(frozen=True)
class HoldTask:
    """One hold: set point ``setpoint_deg`` [deg], start ``q0_deg`` [deg] (at rest), ``payload`` [kg].

    Attributes
    ----------
    setpoint_deg : (float, float)
        The set point (q1*, q2*) [deg].
    q0_deg : (float, float)
        The start (q1, q2) [deg], at rest.
    payload : float
        The constant payload [kg].
    """

    setpoint_deg: tuple[float, float]
    q0_deg: tuple[float, float]
    payload: float


def hold_tasks(cell: Cell, n: int, seed: int, *, q0_max_deg: float) -> tuple[HoldTask, ...]:
    """``n`` holds of the cell: first its corners with the largest offsets of both signs (payload ends),
    then set points, offsets and payloads uniform in the cell (seeded).

    Parameters
    ----------
    cell : Cell
        The cell (set points [deg], payload [kg]).
    n : int
        Holds wanted, >= 1 (the first up to 8 are the corners).
    seed : int
        Seed of the uniform draws.
    q0_max_deg : float
        Largest offset of a start from its set point per joint [deg], >= 0.

    Returns
    -------
    tuple of HoldTask
        ``n`` holds.

    Raises
    ------
    ParameterError
        ``n`` < 1 or ``q0_max_deg`` negative.
    """
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    check_nonnegative("q0_max_deg", q0_max_deg)
    rng = np.random.default_rng(seed)
    out: list[HoldTask] = []
    (a0, a1), (b0, b1), (m0, m1) = cell.bounds
    for k, (s1, s2, m) in enumerate([(a, b, m) for a in (a0, a1) for b in (b0, b1) for m in (m0, m1)]):
        sg = 1.0 if k % 2 == 0 else -1.0
        out.append(HoldTask((s1, s2), (s1 + sg * q0_max_deg, s2 - sg * q0_max_deg), m))
    while len(out) < n:
        sp = (float(rng.uniform(a0, a1)), float(rng.uniform(b0, b1)))
        off = rng.uniform(-q0_max_deg, q0_max_deg, 2)
        out.append(HoldTask(sp, (sp[0] + float(off[0]), sp[1] + float(off[1])), float(rng.uniform(m0, m1))))
    return tuple(out[:n])


@dataclass(frozen=True)
class CellAttack:
    """Per task: ``initial_error`` and ``final_error`` max |e| over both joints [deg], ``inside`` (every tick in
    the region given), ``max_ratio`` (largest signal over its bound), ``diverged``.

    Attributes
    ----------
    tasks : tuple of HoldTask
        The holds simulated.
    initial_error : numpy.ndarray
        Per task, max |e| over both joints at the start [deg].
    final_error : numpy.ndarray
        Per task, max |e| over both joints at the last tick [deg]; inf for a diverged one.
    inside : numpy.ndarray
        Per task, whether every tick stayed in the region given (bool).
    max_ratio : numpy.ndarray
        Per task, the largest signal over its bound (dimensionless; inf for a diverged one).
    diverged : numpy.ndarray
        Per task, whether the simulation diverged (bool).
    """

    tasks: tuple[HoldTask, ...]
    initial_error: np.ndarray
    final_error: np.ndarray
    inside: np.ndarray
    max_ratio: np.ndarray
    diverged: np.ndarray


def _scenario(task: HoldTask, horizon: float) -> Scenario:
    from scara_gym.kernel import Scenario
    from scara_gym.trajectory import Move

    sp = task.setpoint_deg
    return Scenario(
        horizon=horizon,
        payload=task.payload,
        q0_deg=task.q0_deg,
        reference=(Move(sp[0], sp[0], 1.0), Move(sp[1], sp[1], 1.0)),
        name=f"hold at {sp}",
    )


def attack_cell(
    laws: tuple[JointLaw, JointLaw], tasks: tuple[HoldTask, ...], region: Region, *, horizon: float = 6.0
) -> CellAttack:
    """Simulate every hold on the nonlinear arm (the kernel, RK4 at 1 ms) from rest at its start with the
    controller memory at its set point's equilibrium (y(-1) = set point, e(-1) = 0, u_I(-1) = u_PD(set point)),
    checking every tick's |e|, |Dy|, |De|, |q'|, |u_I - u_PD| against ``region`` as
    :func:`scara_gym.stability.checks.empirical.family_check` does.

    Parameters
    ----------
    laws : tuple of JointLaw
        The two joint laws.
    tasks : tuple of HoldTask
        The holds (:func:`hold_tasks`).
    region : Region
        The region every tick is checked against (bounds in deg and deg/s).
    horizon : float
        Length of each simulation [s], > 0.

    Returns
    -------
    CellAttack
        Per task: its initial and final errors [deg], whether it stayed inside ``region``, its largest ratio to
        the region's bounds, whether it diverged.

    Raises
    ------
    ParameterError
        ``horizon`` not positive.
    """
    from scara_gym.controllers import pack_controllers
    from scara_gym.kernel import REC_Q, REC_REF, EpisodeBatch
    from scara_gym.stability.checks.empirical import load_at_equilibrium, region_ratio

    check_positive("horizon", horizon)
    n = len(tasks)
    scs = [_scenario(t, horizon) for t in tasks]
    N = scs[0].n_ticks
    eb = EpisodeBatch(n, N, record=True)
    for b, (t, sc) in enumerate(zip(tasks, scs, strict=True)):
        load_at_equilibrium(eb, b, sc, laws, t.setpoint_deg)
    eb.advance(np.repeat(pack_controllers(laws)[None], n, axis=0), N)
    div = np.asarray(eb.diverged(), dtype=bool)
    reg = region.as_array()
    ini, fin, ins, rat = np.zeros(n), np.full(n, np.inf), np.zeros(n, bool), np.full(n, np.inf)
    for b, t in enumerate(tasks):
        rec = eb.rec[b, :N]
        ini[b] = max(abs(t.q0_deg[j] - t.setpoint_deg[j]) for j in (0, 1))
        if div[b] or not np.all(np.isfinite(rec)):
            div[b] = True
            continue
        rat[b] = region_ratio(rec, t.setpoint_deg, reg)
        ins[b] = bool(rat[b] <= 1.0)
        fin[b] = float(np.max(np.abs(rec[-1, REC_REF] - rec[-1, REC_Q])))
    return CellAttack(tasks=tasks, initial_error=ini, final_error=fin, inside=ins, max_ratio=rat, diverged=div)


__all__ = ["CellAttack", "HoldTask", "attack_cell", "hold_tasks"]
