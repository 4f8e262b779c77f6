"""A tiny finite-horizon MDP with a tabular softmax policy, where everything is exact.

It lets a lecture check the policy-gradient theorem numerically: the exact objective
``J(theta)`` (by dynamic programming over the state distribution), its gradient by finite
differences, and the score-function (log-derivative) estimates that REINFORCE uses, from sampled
trajectories, with and without rewards-to-go and a baseline.

Shapes: ``S`` states, ``A`` actions, horizon ``H``, ``n`` sampled trajectories; ``theta`` is
``(S, A)`` and ``pi(a | s) = softmax(theta[s])[a]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ToyMDP:
    """Transitions ``P (S, A, S)``, rewards ``R (S, A)``, initial distribution ``mu0 (S,)``."""

    P: np.ndarray
    R: np.ndarray
    mu0: np.ndarray
    horizon: int

    @classmethod
    def random(cls, n_states: int = 3, n_actions: int = 2, horizon: int = 4, seed: int = 0):
        """A random MDP (Dirichlet transitions, rewards uniform in [0, 1])."""
        rng = np.random.default_rng(seed)
        P = rng.dirichlet(np.ones(n_states), size=(n_states, n_actions))
        R = rng.uniform(0.0, 1.0, size=(n_states, n_actions))
        mu0 = rng.dirichlet(np.ones(n_states))
        return cls(P, R, mu0, horizon)


def softmax_policy(theta: np.ndarray) -> np.ndarray:
    """``(S, A)`` action probabilities of the tabular softmax policy."""
    z = np.exp(theta - theta.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


def exact_return(mdp: ToyMDP, theta: np.ndarray) -> float:
    """``J(theta) = E[sum_t r_t]`` over the horizon (undiscounted), by propagating ``d_t(s)``."""
    pi = softmax_policy(theta)
    d = mdp.mu0.copy()
    total = 0.0
    for _ in range(mdp.horizon):
        total += float(d @ (pi * mdp.R).sum(axis=1))
        d = np.einsum("s,sa,sat->t", d, pi, mdp.P)
    return total


def finite_difference_gradient(mdp: ToyMDP, theta: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """``(S, A)`` central finite differences of :func:`exact_return`."""
    grad = np.zeros_like(theta)
    for idx in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[idx] = eps
        grad[idx] = (exact_return(mdp, theta + step) - exact_return(mdp, theta - step)) / (2 * eps)
    return grad


def sample_trajectories(mdp: ToyMDP, theta: np.ndarray, n: int, rng: np.random.Generator):
    """``n`` trajectories at once: states, actions ``(n, H)`` int and rewards ``(n, H)``."""
    pi = softmax_policy(theta)
    states = np.zeros((n, mdp.horizon), dtype=np.int64)
    actions = np.zeros((n, mdp.horizon), dtype=np.int64)
    s = _draw(np.broadcast_to(mdp.mu0, (n, len(mdp.mu0))), rng)
    for t in range(mdp.horizon):
        a = _draw(pi[s], rng)
        states[:, t], actions[:, t] = s, a
        s = _draw(mdp.P[s, a], rng)
    return states, actions, mdp.R[states, actions]


def _draw(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One index per row of ``probs (n, k)`` (inverse-CDF sampling, vectorized)."""
    u = rng.random((probs.shape[0], 1))
    return np.minimum((probs.cumsum(axis=1) < u).sum(axis=1), probs.shape[1] - 1)


def score_function_gradients(
    mdp: ToyMDP, theta: np.ndarray, states, actions, rewards, weighting: str = "total"
) -> np.ndarray:
    """Per-trajectory estimates ``sum_t grad log pi(a_t | s_t) Psi_t``: ``(n, S, A)``.

    Args:
        weighting: ``"total"`` (``Psi_t`` = the whole return, the first REINFORCE),
            ``"to_go"`` (rewards-to-go: causality), or ``"baseline"`` (rewards-to-go minus the
            batch mean of the rewards-to-go at the same time step; leave-one-out, so unbiased).
    """
    n, horizon = states.shape
    to_go = rewards[:, ::-1].cumsum(axis=1)[:, ::-1]
    if weighting == "total":
        psi = np.repeat(rewards.sum(axis=1, keepdims=True), horizon, axis=1)
    elif weighting == "to_go":
        psi = to_go
    elif weighting == "baseline":
        psi = to_go - (to_go.sum(axis=0, keepdims=True) - to_go) / max(n - 1, 1)
    else:
        raise ValueError(f"weighting must be 'total', 'to_go' or 'baseline', got {weighting!r}")
    pi = softmax_policy(theta)
    n_states, n_actions = theta.shape
    # grad_theta log pi(a | s) = onehot(s) x (onehot(a) - pi(. | s))
    score = np.eye(n_actions)[actions] - pi[states]  # (n, H, A)
    grads = np.zeros((n, n_states, n_actions))
    weighted = score * psi[..., None]
    for s in range(n_states):
        grads[:, s, :] = (weighted * (states == s)[..., None]).sum(axis=1)
    return grads
