"""The set-point certificate's 'lpv' method: each bound it rests on against the arm it bounds, the numpy check
has teeth, and a counterexample search over the thesis neighbourhood (certified sets simulated on their family)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from scara_gym.dynamics import PLANT_NONLINEAR, rk4_step
from scara_gym.errors import ParameterError
from scara_gym.params import DEG, THESIS_ARM
from scara_gym.stability.checks.attack import boundary_search
from scara_gym.stability.checks.empirical import family_check, family_scenarios
from scara_gym.stability.circle.plant import zoh_matrices
from scara_gym.stability.setpoint.certify import SMALL_REGION, certify_setpoint
from scara_gym.stability.setpoint.family import HOLD_FAMILY, local_family
from scara_gym.stability.setpoint.ldi import corners, mass_matrix
from scara_gym.stability.setpoint.lpv.loop import build_loop
from scara_gym.stability.setpoint.lpv.plant import _continuous, inertia_box, lpv_plant, tick_bounds
from scara_gym.stability.setpoint.lpv.sdp import _balance, best_tau, lyapunov_candidate, refine, verified_rho, verify
from tests.test_stability_certificate import _neighbourhood

HOLD0 = HOLD_FAMILY
"""Regulation at 0 deg from offsets up to 0.05 deg, 0-0.1 kg: the family the method certifies some sets of."""


def _entries(q2_deg: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.array(
        [
            [np.linalg.inv(mass_matrix(THESIS_ARM, q * DEG, mm))[i] for i in ((0, 0), (0, 1), (1, 1))]
            for q, mm in zip(q2_deg, m, strict=True)
        ]
    )


def test_inertia_box_encloses_the_inverse_inertia_and_is_tight() -> None:
    rng = np.random.default_rng(0)
    for lo, hi, m_lo, m_hi in ((-6.0, 6.0, 0.0, 1.0), (84.0, 96.0, 0.0, 0.1), (-1.5, 1.5, 0.9, 1.0)):
        box = inertia_box(THESIS_ARM, lo, hi, m_lo, m_hi)
        qs = np.concatenate([rng.uniform(lo, hi, 2000), np.repeat(np.linspace(lo, hi, 21), 21)])
        ms = np.concatenate([rng.uniform(m_lo, m_hi, 2000), np.tile(np.linspace(m_lo, m_hi, 21), 21)])
        ent = _entries(qs, ms)
        assert np.all(ent >= box.lo) and np.all(ent <= box.hi)
        span = ent.max(axis=0) - ent.min(axis=0)
        assert np.all(box.hi - box.lo <= 1.02 * span + 1e-6)  # not trivially wide
        assert box.n_norm >= np.max(np.linalg.norm(ent[:, [0, 1, 1, 2]].reshape(-1, 2, 2), 2, axis=(1, 2)))
    with pytest.raises(ParameterError, match="q2_lo <= q2_hi"):
        inertia_box(THESIS_ARM, 1.0, 0.0, 0.0, 1.0)


def test_zoh_interpolation_remainder_is_bounded() -> None:
    """The true ZOH at any N of the box differs from the multilinear interpolation of the corners by at most
    ``delta_zoh`` (and by more than nothing: the bound is not vacuous)."""
    box = inertia_box(THESIS_ARM, -6.0, 6.0, 0.0, 1.0)
    pl = lpv_plant(THESIS_ARM, box, 1e-3)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(300):
        u = rng.uniform(0.0, 1.0, 3)
        n = box.lo + u * (box.hi - box.lo)
        lam = np.prod(np.where(corners([(0, 1)] * 3) == 1, u, 1.0 - u), axis=1)  # the multilinear weights
        Ac, Bc = _continuous(THESIS_ARM, np.array([[n[0], n[1]], [n[1], n[2]]]))
        A, B = zoh_matrices(Ac, Bc, 1e-3)
        Ai, Bi = np.einsum("k,kij->ij", lam, pl.A), np.einsum("k,kij->ij", lam, pl.B)
        worst = max(worst, float(np.linalg.norm(np.hstack([A - Ai, B - Bi]), 2)))
    assert 0.0 < worst <= pl.delta_zoh
    assert pl.delta_zoh < 2e-3 * float(np.linalg.norm(pl.B[0], 2))  # small next to the ZOH itself


def test_tick_bounds_cover_one_tick_of_the_nonlinear_arm() -> None:
    """One tick of the nonlinear arm (RK4, 20 substeps) from random states of the region, with random voltages
    and loads, minus the frozen-inertia ZOH at the tick's start: within g_q (a_w |q'| + a_v |v| + a_d |d|) in
    the angles and g_w (...) in the rates. Near 90 deg the Coriolis term is at its largest."""
    T = 1e-3
    w_max, v_max, d_max = (60.0, 60.0), 3.0, 1.2
    rng = np.random.default_rng(2)
    for q_lo, q_hi in ((-3.0, 3.0), (87.0, 93.0)):
        box = inertia_box(THESIS_ARM, q_lo, q_hi, 0.0, 1.0)
        tb = tick_bounds(THESIS_ARM, lpv_plant(THESIS_ARM, box, T), w_max, v_max, d_max, T)
        assert not isinstance(tb, str)
        used = 0.0
        for _ in range(400):
            m = float(rng.uniform(0.0, 1.0))
            arm = THESIS_ARM.with_payload(m)
            x = np.array(
                [
                    rng.uniform(-5, 5) * DEG,
                    rng.uniform(q_lo + 0.1, q_hi - 0.1) * DEG,
                    *(rng.uniform(-1, 1, 2) * np.array(w_max) * DEG),
                ]
            )
            v = rng.uniform(-1, 1, 2) * v_max / np.sqrt(2)
            d = rng.uniform(-1, 1, 2) * d_max / np.sqrt(2)
            xt = x.copy()
            rk4_step(xt, v[0], v[1], d[0], d[1], T, 20, arm.packed(), PLANT_NONLINEAR)
            N = np.linalg.inv(mass_matrix(THESIS_ARM, x[1], m))
            Ac, Bc = _continuous(THESIS_ARM, N)
            A, B = zoh_matrices(Ac, Bc, T)
            Kinv = np.diag([1 / THESIS_ARM.K_M1, 1 / THESIS_ARM.K_M2])
            xf = A @ x + B @ (v - Kinv @ d)
            a = tb.a_w * np.linalg.norm(x[2:]) + tb.a_v * np.linalg.norm(v) + tb.a_d * np.linalg.norm(d)
            dev = xt - xf
            assert np.linalg.norm(dev[:2]) <= tb.g_q * a and np.linalg.norm(dev[2:]) <= tb.g_w * a
            used = max(used, float(np.linalg.norm(dev[2:]) / (tb.g_w * a)))
        assert used > 1e-3  # the bound is not vacuous (it is a worst case over directions)


def test_lpv_certificate_certifies_a_hold_and_its_numpy_check_has_teeth() -> None:
    s = _neighbourhood(300, seed=1)[28]
    c = certify_setpoint(s, HOLD0, method="lpv", kp="bounded")
    assert c.certified and c.margin > 0 and c.rho_total < 1.0
    assert "hold at 0 deg" in c.describe() and "offsets up to 0.05 deg" in c.describe()
    # the proof is the numpy check: it accepts the SDP's answer at its rho and refuses it below, or with tau = 0
    loop = build_loop(s, HOLD0, c.region, THESIS_ARM, 1e-3, 10.0, np.ones(2), "bounded")
    rho_sdp = 1.0 - 0.5 * (1.0 - loop.rad_max)
    found = lyapunov_candidate(loop, rho_sdp, None)
    assert found is not None
    P, tau, rho = found
    assert rho < 1.0 and verify(loop, P, tau, rho)[0]
    assert not verify(loop, P, tau, rho_sdp - 5.0 * (1.0 - rho_sdp))[0]
    assert not verify(loop, P, 0.0 * tau, rho)[0]
    bigger = dataclasses.replace(loop, F=loop.F * 1e3)  # a thousand times the uncertainty: refused
    assert not verify(bigger, P, tau, rho)[0]
    # the thesis preset is locally unstable at 0 deg: refused at the vertex stage
    from scara_gym.presets import THESIS_FUZZY

    assert not certify_setpoint(THESIS_FUZZY, local_family(0.0, 1.0), method="lpv", kp="bounded").certified


def test_refine_turns_a_candidate_that_misses_the_check_into_a_verified_one_and_never_forges_one() -> None:
    """Re-centring (lpv.sdp.refine): from the mean vertex's own Lyapunov function (which misses the numpy check
    at the SDP's contraction), the corrected candidate passes it; below the vertices' spectral radius, where no
    P can exist, it returns nothing rather than a candidate that fails."""
    s = _neighbourhood(300, seed=1)[229]  # a set where the solver's own answers miss the check by ~1e-4
    fam = local_family(0.0, 0.0, payload=(0.0, 0.1), q0_max_deg=0.01)
    loop = build_loop(s, fam, SMALL_REGION, THESIS_ARM, 1e-3, 10.0, np.ones(2), "bounded")
    rho = 1.0 - 0.2 * (1.0 - loop.rad_max)
    W = _balance(loop, rho)
    P0 = W.T @ W
    tau0 = best_tau(loop, P0, rho, W)[0]
    assert not verify(loop, P0, tau0, rho)[0]
    found = refine(loop, P0, tau0, rho)
    assert found is not None
    P, tau = found
    assert verify(loop, P, tau, rho)[0] and verified_rho(loop, P, tau, rho) <= rho
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.all(tau >= 0)
    # Q_v falls as rho grows, and the check sees it above its rounding: every larger rho passes with a worst
    # eigenvalue that falls too (multipliers of up to 1e14 made it jitter by 2e-8 ||X||, near rho = 1 by more
    # than the margin, before the p blocks were scaled)
    checks = [verify(loop, P, tau, r) for r in np.concatenate([np.linspace(rho, 1.0, 12)[:-1], [1.0 - 1e-15]])]
    assert all(ok for ok, _ in checks) and np.all(np.diff([w for _, w in checks]) < 0)
    assert refine(loop, P0, tau0, 0.999 * loop.rad_max) is None


def test_the_verdict_is_about_the_region_that_was_assessed() -> None:
    """A region whose implied region exceeds it is refused, and the certificate names that region, not the
    enlarged one the iteration would try next (which was never assessed); a certified verdict survives
    re-assessing exactly the region it names."""
    from scara_gym.stability.setpoint.certify import SMALL_REGION
    from scara_gym.stability.setpoint.family import Region

    s = _neighbourhood(300, seed=1)[3]
    fam = local_family(0.0, 0.0, payload=(0.0, 0.0), q0_max_deg=0.01)
    small = Region.from_array(SMALL_REGION.as_array() * 0.1)
    c = certify_setpoint(s, fam, method="lpv", kp="bounded", region=small)
    assert c.region == small and c.implied is not None
    assert np.any(c.implied.as_array() > small.as_array())
    assert not c.certified and c.margin < 0
    ok = certify_setpoint(_neighbourhood(300, seed=1)[28], HOLD0, method="lpv", kp="bounded")
    assert ok.certified and ok.implied is not None and np.all(ok.implied.as_array() <= ok.region.as_array())
    again = certify_setpoint(_neighbourhood(300, seed=1)[28], HOLD0, method="lpv", kp="bounded", region=ok.region)
    assert again.certified and again.region == ok.region


def test_the_iteration_enlarges_a_region_its_implied_region_only_touches() -> None:
    """A hold from 0.01 deg offsets implies Dy = De = 0.01 deg per tick exactly (the first tick's derivative kick,
    which the tube computes exactly), SMALL_REGION's own bound: zero slack is no certificate, so the iteration
    must enlarge the region rather than stop there."""
    from scara_gym.stability.setpoint.certify import SMALL_REGION

    fam = local_family(0.0, 0.0, payload=(0.0, 0.1), q0_max_deg=0.01)
    c = certify_setpoint(_neighbourhood(300, seed=1)[28], fam, method="lpv", kp="bounded")
    assert c.certified and c.implied is not None and np.all(c.implied.as_array() < c.region.as_array())
    assert np.any(c.region.as_array() > SMALL_REGION.as_array())
    assert c.implied.dy_deg[0] >= 0.01 - 1e-12  # the kick itself: the tube's bound is not below it


def test_no_certified_set_leaves_its_region_or_fails_to_settle() -> None:
    """Counterexample search: 2000 sets (the thesis neighbourhood, seed 3, and sets around the certified one along 2
    random directions of log-constant space, bisected (2 steps) toward the certification boundary, the
    certified points just inside kept). A cheap pre-filter (every LDI vertex Schur stable with room >= 2e-4
    per tick; the room the numpy check has needed) picks the candidates the SDP sees; every certified set is
    simulated on the family's corner tasks (offset corners at both payload ends) and random ones with the
    nonlinear arm and must stay within the bound its proof implies (inside its region) and settle."""
    sets = _neighbourhood(2000, seed=3)
    small = HOLD0
    from scara_gym.stability.setpoint.certify import SMALL_REGION

    def room(s: tuple) -> float:
        lp = build_loop(s, small, SMALL_REGION, THESIS_ARM, 1e-3, 10.0, np.ones(2), "bounded")
        return 1.0 - lp.rad_max if not isinstance(lp, str) else -1.0

    rooms = np.array([room(s) for s in sets])
    cand = [sets[i] for i in np.argsort(-rooms)[:3] if rooms[i] >= 2e-4]
    certified = [(s, c) for s in cand if (c := certify_setpoint(s, small, method="lpv", kp="bounded")).certified]
    n_random = len(certified)
    base = _neighbourhood(300, seed=1)[28]
    rng = np.random.default_rng(4)
    for _ in range(2):  # the boundary search: bisect along a direction, keep the certified points just inside
        u = rng.normal(size=(2, 6))
        certified += boundary_search(base, small, u / np.linalg.norm(u), 2, method="lpv", kp="bounded")
    print(
        f"\ncertified: {n_random} of {len(cand)} pre-filtered random sets, {len(certified) - n_random} of 4 "
        "boundary points"
    )
    assert len(certified) >= 2  # the test has teeth
    scs = family_scenarios(small, 10, seed=0, horizon=3.0)
    # the bound the proof implies (tube or ellipsoid), inside the certified region: the sharper target
    fc = family_check(
        [s for s, _ in certified], scs, np.array([c.implied.as_array() * (1.0 + 1e-9) for _, c in certified])
    )
    assert fc.settled.all() and fc.inside.all(), fc.max_ratio


def test_the_tube_bounds_the_simulated_hold_and_is_tighter_than_the_ellipsoid() -> None:
    """The hold's implied region (the tube around the nominal response where it is tighter than the ellipsoid)
    bounds every tick of the nonlinear arm on the family's tasks, offset corners at both payload ends
    included, and is tight: the fast functionals (Dy, De, z), which the ellipsoid overstated 5-14x, come
    within a factor 2 of the simulated maxima."""
    from scara_gym.stability.setpoint.lpv.loop import exogenous_gains, tube_implied

    s = _neighbourhood(300, seed=1)[28]
    c = certify_setpoint(s, HOLD0, method="lpv", kp="bounded")
    assert c.certified and c.implied is not None
    scs = family_scenarios(HOLD0, 10, seed=0, horizon=3.0)
    implied = c.implied.as_array()
    fc = family_check([s], scs, implied * (1.0 + 1e-9), start_deg=HOLD0.start_deg)
    assert fc.inside.all() and fc.settled.all(), fc.max_ratio
    assert fc.max_ratio.max() > 0.5  # the bound is attained within a factor 2 by some task and functional
    # against the ellipsoid alone, for the region the certificate names
    loop = build_loop(s, HOLD0, c.region, THESIS_ARM, 1e-3, 10.0, np.ones(2), "bounded")
    found = lyapunov_candidate(loop, 1.0 - 0.2 * (1.0 - loop.rad_max), None)
    assert found is not None
    P, _, rho = found
    L = np.linalg.cholesky(P)
    tube = tube_implied(loop, HOLD0, P, rho, exogenous_gains(loop, HOLD0, THESIS_ARM, L)[1], 1e-3)
    assert tube is not None
    assert tube_implied(loop, local_family(0.0, 0.0), P, rho, 0.0, 1e-3) is None  # a hold without offsets
    # a profile longer than the tube follows: the tail could not assume it has ended, so the ellipsoid alone
    assert tube_implied(loop, local_family(0.0, 0.5, duration=61.0), P, rho, 0.0, 1e-3) is None
    assert tube_implied(loop, local_family(0.0, 0.5, duration=1.0), P, rho, 0.0, 1e-3) is not None
    from scara_gym.stability.setpoint.assessment import functional_norms
    from scara_gym.stability.setpoint.ldi import containment_bound, reference_gain

    ell = containment_bound(HOLD0, L, 1e-3, rho, reference_gain(HOLD0, loop.intervals, L), 0.0) * functional_norms(
        np.linalg.inv(L), loop.rows_z
    )
    assert np.all(tube[1:3] < 0.6 * ell[1:3])  # Dy and De: 0.34-0.55 of the ellipsoid's bound (measured)


def test_a_certified_move_stays_in_its_tube_on_the_nonlinear_arm() -> None:
    """A move (goals within 0.5 deg of 0 deg, 0-0.1 kg): the tube follows the nominal response to the profile
    (its convention reproduces the kernel, test_setpoint_loop_matrix_reproduces_the_kernel's), and every tick
    of the nonlinear arm on the family's tasks stays within the implied bound and settles."""
    s = _neighbourhood(300, seed=1)[28]
    fam = local_family(0.0, 0.5, payload=(0.0, 0.1))
    c = certify_setpoint(s, fam, method="lpv", kp="bounded")
    assert c.certified and c.implied is not None
    scs = family_scenarios(fam, 16, seed=0, horizon=3.0)
    fc = family_check([s], scs, c.implied.as_array() * (1.0 + 1e-9), start_deg=fam.start_deg)
    assert fc.inside.all() and fc.settled.all(), fc.max_ratio
    assert fc.max_ratio.max() > 0.5  # tight: measured 0.90


def test_the_tube_nominal_reproduces_the_kernel_on_a_move() -> None:
    """The set-point shift's convention behind the tube (x~(n+1) = A x~(n) - (s(n+1) - s(n)) x*'(g), set point
    g s(n) at tick n): a linear I-PD on the frozen-inertia plant follows the kernel's move to rounding."""
    from scara_gym.kernel import Scenario, simulate
    from scara_gym.presets import THESIS_IPD
    from scara_gym.stability.setpoint.ldi import IQ, IU, IY, N_STATE
    from scara_gym.trajectory import Move
    from tests.test_stability_setpoint import linear_ipd_loop

    A, k = linear_ipd_loop()
    g, n = np.array([0.5, -0.3]), 1500
    s = Move(0.0, 1.0, 1.0).sample(n + 2, 1e-3)
    dref = np.zeros(N_STATE)
    for j in (0, 1):
        dref[IQ + j], dref[IU + j], dref[IY + j] = g[j] * DEG, k["kP1"][j] * g[j], g[j]
    x, ys = np.zeros(N_STATE), np.empty((n, 2))
    for i in range(n):
        ys[i] = x[IQ : IQ + 2] / DEG + g * s[i]
        x = A @ x - (s[i + 1] - s[i]) * dref
    r = simulate(
        THESIS_IPD, Scenario(plant="linear", horizon=n * 1e-3, reference=(Move(0.0, g[0], 1.0), Move(0.0, g[1], 1.0)))
    )
    assert np.max(np.abs(ys - r.q)) < 1e-9 * 0.3 and np.max(np.abs(r.q)) > 0.3
