"""Frames of the pendulum, for the animation helpers of :mod:`course_lib.viz.animation`.

Gymnasium draws ``Pendulum-v1`` with pygame, which the course does not install; these frames are
drawn with matplotlib instead (same convention: ``theta = 0`` upright).
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from course_lib.envs.pendulum import MAX_TORQUE


def pendulum_frames(
    theta, dt: float, torques=None, *, every: int = 1, size: int = 240
) -> list[np.ndarray]:
    """Render a pendulum trajectory as images.

    Args:
        theta: ``(T,)`` angles in rad (0 upright).
        dt: time between samples in s (printed on the frames).
        torques: optional ``(T - 1,)`` torques in N m, drawn as a red bar (full width = 2 N m).
        every: keep every ``every``-th sample.
        size: frame width and height in pixels.

    Returns:
        A list of ``(size, size, 3)`` uint8 frames; play them with
        ``course_lib.viz.animation.notebook_animation(frames, fps=1 / (dt * every))``.
    """
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 1 or theta.size == 0:
        raise ValueError(
            f"pendulum_frames: theta must be a non-empty 1-D array, got shape {theta.shape}"
        )
    fig = Figure(figsize=(size / 80, size / 80), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-1.3, 1.3)
    ax.set_ylim(-1.45, 1.3)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.plot([0], [0], "ko", ms=6)
    (rod,) = ax.plot([], [], "-", lw=6, color="tab:blue", solid_capstyle="round")
    bar = ax.barh([-1.3], [0.0], height=0.1, color="tab:red")[0]
    ax.plot([-1, 1], [-1.3, -1.3], "|", color="0.5")
    text = ax.text(-1.25, 1.12, "", fontsize=9)
    frames = []
    for i in range(0, theta.size, max(1, int(every))):
        rod.set_data([0, np.sin(theta[i])], [0, np.cos(theta[i])])
        u = 0.0 if torques is None or i >= len(torques) else float(torques[i])
        bar.set_width(u / MAX_TORQUE)
        text.set_text(f"t = {i * dt:4.2f} s   u = {u:+.1f} N m")
        canvas.draw()
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frames
