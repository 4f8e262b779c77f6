"""The cart-pole family: Gymnasium parity, dry friction, input errors, checker."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import course_lib  # noqa: F401  (registers the course envs)
from course_lib.envs.cartpole import CartPoleDryFrictionModel, CartPoleParams

NUMPY_IDS = [
    "course/CartPole-v1",
    "course/CartPoleContinuous-v0",
    "course/CartPoleDryFriction-v0",
    "course/UpkieLike-v0",
]


def test_single_cartpole_matches_gymnasium_bit_for_bit():
    rng = np.random.default_rng(0)
    ref, ours = gym.make("CartPole-v1"), gym.make("course/CartPole-v1")
    o_ref, _ = ref.reset(seed=3)
    o_ours, _ = ours.reset(seed=3)
    assert np.array_equal(o_ref, o_ours)
    episodes = 0
    for _ in range(5000):
        a = int(rng.integers(2))
        out_ref, out_ours = ref.step(a), ours.step(a)
        assert np.array_equal(out_ref[0], out_ours[0])
        assert out_ref[0].dtype == out_ours[0].dtype == np.float32
        assert out_ref[1:4] == out_ours[1:4]
        if out_ref[2] or out_ref[3]:
            seed = int(rng.integers(10_000))
            assert np.array_equal(ref.reset(seed=seed)[0], ours.reset(seed=seed)[0])
            episodes += 1
    assert episodes > 100  # the comparison went through many terminations


def test_batched_cartpole_matches_gymnasium_vector_env_bit_for_bit():
    rng = np.random.default_rng(1)
    n = 32
    ref = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    ours = gym.make_vec("course/CartPole-v1", num_envs=n)
    assert type(ours).__name__ == "CartPoleVectorEnv" and ours.num_envs == n
    assert ours.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert np.array_equal(ref.reset(seed=5)[0], ours.reset(seed=5)[0])
    dones = 0
    for _ in range(2000):
        a = rng.integers(2, size=n)
        out_ref, out_ours = ref.step(a), ours.step(a)
        for x, y in zip(out_ref[:4], out_ours[:4]):
            assert np.array_equal(x, y) and x.dtype == y.dtype
        dones += int(out_ref[2].sum() + out_ref[3].sum())
    assert dones > 1000  # autoresets were exercised


def test_zero_friction_equals_continuous_variant():
    rng = np.random.default_rng(2)
    cont = gym.make_vec("course/CartPoleContinuous-v0", num_envs=64)
    dry = gym.make_vec("course/CartPoleDryFriction-v0", num_envs=64, friction=0.0)
    assert np.array_equal(cont.reset(seed=0)[0], dry.reset(seed=0)[0])
    for _ in range(600):
        a = rng.uniform(-1, 1, size=(64, 1))
        for x, y in zip(cont.step(a)[:4], dry.step(a)[:4]):
            assert np.array_equal(x, y)


def _push(friction, force_fraction, steps=100):
    """Cart at rest, pole upright, constant force: returns the final state."""
    model = CartPoleDryFrictionModel(CartPoleParams(friction=friction))
    state = np.zeros((1, 4))
    action = np.full((1, 1), force_fraction)
    for _ in range(steps):
        state = model.step(state, action)
    return state[0]


def test_dry_friction_stiction():
    mu = 0.2
    f_static = mu * 1.1 * 9.8  # N, = 2.156 N
    below = _push(mu, 0.9 * f_static / 10.0)
    assert np.abs(below).max() < 1e-9  # stays put, pole still upright
    above = _push(mu, 1.1 * f_static / 10.0)
    assert above[0] > 0.01 and above[1] > 0.0  # slides forward
    free = _push(0.0, 1.1 * f_static / 10.0)
    assert free[0] > above[0]  # kinetic friction slows it


def test_dry_friction_stops_a_sliding_cart_without_reversing():
    model = CartPoleDryFrictionModel(CartPoleParams(friction=0.5))
    state = np.array([[0.0, 1.0, 0.0, 0.0]])
    velocities = []
    for _ in range(100):
        state = model.step(state, np.zeros((1, 1)))
        velocities.append(state[0, 1])
    velocities = np.array(velocities)
    assert velocities.min() >= -1e-12 and abs(velocities[-1]) < 1e-12  # rounding only


@pytest.mark.parametrize("env_id", NUMPY_IDS)
def test_check_env_and_make_vec(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # infinite Box bounds, as Gymnasium's own CartPole
        check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    venv = gym.make_vec(env_id, num_envs=8)
    assert isinstance(venv, gym.vector.VectorEnv) and venv.num_envs == 8
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (8, 4) and obs.dtype == np.float32


@pytest.mark.parametrize("env_id", NUMPY_IDS)
def test_bad_actions_raise_clear_errors(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    venv = gym.make_vec(env_id, num_envs=4)
    venv.reset(seed=0)
    discrete = env_id == "course/CartPole-v1"
    good_single = 1 if discrete else np.zeros(1)
    env.step(good_single)
    wrong_shape = np.array([0, 1]) if discrete else np.zeros(2)
    with pytest.raises(ValueError, match="shape"):
        env.step(wrong_shape)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.nan if discrete else np.array([np.nan]))
    with pytest.raises(ValueError, match="out of the action space"):
        env.step(2 if discrete else np.array([1e3]))
    bad_batch = np.zeros(3, dtype=int) if discrete else np.zeros((3, 1))
    with pytest.raises(ValueError, match="batch size"):
        venv.step(bad_batch)


def test_state_option_sets_the_start():
    env = gym.make("course/CartPoleContinuous-v0")
    start = [0.1, -0.2, 0.05, 0.3]
    obs, _ = env.reset(seed=0, options={"state": start})
    assert np.allclose(obs, start)
    venv = gym.make_vec("course/CartPoleDryFriction-v0", num_envs=3)
    starts = np.arange(12.0).reshape(3, 4) / 100
    assert np.allclose(venv.reset(options={"state": starts})[0], starts)
    with pytest.raises(ValueError, match="options\\['state'\\]"):
        venv.reset(options={"state": np.zeros(5)})
