"""Episode -> animation: inline notebook HTML (matplotlib FuncAnimation) and GIF (pillow)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np


def record_episode(
    env, policy: Callable[[np.ndarray], np.ndarray], seed: int, max_steps: int = 500, options=None
):
    """Run one episode of a single env made with ``render_mode="rgb_array"``.

    Args:
        env: a Gymnasium env with ``render_mode="rgb_array"``.
        policy: observation -> action.
        seed: reset seed.
        max_steps: at most this many steps.
        options: reset options (e.g. ``{"state": ...}``).

    Returns:
        ``(frames, observations, rewards)``: lists of ``(H, W, 3)`` uint8 images (one per state,
        the first one included), ``(T + 1, obs_dim)`` array and ``(T,)`` array.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("record_episode: the env must be made with render_mode='rgb_array'")
    obs, _ = env.reset(seed=seed, options=options)
    frames, observations, rewards = [env.render()], [obs], []
    for _ in range(max_steps):
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        frames.append(env.render())
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return frames, np.asarray(observations), np.asarray(rewards, dtype=float)


def _check_frames(frames: Sequence[np.ndarray]) -> list[np.ndarray]:
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("animation: no frames given")
    shape = frames[0].shape
    if len(shape) != 3 or shape[2] not in (3, 4):
        raise ValueError(f"animation: frames must be (H, W, 3) images, got shape {shape}")
    if any(f.shape != shape for f in frames):
        raise ValueError("animation: all frames must have the same shape")
    return frames


def subsample(frames: Sequence[np.ndarray], fps: float, max_fps: float = 25.0):
    """Keep every k-th frame so the playback rate is at most ``max_fps``; returns (frames, fps)."""
    step = max(1, int(np.ceil(fps / max_fps)))
    return list(frames[::step]), fps / step


def animate(frames: Sequence[np.ndarray], fps: float = 25.0, title: str | None = None):
    """A matplotlib ``FuncAnimation`` of the frames (closed figure, ready for ``to_jshtml``)."""
    import matplotlib.pyplot as plt
    from matplotlib import animation

    frames = _check_frames(frames)
    h, w = frames[0].shape[:2]
    fig, ax = plt.subplots(figsize=(w / 80, h / 80), dpi=80)
    ax.set_axis_off()
    if title:
        ax.set_title(title)
    image = ax.imshow(frames[0])

    def update(i):
        image.set_data(frames[i])
        return (image,)

    anim = animation.FuncAnimation(fig, update, frames=len(frames), interval=1000.0 / fps)
    plt.close(fig)
    return anim


def notebook_animation(frames: Sequence[np.ndarray], fps: float = 25.0, title=None):
    """Inline notebook animation (``IPython.display.HTML`` of the jshtml player)."""
    from IPython.display import HTML

    return HTML(animate(frames, fps, title).to_jshtml())


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 25.0) -> Path:
    """Write the frames as a looping GIF with pillow; returns the path."""
    from PIL import Image

    frames = _check_frames(frames)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.ascontiguousarray(f[..., :3])) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path
