"""The env ids: the mission's ScaraFuzzyIPD-v0 makes without a word on stdout or stderr; the scheduler's former
ids make the same env under its own name, with a deprecation warning."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import find_highest_version

import scara_gym  # noqa: F401  (registers the ids)
from scara_gym.envs import ENV_IDS, LEGACY_IDS, SCHEDULED_ID, canonical_id


@pytest.mark.parametrize("flags", [[], ["-W", "default"], ["-W", "error"]])
def test_the_mission_id_makes_and_resets_silently(flags: list[str]) -> None:
    code = 'import gymnasium as gym, scara_gym; gym.make("ScaraFuzzyIPD-v0").reset(seed=0)'
    res = subprocess.run([sys.executable, *flags, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout == "" and res.stderr == ""


def test_no_registered_scara_fuzzy_ipd_is_newer_than_v0() -> None:
    assert find_highest_version(None, "ScaraFuzzyIPD") == 0
    for env_id in ENV_IDS:
        assert gym.spec(env_id).id == env_id


@pytest.mark.parametrize("old", sorted(LEGACY_IDS))
def test_a_former_id_makes_the_same_env_with_a_deprecation_warning(old: str) -> None:
    new = LEGACY_IDS[old]
    assert canonical_id(old) == new and canonical_id(SCHEDULED_ID) == SCHEDULED_ID
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*{new}"):
        env_old = gym.make(old)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env_new = gym.make(new)
    assert env_old.spec.id == new and env_old.spec.max_episode_steps == env_new.spec.max_episode_steps
    assert type(env_old.unwrapped) is type(env_new.unwrapped)
    assert env_old.observation_space == env_new.observation_space and env_old.action_space == env_new.action_space
    o1, _ = env_old.reset(seed=3)
    o2, _ = env_new.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    a = env_new.action_space.sample()
    assert env_old.step(a)[1] == env_new.step(a)[1]
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated"):
        vec = gym.make_vec(old, num_envs=2, vectorization_mode="vector_entry_point")
    assert vec.reset(seed=0)[0].shape == (2, *env_new.observation_space.shape)


def test_each_id_family_has_one_module_whose_classes_are_named_after_its_ids() -> None:
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        family, version = env_id.rsplit("-v", 1)
        module, cls = str(spec.entry_point).split(":")
        vector_module, vector_cls = str(spec.vector_entry_point).split(":")
        rest = family.removeprefix("ScaraFuzzyIPD").lower()
        assert module == vector_module == "scara_gym.envs.fuzzy_ipd" + (f"_{rest}" if rest else ""), env_id
        assert cls in (f"{family}Env", f"{family}V{version}Env") and vector_cls == cls[: -len("Env")] + "VectorEnv"


def test_the_former_class_and_module_names_still_import_the_same_classes() -> None:
    from scara_gym.envs import fuzzy_ipd, fuzzy_ipd_schedule, fuzzy_ipd_tune, oneshot, options, scheduled, vector

    assert fuzzy_ipd_schedule.ScaraFuzzyIPDV1Env is fuzzy_ipd_schedule.ScaraFuzzyIPDScheduleV0Env
    assert fuzzy_ipd_schedule.ScaraFuzzyIPDV2Env is fuzzy_ipd_schedule.ScaraFuzzyIPDScheduleV1Env
    assert fuzzy_ipd_schedule.ScaraFuzzyIPDV2VectorEnv is fuzzy_ipd_schedule.ScaraFuzzyIPDScheduleV1VectorEnv
    assert options.ScheduledV2Options is options.ScheduleV1Options
    assert scheduled.ScaraFuzzyIPDEnv is fuzzy_ipd.ScaraFuzzyIPDEnv
    assert oneshot.ScaraFuzzyIPDTuneEnv is fuzzy_ipd_tune.ScaraFuzzyIPDTuneEnv
    assert vector.ScaraFuzzyIPDVectorEnv is fuzzy_ipd.ScaraFuzzyIPDVectorEnv
    assert vector.ScaraFuzzyIPDTuneVectorEnv is fuzzy_ipd_tune.ScaraFuzzyIPDTuneVectorEnv


@pytest.mark.parametrize(
    ("env_id", "kwargs", "fps"),
    [
        ("ScaraFuzzyIPD-v0", {}, 50),
        ("ScaraFuzzyIPD-v0", {"decision_interval": 0.01}, 100),
        ("ScaraFuzzyIPDSchedule-v1", {}, 20),
        ("ScaraFuzzyIPDTune-v0", {}, 4),
    ],
)
def test_a_vector_env_renders_a_frame_per_decision_interval_like_its_single_env(
    env_id: str, kwargs: dict, fps: int
) -> None:
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    single = gym.make(env_id, **kwargs)
    assert vec.metadata["render_fps"] == single.metadata["render_fps"] == fps
    vec.close()
    single.close()
