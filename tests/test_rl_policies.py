"""Policies: exact log-probabilities, sampling, saving with normalization and config, evaluation."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from course_lib.rl import ActorCritic, TrainConfig, evaluate, load_policy, save_policy
from course_lib.rl.policies import space_spec


def test_categorical_and_gaussian_log_probs_match_torch_distributions():
    torch.manual_seed(0)
    obs = torch.randn(10, 3)
    cat = ActorCritic(3, {"kind": "discrete", "n": 4})
    actions = torch.randint(0, 4, (10,))
    logp, ent = cat.log_prob_entropy(obs, actions)
    dist = torch.distributions.Categorical(logits=cat.head(obs))
    torch.testing.assert_close(logp, dist.log_prob(actions))
    torch.testing.assert_close(ent, dist.entropy())

    box = ActorCritic(3, {"kind": "box", "low": [-1, -2], "high": [1, 2]}, log_std_init=-0.3)
    actions = torch.randn(10, 2)
    logp, ent = box.log_prob_entropy(obs, actions)
    normal = torch.distributions.Normal(box.head(obs), torch.exp(box.log_std))
    torch.testing.assert_close(logp, normal.log_prob(actions).sum(-1))
    torch.testing.assert_close(ent, normal.entropy().sum(-1))


def test_samples_follow_the_categorical_distribution_and_clip_gaussians():
    torch.manual_seed(1)
    pol = ActorCritic(2, {"kind": "discrete", "n": 3})
    with torch.no_grad():
        pol.pi.linears[-1].bias.copy_(torch.tensor([0.0, 1.0, 2.0]))
    obs = torch.zeros(20000, 2)
    gen = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        actions, _ = pol.sample(obs, pol.draw_noise((20000,), gen))
    freq = np.bincount(actions.numpy(), minlength=3) / 20000
    expected = torch.softmax(pol.head(obs[:1]), -1)[0].detach().numpy()
    np.testing.assert_allclose(freq, expected, atol=0.015)

    box = ActorCritic(2, {"kind": "box", "low": [-0.1], "high": [0.1]}, log_std_init=1.0)
    with torch.inference_mode():
        raw, env_action = box.sample(torch.zeros(1000, 2), box.draw_noise((1000,), gen))
    assert raw.abs().max() > 0.1 and env_action.abs().max() <= 0.1 + 1e-7


def test_save_and_load_keep_weights_normalization_and_config(tmp_path):
    pol = ActorCritic(3, {"kind": "box", "low": [-2.0], "high": [2.0]}, normalize_obs=True)
    pol.normalizer.update(np.random.default_rng(0).normal(5.0, 3.0, size=(500, 3)))
    config = TrainConfig(env_id="Pendulum-v1", normalize_obs=True, hidden=(64, 64), seed=7)
    path = save_policy(tmp_path / "policy.pt", pol, config)
    loaded, loaded_config = load_policy(path)
    assert loaded_config == config
    obs = np.random.default_rng(1).normal(5.0, 3.0, size=(8, 3))
    np.testing.assert_array_equal(loaded.predict(obs), pol.predict(obs))
    torch.testing.assert_close(loaded.normalizer.mean, pol.normalizer.mean)
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "missing.pt")


def test_evaluate_is_seeded_and_batched():
    pol = ActorCritic.for_env(gym.make("CartPole-v1"))
    a = evaluate(pol, "CartPole-v1", n_episodes=5, seed=0, deterministic=False)
    b = evaluate(pol, "CartPole-v1", n_episodes=5, seed=0, deterministic=False)
    assert a.shape == (5,)
    # deterministic policy + same env seeds -> same returns; a random policy stays short
    c = evaluate(pol, "CartPole-v1", n_episodes=5, seed=0)
    np.testing.assert_array_equal(c, evaluate(pol, "CartPole-v1", n_episodes=5, seed=0))
    assert np.all(a < 200) and np.all(b < 200)
    # any callable works, e.g. a hand-written controller that balances the pole
    balance = evaluate(
        lambda o: (o[:, 2] + 0.5 * o[:, 3] > 0).astype(np.int64), "CartPole-v1", 5, 0
    )
    assert balance.mean() > 150


def test_unsupported_spaces_are_rejected():
    with pytest.raises(TypeError, match="not supported"):
        space_spec(gym.spaces.MultiBinary(3))


def test_a_gaussian_policy_entropy_loss_rises_above_zero_once_its_std_is_small():
    """Issue 13: "entropy_loss rises toward 0" holds for softmax policies (entropy >= 0), not for
    Gaussians, whose differential entropy is negative for std < 1 / sqrt(2 pi e) ~ 0.242
    (lecture 5, section 3 and the pendulum of section 5)."""
    obs = torch.zeros(4, 3)
    threshold = 1 / np.sqrt(2 * np.pi * np.e)
    for std, sign in ((2.0, -1), (threshold * 1.05, -1), (threshold * 0.95, 1), (0.05, 1)):
        box = ActorCritic(3, {"kind": "box", "low": [-1], "high": [1]}, log_std_init=np.log(std))
        _, ent = box.log_prob_entropy(obs, torch.zeros(4, 1))
        entropy_loss = -ent.mean().item()
        assert np.sign(entropy_loss) == sign, (std, entropy_loss)
    cat = ActorCritic(3, {"kind": "discrete", "n": 2})
    with torch.no_grad():
        cat.pi.linears[-1].bias.copy_(torch.tensor([0.0, 30.0]))  # almost deterministic
    _, ent = cat.log_prob_entropy(obs, torch.zeros(4, dtype=torch.long))
    assert -1e-6 < -ent.mean().item() <= 0.0  # a softmax's entropy_loss stops at 0
