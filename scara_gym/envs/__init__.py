"""Gymnasium environments of scara-gym, registered on ``import scara_gym``.

* ``ScaraFuzzyIPD-v0`` (:class:`~scara_gym.envs.fuzzy_ipd.ScaraFuzzyIPDEnv`): the fuzzy constants of each
  20 ms interval are the action; max_episode_steps = 100 (2 s horizon).
* ``ScaraFuzzyIPDSchedule-v0`` (:class:`~scara_gym.envs.fuzzy_ipd_schedule.ScaraFuzzyIPDScheduleV0Env`): a gain
  scheduler that moves the constants at a bounded rate, sees them and the task, and is scored against a
  baseline over the same interval; one decision per 50 ms, max_episode_steps = 40.
* ``ScaraFuzzyIPDSchedule-v1`` (:class:`~scara_gym.envs.fuzzy_ipd_schedule.ScaraFuzzyIPDScheduleV1Env`): the same env
  with bumpless switching by default (a change of constants shifts the integral state so that the control
  signal stays continuous).
* ``ScaraFuzzyIPDTune-v0`` (:class:`~scara_gym.envs.fuzzy_ipd_tune.ScaraFuzzyIPDTuneEnv`): one-shot proposal of the
  constants for a task, reward log(J_baseline / J), one step per episode.

The scheduler is a different env from ``ScaraFuzzyIPD-v0`` (other actions, observations and rewards), so it has
a name of its own: a Gymnasium version number marks the same env changed. Its former ids
``ScaraFuzzyIPD-v1`` and ``ScaraFuzzyIPD-v2`` (:data:`LEGACY_IDS`) still make it, with a
``DeprecationWarning``. They are registry keys whose spec carries the new id, so Gymnasium's version lookup
(which reads the specs' names and versions) sees no ``ScaraFuzzyIPD`` newer than v0 and ``ScaraFuzzyIPD-v0``
makes without a warning.

One module per id family (``fuzzy_ipd``, ``fuzzy_ipd_schedule``, ``fuzzy_ipd_tune``), with classes named after
their ids; each env's native vector form is in its module:
``gym.make_vec(id, num_envs=n, vectorization_mode="vector_entry_point")``.
Options: :mod:`scara_gym.envs.options`. The env modules are imported only when an env is made.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

SCHEDULED_ID = "ScaraFuzzyIPD-v0"
SCHEDULE_V0_ID = "ScaraFuzzyIPDSchedule-v0"
SCHEDULE_V1_ID = "ScaraFuzzyIPDSchedule-v1"
ONESHOT_ID = "ScaraFuzzyIPDTune-v0"
SCHEDULED_V1_ID = SCHEDULE_V0_ID
"""Former constant name of the rate-limited scheduler's id (kept for code that imports it)."""
SCHEDULED_V2_ID = SCHEDULE_V1_ID
"""Former constant name of the bumpless scheduler's id (kept for code that imports it)."""
ENV_IDS = (SCHEDULED_ID, ONESHOT_ID, SCHEDULE_V0_ID, SCHEDULE_V1_ID)
"""The current ids, one per env and version."""
SCHEDULER_IDS = (SCHEDULED_ID, SCHEDULE_V0_ID, SCHEDULE_V1_ID)
"""The gain-scheduling ids (many decisions per episode), as opposed to the one-shot proposer."""
LEGACY_IDS = {"ScaraFuzzyIPD-v1": SCHEDULE_V0_ID, "ScaraFuzzyIPD-v2": SCHEDULE_V1_ID}
"""Former ids of the scheduler -> the id that now names the same env (they make it, with a DeprecationWarning)."""
SCHEDULED_MAX_EPISODE_STEPS = 100
"""Registered TimeLimit of ScaraFuzzyIPD-v0: the default 2 s horizon over 20 ms decision intervals."""
SCHEDULED_V1_MAX_EPISODE_STEPS = 40
"""Registered TimeLimit of ScaraFuzzyIPDSchedule-v0 and -v1: the default 2 s horizon over 50 ms intervals."""

_ENTRY_POINTS = {
    SCHEDULED_ID: ("scara_gym.envs.fuzzy_ipd:ScaraFuzzyIPDEnv", "scara_gym.envs.fuzzy_ipd:ScaraFuzzyIPDVectorEnv"),
    SCHEDULE_V0_ID: (
        "scara_gym.envs.fuzzy_ipd_schedule:ScaraFuzzyIPDScheduleV0Env",
        "scara_gym.envs.fuzzy_ipd_schedule:ScaraFuzzyIPDScheduleV0VectorEnv",
    ),
    SCHEDULE_V1_ID: (
        "scara_gym.envs.fuzzy_ipd_schedule:ScaraFuzzyIPDScheduleV1Env",
        "scara_gym.envs.fuzzy_ipd_schedule:ScaraFuzzyIPDScheduleV1VectorEnv",
    ),
    ONESHOT_ID: (
        "scara_gym.envs.fuzzy_ipd_tune:ScaraFuzzyIPDTuneEnv",
        "scara_gym.envs.fuzzy_ipd_tune:ScaraFuzzyIPDTuneVectorEnv",
    ),
}
_MAX_EPISODE_STEPS = {
    SCHEDULED_ID: SCHEDULED_MAX_EPISODE_STEPS,
    SCHEDULE_V0_ID: SCHEDULED_V1_MAX_EPISODE_STEPS,
    SCHEDULE_V1_ID: SCHEDULED_V1_MAX_EPISODE_STEPS,
}


def canonical_id(env_id: str) -> str:
    """The current id of ``env_id``: a former id (:data:`LEGACY_IDS`) -> its new name; any other id unchanged.

    Parameters
    ----------
    env_id : str
        A Gymnasium env id.

    Returns
    -------
    str
        The id that names the same env now.
    """
    return LEGACY_IDS.get(env_id, env_id)


def _load(path: str) -> Any:
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


def _warn_legacy(old: str) -> None:
    # stacklevel 3: attributed to the caller of the creator (Gymnasium's make), not to this package
    warnings.warn(
        f"the env id {old} is deprecated: the same env is now {LEGACY_IDS[old]}", DeprecationWarning, stacklevel=3
    )


def _legacy_v1(**kwargs: Any) -> Any:
    """Creator behind the former id ScaraFuzzyIPD-v1: warns, then makes ScaraFuzzyIPDSchedule-v0's env."""
    _warn_legacy("ScaraFuzzyIPD-v1")
    return _load(_ENTRY_POINTS[SCHEDULE_V0_ID][0])(**kwargs)


def _legacy_v2(**kwargs: Any) -> Any:
    """Creator behind the former id ScaraFuzzyIPD-v2: warns, then makes ScaraFuzzyIPDSchedule-v1's env."""
    _warn_legacy("ScaraFuzzyIPD-v2")
    return _load(_ENTRY_POINTS[SCHEDULE_V1_ID][0])(**kwargs)


def _legacy_v1_vector(**kwargs: Any) -> Any:
    """Vector creator behind the former id ScaraFuzzyIPD-v1."""
    _warn_legacy("ScaraFuzzyIPD-v1")
    return _load(_ENTRY_POINTS[SCHEDULE_V0_ID][1])(**kwargs)


def _legacy_v2_vector(**kwargs: Any) -> Any:
    """Vector creator behind the former id ScaraFuzzyIPD-v2."""
    _warn_legacy("ScaraFuzzyIPD-v2")
    return _load(_ENTRY_POINTS[SCHEDULE_V1_ID][1])(**kwargs)


_LEGACY_CREATORS = {
    "ScaraFuzzyIPD-v1": ("scara_gym.envs:_legacy_v1", "scara_gym.envs:_legacy_v1_vector"),
    "ScaraFuzzyIPD-v2": ("scara_gym.envs:_legacy_v2", "scara_gym.envs:_legacy_v2_vector"),
}


def register_envs() -> None:
    """Register the scara-gym env ids, and the former ids of the scheduler, with Gymnasium (idempotent)."""
    import gymnasium as gym
    from gymnasium.envs.registration import EnvSpec

    for env_id, (entry, vector) in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=entry,
                vector_entry_point=vector,
                max_episode_steps=_MAX_EPISODE_STEPS.get(env_id),
            )
    for old, (entry, vector) in _LEGACY_CREATORS.items():
        if old not in gym.registry:
            # a key of its own with a spec named by the new id: gym.register would file it under its spec's id
            new = LEGACY_IDS[old]
            gym.registry[old] = EnvSpec(
                id=new, entry_point=entry, vector_entry_point=vector, max_episode_steps=_MAX_EPISODE_STEPS[new]
            )


__all__ = [
    "ENV_IDS",
    "LEGACY_IDS",
    "ONESHOT_ID",
    "SCHEDULED_ID",
    "SCHEDULED_MAX_EPISODE_STEPS",
    "SCHEDULED_V1_ID",
    "SCHEDULED_V1_MAX_EPISODE_STEPS",
    "SCHEDULED_V2_ID",
    "SCHEDULER_IDS",
    "SCHEDULE_V0_ID",
    "SCHEDULE_V1_ID",
    "canonical_id",
    "register_envs",
]
