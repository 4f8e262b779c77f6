"""RGB frames of the numpy environments, drawn with matplotlib (headless Agg canvas).

Each function takes one state vector and returns an ``(H, W, 3)`` uint8 image. A figure is kept
per drawing function and redrawn in place, so a frame costs a few milliseconds.
"""

from __future__ import annotations

import functools

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

WIDTH, HEIGHT, DPI = 480, 240, 80


@functools.cache
def _canvas(kind: str):
    fig = Figure(figsize=(WIDTH / DPI, HEIGHT / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    return fig, ax


def _to_array(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def render_cartpole(state, x_threshold: float = 2.4, pole_length: float = 1.0) -> np.ndarray:
    """Frame of a cart-pole state ``[x, x_dot, theta, theta_dot]`` (m, rad): track, cart, pole."""
    x, _, theta, _ = (float(v) for v in state)
    fig, ax = _canvas("cartpole")
    ax.clear()
    half = x_threshold * 1.25
    ax.set_xlim(-half, half)
    ax.set_ylim(-0.4, 0.4 + 1.1 * pole_length)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.axhline(0.0, color="0.3", lw=1)
    for bound in (-x_threshold, x_threshold):
        ax.axvline(bound, color="0.8", lw=1, ls="--")
    cart_w, cart_h = 0.5, 0.3
    ax.add_patch(Rectangle((x - cart_w / 2, 0.0), cart_w, cart_h, color="0.15"))
    pivot = np.array([x, cart_h])
    tip = pivot + pole_length * np.array([np.sin(theta), np.cos(theta)])
    ax.plot([pivot[0], tip[0]], [pivot[1], tip[1]], color="#ca9865", lw=6, solid_capstyle="round")
    ax.add_patch(Circle(pivot, 0.04, color="#8184cb"))
    return _to_array(fig)


def render_wheeled_pendulum(state, leg_length: float = 0.58, wheel_radius: float = 0.05):
    """Frame of an Upkie-like state ``[pitch, p, pitch_rate, v]`` (rad, m): wheel, leg, tip."""
    theta, pos = float(state[0]), float(state[1])
    fig, ax = _canvas("upkie")
    ax.clear()
    ax.set_xlim(pos - 1.0, pos + 1.0)
    ax.set_ylim(-0.1, 0.9)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.axhline(0.0, color="0.3", lw=1)
    for tick in np.arange(np.floor(pos - 1.0), np.ceil(pos + 1.0) + 0.01, 0.25):
        ax.plot([tick, tick], [-0.03, 0.0], color="0.5", lw=1)
    axle = np.array([pos, wheel_radius])
    tip = axle + leg_length * np.array([np.sin(theta), np.cos(theta)])
    ax.plot([axle[0], tip[0]], [axle[1], tip[1]], color="0.25", lw=5, solid_capstyle="round")
    ax.add_patch(Circle(tip, 0.05, color="#1f77b4"))
    ax.add_patch(Circle(axle, wheel_radius, color="0.1"))
    ax.plot([tip[0], tip[0]], [0.0, 0.03], color="#d62728", lw=2)  # p_tip marker
    return _to_array(fig)
