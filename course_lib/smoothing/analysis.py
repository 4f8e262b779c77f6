"""Bias and variance of the zero- and first-order estimators, measured on 1-D functions.

For a 1-D loss the ``repeats`` independent estimates, each from ``num_samples`` samples, are drawn
in one batch: ``eps`` of shape ``(repeats, num_samples)``, no Python loop.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from course_lib.smoothing.estimators import as_generator

Elementwise = Callable[[np.ndarray], np.ndarray]


def step_with_slope(u):
    """The test function ``u^2 + 1[u > 0]``: a unit jump at 0 on a parabola (elementwise)."""
    u = np.asarray(u, dtype=float)
    return u**2 + (u > 0)


def step_with_slope_grad(u):
    """Its exact gradient ``2 u`` (defined everywhere but 0; blind to the jump)."""
    return 2.0 * np.asarray(u, dtype=float)


def step_with_slope_smoothed_grad(u, sigma):
    """Exact gradient of its Gaussian smoothing: ``2 u + phi(u / sigma) / sigma``."""
    z = np.asarray(u, float) / sigma
    return 2.0 * np.asarray(u, float) + np.exp(-0.5 * z**2) / (np.sqrt(2 * np.pi) * sigma)


def estimates_1d(
    loss: Elementwise,
    grad: Elementwise,
    u: float,
    sigma: float,
    num_samples: int,
    repeats: int,
    rng=None,
) -> tuple[np.ndarray, np.ndarray]:
    """``repeats`` zero-order (with baseline) and first-order estimates at ``u``: two ``(repeats,)``."""
    if not (sigma > 0 and num_samples >= 1 and repeats >= 2):
        raise ValueError(
            f"need sigma > 0, num_samples >= 1, repeats >= 2; got {sigma}, {num_samples}, {repeats}"
        )
    eps = as_generator(rng).standard_normal((repeats, num_samples))
    points = u + sigma * eps
    zero_order = np.mean((loss(points) - loss(np.asarray(u, float))) * eps, axis=1) / sigma
    first_order = np.mean(grad(points), axis=1)
    return zero_order, first_order


def bias_and_std(estimates: np.ndarray, exact: float) -> tuple[float, float]:
    """``(|mean - exact|, standard deviation)`` of a set of estimates."""
    return float(abs(np.mean(estimates) - exact)), float(np.std(estimates))
