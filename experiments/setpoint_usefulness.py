"""Usefulness of the set-point certificate ('lpv') on the thesis neighbourhood; writes
docs/results/setpoint_usefulness.md.

300 fuzzy constant sets (seed 1; each of the six fuzzy constants per joint log-uniform x/÷10 around the thesis
preset), the ceilings (locally stable at 0 deg and at 90 deg, on the linearised arm with 0 kg and with the
largest payload), then for the sets locally stable at both set points: the 'lpv' certificate on a family near
0 and near 90 deg per offset, what each stage of it passes (every vertex of the LDI Schur stable, contraction
verified in numpy, region invariant = certified), how many of the sets settle on the thesis task (0 -> 90 deg,
1 s cubic, 0 and 0.8 kg, 6 s) at all, and whether the certified sets settle on it and on sampled tasks of their
family (nonlinear arm). One column per offset; the families run in parallel (``--jobs``).

    python experiments/setpoint_usefulness.py                       # holds, offsets 0.01 and 0.05 deg, 0-0.1 kg
    python experiments/setpoint_usefulness.py --half-width 1 --payload 1 --offset 0 --out /tmp/moves.md
"""

from __future__ import annotations

import argparse
import datetime
import multiprocessing
import os
import platform
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from scara_gym.presets import thesis_neighbourhood
from scara_gym.stability import local_stability
from scara_gym.stability.checks.empirical import empirical_check, family_check, family_scenarios, random_scenarios
from scara_gym.stability.setpoint.certify import certify_setpoint
from scara_gym.stability.setpoint.family import local_family

OUT = Path(__file__).resolve().parent.parent / "docs" / "results" / "setpoint_usefulness.md"
"""The results page this script writes."""


def stage(c) -> str:
    """Which stage of the certificate a set reached."""
    if c.certified:
        return "certified"
    if not np.isfinite(c.rho_total):
        return "vertex unstable" if any("not Schur" in n for n in c.notes) else "no verified P"
    return "contraction only"


def ceilings(args: argparse.Namespace) -> tuple[list[tuple[str, str]], np.ndarray]:
    """The local-stability rows and the indices of the sets locally stable at 0 and 90 deg (0 kg)."""
    sets = thesis_neighbourhood(args.n_sets, args.seed)
    ls = {
        (sp, m): np.array([local_stability(s, (sp, sp), payload=m).stable for s in sets])
        for sp in (0.0, 90.0)
        for m in (0.0, args.payload)
    }
    both = ls[(0.0, 0.0)] & ls[(90.0, 0.0)]
    both_m = both & ls[(0.0, args.payload)] & ls[(90.0, args.payload)]
    idx = np.flatnonzero(both)
    thesis = empirical_check([sets[i] for i in idx], random_scenarios(2, 0, horizon=6.0)).settled
    rows = [
        ("locally stable at 0 deg (0 kg)", str(int(ls[(0.0, 0.0)].sum()))),
        ("locally stable at 90 deg (0 kg)", str(int(ls[(90.0, 0.0)].sum()))),
        ("locally stable at 0 and 90 deg (0 kg)", str(int(both.sum()))),
        (f"... and with {args.payload:g} kg", str(int(both_m.sum()))),
        (
            "of the stable at both: settle the thesis task",
            f"{int(thesis.sum())} of {len(idx)} (sets {idx[thesis].tolist()})",
        ),
    ]
    return rows, idx


def certify_all(args: argparse.Namespace, offset: float, centre: float) -> tuple[list[str], float]:
    """The stage each set locally stable at 0 and 90 deg reaches on the family near ``centre`` deg from offsets up
    to ``offset`` deg, and the wall time [s] (one worker's share)."""
    warnings.filterwarnings("ignore")
    t0 = time.perf_counter()
    sets = thesis_neighbourhood(args.n_sets, args.seed)
    _, idx = ceilings(args)
    fam = local_family(centre, args.half_width, payload=(0.0, args.payload), q0_max_deg=offset)
    st = [
        stage(certify_setpoint(sets[i], fam, method="lpv", kp=args.kp, decay_fraction=args.decay_fraction)) for i in idx
    ]
    return st, time.perf_counter() - t0


def measure(
    args: argparse.Namespace, offset: float, stages: dict[float, list[str]], idx: np.ndarray
) -> list[tuple[str, str]]:
    """The certificate's rows for the families near 0 and 90 deg from offsets up to ``offset`` deg, from the
    ``stages`` :func:`certify_all` found (their settling is simulated here)."""
    sets = thesis_neighbourhood(args.n_sets, args.seed)
    fams = {c: local_family(c, args.half_width, payload=(0.0, args.payload), q0_max_deg=offset) for c in (0.0, 90.0)}
    ok = {c: np.array([x == "certified" for x in stages[c]], dtype=bool) for c in fams}
    cert_both = ok[0.0] & ok[90.0]
    thesis = empirical_check([sets[i] for i in idx], random_scenarios(2, 0, horizon=6.0)).settled
    rows = [(f"family near {c:g} deg", fams[c].describe()) for c in fams]
    for c in fams:
        counts = {k: stages[c].count(k) for k in ("vertex unstable", "no verified P", "contraction only", "certified")}
        rows.append((f"near {c:g} deg: stage reached", ", ".join(f"{k} {v}" for k, v in counts.items())))
    rows.append(("certified near 0 deg / near 90 deg", f"{int(ok[0.0].sum())} / {int(ok[90.0].sum())} of {len(idx)}"))
    rows.append(
        ("certified near 0 and near 90 deg", f"{int(cert_both.sum())} of {len(idx)} (sets {idx[cert_both].tolist()})")
    )
    rows.append(("certified at both and settle the thesis task", str(int((cert_both & thesis).sum()))))
    any_ok = ok[0.0] | ok[90.0]
    rows.append(("certified near 0 or near 90 deg", str(int(any_ok.sum()))))
    if any_ok.any():
        chosen = [sets[i] for i in idx[any_ok]]
        settled_fam = np.ones(len(chosen), dtype=bool)
        for c in fams:
            fc = family_check(chosen, family_scenarios(fams[c], 12, seed=0), start_deg=fams[c].start_deg)
            settled_fam &= fc.settled.all(axis=1) | ~ok[c][any_ok]
        rows.append(("certified (either): settle the thesis task", f"{int(thesis[any_ok].sum())} of {len(chosen)}"))
        rows.append(
            ("certified (either): settle 12 tasks of their family", f"{int(settled_fam.sum())} of {len(chosen)}")
        )
    return rows


def _cell(s: str) -> str:
    return s.replace("|", "\\|")


def page(
    args: argparse.Namespace,
    command: str,
    ceil: list[tuple[str, str]],
    results: list[tuple[float, list[tuple[str, str]], float]],
) -> str:
    """The Markdown results page."""
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    machine = f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    head = "| | " + " | ".join(f"offsets up to {o:g} deg" for o, _, _ in results) + " |"
    lines = [
        "# Usefulness of the set-point certificate",
        "",
        f"The 'lpv' set-point certificate (`kp='{args.kp}'`, decay fraction {args.decay_fraction:g}) on the "
        f"thesis neighbourhood ({args.n_sets} sets, seed {args.seed}): the sets locally stable at 0 and at 90 "
        f"deg, certified on families near 0 and near 90 deg (goals within +-{args.half_width:g} deg, payload "
        f"0-{args.payload:g} kg).",
        "",
        "| ceiling | count |",
        "|---|---|",
        *[f"| {_cell(a)} | {_cell(b)} |" for a, b in ceil],
        "",
        head,
        "|---|" + "---|" * len(results),
    ]
    labels = list(dict.fromkeys(a for _, r, _ in results for a, _ in r))
    for lab in labels:
        vals = [dict(r).get(lab, "") for _, r, _ in results]
        lines.append(f"| {_cell(lab)} | " + " | ".join(_cell(v) for v in vals) + " |")
    lines.append("| wall time [s] | " + " | ".join(f"{t:.0f}" for _, _, t in results) + " |")
    lines += [
        "",
        f"Command: `{command}`",
        "",
        f"Seed: {args.seed}. Date: {now}. Machine: {machine} "
        f"({args.jobs} families at a time; wall time: the certificates of both families of a column, "
        f"summed over their workers, on a shared machine).",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-sets", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--half-width", type=float, default=0.0, help="goal band +/- [deg] around 0 and 90 deg")
    ap.add_argument("--payload", type=float, default=0.1, help="payload range 0..P [kg]")
    ap.add_argument("--offset", type=float, nargs="+", default=[0.01, 0.05], help="initial offsets up to [deg]")
    ap.add_argument("--kp", default="bounded", choices=("bounded", "vertices"))
    ap.add_argument("--decay-fraction", type=float, default=0.2)
    ap.add_argument("--jobs", type=int, default=4, help="families certified at once (processes)")
    ap.add_argument("--out", type=Path, default=OUT, help="the Markdown page to write")
    args = ap.parse_args(argv)
    command = "python experiments/setpoint_usefulness.py " + " ".join(sys.argv[1:] if argv is None else argv)
    warnings.filterwarnings("ignore")
    ceil, idx = ceilings(args)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs), mp_context=multiprocessing.get_context("spawn")) as ex:
        futs = {(o, c): ex.submit(certify_all, args, o, c) for o in args.offset for c in (0.0, 90.0)}
        done = {k: f.result() for k, f in futs.items()}
    results = [
        (o, measure(args, o, {c: done[(o, c)][0] for c in (0.0, 90.0)}, idx), sum(done[(o, c)][1] for c in (0.0, 90.0)))
        for o in args.offset
    ]
    text = page(args, command.strip(), ceil, results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
