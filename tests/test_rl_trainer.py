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


def test_a_given_log_prob_fn_is_the_one_trained_through():
    """The policy's own log-probabilities written out as ``log_prob_fn`` (same operations, so
    the same numbers): the same run, bit for bit; each minibatch calls it once, and PPO's old
    log-probabilities too; a wrong shape is refused with a message."""
    calls = {"discrete": 0, "gaussian": 0}

    def categorical(logits, actions):
        calls["discrete"] += 1
        return torch.log_softmax(logits, dim=-1).gather(1, actions.unsqueeze(1)).squeeze(1)

    def gaussian(mean, log_std, actions):
        calls["gaussian"] += 1
        log_std = log_std.expand_as(mean)
        z = (actions - mean) * torch.exp(-log_std)
        return (-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    plain = train(short_ppo(seed=2), show_progress=False)
    given = train(short_ppo(seed=2), log_prob_fn=categorical, show_progress=False)
    # 8 rollouts: the old log-probabilities, then 2 epochs x 2 minibatches
    assert calls["discrete"] == 8 * (1 + 2 * 2)
    for key in ("train/policy_gradient_loss", "train/entropy_loss", "rollout/ep_rew_mean"):
        np.testing.assert_array_equal(plain.log.series(key)[1], given.log.series(key)[1])
    continuous = short_ppo(seed=2).replace(env_id="Pendulum-v1", total_timesteps=512, eval_every=0)
    plain = train(continuous, show_progress=False)
    given = train(continuous, log_prob_fn=gaussian, show_progress=False)
    assert calls["gaussian"] == 2 * (1 + 2 * 2)
    for key in ("train/policy_gradient_loss", "train/entropy_loss"):
        np.testing.assert_array_equal(plain.log.series(key)[1], given.log.series(key)[1])
    with pytest.raises(ValueError, match="log_prob_fn returned"):
        train(short_ppo(), log_prob_fn=lambda logits, a: logits, show_progress=False)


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


def test_a_wrapped_env_is_evaluated_through_the_given_eval_env():
    """Before: evaluations ran on the unwrapped ``env_id`` (shape mismatch with a history)."""
    from course_lib.envs.wrappers import ObservationHistory
    from course_lib.rl.vector import make_vec_env

    def wrapped(n):
        return ObservationHistory(make_vec_env("course/CartPole-v1", n), 2)

    config = short_ppo(eval_episodes=4).replace(env_id="course/CartPole-v1")
    with pytest.raises(ValueError, match="eval_env"):
        train(config, wrapped(8), show_progress=False)
    result = train(config, wrapped(8), eval_env=wrapped, show_progress=False)
    assert len(result.evaluations) >= 2
    assert result.policy.predict(np.zeros((3, 10), np.float32)).shape == (3,)


def test_keep_best_returns_the_best_evaluated_policy():
    config = short_ppo(eval_episodes=4, keep_best=True).replace(
        env_id="course/CartPole-v1", eval_every=512
    )
    result = train(config, show_progress=False)
    scores = [score for _, _, score in result.evaluations]
    best = result.evaluations[int(np.argmax(scores))][0]
    assert result.best_timesteps == best and result.final_policy is not None
    again = evaluate(result.policy, "course/CartPole-v1", 4, config.eval_seed)
    assert np.mean(again) == pytest.approx(max(scores))


def test_keep_best_within_keeps_the_latest_policy_near_the_best_score():
    """Scores within the tolerance of the best do not rank policies: the latest of them is kept;
    a later policy below the tolerance is not; tolerance 0 keeps the first best."""
    from course_lib.rl.trainer import _kept_checkpoint

    runs = [(100.0, 1, "a"), (189.0, 2, "b"), (180.0, 3, "c"), (187.5, 4, "d"), (150.0, 5, "e")]
    assert _kept_checkpoint(runs, 0.0)[2] == "b"
    assert _kept_checkpoint(runs, 0.01)[2] == "d"  # 187.5 >= 189 - 1.89
    assert _kept_checkpoint(runs, 0.05)[2] == "d"  # 180 is within 5%, but 187.5 is later
    assert _kept_checkpoint(runs, 0.25)[2] == "e"
    assert _kept_checkpoint([(-10.0, 1, "a"), (-10.05, 2, "b")], 0.01)[2] == "b"
    assert _kept_checkpoint([], 0.01) is None
    with pytest.raises(ValueError, match="keep_best_within"):
        short_ppo(keep_best=True, keep_best_within=1.5)


def test_stochastic_evaluation_honours_its_seed():
    """Before: ``deterministic=False`` drew from the global torch RNG, whatever the seed."""
    from course_lib.rl.policies import ActorCritic
    from course_lib.rl.vector import make_vec_env

    policy = ActorCritic.for_env(make_vec_env("course/CartPoleContinuous-v0", 1), hidden=(8,))
    runs = []
    for seed, global_seed in ((3, 0), (3, 1), (4, 0)):
        torch.manual_seed(global_seed)
        runs.append(evaluate(policy, "course/CartPoleContinuous-v0", 4, seed, deterministic=False))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_episode_zero_does_not_depend_on_the_number_of_episodes():
    """Before: the batched env drew all starts from one generator, so episode 0 changed with n."""

    def still(obs):
        return np.zeros((len(obs), 1), dtype=np.float32)

    two = evaluate(still, "course/UpkieLike-v0", 2, seed=5)
    five = evaluate(still, "course/UpkieLike-v0", 5, seed=5)
    np.testing.assert_array_equal(two, five[:2])


def test_the_trainer_draws_each_stream_from_its_own_seed(monkeypatch):
    """Before: one seed fed the env's reset, the minibatches, the initial weights and the noise."""
    from course_lib.rl import trainer

    seen = {}
    real_buffer, real_rng = trainer.RolloutBuffer, np.random.default_rng

    def buffer(env, n_steps, seed=None):
        seen["env"] = seed
        return real_buffer(env, n_steps, seed=seed)

    def rng(seed=None):
        seen["minibatch"] = seed
        return real_rng(seed)

    monkeypatch.setattr(trainer, "RolloutBuffer", buffer)
    monkeypatch.setattr(trainer.np.random, "default_rng", rng)
    seeds = trainer._spawn_seeds(0, 4)
    train(short_ppo(seed=0).replace(eval_every=0), show_progress=False)
    assert len(set(seeds)) == 4 and seen == {"env": seeds[3], "minibatch": seeds[2]}


@pytest.mark.parametrize(
    "field, value",
    [
        ("reward_scale", -1.0),
        ("batch_size", -7),
        ("hidden", (0,)),
        ("ent_coef", -5.0),
        ("vf_coef", -1.0),
        ("max_grad_norm", -0.5),
        ("target_kl", 0.0),
        ("learning_rate", math.nan),
        ("log_std_init", math.nan),
        ("eval_every", -1),
    ],
)
def test_train_config_rejects_each_bad_value_by_name(field, value):
    """Before: ``reward_scale=-1``, ``batch_size=-7``, ``hidden=(0,)``, ``ent_coef=-5`` passed."""
    with pytest.raises(ValueError, match=field):
        TrainConfig(**{field: value})


def test_a_run_that_solved_ends_its_bar_full_and_one_that_did_not_ends_red(monkeypatch):
    """Before: a run stopped because it solved closed its bar part-way (red in notebooks)."""
    import io

    from tqdm import tqdm

    from course_lib.rl import trainer

    bars = []

    def recording_progress(**kwargs):
        kwargs.pop("disable", None)
        bars.append(tqdm(file=io.StringIO(), **kwargs))
        return bars[-1]

    monkeypatch.setattr(trainer, "progress", recording_progress)
    solved = train(short_ppo(solved_threshold=15.0).replace(eval_every=256), show_progress=True)
    assert solved.solved and solved.timesteps < 2048
    assert bars[-1].n == bars[-1].total == solved.timesteps
    missed = train(short_ppo(solved_threshold=1e9), show_progress=True)
    assert not missed.solved
    assert bars[-1].colour == "red" and "not solved" in bars[-1].desc
