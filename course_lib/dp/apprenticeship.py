"""Apprenticeship learning by feature matching (Abbeel and Ng, ICML 2004): a reward from an expert.

The idea behind the slides' helicopter milestone [ACN10], on a finite MDP. The expert acts
optimally for a reward it does not state, assumed linear in known state features:
``r(s) = w* . phi(s)`` with ``phi`` of shape ``(S, F)``. A policy's discounted **feature
expectations** ``mu(pi) = E[sum_t gamma^t phi(s_t)]``, shape ``(F,)``, fix its return for every
weight vector at once: ``J_w(pi) = w . mu(pi)``. So a policy whose ``mu`` is within ``eps`` of the
expert's has a return within ``||w*|| eps`` of the expert's, whatever ``w*`` is: matching
features is enough, the true reward never has to be found.

The projection algorithm alternates (a) a candidate reward ``w = mu_E - mu_bar``, (b) an optimal
policy for it (value iteration), (c) the projection of ``mu_E`` on the segment from ``mu_bar`` to
that policy's ``mu``. The margin ``||mu_E - mu_bar||`` never increases; ``mu_bar`` is the feature
expectation of a mixture of the policies found, and the policy returned is the single one whose
``mu`` is closest to the expert's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from course_lib.dp.mdp import FiniteMDP
from course_lib.dp.solvers import value_iteration


def feature_expectations(
    mdp: FiniteMDP, policy: np.ndarray, features: np.ndarray, start: np.ndarray
) -> np.ndarray:
    """``mu(pi) = E[sum_t gamma^t phi(s_t)]``, shape ``(F,)``, from the start distribution.

    Args:
        mdp: the MDP (its discount and terminal states; its rewards are not used). A terminal
            state's features count once, as its reward does.
        policy: ``(S,)`` int, one action per state.
        features: ``(S, F)`` state features ``phi``.
        start: ``(S,)`` start distribution (non-negative, sums to 1).
    """
    features = np.asarray(features, dtype=np.float64)
    start = np.asarray(start, dtype=np.float64)
    S = mdp.num_states
    if features.ndim != 2 or features.shape[0] != S:
        raise ValueError(
            f"feature_expectations: features must have shape ({S}, F), got {features.shape}"
        )
    if start.shape != (S,) or np.any(start < 0) or not np.isclose(start.sum(), 1.0):
        raise ValueError(f"feature_expectations: start must be a distribution over {S} states")
    P, _ = mdp.policy_matrix(policy)
    # occupancy d (S,): d = start + gamma P^T d  (discounted state visits)
    occupancy = spla.spsolve((sp.identity(S, format="csc") - mdp.discount * P.T).tocsc(), start)
    return occupancy @ features


def demonstrated_feature_expectations(
    mdp: FiniteMDP,
    policy: np.ndarray,
    features: np.ndarray,
    start: np.ndarray,
    episodes: int,
    rng: np.random.Generator,
    horizon: int = 200,
) -> np.ndarray:
    """``mu`` estimated from ``episodes`` sampled episodes of ``policy`` (the expert's
    demonstrations), each cut at ``horizon`` steps or at a terminal state; shape ``(F,)``.
    All episodes advance together (one batched step of the MDP per time step)."""
    if episodes < 1 or horizon < 1:
        raise ValueError(
            f"demonstrated_feature_expectations: need episodes, horizon >= 1, got {episodes}, {horizon}"
        )
    features = np.asarray(features, dtype=np.float64)
    policy = mdp.check_policy(policy)
    state = rng.choice(mdp.num_states, size=episodes, p=start)
    alive = np.ones(episodes, dtype=bool)
    total = np.zeros((episodes, features.shape[1]))
    for t in range(horizon):
        total[alive] += mdp.discount**t * features[state[alive]]
        alive &= ~mdp.terminal[state]
        if not alive.any():
            break
        a = policy[state]
        cumulative = np.cumsum(mdp.weights[state, a], axis=-1)  # (n, K)
        k = (rng.random(episodes)[:, None] > cumulative).sum(axis=-1)
        k = np.minimum(k, mdp.fan_out - 1)
        state = np.where(alive, mdp.next_index[state, a, k], state)
    return total.mean(axis=0)


def with_state_reward(mdp: FiniteMDP, reward: np.ndarray) -> FiniteMDP:
    """The same dynamics with the reward ``reward[s]`` (``(S,)``) for every action of ``s``."""
    reward = np.asarray(reward, dtype=np.float64)
    rewards = np.repeat(reward[:, None], mdp.num_actions, axis=1)
    return FiniteMDP(mdp.next_index, mdp.weights, rewards, mdp.discount, mdp.terminal)


@dataclass
class ApprenticeshipResult:
    """What :func:`apprenticeship_learning` returns.

    Attributes:
        policy: ``(S,)`` the policy found whose feature expectations are closest to the expert's.
        weights: ``(F,)`` the reward weights that policy is optimal for (unit norm).
        margins: ``||mu_E - mu_bar||`` before each iteration (non-increasing).
        distances: ``||mu_E - mu(pi_i)||`` of each policy found.
        policies: every policy found, in order.
    """

    policy: np.ndarray
    weights: np.ndarray
    margins: list[float] = field(default_factory=list)
    distances: list[float] = field(default_factory=list)
    policies: list[np.ndarray] = field(default_factory=list)


def apprenticeship_learning(
    mdp: FiniteMDP,
    features: np.ndarray,
    start: np.ndarray,
    expert_mu: np.ndarray,
    iterations: int = 30,
    tol: float = 1e-3,
) -> ApprenticeshipResult:
    """The projection algorithm: a policy whose feature expectations match ``expert_mu``.

    Args:
        mdp: the dynamics (its own rewards are ignored).
        features, start: as in :func:`feature_expectations`.
        expert_mu: ``(F,)`` the expert's feature expectations (from demonstrations, or exact).
        iterations: at most this many rewards tried; tol: stop once the margin is below it.
    """
    expert_mu = np.asarray(expert_mu, dtype=np.float64)
    if iterations < 1 or not tol > 0:
        raise ValueError(
            f"apprenticeship_learning: need iterations >= 1 and tol > 0, got {iterations}, {tol}"
        )
    policy = np.zeros(mdp.num_states, dtype=np.int64)  # any first policy: always action 0
    mu = feature_expectations(mdp, policy, features, start)
    mu_bar, best = mu, (np.linalg.norm(expert_mu - mu), policy, np.zeros_like(expert_mu))
    result = ApprenticeshipResult(policy, best[2], distances=[best[0]], policies=[policy])
    for _ in range(iterations):
        w = expert_mu - mu_bar
        margin = float(np.linalg.norm(w))
        result.margins.append(margin)
        if margin <= tol:
            break
        w = w / margin
        policy = value_iteration(with_state_reward(mdp, features @ w), tol=1e-8).policy
        mu = feature_expectations(mdp, policy, features, start)
        distance = float(np.linalg.norm(expert_mu - mu))
        result.distances.append(distance)
        result.policies.append(policy)
        if distance < best[0]:
            best = (distance, policy, w)
        step = mu - mu_bar
        if step @ step > 0:  # project mu_E on the segment [mu_bar, mu]
            mu_bar = mu_bar + np.clip((step @ (expert_mu - mu_bar)) / (step @ step), 0, 1) * step
    result.policy, result.weights = best[1], best[2]
    return result
