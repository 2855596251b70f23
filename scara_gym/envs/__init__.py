"""Gymnasium environments of scara-gym, registered on ``import scara_gym``.

* ``ScaraFuzzyIPD-v0`` (:class:`~scara_gym.envs.scheduled.ScaraFuzzyIPDEnv`): gain scheduling, one
  decision per 20 ms interval, max_episode_steps = 100 (2 s horizon).
* ``ScaraFuzzyIPD-v1`` (:class:`~scara_gym.envs.scheduled_v1.ScaraFuzzyIPDV1Env`): gain scheduling with a
  rate-limited change of the constants per decision, the constants in effect and the task in the
  observation, a reward relative to the thesis preset over the same interval; one decision per 50 ms,
  max_episode_steps = 40.
* ``ScaraFuzzyIPD-v2`` (:class:`~scara_gym.envs.scheduled_v1.ScaraFuzzyIPDV2Env`): v1 with bumpless switching
  by default (a change of constants shifts the integral state so that the control signal stays continuous).
* ``ScaraFuzzyIPDTune-v0`` (:class:`~scara_gym.envs.oneshot.ScaraFuzzyIPDTuneEnv`): one-shot proposal of
  the constants for a task, reward log(J_baseline / J), one step per episode.

All have a native vector form: ``gym.make_vec(id, num_envs=n, vectorization_mode="vector_entry_point")``.
Options: :mod:`scara_gym.envs.options`. The env modules are imported only when an env is made.
"""

from __future__ import annotations

SCHEDULED_ID = "ScaraFuzzyIPD-v0"
SCHEDULED_V1_ID = "ScaraFuzzyIPD-v1"
SCHEDULED_V2_ID = "ScaraFuzzyIPD-v2"
ONESHOT_ID = "ScaraFuzzyIPDTune-v0"
ENV_IDS = (SCHEDULED_ID, ONESHOT_ID, SCHEDULED_V1_ID, SCHEDULED_V2_ID)
SCHEDULER_IDS = (SCHEDULED_ID, SCHEDULED_V1_ID, SCHEDULED_V2_ID)
"""The gain-scheduling ids (many decisions per episode), as opposed to the one-shot proposer."""
SCHEDULED_MAX_EPISODE_STEPS = 100
"""Registered TimeLimit of ScaraFuzzyIPD-v0: the default 2 s horizon over 20 ms decision intervals."""
SCHEDULED_V1_MAX_EPISODE_STEPS = 40
"""Registered TimeLimit of ScaraFuzzyIPD-v1 and -v2: the default 2 s horizon over 50 ms decision intervals."""


def register_envs() -> None:
    """Register the scara-gym env ids with gymnasium (idempotent)."""
    import gymnasium as gym

    if SCHEDULED_ID not in gym.registry:
        gym.register(id=SCHEDULED_ID, entry_point="scara_gym.envs.scheduled:ScaraFuzzyIPDEnv",
                     vector_entry_point="scara_gym.envs.vector:ScaraFuzzyIPDVectorEnv",
                     max_episode_steps=SCHEDULED_MAX_EPISODE_STEPS)
    if SCHEDULED_V1_ID not in gym.registry:
        gym.register(id=SCHEDULED_V1_ID, entry_point="scara_gym.envs.scheduled_v1:ScaraFuzzyIPDV1Env",
                     vector_entry_point="scara_gym.envs.scheduled_v1:ScaraFuzzyIPDV1VectorEnv",
                     max_episode_steps=SCHEDULED_V1_MAX_EPISODE_STEPS)
    if SCHEDULED_V2_ID not in gym.registry:
        gym.register(id=SCHEDULED_V2_ID, entry_point="scara_gym.envs.scheduled_v1:ScaraFuzzyIPDV2Env",
                     vector_entry_point="scara_gym.envs.scheduled_v1:ScaraFuzzyIPDV2VectorEnv",
                     max_episode_steps=SCHEDULED_V1_MAX_EPISODE_STEPS)
    if ONESHOT_ID not in gym.registry:
        gym.register(id=ONESHOT_ID, entry_point="scara_gym.envs.oneshot:ScaraFuzzyIPDTuneEnv",
                     vector_entry_point="scara_gym.envs.vector:ScaraFuzzyIPDTuneVectorEnv")


__all__ = [
    "ENV_IDS",
    "ONESHOT_ID",
    "SCHEDULED_ID",
    "SCHEDULED_MAX_EPISODE_STEPS",
    "SCHEDULED_V1_ID",
    "SCHEDULED_V1_MAX_EPISODE_STEPS",
    "SCHEDULED_V2_ID",
    "SCHEDULER_IDS",
    "register_envs",
]
