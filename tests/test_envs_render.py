"""Frames and animations of episodes."""

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import course_lib  # noqa: F401
from course_lib.viz.animation import animate, record_episode, save_gif, subsample


def test_record_and_save_gif(tmp_path):
    env = gym.make("course/CartPole-v1", render_mode="rgb_array")
    frames, obs, rewards = record_episode(env, lambda o: int(o[2] > 0), seed=0, max_steps=30)
    assert len(frames) == len(obs) == len(rewards) + 1 == 31
    assert not np.array_equal(frames[0], frames[-1])  # the picture moves
    frames, fps = subsample(frames, 50.0)
    assert fps == 25.0 and len(frames) == 16
    path = save_gif(frames, tmp_path / "cartpole.gif", fps=fps)
    with Image.open(path) as gif:
        assert gif.n_frames == 16
    html = animate(frames, fps).to_jshtml()
    assert "<img" in html or "animation" in html.lower()


def test_bad_frames_and_env_errors():
    with pytest.raises(ValueError, match="no frames"):
        animate([])
    with pytest.raises(ValueError, match="render_mode"):
        record_episode(gym.make("course/CartPole-v1"), lambda o: 0, seed=0)


def test_bench_quick_run_reports_every_system():
    from course_lib.envs.bench import format_table, run

    results = run(quick=True)
    systems = {r["system"] for r in results["rows"]}
    assert systems == {"CartPole-v1", "UpkieLike-v0", "UpkiePyBullet-v0", "CubeLift-v0"}
    assert all(r["steps_per_s"] > 0 for r in results["rows"])
    assert (
        "1024" in format_table(results) and results["ratios"]["upkie_like_1024_over_pybullet"] > 0
    )
