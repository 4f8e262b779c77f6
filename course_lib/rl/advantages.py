"""Returns-to-go and generalized advantage estimation (GAE) on time-major batches.

Every array here is time-major: shape ``(T,)`` for one env or ``(T, N)`` for ``N`` envs stepped
together. ``dones[t]`` is True when the episode ended at step ``t`` (terminated *or* truncated):
nothing after it belongs to the same episode. ``terminated[t]`` is True only when the state reached
at step ``t`` is terminal (its value is zero); on a truncation the next state still has a value,
and we bootstrap from it.
"""

from __future__ import annotations

import numpy as np


def _check_same_shape(**arrays) -> tuple[int, ...]:
    shapes = {name: np.shape(a) for name, a in arrays.items()}
    first = next(iter(shapes.values()))
    if len(first) not in (1, 2):
        raise ValueError(f"expected time-major arrays of shape (T,) or (T, N), got {shapes}")
    if any(s != first for s in shapes.values()):
        raise ValueError(f"arrays must share one shape (T,) or (T, N), got {shapes}")
    return first


def _check_discount(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value}")


def returns_to_go(rewards, dones, gamma: float) -> np.ndarray:
    """Discounted returns-to-go ``G_t = r_t + gamma (1 - done_t) G_{t+1}``, with ``G_T = 0``.

    Args:
        rewards: ``(T,)`` or ``(T, N)`` rewards.
        dones: same shape, True where an episode ended at that step.
        gamma: discount factor in [0, 1].

    Returns:
        float array of the shape of ``rewards``. Steps after the last ``done`` of a column see an
        unfinished episode: their return only sums the rewards collected so far.
    """
    _check_same_shape(rewards=rewards, dones=dones)
    _check_discount("gamma", gamma)
    rewards = np.asarray(rewards, dtype=np.float64)
    not_done = 1.0 - np.asarray(dones, dtype=np.float64)
    returns = np.zeros_like(rewards)
    running = np.zeros_like(rewards[0])
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * not_done[t] * running
        returns[t] = running
    return returns


def gae(rewards, values, next_values, terminated, dones, gamma: float, lam: float) -> np.ndarray:
    """Generalized advantage estimates (Schulman et al., 2016).

    ``delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t)`` and
    ``A_t = delta_t + gamma lam (1 - done_t) A_{t+1}``, with ``A_T = 0``.

    Args:
        rewards: ``(T,)`` or ``(T, N)`` rewards ``r_t``.
        values: same shape, ``V(s_t)``.
        next_values: same shape, ``V(s_{t+1})`` of the state reached at step ``t`` (on a
            truncation, the value of the final observation, not of the next reset).
        terminated: same shape, True where ``s_{t+1}`` is terminal (no bootstrap).
        dones: same shape, True where the episode ended (terminated or truncated).
        gamma: discount in [0, 1]; lam: GAE's lambda in [0, 1] (0: one-step TD, 1: Monte Carlo).

    Returns:
        advantages, float array of the shape of ``rewards``. The value targets are
        ``advantages + values``.
    """
    _check_same_shape(
        rewards=rewards, values=values, next_values=next_values, terminated=terminated, dones=dones
    )
    _check_discount("gamma", gamma)
    _check_discount("lam", lam)
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    bootstrap = 1.0 - np.asarray(terminated, dtype=np.float64)
    carry = gamma * lam * (1.0 - np.asarray(dones, dtype=np.float64))
    deltas = rewards + gamma * bootstrap * np.asarray(next_values, dtype=np.float64) - values
    advantages = np.zeros_like(rewards)
    running = np.zeros_like(rewards[0])
    for t in range(len(rewards) - 1, -1, -1):
        running = deltas[t] + carry[t] * running
        advantages[t] = running
    return advantages


def normalize_advantages(advantages, eps: float = 1e-8) -> np.ndarray:
    """Advantages shifted and scaled to mean 0 and standard deviation 1 over *all* samples.

    Args:
        advantages: any shape, e.g. ``(T, N)``: the whole batch is one population, so the
            statistics are taken over every element (not per env or per time step).
    """
    advantages = np.asarray(advantages, dtype=np.float64)
    if advantages.size == 0:
        raise ValueError("cannot normalize an empty array of advantages")
    return (advantages - advantages.mean()) / (advantages.std() + eps)
