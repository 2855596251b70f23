"""The Gymnasium envs: kernel reproduction, rewards, tasks, input handling, determinism, pickling, rendering."""

from __future__ import annotations

import dataclasses
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import data_equivalence

import scara_gym
from scara_gym.envs._infos import index_tree
from scara_gym.errors import ParameterError
from scara_gym.kernel import S_DIV, S_TICK, S_VP, Scenario, simulate
from scara_gym.params import DEG, THESIS_ARM
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, save_preset
from scara_gym.stability import constraint_values
from scara_gym.trajectory import Move

SCHED = "ScaraFuzzyIPD-v0"
TUNE = "ScaraFuzzyIPDTune-v0"
RANDOM_TASKS = {
    "payload": (0.0, 0.8),
    "goal_deg": (-120.0, 120.0),
    "move_duration": (0.5, 1.5),
    "mass_perturbation": 0.2,
    "damping_perturbation": 0.2,
    "torque_perturbation": 0.1,
    "noise_std_deg": (0.0, 0.02),
    "plant": ("nonlinear", "linear", "decoupled"),
}


def _cost(metrics: dict[str, dict[str, float]], tv_weight: float = 0.1) -> float:
    return sum(m["iae_deg_s"] + tv_weight * m["tv_v"] for m in metrics.values())


@pytest.fixture(scope="module")
def diverging_preset(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A fuzzy preset that runs away: the linear-consistent De sign with a large De gain (positive feedback)."""
    laws = tuple(law.replace(de_sign="linear", K2=1.0, L_De=1.0) for law in THESIS_FUZZY)
    path = tmp_path_factory.mktemp("presets") / "diverging.json"
    save_preset(path, laws)  # type: ignore[arg-type]
    return str(path)


# --- registration -------------------------------------------------------------------------------------
def test_ids_are_registered_on_import_with_time_limit() -> None:
    assert scara_gym.envs.ENV_IDS == (SCHED, TUNE, "ScaraFuzzyIPDSchedule-v0", "ScaraFuzzyIPDSchedule-v1")
    assert gym.spec(SCHED).max_episode_steps == 100
    assert gym.spec("ScaraFuzzyIPDSchedule-v0").max_episode_steps == 40
    assert gym.spec("ScaraFuzzyIPDSchedule-v1").max_episode_steps == 40
    assert gym.spec(TUNE).max_episode_steps is None
    assert gym.spec(SCHED).vector_entry_point is not None and gym.spec(TUNE).vector_entry_point is not None


# --- the thesis episode, exactly ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "scenario",
    [Scenario(), Scenario(payload=0.8), Scenario(plant="linear", payload=0.3)],
    ids=["no-load", "0.8kg", "linear"],
)
def test_thesis_preset_held_constant_reproduces_kernel_simulate(scenario: Scenario) -> None:
    ref = simulate(THESIS_FUZZY, scenario)
    env = gym.make(SCHED)
    env.reset(seed=0, options={"scenario": scenario})
    core = env.unwrapped.core
    total, n = 0.0, 0
    while True:
        _, reward, terminated, truncated, info = env.step(np.zeros(12, dtype=np.float32))
        n += 1
        total += reward
        tick = info["tick"]
        assert tick == 20 * n
        if tick < ref.q.shape[0]:  # the state at the decision instant is the kernel's state at that tick
            st = core.batch.state[0]
            assert np.array_equal(st[0:2] / DEG, ref.q[tick]) and np.array_equal(st[2:4] / DEG, ref.dq[tick])
        if terminated or truncated:
            break
    assert n == 100 and truncated and not terminated
    met = core.batch.met[0]
    for j in range(2):
        assert list(met[j]) == list(ref.metrics[f"joint{j + 1}"].values())  # bitwise
    assert math.isclose(total, -_cost(ref.metrics), rel_tol=1e-12)


def test_constant_non_nominal_action_reproduces_kernel_simulate() -> None:
    env = gym.make(SCHED, joints="1", tune_gains=True, ratio=4.0)
    a = np.random.default_rng(3).uniform(-1, 1, env.action_space.shape).astype(np.float32)
    laws = env.unwrapped.core.layout.to_laws(a.astype(np.float64))
    assert laws[1] == THESIS_FUZZY[1]  # the uncontrolled joint keeps its nominal law
    assert laws[0].L_e == THESIS_FUZZY[0].L_e * 4.0 ** float(a[0])
    scenario = Scenario(joints="1", payload=0.5)
    ref = simulate(laws, scenario)
    env.reset(seed=1, options={"scenario": scenario})
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(a)
        done = terminated or truncated
    assert list(env.unwrapped.core.batch.met[0, 0]) == list(ref.metrics["joint1"].values())


def test_spec_reference_iae_and_one_shot_reward_against_the_cdm_baseline() -> None:
    env = gym.make(TUNE, stability="none")
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(12))
    assert terminated and not truncated
    # SPEC section 4: fuzzy I-PD, both joints, no load
    assert math.isclose(info["metrics"]["joint1"]["iae_deg_s"], 10.89463, rel_tol=1e-6)
    assert math.isclose(info["metrics"]["joint2"]["iae_deg_s"], 9.63819, rel_tol=1e-6)
    assert math.isclose(info["baseline_metrics"]["joint1"]["iae_deg_s"], 63.72136, rel_tol=1e-6)
    base = simulate(THESIS_IPD, Scenario())
    assert info["baseline_metrics"] == base.metrics
    assert info["J_baseline"] == pytest.approx(_cost(base.metrics), rel=1e-12)
    assert info["J"] == pytest.approx(_cost(simulate(THESIS_FUZZY, Scenario()).metrics), rel=1e-12)
    assert reward == math.log(info["J_baseline"] / info["J"])
    assert info["constants"]["joint1"] == THESIS_FUZZY[0].fuzzy_constants()


def test_one_shot_baseline_cache_gives_the_same_reward() -> None:
    env = gym.make(TUNE, payload=(0.0, 0.8), stability="none")
    env.reset(seed=5)
    first = env.step(np.full(12, 0.3))
    assert len(env.unwrapped.core._cache) == 1
    env.reset(seed=5)  # same task: baseline from the cache, not re-run
    assert not env.unwrapped.core.need_base[0]
    second = env.step(np.full(12, 0.3))
    assert first[1] == second[1] and first[4]["J_baseline"] == second[4]["J_baseline"]
    scenario = env.unwrapped.core.scenarios[0]
    assert first[4]["J_baseline"] == pytest.approx(_cost(simulate(THESIS_IPD, scenario).metrics), rel=1e-12)


# --- rewards --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "options",
    [
        {},
        {"stability": "thesis"},
        {"stability": "thesis", "stability_handling": "termination"},
        {"stability": "thesis", "stability_handling": "projection"},
    ],
    ids=["none", "penalty", "termination", "projection"],
)
def test_reward_is_the_sum_of_its_terms(options: dict) -> None:
    for env_id in (SCHED, TUNE):
        env = gym.make(env_id, **RANDOM_TASKS, **options)
        env.reset(seed=2)
        env.action_space.seed(2)
        for _ in range(150):
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            terms = info["reward_terms"]
            assert tuple(terms) == env.unwrapped.core.terms
            assert reward == sum(terms.values()) and math.isfinite(reward)
            if terminated or truncated:
                env.reset()


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"stability": "thesis", "stability_handling": "projection"},
        {"joints": "2", "tune_gains": True, "stability": "thesis"},
    ],
)
def test_single_env_info_is_its_slot_of_the_batched_info(options: dict) -> None:
    for env_id in (SCHED, TUNE):
        env = gym.make(env_id, **options)
        env.reset(seed=0)
        env.action_space.seed(0)
        info = env.step(env.action_space.sample())[4]
        core = env.unwrapped.core
        assert data_equivalence(info, index_tree(core.step_info(), 0), exact=True)


def test_stability_penalty_is_the_violation_of_the_constraint_function() -> None:
    env = gym.make(TUNE, stability="thesis", stability_penalty=3.0)
    env.reset(seed=0)
    a = np.array([0, 0, 0, -1, 0, 0] * 2, dtype=np.float32)  # L_Dy / 10: alpha_PD x 10
    values = np.array(constraint_values(env.unwrapped.core.layout.to_laws(a.astype(float)), mode="thesis"))
    assert (values > 0).any()
    _, reward, _, _, info = env.step(a)
    assert np.array_equal(info["stability"]["values"], values)
    assert info["reward_terms"]["stability"] == -3.0 * np.maximum(values, 0).sum()
    assert reward == info["reward_terms"]["performance"] + info["reward_terms"]["stability"]
    assert not info["stability"]["feasible"]


def test_stability_projection_shrinks_to_the_feasible_boundary() -> None:
    env = gym.make(TUNE, stability="thesis", stability_handling="projection")
    env.reset(seed=0)
    layout = env.unwrapped.core.layout
    a = np.array([0, 0, 0, -1, 0, 0] * 2, dtype=np.float64)
    _, _, _, _, info = env.step(a)
    s = info["projection_scale"]
    assert 0.0 < s < 1.0 and info["stability"]["feasible"] and info["reward_terms"]["stability"] == 0.0
    assert max(constraint_values(layout.to_laws(s * a), mode="thesis")) <= 0.0
    assert max(constraint_values(layout.to_laws(min(s + 2e-3, 1.0) * a), mode="thesis")) > 0.0
    ctrl = layout.to_ctrl(s * a)
    assert info["constants"] == layout.constants(ctrl)


def test_stability_termination_ends_without_running_the_action() -> None:
    env = gym.make(SCHED, stability="thesis", stability_handling="termination", failure_penalty=2.0)
    env.reset(seed=0)
    ok = np.zeros(12, dtype=np.float32)
    for _ in range(3):
        _, _, terminated, _, info = env.step(ok)
        assert not terminated
    bad = np.array([0, 0, 0, -1, 0, 0] * 2, dtype=np.float32)
    _, reward, terminated, truncated, info = env.step(bad)
    assert terminated and not truncated and info["tick"] == 60  # nothing ran
    assert info["reward_terms"]["stability"] == -2.0 * (100 - 3)  # this and the 96 later intervals
    assert reward == -2.0 * 97


def test_divergence_terminates_with_a_finite_penalty(diverging_preset: str) -> None:
    ref = simulate(scara_gym.presets.resolve_preset(diverging_preset), Scenario())
    assert ref.diverged
    div_tick = round(ref.diverged_at / 1e-3)
    env = gym.make(SCHED, preset=diverging_preset, failure_penalty=10.0)
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(np.zeros(12, dtype=np.float32))
        assert np.isfinite(obs).all() and env.observation_space.contains(obs)
        if terminated:
            break
        n += 1
    assert n == div_tick // 20 and info["diverged"] and not truncated
    assert info["reward_terms"]["divergence"] == -10.0 * (100 - n)
    assert env.unwrapped.core.batch.state[0, S_DIV] == div_tick
    with pytest.raises(ResetNeeded):
        env.unwrapped.step(np.zeros(12))
    one = gym.make(TUNE, preset=diverging_preset, stability="none", failure_penalty=7.0)
    one.reset(seed=0)
    _, reward, terminated, _, info = one.step(np.zeros(12))
    assert info["diverged"] and reward == -7.0 and info["reward_terms"]["performance"] == 0.0


# --- episode boundaries -------------------------------------------------------------------------------
def test_truncation_comes_only_from_the_time_limit() -> None:
    env = gym.make(SCHED, decision_interval=0.05, max_episode_steps=40)
    raw = env.unwrapped
    env.reset(seed=0)
    for k in range(40):
        _, _, terminated, truncated, info = env.step(np.zeros(6 * 2, dtype=np.float32))
        assert not terminated and truncated == (k == 39)
    assert info["tick"] == 2000 and info["time_s"] == 2.0
    raw.reset(seed=0)
    for _ in range(40):
        assert raw.step(np.zeros(12))[3] is False
    with pytest.raises(ResetNeeded, match="horizon"):
        raw.step(np.zeros(12))
    with pytest.raises(ResetNeeded):
        gym.make(SCHED).step(np.zeros(12))


# --- tasks --------------------------------------------------------------------------------------------
def test_task_randomisation_stays_in_its_ranges_and_follows_the_seed() -> None:
    env = gym.make(SCHED, **RANDOM_TASKS)
    tasks = [env.reset(seed=s)[1]["task"] for s in range(150)]
    for key, (lo, hi) in (
        ("payload_kg", (0.0, 0.8)),
        ("goal1_deg", (-120, 120)),
        ("goal2_deg", (-120, 120)),
        ("move_end_s", (0.5, 1.5)),
        ("mass_scale", (0.8, 1.2)),
        ("damping_scale", (0.8, 1.2)),
        ("torque_scale", (0.9, 1.1)),
        ("noise_std_deg", (0.0, 0.02)),
    ):
        vals = np.array([t[key] for t in tasks])
        assert vals.min() >= lo and vals.max() <= hi
        assert vals.max() - vals.min() > 0.7 * (hi - lo)  # the range is really covered
    assert {t["plant"] for t in tasks} == {"nonlinear", "linear", "decoupled"}
    again = gym.make(SCHED, **RANDOM_TASKS)
    assert [again.reset(seed=s)[1]["task"] for s in range(150)] == tasks
    sc = env.unwrapped.core.scenarios[0]
    assert sc.arm == THESIS_ARM.perturbed(
        mass_scale=sc.arm.mass_scale, damping_scale=sc.arm.damping_scale, torque_scale=sc.arm.torque_scale
    )


def test_one_shot_observation_is_the_task_context() -> None:
    env = gym.make(
        TUNE,
        joints="2",
        goal_deg=(-90.0, 90.0),
        move_duration=(0.5, 2.0),
        payload=(0.0, 2.0),
        plant=("linear", "decoupled"),
    )
    obs, info = env.reset(seed=11)
    t = info["task"]
    want = [
        t["goal2_deg"] / 90.0,
        t["move_end_s"] / 2.0,
        t["payload_kg"],
        *(float(t["plant"] == p) for p in ("nonlinear", "linear", "decoupled")),
    ]
    assert np.array_equal(obs, np.array(want, dtype=np.float32))
    hidden = gym.make(TUNE, payload=(0.0, 2.0), payload_observable=False)
    assert hidden.observation_space.shape == (2 + 1 + 3,)


# --- input handling ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("options", "name"),
    [
        ({"decision_interval": 0.0205}, "decision_interval"),
        ({"decision_interval": 0.03}, "horizon"),
        ({"decision_interval": -1}, "decision_interval"),
        ({"ratio": 1.0}, "ratio"),
        ({"ratio": "10"}, "ratio"),
        ({"payload": (0.8, 0.2)}, "payload"),
        ({"payload": 9.0}, "payload"),
        ({"goal_deg": (0, 400)}, "goal_deg"),
        ({"joints": "3"}, "joints"),
        ({"plant": "rigid"}, "plant"),
        ({"move_duration": 3.0}, "move_duration"),
        ({"stability": "lyapunov"}, "stability"),
        ({"stability_handling": "ignore"}, "stability_handling"),
        ({"preset": "cdm-ipd"}, "preset"),
        ({"tv_weight": -1.0}, "tv_weight"),
        ({"substeps": 0}, "substeps"),
        ({"mass_perturbation": 1.5}, "mass_perturbation"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"horizn": 2.0}, "horizn"),
        ({"stability": "sound", "stability_handling": "projection"}, "projection"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*not in the possible render_modes")
def test_invalid_constructor_arguments_raise_at_make_naming_them(options: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        gym.make(SCHED, **options)


def test_invalid_one_shot_arguments_raise_at_make_naming_them() -> None:
    with pytest.raises(ParameterError, match="baseline"):
        gym.make(TUNE, baseline="no-such-preset.json")
    with pytest.raises(ParameterError, match="payload_observable"):
        gym.make(TUNE, payload_observable="yes")
    with pytest.raises(ParameterError, match="decision_interval"):  # a scheduled-env option
        gym.make(TUNE, decision_interval=0.02)


def test_invalid_vector_arguments_raise_at_make_vec() -> None:
    with pytest.raises(ParameterError, match="max_episode_steps"):
        gym.make_vec(SCHED, 2, vectorization_mode="vector_entry_point", max_episode_steps=101)
    with pytest.raises(ParameterError, match="autoreset_mode"):
        gym.make_vec(SCHED, 2, vectorization_mode="vector_entry_point", autoreset_mode="sometimes")
    with pytest.raises(ParameterError, match="payload"):
        gym.make_vec(TUNE, 2, vectorization_mode="vector_entry_point", payload=-1.0)


def test_action_100_past_the_bound_acts_exactly_like_the_bound() -> None:
    for env_id in (SCHED, TUNE):
        a_env, b_env = gym.make(env_id, stability="thesis"), gym.make(env_id, stability="thesis")
        rng = np.random.default_rng(4)
        a_env.reset(seed=9)
        b_env.reset(seed=9)
        for _ in range(30):
            a = rng.uniform(-1, 1, 12)
            a[rng.random(12) < 0.5] = 1.0
            a[rng.random(12) < 0.3] = -1.0
            past = np.where(a == 1.0, 101.0, np.where(a == -1.0, -101.0, a))
            ra, rb = a_env.step(a), b_env.step(past)
            assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4]
            assert data_equivalence(ra[4], rb[4], exact=True)
            if ra[2] or ra[3]:
                a_env.reset()
                b_env.reset()


def _fuzz_actions(rng: np.random.Generator, n: int, size: int) -> list[object]:
    bad_shapes = [
        np.zeros(size - 1),
        np.zeros(size + 1),
        np.zeros((1, size)),
        np.float32(0.5),
        np.zeros(0),
        [[0.0] * size],
        "abc",
        None,
        [0.0] * (size - 2) + ["x", "y"],
    ]
    out: list[object] = []
    for _ in range(n):
        kind = rng.integers(0, 6)
        a = rng.uniform(-1.5, 1.5, size)
        if kind == 1:
            a[rng.integers(0, size)] = rng.choice([np.nan, np.inf, -np.inf])
        elif kind == 2:
            a[rng.random(size) < 0.3] = rng.choice([1e6, -1e6, 1e300, -1e300])
        elif kind == 3:
            out.append(bad_shapes[rng.integers(0, len(bad_shapes))])
            continue
        out.append(a.astype(np.float32) if kind == 4 else a)
    return out


@pytest.mark.parametrize(
    ("env_id", "options", "n"),
    [
        (SCHED, {"decision_interval": 0.005, **RANDOM_TASKS}, 10_000),
        (TUNE, {"horizon": 0.2, "move_duration": (0.05, 0.2), "goal_deg": (-30, 30), "stability": "thesis"}, 2_000),
    ],
    ids=["scheduled", "one-shot"],
)
def test_fuzz_raises_only_documented_errors_and_never_a_non_finite_observation(
    env_id: str, options: dict, n: int
) -> None:
    env, shadow = gym.make(env_id, **options), gym.make(env_id, **options)
    obs, _ = env.reset(seed=0)
    shadow.reset(seed=0)
    size = env.action_space.shape[0]
    rejected = 0
    for a in _fuzz_actions(np.random.default_rng(1), n, size):
        try:
            obs, reward, terminated, truncated, _ = env.step(a)
        except ValueError as exc:  # ParameterError: shapes, NaN, inf, non-numbers
            assert "action" in str(exc)
            rejected += 1
            continue
        # the rejected actions left no trace: a shadow env fed only the accepted ones agrees
        s_obs, s_reward, *_ = shadow.step(a)
        assert np.array_equal(obs, s_obs) and reward == s_reward
        assert np.isfinite(obs).all() and obs.dtype == np.float32 and math.isfinite(reward)
        if terminated or truncated:
            obs, _ = env.reset()
            shadow.reset()
    assert 0.2 * n < rejected < 0.5 * n


# --- determinism and pickling --------------------------------------------------------------------------
def _rollout(env: gym.Env, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out_obs, out_rew = [obs], []
    for _ in range(n):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out_obs.append(obs)
        out_rew.append(reward)
        if terminated or truncated:
            out_obs.append(env.reset()[0])
    return np.array(out_obs), np.array(out_rew)


@pytest.mark.parametrize("env_id", [SCHED, TUNE])
def test_reset_seed_and_1000_step_rollout_determinism(env_id: str) -> None:
    opts = {**RANDOM_TASKS, "horizon": 0.6, "move_duration": (0.2, 0.5)}
    if env_id == SCHED:
        opts.update(decision_interval=0.01, max_episode_steps=60)
    a = _rollout(gym.make(env_id, **opts), 21, 1000)
    b = _rollout(gym.make(env_id, **opts), 21, 1000)
    c = _rollout(gym.make(env_id, **opts), 22, 100)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[1][:100], c[1])


@pytest.mark.parametrize("env_id", [SCHED, TUNE])
def test_pickled_env_continues_identically(env_id: str) -> None:
    env = gym.make(env_id, **RANDOM_TASKS, stability="thesis", render_mode="rgb_array")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(7):
        if any(env.step(rng.uniform(-1, 1, 12))[2:4]):
            env.reset()
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        a = rng.uniform(-1, 1, 12)
        ra, rb = env.step(a), clone.step(a)
        assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4]
        assert data_equivalence(ra[4], rb[4], exact=True)
        if ra[2] or ra[3]:
            assert data_equivalence(env.reset(), clone.reset(), exact=True)
    assert np.array_equal(env.render(), clone.render())


# --- rendering -----------------------------------------------------------------------------------------
def test_rgb_array_shows_arm_ghost_and_control_bars() -> None:
    env = gym.make(SCHED, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    arm_h = int(256 * 0.8)
    cy, cx = arm_h // 2, 128
    assert tuple(frame[cy, cx + 20]) == (40, 90, 160)  # link 1 along +x at q = 0, over the ghost
    assert tuple(frame[cy - 40, cx]) == (246, 246, 246)
    for _ in range(10):  # 0.2 s into the move: the reference leads the arm (ghost visible)
        env.step(np.zeros(12, dtype=np.float32))
    frame = env.render()
    st = env.unwrapped.core.batch.state[0]
    q1, r1 = st[0] / DEG, env.unwrapped.core.batch.tasks.ref[0, 200, 0]
    assert r1 - q1 > 5.0
    ghost = np.all(frame[:arm_h] == (196, 204, 228), axis=-1)
    assert ghost.sum() > 100
    v1 = st[S_VP]
    assert abs(v1) > 0.5
    half = 128 - (3 * 4 + 2) * 2 - 2  # the bar's half width: room for the V1 / 8V labels at both ends
    row = np.all(frame[arm_h + 2 + 5] == (40, 90, 160), axis=-1)
    blue = np.flatnonzero(row[128 - half : 128 + half]) + 128 - half  # the joint-1 bar
    end = 128 + np.sign(v1) * np.sqrt(abs(v1) / 8.0) * half  # square-root scale: a volt is an eighth of 8 V
    assert (blue.min() >= 128 and abs(blue.max() - end) <= 2) if v1 > 0 else abs(blue.min() - end) <= 2
    assert abs(end - 128) > 0.25 * half  # the usual half volt or more is plainly visible
    label = np.all(frame[arm_h : arm_h + 20, : 128 - half] == (40, 90, 160), axis=-1)
    assert label.sum() >= 10  # "V1" in link 1's colour left of its bar


@pytest.mark.parametrize("links", [(0.2, 0.2), (0.3, 0.1), (0.12, 0.25)])
def test_rgb_array_draws_the_envs_own_links(links: tuple[float, float]) -> None:
    """The frame is drawn with the arm's link lengths: at q = 0 the elbow joint lies l1 / (l1 + l2) of the way
    from the base to the reach circle's radius (0.46 of the arm area's height)."""
    from scara_gym.envs.render import _JOINT

    arm = dataclasses.replace(THESIS_ARM, l1=links[0], l2=links[1], a1=links[0] / 2, a2=links[1] / 2)
    env = gym.make(SCHED, arm=arm, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    arm_h = int(256 * 0.8)
    cy, cx = arm_h // 2, 128
    joints = np.flatnonzero(np.all(frame[cy] == _JOINT, axis=-1))
    elbow = joints[joints > cx + 15].mean()  # the elbow's disc, beyond the base's
    assert abs((elbow - cx) - 0.46 * arm_h * links[0] / sum(links)) <= 1.5


def test_human_mode_is_silent_without_a_display(recwarn: pytest.WarningsRecorder) -> None:
    env = gym.make(SCHED, render_mode="human")
    env.reset(seed=0)
    env.step(np.zeros(12, dtype=np.float32))
    assert env.render() is None
    env.close()
    one = gym.make(TUNE, render_mode="human")
    one.reset(seed=0)
    one.step(np.zeros(12))
    one.close()
    assert not [w for w in recwarn if "scara_gym" in str(w.filename) or "matplotlib" in str(w.message)]


# --- scaling of the observation ------------------------------------------------------------------------
def test_observation_is_float32_and_order_one_on_the_thesis_move() -> None:
    env = gym.make(SCHED, payload=0.8)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and np.array_equal(obs[:-2], np.zeros(14)) and obs[-2] == 0.0
    peak = np.zeros(16)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.zeros(12, dtype=np.float32))
        peak = np.maximum(peak, np.abs(obs))
        done = terminated or truncated
    assert peak.max() < 10.0 and peak[:7].min() > 0.0  # every joint-1 feature is used and O(1)
    assert obs[-1] == 1.0 and obs[-2] == 1.0
    assert obs[0] == np.float32(90.0 / 90.0) and abs(obs[1] - 1.0) < 5e-3  # within 0.45 deg of the goal


def test_scenario_reset_option_is_validated() -> None:
    env = gym.make(SCHED)
    with pytest.raises(ParameterError, match="scenario"):
        env.reset(options={"scenario": Scenario(joints="1")})
    with pytest.raises(ParameterError, match="horizon"):
        env.reset(options={"scenario": Scenario(horizon=1.0)})
    with pytest.raises(ParameterError, match="unknown reset option"):
        env.reset(options={"seed": 3})
    _, info = env.reset(options={"scenario": Scenario(reference=Move(0.0, -45.0, 0.5))})
    assert info["task"]["goal1_deg"] == -45.0 and info["task"]["move_end_s"] == 0.5
    assert env.unwrapped.core.batch.state[0, S_TICK] == 0
