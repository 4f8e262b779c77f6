"""Cube lifting as a black-box trajectory optimization problem for zero-order smoothing.

The rollout is ``course/CubeLift-v0``'s open-loop replay in PyBullet
(:func:`course_lib.envs.cube_lift.rollout_open_loop`): no gradients, contacts everywhere. The
controls ``(a_lift, a_grip)`` in ``[-1, 1]`` are held piecewise constant over ``segments`` equal
pieces of the horizon, so the decision variable ``p`` has shape ``(segments, 2)``: a few
coordinated moves (close, then lift) are easier to discover by random perturbations than
independent per-step commands. Loss, dimensionless:

    L(p) = ((z_T(p) - z_target) / 0.1 m)^2 + weight * mean(u^2)

Before the fingers touch the cube, ``z_T`` does not depend on ``p``: the loss is flat and every
finite-difference or exact gradient is zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.envs.cube_lift import CUBE_HALF, TARGET_HEIGHT, rollout_open_loop


@dataclass(frozen=True)
class CubeLiftProblem:
    """Lift the cube's bottom 10 cm above the table within ``horizon`` control steps (0.05 s each).

    Attributes:
        horizon: control steps ``T`` (a multiple of ``segments``).
        segments: number of piecewise-constant pieces.
        weight: control-effort weight.
    """

    horizon: int = 40
    segments: int = 4
    weight: float = 1e-2

    def __post_init__(self):
        if self.segments < 1 or self.horizon % self.segments:
            raise ValueError(
                f"horizon ({self.horizon}) must be a positive multiple of segments "
                f"({self.segments})"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of the decision variable ``p``: ``(segments, 2)``."""
        return (self.segments, 2)

    @property
    def target(self) -> float:
        """Target height of the cube's centre, m."""
        return CUBE_HALF + TARGET_HEIGHT

    def controls(self, params) -> np.ndarray:
        """Per-step controls ``(N, T, 2)`` of parameters ``(N, segments, 2)``, clipped to [-1, 1]."""
        params = np.asarray(params, dtype=float)
        if params.ndim != 3 or params.shape[1:] != self.shape:
            raise ValueError(f"params must have shape (N, {self.segments}, 2), got {params.shape}")
        return np.clip(np.repeat(params, self.horizon // self.segments, axis=1), -1.0, 1.0)

    def heights(self, params) -> np.ndarray:
        """Final height of the cube's centre, m: ``(N, segments, 2) -> (N,)``."""
        return rollout_open_loop(self.controls(params))[:, 2]

    def batch_loss(self, params) -> np.ndarray:
        """``L`` of ``N`` parameter sets: ``(N, segments, 2) -> (N,)``."""
        u = self.controls(params)
        z = rollout_open_loop(u)[:, 2]
        return ((z - self.target) / 0.1) ** 2 + self.weight * np.mean(u**2, axis=(1, 2))
