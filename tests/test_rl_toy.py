"""The policy-gradient theorem on a tiny MDP: score-function estimates match finite differences."""

import numpy as np
import pytest

from course_lib.rl.toy import (
    ToyMDP,
    exact_return,
    finite_difference_gradient,
    sample_trajectories,
    score_function_gradients,
)


def test_exact_return_matches_monte_carlo():
    mdp = ToyMDP.random(seed=1)
    theta = np.random.default_rng(0).normal(size=(3, 2))
    _, _, rewards = sample_trajectories(mdp, theta, 50_000, np.random.default_rng(1))
    assert abs(rewards.sum(axis=1).mean() - exact_return(mdp, theta)) < 0.02


@pytest.mark.parametrize("weighting", ["total", "to_go", "baseline"])
def test_estimators_are_unbiased(weighting):
    mdp = ToyMDP.random(seed=2)
    theta = np.random.default_rng(3).normal(size=(3, 2))
    exact = finite_difference_gradient(mdp, theta)
    sample = sample_trajectories(mdp, theta, 40_000, np.random.default_rng(4))
    grads = score_function_gradients(mdp, theta, *sample, weighting=weighting)
    stderr = grads.std(axis=0) / np.sqrt(len(grads))
    assert np.all(np.abs(grads.mean(axis=0) - exact) < 5 * stderr + 1e-3)


def test_rewards_to_go_and_baseline_reduce_variance():
    mdp = ToyMDP.random(seed=5)
    theta = np.zeros((3, 2))
    sample = sample_trajectories(mdp, theta, 20_000, np.random.default_rng(6))
    var = {w: score_function_gradients(mdp, theta, *sample, weighting=w).var(axis=0).sum()
           for w in ("total", "to_go", "baseline")}  # fmt: skip
    assert var["baseline"] < var["to_go"] < var["total"]
