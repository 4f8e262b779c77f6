"""Stacked stochastic wrappers draw their own streams; a single wrapper draws what it always drew
(issue 27). The recorded values below were produced by the code *before* the change (main at
40a16b7, ``reset(seed=7)``), so a single wrapper's draws, and the labs' numbers built on them,
are unchanged."""

import gymnasium as gym
import numpy as np
import pytest

import course_lib  # noqa: F401
from course_lib.envs.wrappers import (
    ActionDelay,
    ActionNoise,
    DomainRandomization,
    ObservationNoise,
)
from course_lib.robots.wrappers import Randomization

UPKIE = "course/UpkieLike-v0"
NONE = np.zeros(1, dtype=bool)


def _vec(n=3):
    return gym.make_vec(UPKIE, num_envs=n)


# ----- a single wrapper: the values recorded from the code before the change ------------------


def test_single_wrappers_draw_the_values_recorded_before_the_change():
    # Recorded from main at 40a16b7 (before the change), hard-coded here on purpose.
    env = ActionNoise(_vec(2), 0.1, seed=5)
    assert env.rng.standard_normal(2).tolist() == [-0.8019314252534474, -1.324358995628145]
    env = ActionNoise(_vec(2), 0.1, seed=5)
    env.reset(seed=7)
    assert env.rng.standard_normal(2).tolist() == [0.34736176866043106, -2.3378561559560835]
    env = ObservationNoise(_vec(2), 0.1, seed=5)
    env.reset(seed=7)
    assert env.rng.standard_normal(2).tolist() == [0.4718751428660004, -0.7615135697624378]
    env = ObservationNoise(gym.make(UPKIE), 0.1, seed=0)
    obs, info = env.reset(seed=7)
    assert (obs - info["state"]).tolist() == [
        0.01751196994574497,
        -0.05107079818844795,
        -0.12268857948212372,
        0.06668855249881744,
    ]
    env = ActionNoise(gym.make(UPKIE), 0.1, seed=0)
    env.reset(seed=7)
    assert env.act(np.zeros((1, 1)), NONE).tolist() == [[0.03473617509007454]]
    env = ActionDelay(_vec(6), 3, randomize=True)
    env.reset(seed=7)
    assert env.delays.tolist() == [2, 0, 3, 1, 2, 1]
    env = DomainRandomization(_vec(3), {"leg_length": 0.5})
    env.reset(seed=7)
    assert np.asarray(env.unwrapped.model.params.leg_length).tolist() == [
        0.8555194611573107,
        0.8030489975288871,
        0.4245428512714175,
    ]
    env = DomainRandomization(gym.make("course/CartPole-v1"), {"masspole": 0.5, "length": 0.5})
    env.reset(seed=7)
    p = env.unwrapped.model.params
    assert [p.masspole, p.length] == [0.14750335537195014, 0.6922836185593855]
    ranges = {"body_mass": (0.8, 1.2), "delay": (0, 3), "pitch_bias": (-0.1, 0.1)}
    env = Randomization(_vec(3), ranges)
    env.reset(seed=7)
    assert np.asarray(env.unwrapped.model.params.body_mass).tolist() == [
        4.940429230062617,
        5.157239661127865,
        5.648366972421019,
    ]
    assert env.delays.tolist() == [0, 1, 2]
    assert env.biases.tolist() == pytest.approx(
        [-0.024016184732317924, -0.09287089854478836, -0.07446278631687164], abs=0
    )


# ----- two of each, stacked -------------------------------------------------------------------


def _noise_draws(outer, inner, seed):
    outer.reset(seed=seed)
    return inner.rng.standard_normal(64), outer.rng.standard_normal(64)


@pytest.mark.parametrize("cls", [ActionNoise, ObservationNoise])
def test_two_noise_wrappers_draw_distinct_reproducible_streams(cls):
    inner = cls(_vec(), 0.1, seed=0)
    outer = cls(inner, 0.1, seed=0)  # the same constructor seed too
    assert not np.array_equal(inner.rng.standard_normal(8), outer.rng.standard_normal(8))
    a_in, a_out = _noise_draws(outer, inner, 11)
    assert not np.allclose(a_in, a_out)
    b_in, b_out = _noise_draws(outer, inner, 11)
    np.testing.assert_array_equal(a_in, b_in)  # the same seed: the same draws
    np.testing.assert_array_equal(a_out, b_out)
    c_in, c_out = _noise_draws(outer, inner, 12)
    assert not np.allclose(a_out, c_out)


def test_two_action_noises_add_sqrt2_sigma_not_2_sigma():
    """Before: both wrappers added the same noise, std 2 sigma."""
    env = ActionNoise(ActionNoise(gym.make_vec("course/CartPoleContinuous-v0", 4096), 0.1), 0.1)
    env.reset(seed=0)
    sent = env.act(env.env.act(np.zeros((4096, 1)), np.zeros(4096, bool)), np.zeros(4096, bool))
    assert np.std(sent) == pytest.approx(0.1 * np.sqrt(2), rel=0.05)


def test_two_domain_randomizations_draw_different_factors():
    """Before: both drew factors 1.395, 1.3604, 0.8214, 0.8169 (issue 27)."""
    base = gym.make("course/CartPole-v1")
    env = DomainRandomization(DomainRandomization(base, {"masspole": 0.5}), {"length": 0.5})
    factors = []
    for seed in (0, 1, 2, 0):
        env.reset(seed=seed)
        p = env.unwrapped.model.params
        factors.append((p.masspole / 0.1, p.length / 0.5))
    assert all(not np.isclose(m, length) for m, length in factors)
    assert factors[3] == factors[0]  # re-reset with seed 0: the same draws
    assert factors[0][0] == pytest.approx(1.3949727407898387)  # the inner one: as before


def test_two_randomized_delays_and_two_randomizations_draw_their_own():
    env = ActionDelay(ActionDelay(_vec(32), 5, randomize=True), 5, randomize=True)
    env.reset(seed=3)
    first = (env.env.delays.copy(), env.delays.copy())
    assert not np.array_equal(*first)
    env.reset(seed=3)
    np.testing.assert_array_equal(first[0], env.env.delays)
    np.testing.assert_array_equal(first[1], env.delays)
    fixed = ActionDelay(ActionDelay(_vec(32), 2), 5, randomize=True)  # a fixed delay draws nothing
    fixed.reset(seed=3)
    np.testing.assert_array_equal(fixed.delays, first[0])  # so this one is the innermost draw
    inner = Randomization(_vec(16), {"pitch_bias": (-0.1, 0.1)})
    outer = Randomization(inner, {"delay": (0, 4), "pitch_bias": (-0.1, 0.1)})
    outer.reset(seed=5)
    assert not np.allclose(inner.biases, outer.biases)
    biases = outer.biases.copy()
    outer.reset(seed=5)
    np.testing.assert_array_equal(outer.biases, biases)
