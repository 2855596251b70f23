"""Fuzz of certify_setpoint over its domain (random constant sets, linear and fuzzy, from typical to extreme, and
random task families and regions): every call returns a verdict, "certified" with a positive margin or "not
certified" with a reason, never an exception."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from scara_gym.controllers import FUZZY_FIELDS, GAIN_FIELDS, IPDGains, JointLaw
from scara_gym.params import THESIS_ARM
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, thesis_neighbourhood
from scara_gym.stability.setpoint.certify import REGION_CAP, SMALL_REGION, SetpointCertificate, certify_setpoint
from scara_gym.stability.setpoint.family import Region, TaskFamily, local_family
from scara_gym.stability.setpoint.lpv.loop import build_loop
from scara_gym.stability.setpoint.lpv.sdp import TAU_LOG_MAX, best_tau


def _law(rng: np.random.Generator, j: int) -> JointLaw:
    """A joint law of the domain: the thesis fuzzy or CDM constants scaled by x/÷10 (typical), by up to 1e6 either
    way (extreme), or with some gains zero; either anti-windup and de_sign."""
    kind = rng.integers(3)
    spread = 1.0 if kind == 0 else 6.0
    if rng.random() < 0.3:
        base = THESIS_IPD[j]
        f = 10.0 ** rng.uniform(-spread, spread, 3)
        if kind == 2:
            f[rng.integers(3)] = 0.0
        return IPDGains(Ki=base.Ki * f[0], Kp=base.Kp * f[1], Kd=base.Kd * f[2], anti_windup=bool(rng.random() < 0.3))
    base = THESIS_FUZZY[j]
    names = (*GAIN_FIELDS, *FUZZY_FIELDS)
    f = 10.0 ** rng.uniform(-spread if kind else 0.0, spread if kind else 0.0, len(names))
    f[len(GAIN_FIELDS) :] = 10.0 ** rng.uniform(-spread, spread, len(FUZZY_FIELDS))
    vals = {k: getattr(base, k) * f[i] for i, k in enumerate(names)}
    if kind == 2:
        for k in rng.choice(["K1", "K2", "K3", "K4", "H_I", "H_PD"], 2, replace=False):
            vals[str(k)] = 0.0
    return base.replace(**vals, anti_windup=bool(rng.random() < 0.3), de_sign=str(rng.choice(["published", "linear"])))


def _family(rng: np.random.Generator) -> TaskFamily:
    """A task family of the domain: a hold or a move anywhere in [-120, 120] deg, payload ranges in 0-2 kg, load
    pulses, offsets up to 2 deg, durations 0.05-3 s."""
    start = tuple(float(x) for x in rng.uniform(-120, 120, 2))
    goals = []
    for j in (0, 1):
        a, b = np.sort(start[j] + rng.uniform(-5, 5, 2) * (rng.random() < 0.6))
        goals.append((float(a), float(b)))
    m = np.sort(rng.uniform(0, 2, 2)) * (rng.random() < 0.8)
    load = rng.random() < 0.3
    return TaskFamily(
        goal_deg=(goals[0], goals[1]),
        duration=float(rng.uniform(0.05, 3.0)),
        payload=(float(m[0]), float(m[1])),
        load_torque=tuple(float(x) for x in rng.uniform(0, 0.5, 2) * load),
        load_ticks=int(rng.integers(0, 20)) * load,
        start_deg=start,
        q0_max_deg=float(rng.uniform(0, 2) * (rng.random() < 0.6)),
        name="fuzz",
    )


def _assert_verdict(c: object) -> None:
    assert isinstance(c, SetpointCertificate)
    assert isinstance(c.certified, bool) and math.isfinite(c.margin)
    if c.certified:
        assert c.margin > 0 and c.rho_total < 1.0 and c.implied is not None
    else:
        assert c.margin <= 0 and c.notes and all(isinstance(n, str) and n for n in c.notes)


def test_certify_setpoint_returns_only_verdicts_over_its_domain() -> None:
    rng = np.random.default_rng(20)
    for i in range(40):
        laws = (_law(rng, 0), _law(rng, 1))
        fam = _family(rng)
        method = "lmi" if i % 8 == 7 else "lyapunov"
        region = (
            None
            if rng.random() < 0.7
            else Region.from_array(  # within the cap: a region beyond it is a ParameterError, not a verdict
                np.minimum(SMALL_REGION.as_array() * 10.0 ** rng.uniform(-2, 2, (5, 2)), REGION_CAP.as_array())
            )
        )
        _assert_verdict(certify_setpoint(laws, fam, method=method, region=region, iterations=int(rng.integers(1, 4))))
    for _ in range(3):  # the 'lpv' method, one region each: most random sets stop at an unstable vertex
        laws = (_law(rng, 0), _law(rng, 1))
        fam = _family(rng)
        _assert_verdict(
            certify_setpoint(laws, fam, method="lpv", kp=str(rng.choice(["bounded", "vertices"])), iterations=1)
        )
    sets = thesis_neighbourhood(300, seed=1)
    for i in (28, 229):  # sets the SDP, the re-centring and best_tau see: random holds and small moves near them
        f = 10.0 ** rng.uniform(-0.05, 0.05, (2, 6))
        laws = tuple(
            sets[i][j].replace(**{k: getattr(sets[i][j], k) * f[j, n] for n, k in enumerate(FUZZY_FIELDS)})
            for j in (0, 1)
        )
        fam = local_family(
            float(rng.choice([0.0, 30.0, 90.0])),
            float(rng.uniform(0, 0.5) * (rng.random() < 0.5)),
            payload=(0.0, float(rng.uniform(0, 0.3))),
            q0_max_deg=float(rng.uniform(0, 0.05)),
        )
        _assert_verdict(certify_setpoint(laws, fam, method="lpv", kp="bounded", iterations=2))


def test_best_tau_stays_finite_where_a_multiplier_would_grow_without_bound() -> None:
    """With a linear I-PD every gradient interval is a point: those blocks' rows are zero, so a larger multiplier
    never hurts and the search is pushed toward tau -> infinity, where exp leaves float range. The clipped
    search returns finite multipliers within its range."""
    from scara_gym.stability.setpoint.lpv.sdp import _balance

    fam = TaskFamily(
        goal_deg=((90.0, 90.0), (90.0, 90.0)),
        payload=(0.0, 0.1),
        start_deg=(90.0, 90.0),
        q0_max_deg=0.01,
        name="hold at 90 deg",
    )
    built = build_loop(THESIS_IPD, fam, SMALL_REGION, THESIS_ARM, 1e-3, 10.0, np.ones(2), "bounded")
    assert not isinstance(built, str)
    assert all(np.any(built.F[:, rs]) for rs, _ in built.blocks)  # the loop drops its blocks without uncertainty
    nv, r0, p0 = built.A.shape[0], built.F.shape[1], built.E.shape[2]
    loop = dataclasses.replace(  # one put back by hand: a linear I-PD's gradient block, F = 0 at every vertex
        built,
        E=np.concatenate([built.E, built.E[:, :, :1]], axis=2),
        F=np.concatenate([built.F, np.zeros((nv, 1, built.F.shape[2]))], axis=1),
        blocks=(*built.blocks, (slice(r0, r0 + 1), slice(p0, p0 + 1))),
    )
    assert any(not np.any(loop.F[:, rs]) for rs, _ in loop.blocks)  # a block with no uncertainty
    rho = 1.0 - 0.2 * (1.0 - loop.rad_max)
    W = _balance(loop, rho)
    tau, worst = best_tau(loop, W.T @ W, rho, W)
    assert np.all(np.isfinite(tau)) and np.all(tau >= 0) and math.isfinite(worst)
    assert np.all(np.log(tau) <= TAU_LOG_MAX)
