"""Getting a batched Gymnasium ``VectorEnv`` for any env id or env instance."""

from __future__ import annotations

import gymnasium as gym
from gymnasium.vector import AutoresetMode


def make_vec_env(env_id: str, num_envs: int, **env_kwargs) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``env_id``: the env's batched numpy version when it has one
    (``vector_entry_point``), else a ``SyncVectorEnv``. Autoreset mode: NEXT_STEP."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be at least 1, got {num_envs}")
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as error:
        raise ValueError(f"unknown environment id {env_id!r}: {error}") from None
    mode = "vector_entry_point" if spec.vector_entry_point is not None else "sync"
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode, **env_kwargs)


def as_vector_env(env) -> gym.vector.VectorEnv:
    """Accept a ``VectorEnv`` as is, or wrap a single ``gym.Env`` in a one-env ``SyncVectorEnv``.

    Raises ValueError for a vector env whose autoreset mode is not NEXT_STEP (the rollout
    buffer relies on it).
    """
    if isinstance(env, gym.vector.VectorEnv):
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if mode not in (AutoresetMode.NEXT_STEP, "NextStep"):
            raise ValueError(f"the vector env must autoreset in NEXT_STEP mode, got {mode}")
        return env
    if isinstance(env, gym.Env):
        return gym.vector.SyncVectorEnv([lambda: env])
    raise TypeError(f"expected a gymnasium Env or VectorEnv, got {type(env).__name__}")


def env_id_of(env) -> str | None:
    """The registered id behind an env or vector env, if any."""
    spec = getattr(env, "spec", None)
    if spec is None and hasattr(env, "envs"):
        spec = getattr(env.envs[0], "spec", None)
    return getattr(spec, "id", None)
