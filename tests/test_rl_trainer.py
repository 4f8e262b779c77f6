"""The shared trainer: it learns, it is reproducible, it monitors, it refuses to train on NaN."""

import math

import numpy as np
import pytest
import torch

from course_lib.rl import NonFiniteLossError, TrainConfig, evaluate, presets, train
from course_lib.rl.bench import cartpole_id

SB3_KEYS = [
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "train/approx_kl",
    "train/clip_fraction",
    "train/clip_range",
    "train/entropy_loss",
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/explained_variance",
    "train/learning_rate",
    "train/loss",
    "time/fps",
]


def short_ppo(**changes) -> TrainConfig:
    return TrainConfig(
        algo="ppo", env_id="CartPole-v1", num_envs=8, n_steps=32, n_epochs=2, batch_size=128,
        total_timesteps=2048, eval_every=1024, **changes,
    )  # fmt: skip


def test_same_seed_same_training_curve():
    a = train(short_ppo(seed=3), show_progress=False)
    b = train(short_ppo(seed=3), show_progress=False)
    c = train(short_ppo(seed=4), show_progress=False)
    for key in ("train/policy_gradient_loss", "train/value_loss", "rollout/ep_rew_mean"):
        np.testing.assert_array_equal(a.log.series(key)[1], b.log.series(key)[1])
    assert not np.array_equal(
        a.log.series("train/value_loss")[1], c.log.series("train/value_loss")[1]
    )
    for pa, pb in zip(a.policy.parameters(), b.policy.parameters()):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0)


def test_every_metric_is_written_finite_and_on_tensorboard(tmp_path):
    result = train(short_ppo(seed=0, log_dir=str(tmp_path)), show_progress=False)
    for key in [*SB3_KEYS, "eval/mean_reward"]:
        steps, values = result.log.series(key)
        assert len(values) > 0, f"{key} was never recorded"
        assert np.all(np.isfinite(values)), f"{key} has non-finite values {values}"
    assert np.all(np.diff(result.log.series("time/total_timesteps")[1]) > 0)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path))
    events.Reload()
    assert set(SB3_KEYS) <= set(events.Tags()["scalars"])


def test_nan_in_a_loss_stops_training_with_the_metric_named():
    def nan_value_loss(values, returns):
        return ((values - returns) ** 2).mean() * math.nan

    with pytest.raises(NonFiniteLossError, match="train/value_loss"):
        train(short_ppo(), value_loss_fn=nan_value_loss, show_progress=False)

    def nan_policy_loss(log_probs, weights):
        return (log_probs * weights).mean() + math.inf

    config = short_ppo().replace(algo="vpg")
    with pytest.raises(NonFiniteLossError, match="train/policy_gradient_loss"):
        train(config, policy_loss_fn=nan_policy_loss, show_progress=False)


def test_pluggable_pieces_are_the_ones_used():
    calls = {"adv": 0, "loss": 0}
    from course_lib.rl import clipped_surrogate_loss, gae

    def my_gae(*args):
        calls["adv"] += 1
        return gae(*args)

    def my_loss(*args):
        calls["loss"] += 1
        return clipped_surrogate_loss(*args)

    train(short_ppo(), advantage_fn=my_gae, policy_loss_fn=my_loss, show_progress=False)
    assert calls["adv"] == 8 and calls["loss"] == 8 * 2 * 2  # 8 rollouts, 2 epochs x 2 minibatches


def test_ppo_solves_cartpole():
    config = presets.cartpole_ppo(cartpole_id(), seed=1)
    result = train(config, show_progress=False)
    assert result.solved, f"not solved in {config.total_timesteps} steps: {result.evaluations}"
    assert result.solved_timesteps <= 100_000
    scores = evaluate(result.policy, cartpole_id(), n_episodes=20, seed=123)
    assert scores.mean() >= 450, scores


def test_reinforce_with_baseline_solves_cartpole_in_a_few_hundred_episodes():
    result = train(presets.cartpole_reinforce(cartpole_id(), seed=0), show_progress=False)
    assert result.solved and result.solved_episodes <= 600, (result.episodes, result.evaluations)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="algo"):
        TrainConfig(algo="dqn")
    with pytest.raises(ValueError, match="gamma"):
        TrainConfig(gamma=1.5)
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="cosine")


def test_curves_on_grid_hold_the_last_value_and_start_with_nan():
    from course_lib.rl import TrainingLog
    from course_lib.rl.curves import curves_on_grid

    a, b = TrainingLog(), TrainingLog()
    for step, value in [(10, 1.0), (20, 2.0), (30, 3.0)]:
        a.record(step, {"m": value})
    b.record(20, {"m": 5.0})
    out = curves_on_grid([a, b], "m", np.array([5, 10, 25, 100]))
    np.testing.assert_array_equal(out[0], [np.nan, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(out[1], [np.nan, np.nan, 5.0, 5.0])


def test_ppo_balances_the_upkie_like_robot_for_full_episodes():
    import gymnasium as gym

    assert "course/UpkieLike-v0" in gym.registry
    result = train(presets.upkie_like_ppo(seed=4), show_progress=False)
    assert result.solved, result.evaluations
    returns, lengths = evaluate(
        result.policy, "course/UpkieLike-v0", n_episodes=10, seed=5, return_lengths=True
    )
    assert np.all(lengths == 2000), lengths
