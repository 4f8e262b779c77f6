"""Jittering: the action noise that a stochastic policy puts on the robot (the slides' "Jittering").

The policy-gradient theorem needs a stochastic policy: PPO's Gaussian explores by adding
``sigma * noise`` to the mean action at every step. Deployed with its samples, the robot receives
that noise as a command that changes at every control step; deployed with its mean, it does not.
:func:`command_jitter` runs a trained balancer both ways from the same seeded starts on the
batched ``course/UpkieLike-v0`` and measures:

- ``rms_change``: the root mean square of the step-to-step change of the policy's action, in
  action units (the wrapped env's ``[-1, 1]``: 1 is the full command range) per control step,
  over the steps while the robot is up;
- ``up_rate``: the share of episodes still up at the end;
- ``commands``: ``(n, T)`` the first action component per episode and step (NaN once fallen).

On a motor this noise costs heat and wear, and excites what the model left out (lecture 7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from course_lib.envs.wrappers import control_period
from course_lib.robots.pipeline import BalancerConfig, add_robot_wrappers
from course_lib.robots.transfer import UPKIE_LIKE, initial_states


@dataclass
class JitterResult:
    """What one way of running a policy puts on the robot (see the module docstring)."""

    deterministic: bool
    rms_change: float  # action units per control step
    up_rate: float
    commands: np.ndarray  # (n, T), NaN once an episode has ended
    dt: float  # control period, s


def command_jitter(
    policy,
    config: BalancerConfig,
    n_episodes: int = 10,
    seed: int = 0,
    steps: int = 1000,
    deterministic: bool = True,
    noise_seed: int = 0,
) -> JitterResult:
    """Run ``policy`` (an :class:`~course_lib.rl.policies.ActorCritic`) for ``steps`` control
    steps from ``n_episodes`` seeded starts (:func:`~course_lib.robots.transfer.initial_states`),
    with its mean action (``deterministic``) or its samples (noise from ``noise_seed``)."""
    import gymnasium as gym

    if n_episodes < 1 or steps < 2:
        raise ValueError(
            f"command_jitter: need n_episodes >= 1 and steps >= 2, got {n_episodes}, {steps}"
        )
    env = gym.make_vec(
        UPKIE_LIKE,
        num_envs=n_episodes,
        vectorization_mode="vector_entry_point",
        max_episode_steps=steps,
    )
    env = add_robot_wrappers(env, config)
    generator = torch.Generator().manual_seed(noise_seed)
    commands = np.full((n_episodes, steps), np.nan)
    running = np.ones(n_episodes, dtype=bool)
    fell = np.zeros(n_episodes, dtype=bool)
    try:
        dt = control_period(env)
        obs, _ = env.reset(seed=0, options={"state": initial_states(n_episodes, seed)})
        for t in range(steps):
            observation = np.asarray(obs, dtype=np.float32)
            if deterministic:
                action = policy.predict(observation, deterministic=True)
            else:
                action = policy.predict(observation, deterministic=False, generator=generator)
            commands[running, t] = np.asarray(action, dtype=float).reshape(n_episodes, -1)[
                running, 0
            ]
            obs, _, terminated, truncated, _ = env.step(action)
            fell |= running & terminated
            running &= ~(terminated | truncated)
            if not running.any():
                break
    finally:
        env.close()
    changes = np.diff(commands, axis=1)  # NaN wherever either step is past an episode's end
    rms = float(np.sqrt(np.nanmean(changes**2)))
    up = ~fell & ~np.isnan(commands[:, -1])
    return JitterResult(deterministic, rms, float(np.mean(up)), commands, dt)
