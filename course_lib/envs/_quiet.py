"""Import PyBullet and upkie without writing to stderr (nbgrader scores any stderr as 0)."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def silenced_stderr():
    """Redirect the process-level stderr (file descriptor 2) to /dev/null inside the block.

    PyBullet's C code prints its build time on import with ``printf``-like calls that bypass
    ``sys.stderr``, so the file descriptor itself is redirected.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def import_pybullet():
    """Return ``(pybullet, pybullet_data)``, imported quietly."""
    if "pybullet" not in sys.modules:
        with silenced_stderr():
            import pybullet  # noqa: F401
    import pybullet
    import pybullet_data

    return pybullet, pybullet_data


def import_upkie_envs():
    """Return ``upkie.envs`` after registering its envs and muting upkie's warning logger.

    upkie logs a warning on every fall (``Fall detected ...``) through a stderr handler; the course
    reports falls through ``terminated`` instead, so only errors are kept.
    """
    import_pybullet()
    import gymnasium as gym
    import upkie.envs
    import upkie.logging

    upkie.logging.disable_warnings()
    if "Upkie-PyBullet-Pendulum" not in gym.registry:
        upkie.envs.register()
    return upkie.envs
