"""Apprenticeship learning: feature expectations are returns, and matching them matches the expert."""

import numpy as np
import pytest

from course_lib.dp.apprenticeship import (
    apprenticeship_learning,
    demonstrated_feature_expectations,
    feature_expectations,
    with_state_reward,
)
from course_lib.dp.solvers import policy_evaluation, value_iteration
from course_lib.dp.systems import gridworld

LAYOUT = ("#########", "#S.....G#", "#.##X##.#", "#.......#", "#########")
TRUE_WEIGHTS = np.array([-1.0, 0.0, -20.0])  # a step, the goal, the pit: the gridworld's rewards


def maze():
    world = gridworld(LAYOUT, slip=0.2, discount=0.95, pit_reward=-20.0)
    kinds = np.array([LAYOUT[r][c] for r, c in world.cells])
    free = (kinds != "G") & (kinds != "X")
    features = np.stack([free, kinds == "G", kinds == "X"], axis=1).astype(float)
    start = (kinds == "S").astype(float)
    return world.mdp, features, start


def test_feature_expectations_give_the_return_of_any_linear_reward():
    mdp, features, start = maze()
    rng = np.random.default_rng(0)
    policy = rng.integers(0, mdp.num_actions, mdp.num_states)
    mu = feature_expectations(mdp, policy, features, start)
    for w in (TRUE_WEIGHTS, rng.normal(size=3)):
        values = policy_evaluation(with_state_reward(mdp, features @ w), policy)
        assert w @ mu == pytest.approx(values @ start, rel=1e-9, abs=1e-9)
    # the demonstrations' estimate converges to it (2000 episodes: standard error about 0.05)
    expert = value_iteration(mdp, tol=1e-8).policy
    exact = feature_expectations(mdp, expert, features, start)
    sampled = demonstrated_feature_expectations(
        mdp, expert, features, start, 2000, np.random.default_rng(1)
    )
    np.testing.assert_allclose(sampled, exact, atol=0.15)


def test_matching_the_experts_features_matches_its_return_without_its_reward():
    mdp, features, start = maze()
    expert = value_iteration(mdp, tol=1e-8).policy
    mu_expert = feature_expectations(mdp, expert, features, start)
    result = apprenticeship_learning(mdp, features, start, mu_expert)
    returns = [
        TRUE_WEIGHTS @ feature_expectations(mdp, p, features, start) for p in result.policies
    ]
    assert returns[0] < TRUE_WEIGHTS @ mu_expert - 5  # the first policy is far from the expert
    assert TRUE_WEIGHTS @ feature_expectations(mdp, result.policy, features, start) == (
        pytest.approx(TRUE_WEIGHTS @ mu_expert, abs=1e-6)
    )
    assert all(b <= a + 1e-12 for a, b in zip(result.margins, result.margins[1:]))
    assert result.margins[-1] <= 1e-3
    # the reward found is not the expert's: only its behaviour is identified
    cosine = result.weights @ TRUE_WEIGHTS / np.linalg.norm(TRUE_WEIGHTS)
    assert cosine < 0.99


def test_bad_inputs_are_named():
    mdp, features, start = maze()
    with pytest.raises(ValueError, match="features"):
        feature_expectations(mdp, np.zeros(mdp.num_states, int), features[:-1], start)
    with pytest.raises(ValueError, match="start"):
        feature_expectations(mdp, np.zeros(mdp.num_states, int), features, 2 * start)
    with pytest.raises(ValueError, match="iterations"):
        apprenticeship_learning(mdp, features, start, np.zeros(3), iterations=0)
