"""``scara simulate``: one closed-loop episode of the I-PD or fuzzy I-PD on the thesis arm."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from scara_gym.tuning.commands.common import (
    add_plot_argument,
    arm_parent,
    command_doc,
    nonnegative_float,
    out_parent,
    plant_parent,
    positive_float,
    seed_parent,
)

HELP = "simulate one closed-loop episode (thesis cubic 0-90 deg)"
CONTROLLER_PRESETS = {"ipd": "cdm-ipd", "fuzzy": "thesis"}
"""--controller -> the preset it runs."""


@command_doc("The shared option groups of ``scara simulate`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        seed_parent(0, "seed of the measurement noise (default 0)"),
        out_parent("file", "write t,ref,q1,q2,v1,v2 (s, deg, deg, deg, V, V)", metavar="OUT.csv"),
        plant_parent(),
        arm_parent(),
    ]


@command_doc("Add the ``scara simulate`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    # --joints and --plant are checked in run() by the envs' own option definitions (check_task): naming the
    # choices here would import the kernel (numba) to print --help
    p.add_argument(
        "--controller",
        choices=sorted(CONTROLLER_PRESETS),
        default=None,
        help="ipd: the CDM I-PD baseline; fuzzy: the thesis fuzzy I-PD (default)",
    )
    p.add_argument(
        "--preset",
        metavar="NAME|FILE.json",
        help="controller preset (instead of --controller; not with it): "
        "'thesis', 'cdm-ipd' or a preset file written by `scara report`",
    )
    p.add_argument("--joints", default="both", metavar="1|2|both", help="controlled joints (default both)")
    p.add_argument(
        "--horizon",
        type=positive_float,
        default=2.0,
        metavar="S",
        help="episode length [s] (default 2; the envs' range)",
    )
    p.add_argument("--noise", type=nonnegative_float, default=0.0, metavar="DEG", help="measurement noise std [deg]")
    p.add_argument("--quantise", action="store_true", help="quantise angles to the encoders' resolution")
    add_plot_argument(p, "the response/error/control figure")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")


def controller_name(args: argparse.Namespace) -> str:
    """What the figure and the output call the controller.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``--preset``, ``--controller``).

    Returns
    -------
    str
        The thesis' name of the controller, or ``"preset <file stem>"``.
    """
    names = {"thesis": "thesis fuzzy I-PD", "cdm-ipd": "CDM I-PD"}
    preset = args.preset or CONTROLLER_PRESETS[args.controller or "fuzzy"]
    return names.get(preset, f"preset {Path(preset).stem}")


def _preset(args: argparse.Namespace) -> str:
    """The preset name or file of --controller or --preset; UsageError for both (they would disagree silently)."""
    from scara_gym.errors import UsageError

    if args.controller is not None and args.preset is not None:
        raise UsageError(
            f"--controller {args.controller} and --preset {args.preset} both name the controller; give one "
            "(a preset file holds its own kind)"
        )
    return args.preset or CONTROLLER_PRESETS[args.controller or "fuzzy"]


@command_doc("Run ``scara simulate``.")
def run(args: argparse.Namespace) -> int:
    from scara_gym.tuning.commands.common import check_task, task_arm
    from scara_gym.tuning.io import check_output_file, figure_suffixes, read_json_object

    preset = _preset(args)
    arm = task_arm(args)  # --arm with --payload, given once
    task = {
        "joints": args.joints,
        "payload": arm.payload,
        "horizon": args.horizon,
        "plant": args.plant,
        "substeps": args.substeps,
        "noise_std_deg": args.noise,
        "quantise": args.quantise,
    }
    check_task(**task)  # the envs' ranges, before any work
    preset_path = None
    if preset not in CONTROLLER_PRESETS.values():
        preset_path = Path(preset)
        read_json_object("--preset", preset_path, "a preset JSON file")  # binary, non-UTF-8, a list: one line
    inputs = [("--preset", preset_path)]
    if args.out:
        check_output_file("--out", args.out, inputs=inputs)
    if args.plot:
        check_output_file("--plot", args.plot, inputs=[*inputs, ("--out", args.out)], suffixes=figure_suffixes())

    import numpy as np

    from scara_gym.kernel import Scenario, simulate
    from scara_gym.metrics import CANONICAL_METRICS
    from scara_gym.tuning.commands.common import load_preset

    laws = load_preset(preset)
    scenario = Scenario(**task, arm=arm, seed=args.seed)
    res = simulate(laws, scenario).check_finite(f"the {controller_name(args)} episode")
    if args.out:
        from scara_gym.tuning.io import write_csv_atomic

        write_csv_atomic(
            args.out, ["t", "ref", "q1", "q2", "v1", "v2"], np.column_stack([res.t, res.ref[:, 0], res.q, res.v])
        )
    if args.plot:
        from scara_gym.plotting import plot_responses, scenario_title
        from scara_gym.tuning.io import save_figure

        name = controller_name(args)
        save_figure(plot_responses({name: res}, title=f"{name}: {scenario_title(scenario)}"), args.plot)
    metrics = {j: {k: m[k] for k in CANONICAL_METRICS} for j, m in res.metrics.items()}
    if args.json:
        print(json.dumps(metrics if not res.diverged else {**metrics, "diverged_at_s": res.diverged_at}))
    else:
        for j, m in metrics.items():
            print(f"{j}: " + ", ".join(f"{k}={v:.6g}" for k, v in m.items()))
        if res.diverged:
            print(f"diverged at t = {res.diverged_at:.3f} s")
    return 0


__all__ = ["CONTROLLER_PRESETS", "HELP", "add_arguments", "controller_name", "parents", "run"]
