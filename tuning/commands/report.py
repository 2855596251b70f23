"""``scara report``: table, figures, JSON and best-constants preset of a ``scara tune`` study."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scara_gym.tuning.commands.common import command_doc, force_parent, out_parent, storage_parent, study_name

HELP = "report a tuning study: comparison table, figures, JSON, preset file"
DEFAULT_STUDY = "scara-fuzzy"
"""The study reported when --study-name is not given (the default study of ``scara tune``)."""


@command_doc("The shared option groups of ``scara report`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        storage_parent(f"study to report (default {DEFAULT_STUDY})"),
        out_parent("dir", "output folder (default report-<study-name>)"),
        force_parent(),
    ]


@command_doc("Add the ``scara report`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--versus",
        action="append",
        default=[],
        metavar="STUDY",
        type=study_name,
        help="add the best constants of another study of the same storage (e.g. scara-ipd); repeatable",
    )
    p.add_argument("--no-empirical", action="store_true", help="skip the empirical re-check of tuned constants")


@command_doc("Run ``scara report``.")
def run(args: argparse.Namespace) -> int:
    import warnings

    import matplotlib
    import optuna

    from scara_gym.tuning.commands.common import check_storage_file
    from scara_gym.tuning.io import check_output_dir, check_within
    from scara_gym.tuning.study import check_storage, load_study, open_storage, parse_storage, storage_errors

    matplotlib.use("Agg")  # a command-line run writes PNG files; it never opens windows
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    spec = parse_storage(args.storage)
    check_storage(spec, create=False)
    check_storage_file(spec)
    name = args.study_name or DEFAULT_STUDY
    out = args.out or check_within("--study-name", Path("."), Path(f"report-{name}"))
    check_output_dir("--out", out, force=args.force, inputs=[("--storage", spec.path)])
    with storage_errors(spec):
        storage = open_storage(spec, heartbeat_interval=None)
        study = load_study(storage, name)
        versus = [load_study(storage, v) for v in args.versus]

    from scara_gym.tuning.io import undo_on_failure
    from scara_gym.tuning.report import write_report

    with storage_errors(spec), undo_on_failure(out):  # a failed report leaves no folder or partial files
        rep = write_report(study, out, versus=versus, empirical=not args.no_empirical, storage_display=spec.display)
    print(rep["table"])
    cert = rep["report"]["certified"]
    if cert is not None:
        from scara_gym.tuning.certified import CertifiedTuning

        sys.stderr.write(f"scara report: {CertifiedTuning.from_dict(cert).describe()}\n")
    if not rep["feasible"]:
        sys.stderr.write(
            f"scara report: study {name!r} has no feasible trial (every complete trial violates a constraint or "
            f"diverged); the table shows the least infeasible one; no best_preset.json written; wrote {out}/ "
            "(report.json, table.txt, figures)\n"
        )
        return 0
    sys.stderr.write(f"scara report: wrote {out}/ (report.json, table.txt, best_preset.json, figures)\n")
    return 0


__all__ = ["DEFAULT_STUDY", "HELP", "add_arguments", "parents", "run"]
