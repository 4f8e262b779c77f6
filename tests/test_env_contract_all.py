"""Every registered ``course/`` id through one table of the environment contract (issue 27).

Each row of ``CASES`` gives an id a valid state, a settable parameter and one it cannot honour;
every test runs all ids (the PyBullet ones included) through the same checks: bad options raise
one ``ValueError`` naming the env and the option, ``state``/``state_sampler``/``params``/
``param_sampler`` are honoured, seeds reproduce, and ``info["state"]`` comes back after every
reset and step.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import course_lib  # noqa: F401
from course_lib.envs.registration import _ENVS
from course_lib.envs.wrappers import DomainRandomization, control_period

# id -> (class name in messages, a valid state, {param: value}, a param it must refuse, dt in s)
CASES = {
    "course/CartPole-v1": (
        "CartPoleEnv",
        [0.01, 0.0, -0.02, 0.0],
        {"force_mag": 5.0},
        "wheel_radius",
        0.02,
    ),
    "course/CartPoleContinuous-v0": (
        "CartPoleContinuousEnv",
        [0.01, 0.0, -0.02, 0.0],
        {"masspole": 0.3},
        "leg_length",
        0.02,
    ),
    "course/CartPoleDryFriction-v0": (
        "CartPoleDryFrictionEnv",
        [0.01, 0.0, -0.02, 0.0],
        {"length": 0.7},
        "body_mass",
        0.02,
    ),
    "course/UpkieLike-v0": (
        "UpkieLikeEnv",
        [0.05, 0.0, 0.1, 0.0],
        {"leg_length": 0.4},
        "masspole",
        0.005,
    ),
    "course/UpkiePyBullet-v0": (
        "UpkiePyBulletEnv",
        [0.05, 0.0, 0.1, 0.0],
        {"body_mass": 6.0},
        "leg_length",
        0.005,
    ),
    "course/CubeLift-v0": (
        "CubeLiftEnv",
        [0.005, -0.004, 0.025, 0.035, 0.06, 0.06],
        {"cube_mass": 0.3},
        "masspole",
        0.05,
    ),
}
IDS = sorted(CASES)


def test_the_table_covers_every_registered_course_id():
    assert sorted(_ENVS) == IDS


@pytest.fixture(params=IDS)
def case(request):
    env_id = request.param
    env = gym.make(env_id)
    yield env_id, env, *CASES[env_id]
    env.close()


def _zero(env):
    space = env.action_space
    return 0 if isinstance(space, gym.spaces.Discrete) else np.zeros(space.shape, space.dtype)


def _steps(env, n=5):
    out = []
    for _ in range(n):
        obs, reward, terminated, truncated, info = env.step(_zero(env))
        assert info["state"].dtype == np.float64, "info['state'] after step"
        out.append((obs, info["state"]))
    return out


@pytest.mark.parametrize(
    "options, word",
    [
        ({"stat": None}, "stat"),  # a misspelling
        ({"state": [0.0, 0.0, 0.0, 0.0], "parms": {}}, "parms"),
        ({"param_sampler": 3}, "param_sampler"),  # not callable
    ],
)
def test_bad_options_raise_one_error_naming_the_env_and_the_option(case, options, word):
    env_id, env, name, *_ = case
    with pytest.raises((ValueError, TypeError), match=rf"{name}.*{word}"):
        env.reset(seed=0, options=options)


def test_a_parameter_the_env_cannot_honour_is_refused(case):
    env_id, env, name, _, _, refused, _ = case
    with pytest.raises(ValueError, match=rf"{name}.*{refused}"):
        env.reset(seed=0, options={"params": {refused: 1.0}})
    with pytest.raises(ValueError, match=rf"{name}.*nope"):
        env.reset(seed=0, options={"params": {"nope": 1.0}})


def test_a_bad_state_is_refused(case):
    env_id, env, name, state, *_ = case
    with pytest.raises(ValueError, match=rf"{name}.*options\['state'\]"):
        env.reset(options={"state": np.zeros(len(state) + 1)})
    with pytest.raises(ValueError, match=rf"{name}.*state sampler"):
        env.reset(options={"state_sampler": lambda rng, n: np.zeros((n, len(state) - 1))})


# upkie's reset steps the simulation once before its first observation
START_TOLERANCE = {"course/UpkiePyBullet-v0": 1e-3}


def test_state_and_state_sampler_set_the_start_and_info_state_follows(case):
    env_id, env, name, state, *_ = case
    atol = START_TOLERANCE.get(env_id, 1e-9)
    obs, info = env.reset(seed=0, options={"state": state})
    np.testing.assert_allclose(info["state"], state, atol=atol)
    assert all(np.all(np.isfinite(s)) for _, s in _steps(env))
    calls = []

    def sampler(rng, n):
        calls.append(n)
        return np.tile(np.asarray(state, dtype=float), (n, 1))

    _, info = env.reset(seed=1, options={"state_sampler": sampler})
    assert calls == [1]
    np.testing.assert_allclose(info["state"], state, atol=atol)


def test_the_same_seed_gives_the_same_episode_and_another_seed_another(case):
    """Two envs of one id reset with one seed run the same episode, bit for bit. (A second
    episode of the same PyBullet Upkie does not repeat the first exactly: PyBullet keeps contact
    state across resets, which the course leaves as it is so as not to change its numbers.)"""
    env_id, env, *_ = case
    twin = gym.make(env_id)
    try:
        obs_a, info_a = env.reset(seed=3)
        obs_b, info_b = twin.reset(seed=3)
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(info_a["state"], info_b["state"])
        for (o1, s1), (o2, s2) in zip(_steps(env, 3), _steps(twin, 3), strict=True):
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(s1, s2)
    finally:
        twin.close()
    _, info_c = env.reset(seed=4)
    assert not np.array_equal(info_a["state"], info_c["state"])


def test_params_and_param_sampler_are_honoured_for_one_episode(case):
    env_id, env, name, state, params, *_ = case
    ((param, value),) = params.items()
    base = env.unwrapped
    nominal = getattr(base.nominal_params, param)
    assert nominal != value
    env.reset(seed=0, options={"state": state, "params": params})
    assert float(np.mean(getattr(_current(base), param))) == pytest.approx(value)
    changed = _steps(env, 8)
    env.reset(seed=0, options={"state": state})  # no params: back to the nominal model
    assert float(np.mean(getattr(_current(base), param))) == pytest.approx(nominal)
    plain = _steps(env, 8)
    if env_id != "course/CubeLift-v0":  # the cube at rest does not feel its own mass
        assert not np.allclose(changed[-1][1], plain[-1][1], atol=1e-6), "params had no effect"
    env.reset(seed=0, options={"param_sampler": lambda n: {param: np.full(n, value)}})
    assert float(np.mean(getattr(_current(base), param))) == pytest.approx(value)


def _current(base):
    """The parameters the env simulates now (the PyBullet envs read them back from PyBullet)."""
    return base.model.params if hasattr(base, "model") else base.params


def test_domain_randomization_works_on_every_env(case):
    env_id, env, name, state, params, *_ = case
    ((param, _),) = params.items()
    randomized = DomainRandomization(env, {param: 0.3}, seed=0)
    nominal = getattr(env.unwrapped.nominal_params, param)
    values = set()
    for seed in range(3):
        _, info = randomized.reset(seed=seed)
        value = float(np.mean(getattr(_current(env.unwrapped), param)))
        assert 0.7 * nominal - 1e-9 <= value <= 1.3 * nominal + 1e-9
        values.add(value)
        assert "state" in info
    assert len(values) == 3


def test_the_control_period_comes_from_the_env(case):
    env_id, env, name, state, params, refused, dt = case
    assert control_period(env) == dt


def test_the_pybullet_upkie_parameters_change_its_motion():
    """Heavier body, lower gravity: the same start falls differently; the nominal one again
    once the options are gone."""
    env = gym.make("course/UpkiePyBullet-v0")
    start = [0.1, 0.0, 0.0, 0.0]

    def pitch_after(options, steps=60):
        env.reset(seed=0, options={"state": start, **options})
        for _ in range(steps):
            _, _, _, _, info = env.step(np.zeros(1, np.float32))
        return info["state"][0]

    try:
        nominal = pitch_after({})
        low_gravity = pitch_after({"params": {"gravity": 3.0}})
        slippery = pitch_after({"params": {"wheel_friction": 0.05}})
        assert env.unwrapped.params.gravity == 9.81  # a plain reset restores it
        assert low_gravity < nominal - 0.01  # it falls more slowly
        assert abs(slippery - nominal) > 1e-4
        assert pitch_after({}) == pytest.approx(nominal, abs=1e-3)
        with pytest.raises(ValueError, match="UpkiePyBulletEnv.*body_mass must be positive"):
            env.reset(options={"params": {"body_mass": -1.0}})
    finally:
        env.close()


def test_the_cube_mass_matters_once_gripped():
    from course_lib.envs.cube_lift import CUBE_HALF

    env = gym.make("course/CubeLift-v0")

    def lift(options):
        env.reset(seed=0, options=options)
        for t in range(30):
            action = np.array([1.0 if t >= 15 else 0.0, 1.0 if t < 15 else 0.3], np.float32)
            _, _, terminated, _, info = env.step(action)
        return info["state"][2]

    try:
        light = lift({})
        assert light > CUBE_HALF + 0.02  # the nominal cube is lifted
        heavy = lift({"params": {"cube_mass": 5.0}})  # more than the grip holds
        assert heavy < light - 0.01
        slippery = lift({"params": {"cube_friction": 0.01}})
        assert slippery < light - 0.01
    finally:
        env.close()
