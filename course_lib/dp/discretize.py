"""Turn a continuous system ``x' = f(x, u)`` into a finite MDP on a grid (semi-Lagrangian).

From every grid point ``x_i`` and every action ``u_a`` of a finite set, simulate one step
``x' = f(x_i, u_a)`` and spread it over the corners of the grid cell that holds ``x'`` with
multilinear weights: the weights become transition probabilities, the step's reward becomes
``R[i, a]``. Optionally, next states for which ``failure(x')`` holds go to one extra absorbing,
terminal state (value 0): a balance task that ends when the pole falls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from course_lib.dp.grid import Grid
from course_lib.dp.mdp import FiniteMDP

StepFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
RewardFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class DiscretizedSystem:
    """A continuous system, its grid, its finite action set and the MDP built from them.

    Attributes:
        mdp: the finite MDP; states ``0 .. grid.size - 1`` are grid points (C order), and when
            ``failure`` is given state ``grid.size`` is the absorbing failure state.
        grid: the state grid.
        actions: ``(A,)`` control inputs (e.g. torques in N m), action ``a`` applies ``actions[a]``.
        step: batched dynamics ``step(x (..., d), u (...)) -> (..., d)``.
        reward: batched reward ``reward(x (..., d), u (...)) -> (...)``.
        failure: ``failure(x (..., d)) -> (...) bool`` or None.
    """

    mdp: FiniteMDP
    grid: Grid
    actions: np.ndarray
    step: StepFn
    reward: RewardFn
    failure: Callable[[np.ndarray], np.ndarray] | None = None

    @property
    def discount(self) -> float:
        return self.mdp.discount

    def grid_values(self, values: np.ndarray) -> np.ndarray:
        """The grid part of a value vector, reshaped to ``grid.counts`` (drops the failure state)."""
        return np.asarray(values)[: self.grid.size].reshape(self.grid.counts)


def discretize(
    step: StepFn,
    reward: RewardFn,
    grid: Grid,
    actions,
    discount: float,
    *,
    failure: Callable[[np.ndarray], np.ndarray] | None = None,
    dtype=np.float64,
) -> DiscretizedSystem:
    """Build the grid MDP of a deterministic system (module docstring).

    Args:
        step: batched dynamics ``step(x (..., d), u (...)) -> (..., d)``.
        reward: batched reward ``reward(x, u) -> (...)`` of one step.
        grid: the state grid (``d`` dimensions, ``K = 2**d`` neighbours per transition).
        actions: ``(A,)`` control values.
        discount: the MDP's discount.
        failure: optional predicate on next states; those go to an absorbing terminal state.
        dtype: float type of the transition weights (float32 cuts a sweep's memory traffic by a
            third, but rows then sum to one only within 1e-7).

    Returns:
        A :class:`DiscretizedSystem`.
    """
    actions = np.asarray(actions, dtype=float)
    if actions.ndim != 1 or actions.size == 0:
        raise ValueError(
            f"discretize: actions must be a non-empty 1-D array of controls, got shape {actions.shape}"
        )
    X = grid.points()  # (S, d)
    S, d = X.shape
    x = np.broadcast_to(X[:, None, :], (S, actions.size, d))
    u = np.broadcast_to(actions[None, :], (S, actions.size))
    nxt = np.asarray(step(x, u), dtype=float)
    if nxt.shape != x.shape:
        raise ValueError(f"discretize: step returned shape {nxt.shape}, expected {x.shape}")
    rewards = np.asarray(reward(x, u), dtype=float)
    if rewards.shape != (S, actions.size):
        raise ValueError(
            f"discretize: reward returned shape {rewards.shape}, expected {(S, actions.size)}"
        )
    index, weights = grid.interpolation(nxt)
    terminal = np.zeros(S, bool)
    if failure is not None:
        failed = np.asarray(failure(nxt), dtype=bool)
        index[failed] = S
        weights[failed] = 0.0
        weights[failed, 0] = 1.0
        K = index.shape[-1]
        index = np.concatenate([index, np.full((1, actions.size, K), S, np.int32)])
        weights = np.concatenate([weights, np.zeros((1, actions.size, K))])
        weights[S, :, 0] = 1.0
        rewards = np.concatenate([rewards, np.zeros((1, actions.size))])
        terminal = np.append(terminal, True)
    weights = weights.astype(dtype)
    mdp = FiniteMDP(index, weights, rewards, discount, terminal)
    return DiscretizedSystem(mdp, grid, actions, step, reward, failure)
