"""The balancer pipeline: configuration round trip, a training that learns and transfers."""

import json

import numpy as np
import pytest

import course_lib  # noqa: F401
from course_lib.robots.pipeline import (
    BalancerConfig,
    make_robot_env,
    make_training_env,
    plain_config,
    robust_config,
    train_balancer,
)
from course_lib.robots.transfer import PYBULLET, UPKIE_LIKE, evaluate_transfer, initial_states


def test_config_round_trip_and_errors(tmp_path):
    config = robust_config(seed=3)
    assert BalancerConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="reward"):
        BalancerConfig(reward="nope")
    with pytest.raises(ValueError, match="unknown"):
        BalancerConfig.from_dict({"colour": 1})
    with pytest.raises(ValueError, match="reward_sigma"):
        BalancerConfig(reward_sigma=0.0)
    with pytest.raises(ValueError, match="observation_noise"):
        BalancerConfig(observation_noise=(0.0, -1.0, 0.0, 0.0))


def test_the_recipe_trains_on_every_start_the_robot_is_judged_on():
    """The curriculum's initial states at full level hold the transfer's initial-state law (a
    policy meets no start on the robot that it never met in training); before, its pitch rates
    stopped at 0.2 rad/s against the robot's 0.3 rad/s. Checked on sampled starts, not numbers."""
    from course_lib.robots.curriculum import CurriculumConfig, initial_state_sampler
    from course_lib.robots.transfer import initial_state_sampler_like_transfer

    config = robust_config()
    train_states = initial_state_sampler(CurriculumConfig(**config.curriculum), lambda: 1.0)
    rng = np.random.default_rng(0)
    trained = np.abs(train_states(rng, 200_000)).max(axis=0)
    robot = np.abs(initial_state_sampler_like_transfer()(rng, 200_000)).max(axis=0)
    assert (trained >= robot - 1e-3).all(), (trained, robot)  # sampled maxima of two supports
    assert 0 < config.validation_tolerance < 0.05
    with pytest.raises(ValueError, match="validation_tolerance"):
        BalancerConfig(validation_tolerance=1.0)


def test_training_env_and_robot_env_agree_on_spaces():
    config = robust_config()
    env, curriculum = make_training_env(config, 4)
    robot = make_robot_env(config, UPKIE_LIKE)
    assert env.single_observation_space.shape == robot.observation_space.shape == (50,)
    assert env.single_action_space == robot.action_space
    assert curriculum is not None and curriculum.level == 0.25
    env.close()
    robot.close()


def test_a_crooked_robot_shows_the_policy_a_biased_pitch_and_is_judged_on_the_true_state():
    """``pitch_bias`` (lab 5's robot) shifts only what the policy observes: the history of the
    deployed wrappers holds the biased pitch; ``info["state"]`` stays the true one."""
    config = plain_config(history=2)
    for env_id in (UPKIE_LIKE, PYBULLET):
        robot = make_robot_env(config, env_id, pitch_bias=0.06)
        state = np.array([0.1, 0.0, 0.0, 0.0])
        obs, info = robot.reset(seed=0, options={"state": state})
        for _ in range(3):
            assert obs[-5] == pytest.approx(info["state"][0] + 0.06, abs=1e-5), env_id
            np.testing.assert_allclose(obs[-4:-1], info["state"][1:], atol=1e-5)
            obs, _, _, _, info = robot.step(np.zeros(1, dtype=np.float32))
        robot.close()


def test_initial_states_are_seeded_and_bounded():
    a, b = initial_states(50, 0), initial_states(50, 0)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a) <= [0.15, 0.0, 0.3, 0.2])
    np.testing.assert_array_equal(initial_states(3, 0), a[:3])  # episode i does not depend on n


def test_untrained_policy_falls_on_pybullet():
    config = plain_config()
    result = train_balancer(
        config.replace(ppo={**config.ppo, "total_timesteps": 2048}), show_progress=False
    )
    transfer = evaluate_transfer(
        result.policy, config, 3, seed=0, env_id=PYBULLET, show_progress=False
    )
    assert transfer.success_rate == 0.0 and transfer.lengths.max() < 2000


def test_bootstrap_interval_of_the_median_over_seeds():
    from course_lib.robots.bench import bootstrap_median_ci

    median, low, high = bootstrap_median_ci([0.9, 1.0, 0.96, 0.3, 0.98])
    assert median == 0.96 and low <= median <= high and low >= 0.3 and high <= 1.0
    assert low < high
    assert bootstrap_median_ci([0.5] * 5) == (0.5, 0.5, 0.5)
    with pytest.raises(ValueError):
        bootstrap_median_ci([])
