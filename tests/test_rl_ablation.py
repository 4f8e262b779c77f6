"""The PPO ablation (issue 29): the zoo's settings in our trainer, the efficient preset, the plug-ins
that switch one difference, the settings read off both libraries, and the bootstrap summary."""

import math

import numpy as np
import pytest
import torch

from benchmarks import bench_ppo_ablation as ablation
from course_lib.rl import gae, normalize_advantages, presets, train
from course_lib.rl.bench import cartpole_id, run_sb3

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def test_zoo_preset_is_the_zoo_settings_under_the_cartpole_rule():
    zoo = presets.ZOO_CARTPOLE_PPO
    config = presets.zoo_cartpole_ppo("course/CartPole-v1", seed=3)
    assert (config.num_envs, config.n_steps, config.batch_size) == (
        zoo["n_envs"],
        zoo["n_steps"],
        zoo["batch_size"],
    )
    assert (config.n_epochs, config.gamma, config.gae_lambda) == (
        zoo["n_epochs"],
        zoo["gamma"],
        zoo["gae_lambda"],
    )
    assert (config.learning_rate, config.clip_range, config.ent_coef) == (
        zoo["learning_rate"],
        zoo["clip_range"],
        zoo["ent_coef"],
    )
    assert config.lr_schedule == config.clip_schedule == "linear"
    assert config.total_timesteps == zoo["n_timesteps"] and config.seed == 3
    for key, value in presets.CARTPOLE_EVAL.items():
        assert getattr(config, key) == value
    # SB3's defaults, which the zoo does not set
    assert (config.max_grad_norm, config.vf_coef, config.normalize_obs) == (0.5, 0.5, False)


def test_efficient_preset_is_the_zoo_with_three_changes_and_leaves_cartpole_ppo_alone():
    zoo = presets.zoo_cartpole_ppo("course/CartPole-v1", seed=2)
    efficient = presets.cartpole_ppo_efficient("course/CartPole-v1", seed=2)
    changed = {k for k, v in efficient.to_dict().items() if zoo.to_dict()[k] != v}
    assert changed == {"n_epochs", "learning_rate", "normalize_obs"}
    assert (efficient.n_epochs, efficient.learning_rate, efficient.normalize_obs) == (
        10,
        5e-3,
        True,
    )
    old = presets.cartpole_ppo("course/CartPole-v1")
    assert (old.num_envs, old.n_steps, old.batch_size, old.n_epochs, old.learning_rate) == (
        16,
        64,
        512,
        6,
        5e-3,
    )
    assert not old.normalize_obs


def test_efficient_preset_solves_cartpole_at_seed_0():
    result = train(presets.cartpole_ppo_efficient(cartpole_id(), seed=0), show_progress=False)
    assert result.solved and result.solved_timesteps <= 30_000, result.evaluations
    assert result.policy.normalizer.enabled and float(result.policy.normalizer.count) > 1000


def test_unbiased_normalization_is_sb3s_torch_std():
    adv = np.random.default_rng(0).normal(3.0, 2.0, size=7)
    t = torch.as_tensor(adv)
    sb3 = ((t - t.mean()) / (t.std() + 1e-8)).numpy()  # torch.std: n - 1, as in SB3's train()
    np.testing.assert_allclose(ablation.normalize_unbiased(adv), sb3, rtol=1e-12)
    ours = normalize_advantages(adv)
    np.testing.assert_allclose(ablation.normalize_unbiased(adv), ours * math.sqrt(6 / 7), rtol=1e-7)


def test_gae_without_truncation_bootstrap_drops_only_the_truncated_bootstrap():
    gamma, lam = 0.9, 0.5
    rewards = np.ones((3, 1))
    values = np.full((3, 1), 0.5)
    next_values = np.array([[0.5], [2.0], [0.5]])  # V(final obs) = 2 after the truncation at t=1
    terminated = np.zeros((3, 1), dtype=bool)
    dones = np.array([[False], [True], [False]])
    with_bootstrap = gae(rewards, values, next_values, terminated, dones, gamma, lam)
    without = ablation.gae_no_truncation_bootstrap(
        rewards, values, next_values, terminated, dones, gamma, lam
    )
    assert without[1, 0] == pytest.approx(1.0 - 0.5)
    assert with_bootstrap[1, 0] - without[1, 0] == pytest.approx(gamma * 2.0)
    assert without[2, 0] == with_bootstrap[2, 0]  # the next episode is untouched
    assert with_bootstrap[0, 0] - without[0, 0] == pytest.approx(gamma * lam * gamma * 2.0)


def test_settings_read_off_both_libraries_agree_where_the_ablation_says():
    rows = {r["setting"]: r for r in ablation.settings_check(cartpole_id())}
    for name, row in rows.items():
        if name.startswith(("init:", "policy net", "value net", "Adam", "max_grad_norm")):
            assert row["same"], row
    assert rows["init: policy layer 2 singular values (min-max)"]["ours"] == "0.0100-0.0100"
    lr = rows["lr of the first update (linear schedule)"]
    assert lr["ours"] == pytest.approx(1e-3)
    assert lr["sb3"] == pytest.approx(1e-3 * (1 - 256 / 1e5))  # SB3 reads progress after a rollout


def test_summary_counts_unsolved_seeds_as_infinite_and_intervals_the_difference():
    def row(name, seed, steps, wall):
        return {
            "algo": name,
            "seed": seed,
            "solved": steps is not None,
            "steps_to_threshold": steps,
            "wall_time_s": wall,
            "reset_share": 0.0,
        }

    rows = [row("sb3_zoo", s, 1000 * (s + 1), 10.0) for s in range(5)]
    rows += [row("ours", s, 500 * (s + 1), 2.0) for s in range(4)] + [row("ours", 4, None, 3.0)]
    summary = ablation.summarize(rows)
    assert summary["sb3_zoo"]["median_steps"] == 3000.0
    ours = summary["ours"]
    assert ours["solved"] == 4 and ours["median_steps"] == 1500.0
    assert ours["median_steps_ci95"] is None  # some resamples have an unsolved median
    assert ours["minus_reference_steps"] == -1500.0
    assert ours["reference_over_wall_time"] == 5.0
    lo, hi = summary["sb3_zoo"]["median_steps_ci95"]
    assert 1000 <= lo <= 3000 <= hi <= 5000


def test_sb3_runner_takes_the_rule_and_observation_normalization():
    rule = {**presets.CARTPOLE_EVAL, "eval_trigger": 0.0, "eval_every": 256}
    row = run_sb3(cartpole_id(), 0, total_timesteps=512, rule=rule, name="x", normalize_obs=True)
    assert row["algo"] == "x" and row["timesteps"] >= 512
    assert np.isfinite(row["final_eval"])  # evaluated through VecNormalize's statistics


def test_sb3_like_runner_follows_our_config_and_refuses_what_sb3_has_not():
    config = presets.zoo_cartpole_ppo(
        cartpole_id(), total_timesteps=512, eval_every=256, eval_trigger=None, solved_threshold=5.0
    )
    row = ablation.run_sb3_like(config, "sb3_like")
    # 5 is reached by any policy (a CartPole episode lasts 8 steps or more): solved at the first evaluation, after the first rollout
    assert row["solved"] and row["steps_to_threshold"] == 256 and row["algo"] == "sb3_like"
    with pytest.raises(ValueError, match="value_steps"):
        ablation.run_sb3_like(config.replace(value_steps=2), "x")
