"""Rollouts over a vector env with NEXT_STEP autoreset: masks, final observations, statistics."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from course_lib.rl import ActorCritic
from course_lib.rl.buffer import RolloutBuffer
from course_lib.rl.vector import as_vector_env


class Counter(gym.Env):
    """Observation: steps taken in the episode; reward 1; terminates after ``end`` steps."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, end: int):
        self.end, self.t = end, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        return np.array([self.t], dtype=np.float32), 1.0, self.t >= self.end, False, {}


def make_counters():
    # env 0 terminates after 2 steps; env 1 is truncated by the time limit after 3 steps
    envs = [lambda: Counter(2), lambda: gym.wrappers.TimeLimit(Counter(100), 3)]
    return gym.vector.SyncVectorEnv(envs)


def test_autoreset_steps_are_masked_and_final_obs_kept():
    env = make_counters()
    torch.manual_seed(0)
    policy = ActorCritic.for_env(env)
    buffer = RolloutBuffer(env, n_steps=8, seed=0)
    buffer.collect(policy, torch.Generator().manual_seed(0))
    # env 0: steps (0->1), (1->2 terminal), reset step, (0->1), (1->2 terminal), reset, ...
    np.testing.assert_array_equal(buffer.valid[:, 0], [1, 1, 0, 1, 1, 0, 1, 1])
    np.testing.assert_array_equal(buffer.terminated[:, 0], [0, 1, 0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(buffer.valid[:, 1], [1, 1, 1, 0, 1, 1, 1, 0])
    np.testing.assert_array_equal(buffer.truncated[:, 1], [0, 0, 1, 0, 0, 0, 1, 0])
    # the observation stored after the truncated step is the final one (3), not the reset (0)
    assert buffer.obs[3, 1, 0] == 3.0 and buffer.obs[4, 1, 0] == 0.0
    assert buffer.episodes == 3 + 2
    assert sorted(buffer.episode_returns) == [2.0, 2.0, 2.0, 3.0, 3.0]
    assert sorted(buffer.episode_lengths) == [2, 2, 2, 3, 3]


def test_episode_statistics_carry_across_rollouts():
    env = make_counters()
    policy = ActorCritic.for_env(env)
    buffer = RolloutBuffer(env, n_steps=2, seed=0)
    gen = torch.Generator().manual_seed(0)
    for _ in range(4):
        buffer.collect(policy, gen)
    # 8 steps as above, in 4 rollouts of 2: same episodes, same lengths
    assert sorted(buffer.episode_lengths) == [2, 2, 2, 3, 3]


def test_collect_episodes_masks_everything_after_the_first_episode():
    env = make_counters()
    policy = ActorCritic.for_env(env)
    buffer = RolloutBuffer(env, n_steps=10, seed=0)
    steps = buffer.collect_episodes(policy, 10, torch.Generator().manual_seed(0))
    assert buffer.rows == 3 and steps == 6
    np.testing.assert_array_equal(buffer.valid[:3], [[1, 1], [1, 1], [0, 1]])


def test_single_env_is_wrapped_and_bad_env_rejected():
    vec = as_vector_env(Counter(3))
    assert vec.num_envs == 1
    with pytest.raises(TypeError, match="Env or VectorEnv"):
        as_vector_env("CartPole-v1")
