"""``scara replay``: drive the arm model open loop with a voltage file and write the joint trajectory.

IN.csv: header with columns t, v1, v2 (s, V; within the amplifier's +-8 V) on a uniform time grid; each voltage
holds until the next t (the last one for one more period). OUT.csv: t, q1, q2, dq1, dq2 (s, deg, deg, deg/s,
deg/s), one row per input time plus the final state, starting at rest at zero. Nothing is written unless the
input is valid.
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path
from typing import TYPE_CHECKING

from scara_gym.errors import UsageError
from scara_gym.tuning.commands.common import arm_parent, command_doc, out_parent, plant_parent

if TYPE_CHECKING:
    import numpy as np

HELP = "replay a voltage file through the arm model (open loop)"


@command_doc("The shared option groups of ``scara replay`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        out_parent("file", "columns t,q1,q2,dq1,dq2", required=True, metavar="OUT.csv"),
        plant_parent(),
        arm_parent(),
    ]


@command_doc("Add the ``scara replay`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--voltages", required=True, type=Path, metavar="IN.csv", help="columns t,v1,v2 (s, V)")


def _check_voltage_range(path: Path, table: np.ndarray) -> None:
    """UsageError naming the first voltage outside the amplifier's range (columns t, v1, v2 of ``table``)."""
    import numpy as np

    from scara_gym.params import V_SAT

    over = np.argwhere(np.abs(table[:, 1:]) > V_SAT)
    if over.size:
        line, col = over[0]
        raise UsageError(
            f"{path}: line {line + 2}: {('v1', 'v2')[col]} = {table[line, col + 1]:g} V is outside the amplifier's "
            f"range [-{V_SAT:g}, {V_SAT:g}] V (the D/A output saturates there)"
        )


def read_voltages(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Parse and validate the ``--voltages`` file.

    Parameters
    ----------
    path : Path
        IN.csv, columns t, v1, v2 [s, V, V].

    Returns
    -------
    t : ndarray
        (N,) [s].
    v : ndarray
        (N, 2) [V].

    Raises
    ------
    UsageError
        Naming the problem.
    """
    import numpy as np

    from scara_gym.tuning.io import read_text

    text = read_text("--voltages", path, "a CSV file with columns t,v1,v2")
    rows = list(csv.reader(io.StringIO(text, newline="")))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise UsageError(f"{path}: empty file (expected a header t,v1,v2 and data rows)")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in ("t", "v1", "v2") if c not in header]
    if missing:
        raise UsageError(f"{path}: missing column(s) {', '.join(missing)} (header must have t,v1,v2)")
    idx = [header.index(c) for c in ("t", "v1", "v2")]
    data = rows[1:]
    if not data:
        raise UsageError(f"{path}: no data rows after the header")
    out = np.empty((len(data), 3))
    for i, r in enumerate(data, start=2):
        try:
            out[i - 2] = [float(r[k]) for k in idx]
        except (ValueError, IndexError):
            raise UsageError(f"{path}: line {i}: expected numbers in columns t,v1,v2, got {r!r}") from None
    bad = np.argwhere(~np.isfinite(out))
    if bad.size:
        line, col = bad[0]
        raise UsageError(f"{path}: line {line + 2}: column {('t', 'v1', 'v2')[col]} is not a finite number")
    _check_voltage_range(path, out)
    t = out[:, 0]
    if t.size >= 2:
        dt = np.diff(t)
        if np.any(dt <= 0):
            raise UsageError(f"{path}: t must increase strictly (line {int(np.argmax(dt <= 0)) + 3})")
        if np.max(np.abs(dt - dt[0])) > 1e-6 * dt[0]:
            raise UsageError(
                f"{path}: t is not on a uniform grid (step {dt[0]:g} s, line "
                f"{int(np.argmax(np.abs(dt - dt[0]) > 1e-6 * dt[0])) + 3} differs)"
            )
    else:
        raise UsageError(f"{path}: need at least two rows to define the time step")
    return t, out[:, 1:]


@command_doc("Run ``scara replay``.")
def run(args: argparse.Namespace) -> int:
    from scara_gym.tuning.commands.common import check_task, task_arm
    from scara_gym.tuning.io import check_output_file

    arm = task_arm(args)  # --arm with --payload, given once
    check_task(payload=arm.payload, plant=args.plant, substeps=args.substeps)
    check_output_file("--out", args.out, inputs=[("--voltages", args.voltages)])
    t, v = read_voltages(args.voltages)

    import numpy as np

    from scara_gym.dynamics import plant_code, simulate_open_loop
    from scara_gym.params import DEG
    from scara_gym.tuning.io import write_csv_atomic

    dt = float(t[1] - t[0])
    x = simulate_open_loop(
        np.zeros(4), np.ascontiguousarray(v), dt, args.substeps, arm.packed(), plant_code(args.plant)
    )
    tt = np.append(t, t[-1] + dt)
    table = np.column_stack([tt, x / DEG])
    bad = np.flatnonzero(~np.isfinite(table).all(axis=1))
    if bad.size:  # a model that leaves the float range: nothing is written
        raise UsageError(
            f"--voltages {args.voltages}: the arm model left the float range at t = {tt[bad[0]]:g} s "
            f"(step {dt:g} s too long for the plant; give a finer time grid or --substeps)"
        )
    write_csv_atomic(args.out, ["t", "q1", "q2", "dq1", "dq2"], table)
    return 0


__all__ = ["HELP", "add_arguments", "parents", "read_voltages", "run"]
