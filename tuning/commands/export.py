"""``scara export``: write a tuned controller (a preset) as standalone C99: one header and one source.

``--preset`` is a preset JSON file (``best_preset.json`` of ``scara report``, ``agent_preset.json`` of ``scara rl
eval``) or a named preset (thesis, cdm-ipd). The folder ``--out`` gets ``NAME.h`` and ``NAME.c``: a state
struct, ``NAME_init`` and the 1 ms tick ``NAME_tick`` (reference and measured angles [deg] in, voltages [V]
out) in double, float (``NAME_tick_f``) and/or Q16.16 fixed point (``NAME_tick_q``), using only the C
standard language (no library calls, no allocation), with ``NAME_init_at`` for a bumpless start at rest and a
guard that holds the last good angle on a non-finite or jumping measurement. ``--check`` compiles and measures
the code first and writes nothing (exit 1, one line) when a difference exceeds its bound. See docs/export.md
for the tick's contract, the bounds and the measured equivalence with the kernel.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from scara_gym.tuning.commands.common import command_doc, float_in, force_parent, out_parent, positive_float

HELP = "write a tuned controller (preset) as standalone C99 (.h and .c)"


@command_doc("The shared option groups of ``scara export`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        out_parent("dir", "output folder (new, empty, or written by scara; else --force)", required=True),
        force_parent(),
    ]


@command_doc("The ``export`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    from scara_gym.codegen import DEFAULT_MAX_JUMP_DEG, DEFAULT_NAME, DEFAULT_PRECISION, NAME_MAX, PRECISIONS
    from scara_gym.params import V_SAT, V_SAT_MAX

    p.add_argument(
        "--preset",
        required=True,
        metavar="PRESET",
        help="preset JSON file (best_preset.json of scara report) or a named preset: thesis, cdm-ipd",
    )
    p.add_argument(
        "--precision",
        default=DEFAULT_PRECISION,
        metavar="P",
        help=f"function sets to write: {', '.join(PRECISIONS)} (default {DEFAULT_PRECISION})",
    )
    p.add_argument(
        "--name",
        default=DEFAULT_NAME,
        metavar="PREFIX",
        help=f"prefix of the file names and C identifiers (a C identifier, at most {NAME_MAX} characters; "
        f"default {DEFAULT_NAME})",
    )
    p.add_argument(
        "--v-sat",
        type=float_in(0.0, V_SAT_MAX, lo_open=True),
        default=V_SAT,
        metavar="V",
        help=f"saturation of the voltages [V] in (0, {V_SAT_MAX:g}] (default {V_SAT:g}, the amplifiers' limit of "
        "the simulations)",
    )
    p.add_argument(
        "--max-jump",
        type=positive_float,
        default=DEFAULT_MAX_JUMP_DEG,
        metavar="DEG",
        help="the measurement guard: a measured angle that moved more than DEG per tick since the last good one "
        f"is held and flagged (default {DEFAULT_MAX_JUMP_DEG:g})",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="first compile the files with cc (-std=c99 -Wall -Wextra -Werror -pedantic -O2), print their "
        "measured difference from the simulator's law (random inputs, the six thesis scenarios) and its bound; "
        "a difference above its bound writes nothing and exits 1",
    )


@command_doc("Check everything, generate the text, then write the two files; 0 on success.")
def run(args: argparse.Namespace) -> int:
    import sys

    from scara_gym.codegen import check_name, check_precision, generate_c
    from scara_gym.errors import ParameterError, UsageError
    from scara_gym.presets import PRESETS
    from scara_gym.tuning.commands.common import load_preset
    from scara_gym.tuning.io import check_output_dir, mark_run_dir, undo_on_failure, write_text_atomic

    try:
        check_name(args.name)
    except ParameterError as exc:
        raise UsageError(f"--name: {exc}") from None
    try:
        check_precision(args.precision)
    except ParameterError as exc:
        raise UsageError(f"--precision: {exc}") from None
    if args.check:
        from scara_gym.tuning.export_check import find_cc

        if find_cc() is None:
            raise UsageError("--check needs a C compiler: cc is not on PATH (leave --check out to only write)")
    preset_path = None if args.preset in PRESETS else Path(args.preset)
    check_output_dir("--out", args.out, force=args.force, inputs=[("--preset", preset_path)])
    laws = load_preset(args.preset)
    origin = f"preset {args.preset}" if preset_path is None else f"preset file {preset_path.name}"
    code = generate_c(
        laws, name=args.name, precision=args.precision, v_sat=args.v_sat, max_jump=args.max_jump, origin=origin
    )
    if args.check:
        failed = _check(code, laws, args.v_sat, "fixed" in check_precision(args.precision))
        if failed:
            more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
            sys.stderr.write(
                f"scara export: --check failed: {failed[0]}{more}; the compiled code does not reproduce the "
                f"simulator's law, nothing written (bounds: docs/export.md)\n"
            )
            return 1
    with undo_on_failure(args.out):
        out = mark_run_dir(args.out, "export")
        for fname, text in code.files().items():
            write_text_atomic(out / fname, text)
    kind = "fuzzy I-PD" if "fuzzy_map" in code.header else "I-PD"
    sets = " and ".join(check_precision(args.precision))
    print(f"wrote {out / code.header_name} and {out / code.source_name} ({kind}, {sets})")
    if not args.check:
        sys.stderr.write(f"compile with: cc -std=c99 -O2 -c {out / code.source_name} (or add --check)\n")
    return 0


def _check(code: Any, laws: Any, v_sat: float, fixed: bool) -> list[str]:
    """Compile in a temporary folder, print the measured differences from the simulator's law with their bounds
    (and, with the fixed point, its range and headroom); returns the differences above their bounds."""
    import tempfile

    from scara_gym.tuning.export_check import CFLAGS, DEFAULT_SAMPLES, FIXED_RANGE, OPT, check_export, fixed_headroom

    with tempfile.TemporaryDirectory(prefix="scara-export-check-") as tmp:
        results = check_export(code, laws, tmp, v_sat=v_sat)
    print(
        f"compiled with cc {' '.join((*CFLAGS, *OPT))}; measured against the simulator's law "
        f"({DEFAULT_SAMPLES} random map inputs and joint steps, seed 0; the six thesis scenarios), each with "
        "its bound from the preset's gains (docs/export.md):"
    )
    head = ("map max|dF|/H", "bound", "tick max|dv| [V]", "bound", "closed loop max|dv| [V]", "bound")
    print(f"  {'precision':<10}" + "".join(f"{h:>{max(len(h) + 2, 10)}}" for h in head) + "  result")
    failed: list[str] = []
    for r in results:
        b = r.bounds
        cells = (
            "-" if r.map is None else f"{r.map:.3g}",
            "-" if b is None or b.map is None else f"{b.map:.3g}",
            f"{r.tick:.3g}",
            "-" if b is None else f"{b.tick:.3g}",
            f"{r.loop_max:.3g}",
            "-" if b is None else f"{b.loop_max:.3g}",
        )
        bad = r.exceeded()
        failed += bad
        row = "".join(f"{c:>{max(len(h) + 2, 10)}}" for c, h in zip(cells, head, strict=True))
        print(f"  {r.precision:<10}{row}  {'EXCEEDS' if bad else 'ok'}")
    if fixed:
        from scara_gym.baselines.scenarios import THESIS_SCENARIOS

        h = fixed_headroom(laws, THESIS_SCENARIOS)
        init = "any angle" if h.init_at_max_deg == float("inf") else f"|y0| < {h.init_at_max_deg:.4g} deg"
        print(
            f"fixed point Q16.16: range +-{FIXED_RANGE:g} (deg, V), step 2^-16; over the six thesis scenarios this "
            f"preset meets |y| <= {h.angle:.3g} deg, |e| <= {h.error:.3g} deg, |u_I| <= {h.u_i:.3g} V, "
            f"|u_PD| <= {h.u_pd:.3g} V: headroom {h.headroom:.3g}x; init_at fits for {init}"
        )
    return failed


__all__ = ["HELP", "add_arguments", "parents", "run"]
