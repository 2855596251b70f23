"""``scara cdm``: design a CDM I-PD for one joint from tau and the stability indices (appendix B).

Prints Ki, Kp, Kd, the digital K1..K4, the indices the gains achieve (with their limits) and, for
comparison, the indices the published gains (presets.THESIS_IPD) give on the same joint model.
A gamma given as ``free`` is solved for (e.g. ``--gammas free,3.9809,1.7717``).
"""

from __future__ import annotations

import argparse
import json
import math
from typing import TYPE_CHECKING, Any

from scara_gym.errors import UsageError
from scara_gym.tuning.commands.common import (
    add_payload_argument,
    add_plot_argument,
    arm_parent,
    command_doc,
    positive_float,
    task_arm,
)

if TYPE_CHECKING:
    import numpy as np

HELP = "CDM I-PD design from tau and stability indices"
FREE = "free"


@command_doc("The shared option groups of ``scara cdm`` (argparse parents).")
def parents() -> list[argparse.ArgumentParser]:
    return [
        arm_parent(
            "arm file whose joint model the design is for (from `scara identify` or written by hand; default the "
            "thesis arm; not with --plant printed, the thesis' printed numbers)"
        )
    ]


@command_doc("The ``cdm`` options.")
def add_arguments(p: argparse.ArgumentParser) -> None:
    from scara_gym.params import SAMPLE_TIME

    p.add_argument("--tau", required=True, help="equivalent time constant tau [s] > 0, or 'free'")
    p.add_argument(
        "--gammas",
        required=True,
        help="gamma_1,gamma_2,... (n-1 values for a degree-n characteristic polynomial: 3 for the "
        "coupled/printed models, 2 for the decoupled one); 'free' solves for that index",
    )
    p.add_argument("--joint", type=int, choices=(1, 2), default=1, help="joint (default 1)")
    # the choices (scara_gym.cdm.PLANTS) are checked in run(): importing cdm (python-control) takes a second
    p.add_argument(
        "--plant",
        default="coupled",
        metavar="MODEL",
        help="joint model: coupled = P_jj of (5.9) from the arm, printed = P_jj of (5.9) as "
        "printed, decoupled = (3.38-3.39) (default coupled)",
    )
    add_payload_argument(p)
    p.add_argument(
        "--sample-time",
        type=positive_float,
        default=SAMPLE_TIME,
        help=f"sampling period T [s] for K1..K4 (default {SAMPLE_TIME})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    add_plot_argument(p, "the coefficient diagram to this file")


def _parse_value(name: str, text: str) -> float | None:
    """A positive number, or None for 'free'."""
    token = text.strip()
    if token.lower() == FREE:
        return None
    try:
        value = float(token)
    except ValueError:
        raise UsageError(f"{name} must be a number > 0 or '{FREE}', got {text!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise UsageError(f"{name} must be a finite number > 0 or '{FREE}', got {text!r}")
    return value


def parse_gammas(text: str) -> list[float | None]:
    """Parse ``--gammas``: ``3.5,free,1.77`` -> [3.5, None, 1.77] (gamma_1 first).

    Parameters
    ----------
    text : str
        The ``--gammas`` list as given, gamma_1 first.

    Returns
    -------
    list of (float or None)
        The gammas, None where free.

    Raises
    ------
    UsageError
        Naming ``--gammas`` if the list is empty or an entry is not a number > 0 or ``free``.
    """
    parts = [t for t in text.split(",")]
    if not text.strip() or any(not t.strip() for t in parts):
        raise UsageError(f"--gammas must be a comma-separated list gamma_1,gamma_2,..., got {text!r}")
    return [_parse_value(f"gamma_{i}", t) for i, t in enumerate(parts, start=1)]


def _fmt(values: np.ndarray | list[float], spec: str = ".5g") -> str:
    return "[" + ", ".join(format(float(v), spec) for v in values) + "]"


def _json_safe(obj: Any) -> Any:
    """NaN and infinities (undefined indices) as null, so the output is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj


def _plot(args: argparse.Namespace, design: Any, Ap: np.ndarray, Bp: np.ndarray) -> None:
    """The coefficient diagram of the design, with the plant's and the controller's parts, to ``--plot``."""
    import numpy as np

    from scara_gym import cdm
    from scara_gym.tuning.io import save_figure

    components = {
        r"$sA_p$": np.polymul(Ap, [1.0, 0.0]),
        r"$(K_ds^2+K_ps+K_i)B_p$": np.polymul(Bp, [design.Kd, design.Kp, design.Ki]),
    }
    fig = cdm.coefficient_diagram(
        design.cdm.polynomial,
        components=components,
        title=f"CDM I-PD, joint {args.joint} ({args.plant}), "
        rf"$\tau$ = {design.indices.tau:.4g} s",
    )
    save_figure(fig, args.plot, dpi=120)


@command_doc("Design, print, optionally plot; 0 on success.")
def run(args: argparse.Namespace) -> int:
    from scara_gym.tuning.commands.common import check_task
    from scara_gym.tuning.io import check_output_file, figure_suffixes

    tau = _parse_value("--tau", args.tau)
    gammas = parse_gammas(args.gammas)
    check_task(payload=args.payload)
    if args.plot:
        check_output_file("--plot", args.plot, suffixes=figure_suffixes())

    from scara_gym import cdm, cdm_published
    from scara_gym.errors import check_choice

    check_choice("--plant", args.plant, cdm.PLANTS)
    if args.arm is not None and args.plant == "printed":
        raise UsageError("--arm needs --plant coupled or decoupled: --plant printed is the thesis' printed model")

    params = task_arm(args)
    Ap, Bp = cdm.plant_polynomials(args.joint, args.plant, params)
    design = cdm.design_ipd(Ap, Bp, tau, gammas)
    T = float(args.sample_time)
    K1, K2, K3, K4 = design.digital(T)
    published = cdm_published.report_published(params)[args.joint - 1]
    pub_ind = published.achieved[args.plant]
    d, ind = design.cdm, design.indices

    if args.plot:
        _plot(args, design, Ap, Bp)

    if args.json:
        payload: dict[str, Any] = {
            "joint": args.joint,
            "plant": args.plant,
            "payload": params.payload,
            "arm": None if args.arm_file is None else str(args.arm_file),
            "Ap": Ap.tolist(),
            "Bp": Bp.tolist(),
            "target": {"tau": d.tau_target, "gammas": d.gammas_target.tolist(), "free": list(d.free)},
            "gains": {
                "Ki": design.Ki,
                "Kp": design.Kp,
                "Kd": design.Kd,
                "nonnegative": min(design.Ki, design.Kp, design.Kd) >= 0,
            },
            "digital": {"T": T, "K1": K1, "K2": K2, "K3": K3, "K4": K4},
            "achieved": ind.as_dict(),
            "fit": {
                "residual": d.residual,
                "errors": d.errors.tolist(),
                "square": d.square,
                "exact": d.exact,
                "at_bound": list(d.at_bound),
                "n_equations": d.n_equations,
                "n_unknowns": d.n_unknowns,
            },
            "published": {
                "gains": {"Ki": published.gains.Ki, "Kp": published.gains.Kp, "Kd": published.gains.Kd},
                "stated": {
                    "tau": published.stated.tau,
                    "gammas": list(published.stated.gammas),
                    "source": published.stated.source,
                },
                "achieved": pub_ind.as_dict(),
            },
            "plot": None if args.plot is None else str(args.plot),
        }
        print(json.dumps(_json_safe(payload), indent=2, allow_nan=False))
        return 0

    free = set(d.free)
    tgt = ", ".join(
        f"{g:.5g}" + (" (free)" if f"gamma_{i}" in free else "") for i, g in enumerate(d.gammas_target, start=1)
    )
    arm = "" if args.arm_file is None else f", arm {args.arm_file}"
    print(f"CDM I-PD design, joint {args.joint}, plant {args.plant} (payload {params.payload:g} kg{arm})")
    print(f"  Ap = {_fmt(Ap)}, Bp = {_fmt(Bp)} (highest power first)")
    print(f"  target: tau = {d.tau_target:.5g} s{' (free)' if 'tau' in free else ''}, gamma_1.. = [{tgt}]")
    print(f"  gains: Ki = {design.Ki:.6g} V/(deg s), Kp = {design.Kp:.6g} V/deg, Kd = {design.Kd:.6g} V s/deg")
    print(f"  digital (T = {T:g} s): K1 = {K1:.6g}, K2 = {K2:.6g}, K3 = {K3:.6g}, K4 = {K4:.6g}")
    print(f"  achieved: tau = {ind.tau:.5g} s, gamma = {_fmt(ind.gammas)}, limits gamma* = {_fmt(ind.gamma_limits)}")
    print(
        f"            satisfied (gamma > gamma*): {ind.satisfied}, Lipatov-sufficient (> 1.12 gamma*): "
        f"{ind.lipatov_sufficient}, Hurwitz: {cdm.is_hurwitz(d.polynomial)}"
    )
    negative = [k for k, v in (("Ki", design.Ki), ("Kp", design.Kp), ("Kd", design.Kd)) if v < 0]
    if negative:
        print(
            f"  warning: negative {', '.join(negative)}: these indices are out of reach of an I-PD on this plant "
            "(try another tau)"
        )
    kind = ("square" if d.square else "over-determined") + (", exact" if d.exact else ", least squares")
    print(
        f"  fit: {kind}, {d.n_equations} equations / {d.n_unknowns} unknowns, "
        f"max relative coefficient error {d.residual:.3g}"
    )
    if d.at_bound:
        print(f"  warning: free {', '.join(d.at_bound)} ended at the edge of its search range: no exact solution")
    g = published.gains
    print(
        f"published gains (Ki {g.Ki:g}, Kp {g.Kp:g}, Kd {g.Kd:g}) on this plant: tau = {pub_ind.tau:.5g} s, "
        f"gamma = {_fmt(pub_ind.gammas)}, limits = {_fmt(pub_ind.gamma_limits)}"
    )
    print(
        f"  the thesis states ({published.stated.source}): tau = {published.stated.tau:g} s, "
        f"gamma = {_fmt(list(published.stated.gammas))}"
    )
    if args.plot:
        print(f"coefficient diagram: {args.plot}")
    return 0


__all__ = ["FREE", "HELP", "add_arguments", "parents", "parse_gammas", "run"]
