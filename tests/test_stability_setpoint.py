"""Stability analysis, part 3: the gradient boxes of the fuzzy map (the LDI behind the set-point certificate),
the set-point certificate's loop model against the kernel, its graded margin, and the one-way payload."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scara_gym.controllers import pack_controllers
from scara_gym.errors import ParameterError
from scara_gym.kernel import EpisodeBatch, Scenario, simulate
from scara_gym.params import DEG, THESIS_ARM, THESIS_PAYLOAD_KG
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.stability import certify, certify_box, discrete_plant, map_grid
from scara_gym.stability.setpoint.certify import SMALL_REGION, certify_setpoint
from scara_gym.stability.setpoint.family import THESIS_FAMILY, TaskFamily
from scara_gym.stability.setpoint.ldi import IQ, N_STATE, coefficient_intervals
from scara_gym.stability.setpoint.ldi import loop_matrices as _loop
from scara_gym.stability.setpoint.ldi import plant_nodes as _nodes
from scara_gym.stability.setpoint.slopes import gradient_box
from scara_gym.trajectory import Move
from tests.test_stability_certificate import _neighbourhood


def test_gradient_box_contains_every_gradient_of_the_map() -> None:
    """Central differences of the jitted map on a 61 x 61 grid of random boxes (inside, across and outside the
    inner square, wide and thin) never leave the closed-form bounds."""
    rng = np.random.default_rng(0)
    h, worst, widths = 1e-7, 0.0, []
    for _ in range(400):
        c = rng.uniform(-2.0, 2.0, 2)
        w = rng.uniform(0.0, 1.5, 2) * rng.choice([1.0, 0.01], 2)
        a, b = (c[0] - w[0], c[0] + w[0]), (c[1] - w[1], c[1] + w[1])
        (alo, ahi), (blo, bhi) = gradient_box(2.0, a, b)
        x1, x2 = np.linspace(*a, 61), np.linspace(*b, 61)
        Fa = (map_grid(x1 + h, 1.0, x2, 1.0, 2.0) - map_grid(x1 - h, 1.0, x2, 1.0, 2.0)) / (2 * h)
        Fb = (map_grid(x1, 1.0, x2 + h, 1.0, 2.0) - map_grid(x1, 1.0, x2 - h, 1.0, 2.0)) / (2 * h)
        worst = max(worst, alo - Fa.min(), Fa.max() - ahi, blo - Fb.min(), Fb.max() - bhi)
        widths.append(ahi - alo)
    assert worst < 1e-6  # finite-difference rounding only
    assert min(widths) < 0.05 < max(widths)  # the boxes are not trivially the global [0, 3H/2]


def test_gradient_box_closed_forms_at_the_thesis_points() -> None:
    H = 100.0
    (alo, ahi), (blo, bhi) = gradient_box(H, (0.0, 0.0), (0.0, 0.0))
    assert alo == ahi == blo == bhi == H / 4  # the linearisation at the origin
    a90 = 0.6332 * 90 / 75  # joint 1's PD input at 90 deg
    (alo, ahi), _ = gradient_box(H, (a90, a90), (0.0, 0.0))
    assert alo == pytest.approx(H / (2 - a90) ** 2) and alo == pytest.approx(0.6503 * H, rel=1e-3)
    # over the whole set-point band 0..90 deg: from H/4 (unstable at 0 deg) to ~0.65 H
    (alo, ahi), _ = gradient_box(H, (0.0, a90), (0.0, 0.0))
    assert alo == pytest.approx(H / 4) and ahi == pytest.approx(H / (2 - a90) ** 2)
    assert gradient_box(H, (2.0, 3.0), (-0.5, 0.5)) == ((0.0, 0.0), (H / 2, H / 2))  # strip IC5
    assert gradient_box(H, (2.0, 3.0), (2.0, 3.0)) == ((0.0, 0.0), (0.0, 0.0))  # corner IC6
    with pytest.raises(ParameterError, match="ordered"):
        gradient_box(H, (1.0, 0.0), (0.0, 0.0))


def linear_ipd_loop() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The certificate's error-coordinate loop of the thesis I-PD (node q2 = 0, no payload, psi = 1) and its
    (point) coefficients: the kernel's loop on the frozen-inertia ('linear') plant."""
    nodes = _nodes(THESIS_ARM, -1e-6, 1e-6, 0.0, 0.0, 1e-3, 1.0, 1.0)
    iv = [coefficient_intervals(THESIS_IPD[j], j, THESIS_FAMILY, SMALL_REGION) for j in (0, 1)]
    k = {n: np.array([iv[j][n][0] for j in (0, 1)]) for n in ("kI1", "kI2", "kP1", "kP2")}
    return _loop(nodes.A[0], nodes.B[0], k["kI1"], k["kI2"], k["kP1"], k["kP2"], np.ones(2)), k


def test_setpoint_loop_matrix_reproduces_the_kernel() -> None:
    """The certificate's error-coordinate loop (node q2 = 0, no payload, psi = 1) is the kernel's loop on the
    frozen-inertia ('linear') plant: a hold at 0 deg from a small offset agrees to rounding."""
    A, _ = linear_ipd_loop()
    q0 = (0.01, -0.005)
    x = np.zeros(N_STATE)
    x[IQ : IQ + 2] = np.array(q0) * DEG
    n = 1500
    ys = np.empty((n, 2))
    for i in range(n):
        ys[i] = x[IQ : IQ + 2] / DEG
        x = A @ x
    r = simulate(THESIS_IPD, Scenario(plant="linear", horizon=n * 1e-3, reference=Move(0.0, 0.0, 1.0), q0_deg=q0))
    assert np.max(np.abs(ys - r.q)) < 1e-9 * 0.01
    assert np.max(np.abs(r.q)) > 0.002  # not trivially zero


def test_setpoint_certificate_margin_is_graded_and_the_thesis_preset_is_refused() -> None:
    c = certify_setpoint(THESIS_FUZZY)
    assert not c.certified and c.margin < 0 and math.isfinite(c.margin)
    text = c.describe()
    assert "goals in [0, 90] deg" in text and "payload 0-1 kg" in text and "not certified" in text
    margins = [certify_setpoint(s, method="lyapunov", iterations=1).margin for s in _neighbourhood(6, seed=1)]
    assert all(math.isfinite(m) for m in margins) and len(set(margins)) == len(margins)  # graded, no flat cap
    with pytest.raises(ParameterError, match="goal_deg"):
        TaskFamily(goal_deg=((90.0, 0.0), (0.0, 90.0)))
    with pytest.raises(ParameterError, match="method"):
        certify_setpoint(THESIS_IPD, method="sdp")


def test_discrete_plant_takes_the_payload_one_way_only() -> None:
    a = discrete_plant("linear", payload=THESIS_PAYLOAD_KG)
    b = discrete_plant("linear", arm=THESIS_ARM.with_payload(THESIS_PAYLOAD_KG))
    assert np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B)
    assert not np.array_equal(a.A, discrete_plant("linear").A)  # the payload matters
    same = discrete_plant("linear", payload=0.8, arm=THESIS_ARM.with_payload(0.8))  # the same value: one meaning
    assert np.array_equal(same.A, a.A)
    with pytest.raises(ParameterError, match="payload is given twice"):
        discrete_plant("linear", payload=0.5, arm=THESIS_ARM.with_payload(0.8))


def _h_box(laws: tuple, f: float) -> tuple[tuple, tuple]:
    lo = tuple(c.replace(H_I=c.H_I / f, H_PD=c.H_PD / f) for c in laws)
    hi = tuple(c.replace(H_I=c.H_I * f, H_PD=c.H_PD * f) for c in laws)
    return lo, hi


def test_certify_box_covers_switching_among_the_h_box() -> None:
    """A box of H_I, H_PD (the channels fixed): a point box is the law's own certificate, a certified box
    certifies its corners, a wide one is refused, and switching among the corners stays bounded."""
    s = next(x for x in _neighbourhood(300, seed=1) if certify(x).certified)
    assert certify_box(s, s).margin == pytest.approx(certify(s).margin, rel=1e-9)
    lo, hi = _h_box(s, 1.05)
    box = certify_box(lo, hi)
    assert box.certified
    assert certify(lo).certified and certify(hi).certified
    assert not certify_box(*_h_box(s, 3.0)).certified  # x/÷ 3 is too wide
    assert not certify_box(*_h_box(THESIS_FUZZY, 1.001)).certified  # the preset itself is unstable at 0 deg
    # switching every 50 ms between the corners on the linear plant, holding at 0 from a 5 deg offset: bounded
    eb = EpisodeBatch(1, 8000)
    eb.load(0, Scenario(plant="linear", horizon=8.0, reference=Move(0.0, 0.0, 1.0), q0_deg=(5.0, -5.0)))
    corners = [pack_controllers(lo)[None], pack_controllers(hi)[None]]
    for k in range(160):
        eb.advance(corners[k % 2], 50)
    assert not eb.diverged()[0] and abs(eb.state[0, 0]) / DEG < 5.0


def test_certify_box_refuses_boxes_it_cannot_handle() -> None:
    with pytest.raises(ParameterError, match="H_I and H_PD only"):
        certify_box(THESIS_FUZZY, tuple(c.replace(L_y=c.L_y * 2) for c in THESIS_FUZZY))
    with pytest.raises(ParameterError, match=r"lo\.H_I <= hi\.H_I"):
        certify_box(*reversed(_h_box(THESIS_FUZZY, 1.1)))
    with pytest.raises(ParameterError, match="linear I-PD"):
        certify_box(THESIS_IPD, (THESIS_IPD[0], THESIS_IPD[0]))
    assert certify_box(THESIS_IPD, THESIS_IPD, sat_lower=0.5).certified
