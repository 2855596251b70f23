"""The envelope constraint covers its large-signal corners, so that a study's best holds on tasks it never saw.

A high-gain best that passed the certificate and the envelope's random tasks diverged on the re-check (an offset
start with a heavy payload); the corner tasks reject it, every corner lies inside the envelope's distribution,
and studies at two seeds return bests that pass the re-check and settle on fresh tasks of a seed nothing else
draws from.
"""

from __future__ import annotations

from pathlib import Path

import optuna
import pytest

from scara_gym.controllers import FuzzyIPDConstants
from scara_gym.errors import ParameterError
from scara_gym.params import THESIS_ARM, V_SAT
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.stability.checks.empirical import (
    PULSE_LENGTH_S,
    PULSE_SETTLE_S,
    PULSE_START_MIN_S,
    RANDOM_GOAL_MAX_DEG,
    RANDOM_PAYLOAD_MAX_KG,
    RANDOM_Q0_MAX_DEG,
    RANDOM_RANGES,
    RANDOM_TORQUE_FRACTION,
    ScenarioRanges,
    corner_scenarios,
    random_scenarios,
)
from scara_gym.tuning.constraints import (
    ENVELOPE_SEED,
    GENERALISATION_N_TASKS,
    GENERALISATION_SEED,
    EnvelopeCheck,
    constraint_values,
    empirical_check,
    envelope_scenarios,
    generalisation_check,
    generalisation_scenarios,
)
from scara_gym.tuning.objectives import ObjectiveConfig, Problem
from scara_gym.tuning.report import best_trial
from scara_gym.tuning.space import SearchSpace, default_params, default_ratio
from scara_gym.tuning.workers import WorkerSpec, run_worker, setup_study

optuna.logging.set_verbosity(optuna.logging.WARNING)

STUDY_TRIALS = 80
"""Trials of each small study (``scara tune --n-trials 80 --seed S``): well past the enqueued starts."""

HIGH_GAIN = (
    THESIS_FUZZY[0].replace(
        K1=0.002760652720862913,
        K2=0.00038435919770760693,
        K3=0.12310404465516234,
        K4=15.466046764164366,
        H_I=515.9512230532633,
        H_PD=2166.9056723573453,
    ),
    THESIS_FUZZY[1].replace(
        K1=0.0006399892395166745,
        K2=2.5669407937362758e-05,
        K3=0.04880344840301182,
        K4=9.221486711371478,
        H_I=263.5148533014046,
        H_PD=1149.2514373476124,
    ),
)
"""A certified high-gain set (H_PD 22x and 10x the preset's) that settles every random envelope task of the
constraint's seed but diverges from an offset start with a heavy payload."""


_NARROW = ScenarioRanges(q0_max_deg=5.0, payload_max=0.3, goal_max_deg=45.0, torque_fraction=0.2)
"""Ranges other than the defaults, so that a corner taken from a default instead of the ranges shows."""


def test_the_default_ranges_are_the_documented_constants() -> None:
    assert (RANDOM_RANGES.q0_max_deg, RANDOM_RANGES.payload_max) == (RANDOM_Q0_MAX_DEG, RANDOM_PAYLOAD_MAX_KG)
    assert (RANDOM_RANGES.goal_max_deg, RANDOM_RANGES.torque_fraction) == (RANDOM_GOAL_MAX_DEG, RANDOM_TORQUE_FRACTION)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("q0_max_deg", -1.0),
        ("q0_max_deg", 181.0),
        ("payload_max", -0.1),
        ("payload_max", 6.0),
        ("goal_max_deg", 200.0),
        ("torque_fraction", -0.5),
        ("payload_max", float("nan")),
    ],
)
def test_scenario_ranges_refuse_bad_values_by_name(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=field):
        ScenarioRanges(**{field: value})


@pytest.mark.parametrize("ranges", [RANDOM_RANGES, _NARROW], ids=["default", "narrow"])
def test_the_corners_lie_in_the_envelope_distribution(ranges: ScenarioRanges) -> None:
    scs = corner_scenarios(ranges=ranges)
    stall = (THESIS_ARM.K_M1 * V_SAT, THESIS_ARM.K_M2 * V_SAT)
    assert len(scs) == len(set(scs)) == 12
    offsets = set()
    for s in scs:
        assert s.payload == ranges.payload_max and s.horizon == 6.0
        assert all(abs(q) in (0.0, ranges.q0_max_deg) for q in s.q0_deg)
        offsets.add(s.q0_deg)
        assert all(abs(r.goal) in (0.0, ranges.goal_max_deg) and r.start == 0.0 for r in s.references())
        for d in s.disturbances:  # the largest pulse, as long and as late as the random tasks allow
            assert PULSE_START_MIN_S <= d.t_start == pytest.approx(s.horizon - PULSE_SETTLE_S)
            assert d.t_end - d.t_start == pytest.approx(PULSE_LENGTH_S[1])
            assert abs(d.torque) == pytest.approx(ranges.torque_fraction * stall[d.joint - 1])
    # the largest offsets of both signs on each joint, and a pulse on each joint
    q = ranges.q0_max_deg
    assert offsets == {(a * q, b * q) for a in (-1, 1) for b in (-1, 1)} | {(0, 0)}
    assert sorted(d.joint for s in scs for d in s.disturbances) == [1, 2]
    # the random tasks of the same ranges lie inside the box the corners span
    for s in random_scenarios(40, 3, ranges=ranges, include_thesis=False):
        assert 0.0 <= s.payload <= ranges.payload_max
        assert all(abs(x) <= q for x in s.q0_deg)
        assert all(abs(r.goal) <= ranges.goal_max_deg for r in s.references())
        assert all(abs(d.torque) <= ranges.torque_fraction * stall[d.joint - 1] for d in s.disturbances)


def test_the_envelope_ends_in_the_default_corners() -> None:
    scs = corner_scenarios()
    env = envelope_scenarios()
    assert env[-len(scs) :] == scs and envelope_scenarios(corners=False) == env[: -len(scs)]


def test_the_corners_reject_what_the_random_tasks_pass() -> None:
    """The high-gain set passes the certificate and the envelope's random tasks and holds, fails the corners (as
    it fails the re-check); the CDM I-PD, the fuzzy I-PD with its linearisation, passes every corner."""
    assert all(v <= 0 for v in constraint_values(HIGH_GAIN, "sound"))
    assert EnvelopeCheck(envelope_scenarios(corners=False)).values([HIGH_GAIN])[0] <= 0
    g = EnvelopeCheck(corner_scenarios()).task_values([HIGH_GAIN, THESIS_IPD])
    assert (g[0] > 0).sum() >= 6 and (g[1] <= 0).all()
    assert EnvelopeCheck().values([HIGH_GAIN])[0] > 0
    chk = empirical_check(HIGH_GAIN)
    assert not chk["passed"] and chk["worst"]["diverged"]


def test_the_generalisation_tasks_are_fresh() -> None:
    """Drawn from a seed of their own: none is a task of the constraint or of the re-check."""
    fresh = generalisation_scenarios()
    assert len(fresh) == GENERALISATION_N_TASKS and GENERALISATION_SEED not in (0, ENVELOPE_SEED)
    seen = set(envelope_scenarios()) | set(random_scenarios(8, 0))
    assert not seen & set(fresh)
    assert generalisation_scenarios(256)[:GENERALISATION_N_TASKS] == fresh  # a wider draw extends it
    res = generalisation_check(THESIS_IPD)
    assert res["settled"] == res["n_tasks"] == GENERALISATION_N_TASKS and res["failed"] == []
    thesis = generalisation_check(THESIS_FUZZY)
    assert thesis["settled"] < GENERALISATION_N_TASKS // 2 and len(thesis["failed"]) == 64 - thesis["settled"]


def _main_job_problem() -> Problem:
    """The problem ``scara tune`` solves by default (sound certificate, envelope, the six thesis tasks)."""
    cfg = ObjectiveConfig()
    space = SearchSpace(params=default_params("fuzzy", cfg.constraint), ratio=default_ratio("fuzzy", cfg.constraint))
    return Problem(space, cfg)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_a_small_study_generalises(seed: int, tmp_path: Path) -> None:
    """At a seed where the main job's best once failed the re-check, a small study's best passes its constraints
    and the re-check, and settles on at least 63 of the 64 fresh tasks (at this budget it has not yet left the
    low-gain region, so its tracking is compared with the CDM baseline's only)."""
    problem = _main_job_problem()
    url = f"sqlite:///{tmp_path}/g.db"
    spec = WorkerSpec(
        storage=url, study_name="g", sampler="tpe", seed=seed, n_trials=STUDY_TRIALS, heartbeat_interval=None
    )
    study, problem, _ = setup_study(spec, problem)
    run_worker(spec, study, problem)
    best = best_trial(study, problem)
    assert all(v <= 0 for v in best.constraints.values())
    laws = problem.space.to_params(best.params)
    assert isinstance(laws[0], FuzzyIPDConstants)
    assert empirical_check(laws)["passed"]
    assert generalisation_check(laws)["settled"] >= 63
    assert best.user_attrs["scores"]["tracking"] < 1.0  # better than the CDM I-PD, even at this budget
