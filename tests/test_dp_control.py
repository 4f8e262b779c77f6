"""Greedy policies from discretized systems control the continuous systems."""

import gymnasium as gym
import numpy as np
import pytest

from course_lib.dp import (
    GreedyController,
    cartpole_balance,
    pendulum_swingup,
    run_on_gym_pendulum,
    simulate,
    value_iteration,
)
from course_lib.envs.pendulum import (
    MAX_TORQUE,
    angle_normalize,
    observation_from_state,
    pendulum_reward,
    pendulum_step,
    state_from_observation,
)


def test_batched_pendulum_matches_gymnasium():
    env = gym.make("Pendulum-v1").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    states = rng.uniform([-4, -8], [4, 8], (20, 2))
    torques = rng.uniform(-3, 3, 20)
    ours = pendulum_step(states, torques)
    rewards = pendulum_reward(states, torques)
    for x, u, nxt, r in zip(states, torques, ours, rewards):
        env.state = x.copy()
        obs, reward, *_ = env.step(np.array([u]))
        np.testing.assert_allclose(env.state, nxt, atol=1e-12)
        np.testing.assert_allclose(obs, observation_from_state(nxt), atol=1e-6)
        assert reward == pytest.approx(r)
    np.testing.assert_allclose(
        state_from_observation(observation_from_state(states))[:, 1], states[:, 1]
    )
    env.close()


@pytest.fixture(scope="module")
def pendulum():
    system = pendulum_swingup(101, 101, 5, 0.99)
    return system, value_iteration(system.mdp, 1e-4, stopping="span")


def test_full_torque_alone_cannot_lift_the_pendulum():
    x = np.array([np.pi, 0.0])
    thetas = []
    for _ in range(200):
        x = pendulum_step(x, MAX_TORQUE)
        thetas.append(angle_normalize(x[0]))
    assert np.min(np.abs(thetas)) > np.pi / 2


@pytest.mark.parametrize("mode", ["lookahead", "q"])
def test_greedy_policy_swings_up_and_holds_on_gymnasium_pendulum(pendulum, mode):
    system, result = pendulum
    run = run_on_gym_pendulum(GreedyController(system, result.values, mode), steps=200)
    theta = run["states"][:, 0]
    assert np.max(np.abs(theta[:40])) > 2.5  # it starts hanging
    assert np.max(np.abs(theta[-60:])) < 0.1, "not held upright over the last 3 s"
    assert np.max(np.abs(run["torques"])) <= MAX_TORQUE


def test_swing_up_from_many_states_on_batched_dynamics(pendulum):
    system, result = pendulum
    x0 = np.random.default_rng(0).uniform([-np.pi, -6], [np.pi, 6], (64, 2))
    run = simulate(system, GreedyController(system, result.values), x0, 200)
    assert np.max(np.abs(angle_normalize(run["states"][-40:, :, 0]))) < 0.1


def test_cartpole_balance_policy_survives_500_steps():
    system = cartpole_balance()
    result = value_iteration(system.mdp, 1e-3)
    x0 = np.random.default_rng(1).uniform(-0.05, 0.05, (100, 4))
    run = simulate(system, GreedyController(system, result.values), x0, 500)
    assert run["alive"][-1].mean() >= 0.95


def test_pendulum_frames_show_the_rod_where_theta_says():
    from course_lib.dp.animation import pendulum_frames

    up, right = pendulum_frames(np.array([0.0, np.pi / 2]), 0.05, np.array([1.0]), size=80)
    assert up.shape == (80, 80, 3) and up.dtype == np.uint8
    blue = lambda frame: (frame[..., 2] > 150) & (frame[..., 0] < 100)  # noqa: E731
    rows, cols = np.nonzero(blue(up))
    assert rows.mean() < 40 and abs(cols.mean() - 40) < 5  # above the pivot
    rows, cols = np.nonzero(blue(right))
    assert cols.mean() > 45  # to the right
