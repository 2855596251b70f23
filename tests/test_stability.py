"""Stability analysis, part 1: the thesis' small-gain test (Table 5.1, 0.4747), the true plant norm, and the
fuzzy maps' true gains measured on the maps themselves."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest

from scara_gym.controllers import FuzzyIPDConstants
from scara_gym.errors import ParameterError
from scara_gym.fuzzy.regions import max_gains
from scara_gym.linear import discrete_transfer_matrix, printed_transfer_matrix, zoh
from scara_gym.params import THESIS_ARM
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.stability import (
    IC_GROUPS,
    THESIS_CONTROLLER_NORM,
    THESIS_PLANT_NORM,
    THESIS_PRODUCT,
    THESIS_TABLE_51,
    crossing_frequencies,
    gain_table,
    hinf_norm,
    map_bounds,
    map_grid,
    numeric_map_bounds,
    plant_norm_report,
    printed_510_matrix,
    sector_bounds,
    sigma_max,
    table44,
    tf_matrix_hinf,
    thesis_test,
)
from scara_gym.stability.published.norms import PRINTED_510, freq_response_ss, hinf_below

# ----------------------------------------------------------------------------------- Table 5.1, 0.4747


@pytest.mark.parametrize("j", [0, 1])
def test_thesis_mode_reproduces_table_51_to_the_4th_decimal(j: int) -> None:
    rows = table44(THESIS_FUZZY[j], "thesis")
    assert tuple(r.group for r in rows) == IC_GROUPS
    for r, published in zip(rows, THESIS_TABLE_51[j], strict=True):
        # joint 1's IC5/IC9 computes to 21.45116 (printed 21.4511): one unit of the last digit
        tol = 1.2e-4 if (j == 0 and r.group == "IC5,IC9") else 0.5e-4
        assert abs(r.total - published) <= tol, (r.group, r.total, published)
    assert round(table44(THESIS_FUZZY[0], "thesis")[1].total, 4) == 21.4512


def test_printed_mode_differs_only_in_ic7_ic11_by_the_factor_of_two() -> None:
    for j in (0, 1):
        th, pr = table44(THESIS_FUZZY[j], "thesis"), table44(THESIS_FUZZY[j], "printed")
        for a, b in zip(th, pr, strict=True):
            assert a.alpha_I == b.alpha_I
            if a.group == "IC7,IC11":
                assert b.alpha_PD == pytest.approx(2.0 * a.alpha_PD, rel=1e-12)
            else:
                assert a.alpha_PD == b.alpha_PD
    assert table44(THESIS_FUZZY[0], "printed")[2].total == pytest.approx(27.1733, abs=5e-5)


def test_the_printed_product_0_4747_and_the_plant_norm_it_implies() -> None:
    t = thesis_test(THESIS_FUZZY)
    assert round(t.controller_norm, 4) == THESIS_CONTROLLER_NORM == 26.4813
    assert t.joint_norms[1] == t.controller_norm  # joint 2, IC5/IC9
    assert round(t.product, 4) == 0.4740  # with the printed 0.0179
    assert round(t.implied_plant_norm, 5) == 0.01793
    assert round(t.controller_norm * t.implied_plant_norm, 4) == THESIS_PRODUCT
    assert round(t.controller_norm * 0.01793, 4) == 0.4748  # the 5-digit norm overshoots: 0.017926 it is
    assert t.satisfied and t.plant_norm == THESIS_PLANT_NORM


def test_derived_reading_is_the_tight_bound_twice_the_printed_inner_value() -> None:
    for c in THESIS_FUZZY:
        th, de = table44(c, "thesis"), table44(c, "derived")
        assert de[0].alpha_I == pytest.approx(2.0 * th[0].alpha_I, rel=1e-12)
        assert de[0].alpha_PD == pytest.approx(2.0 * th[0].alpha_PD, rel=1e-12)
        assert de[1] == th[1]  # IC5/IC9 as printed
        assert de[2].alpha_PD == pytest.approx(c.H_PD * c.K3 / (2 * c.L_y))


def test_linear_ipd_has_one_group_and_bad_inputs_raise() -> None:
    rows = table44(THESIS_IPD[0])
    K1, K2, K3, K4 = THESIS_IPD[0].digital
    assert len(rows) == 1 and rows[0].total == pytest.approx(K1 + K2 + K3 + K4)
    with pytest.raises(ParameterError, match="mode"):
        table44(THESIS_FUZZY[0], "exact")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="plant_norm"):
        thesis_test(THESIS_FUZZY, plant_norm=0.0)


# ------------------------------------------------------------------------------ the fuzzy maps' gains


@pytest.mark.parametrize("c", THESIS_FUZZY, ids=["joint1", "joint2"])
def test_ic_group_gains_against_the_maps_own_slopes(c: FuzzyIPDConstants) -> None:
    """Finite differences of the jitted map on a dense grid vs Table 4.4's coefficients and ours."""
    for L1, L2, H, K1, K2, name in ((c.L_e, c.L_De, c.H_I, c.K1, c.K2, "I"), (c.L_y, c.L_Dy, c.H_PD, c.K3, c.K4, "PD")):
        num = numeric_map_bounds(L1, L2, H, n=1201)  # the grid holds |x| = L exactly
        exact = map_bounds(L1, L2, H)
        rg = max_gains(L1, L2, H)  # the fuzzy package's closed forms
        h = 3.0 * 2 / 1200  # grid step in units of L
        # the origin slopes are the printed IC1-IC4 coefficients: alpha = H K1/(4 L1) + H K2/(4 L2)
        printed = table44(c, "printed")[0]
        alpha = printed.alpha_I if name == "I" else printed.alpha_PD
        assert K1 * num.origin_slope[0] + K2 * num.origin_slope[1] == pytest.approx(alpha, rel=1e-6)
        # but the map is steeper: sup |dF/dx| = 3H/(2L) = 6x the origin slope, approached in IC1-IC4
        assert num.group_slopes["IC1-IC4"][0] == pytest.approx(exact.max_slope[0], rel=4 * h)
        assert num.group_slopes["IC1-IC4"][0] <= exact.max_slope[0] * (1 + 1e-9)
        assert exact.max_slope == pytest.approx(rg.max_slope) and exact.max_slope[0] == 6 * exact.origin_slope[0]
        # IC5/IC9: slope H/(2 L2) in x2 (Table 4.4's H K2/(2 L_De) is right); IC7/IC11: H/(2 L1) in x1 (K1, not K2)
        assert num.group_slopes["IC5,IC9"] == pytest.approx((0.0, H / (2 * L2)), abs=1e-6 * H / L2)
        assert num.group_slopes["IC7,IC11"] == pytest.approx((H / (2 * L1), 0.0), abs=1e-6 * H / L1)
        assert num.group_slopes["IC6,IC8,IC10,IC12"] == (0.0, 0.0)
        derived = table44(c, "derived")[2]
        assert K1 * num.group_slopes["IC7,IC11"][0] == pytest.approx(
            derived.alpha_I if name == "I" else derived.alpha_PD, rel=1e-6
        )
        # sector: |F| <= (H/(2 L1))|x1| + (H/(2 L2))|x2|, tight; phi = F / sigma in [0, H/2], [H/4, H/2] inside
        assert num.sector == pytest.approx(exact.sector, rel=1e-9)
        assert exact.sector == pytest.approx(rg.sector, rel=1e-12)
        assert num.phi_range[0] >= -1e-12 and num.phi_range[1] == pytest.approx(H / 2, rel=1e-9)
        assert num.phi_range[0] == pytest.approx(0.0, abs=1e-9 * H)
        assert num.phi_range_inner[0] >= H / 4 * (1 - 1e-12)
        assert num.phi_range_inner[0] == pytest.approx(H / 4, rel=h)  # attained at the origin
        assert num.bound == pytest.approx(H)


@pytest.mark.parametrize(
    ("R1", "R2"), [(0.5, 0.5), (1.0, 1.0), (1.0, 0.4), (1.5, 0.3), (3.0, 0.8), (0.2, 2.5), (1.2, 1.0), (2.0, 2.0)]
)
def test_sector_bounds_are_exact_on_every_box(R1: float, R2: float) -> None:
    H, L1, L2 = 3.0, 2.0, 0.5
    lo, hi = sector_bounds(H, R1, R2)
    x1 = np.linspace(-R1 * L1, R1 * L1, 1201)
    x2 = np.linspace(-R2 * L2, R2 * L2, 1201)
    F = map_grid(x1, L1, x2, L2, H)
    sig = x1[:, None] / L1 + x2[None, :] / L2
    ok = np.abs(sig) > 1e-9
    phi = F[ok] / sig[ok]
    assert phi.min() >= lo - 1e-12 and phi.max() <= hi + 1e-12  # sound
    assert phi.min() == pytest.approx(lo, abs=2e-3 * H) and phi.max() == pytest.approx(hi, abs=2e-3 * H)  # tight
    assert np.all(np.abs(F[~ok]) <= 1e-12 * H)  # sigma = 0 -> F = 0: the sector form F = phi sigma is exact


def test_sector_bounds_global_and_validation() -> None:
    assert sector_bounds(4.0, None) == (0.0, 2.0)
    assert sector_bounds(4.0, 1.0) == (1.0, 2.0)
    with pytest.raises(ParameterError, match="R1"):
        sector_bounds(4.0, 0.0)


def test_gain_table_in_controller_units() -> None:
    c = THESIS_FUZZY[1]
    g = gain_table(c)
    assert g.origin_PD[0] + g.origin_PD[1] == pytest.approx(table44(c, "printed")[0].alpha_PD)
    assert g.slope_PD == pytest.approx((6 * g.origin_PD[0], 6 * g.origin_PD[1]))
    assert g.sector_I == pytest.approx((c.H_I * c.K1 / (2 * c.L_e), c.H_I * c.K2 / (2 * c.L_De)))


# -------------------------------------------------------------------------------------- plant norms


def test_hinf_of_the_plant_510_is_infinite() -> None:
    P = discrete_transfer_matrix(THESIS_ARM)
    assert tf_matrix_hinf(P) == math.inf
    assert tf_matrix_hinf(printed_510_matrix()) == math.inf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # python-control warns about the pole on the circle
        assert control.norm(P[1][1], p="inf") == math.inf  # an independent opinion agrees
    # the grid "norm" grows without bound towards DC: no supremum
    s = sigma_max(P, np.array([1e-3, 1e-2, 1e-1, 1.0]))
    assert np.all(np.diff(s) < 0) and s[0] > 1e3


def test_sigma_max_crosses_0_0179_near_66_hz_and_printed_roots_leave_the_unit_circle() -> None:
    rep = plant_norm_report()
    assert rep.hinf == math.inf and rep.hinf_printed == math.inf
    assert len(rep.crossing_hz) == 1 and rep.crossing_hz[0] == pytest.approx(66.0, abs=0.5)
    assert rep.crossing_hz_printed59[0] == pytest.approx(rep.crossing_hz[0], abs=0.05)
    f = np.array([rep.crossing_hz[0]])
    assert sigma_max(discrete_transfer_matrix(THESIS_ARM), f)[0] == pytest.approx(0.0179, rel=1e-6)
    assert rep.max_pole == pytest.approx(1.0, abs=1e-9)  # the integrator
    assert max(abs(r) for r in rep.printed_cubic_roots) == pytest.approx(1.085, abs=1e-3)
    assert max(abs(r) for r in rep.printed_quadratic_roots) > 1.0
    # the printed (5.10) is the ZOH of the printed (5.9) to its digits
    Pz = zoh(printed_transfer_matrix())
    for i in range(2):
        for j in range(2):
            num = np.ravel(Pz[i][j].num[0][0])
            assert num == pytest.approx(PRINTED_510[i][j][0], rel=6e-3, abs=2e-8)
    assert rep.implied_norm == pytest.approx(0.017926, abs=1e-6)
    assert crossing_frequencies(discrete_transfer_matrix(THESIS_ARM), 0.01793)[0] < rep.crossing_hz[0]


def test_hinf_norm_is_exact_on_known_systems() -> None:
    # first order b/(z - a): peak b/(1 - a) at DC for a > 0, b/(1 + a) at Nyquist for a < 0
    for a, b in ((0.9, 0.3), (-0.7, 2.0), (0.999, 1e-3)):
        r = hinf_norm(np.array([[a]]), np.array([[1.0]]), np.array([[b]]), np.zeros((1, 1)))
        expect = b / (1 - abs(a))
        assert r.lower <= expect * (1 + 1e-9) and r.upper == pytest.approx(expect, rel=3e-6)
    # a lightly damped MIMO system: the Hamiltonian bound encloses a dense-grid maximum
    rng = np.random.default_rng(3)
    A = np.array([[0.99, 0.12, 0.0], [-0.12, 0.99, 0.0], [0.0, 0.0, 0.5]])
    B, C, D = rng.normal(size=(3, 2)), rng.normal(size=(2, 3)), 0.1 * rng.normal(size=(2, 2))
    r = hinf_norm(A, B, C, D)
    dense = np.linalg.svd(freq_response_ss(A, B, C, D, np.linspace(0, np.pi, 200001)), compute_uv=False)[:, 0].max()
    assert r.lower <= r.upper and dense <= r.upper * (1 + 1e-12)  # the upper bound is proven
    assert r.upper <= dense * (1 + 1e-5)  # and tight
    assert hinf_below(A, B, C, D, dense * 1.001) and not hinf_below(A, B, C, D, dense * 0.999)
    grid = np.linspace(0, np.pi, 200001)
    peak = float(grid[np.argmax(np.linalg.svd(freq_response_ss(A, B, C, D, grid), compute_uv=False)[:, 0])])
    for th in (peak, 0.0, np.pi):  # a known value starts the iteration: a proven bound (or none), never a lower one
        g = float(np.linalg.svd(freq_response_ss(A, B, C, D, np.array([th])), compute_uv=False)[0, 0])
        k = hinf_norm(A, B, C, D, known=(g, th))
        assert dense <= k.upper * (1 + 1e-12) and k.lower <= k.upper
        if th == peak:
            assert k.upper <= dense * (1 + 1e-5)  # started at the peak: as tight as from the grid
    unstable = hinf_norm(np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1)))
    assert unstable.upper == math.inf
