"""Rewards for the Upkie balancer, on batches of raw states.

A reward function is ``reward_fn(obs, action, prev_action) -> (n,)`` with ``obs`` the ``(n, 4)``
state reached (``[pitch, ground position, pitch rate, ground velocity]``, rad, m, rad/s, m/s),
``action`` and ``prev_action`` the ``(n, 1)`` ground-velocity commands (m/s) sent to the robot at
this step and at the previous one.

The tip reward and its constants are the env's own (:func:`course_lib.envs.upkie_like.tip_reward`,
``LEG_LENGTH`` = 0.58 m, ``SIGMA`` = ``REWARD_SIGMA`` = 0.05 m): one formula for the env's reward
and the pipeline's. The functions here take any array-like and compute in float64.
"""

from __future__ import annotations

import numpy as np

from course_lib.envs import upkie_like
from course_lib.envs.upkie_like import LEG_LENGTH
from course_lib.envs.upkie_like import REWARD_SIGMA as SIGMA


def tip_position(obs: np.ndarray, leg_length: float = LEG_LENGTH) -> np.ndarray:
    """Ground position of the tip of the leg, ``p + l sin(pitch)`` in m; obs ``(n, 4)`` -> ``(n,)``."""
    return upkie_like.tip_position(np.asarray(obs, dtype=np.float64), leg_length)


def tip_velocity(obs: np.ndarray, leg_length: float = LEG_LENGTH) -> np.ndarray:
    """Time derivative of :func:`tip_position`, ``v + l cos(pitch) pitch_rate`` in m/s; ``(n,)``."""
    obs = np.asarray(obs, dtype=np.float64)
    return obs[:, 3] + leg_length * np.cos(obs[:, 0]) * obs[:, 2]


def tip_reward(obs: np.ndarray, leg_length: float = LEG_LENGTH, sigma: float = SIGMA) -> np.ndarray:
    """The slides' reward ``exp(-(p_tip / sigma)^2)``, in ``(0, 1]``; obs ``(n, 4)`` -> ``(n,)``.

    It is 1 when the tip of the leg stands above the starting point: staying up *and* staying put.
    """
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] < 4:
        raise ValueError(f"tip_reward: obs must have shape (n, 4), got {obs.shape}")
    return upkie_like.tip_reward(obs, leg_length, sigma)


def slides_reward(obs, action=None, prev_action=None, sigma: float = SIGMA) -> np.ndarray:
    """:func:`tip_reward` with the signature of a reward function (actions ignored); ``sigma``
    is the kernel's width in m (the slides: 0.05)."""
    return tip_reward(obs, sigma=sigma)


def shaped_reward(
    obs,
    action,
    prev_action,
    velocity_weight: float = 0.1,
    smoothness_weight: float = 100.0,
    sigma: float = SIGMA,
) -> np.ndarray:
    """Upkie's PPO balancer reward: ``tip - 0.1 |tip velocity| - 100 ||a_t - a_{t-1}||^2``.

    The two penalties ask for a still tip and a smooth command (m/s per 5 ms step).
    """
    change = np.asarray(action, dtype=np.float64) - np.asarray(prev_action, dtype=np.float64)
    change = change.reshape(len(obs), -1)
    return (
        tip_reward(obs, sigma=sigma)
        - velocity_weight * np.abs(tip_velocity(obs))
        - smoothness_weight * np.sum(np.square(change), axis=1)
    )


def alive_tip_reward(
    obs, action=None, prev_action=None, velocity_weight: float = 0.1, sigma: float = SIGMA
) -> np.ndarray:
    """``1 + tip - 0.1 |tip velocity|``: a bonus for every step up, so penalties never make
    falling early the better deal (which :func:`shaped_reward` does with noisy velocity commands)."""
    return 1.0 + tip_reward(obs, sigma=sigma) - velocity_weight * np.abs(tip_velocity(obs))


def upright_reward(obs, action=None, prev_action=None, sigma: float = SIGMA) -> np.ndarray:
    """A tempting alternative, ``cos(pitch)``: it rewards standing up but not staying put
    (``sigma`` unused, for a common signature)."""
    return np.cos(np.asarray(obs, dtype=np.float64)[:, 0])


REWARDS = {
    "tip": slides_reward,
    "shaped": shaped_reward,
    "alive_tip": alive_tip_reward,
    "upright": upright_reward,
}


def within_bound_reward(obs, action=None, prev_action=None, bound: float = 0.5) -> np.ndarray:
    """1 per step while the ground position is within ``bound`` m of the start, else 0: summed
    over an episode, the time (in steps) spent up and near the start (the validation score)."""
    return (np.abs(np.asarray(obs, dtype=np.float64)[:, 1]) <= bound).astype(np.float64)
