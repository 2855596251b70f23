"""``scara identify``: fit an arm file to voltage-to-angle logs (nonlinear least squares on the full model).

Each LOG.csv has a header naming at least t, v1, v2, q1, q2 (s, V, V, deg, deg; any order, other columns
ignored and named), the time strictly increasing (dropped rows bridged: their voltages are estimated):
what ``scara simulate --out`` writes, or a real arm's log. The fit starts from a linear least-squares first
stage, the thesis' identification and ``--start``; it scans the loop delay (or takes ``--delay``), estimates
joint 2's encoder offset and each log's initial speeds (and, with ``--friction coulomb``, each joint's Coulomb
friction), prints each identified quantity with its 95 % interval
and the residual, and writes ARM.json (and the measured/fitted figure with ``--plot``). ``--validate`` predicts
logs the fit did not see and prints (``--validate-plot``: plots) the prediction error.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from scara_gym.params import FRICTION_MODELS, MAX_DELAY_TICKS
from scara_gym.tuning.commands.common import (
    add_plot_argument,
    arm_parent,
    command_doc,
    int_in,
    out_parent,
    substeps_int,
)

HELP = "identify an arm from logs (t, v1, v2, q1, q2) and write an arm file"

LOG_WHAT = "a CSV log with columns t, v1, v2, q1, q2 (s, V, V, deg, deg)"
"""What a ``--log`` / ``--validate`` file must be, as the messages say it."""


@command_doc("The shared option groups of ``scara identify`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        out_parent("file", "the identified arm file (JSON)", required=True, metavar="ARM.json"),
        arm_parent("base arm: the geometry (l1, l2, a1, a2), m1 and K_M1 the fit keeps (default the thesis arm)"),
    ]


@command_doc("Add the ``scara identify`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--log",
        action="append",
        type=Path,
        required=True,
        metavar="LOG.csv",
        help="a log with columns t, v1, v2, q1, q2 (s, V, V, deg, deg); repeat for several experiments",
    )
    add_plot_argument(p, "the measured and fitted responses", metavar="FIT.png")
    p.add_argument(
        "--substeps",
        type=substeps_int,
        default=1,
        help="RK4 substeps per log period when replaying the voltages (default 1, as `scara simulate`)",
    )
    p.add_argument(
        "--start",
        type=Path,
        metavar="ARM.json",
        help="an arm file to start the fit from as well (your own guess; the first stage's and the thesis' "
        "starts are always tried, the lowest-cost physical answer kept)",
    )
    p.add_argument(
        "--delay",
        type=int_in(0, MAX_DELAY_TICKS),
        default=None,
        metavar="N",
        help=f"the loop delay in sampling periods, 0 to {MAX_DELAY_TICKS} (default: estimated by scanning)",
    )
    p.add_argument(
        "--friction",
        choices=FRICTION_MODELS,
        default="none",
        help="'coulomb': fit each joint's Coulomb friction too (Fc1/K1, Fc2/K2 with their 95 %% intervals, written "
        "to the arm file as fc1, fc2); default 'none': viscous damping only",
    )
    p.add_argument(
        "--validate",
        action="append",
        type=Path,
        default=[],
        metavar="LOG2.csv",
        help="a log the fit does not see: print the identified model's prediction error on it (repeatable)",
    )
    p.add_argument(
        "--validate-plot",
        type=Path,
        metavar="PRED.png",
        help="write the measured and predicted responses of the --validate logs",
    )


def _check_inputs(args: argparse.Namespace) -> list[tuple[str, Path]]:
    """The input files, each given once (resolved paths) and each a regular file of a bounded size (a device, a
    fifo or a huge file is refused before a byte is read); UsageError naming the one that is not."""
    from scara_gym.errors import ParameterError, UsageError
    from scara_gym.files import check_input

    inputs = [("--log", path) for path in args.log] + [("--validate", path) for path in args.validate]
    seen: dict[Path, str] = {}
    for flag, path in inputs:
        key = path.resolve()
        if key in seen:
            raise UsageError(
                f"{flag} {path} is given twice (also as {seen[key]}): give each log once (a log fitted twice "
                "narrows the intervals; a fitted log is no validation)"
            )
        seen[key] = flag
        try:
            check_input(path, flag)
        except ParameterError as exc:
            raise UsageError(str(exc)) from None
    if args.validate_plot and not args.validate:
        raise UsageError("--validate-plot needs --validate LOG2.csv (the logs to predict)")
    return inputs


def _check_outputs(args: argparse.Namespace, inputs: list[tuple[str, Path]]) -> None:
    """The outputs, checked before any work: none is an input or another output, each writable."""
    from scara_gym.tuning.io import check_output_file, figure_suffixes

    check_output_file("--out", args.out, inputs=inputs)
    if args.plot:
        check_output_file("--plot", args.plot, inputs=[*inputs, ("--out", args.out)], suffixes=figure_suffixes())
    if args.validate_plot:
        check_output_file(
            "--validate-plot",
            args.validate_plot,
            inputs=[*inputs, ("--out", args.out), ("--plot", args.plot)],
            suffixes=figure_suffixes(),
        )


def _print(result: Any, logs: list[Any], predictions: list[Any]) -> None:
    """The columns not used, the fit's table and each validation log's prediction error."""
    for log in logs:
        if log.ignored:
            print(f"note: {log.name}: column(s) {', '.join(log.ignored)} not used (the fit reads t, v1, v2, q1, q2)")
    print(result.table())
    for prediction in predictions:
        print(prediction.line())


@command_doc("Run ``scara identify``.")
def run(args: argparse.Namespace) -> int:
    from scara_gym.errors import ParameterError, UsageError
    from scara_gym.tuning.io import read_json_object, read_text, save_figure

    inputs = _check_inputs(args)
    if args.arm_file is not None:
        inputs.append(("--arm", args.arm_file))
    if args.start is not None:
        inputs.append(("--start", args.start))
    _check_outputs(args, inputs)

    from scara_gym.armfile import arm_from_dict, arm_to_dict, save_arm
    from scara_gym.identify import (
        MAX_LOG_BYTES,
        identify,
        parse_log,
        plot_fit,
        plot_validation,
        predict,
        theta_of,
    )
    from scara_gym.params import THESIS_ARM

    start = None
    if args.start is not None:
        try:
            start = theta_of(arm_from_dict(read_json_object("--start", args.start, "an arm JSON file")))
        except ParameterError as exc:
            raise UsageError(f"--start {args.start}: {exc}") from None
    try:
        logs = [parse_log(read_text("--log", p, LOG_WHAT, max_bytes=MAX_LOG_BYTES), str(p)) for p in args.log]
        checks = [
            parse_log(read_text("--validate", p, LOG_WHAT, max_bytes=MAX_LOG_BYTES), str(p)) for p in args.validate
        ]
        result = identify(
            logs,
            base=args.arm or THESIS_ARM,
            start=start,
            substeps=args.substeps,
            delay=args.delay,
            friction=args.friction,
        )
        predictions = [predict(result, log) for log in checks]
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
    _print(result, [*logs, *checks], predictions)
    arm_to_dict(result.arm)  # validates before anything is written
    meta: dict[str, object] = {"identified": result.as_dict()}
    if predictions:
        meta["validated"] = {p.log.name: {"rms_deg": list(p.rms_deg), "max_deg": list(p.max_deg)} for p in predictions}
    save_arm(args.out, result.arm, meta=meta, loop=result.loop)
    print(f"wrote {args.out}")
    if args.plot:
        save_figure(plot_fit(result), args.plot)
        print(f"wrote {args.plot}")
    if args.validate_plot:
        save_figure(plot_validation(predictions), args.validate_plot)
        print(f"wrote {args.validate_plot}")
    return 0


__all__ = ["HELP", "LOG_WHAT", "add_arguments", "parents", "run"]
