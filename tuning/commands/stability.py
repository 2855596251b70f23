"""``scara stability``: the thesis' small-gain test next to the truth, a sound certificate, simulations.

Parses the options, calls :func:`scara_gym.stability.report.stability_report` for a preset (``thesis``,
``cdm-ipd`` or a preset JSON file) and prints its dict as text or JSON.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import TYPE_CHECKING, Any

from scara_gym.errors import UsageError
from scara_gym.tuning.commands.common import (
    add_payload_argument,
    arm_parent,
    command_doc,
    count_int,
    nonnegative_float,
    positive_float,
    seed_parent,
)

if TYPE_CHECKING:
    from scara_gym.controllers import JointLaw

HELP = "thesis small-gain test vs true norms, sound certificate, simulations"
TASK_FAMILIES = ("thesis-moves", "thesis-scenarios", "hold-offset", "home-moves")
"""The task certificate's families (the keys of :data:`scara_gym.stability.task.families.FAMILY_CELLS`, named here
so that the parser need not import the certificate; a test checks the two agree)."""
FAMILIES = ("thesis", "workspace-hold", *TASK_FAMILIES)
"""``--family``: the analysis above (thesis), the cell cover of every hold of the workspace, or the task
certificate of the thesis' moves over the payload range or of the six thesis scenarios at their payloads
(:mod:`scara_gym.stability.task`)."""
TASK_TIME_LIMIT_S = 1200.0
"""Default time limit of a task family [s] (``--time-limit``): the issue's 20 minutes."""


@command_doc("The shared option groups of ``scara stability`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [seed_parent(0, "seed of the randomised simulations (default 0)"), arm_parent()]


@command_doc("The ``stability`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--preset", default="thesis", metavar="thesis|cdm-ipd|FILE.json", help="controller preset (default thesis)"
    )
    p.add_argument(
        "--joint",
        type=int,
        choices=(1, 2),
        default=None,
        help="analyse one joint alone (the other unpowered); default both",
    )
    # the choices (stability.PLANT_KINDS) are checked in run(): importing the stability package takes a second
    p.add_argument(
        "--plant",
        default="linear",
        metavar="PLANT",
        help="plant of the certificate: linear (coupled linearisation) or decoupled (default linear)",
    )
    add_payload_argument(p, "payload of the certificate's plant")
    p.add_argument("--scenarios", type=count_int, default=16, help="randomised simulations (default 16)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    _add_workspace_arguments(p)


def _add_workspace_arguments(p: argparse.ArgumentParser) -> None:
    """``--family`` and the cell cover's budget (:func:`scara_gym.stability.setpoint.workspace.cover_workspace`)."""
    from scara_gym.stability.setpoint import cells as ws
    from scara_gym.stability.task.limits import DEFAULT_MAX_LEAVES

    p.add_argument(
        "--family",
        default="thesis",
        choices=FAMILIES,
        help="thesis (default): the tables, certificates and simulations; workspace-hold: one 'lpv' "
        "certificate per cell of (q1*, q2*, payload) over [0, 90]^2 deg x [0, 1] kg, cells split where "
        "they fail; thesis-moves: the task certificate (reach, then hold) of the thesis' moves (joint 1, joint 2, "
        "both; 0 -> 90 deg, payload [0, 1] kg, offsets up to --offset-deg, default 0.5 for this family); "
        "thesis-scenarios: the same for the six thesis scenarios at their payloads (0 and 0.8 kg); "
        "hold-offset: holds of every set point of [0, 90]^2 deg from offsets up to --offset-deg (default 20), "
        "payload [0, 1] kg; home-moves: the thesis cubic from rest at (0, 0) to every goal of [0, 90]^2 deg, "
        "payload [0, 1] kg",
    )
    g = p.add_argument_group("workspace-hold budget")
    g.add_argument(
        "--max-cells",
        type=count_int,
        default=None,
        help=f"certificates at most (default {ws.DEFAULT_MAX_CELLS}); with a task family: leaves per cell "
        f"(default {DEFAULT_MAX_LEAVES})",
    )
    for flag, default, what in (
        ("--min-q-deg", ws.DEFAULT_MIN_Q_DEG, "narrowest width of a cell in q1* [deg]"),
        ("--min-q2-deg", ws.DEFAULT_MIN_Q2_DEG, "narrowest width of a cell in q2* [deg]"),
        ("--min-payload-kg", ws.DEFAULT_MIN_PAYLOAD_KG, "narrowest payload width of a cell [kg]"),
    ):
        g.add_argument(flag, type=positive_float, default=default, help=f"{what} (default %(default)s)")
    g.add_argument(
        "--start-grid",
        type=_grid,
        default=(1, 1, 1),
        metavar="N1,N2,NM",
        help="cells the cover starts from along q1, q2 and the payload, powers of two (default 1,1,1: the whole box)",
    )
    g.add_argument(
        "--workers",
        type=count_int,
        default=None,
        metavar="N",
        help="processes certifying cells at once (default: one per core); the cover does not depend on it",
    )
    g.add_argument(
        "--time-limit",
        type=positive_float,
        default=None,
        metavar="S",
        help=f"no new certificate after S seconds (default: none; task families {TASK_TIME_LIMIT_S:g} s)",
    )
    g.add_argument(
        "--offset-deg",
        type=nonnegative_float,
        default=None,
        help=f"initial offset of each hold or task [deg] (default {ws.DEFAULT_Q0_MAX_DEG}; thesis-moves and "
        "thesis-scenarios 0.5, hold-offset 20, home-moves 0)",
    )


def _grid(text: str) -> tuple[int, int, int]:
    """``--start-grid``: three powers of two, comma-separated."""
    import argparse

    parts = text.split(",")
    ok = len(parts) == 3 and all(p.strip().isdigit() and 1 <= int(p) <= 64 for p in parts)
    vals = tuple(int(p) for p in parts) if ok else ()
    if not ok or any(v & (v - 1) for v in vals):
        raise argparse.ArgumentTypeError(f"must be three powers of two in [1, 64] as N1,N2,NM; got {text!r}")
    return vals  # type: ignore[return-value]


def _workspace(laws: tuple[JointLaw, JointLaw], args: argparse.Namespace) -> Any:
    """``--family workspace-hold``: the cover (a WorkspaceCover)."""
    import sys

    from scara_gym.params import THESIS_ARM
    from scara_gym.stability.setpoint.workspace import cover_workspace

    if args.joint is not None:
        raise UsageError("--joint: --family workspace-hold certifies both joints together; drop --joint")
    from scara_gym.stability.setpoint.cells import DEFAULT_MAX_CELLS, DEFAULT_Q0_MAX_DEG

    cover = cover_workspace(
        laws,
        q0_max_deg=DEFAULT_Q0_MAX_DEG if args.offset_deg is None else args.offset_deg,
        max_cells=DEFAULT_MAX_CELLS if args.max_cells is None else args.max_cells,
        min_q_deg=args.min_q_deg,
        min_q2_deg=args.min_q2_deg,
        min_payload_kg=args.min_payload_kg,
        time_limit_s=args.time_limit,
        progress=sys.stderr.isatty(),
        arm=THESIS_ARM if args.arm is None else args.arm,
        workers=args.workers,
        start_grid=args.start_grid,
    )
    return cover


def _print_workspace(cover: Any, res: dict[str, Any], args: argparse.Namespace) -> None:
    """The summary of a workspace cover (``res``: its JSON form): the verdict and one line per cell."""
    print(
        f"Workspace holds of preset {args.preset!r}: {'CERTIFIED' if res['certified'] else 'not certified'} "
        f"({res['n_certified']} of {res['n_cells']} cells, {100 * res['certified_fraction']:.1f} % of [0, 90]^2 deg "
        f"x [0, 1] kg; {res['certificates']} certificates, {res['seconds']:.0f} s)"
    )
    for c in cover.cells:
        b = c.cell.bounds
        print(
            f"  [{b[0][0]:g}, {b[0][1]:g}] x [{b[1][0]:g}, {b[1][1]:g}] deg, [{b[2][0]:g}, {b[2][1]:g}] kg: "
            + ("certified" if c.certified else f"not certified: {c.reason}")
        )


def _task_family(laws: tuple[JointLaw, JointLaw], args: argparse.Namespace) -> Any:
    """A task family (:data:`TASK_FAMILIES`): the task certificate of each cell (a FamilyResult)."""
    from scara_gym.params import THESIS_ARM
    from scara_gym.stability.task.families import FAMILY_CELLS, FAMILY_OFFSET_DEG, certify_family
    from scara_gym.stability.task.limits import DEFAULT_MAX_LEAVES

    if args.joint is not None:
        raise UsageError(
            f"--joint: --family {args.family} holds the joint-1, joint-2 and both-joint moves; drop --joint"
        )
    off = FAMILY_OFFSET_DEG[args.family] if args.offset_deg is None else args.offset_deg
    res = certify_family(
        laws,
        args.family,
        FAMILY_CELLS[args.family](off),
        max_leaves=DEFAULT_MAX_LEAVES if args.max_cells is None else args.max_cells,
        time_limit_s=TASK_TIME_LIMIT_S if args.time_limit is None else args.time_limit,
        arm=THESIS_ARM if args.arm is None else args.arm,
    )
    return res


def _print_family(res: Any, out: dict[str, Any], args: argparse.Namespace) -> None:
    """The summary of a task family's certificate (``out``: its JSON form): the verdict and one line per cell."""
    print(
        f"Family {args.family} of preset {args.preset!r}: {'CERTIFIED' if out['certified'] else 'not certified'} "
        f"({100 * out['certified_fraction']:.1f} % of the family's volume, {out['seconds']:.0f} s)"
    )
    for v in res.verdicts:
        print(f"  {v.cell.name}: " + ("certified" if v.certified else f"not certified, because {v.reason}"))


def _safe(obj: Any) -> Any:
    """Infinite or NaN floats as null (strict JSON); tuples as lists."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_safe(v) for v in obj]
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj


def _print_json(res: dict[str, Any], preset: str) -> int:
    """Print ``res`` with the ``--preset`` it is of as one strict JSON object (:func:`_safe`); 0."""
    res["preset"] = preset
    print(json.dumps(_safe(res), indent=2, allow_nan=False))
    return 0


def _f(x: float, spec: str = ".4f") -> str:
    return "inf" if math.isinf(x) else format(x, spec)


def _print(res: dict[str, Any], preset: str) -> None:
    print(f"Stability of preset {preset!r}, joint(s) {', '.join(map(str, res['joints']))}")
    print(
        "\nTable 5.1: alpha_I + alpha_PD [V/deg] per IC group (thesis = reproduces the published table; "
        "printed = Table 4.4 as printed; derived = our derivation)"
    )
    for t in res["tables"]:
        print(f"  joint {t['joint']}:")
        print(f"    {'group':<20}{'published':>11}{'thesis':>11}{'printed':>11}{'derived':>11}")
        for r in t["rows"]:
            pub = _f(r["published"]) if "published" in r else "-"
            print(f"    {r['group']:<20}{pub:>11}{_f(r['thesis']):>11}{_f(r['printed']):>11}{_f(r['derived']):>11}")
        if "true_gains" in t:
            g = t["true_gains"]
            print("    true gains of the maps (V/deg; De, Dy per tick): I map (e, De), PD map (y, Dy)")
            for name, key in (("slope at origin", "origin"), ("sup |slope|", "slope"), ("sector |F|<=c.|x|", "sector")):
                gi, gp = g[f"{key}_I"], g[f"{key}_PD"]
                print(f"      {name:<18} I: ({gi[0]:.4g}, {gi[1]:.4g})   PD: ({gp[0]:.4g}, {gp[1]:.4g})")
    th = res["thesis"]
    printed = (
        f" (printed {th['printed_product']}, which implies ||P|| = {th['implied_plant_norm']:.5f})"
        if th["printed_product"] is not None
        else ""
    )
    print(
        f"\nThesis test (4.25): max alpha = {th['controller_norm']:.4f}; x ||P|| = {th['plant_norm']} -> "
        f"{th['product']:.4f}{printed}; verdict: {'< 1, stable' if th['satisfied'] else '>= 1, no conclusion'} "
        "(certifies nothing: see below)"
    )
    pn = res["plant_norm"]
    roots = ", ".join(
        f"{r.real:.4f}" + (f"{r.imag:+.4f}j" if abs(r.imag) > 1e-12 else "") for r in pn["printed_cubic_roots"]
    )
    print(
        f"True plant norm: ||P(z)||_inf = {_f(pn['hinf'], 'g')} (pole at z = {pn['max_pole_modulus']:.6f}: the "
        f"arm integrates); sigma_max(P) = {pn['crossing_level']} at "
        f"{', '.join(f'{f:.2f}' for f in pn['crossing_hz'])} Hz; printed (5.10) denominator roots: {roots}"
    )
    s = res["sound"]
    print(f"\nSound certificate ({s['method']}; {s['plant']}):")
    print(
        f"  {'CERTIFIED' if s['certified'] else 'not certified'}: margin {_f(s['margin'], '.4g')}, "
        f"gain {_f(s['gain'], '.4g')}, nominal spectral radius {s['spectral_radius']:.6f}, "
        f"linear-equivalent (H/4) loop {s['linear_equivalent_radius']:.6f}, saturation sector "
        f"[{s['sat_lower']:.4g}, 1]"
    )
    print("  sectors: " + "; ".join(f"{c['channel']} [{c['lower']:.4g}, {c['upper']:.4g}]" for c in s["sectors"]))
    print("  hypotheses: " + ", ".join(f"{k} {_f(v, '.4g')}" for k, v in s["region"].items()))
    for n in s["notes"]:
        print(f"  note: {n}")
    if res["setpoint"] is not None:
        print("\n" + res["setpoint"]["text"])
        print(res["setpoint"]["local"]["text"])
    for loc in res["local"]:
        v = "stable" if loc["stable"] else ("UNSTABLE" if loc["unstable"] else "marginal")
        print(
            f"  local (indirect Lyapunov) at set point {loc['setpoint_deg']:g} deg: spectral radius "
            f"{loc['spectral_radius']:.6f} -> {v}"
        )
    e = res["empirical"]
    print(
        f"\nEmpirical: {e['scenarios']} randomised nonlinear scenarios (seed {e['seed']}, {e['horizon_s']:g} s): "
        f"{e['episodes_bounded']} bounded, {e['episodes_settled']} settled; verdict: "
        f"{'bounded' if e['bounded'] else 'UNBOUNDED'}, {'settled' if e['settled'] else 'not settled'}"
    )
    w = e["worst"]
    print(
        f"  worst: {w['scenario']}: max |e| {w['max_error_deg']:.4g} deg, final |e| {w['final_error_deg']:.4g} deg"
        f"{', diverged' if w['diverged'] else ''}"
    )


@command_doc("Analyse and print; 0 on success.")
def run(args: argparse.Namespace) -> int:
    from scara_gym.presets import PRESETS
    from scara_gym.tuning.commands.common import check_task, load_preset, task_arm
    from scara_gym.tuning.io import read_json_object

    check_task(payload=task_arm(args).payload)  # --arm with --payload, given once
    from scara_gym.errors import check_choice
    from scara_gym.stability import PLANT_KINDS

    check_choice("--plant", args.plant, PLANT_KINDS)
    if args.preset not in PRESETS:
        read_json_object("--preset", args.preset, "a preset JSON file")
    laws = load_preset(args.preset)
    if args.family in FAMILIES[1:]:  # a cover or a task certificate: JSON or a summary
        certify, show = (
            (_workspace, _print_workspace) if args.family == "workspace-hold" else (_task_family, _print_family)
        )
        result = certify(laws, args)
        if args.json:
            return _print_json(result.to_json(), args.preset)
        show(result, result.to_json(), args)
        return 0
    joints = (0, 1) if args.joint is None else (args.joint - 1,)
    from scara_gym.params import THESIS_ARM
    from scara_gym.stability import stability_report

    arm = THESIS_ARM if args.arm is None else args.arm
    res = stability_report(laws, joints, args.plant, args.payload, args.scenarios, args.seed, arm=arm)
    if args.arm_file is not None:
        from scara_gym.armfile import describe_arm

        res["arm"] = {"file": str(args.arm_file), "description": describe_arm(args.arm)}
        if not args.json:
            print(f"Arm: {args.arm_file} ({res['arm']['description']})")
    if args.json:
        return _print_json(res, args.preset)
    _print(res, args.preset)
    return 0


__all__ = ["HELP", "add_arguments", "parents", "run"]
