"""``scara reproduce``: the twelve simulations of thesis section 5.3 as figures and a metrics table."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from scara_gym.tuning.commands.common import add_plant_argument, arm_parent, command_doc, force_parent, out_parent

HELP = "reproduce thesis figures 5.4-5.9 and their metrics table"


@command_doc("The shared option groups of ``scara reproduce`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        out_parent(
            "dir",
            "folder for fig5_4.png ... fig5_9.png, metrics.json and metrics.md (default thesis_figures)",
            default=Path("thesis_figures"),
        ),
        force_parent(),
        arm_parent(),
    ]


@command_doc("Add the ``scara reproduce`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plant_argument(p)  # checked in run() by the envs' own option definitions (check_task)
    p.add_argument("--json", action="store_true", help="print the table as JSON instead of Markdown")


@command_doc("Run ``scara reproduce``.")
def run(args: argparse.Namespace) -> int:
    from scara_gym.tuning.commands.common import check_task
    from scara_gym.tuning.io import check_output_dir, mark_run_dir

    check_task(plant=args.plant)
    check_output_dir("--out", args.out, force=args.force)

    from scara_gym.baselines.reproduce import reproduce
    from scara_gym.tuning.io import save_figure, undo_on_failure, write_json_atomic, write_text_atomic

    with undo_on_failure(args.out):  # a failed run leaves no folder, marker or partial figures
        out = mark_run_dir(args.out, "reproduce")
        kw = {} if args.arm is None else {"arm": args.arm}  # the arm file's payload is replaced by each task's
        rep = reproduce(out, plant=args.plant, save=save_figure, **kw)
        for (name, ctrl), res in rep.results.items():
            res.check_finite(f"{name} with the {ctrl}")
        write_json_atomic(out / "metrics.json", rep.rows())
        write_text_atomic(out / "metrics.md", rep.markdown() + "\n")
    print(json.dumps(rep.rows(), indent=2) if args.json else rep.markdown())
    if not args.json:
        print(f"\nfigures: {', '.join(str(p) for p in rep.figures)}")
    return 0


__all__ = ["HELP", "add_arguments", "parents", "run"]
