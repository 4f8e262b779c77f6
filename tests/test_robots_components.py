"""The balancer's pieces: rewards, history, low-pass filter, randomization sampler, wrappers."""

import gymnasium as gym
import numpy as np
import pytest

import course_lib  # noqa: F401
from course_lib.robots import components, rewards
from course_lib.robots.curriculum import Curriculum, CurriculumConfig
from course_lib.robots.wrappers import History, LowPass, Randomization


def make_vec(n=4, **kwargs):
    return gym.make_vec(
        "course/UpkieLike-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs
    )


def test_tip_reward_peaks_at_the_origin_and_penalizes_drift():
    obs = np.array([[0.0, 0.0, 0, 0], [0.0, 0.05, 0, 0], [np.arcsin(-0.05 / 0.58), 0.05, 0, 0]])
    r = rewards.tip_reward(obs)
    np.testing.assert_allclose(r, [1.0, np.exp(-1.0), 1.0], atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        rewards.tip_reward(np.zeros(4))


def test_shaped_reward_penalizes_tip_velocity_and_jerky_commands():
    obs = np.zeros((2, 4))
    obs[1, 3] = 1.0  # moving at 1 m/s
    calm = rewards.shaped_reward(obs, np.zeros((2, 1)), np.zeros((2, 1)))
    np.testing.assert_allclose(calm, [1.0, 1.0 - 0.1 * 1.0])
    jerky = rewards.shaped_reward(obs[:1], np.array([[0.1]]), np.array([[0.0]]))
    np.testing.assert_allclose(jerky, [1.0 - 100 * 0.01], atol=1e-12)


def test_push_history_keeps_oldest_first():
    h = np.arange(2 * 3 * 2, dtype=float).reshape(2, 3, 2)
    new = components.push_history(h, np.full((2, 2), -1.0))
    np.testing.assert_array_equal(new[:, :2], h[:, 1:])
    np.testing.assert_array_equal(new[:, 2], -1.0)
    assert h[0, 0, 0] == 0.0  # input untouched


def test_low_pass_step_is_a_first_order_lag():
    y = np.zeros((1, 1))
    for _ in range(50):  # one time constant of 0.05 s at dt = 1 ms
        y = components.low_pass_step(y, np.ones((1, 1)), 0.001, 0.05)
    assert 0.62 < y[0, 0] < 0.645  # 1 - (50/51)^50 = 0.628
    np.testing.assert_allclose(components.low_pass_step(y, np.ones((1, 1)), 0.001, 0.0), 1.0)


def test_sample_randomization_is_seeded_and_in_range():
    ranges = {"a": (0.5, 2.0), "delay": (0.0, 3.0)}
    one, two = (
        components.sample_randomization(ranges, 100, 3),
        components.sample_randomization(ranges, 100, 3),
    )
    np.testing.assert_array_equal(one["a"], two["a"])
    assert one["a"].min() >= 0.5 and one["a"].max() <= 2.0
    other = components.sample_randomization(ranges, 100, 4)
    assert not np.array_equal(one["a"], other["a"])
    with pytest.raises(ValueError, match="low > high"):
        components.sample_randomization({"a": (2.0, 1.0)}, 3, 0)


def test_history_wrapper_survives_autoreset_and_orders_pairs():
    env = History(make_vec(3, max_episode_steps=5), 3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 15)
    actions = []
    for t in range(14):  # crosses two autoresets (steps 6 and 12 restart the episodes)
        a = np.full((3, 1), 0.1 * (t + 1), dtype=np.float32)
        obs, *_ = env.step(a)
        actions.append(a[0, 0])
    # steps 13 and 14 are the first two of the 3rd episode: (reset pair, 1.3, 1.4), oldest first
    np.testing.assert_allclose(obs[0, [4, 9, 14]], [0.0, 1.3, 1.4], rtol=1e-6)


def test_low_pass_wrapper_uses_the_given_step_function():
    calls = []

    def step_fn(y, a, dt, tc):
        calls.append(tc)
        return components.low_pass_step(y, a, dt, tc)

    env = LowPass(make_vec(2), 0.05, dt=0.005, step_fn=step_fn)
    env.reset(seed=0)
    env.step(np.ones((2, 1), dtype=np.float32))
    assert calls == [0.05]
    np.testing.assert_allclose(env.y, 0.005 / 0.055)


def test_randomization_draws_per_env_parameters_and_delays_reproducibly():
    def params(seed):
        env = Randomization(make_vec(8), {"leg_length": (0.5, 1.5), "delay": (0.0, 3.0)}, seed=0)
        env.reset(seed=seed)
        return np.array(env.env.unwrapped.model.params.leg_length), env.delays.copy()

    (l1, d1), (l2, d2), (l3, _) = params(1), params(1), params(2)
    np.testing.assert_array_equal(l1, l2)
    np.testing.assert_array_equal(d1, d2)
    assert not np.array_equal(l1, l3)
    assert l1.min() >= 0.29 and l1.max() <= 0.87 and set(d1) <= {0, 1, 2, 3}


def test_randomized_pitch_bias_is_per_env_and_per_episode_and_only_in_the_observation():
    """The bias shifts the observed pitch by a constant drawn at each (auto)reset; the other
    entries and the true state (``info["state"]``, what rewards read) are untouched; at level 0
    there is no bias."""
    env = Randomization(make_vec(16, max_episode_steps=5), {"pitch_bias": (-0.08, 0.08)}, seed=0)
    obs, info = env.reset(seed=3)
    bias = obs[:, 0] - info["state"][:, 0]
    np.testing.assert_allclose(bias, env.biases, atol=1e-6)
    assert np.abs(bias).max() <= 0.08 and np.ptp(bias) > 0.05  # per env, within the range
    np.testing.assert_allclose(obs[:, 1:], info["state"][:, 1:], atol=1e-6)
    for _ in range(5):
        obs, _, _, truncated, info = env.step(np.zeros((16, 1), dtype=np.float32))
        np.testing.assert_allclose(obs[:, 0] - info["state"][:, 0], bias, atol=1e-6)
    assert truncated.all()
    obs, _, _, _, info = env.step(np.zeros((16, 1), dtype=np.float32))  # the autoreset
    new = obs[:, 0] - info["state"][:, 0]
    assert not np.allclose(new, bias)  # a new episode draws a new bias
    np.testing.assert_allclose(new, env.biases, atol=1e-6)
    flat = Randomization(make_vec(4), {"pitch_bias": (-0.08, 0.08)}, seed=0, level=0.0)
    obs, info = flat.reset(seed=0)
    np.testing.assert_allclose(obs, info["state"], atol=1e-6)


def test_delay_holds_back_the_command():
    env = Randomization(make_vec(1), {"delay": (2.0, 2.99)}, seed=0)
    env.reset(seed=0)
    out = [env.act(np.array([[float(t)]]), np.zeros(1, bool))[0, 0] for t in range(1, 5)]
    assert out == [0.0, 0.0, 1.0, 2.0]


def test_curriculum_raises_the_level_when_episodes_succeed():
    config = CurriculumConfig(
        start_level=0.25, step=0.25, window=4, success_rate=0.75, min_length=1
    )
    env = Curriculum(make_vec(4, max_episode_steps=10), config)
    env.reset(seed=0)
    for _ in range(40):
        env.step(np.zeros((4, 1), dtype=np.float32))
    assert env.level == 1.0 and len(env.levels) == 4
    with pytest.raises(ValueError):
        CurriculumConfig(step=0.0)
