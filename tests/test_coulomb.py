"""Coulomb friction per joint: the smooth-sign term of the nonlinear and decoupled plants against analytic limits
and an independent integrator, bit-for-bit absence at fc = 0, the linearised plant without it, arm files, and the
certificates' refusal by name."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from scara_gym.armfile import arm_to_dict, load_arm, save_arm
from scara_gym.dynamics import (
    PLANT_DECOUPLED,
    PLANT_LINEAR,
    PLANT_NONLINEAR,
    derivative,
    jacobians,
    kinetic_energy,
    simulate_open_loop,
)
from scara_gym.errors import ParameterError
from scara_gym.kernel import Scenario, simulate
from scara_gym.params import COULOMB_STIFFNESS_MAX, DEG, P_B1, P_B2, SAMPLE_TIME, THESIS_ARM, ArmParams
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.tuning.cli import main

FRICTION = dataclasses.replace(THESIS_ARM, fc1=0.3, fc2=0.15)
"""The thesis arm with Coulomb friction: 0.3 and 0.15 N m, about 1/70 of each motor's torque at 8 V."""


def _steps(arm: ArmParams, volts: tuple[float, float], n: int, plant: int, x0: np.ndarray | None = None) -> np.ndarray:
    v = np.tile(np.asarray(volts, float), (n, 1))
    return simulate_open_loop(np.zeros(4) if x0 is None else x0, v, SAMPLE_TIME, 1, arm.packed(), plant)


def test_steady_speed_balances_the_torque_against_damping_and_friction() -> None:
    """Decoupled plant, constant voltage: each joint's speed settles where K v = B w + fc tanh(w / v_s)."""
    x = _steps(FRICTION, (1.0, 1.0), 4000, PLANT_DECOUPLED)
    p = FRICTION.packed()
    for j, (k, b, fc) in enumerate(((FRICTION.K_M1, p[P_B1], 0.3), (FRICTION.K_M2, p[P_B2], 0.15))):
        w = brentq(lambda w: b * w + fc * math.tanh(w / FRICTION.fc_speed) - k, 0.0, 100.0)  # noqa: B023
        assert x[-1, 2 + j] == pytest.approx(w, rel=1e-6)
        assert w < k / b * 0.95  # friction takes more than 5 % of the friction-free speed


def test_below_breakaway_the_arm_creeps_at_most_at_the_smoothing_speed() -> None:
    """A torque below the friction torque (K2 v2 = 0.1 N m < fc2 = 0.15 N m): the arm does not accelerate away;
    its speed stays below v_s atanh(K v / fc), while the friction-free arm reaches K v / B."""
    v2 = 0.1 / FRICTION.K_M2
    stuck = _steps(FRICTION, (0.0, v2), 3000, PLANT_NONLINEAR)
    free = _steps(THESIS_ARM, (0.0, v2), 3000, PLANT_NONLINEAR)
    bound = FRICTION.fc_speed * math.atanh(0.1 / 0.15)
    assert np.abs(stuck[:, 3]).max() < bound * 1.01
    assert np.abs(free[-1, 3]) > 50 * bound


def test_friction_dissipates_energy_monotonically_without_input() -> None:
    """No input: with friction the kinetic energy falls every step and faster than with damping alone."""
    x0 = np.array([0.0, 0.5, 2.0, -3.0])
    with_f = _steps(FRICTION, (0.0, 0.0), 300, PLANT_NONLINEAR, x0)
    without = _steps(THESIS_ARM, (0.0, 0.0), 300, PLANT_NONLINEAR, x0)
    e = np.array([kinetic_energy(x, FRICTION.packed()) for x in with_f])
    e0 = np.array([kinetic_energy(x, THESIS_ARM.packed()) for x in without])
    assert (np.diff(e) < 0).all() and (e[1:] < e0[1:]).all()


def test_rk4_follows_an_independent_integrator_through_rest() -> None:
    """The nonlinear arm with friction, driven through zero speed four times (a +-3 V square wave on both joints),
    against DOP853 at 1e-12: at the kernel's 1 ms step within 0.01 deg after 1.2 s (half the logs' 0.02 deg noise:
    a reversal crosses |q'| < v_s in less than a step, which RK4 does not resolve), and converging with substeps
    (16: within 1e-5 deg); the friction-free arm's 1 ms error is below 1e-7 deg."""
    n = 1200
    v = np.zeros((n, 2))
    v[:, 0] = np.where((np.arange(n) // 300) % 2 == 0, 3.0, -3.0)
    v[:, 1] = -v[:, 0]
    for arm, tol_1ms, tol_16 in ((FRICTION, 0.01, 1e-5), (THESIS_ARM, 1e-7, 1e-9)):
        p = arm.packed()
        x = np.zeros(4)
        for k in range(n):
            sol = solve_ivp(
                lambda _t, y: derivative(y, v[k], p, PLANT_NONLINEAR),  # noqa: B023
                (0.0, SAMPLE_TIME),
                x,
                method="DOP853",
                rtol=1e-12,
                atol=1e-14,
            )
            x = sol.y[:, -1]
        rk1 = simulate_open_loop(np.zeros(4), v, SAMPLE_TIME, 1, p, PLANT_NONLINEAR)
        rk16 = simulate_open_loop(np.zeros(4), v, SAMPLE_TIME, 16, p, PLANT_NONLINEAR)
        assert np.sign(rk1[:, 2]).min() < 0 < np.sign(rk1[:, 2]).max()  # it passed through rest
        assert np.abs(rk1[-1, :2] - x[:2]).max() / DEG < tol_1ms
        assert np.abs(rk16[-1, :2] - x[:2]).max() / DEG < tol_16


def test_without_friction_every_number_is_bit_for_bit() -> None:
    """fc = 0 skips the term: a different smoothing speed changes nothing, to the last bit (open loop, every plant,
    and the closed-loop kernel)."""
    other = dataclasses.replace(THESIS_ARM, fc_speed=0.7)
    for plant in (PLANT_NONLINEAR, PLANT_LINEAR, PLANT_DECOUPLED):
        a = _steps(THESIS_ARM, (2.0, -1.0), 500, plant)
        b = _steps(other, (2.0, -1.0), 500, plant)
        assert a.tobytes() == b.tobytes()
    ra = simulate(THESIS_FUZZY, Scenario())
    rb = simulate(THESIS_FUZZY, Scenario(arm=other))
    assert ra.q.tobytes() == rb.q.tobytes() and ra.v.tobytes() == rb.v.tobytes()


def test_the_closed_loop_and_the_nonlinear_plant_see_the_friction_the_linear_plant_does_not() -> None:
    """The kernel's closed loop on the arm with friction differs from the friction-free one (the hold's error
    grows); the linear plant and the analytic Jacobians are the friction-free ones exactly."""
    a = simulate(THESIS_IPD, Scenario())
    b = simulate(THESIS_IPD, Scenario(arm=FRICTION))
    assert np.abs(a.q - b.q).max() > 1e-3
    lin = (_steps(THESIS_ARM, (1.0, 1.0), 300, PLANT_LINEAR), _steps(FRICTION, (1.0, 1.0), 300, PLANT_LINEAR))
    assert lin[0].tobytes() == lin[1].tobytes()
    x, v = np.array([0.1, 0.7, 0.3, -0.2]), np.array([1.0, -2.0])
    for got, want in zip(jacobians(x, v, FRICTION.packed()), jacobians(x, v, THESIS_ARM.packed()), strict=True):
        assert got.tobytes() == want.tobytes()


def test_fields_are_validated_and_a_stiff_friction_is_refused_naming_the_fix() -> None:
    with pytest.raises(ParameterError, match=r"fc1 must be in \[0, 100\] N m; got -0.1"):
        ArmParams(fc1=-0.1)
    with pytest.raises(ParameterError, match=r"fc_speed must be in \[0.0001, 10\] rad/s"):
        ArmParams(fc_speed=0.0)
    with pytest.raises(ParameterError, match=r"too stiff for the 1 ms RK4 step.*raise fc_speed to at least") as exc:
        ArmParams(fc2=3.0)
    least = float(str(exc.value).rsplit("at least ", 1)[1].split()[0])
    assert ArmParams(fc2=3.0, fc_speed=least * 1.01).has_coulomb  # the named fix is accepted
    assert f"{COULOMB_STIFFNESS_MAX:g}" in str(exc.value)


def test_arm_files_carry_the_friction_and_leave_it_out_when_there_is_none(tmp_path: Path) -> None:
    assert not {"fc1", "fc2", "fc_speed"} & set(arm_to_dict(THESIS_ARM.with_payload(0.5))["arm"])
    path = tmp_path / "arm.json"
    save_arm(path, FRICTION)
    assert json.loads(path.read_text())["arm"]["fc1"] == 0.3 and load_arm(path) == FRICTION
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"format": "scara-gym-arm", "version": 1, "arm": {"m2": 1.5}}))
    assert load_arm(old) == dataclasses.replace(THESIS_ARM, m2=1.5) and not load_arm(old).has_coulomb


def _entry_points() -> list[tuple[str, object]]:
    from scara_gym.stability import (
        certify,
        certify_box,
        certify_setpoint,
        cover_workspace,
        discrete_plant,
        local_stability,
        stability_report,
    )
    from scara_gym.stability.task import TaskCell, certify_task

    return [
        ("certify", lambda arm: certify(THESIS_FUZZY, arm=arm)),
        ("certify_box", lambda arm: certify_box(THESIS_FUZZY, THESIS_FUZZY, arm=arm)),
        ("local_stability", lambda arm: local_stability(THESIS_FUZZY, arm=arm)),
        ("discrete_plant", lambda arm: discrete_plant(arm=arm)),
        ("certify_setpoint", lambda arm: certify_setpoint(THESIS_IPD, arm=arm)),
        ("cover_workspace", lambda arm: cover_workspace(THESIS_IPD, arm=arm)),
        ("certify_task", lambda arm: certify_task(THESIS_IPD, TaskCell(), arm=arm)),
        ("stability_report", lambda arm: stability_report(THESIS_FUZZY, arm=arm)),
    ]


@pytest.mark.parametrize("where", [name for name, _ in _entry_points()])
def test_every_certificate_refuses_an_arm_with_coulomb_friction_by_name(where: str) -> None:
    call = dict(_entry_points())[where]
    with pytest.raises(ParameterError, match=rf"arm has Coulomb friction fc1=0.3, fc2=0.15 N m.*\({where} is"):
        call(FRICTION)


def test_cli_stability_refuses_the_arm_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save_arm(tmp_path / "fric.json", FRICTION)
    assert main(["stability", "--arm", str(tmp_path / "fric.json")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Coulomb friction fc1=0.3" in err, err
    assert main(["simulate", "--arm", str(tmp_path / "fric.json"), "--horizon", "0.5", "--json"]) == 0
