"""Time plots of episodes (every axis labelled with its unit)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def plot_observations(
    observations: np.ndarray,
    names: Sequence[str],
    units: Sequence[str],
    dt: float,
    axes=None,
    label: str | None = None,
    **style,
):
    """Plot each observation component against time, one subplot per component.

    Args:
        observations: ``(T, d)`` array.
        names, units: ``d`` component names and units (for the y labels).
        dt: time between observations in s.
        axes: ``d`` matplotlib axes to draw on (default: a new figure with one row).
        label: legend label of this episode.
        style: passed to ``Axes.plot``.

    Returns:
        The axes.
    """
    import matplotlib.pyplot as plt

    obs = np.asarray(observations)
    if obs.ndim != 2 or obs.shape[1] != len(names) or len(names) != len(units):
        raise ValueError(
            f"plot_observations: observations {obs.shape} must be (T, {len(names)}) with one "
            "name and one unit per component"
        )
    if axes is None:
        _, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 2.6), layout="constrained")
    t = dt * np.arange(len(obs))
    for i, ax in enumerate(np.ravel(axes)):
        ax.plot(t, obs[:, i], label=label, **style)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{names[i]} [{units[i]}]")
    return axes
