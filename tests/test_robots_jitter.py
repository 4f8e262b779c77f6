"""Jittering (course_lib.robots.jitter): the step-to-step change of a Gaussian policy's commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import course_lib  # noqa: F401  (registers the environments)
from course_lib.rl.policies import ActorCritic
from course_lib.robots.jitter import command_jitter
from course_lib.robots.pipeline import make_robot_env, plain_config
from course_lib.robots.transfer import UPKIE_LIKE


def constant_policy(sigma: float) -> ActorCritic:
    """A Gaussian policy whose mean action is 0 everywhere and whose std is ``sigma``."""
    config = plain_config()
    env = make_robot_env(config, env_id=UPKIE_LIKE)
    try:
        policy = ActorCritic.for_env(env, log_std_init=math.log(sigma))
    finally:
        env.close()
    with torch.no_grad():
        for p in policy.pi.parameters():
            p.zero_()
    return policy


def test_the_mean_does_not_jitter_and_the_samples_jitter_by_their_std():
    """Independent draws of std sigma change by sqrt(2) sigma per step (RMS); the mean action of
    this policy never changes. The robot, commanded nothing, falls: steps after a fall count not."""
    config, policy = plain_config(), constant_policy(0.3)
    mean = command_jitter(policy, config, n_episodes=8, steps=400, deterministic=True)
    sampled = command_jitter(policy, config, n_episodes=8, steps=400, deterministic=False)
    assert mean.rms_change == 0.0
    assert sampled.rms_change == pytest.approx(math.sqrt(2) * 0.3, rel=0.1)
    assert mean.up_rate == 0.0  # 0 m/s from a lean: every episode falls
    ended = np.isnan(mean.commands)
    assert ended.any() and not ended[:, 0].any()
    assert (np.diff(ended.astype(int), axis=1) >= 0).all()  # NaN from the fall on, never before
    again = command_jitter(policy, config, n_episodes=8, steps=400, deterministic=False)
    np.testing.assert_array_equal(again.commands, sampled.commands)  # seeded noise
    other = command_jitter(
        policy, config, n_episodes=8, steps=400, deterministic=False, noise_seed=1
    )
    assert not np.array_equal(other.commands, sampled.commands, equal_nan=True)


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="n_episodes >= 1 and steps >= 2"):
        command_jitter(constant_policy(0.3), plain_config(), n_episodes=0)
