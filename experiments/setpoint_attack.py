"""Attack the set-point certificate's 'lpv' method on a hold or small-move family: a seeded random draw of a
large sample's pre-filter survivors goes to the SDP (the CI test takes only the roomiest), a longer bisection
toward the certification boundary in more directions, and each certified set simulated on many tasks of its
family on the nonlinear arm.

    python experiments/setpoint_attack.py [--sets 2000] [--directions 6] [--steps 4] [--tasks 64]
                                         [--center 0] [--offset 0.05] [--half-width 0]
                                         [--payload 0.1] [--duration 1]

The family: from rest at ``--center`` deg (offsets up to ``--offset`` deg), a cubic move over ``--duration`` s
to goals within ``--half-width`` deg of it (0: a hold), payload 0..``--payload`` kg (the defaults are
:data:`HOLD_FAMILY`); tasks are simulated for the move's duration plus 3 s. Prints: sets sampled, pre-filter
survivors, SDP-certified, boundary points certified, and the counterexamples (certified sets that leave, on
some tick, the region the proof implies (the tube or ellipsoid bound, inside the certified region) or do not
settle); exit status 1 if there is one.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from scara_gym.params import THESIS_ARM
from scara_gym.presets import thesis_neighbourhood
from scara_gym.stability.checks.attack import boundary_search
from scara_gym.stability.checks.empirical import family_check, family_scenarios
from scara_gym.stability.setpoint.certify import SMALL_REGION, certify_setpoint
from scara_gym.stability.setpoint.family import HOLD_FAMILY, TaskFamily, local_family
from scara_gym.stability.setpoint.lpv.loop import build_loop


def _room(s: tuple, family: TaskFamily) -> float:
    lp = build_loop(s, family, SMALL_REGION, THESIS_ARM, 1e-3, 10.0, np.ones(2), "bounded")
    return 1.0 - lp.rad_max if not isinstance(lp, str) else -1.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--min-room", type=float, default=2e-4)
    ap.add_argument("--directions", type=int, default=6)
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--tasks", type=int, default=64)
    ap.add_argument("--max-sdp", type=int, default=60, help="SDP at most this many survivors (a seeded random draw)")
    ap.add_argument("--center", type=float, default=HOLD_FAMILY.start_deg[0], help="the hold's set point [deg]")
    ap.add_argument("--offset", type=float, default=HOLD_FAMILY.q0_max_deg, help="initial offsets up to [deg]")
    ap.add_argument("--half-width", type=float, default=0.0, help="goals within +/- this of the centre [deg]")
    ap.add_argument("--payload", type=float, default=HOLD_FAMILY.payload[1], help="payload 0..this [kg]")
    ap.add_argument("--duration", type=float, default=HOLD_FAMILY.duration, help="the move's duration [s]")
    a = ap.parse_args(argv)
    fam = local_family(a.center, a.half_width, payload=(0.0, a.payload), q0_max_deg=a.offset, duration=a.duration)
    print(f"family: {fam.describe()}")
    t0 = time.perf_counter()
    sets = thesis_neighbourhood(a.sets, seed=a.seed)
    rooms = np.array([_room(s, fam) for s in sets])
    ok = np.flatnonzero(rooms >= a.min_room)
    pick = np.sort(np.random.default_rng(a.seed).permutation(ok)[: a.max_sdp])
    cand = [sets[i] for i in pick]
    print(
        f"{a.sets} sets (seed {a.seed}): {len(ok)} pass the pre-filter (LDI vertices Schur, room >= "
        f"{a.min_room:g}/tick), the SDP sees {len(cand)}; {time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    certified = []
    for i, s in enumerate(cand):
        c = certify_setpoint(s, fam, method="lpv", kp="bounded")
        if c.certified:
            certified.append((s, c))
        print(f"  SDP {i + 1}/{len(cand)}: {'certified' if c.certified else 'not certified'}", flush=True)
    n_rand = len(certified)
    rng = np.random.default_rng(a.seed + 1)
    n_bnd = 0
    for base, _ in list(certified[: max(1, min(3, n_rand))]):
        for _ in range(a.directions):
            u = rng.normal(size=(2, 6))
            certified += boundary_search(base, fam, u / np.linalg.norm(u), a.steps, method="lpv", kp="bounded")
            n_bnd += a.steps
    print(
        f"certified: {n_rand} of {len(cand)} pre-filtered sets; {len(certified) - n_rand} of {n_bnd} boundary "
        f"points; {time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    if not certified:
        print("nothing certified: nothing to attack")
        return 0
    scs = family_scenarios(fam, a.tasks, seed=a.seed, horizon=fam.duration + 3.0 if a.half_width else 3.0)
    bounds = np.array([c.implied.as_array() * (1.0 + 1e-9) for _, c in certified])  # certified: implied <= region
    fc = family_check([s for s, _ in certified], scs, bounds, start_deg=fam.start_deg)
    bad = np.flatnonzero(~(fc.settled.all(axis=1) & fc.inside.all(axis=1)))
    print(
        f"simulated {len(certified)} certified sets x {len(scs)} family tasks on the nonlinear arm: "
        f"{len(bad)} counterexamples; largest |signal| / implied bound {float(fc.max_ratio.max()):.3f}; "
        f"{time.perf_counter() - t0:.0f} s in all"
    )
    return 1 if len(bad) else 0


if __name__ == "__main__":
    sys.exit(main())
