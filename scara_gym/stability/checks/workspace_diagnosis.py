"""Why a cell of the workspace cover failed at the minimum size (:mod:`scara_gym.stability.setpoint.workspace`): the
loop linearised at the holds of the cell's corners and centre, and nonlinear simulations of its holds
(:mod:`scara_gym.stability.checks.workspace_attack`). Evidence that a failure is real, or that none was found; not
part of the proof."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from scara_gym.params import THESIS_ARM, ArmParams
from scara_gym.stability.checks.workspace_attack import attack_cell, hold_tasks
from scara_gym.stability.setpoint.cells import DEFAULT_Q0_MAX_DEG, Cell

if TYPE_CHECKING:
    from scara_gym.controllers import JointLaw


DIAGNOSIS_HOLDS = 24
"""Holds :func:`diagnose_cell` simulates in a failed cell (its 8 corners with both signs of offset, then seeded)."""
DIAGNOSIS_HORIZON_S = 10.0
"""How long each of them is simulated [s] (the slowest certified mode's time constant is 3-5 s)."""
UNSTABLE_RADIUS = 1.0 + 1e-9
"""A linearisation whose spectral radius exceeds this is unstable beyond the eigensolver's error."""


def diagnose_cell(
    laws: tuple[JointLaw, JointLaw], cell: Cell, q0_max_deg: float = DEFAULT_Q0_MAX_DEG, arm: ArmParams = THESIS_ARM
) -> dict[str, Any]:
    """Why a cell at the minimum size is not certified: evidence that the failure is real, or that none was found.

    The loop is linearised at rest at the holds of the cell's 8 corners and its centre (the exact local verdict,
    :func:`scara_gym.stability.circle.certificate.local_stability` with the linearised arm at that q2 and payload), and
    :data:`DIAGNOSIS_HOLDS` holds of the cell are simulated on the nonlinear arm for :data:`DIAGNOSIS_HORIZON_S`
    (:func:`scara_gym.stability.checks.workspace_attack.attack_cell`).

    Parameters
    ----------
    laws, cell, q0_max_deg
        As :func:`scara_gym.stability.setpoint.workspace.spread`.
    arm : ArmParams
        The arm (its own payload ignored).

    Returns
    -------
    dict
        ``kind``: 'unstable linearisation' (a hold of the cell is locally unstable: no certificate can exist),
        'simulated hold diverges' (one of the simulated holds diverged or grew), or 'no counterexample' (every
        linearisation is stable and every simulated hold stayed bounded: the SDP found no proof, which does not
        show that none exists); ``max_spectral_radius`` and the hold ``at`` which it occurs (q1, q2 [deg], payload
        [kg]); ``holds_simulated``, ``holds_diverged``, ``holds_grew`` (final error above the initial one);
        ``worst_final_error_deg``; ``horizon_s``.
    """
    from scara_gym.stability.circle.certificate import local_stability
    from scara_gym.stability.setpoint.certify import REGION_CAP

    (a0, a1), (b0, b1), (m0, m1) = cell.bounds
    points = [(a, b, m) for a in (a0, a1) for b in (b0, b1) for m in (m0, m1)]
    points.append((0.5 * (a0 + a1), 0.5 * (b0 + b1), 0.5 * (m0 + m1)))
    worst, at = -math.inf, points[0]
    for q1, q2, m in points:
        r = local_stability(laws, (q1, q2), "linear", payload=m, arm=arm.with_payload(0.0)).spectral_radius
        if r > worst:
            worst, at = float(r), (q1, q2, m)
    tasks = hold_tasks(cell, DIAGNOSIS_HOLDS, seed=0, q0_max_deg=max(q0_max_deg, 1e-6))
    with np.errstate(all="ignore"):  # a diverging hold overflows: that is its verdict, not a warning
        res = attack_cell(laws, tasks, REGION_CAP, horizon=DIAGNOSIS_HORIZON_S)
    fin = np.where(res.diverged, np.inf, res.final_error)
    grew = ~res.diverged & (res.final_error > res.initial_error)
    if worst > UNSTABLE_RADIUS:
        kind = "unstable linearisation"
    elif bool(res.diverged.any() or grew.any()):
        kind = "simulated hold diverges"
    else:
        kind = "no counterexample"
    return {
        "kind": kind,
        "max_spectral_radius": worst,
        "at": {"q1_deg": at[0], "q2_deg": at[1], "payload_kg": at[2]},
        "holds_simulated": len(tasks),
        "holds_diverged": int(res.diverged.sum()),
        "holds_grew": int(grew.sum()),
        "worst_final_error_deg": float(np.max(fin)) if np.all(np.isfinite(fin)) else None,
        "horizon_s": DIAGNOSIS_HORIZON_S,
    }


def evidence_reason(evidence: dict[str, Any], reason: str) -> str:
    """The reason of a cell that failed at the minimum size, with its :func:`diagnose_cell` evidence in words.

    Parameters
    ----------
    evidence : dict
        :func:`diagnose_cell`'s evidence on the cell.
    reason : str
        The certificate's reason for not certifying it.

    Returns
    -------
    str
        'not stable: ...' for an unstable linearisation (its spectral radius and hold: set points [deg], payload
        [kg]) or a diverging simulated hold (the counts); otherwise ``reason`` with 'no counterexample' and the
        largest spectral radius.
    """
    at = evidence["at"]
    where = f"({at['q1_deg']:g}, {at['q2_deg']:g}) deg, {at['payload_kg']:g} kg"
    if evidence["kind"] == "unstable linearisation":
        r = evidence["max_spectral_radius"]
        return f"not stable: the loop linearised at the hold {where} has spectral radius {r:.6f} > 1"
    if evidence["kind"] == "simulated hold diverges":
        return (
            f"not stable: {evidence['holds_diverged']} of {evidence['holds_simulated']} simulated holds diverged and "
            f"{evidence['holds_grew']} ended farther from their set point than they started"
        )
    return (
        f"{reason} (no counterexample: linearisations stable, largest spectral radius "
        f"{evidence['max_spectral_radius']:.6f} at {where}; {evidence['holds_simulated']} simulated holds bounded)"
    )


__all__ = ["DIAGNOSIS_HOLDS", "DIAGNOSIS_HORIZON_S", "UNSTABLE_RADIUS", "diagnose_cell", "evidence_reason"]
