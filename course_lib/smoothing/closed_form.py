"""Functions whose Gaussian smoothing is known in closed form, to test estimators against.

With ``eps ~ N(0, 1)``, ``Phi`` and ``phi`` the standard normal CDF and density (1-D, applied
elementwise and summed over coordinates for vector inputs):

- quadratic ``L(u) = sum (u - c)^2``: ``L_sigma = L + d sigma^2``, gradient ``2 (u - c)``;
- ReLU ``L(u) = sum max(u, 0)``: gradient ``Phi(u / sigma)``;
- step ``L(u) = sum 1[u > 0]``: gradient ``phi(u / sigma) / sigma`` (the exact gradient is 0
  everywhere except at 0: the textbook case where only smoothing sees a slope);
- plateau toy ``L(u) = min((u - c)^2, h)``: flat (zero gradient) farther than ``sqrt(h)`` from ``c``.

Every function takes points of shape ``(N, d)`` and returns ``(N,)`` (the batched convention).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

SQRT_2PI = np.sqrt(2 * np.pi)


def quadratic(points, center=0.0):
    """``sum_j (u_j - c_j)^2`` for points ``(N, d)`` -> ``(N,)``."""
    return np.sum((np.asarray(points) - center) ** 2, axis=-1)


def quadratic_smoothed_gradient(u, sigma, center=0.0):
    """Gradient of the smoothed quadratic at ``u`` (d,): ``2 (u - c)`` (sigma adds a constant)."""
    return 2.0 * (np.asarray(u, float) - center)


def relu(points):
    """``sum_j max(u_j, 0)``, ``(N, d)`` -> ``(N,)``."""
    return np.sum(np.maximum(points, 0.0), axis=-1)


def relu_smoothed_gradient(u, sigma):
    """``Phi(u / sigma)`` elementwise, shape of ``u``."""
    return ndtr(np.asarray(u, float) / sigma)


def step(points):
    """``sum_j 1[u_j > 0]``, ``(N, d)`` -> ``(N,)`` (gradient zero almost everywhere)."""
    return np.sum(np.asarray(points) > 0.0, axis=-1).astype(float)


def step_smoothed_gradient(u, sigma):
    """``phi(u / sigma) / sigma`` elementwise, shape of ``u``."""
    z = np.asarray(u, float) / sigma
    return np.exp(-0.5 * z**2) / (SQRT_2PI * sigma)


def step_smoothed(u, sigma):
    """Smoothed step ``sum Phi(u / sigma)``."""
    return np.sum(ndtr(np.asarray(u, float) / sigma), axis=-1)


def plateau(points, center=2.0, height=1.0):
    """The 1-D toy: ``min((u - c)^2, h)`` summed over coordinates, ``(N, d)`` -> ``(N,)``."""
    return np.sum(np.minimum((np.asarray(points) - center) ** 2, height), axis=-1)


def plateau_gradient(points, center=2.0, height=1.0):
    """Exact gradient of :func:`plateau`, shape of ``points`` (zero on the plateau)."""
    points = np.asarray(points, float)
    inside = (points - center) ** 2 < height
    return np.where(inside, 2.0 * (points - center), 0.0)
