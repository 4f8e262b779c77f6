"""RGB images from a PyBullet client's camera (headless TinyRenderer, works in DIRECT mode)."""

from __future__ import annotations

import numpy as np

from course_lib.envs._quiet import import_pybullet


def camera_image(
    client: int,
    target=(0.0, 0.0, 0.3),
    distance: float = 1.2,
    yaw: float = 30.0,
    pitch: float = -20.0,
    width: int = 320,
    height: int = 240,
) -> np.ndarray:
    """An ``(height, width, 3)`` uint8 image of PyBullet client ``client``.

    Args:
        client: PyBullet physics client id.
        target: point looked at, in m (world frame).
        distance: camera distance to the target, in m.
        yaw, pitch: camera angles in degrees.
        width, height: image size in pixels.
    """
    pybullet, _ = import_pybullet()
    view = pybullet.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=list(target),
        distance=distance,
        yaw=yaw,
        pitch=pitch,
        roll=0.0,
        upAxisIndex=2,
    )
    proj = pybullet.computeProjectionMatrixFOV(
        fov=50.0, aspect=width / height, nearVal=0.05, farVal=20.0
    )
    _, _, rgba, _, _ = pybullet.getCameraImage(
        width,
        height,
        viewMatrix=view,
        projectionMatrix=proj,
        renderer=pybullet.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()
