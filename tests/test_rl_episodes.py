"""The episode collector that lab 3's own REINFORCE loop is given."""

from __future__ import annotations

import numpy as np
import torch

import course_lib  # noqa: F401  (registers the course environments)
from course_lib.rl.episodes import EpisodeCollector


def _collect(env_id: str, seed: int, batches: int = 2):
    collector = EpisodeCollector(env_id, 4, seed)
    policy = collector.new_policy()
    out = [collector.collect(policy) for _ in range(batches)]
    collector.close()
    return collector, policy, out


def test_one_finished_episode_per_env_as_plain_arrays():
    collector, policy, batches = _collect("course/CartPole-v1", 3)
    assert collector.episodes == 8
    for episodes in batches:
        assert len(episodes) == 4
        for e in episodes:
            n = len(e)
            assert n >= 1 and e.obs.shape == (n, 4) and e.rewards.shape == (n,)
            assert e.actions.shape == (n,) and e.actions.dtype == np.int64
            np.testing.assert_array_equal(e.rewards, np.ones(n))  # CartPole: 1 per step
            assert e.terminated == (n < 500)  # a pole that fell, or the time limit
            assert np.all(np.abs(e.obs[:, 2]) <= 0.2095)  # every stored step is before the fall
    # the counts agree with the buffer's episode statistics
    lengths = [len(e) for episodes in batches for e in episodes]
    assert sum(lengths) <= collector.steps
    assert sorted(collector.buffer.episode_lengths) == sorted(lengths)


def test_a_seed_fixes_the_run_and_another_changes_it():
    _, p0, a = _collect("course/CartPole-v1", 5)
    _, p1, b = _collect("course/CartPole-v1", 5)
    _, _, c = _collect("course/CartPole-v1", 6)
    for x, y in zip(a, b):
        for e, f in zip(x, y):
            np.testing.assert_array_equal(e.obs, f.obs)
            np.testing.assert_array_equal(e.actions, f.actions)
    for key, value in p0.state_dict().items():
        torch.testing.assert_close(value, p1.state_dict()[key], rtol=0, atol=0)
    assert any(not np.array_equal(e.obs, f.obs) for e, f in zip(a[0], c[0]))


def test_new_policy_leaves_the_global_rng_alone():
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    EpisodeCollector("course/CartPole-v1", 2, 1).new_policy()
    torch.testing.assert_close(torch.rand(3), expected)


def test_continuous_actions_are_stored_as_drawn():
    _, policy, batches = _collect("course/CartPoleContinuous-v0", 2, batches=1)
    assert not policy.discrete
    for e in batches[0]:
        assert e.actions.shape == (len(e), 1) and e.actions.dtype == np.float32
    actions = np.concatenate([e.actions for e in batches[0]])
    assert np.abs(actions).max() > 1.0  # unclipped draws (std 1): some leave [-1, 1]


def test_max_steps_cuts_long_episodes():
    collector = EpisodeCollector("course/CartPole-v1", 3, 0, max_steps=5)
    episodes = collector.collect(collector.new_policy())
    assert all(len(e) <= 5 for e in episodes)
    assert all(e.terminated or len(e) == 5 for e in episodes)
