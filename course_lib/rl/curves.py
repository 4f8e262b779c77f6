"""Training curves of several runs on one grid, for mean-and-spread plots across seeds."""

from __future__ import annotations

import numpy as np


def curves_on_grid(logs, key: str, grid: np.ndarray, x_key: str | None = None) -> np.ndarray:
    """``(runs, len(grid))`` values of metric ``key`` of each :class:`TrainingLog` on ``grid``.

    Each run's curve is held constant after its last point (a run stopped early because it was
    solved keeps its last value) and is NaN before its first point.

    Args:
        logs: training logs (``result.log`` of :func:`~course_lib.rl.trainer.train`).
        key: the metric, e.g. ``"rollout/ep_rew_mean"``.
        grid: increasing x values (env steps, or episodes with ``x_key="time/episodes"``).
        x_key: metric to use as x (default: the env step at which ``key`` was recorded).
    """
    grid = np.asarray(grid, dtype=float)
    out = np.full((len(logs), len(grid)), np.nan)
    for i, log in enumerate(logs):
        steps, values = log.series(key)
        if x_key is not None:
            x_steps, x_values = log.series(x_key)
            steps = np.interp(steps, x_steps, x_values)
        if len(values) == 0:
            continue
        idx = np.searchsorted(steps, grid, side="right") - 1
        ok = idx >= 0
        out[i, ok] = values[idx[ok]]
    return out
