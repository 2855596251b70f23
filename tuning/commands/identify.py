"""``scara identify``: fit an arm file to voltage-to-angle logs (nonlinear least squares on the full model).

Each LOG.csv has a header naming at least t, v1, v2, q1, q2 (s, V, V, deg, deg; any order, other columns
ignored), on a uniform time grid, the arm at rest at the first row: what ``scara simulate --out`` writes.
The fit starts from the thesis' identification; it prints each identified quantity with its 95 % interval
and the residual, and writes ARM.json (and the measured/fitted figure with ``--plot``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scara_gym.tuning.commands.common import arm_parent, out_parent, substeps_int

HELP = "identify an arm from logs (t, v1, v2, q1, q2) and write an arm file"


def parents() -> list[argparse.ArgumentParser]:
    return [
        out_parent("file", "the identified arm file (JSON)", required=True, metavar="ARM.json"),
        arm_parent("base arm: the geometry (l1, l2, a1, a2), m1 and K_M1 the fit keeps (default the thesis arm)"),
    ]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--log",
        action="append",
        type=Path,
        required=True,
        metavar="LOG.csv",
        help="a log with columns t, v1, v2, q1, q2 (s, V, V, deg, deg); repeat for several experiments",
    )
    p.add_argument("--plot", type=Path, metavar="FIT.png", help="write the measured and fitted responses")
    p.add_argument(
        "--substeps",
        type=substeps_int,
        default=1,
        help="RK4 substeps per log period when replaying the voltages (default 1, as `scara simulate`)",
    )


def run(args: argparse.Namespace) -> int:
    from scara_gym.errors import ParameterError, UsageError
    from scara_gym.files import check_input
    from scara_gym.tuning.io import check_output_file, figure_suffixes

    for path in args.log:  # a device, a fifo or a huge file: refused before a byte is read
        try:
            check_input(path, "--log")
        except ParameterError as exc:
            raise UsageError(str(exc)) from None
    inputs = [("--log", path) for path in args.log]
    if args.arm_file is not None:
        inputs.append(("--arm", args.arm_file))
    check_output_file("--out", args.out, inputs=inputs)
    if args.plot:
        check_output_file("--plot", args.plot, inputs=[*inputs, ("--out", args.out)], suffixes=figure_suffixes())

    from scara_gym.armfile import arm_to_dict, save_arm
    from scara_gym.identify import identify, plot_fit, read_log
    from scara_gym.params import THESIS_ARM

    try:
        logs = [read_log(path) for path in args.log]
        result = identify(logs, base=args.arm or THESIS_ARM, substeps=args.substeps)
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
    print(result.table())
    arm_to_dict(result.arm)  # validates before anything is written
    save_arm(args.out, result.arm, meta={"identified": result.as_dict()})
    print(f"wrote {args.out}")
    if args.plot:
        from scara_gym.tuning.io import save_figure

        save_figure(plot_fit(result), args.plot)
        print(f"wrote {args.plot}")
    return 0


__all__ = ["HELP", "add_arguments", "parents", "run"]
