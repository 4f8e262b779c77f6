"""The balancer's building blocks as plain batched functions (the pieces lab 5 asks for).

The wrappers of :mod:`course_lib.robots.wrappers` call these functions, so a student's version
can replace any of them in the training pipeline.
"""

from __future__ import annotations

import numpy as np


def push_history(history: np.ndarray, pair: np.ndarray) -> np.ndarray:
    """Drop the oldest entry of each env's history and append the newest.

    Args:
        history: ``(n, k, d)``, entry ``[:, 0]`` the oldest, ``[:, -1]`` the newest.
        pair: ``(n, d)`` the newest (observation, action) pair of each env.

    Returns:
        a new ``(n, k, d)`` array (the input is not modified).
    """
    history = np.asarray(history)
    pair = np.asarray(pair)
    if history.ndim != 3 or pair.shape != (history.shape[0], history.shape[2]):
        raise ValueError(
            f"push_history: history must be (n, k, d) and pair (n, d); got {history.shape} "
            f"and {pair.shape}"
        )
    return np.concatenate([history[:, 1:], pair[:, None, :].astype(history.dtype)], axis=1)


def low_pass_step(filtered: np.ndarray, action: np.ndarray, dt: float, time_constant) -> np.ndarray:
    """One step of a first-order low-pass filter, ``y + alpha (a - y)``, ``alpha = dt / (T + dt)``.

    Args:
        filtered: ``(n, m)`` filter output at the previous step; action: ``(n, m)`` new input.
        dt: control period in s; time_constant: ``T`` in s (scalar or ``(n, 1)``), 0 = no filter.

    Returns:
        ``(n, m)`` new filter output (a discretized ``T dy/dt = a - y``).
    """
    if dt <= 0 or np.any(np.asarray(time_constant) < 0):
        raise ValueError(
            f"low_pass_step: need dt > 0 and time_constant >= 0, got {dt}, {time_constant}"
        )
    alpha = dt / (np.asarray(time_constant, dtype=np.float64) + dt)
    filtered = np.asarray(filtered, dtype=np.float64)
    return filtered + alpha * (np.asarray(action, dtype=np.float64) - filtered)


def sample_randomization(ranges: dict, n: int, seed) -> dict[str, np.ndarray]:
    """Draw ``n`` random sets of parameters, each uniform in its range.

    Args:
        ranges: ``{name: (low, high)}`` with ``low <= high`` (e.g. factors on nominal values).
        n: number of envs; seed: an int or a ``numpy.random.Generator`` (the same seed gives the
            same draws; a Generator is advanced).

    Returns:
        ``{name: (n,) float array}``, drawn in the order of ``ranges``.
    """
    rng = np.random.default_rng(seed)
    out = {}
    for name, (low, high) in ranges.items():
        if not low <= high:
            raise ValueError(f"sample_randomization: range of {name!r} has low > high: {low, high}")
        out[name] = rng.uniform(low, high, size=n)
    return out
