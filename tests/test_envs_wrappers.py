"""The slides' wrappers, on single and batched envs."""

import copy
import inspect

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import VectorWrapper

import course_lib  # noqa: F401
from course_lib.envs import wrappers as env_wrappers
from course_lib.envs.wrappers import (
    AccelerationAction,
    ActionDelay,
    ActionNoise,
    DomainRandomization,
    LowPassAction,
    ObservationHistory,
    ObservationNoise,
    ObservationOffset,
    RescaleAction,
)
from course_lib.robots import wrappers as robot_wrappers

UPKIE = "course/UpkieLike-v0"


def _single():
    return gym.make(UPKIE)


def _batched(n=4):
    return gym.make_vec(UPKIE, num_envs=n)


def test_every_wrapper_runs_on_single_and_batched_envs():
    makers = [
        lambda e: ActionNoise(e, 0.1, seed=0),
        lambda e: ObservationNoise(e, 0.01, seed=0),
        lambda e: ObservationOffset(e, [0.05, 0.0, 0.0, 0.0]),
        lambda e: LowPassAction(e, 0.05),
        lambda e: ObservationHistory(e, 3),
        lambda e: AccelerationAction(e),
        lambda e: RescaleAction(e),
        lambda e: ActionDelay(e, 2),
        lambda e: DomainRandomization(e, {"body_mass": 0.2, "leg_length": 0.1}, seed=0),
    ]
    for make in makers:
        env = make(_single())
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs), env
        for _ in range(5):
            obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs), env
        venv = make(_batched())
        obs, _ = venv.reset(seed=0)
        assert obs.shape == venv.observation_space.shape, venv
        for _ in range(5):
            obs, *_ = venv.step(venv.action_space.sample())
        assert obs.shape[0] == 4


def test_low_pass_filter_step_response():
    env = LowPassAction(_single(), time_constant=0.05)
    env.reset(seed=0)
    alpha = 0.005 / (0.05 + 0.005)
    applied = [env.act(np.array([[1.0]]), np.zeros(1, bool))[0, 0] for _ in range(3)]
    assert applied == pytest.approx([alpha, alpha * (2 - alpha), 1 - (1 - alpha) ** 3])


def test_history_holds_last_pairs_and_resets_per_env():
    venv = ObservationHistory(_batched(2), k=3)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 15)
    assert np.allclose(obs[:, :5], obs[:, 10:])  # filled with the first (obs, 0) pair
    a = np.array([[0.5], [-0.5]])
    obs2, *_ = venv.step(a)
    assert np.allclose(obs2[:, -1], a[:, 0])  # newest action last
    assert np.allclose(obs2[:, 5:10], obs[:, 10:])  # shifted left by one pair


def test_acceleration_action_integrates_with_bounds():
    env = AccelerationAction(_single(), max_accel=10.0, max_velocity=2.0)
    env.reset(seed=0)
    v = [env.act(np.array([[10.0]]), np.zeros(1, bool))[0, 0] for _ in range(60)]
    assert v[0] == pytest.approx(0.05) and max(v) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="m/s\\^2"):
        env.step(np.array([20.0]))


def test_rescale_and_delay():
    env = RescaleAction(_single())
    assert env.act(np.array([[1.0]]), None)[0, 0] == pytest.approx(3.0)
    delayed = ActionDelay(_single(), 2)
    delayed.reset(seed=0)
    sent = [delayed.act(np.array([[x]]), np.zeros(1, bool))[0, 0] for x in (1.0, 2.0, 3.0)]
    assert sent == [0.0, 0.0, 1.0]


def test_noise_is_seeded_and_has_the_right_scale():
    def noisy_obs(seed):
        env = ObservationNoise(_batched(512), 0.1, seed=None)
        obs, _ = env.reset(seed=seed)
        return obs, env.unwrapped.state

    a, state = noisy_obs(3)
    b, _ = noisy_obs(3)
    assert np.array_equal(a, b)
    assert np.std(a - state) == pytest.approx(0.1, rel=0.1)


def test_observation_offset_shifts_what_the_policy_sees_not_the_state():
    env = ObservationOffset(_batched(3), [0.05, 0.0, 0.0, 0.0])
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs - info["state"], [[0.05, 0, 0, 0]] * 3, atol=1e-6)
    for _ in range(30):  # through autoresets too
        obs, _, _, _, info = env.step(np.zeros((3, 1), dtype=np.float32))
        np.testing.assert_allclose(obs - info["state"], [[0.05, 0, 0, 0]] * 3, atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        ObservationOffset(_single(), [0.05, 0.0])


def test_domain_randomization_per_env_and_per_episode():
    venv = DomainRandomization(_batched(64), {"leg_length": 0.2, "body_mass": 0.1}, seed=0)
    venv.reset(seed=0)
    lengths = np.asarray(venv.unwrapped.model.params.leg_length)
    assert lengths.shape == (64,) and np.ptp(lengths) > 0.1
    assert np.all((lengths >= 0.58 * 0.8) & (lengths <= 0.58 * 1.2))
    single = DomainRandomization(gym.make("course/CartPole-v1"), {"masspole": 0.5}, seed=0)
    values = set()
    for seed in range(5):
        single.reset(seed=seed)
        values.add(single.unwrapped.model.params.masspole)
    assert len(values) == 5
    with pytest.raises(ValueError, match="no parameter"):
        DomainRandomization(_single(), {"nope": 0.1})


def test_domain_randomized_leg_length_changes_the_dynamics():
    venv = DomainRandomization(_batched(8), {"leg_length": 0.5})
    venv.reset(seed=0, options={"state": [0.1, 0.0, 0.0, 0.0]})
    lengths = venv.unwrapped.model.params.leg_length
    short, long = np.argmin(lengths), np.argmax(lengths)
    assert lengths[long] - lengths[short] > 0.1
    for _ in range(60):
        obs, *_ = venv.step(np.zeros((8, 1)))
    assert obs[short, 0] > obs[long, 0] + 1e-2  # same start: the shorter pendulum falls faster


def test_randomized_delay_per_env():
    venv = ActionDelay(_batched(64), 3, randomize=True)
    venv.reset(seed=0)
    delays = venv.delays
    assert set(delays) == {0, 1, 2, 3}
    sent = [venv.act(np.full((64, 1), float(k + 1)), np.zeros(64, bool)) for k in range(4)]
    # at the 4th step, an env with delay d receives the action of step 4 - d (0 = nothing yet)
    assert np.array_equal(sent[3][:, 0], 4.0 - delays)


def test_batched_history_survives_autoreset():
    """An env autoreset mid-batch restarts its history from its first observation."""
    from course_lib.envs.wrappers import ObservationHistory

    env = ObservationHistory(gym.make_vec("course/CartPole-v1", num_envs=4), 3)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    previous_done = np.zeros(4, dtype=bool)
    restarted = 0
    for _ in range(300):
        obs, _, terminated, truncated, _ = env.step(rng.integers(0, 2, size=4))
        assert obs.shape == (4, 15)
        for i in np.flatnonzero(previous_done):  # first observation of a new episode
            pairs = obs[i].reshape(3, 5)
            assert np.all(pairs == pairs[0]) and np.all(pairs[:, 4] == 0)
            restarted += 1
        previous_done = terminated | truncated
    assert restarted > 10


#: Arguments after ``env`` of every public wrapper written on batches (both rooms).
WRAPPER_ARGS = {
    ActionNoise: (0.1,),
    ObservationNoise: (0.01,),
    ObservationOffset: ([0.05, 0.0, 0.0, 0.0],),
    LowPassAction: (0.05,),
    ObservationHistory: (3,),
    AccelerationAction: (),
    RescaleAction: (),
    ActionDelay: (2,),
    DomainRandomization: ({"body_mass": 0.2},),
    robot_wrappers.History: (3,),
    robot_wrappers.LowPass: (0.05,),
    robot_wrappers.Randomization: ({"leg_length": (0.9, 1.1), "delay": (0.0, 2.0)},),
}


def _public_batched_wrappers():
    found = set()
    for module in (env_wrappers, robot_wrappers):
        for name, obj in vars(module).items():
            if (
                inspect.isclass(obj)
                and not name.startswith("_")
                and obj is not env_wrappers.BatchedWrapper
                and issubclass(obj, env_wrappers.BatchedWrapper)
            ):
                found.add(obj)
    return found


def test_wrappers_are_instances_of_their_class_and_of_gymnasium_wrappers():
    """Before: ``LowPassAction(env, ...)`` built, by a ``__new__`` trick, an adapter holding the
    logic in ``.logic``, which was neither a ``LowPassAction`` nor had its attributes."""
    for cls, args in WRAPPER_ARGS.items():
        single = cls(_single(), *args)
        assert isinstance(single, cls) and isinstance(single, gym.Wrapper), cls
        assert not isinstance(single, VectorWrapper), cls
        assert repr(single).startswith(f"<{cls.__name__}<"), repr(single)
        batched = cls(_batched(3), *args)
        assert isinstance(batched, cls) and isinstance(batched, VectorWrapper), cls
        assert not isinstance(batched, gym.Wrapper), cls
        # one concrete class per (wrapper, kind), made once
        assert type(cls(_single(), *args)) is type(single)
        assert type(cls(_batched(2), *args)) is type(batched)
        for env in (single, batched):
            env.reset(seed=0)
            env.step(env.action_space.sample())
    # the robots room's wrappers of batched envs only are plain VectorWrappers
    reward = robot_wrappers.RewardFunction(_batched(3), lambda obs, a, prev: np.zeros(len(obs)))
    options = robot_wrappers.ResetOptions(_batched(3), {})
    assert isinstance(reward, VectorWrapper) and isinstance(options, VectorWrapper)
    assert _public_batched_wrappers() == set(WRAPPER_ARGS)  # a new wrapper gets a row here


def test_a_wrappers_parameters_and_memory_are_its_own_attributes():
    env = LowPassAction(_single(), 0.05)
    assert env.time_constant == 0.05 and env.dt == env.unwrapped.model.dt
    env.reset(seed=0)
    env.step(np.array([1.0], dtype=np.float32))
    assert env.y[0, 0] == pytest.approx(0.005 / 0.055)
    assert env.env.unwrapped is env.unwrapped  # Gymnasium's own attributes are untouched
    twin = copy.deepcopy(env)
    assert type(twin) is type(env) and twin.y is not env.y and twin.y[0, 0] == env.y[0, 0]
    # a subclass gets its own concrete classes
    sub = type("MyLowPass", (LowPassAction,), {})(_batched(2), 0.05)
    assert isinstance(sub, LowPassAction) and type(sub).__name__ == "MyLowPass"
