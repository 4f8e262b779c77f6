"""Registration of the course's environments under the ``course/`` Gymnasium namespace.

Numpy envs also get a ``vector_entry_point``, so ``gym.make_vec(id, num_envs=N)`` returns the
batched numpy ``VectorEnv`` (no Python loop over envs). PyBullet envs are imported lazily.
"""

import gymnasium as gym

_M = "course_lib.envs"

_ENVS: dict[str, dict] = {
    "course/CartPole-v1": dict(
        entry_point=f"{_M}.cartpole:CartPoleEnv",
        vector_entry_point=f"{_M}.cartpole:CartPoleVectorEnv",
        max_episode_steps=500,
        reward_threshold=475.0,
    ),
    "course/CartPoleContinuous-v0": dict(
        entry_point=f"{_M}.cartpole:CartPoleContinuousEnv",
        vector_entry_point=f"{_M}.cartpole:CartPoleContinuousVectorEnv",
        max_episode_steps=500,
        reward_threshold=475.0,
    ),
    "course/CartPoleDryFriction-v0": dict(
        entry_point=f"{_M}.cartpole:CartPoleDryFrictionEnv",
        vector_entry_point=f"{_M}.cartpole:CartPoleDryFrictionVectorEnv",
        max_episode_steps=500,
        reward_threshold=475.0,
    ),
    "course/UpkieLike-v0": dict(
        entry_point=f"{_M}.upkie_like:UpkieLikeEnv",
        vector_entry_point=f"{_M}.upkie_like:UpkieLikeVectorEnv",
        max_episode_steps=2000,
    ),
    "course/UpkiePyBullet-v0": dict(
        entry_point=f"{_M}.upkie_pybullet:UpkiePyBulletEnv",
        max_episode_steps=2000,
    ),
    "course/CubeLift-v0": dict(
        entry_point=f"{_M}.cube_lift:CubeLiftEnv",
        max_episode_steps=60,
    ),
}


def register_envs() -> None:
    """Register every course environment (idempotent)."""
    for env_id, kwargs in _ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **kwargs)
