"""``scara rl export``: a trained policy as an ONNX file, checked with onnxruntime against torch first.

The graph takes raw observations (float32, shape (batch, obs_dim), as the env emits them; the run's
VecNormalize statistics are built in) and returns the deterministic action ``scara rl eval`` uses (PPO: the
clipped mean; SAC/TD3: the squashed actor output mapped to the action space). See docs/export.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from scara_gym.tuning.commands.common import command_doc, count_int, debug_parent, seed_parent


def add_parser(rl_sub: Any) -> None:
    """Add the ``export`` action to the subparsers of ``scara rl``.

    Parameters
    ----------
    rl_sub : argparse subparsers action
        The subparsers of ``scara rl``.
    """
    from scara_gym.tuning.rl import defaults as d

    x = rl_sub.add_parser(
        "export",
        help="export a trained agent's policy to ONNX (checked with onnxruntime)",
        description="Write the deterministic actor of a trained agent as ONNX; the file is written only "
        "after onnxruntime reproduces torch on held-out observations.",
        parents=[
            debug_parent(),
            seed_parent(d.HELD_OUT_SEED, f"seed of the held-out check observations (default {d.HELD_OUT_SEED})"),
        ],
    )
    x.add_argument(
        "--model",
        type=Path,
        required=True,
        metavar="DIR",
        help="run folder of `scara rl train` (or a model/checkpoint folder)",
    )
    x.add_argument("--out", type=Path, required=True, metavar="FILE.onnx", help="the ONNX file to write")
    x.add_argument(
        "--observations",
        type=count_int,
        default=256,
        metavar="N",
        help="held-out observations of the agent's env to check the export on (default 256)",
    )
    x.add_argument("--json", action="store_true", help="print the summary as JSON")
    x.set_defaults(func=run_export)


@command_doc("Check the paths, load, export, verify, write.")
def run_export(args: argparse.Namespace) -> int:
    from scara_gym.tuning.io import check_output_file
    from scara_gym.tuning.rl.agent import resolve_model_dir

    model_dir = resolve_model_dir(args.model)
    check_output_file(
        "--out",
        args.out,
        suffixes=("onnx",),
        inputs=[("--model", args.model), ("--model", model_dir), ("--model", model_dir / "model.zip")],
    )
    from scara_gym.tuning.rl.export import EXPORT_TOL, INPUT_NAME, ExportCheckError, export_onnx

    try:
        r = export_onnx(args.model, args.out, observations=args.observations, seed=args.seed)
    except ExportCheckError as exc:
        sys.stderr.write(f"scara rl export: {exc}\n")
        return 1
    if args.json:
        print(json.dumps(r.summary()))
        return 0
    print(
        f"wrote {r.path}: {r.algo} policy of {r.env_id}, obs ({r.obs_dim},) -> action ({r.action_dim},), "
        f"input '{INPUT_NAME}' float32 [batch, {r.obs_dim}]"
    )
    print(
        f"checked on {r.observations} held-out observations (seed {r.seed}): max |onnxruntime - torch| = "
        f"{r.max_abs_torch:.3g}, max |onnxruntime - Agent.act| = {r.max_abs_predict:.3g} (tolerance {EXPORT_TOL:g})"
    )
    return 0


__all__ = ["add_parser", "run_export"]
