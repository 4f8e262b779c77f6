"""Upkie-like balancer and the PyBullet Upkie: constants, the slides' controller, adapters."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import course_lib  # noqa: F401
from course_lib.envs.upkie_like import UpkieLikeModel, UpkieParams, tip_reward, upkie_constants


def test_constants_come_from_the_urdf():
    c = upkie_constants()
    assert c["total_mass"] == pytest.approx(5.339, abs=1e-3)
    assert c["wheel_radius"] == 0.05 and c["wheel_effort"] == 1.7
    assert 0.3 < c["wheel_mass"] < 0.4
    p = UpkieParams.from_urdf()
    assert p.body_mass + p.wheel_mass == pytest.approx(c["total_mass"])
    assert p.leg_length == 0.58


def _run_slides_controller(env, steps):
    obs, _ = env.reset(seed=0)
    for k in range(steps):
        obs, reward, terminated, truncated, _ = env.step(np.clip(10.0 * obs[..., :1], -3.0, 3.0))
        if np.any(terminated):
            return k + 1, obs, truncated
    return steps, obs, truncated


def test_slides_controller_balances_upkie_like_for_a_whole_episode():
    env = gym.make("course/UpkieLike-v0")
    steps, obs, truncated = _run_slides_controller(env, 2000)
    assert steps == 2000 and truncated  # 10 s at 200 Hz, truncated by the time limit
    assert abs(obs[0]) < 0.05


def test_slides_controller_balances_every_batched_start_and_zero_action_falls():
    venv = gym.make_vec("course/UpkieLike-v0", num_envs=256, init_pitch=0.15)
    obs, _ = venv.reset(seed=1)
    for _ in range(1999):
        obs, _, terminated, _, _ = venv.step(np.clip(10.0 * obs[:, :1], -3, 3))
        assert not terminated.any()
    venv.reset(seed=1)
    fell = np.zeros(256, dtype=bool)
    for _ in range(600):
        _, _, terminated, _, _ = venv.step(np.zeros((256, 1)))
        fell |= terminated
    assert fell.mean() > 0.9  # without control the pendulum falls


def test_ideal_rigid_model_is_not_balanced_by_pitch_feedback():
    """The documented reason for the ground damping: without it, v* = 10 pitch drifts and falls."""
    model = UpkieLikeModel(UpkieParams.from_urdf(ground_damping=0.0))
    state = np.array([[0.05, 0.0, 0.0, 0.0]])
    for _ in range(2000):
        state = model.step(state, 10.0 * state[:, :1])
        if model.terminated(state)[0]:
            break
    assert model.terminated(state)[0]


def test_reward_and_state_option():
    env = gym.make("course/UpkieLike-v0")
    obs, _ = env.reset(options={"state": [0.1, 0.02, 0.0, 0.0]})
    assert np.allclose(obs, [0.1, 0.02, 0.0, 0.0])
    _, reward, *_ = env.step(np.zeros(1))
    expected = tip_reward(np.array([env.unwrapped.state]))[0]
    assert reward == pytest.approx(expected)
    p_tip = env.unwrapped.state[1] + 0.58 * np.sin(env.unwrapped.state[0])
    assert reward == pytest.approx(np.exp(-((p_tip / 0.05) ** 2)))


def test_falls_terminate_past_one_radian():
    env = gym.make("course/UpkieLike-v0")
    env.reset(options={"state": [0.9, 0.0, 2.0, 0.0]})
    terminated = False
    for _ in range(50):
        obs, _, terminated, _, _ = env.step(np.zeros(1))
        if terminated:
            break
    assert terminated and abs(obs[0]) > 1.0


@pytest.fixture
def pybullet_upkie():
    env = gym.make("course/UpkiePyBullet-v0", render_mode="rgb_array")
    yield env
    env.close()


def test_slides_controller_balances_pybullet_upkie(pybullet_upkie):
    obs, _ = pybullet_upkie.reset(seed=0, options={"state": [0.1, 0.0, 0.0, 0.0]})
    assert obs[0] == pytest.approx(0.1, abs=0.01)
    steps, obs, truncated = _run_slides_controller(pybullet_upkie, 2000)
    assert steps == 2000 and truncated and abs(obs[0]) < 0.1


def test_pybullet_upkie_checks_and_errors(pybullet_upkie):
    env = pybullet_upkie.unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # upkie's backend owns PyBullet's default client, so a second env cannot be opened
        # while this one is: the checker's render and close checks would make one.
        check_env(env, skip_render_check=True, skip_close_check=True)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.std() > 1.0
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="out of the action space"):
        env.step(np.array([5.0]))
    with pytest.raises(ValueError, match="ground position"):
        env.reset(options={"state": [0.0, 1.0, 0.0, 0.0]})


def test_pybullet_upkie_is_quiet_and_closes():
    """Nothing on stderr (nbgrader gives 0 for it), even on a fall; close() disconnects."""
    code = (
        "import numpy as np, gymnasium as gym, course_lib\n"
        "env = gym.make('course/UpkiePyBullet-v0', inertia_variation=0.2)\n"
        "env.reset(seed=0, options={'state': [0.5, 0.0, 0.0, 0.0]})\n"
        "for _ in range(400):\n"
        "    _, _, term, _, _ = env.step(np.zeros(1))\n"
        "    if term: break\n"
        "assert term\n"
        "env.close(); env.close()\n"
        "import pybullet  # already imported (quietly) by the env\n"
        "assert not pybullet.isConnected(0)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")
    assert out.stderr == ""
