"""Usefulness of the set-point certificate (issue 11, part 2) on the thesis neighbourhood.

300 fuzzy constant sets (seed 1; each of the six fuzzy constants per joint log-uniform x/÷10 around the thesis
preset), the ceilings (locally stable at 0 deg and at 90 deg, on the linearised arm with 0 kg and with 1 kg),
then for the sets locally stable at both: the 'lpv' certificate on a near-0 and a near-90 local family, what
each stage of it passes (every vertex of the LDI Schur stable, contraction verified in numpy, region
invariant = certified), how many of the sets settle on the thesis task (0 -> 90 deg, 1 s cubic, 0 and 0.8 kg,
6 s) at all, and whether the certified sets settle on it and on sampled tasks of their family (nonlinear arm).
Prints the table and the wall time.

    python benchmarks/setpoint_usefulness.py [--half-width 1] [--payload 1] [--offset 0] [--kp bounded]
    python benchmarks/setpoint_usefulness.py --half-width 0 --offset 0.05 --payload 0.1   # holds
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from scara_gym.presets import thesis_neighbourhood
from scara_gym.stability import local_stability
from scara_gym.stability.empirical import empirical_check, family_check, family_scenarios, random_scenarios
from scara_gym.stability.family import local_family
from scara_gym.stability.setpoint import certify_setpoint

neighbourhood = thesis_neighbourhood


def stage(c) -> str:
    """Which stage of the certificate a set reached."""
    if c.certified:
        return "certified"
    if not np.isfinite(c.rho_total):
        return "vertex unstable" if any("not Schur" in n for n in c.notes) else "no verified P"
    return "contraction only"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-sets", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--half-width", type=float, default=1.0, help="goal band +/- [deg] around 0 and 90 deg")
    ap.add_argument("--payload", type=float, default=1.0, help="payload range 0..P [kg]")
    ap.add_argument("--offset", type=float, default=0.0, help="initial offsets up to [deg] (0: none)")
    ap.add_argument("--kp", default="bounded", choices=("bounded", "vertices"))
    ap.add_argument("--decay-fraction", type=float, default=0.2)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    t0 = time.perf_counter()
    sets = neighbourhood(args.n_sets, args.seed)
    ls = {(sp, m): np.array([local_stability(s, (sp, sp), payload=m).stable for s in sets])
          for sp in (0.0, 90.0) for m in (0.0, args.payload)}
    both = ls[(0.0, 0.0)] & ls[(90.0, 0.0)]
    both_m = both & ls[(0.0, args.payload)] & ls[(90.0, args.payload)]
    fams = {c: local_family(c, args.half_width, payload=(0.0, args.payload), q0_max_deg=args.offset)
            for c in (0.0, 90.0)}
    idx = np.flatnonzero(both)
    certs = {c: [certify_setpoint(sets[i], fams[c], method="lpv", kp=args.kp,
                                     decay_fraction=args.decay_fraction) for i in idx] for c in fams}
    ok = {c: np.array([x.certified for x in certs[c]], dtype=bool) for c in fams}
    cert_both = ok[0.0] & ok[90.0]
    print(f"thesis neighbourhood: {args.n_sets} sets (seed {args.seed}); families: {fams[0.0].describe()}; "
          f"{fams[90.0].describe()}")
    print(f"{'':44s} count")
    print(f"{'locally stable at 0 deg (0 kg)':44s} {int(ls[(0.0, 0.0)].sum())}")
    print(f"{'locally stable at 90 deg (0 kg)':44s} {int(ls[(90.0, 0.0)].sum())}")
    print(f"{'locally stable at 0 and 90 deg (0 kg)':44s} {int(both.sum())}")
    print(f"{f'... and with {args.payload:g} kg':44s} {int(both_m.sum())}")
    for c in fams:
        st = [stage(x) for x in certs[c]]
        counts = {k: st.count(k) for k in ("vertex unstable", "no verified P", "contraction only", "certified")}
        print(f"{f'near {c:g} deg: ' + ', '.join(f'{k} {v}' for k, v in counts.items()):44s}")
    print(f"{'certified near 0 and near 90 deg':44s} {int(cert_both.sum())} of {int(both.sum())} "
          f"(sets {idx[cert_both].tolist()})")
    thesis = empirical_check([sets[i] for i in idx], random_scenarios(2, 0, horizon=6.0)).settled
    print(f"{'of the stable at both: settle the thesis task':44s} {int(thesis.sum())} of {int(both.sum())} (sets "
          f"{idx[thesis].tolist()}): the most a certificate can have with no certified set that fails it")
    print(f"{'certified at both and settle the thesis task':44s} {int((cert_both & thesis).sum())}")
    any_ok = ok[0.0] | ok[90.0]
    any_cert = idx[any_ok]
    if len(any_cert):
        chosen = [sets[i] for i in any_cert]
        settled_fam = np.ones(len(chosen), dtype=bool)
        for c in fams:
            scs = family_scenarios(fams[c], 12, seed=0)
            fc = family_check(chosen, scs, start_deg=fams[c].start_deg)
            settled_fam &= fc.settled.all(axis=1) | ~ok[c][any_ok]
        print(f"{'certified (either family): settle thesis task':44s} {int(thesis[any_ok].sum())} of {len(chosen)}")
        print(f"{'certified: settle their family tasks':44s} {int(settled_fam.sum())} of {len(chosen)}")
    print(f"wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
