"""Stability analysis, part 2: the sound certificate, the loop model behind it, the local test, the empirical
check, the tuning constraints, and the randomised neighbourhood of the thesis preset."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from scara_gym.controllers import FUZZY_FIELDS, FuzzyIPDConstants
from scara_gym.errors import ParameterError
from scara_gym.kernel import Scenario, simulate
from scara_gym.params import DEG, THESIS_PAYLOAD_KG
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, thesis_neighbourhood
from scara_gym.stability import (
    CONSTRAINT_CAP,
    CircleCriterion,
    SectorRegion,
    certify,
    certify_box,
    constraint_values,
    discrete_plant,
    empirical_check,
    local_stability,
    loop_system,
    random_scenarios,
    thesis_test,
)
from scara_gym.stability.circle.sectors import rate_bounds as _rate_bounds
from scara_gym.trajectory import Move

HOLD_ZERO = Move(0.0, 0.0, 1.0)


def _lti_response(sys_A: np.ndarray, x0: np.ndarray, n: int, C: np.ndarray) -> np.ndarray:
    out = np.empty((n, C.shape[0]))
    x = x0.copy()
    for k in range(n):
        out[k] = C @ x
        x = sys_A @ x
    return out


@pytest.mark.parametrize(("laws", "amp"), [(THESIS_IPD, 0.01), (THESIS_FUZZY, 1e-4)], ids=["ipd", "fuzzy-small"])
def test_loop_model_matches_the_kernel(laws: tuple, amp: float) -> None:
    """The certificate's LTI loop (nominal gains, w = 0) reproduces the kernel on the linear plant: exactly
    for the I-PD, to second order in the amplitude for the fuzzy law (F = H/4 sum x/L + O(x^2))."""
    plant = discrete_plant("linear")
    if isinstance(laws[0], FuzzyIPDConstants):
        coefs = [(c.K1 / c.L_e, c.K2 / c.L_De, c.K3 / c.L_y, c.K4 / c.L_Dy) for c in laws]
        centers = np.array([laws[0].H_I / 4, laws[1].H_I / 4, laws[0].H_PD / 4, laws[1].H_PD / 4, 1.0, 1.0])
    else:
        coefs = [(g.digital[0], -g.digital[1], g.digital[2], g.digital[3]) for g in laws]
        centers = np.ones(6)
    sys = loop_system(coefs, centers, plant)
    n = 1500
    q0 = (amp, -0.5 * amp)
    x0 = np.zeros(sys.A.shape[0])
    x0[:2] = np.array(q0) * DEG
    y_lti = _lti_response(sys.A, x0, n, np.hstack([plant.C, np.zeros((2, 6))]))
    r = simulate(laws, Scenario(plant="linear", horizon=n * 1e-3, reference=HOLD_ZERO, q0_deg=q0))
    err = np.max(np.abs(y_lti - r.q))
    assert err <= (1e-8 if amp == 0.01 else 1e-3) * amp  # amplitudes small enough not to saturate (K4 Dy(0))
    assert np.max(np.abs(r.q)) > 0.2 * amp  # the response is not trivially zero


def test_certifies_the_linear_cdm_ipd_loop() -> None:
    # the degenerate sector: no map deviation; without saturation the certificate is the loop's stability
    c = certify(THESIS_IPD, sat_lower=1.0)
    assert c.certified and c.margin == 1.0 and c.spectral_radius < 1.0
    assert all(s.radius == 0.0 for s in c.sectors)
    # with the saturation in a sector [eps, 1]: certified down to eps ~ 0.13 (|u_I - u_PD| <= 62 V)
    s = certify(THESIS_IPD)
    assert s.certified and 0.0 < s.sat_lower < 0.2 and s.margin > 1e-3
    assert s.region["|u_I1 - u_PD1| max [V]"] == pytest.approx(8.0 / s.sat_lower)
    assert not certify(THESIS_IPD, sat_lower=0.0).certified  # the integrating loop cannot be certified globally
    assert not certify(THESIS_IPD, sat_lower=s.sat_lower / 2).certified
    for kw in ({"plant": "decoupled"}, {"payload": THESIS_PAYLOAD_KG}, {"q2_deg": 60.0}, {"joints": "1"}):
        assert certify(THESIS_IPD, sat_lower=0.5, **kw).certified, kw  # type: ignore[arg-type]


def test_thesis_preset_is_not_certified_and_is_unstable_at_zero() -> None:
    """The fuzzy preset's linearisation at the origin (H/4 slopes) is unstable: the certificate must refuse it,
    and the kernel shows a hold at 0 deg diverging from a 0.01 deg offset while a hold at 90 deg converges."""
    c = certify(THESIS_FUZZY)
    assert not c.certified and c.linear_equivalent_radius > 1.0
    assert local_stability(THESIS_FUZZY, (0.0, 0.0)).unstable
    at90 = local_stability(THESIS_FUZZY, (90.0, 90.0))
    assert at90.stable and at90.spectral_radius < 0.999
    r0 = simulate(THESIS_FUZZY, Scenario(plant="nonlinear", horizon=10.0, reference=HOLD_ZERO, q0_deg=(0.01, 0.01)))
    amp = np.abs(r0.q[-1000:, 0]).max()
    assert amp > 1.0  # grew 100-fold
    r90 = simulate(THESIS_FUZZY, Scenario(plant="nonlinear", horizon=10.0))
    assert np.abs(r90.e[-1000:]).max() < 1e-6


def test_certificate_hypotheses_and_sectors() -> None:
    c = certify(THESIS_FUZZY, sat_lower=1.0)
    sec = {s.channel: s for s in c.sectors}
    assert sec["I1"].lower == pytest.approx(205 / 4) and sec["PD1"].upper == pytest.approx(100 / 2)
    assert c.region["R_y1"] == pytest.approx(0.6332 * 135 / 75)
    # the a-priori rate bound: |Dy| <= v_sat * l1-norm of v -> Dy, at least the steady saturated speed
    dy1 = _rate_bounds(discrete_plant("linear"), 8.0)[0]
    assert dy1 >= 8.0 * 181.89e-3 and c.region["|Dy1| max [deg/tick]"] == dy1
    g = certify(THESIS_FUZZY, region=None, sat_lower=1.0)
    assert {s.channel: s.lower for s in g.sectors}["PD1"] == 0.0  # the global sector admits phi = 0
    tight = certify(THESIS_FUZZY, region=SectorRegion(y_max_deg=100.0, dy_max_deg=0.5), sat_lower=1.0)
    assert {s.channel: s.upper for s in tight.sectors}["PD2"] < 55.0
    lin = certify(THESIS_IPD, sat_lower=0.5, center="linear")
    assert lin.certified and lin.margin < certify(THESIS_IPD, sat_lower=0.5).margin  # off-centre is weaker
    with pytest.raises(ParameterError, match="sat_lower"):
        certify(THESIS_IPD, sat_lower=1.5)
    with pytest.raises(ParameterError, match="plant"):
        certify(THESIS_IPD, "nonlinear")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="q2_deg"):
        discrete_plant("decoupled", q2_deg=10.0)
    # conditional integration is not modelled: only the unsaturated-actuator certificate applies
    aw = tuple(dataclasses.replace(g, anti_windup=True) for g in THESIS_IPD)
    assert certify(aw).sat_lower == 1.0
    with pytest.raises(ParameterError, match="anti_windup"):
        certify(aw, sat_lower=0.5)


def test_certify_is_the_circle_criterion_object_with_its_keywords() -> None:
    """The functions build one CircleCriterion from their keywords and one plant: the same certificate, field for
    field; the object refuses an option out of its range when it is made, naming it."""
    opts = {"sat_lower": 0.5, "center": "linear", "n_grid": 100}
    plant = discrete_plant("linear", q2_deg=60.0)
    assert CircleCriterion(**opts).certify(THESIS_IPD, plant) == certify(THESIS_IPD, q2_deg=60.0, **opts)  # type: ignore[arg-type]
    lo = tuple(c.replace(H_I=0.9 * c.H_I, H_PD=0.9 * c.H_PD) for c in THESIS_FUZZY)
    box = CircleCriterion(sat_lower=1.0).certify_box(lo, THESIS_FUZZY, discrete_plant("linear"))
    assert box == certify_box(lo, THESIS_FUZZY, sat_lower=1.0)
    for field, value in (("v_sat", 0.0), ("min_margin", -1.0), ("center", "mid"), ("n_grid", 10), ("sat_lower", 2.0)):
        with pytest.raises(ParameterError, match=field):
            CircleCriterion(**{field: value})  # type: ignore[arg-type]


def test_grid_value_is_confirmed_by_the_hamiltonian() -> None:
    c = certify(THESIS_IPD, sat_lower=0.3)
    assert c.gain_grid <= c.gain <= c.gain_grid * (1 + 1e-4)
    coarse = certify(THESIS_IPD, sat_lower=0.3, n_grid=60)
    assert coarse.gain == pytest.approx(c.gain, rel=1e-4)  # the proof does not depend on the grid density


def test_empirical_check_is_seeded_and_separates_the_presets() -> None:
    a, b = random_scenarios(6, seed=4), random_scenarios(6, seed=4)
    assert a == b and random_scenarios(6, seed=5) != a
    assert a[0].name.startswith("thesis") and a[1].payload == THESIS_PAYLOAD_KG
    assert all(s.plant == "nonlinear" and s.disturbances for s in a[2:])
    # the thesis task and a hold at 0 deg from a 5 deg offset (where the fuzzy preset is locally unstable)
    scs = (a[0], Scenario(horizon=10.0, reference=HOLD_ZERO, q0_deg=(5.0, -5.0), name="hold at 0"))
    emp = empirical_check([THESIS_IPD, THESIS_FUZZY], scs)
    assert emp.settled_episode[:, 0].all()  # both presets do the thesis task
    assert emp.settled[0] and emp.bounded[0]  # the CDM I-PD holds at 0
    assert not emp.settled_episode[1, 1] and emp.tail_error[1, 1] > 1.0  # the fuzzy preset oscillates away
    assert emp.fraction_settled == 0.5
    w = emp.worst
    assert w["set"] == 1 and w["scenario"] == "hold at 0" and w["max_error_deg"] == emp.max_error.max()
    with pytest.raises(ParameterError, match="tail_s"):
        empirical_check(THESIS_IPD, scs, tail_s=20.0)


def test_constraint_values_sign_convention() -> None:
    th = constraint_values(THESIS_FUZZY, "thesis")
    t = thesis_test(THESIS_FUZZY)
    assert th == pytest.approx((t.joint_products[0] - 1, t.joint_products[1] - 1)) and max(th) < 0
    big = tuple(c.replace(H_PD=c.H_PD * 10) for c in THESIS_FUZZY)
    assert max(constraint_values(big, "thesis")) > 0  # alpha 10x -> product > 1
    assert constraint_values(THESIS_IPD, "sound")[0] < 0  # certified: feasible
    assert constraint_values(THESIS_FUZZY, "sound")[0] > 0  # not certified: infeasible
    assert constraint_values(THESIS_FUZZY, "none") == ()
    unstable = tuple(c.replace(H_PD=c.H_PD / 50) for c in THESIS_FUZZY)
    worse = tuple(c.replace(H_PD=c.H_PD / 500) for c in THESIS_FUZZY)
    rho = certify(unstable, sat_lower=1.0).spectral_radius
    assert rho > 1.0 and constraint_values(unstable, "sound") == pytest.approx((1.0 + 1e3 * (rho - 1.0),))
    assert 1.0 < constraint_values(unstable, "sound")[0] < constraint_values(worse, "sound")[0] < CONSTRAINT_CAP
    with pytest.raises(ParameterError, match="mode"):
        constraint_values(THESIS_FUZZY, "strict")  # type: ignore[arg-type]
    constraint_values(THESIS_FUZZY, "sound")
    t0 = time.perf_counter()
    for _ in range(10):
        constraint_values(THESIS_FUZZY, "sound")
    assert (time.perf_counter() - t0) / 10 < 0.05  # ~10 ms here; generous for a loaded CI machine


_neighbourhood = thesis_neighbourhood
"""The thesis neighbourhood of the README's tables (the lpv tests import it from here)."""


def test_no_certified_set_is_unbounded_in_the_thesis_neighbourhood() -> None:
    sets = _neighbourhood(300, seed=1)
    certs = [certify(s) for s in sets]
    certified = np.array([c.certified for c in certs])
    thesis_ok = np.array([thesis_test(s).satisfied for s in sets])
    emp = empirical_check(sets, n_scenarios=8, seed=0)
    print(
        f"\nneighbourhood of the thesis preset (300 sets): thesis test {thesis_ok.mean():.3f}, sound "
        f"{certified.mean():.3f}, empirically bounded {emp.fraction_bounded:.3f}, settled {emp.fraction_settled:.3f}"
    )
    assert certified.any()  # the test has teeth: some sets are certified ...
    assert not (certified & ~emp.bounded).any()  # ... and every one of them stays bounded
    assert (thesis_ok & ~emp.bounded).any()  # while the thesis test passes sets that diverge
    assert all(math.isfinite(c.margin) or not c.certified for c in certs)


def test_the_neighbourhood_is_seeded_and_within_a_decade_of_the_thesis_preset() -> None:
    a, b = thesis_neighbourhood(20, seed=7), thesis_neighbourhood(20, seed=7)
    assert a == b and a != thesis_neighbourhood(20, seed=8)
    for laws in a:
        for law, ref in zip(laws, THESIS_FUZZY, strict=True):
            r = np.array([getattr(law, k) / getattr(ref, k) for k in FUZZY_FIELDS])
            assert np.all((r >= 0.1) & (r <= 10.0)) and (law.K1, law.K4) == (ref.K1, ref.K4)
    assert thesis_neighbourhood(0, seed=0) == []
    with pytest.raises(ParameterError, match="n must be >= 0"):
        thesis_neighbourhood(-1, seed=0)


def test_the_search_gain_is_the_largest_singular_value() -> None:
    """The D search's sigma_max (Laguerre's iteration on M^H M) agrees with the SVD's to rounding, over scales of
    1e-6 .. 1e6, nearly rank-deficient, rank-one, zero and 1 x 1 matrices and repeated top singular values."""
    from scara_gym.stability.circle.dscale import sv_max

    rng = np.random.default_rng(7)

    def svd(M: np.ndarray) -> np.ndarray:
        return np.linalg.svd(M, compute_uv=False)[:, 0]

    for scale in (1e-6, 1.0, 1e6):
        M = scale * (rng.normal(size=(64, 6, 6)) + 1j * rng.normal(size=(64, 6, 6)))
        M[:8, :, 0] *= 1e-9  # nearly rank-deficient members
        np.testing.assert_allclose(sv_max(M), svd(M), rtol=1e-12)
    U = np.linalg.qr(rng.normal(size=(256, 4, 4)) + 1j * rng.normal(size=(256, 4, 4)))[0]
    V = np.linalg.qr(rng.normal(size=(256, 4, 4)) + 1j * rng.normal(size=(256, 4, 4)))[0]
    for sv in ([2.0, 2.0, 1.0, 0.5], [2.0, 2.0 * (1 - 1e-9), 1.0, 0.0], [3.0] * 4, [1.0, 0.0, 0.0, 0.0]):
        M = U @ (np.array(sv)[None, :, None] * V)
        np.testing.assert_allclose(sv_max(M), sv[0], rtol=1e-12)
    cols = rng.normal(size=(32, 4, 4)) * 10.0 ** rng.uniform(-6, 6, size=(32, 1, 4))  # wide column scales
    np.testing.assert_allclose(sv_max(cols + 0j), svd(cols), rtol=1e-12)
    assert np.array_equal(sv_max(np.zeros((3, 4, 4), complex)), np.zeros(3))
    np.testing.assert_allclose(sv_max(np.array([[[3 - 4j]]])), [5.0], rtol=1e-15)


def test_the_jitted_d_search_takes_the_numpy_searchs_steps() -> None:
    """The coordinate search on log D reaches the same D as the same search written in numpy with LAPACK's
    sigma_max, on the frequency responses of certified and uncertified loops."""
    from scara_gym.params import V_SAT
    from scara_gym.stability.circle.certificate import loop_system
    from scara_gym.stability.circle.dscale import coordinate_search, peak
    from scara_gym.stability.circle.plant import discrete_plant
    from scara_gym.stability.circle.sectors import DEFAULT_REGION, loop_sectors
    from scara_gym.stability.published.norms import freq_response_ss

    def sv(M: np.ndarray) -> np.ndarray:
        return np.sqrt(np.maximum(np.linalg.eigvalsh(np.conj(np.swapaxes(M, 1, 2)) @ M)[:, -1], 0.0))

    def reference(Gs: np.ndarray, d0: np.ndarray) -> np.ndarray:
        logd, step = np.log(d0), 0.7
        cur = float(sv(d0[None, :, None] * Gs / d0[None, None, :]).max())
        for _ in range(12):
            improved = False
            for q in range(logd.size):
                for sign in (1.0, -1.0):
                    trial = logd.copy()
                    trial[q] += sign * step
                    d = np.exp(trial)
                    val = float(sv(d[None, :, None] * Gs / d[None, None, :]).max())
                    if val < cur * (1 - 1e-9):
                        cur, logd, improved = val, trial, True
                        break
            if not improved:
                step *= 0.3
                if step < 1e-3:
                    break
        return logd

    theta = np.concatenate([[0.0], np.geomspace(1e-4, np.pi, 120)])
    plant = discrete_plant("linear")
    for laws in [THESIS_FUZZY, *thesis_neighbourhood(6, seed=3)]:  # the I-PD has no deviating channel
        ls = loop_sectors(tuple(laws), plant, DEFAULT_REGION, "sector", V_SAT, 1.0)
        radii = ls.radii
        sys = loop_system(ls.coefs, ls.centers, plant)
        keep = radii > 0
        assert keep.sum() == 4
        G = radii[keep][None, :, None] * freq_response_ss(
            sys.A, sys.B[:, keep], sys.C[keep], sys.D[np.ix_(keep, keep)], theta
        )
        G = np.ascontiguousarray(G)
        d0 = np.linspace(1.0, 0.5, int(keep.sum()))
        np.testing.assert_allclose(coordinate_search(G, d0), reference(G, d0), rtol=0, atol=1e-9)
        val, i = peak(G, d0)
        s = sv(d0[None, :, None] * G / d0[None, None, :])
        assert i == int(np.argmax(s)) and val == pytest.approx(float(s.max()), rel=1e-13)


def test_peak_below_is_the_peak_or_a_witness_that_it_is_not_below() -> None:
    """peak_below gives peak's value, first argmax and every sigma_max when the peak is below the limit, else a
    sigma_max at or above it (a witness) and -1, from any starting frequency."""
    from scara_gym.stability.circle.dscale import peak, peak_below, scaled_sv_max

    rng = np.random.default_rng(11)
    G = rng.normal(size=(40, 4, 4)) + 1j * rng.normal(size=(40, 4, 4))
    d = np.array([1.0, 0.3, 2.0, 0.7])
    top, itop = peak(G, d)
    G[39] = G[itop]  # the peak attained twice: the first index must win, as np.argmax
    s = scaled_sv_max(G, d)
    for first in (0, itop, 17, 39):
        out = np.full(40, -1.0)
        val, i = peak_below(G, d, np.nextafter(top, np.inf), first, out)
        assert (val, i) == (top, itop) and np.array_equal(out, s)
        for limit in (top, 0.5 * top, s.min()):
            val, i = peak_below(G, d, limit, first, out)
            assert i == -1 and val >= limit and val in s
