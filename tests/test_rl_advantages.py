"""Returns-to-go, GAE and advantage normalization against values computed by hand."""

import numpy as np
import pytest

from course_lib.rl import gae, normalize_advantages, returns_to_go


def test_returns_to_go_by_hand_with_episode_boundary():
    rewards = np.array([1.0, 2.0, 3.0, 4.0])
    dones = np.array([False, True, False, False])
    g = 0.5
    expected = [1 + g * 2, 2, 3 + g * 4, 4]  # the episode boundary after step 1 cuts the sum
    np.testing.assert_allclose(returns_to_go(rewards, dones, g), expected)


def test_returns_to_go_batched_columns_are_independent():
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=(7, 3))
    dones = rng.random((7, 3)) < 0.3
    batched = returns_to_go(rewards, dones, 0.9)
    for i in range(3):
        np.testing.assert_allclose(batched[:, i], returns_to_go(rewards[:, i], dones[:, i], 0.9))


def test_gae_by_hand_terminated_and_truncated():
    # env 0: steps 0-1 form an episode that *terminates* at step 1; steps 2-3 continue to the end
    # env 1: the episode is *truncated* at step 1, so step 1 bootstraps from V(final obs) = 10
    rewards = np.array([[1.0, 1.0], [1.0, 1.0], [0.0, 0.0], [2.0, 2.0]])
    values = np.array([[0.5, 0.5], [0.4, 0.4], [0.3, 0.3], [0.2, 0.2]])
    next_values = np.array([[0.4, 0.4], [7.0, 10.0], [0.2, 0.2], [1.0, 1.0]])
    terminated = np.array([[0, 0], [1, 0], [0, 0], [0, 0]], dtype=bool)
    dones = np.array([[0, 0], [1, 1], [0, 0], [0, 0]], dtype=bool)
    gamma, lam = 0.9, 0.5
    adv = gae(rewards, values, next_values, terminated, dones, gamma, lam)

    def by_hand(v_final, term):
        d1 = 1.0 + gamma * (0.0 if term else v_final) - 0.4
        d0 = 1.0 + gamma * 0.4 - 0.5
        d3 = 2.0 + gamma * 1.0 - 0.2
        d2 = 0.0 + gamma * 0.2 - 0.3
        return [d0 + gamma * lam * d1, d1, d2 + gamma * lam * d3, d3]

    np.testing.assert_allclose(adv[:, 0], by_hand(7.0, term=True))
    np.testing.assert_allclose(adv[:, 1], by_hand(10.0, term=False))


def test_gae_limits_lambda_zero_is_td_and_one_is_monte_carlo():
    rng = np.random.default_rng(1)
    t, n = 9, 4
    rewards, values, next_values = rng.normal(size=(3, t, n))
    terminated = rng.random((t, n)) < 0.2
    dones = terminated | (rng.random((t, n)) < 0.1)
    td = rewards + 0.95 * (1 - terminated) * next_values - values
    np.testing.assert_allclose(gae(rewards, values, next_values, terminated, dones, 0.95, 0.0), td)
    # lambda = 1 without any done and with a bootstrap at the end: discounted rewards + V_T - V_t
    none = np.zeros((t, n), dtype=bool)
    next_v = np.vstack([values[1:], next_values[-1:]])
    adv = gae(rewards, values, next_v, none, none, 0.95, 1.0)
    mc = returns_to_go(
        np.vstack([rewards[:-1], rewards[-1:] + 0.95 * next_values[-1:]]), none, 0.95
    )
    np.testing.assert_allclose(adv, mc - values)


def test_normalize_over_the_whole_batch():
    rng = np.random.default_rng(2)
    adv = rng.normal(3.0, 2.0, size=(50, 4)) + np.arange(4)  # per-env offsets must survive
    out = normalize_advantages(adv)
    assert abs(out.mean()) < 1e-12 and abs(out.std() - 1) < 1e-6
    assert not np.allclose(out.mean(axis=0), 0.0)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="share one shape"):
        returns_to_go(np.zeros(3), np.zeros(4, dtype=bool), 0.9)
    with pytest.raises(ValueError, match="gamma"):
        returns_to_go(np.zeros(3), np.zeros(3, dtype=bool), 1.5)
    with pytest.raises(ValueError, match="lam"):
        z = np.zeros(3)
        gae(z, z, z, z, z, 0.9, -0.1)
    with pytest.raises(ValueError, match="empty"):
        normalize_advantages(np.zeros(0))
