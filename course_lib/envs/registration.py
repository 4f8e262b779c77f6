"""Registration of the course's environments under the ``course/`` Gymnasium namespace."""

import gymnasium as gym

_ENVS: dict[str, dict] = {}


def register_envs() -> None:
    """Register every course environment (idempotent)."""
    for env_id, kwargs in _ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **kwargs)
