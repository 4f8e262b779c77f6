"""Stable-Baselines3 trains on the course's batched CartPole, and our evaluation accepts SB3 models."""

import numpy as np
import pytest

from course_lib.rl import evaluate
from course_lib.rl.bench import cartpole_id, run_sb3

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def test_sb3_ppo_trains_briefly_on_course_cartpole():
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    env_id = cartpole_id()
    assert env_id == "course/CartPole-v1"
    env = make_vec_env(env_id, n_envs=4, seed=0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=256, n_epochs=4, seed=0, device="cpu")
    model.learn(total_timesteps=1024)
    assert model.num_timesteps >= 1024
    assert np.isfinite(model.logger.name_to_value["train/value_loss"])
    returns = evaluate(model, env_id, n_episodes=4, seed=0)
    assert returns.shape == (4,) and np.all(returns >= 8)


def test_benchmark_sb3_runner_reports_a_row():
    row = run_sb3(cartpole_id(), seed=0, total_timesteps=512)
    assert row["algo"] == "sb3_ppo" and row["timesteps"] >= 512 and row["wall_time_s"] > 0
