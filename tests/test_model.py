"""The arm model reproduces the thesis' published model numbers and obeys the physics' invariants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scara_gym import linear
from scara_gym.dynamics import (
    PLANT_DECOUPLED,
    PLANT_LINEAR,
    PLANT_NONLINEAR,
    derivative,
    jacobians,
    kinetic_energy,
    rk4_step,
    simulate_open_loop,
)
from scara_gym.errors import ParameterError
from scara_gym.params import DEG, P_B1, P_B2, THESIS_ARM, ArmParams

# (5.9) as SPEC section 2 gives it for the reconciled parameter set (4-5 significant digits)
SPEC_59 = {
    "den": [0.03673, 0.4220, 1.0],
    "P11": [28.430, 181.893],
    "P12": [-13.137, 0.0],
    "P21": [-27.290, 0.0],
    "P22": [109.212, 411.036],
}
# (5.10) as printed in the thesis (the ZOH of its printed (5.9))
PRINTED_510 = {
    (0, 0): ([0.0003865, 0.00000181, -0.0003834], [1, -2.989, 2.977, -0.9886]),
    (0, 1): ([-0.0001782, -0.0001775], [1, -1.989, 0.9886]),
    (1, 0): ([-0.0003702, -0.0003688], [1, -1.989, 0.9886]),
    (1, 1): ([0.001483, 0.000001755, -0.001474], [1, -2.989, 2.977, -0.9886]),
}


def _sig_round(x: float, digits: int) -> float:
    return float(f"{x:.{digits - 1}e}")


def test_derived_parameters_match_spec() -> None:
    p = THESIS_ARM
    assert p.J1 == pytest.approx(0.09829963, rel=1e-9)
    assert p.J2 == pytest.approx(0.007936, rel=1e-9)
    assert p.r == pytest.approx(0.01984, rel=1e-9)
    assert p.B_M1 == pytest.approx(0.869084, rel=1e-6)
    assert p.B_M2 == pytest.approx(0.185131, rel=1e-6)
    assert p.K_M1 == pytest.approx(2.759018, rel=1e-6)
    assert p.K_M2 == pytest.approx(1.328117, rel=1e-6)


@pytest.mark.parametrize("field", ["m1", "m2", "l1", "l2", "a1", "a2", "J_M1", "J_M2", "T1", "T2"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_non_positive_parameters_raise_naming_the_field(field: str, bad: float) -> None:
    with pytest.raises(ParameterError, match=field):
        ArmParams(**{field: bad})


def test_negative_payload_raises() -> None:
    with pytest.raises(ParameterError, match="payload"):
        THESIS_ARM.with_payload(-0.1)


def test_linearisation_reproduces_transfer_matrix_59() -> None:
    c = linear.transfer_coefficients(THESIS_ARM)
    np.testing.assert_allclose(c.den, SPEC_59["den"], rtol=1e-3)
    for (i, j), key in zip([(0, 0), (0, 1), (1, 0), (1, 1)], ["P11", "P12", "P21", "P22"], strict=True):
        expected = np.array(SPEC_59[key])
        got = c.num[i][j]
        nz = expected != 0
        np.testing.assert_allclose(got[nz], expected[nz], rtol=1e-3)
        assert np.all(np.abs(got[~nz]) < 1e-9)  # the s of P12, P21 cancels
    # the thesis' own printed (5.9) is within 0.1 % too (its K_M are rounded differently)
    np.testing.assert_allclose(c.den, linear.PRINTED_59_DEN, rtol=1.1e-3)
    np.testing.assert_allclose(c.num[0][0], linear.PRINTED_59_NUM[0][0], rtol=1e-3)
    np.testing.assert_allclose(c.num[1][1], linear.PRINTED_59_NUM[1][1], rtol=1e-3)


def test_transfer_matrix_equals_state_space_frequency_response() -> None:
    """Cross-check: the closed forms of (3.33) against C (sI - A)^-1 B of the linearisation."""
    ss = linear.state_space(THESIS_ARM)
    P = linear.transfer_matrix(THESIS_ARM)
    for w in (0.3, 3.0, 30.0, 300.0):
        H = ss.C @ np.linalg.solve(1j * w * np.eye(4) - ss.A, ss.B)
        for i in range(2):
            for j in range(2):
                assert complex(P[i][j](1j * w)) == pytest.approx(H[i, j], rel=1e-9)


def test_zoh_of_printed_59_reproduces_printed_510_to_its_digits() -> None:
    Pz = linear.zoh(linear.printed_transfer_matrix(), 1e-3)
    for (i, j), (num, den) in PRINTED_510.items():
        got_num = np.ravel(Pz[i][j].num[0][0])
        got_den = np.ravel(Pz[i][j].den[0][0])
        assert [_sig_round(x, 4) for x in got_num] == pytest.approx(num, rel=1e-9)
        assert [_sig_round(x, 4) for x in got_den] == pytest.approx(den, rel=1e-9)


def test_zoh_of_this_model_matches_510_within_model_tolerance() -> None:
    """Our parameter set's P(z) agrees with (5.10) as closely as its P(s) agrees with (5.9) (0.1 %)."""
    Pz = linear.discrete_transfer_matrix(THESIS_ARM, 1e-3)
    for (i, j), (num, den) in PRINTED_510.items():
        got_num = np.ravel(Pz[i][j].num[0][0])
        big = np.abs(np.array(num)) > 1e-5
        np.testing.assert_allclose(got_num[big], np.array(num)[big], rtol=1e-3)
        np.testing.assert_allclose(np.ravel(Pz[i][j].den[0][0]), den, rtol=1e-3)
    # unreduced, P12 carries a zero at z = 1 that cancels the integrator pole
    import control

    g = linear.zoh([[control.tf([-13.137, 0.0], [0.03673, 0.4220, 1.0, 0.0])]], 1e-3)[0][0]
    zeros = np.roots(np.ravel(g.num[0][0]))
    assert np.min(np.abs(zeros - 1.0)) < 1e-6


def test_analytic_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    p = THESIS_ARM.with_payload(0.8).packed()
    for _ in range(20):
        x = rng.uniform([-3, -3, -5, -5], [3, 3, 5, 5])
        v = rng.uniform(-8, 8, 2)
        A, B = jacobians(x, v, p)
        h = 1e-6
        A_fd = np.column_stack(
            [
                (derivative(x + h * e, v, p, PLANT_NONLINEAR) - derivative(x - h * e, v, p, PLANT_NONLINEAR)) / (2 * h)
                for e in np.eye(4)
            ]
        )
        B_fd = np.column_stack(
            [
                (derivative(x, v + h * e, p, PLANT_NONLINEAR) - derivative(x, v - h * e, p, PLANT_NONLINEAR)) / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-6)


def test_linear_plant_is_the_linearisation_at_the_origin() -> None:
    rng = np.random.default_rng(1)
    p = THESIS_ARM.packed()
    A, B = jacobians(np.zeros(4), np.zeros(2), p)
    for _ in range(10):
        x, v = rng.normal(size=4), rng.normal(size=2)
        np.testing.assert_allclose(derivative(x, v, p, PLANT_LINEAR), A @ x + B @ v, rtol=1e-12, atol=1e-12)


def _asymptote(plant: int, joint: int, t_end: float) -> tuple[float, float]:
    """+1 V step on one joint, the other unpowered: slope [deg/s] and time-axis intercept [s] of q."""
    n = round(t_end / 1e-3)
    v = np.zeros((n, 2))
    v[:, joint] = 1.0
    x = simulate_open_loop(np.zeros(4), v, 1e-3, 1, THESIS_ARM.packed(), plant)
    q = x[:, joint] / DEG
    t = np.arange(n + 1) * 1e-3
    slope = (q[-1] - q[-101]) / (t[-1] - t[-101])
    return slope, t[-1] - q[-1] / slope


@pytest.mark.parametrize(("joint", "slope", "intercept"), [(0, 181.89, 0.2657), (1, 411.04, 0.1563)])
def test_identification_experiment_on_the_identified_model(joint: int, slope: float, intercept: float) -> None:
    """Figures 5.2-5.3: the linear(ised) and decoupled models give exactly the identified asymptote."""
    for plant in (PLANT_LINEAR, PLANT_DECOUPLED):
        s, t0 = _asymptote(plant, joint, 6.0)
        assert s == pytest.approx(slope, rel=1e-4)
        assert t0 == pytest.approx(intercept, rel=1e-3)


def test_identification_experiment_on_the_nonlinear_arm() -> None:
    """Joint 1 stepped, joint 2 free: the coupling barely shows (0.1 % slope, 0.5 % intercept).

    (Stepping joint 2 with joint 1 free spins link 2 through several turns; the centrifugal coupling then
    makes its slope oscillate by a few per cent, so the identified numbers are checked on the models above.)
    """
    s, t0 = _asymptote(PLANT_NONLINEAR, 0, 4.0)
    assert s == pytest.approx(181.89, rel=1e-3)
    assert t0 == pytest.approx(0.2657, rel=5e-3)


def test_kinetic_energy_conserved_without_damping_and_input() -> None:
    p = THESIS_ARM.with_payload(0.8).packed()
    p[P_B1] = p[P_B2] = 0.0
    x = np.array([0.1, 0.5, 1.5, -2.0])
    e0 = kinetic_energy(x, p)
    e_max_dev = 0.0
    for _ in range(10_000):  # 10 s at 1 kHz
        rk4_step(x, 0.0, 0.0, 0.0, 0.0, 1e-3, 1, p, PLANT_NONLINEAR)
        e_max_dev = max(e_max_dev, abs(kinetic_energy(x, p) - e0))
    assert e_max_dev / e0 < 1e-6
    assert abs(x[1] - 0.5) > 1.0  # it really moved


def test_kinetic_energy_never_increases_with_damping() -> None:
    p = THESIS_ARM.packed()
    x = np.array([0.0, 0.0, 8.0, -10.0])
    energies = [kinetic_energy(x, p)]
    for _ in range(3000):
        rk4_step(x, 0.0, 0.0, 0.0, 0.0, 1e-3, 1, p, PLANT_NONLINEAR)
        energies.append(kinetic_energy(x, p))
    assert np.all(np.diff(energies) <= 1e-15)
    assert energies[-1] < 1e-3 * energies[0]


def test_rk4_converges_at_fourth_order_against_dop853() -> None:
    p = THESIS_ARM.with_payload(0.8).packed()
    x0 = np.array([0.2, -0.4, 3.0, -4.0])
    v = np.array([5.0, -3.0])
    t_end = 0.4
    ref = solve_ivp(
        lambda t, x: derivative(x, v, p, PLANT_NONLINEAR), (0, t_end), x0, method="DOP853", rtol=1e-13, atol=1e-13
    ).y[:, -1]
    errors = []
    for substeps in (1, 2, 4, 8):
        x = x0.copy()
        for _ in range(40):  # 40 periods of 10 ms
            rk4_step(x, v[0], v[1], 0.0, 0.0, t_end / 40, substeps, p, PLANT_NONLINEAR)
        errors.append(np.max(np.abs(x - ref)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7) and np.all(orders < 4.3), orders


def test_payload_changes_inertia_exactly_as_spec() -> None:
    m = 0.8
    a, b = THESIS_ARM, THESIS_ARM.with_payload(m)
    assert b.J1 - a.J1 == pytest.approx(m * a.l1**2, rel=1e-12)
    assert b.J2 - a.J2 == pytest.approx(m * a.l2**2, rel=1e-12)
    assert b.r - a.r == pytest.approx(m * a.l1 * a.l2, rel=1e-12)
    assert (b.B_M1, b.B_M2, b.K_M1, b.K_M2) == (a.B_M1, a.B_M2, a.K_M1, a.K_M2)
    assert dataclasses.replace(b, payload=0.0) == a


def test_linear_and_nonlinear_models_agree_for_small_motions() -> None:
    p = THESIS_ARM.packed()
    n = 500
    rng = np.random.default_rng(2)
    v = rng.uniform(-1e-3, 1e-3, (n, 2))
    xn = simulate_open_loop(np.zeros(4), v, 1e-3, 1, p, PLANT_NONLINEAR)
    xl = simulate_open_loop(np.zeros(4), v, 1e-3, 1, p, PLANT_LINEAR)
    scale = np.max(np.abs(xl))
    assert scale > 0
    assert np.max(np.abs(xn - xl)) < 1e-5 * scale
    # and they do differ for large motions (the model is really nonlinear)
    v_big = np.full((n, 2), 6.0)
    xn = simulate_open_loop(np.zeros(4), v_big, 1e-3, 1, p, PLANT_NONLINEAR)
    xl = simulate_open_loop(np.zeros(4), v_big, 1e-3, 1, p, PLANT_LINEAR)
    assert np.max(np.abs(xn - xl)) > 1e-2 * np.max(np.abs(xl))


def test_decoupled_models_match_the_identified_time_constants() -> None:
    g1, g2 = linear.decoupled_models(THESIS_ARM)
    assert np.ravel(g1.den[0][0])[0] == pytest.approx(0.2657, rel=1e-12)
    assert np.ravel(g2.den[0][0])[0] == pytest.approx(0.1563, rel=1e-12)
    assert np.ravel(g1.num[0][0])[0] == pytest.approx(181.8928, rel=1e-5)
    assert np.ravel(g2.num[0][0])[0] == pytest.approx(411.0356, rel=1e-5)
