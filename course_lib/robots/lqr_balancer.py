"""A model-based balancer (the LQR of :mod:`course_lib.oc.lqr`) on the PyBullet Upkie.

The transfer check (:mod:`course_lib.robots.transfer`) runs *policies*: objects with
``predict(obs (B, 4), deterministic=True) -> (B, 1)`` acting in ``[-1, 1]`` behind the deployed
wrappers of a :class:`~course_lib.robots.pipeline.BalancerConfig`. :class:`ControllerPolicy`
makes one of any batched controller ``obs -> ground-velocity command (m/s)``, and
:func:`controller_config` is the config it is deployed with: no history, no low-pass filter, no
acceleration action, so the robot receives exactly the controller's command (the
``RescaleAction`` wrapper maps ``[-1, 1]`` to ``[-3, 3]`` m/s).

This room may not import :mod:`course_lib.oc` (``tests/test_layering.py``): the controller is
passed in, built by the caller (a test, a lecture) from ``course_lib.oc.lqr.upkie_balancer()``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from course_lib.envs.upkie_like import MAX_GROUND_VELOCITY
from course_lib.robots.pipeline import BalancerConfig
from course_lib.robots.transfer import PYBULLET, TransferResult, evaluate_transfer


class ControllerPolicy:
    """A batched controller ``obs (B, 4) -> command (B, 1)`` in m/s as a transfer policy.

    ``predict`` returns the command divided by :data:`MAX_GROUND_VELOCITY` and clipped to
    ``[-1, 1]`` (the deployed ``RescaleAction`` multiplies it back).
    """

    def __init__(self, controller: Callable[[np.ndarray], np.ndarray]):
        if not callable(controller):
            raise ValueError(f"ControllerPolicy: controller must be callable, got {controller!r}")
        self.controller = controller

    def predict(self, obs, deterministic: bool = True) -> np.ndarray:
        """Actions ``(B, 1)`` in ``[-1, 1]`` (float32) for observations ``(B, 4)``; a single
        observation ``(4,)`` gives ``(1,)``."""
        obs = np.asarray(obs, dtype=float)
        single = obs.ndim == 1
        command = np.asarray(self.controller(np.atleast_2d(obs)), dtype=float)
        if command.shape != (np.atleast_2d(obs).shape[0], 1):
            raise ValueError(
                f"ControllerPolicy: the controller must return (B, 1) commands, got {command.shape}"
            )
        action = np.clip(command / MAX_GROUND_VELOCITY, -1.0, 1.0).astype(np.float32)
        return action[0] if single else action


def controller_config(name: str = "LQR") -> BalancerConfig:
    """The deployment of a model-based controller: no history, filter or acceleration action."""
    return BalancerConfig(name=name, history=0, low_pass=0.0, acceleration=False, curriculum=None)


def evaluate_controller(
    controller: Callable[[np.ndarray], np.ndarray],
    n_episodes: int = 50,
    seed: int = 0,
    env_id: str = PYBULLET,
    processes: int = 1,
) -> TransferResult:
    """:func:`~course_lib.robots.transfer.evaluate_transfer` of a controller: the same seeded
    starts, 10 s episodes and success rule (up, within 0.5 m) as every PPO balancer."""
    return evaluate_transfer(
        ControllerPolicy(controller),
        controller_config(),
        n_episodes=n_episodes,
        seed=seed,
        env_id=env_id,
        processes=processes,
        show_progress=False,
    )
