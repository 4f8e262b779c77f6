"""Batched numpy dynamics of Gymnasium's ``Pendulum-v1`` (same constants, same step, same reward).

The state is ``[theta, theta_dot]`` with ``theta = 0`` upright and ``theta = pi`` hanging (rad,
rad/s); the action is a torque in N m, clipped to ``[-MAX_TORQUE, MAX_TORQUE]``. Gravity's torque
(``3 g / (2 l) = 15`` rad/s^2 at the horizontal) exceeds what the motor can produce
(``3 MAX_TORQUE / (m l^2) = 6`` rad/s^2), so the pendulum cannot be lifted directly from hanging:
it must swing up. These functions let a policy computed on the batched model run unchanged on
``gymnasium.make("Pendulum-v1")`` (use :func:`state_from_observation`).
"""

from __future__ import annotations

import numpy as np

GRAVITY = 10.0  # m/s^2
MASS = 1.0  # kg
LENGTH = 1.0  # m
DT = 0.05  # s
MAX_TORQUE = 2.0  # N m
MAX_SPEED = 8.0  # rad/s


def angle_normalize(theta: np.ndarray) -> np.ndarray:
    """Wrap angles (rad, any shape) to ``[-pi, pi)``."""
    return (np.asarray(theta) + np.pi) % (2 * np.pi) - np.pi


def pendulum_step(state: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """One step of ``Pendulum-v1``: semi-implicit Euler with the velocity clipped.

    Args:
        state: ``(..., 2)`` array of ``[theta (rad), theta_dot (rad/s)]``.
        torque: ``(...)`` torques in N m (broadcast against ``state[..., 0]``), clipped to
            ``[-MAX_TORQUE, MAX_TORQUE]``.

    Returns:
        ``(..., 2)`` next states. ``theta`` is not wrapped, as in Gymnasium.
    """
    state = _check_state(state)
    theta, theta_dot = state[..., 0], state[..., 1]
    u = np.clip(np.asarray(torque, dtype=float), -MAX_TORQUE, MAX_TORQUE)
    accel = 3 * GRAVITY / (2 * LENGTH) * np.sin(theta) + 3.0 / (MASS * LENGTH**2) * u
    new_theta_dot = np.clip(theta_dot + accel * DT, -MAX_SPEED, MAX_SPEED)
    new_theta = theta + new_theta_dot * DT
    return np.stack(np.broadcast_arrays(new_theta, new_theta_dot), axis=-1)


def pendulum_reward(state: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """Reward of ``Pendulum-v1`` for taking ``torque`` (N m, ``(...)``) in ``state`` (``(..., 2)``).

    ``-(wrapped theta^2 + 0.1 theta_dot^2 + 0.001 u^2)`` with ``u`` clipped; at most 0 (upright, still).
    """
    state = _check_state(state)
    u = np.clip(np.asarray(torque, dtype=float), -MAX_TORQUE, MAX_TORQUE)
    theta = angle_normalize(state[..., 0])
    return -(theta**2 + 0.1 * state[..., 1] ** 2 + 0.001 * u**2)


def state_from_observation(observation: np.ndarray) -> np.ndarray:
    """``[cos theta, sin theta, theta_dot]`` observations ``(..., 3)`` -> states ``(..., 2)``."""
    obs = np.asarray(observation, dtype=float)
    if obs.shape[-1:] != (3,):
        raise ValueError(
            f"a Pendulum-v1 observation has 3 entries [cos, sin, theta_dot], got shape {obs.shape}"
        )
    return np.stack([np.arctan2(obs[..., 1], obs[..., 0]), obs[..., 2]], axis=-1)


def observation_from_state(state: np.ndarray) -> np.ndarray:
    """States ``(..., 2)`` -> ``Pendulum-v1`` observations ``(..., 3)``."""
    state = _check_state(state)
    return np.stack([np.cos(state[..., 0]), np.sin(state[..., 0]), state[..., 1]], axis=-1)


def _check_state(state) -> np.ndarray:
    state = np.asarray(state, dtype=float)
    if state.shape[-1:] != (2,):
        raise ValueError(
            f"a pendulum state is [theta, theta_dot] (last axis of size 2), got shape {state.shape}"
        )
    return state
