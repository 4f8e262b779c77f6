"""``course/CubeLift-v0``: lift a cube off a table with a two-finger lifter, in PyBullet (DIRECT).

A 5 cm, 0.1 kg cube rests on a table (top at z = 0). Above it hangs a lifter: a carriage on a
vertical prismatic joint carrying two fingers on horizontal prismatic joints (along y), all
position-controlled with bounded forces. Contact makes the task non-smooth: until the fingers
squeeze the cube, its height does not depend on the controls at all (zero gradient).

Reset options (the environment contract of ``docs/DESIGN.md``): ``"state"`` (the 6-float layout
of :class:`CubeLiftEnv`), ``"state_sampler"`` (``sampler(rng, 1) -> (1, 6)`` in place of the
default draw), ``"params"`` and ``"param_sampler"`` (``sampler(1) -> {name: (1,)}``) for
:class:`CubeLiftParams` (the cube's mass and friction, set through PyBullet's
``changeDynamics``). Unknown options or parameters raise ``ValueError``; a reset without
parameters returns to the nominal cube. ``info["state"]`` after every reset and step is the state
in the same layout (cube position, carriage height, finger distances, read from PyBullet).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from course_lib.envs._quiet import import_pybullet
from course_lib.envs.batched import (
    BatchedModel,
    _check_options,
    _sample,
    check_params,
    single_episode_params,
)

CUBE_HALF = 0.025  # m
CUBE_MASS = 0.1  # kg
LIFT_SPEED = 0.2  # m/s at |a_lift| = 1
GRIP_SPEED = 0.05  # m/s per finger at |a_grip| = 1
LIFT_RANGE = (0.03, 0.30)  # m, carriage height
FINGER_RANGE = (0.0, 0.07)  # m, each finger's distance from the centre line
TARGET_HEIGHT = 0.10  # m, lift of the cube's bottom face above the table
DEFAULT_STATE = np.array([0.0, 0.0, CUBE_HALF, 0.035, 0.06, 0.06])


@dataclass
class CubeLiftParams:
    """The cube's parameters that a reset can set: ``cube_mass`` (kg) and ``cube_friction`` (its
    lateral friction coefficient; PyBullet multiplies it by the finger's or table's, both 1)."""

    cube_mass: float = CUBE_MASS
    cube_friction: float = 1.0

    def __post_init__(self):
        self.validate("CubeLiftParams")

    def validate(self, where: str) -> None:
        """Raise one ``ValueError`` naming a non-positive mass, a negative friction or a NaN."""
        check_params(self, where, positive=("cube_mass",), nonnegative=("cube_friction",))


class _Spaces(BatchedModel):
    state_dim = 6

    def __init__(self):
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class CubeLiftEnv(gym.Env):
    """Cube lifting with contact (PyBullet, headless).

    State (``reset(options={"state": s})``), 6 floats: cube position ``(x, y, z)`` in m (upright,
    at rest; default ``(0, 0, 0.025)``, resting on the table), carriage height ``h`` in m (finger
    centres; default 0.035), left and right finger distances ``(w_l, w_r)`` from the centre line
    in m (default 0.06: open, the cube's half width is 0.025 and a finger's 0.005).

    Action, 2 floats in ``[-1, 1]``: ``a_lift`` moves the carriage's height target at
    ``0.2 a_lift`` m/s (within [0.03, 0.30] m); ``a_grip`` closes both fingers' targets at
    ``0.05 a_grip`` m/s (negative opens; within [0, 0.07] m). Joints track their targets with
    PyBullet position control (lift force <= 30 N, grip force <= 15 N per finger). Control period
    0.05 s (12 physics steps of 1/240 s).

    Observation, 9 floats (float32): cube position (3, m), cube linear velocity (3, m/s),
    carriage height (m), finger distances (2, m).

    Reward: ``-|z_cube - z_target|`` in m per step, ``z_target = 0.025 + 0.10`` (the cube's centre
    when its bottom is 10 cm above the table). Terminates with success when the cube is within
    1 cm of the target height, or with failure when it falls off the table (z < -0.05 m).
    Truncated after 60 steps (3 s) by ``gym.make``.

    :meth:`rollout_open_loop` replays control sequences from a state and returns the final cube
    poses: the black box that randomized smoothing differentiates.

    ## Action Space

    ``Box(-1, 1, (2,))`` float32: ``[a_lift, a_grip]`` (above); outside it, wrongly shaped or NaN
    raises ``ValueError``.

    ## Observation Space

    ``Box(9,)`` float32: cube position (m), cube linear velocity (m/s), carriage height (m), finger
    distances (m).

    ## Rewards

    ``-|z_cube - z_target|`` in m per step, ``z_target`` = 0.125 m.

    ## Starting State

    The default state above (cube at rest on the table, fingers open), or ``"state"`` /
    ``"state_sampler"``.

    ## Episode End

    Terminated on success (the cube within 1 cm of the target height) or failure (the cube below
    z = -0.05 m, off the table); truncated after 60 steps (3 s) by ``gym.make``.

    ## Arguments

    ``render_mode="rgb_array"``; per-episode :class:`CubeLiftParams` (``cube_mass``,
    ``cube_friction``) through the reset options.

    ## Version History

    * v0 (2026-12-12): initial version.
    * 2026-12-15: an out-of-range, wrongly shaped or NaN action
      raises ``ValueError``.
    * 2026-12-23 (same id): the environment contract's reset options (``state_sampler``,
      ``params``, ``param_sampler``; unknown ones raise ``ValueError``) and ``info["state"]``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    dt = 0.05
    substeps = 12

    def __init__(self, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"CubeLiftEnv: unsupported render_mode {render_mode!r}")
        self.render_mode = render_mode
        self._pb, pybullet_data = import_pybullet()
        pb = self._pb
        self.client = pb.connect(pb.DIRECT)
        if self.client == 0:  # leave client 0 to upkie's backend, which only uses the default id
            self.client = pb.connect(pb.DIRECT)
            pb.disconnect(physicsClientId=0)
        c = self.client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.dt / self.substeps, physicsClientId=c)
        table = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[0.5, 0.5, 0.025], physicsClientId=c
        )
        table_vis = pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=[0.5, 0.5, 0.025],
            rgbaColor=[0.8, 0.7, 0.5, 1],
            physicsClientId=c,
        )
        self.table = pb.createMultiBody(0, table, table_vis, [0, 0, -0.025], physicsClientId=c)
        cube = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[CUBE_HALF] * 3, physicsClientId=c)
        cube_vis = pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=[CUBE_HALF] * 3,
            rgbaColor=[0.85, 0.2, 0.2, 1],
            physicsClientId=c,
        )
        self._cube_shapes = (cube, cube_vis)
        self.cube = self._make_cube([0, 0, CUBE_HALF])
        self.lifter = self._make_lifter()
        for body in (self.lifter,):
            for link in range(-1, pb.getNumJoints(body, physicsClientId=c)):
                pb.changeDynamics(
                    body,
                    link,
                    lateralFriction=1.0,
                    activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
                    physicsClientId=c,
                )
        pb.setPhysicsEngineParameter(
            deterministicOverlappingPairs=1, warmStartingFactor=0.0, physicsClientId=c
        )
        high = np.full(9, np.inf, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._checker = _Spaces()
        self._targets = np.zeros(3)
        self._ready = False

    nominal_params = CubeLiftParams()

    @property
    def params(self) -> CubeLiftParams:
        """The cube's current parameters, read back from PyBullet."""
        info = self._pb.getDynamicsInfo(self.cube, -1, physicsClientId=self.client)
        return CubeLiftParams(cube_mass=float(info[0]), cube_friction=float(info[1]))

    def sample_initial(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``(n, 6)`` initial states: the default one with the cube moved by up to 1 cm in x, y."""
        states = np.tile(DEFAULT_STATE, (n, 1))
        for i in range(n):  # one (2,) draw per state, as the env has always made it
            states[i, :2] += rng.uniform(-0.01, 0.01, size=2)
        return states

    def _episode_params(self, options: dict) -> CubeLiftParams:
        return single_episode_params(self.nominal_params, options, type(self).__name__)

    def _make_cube(self, position, params: CubeLiftParams | None = None) -> int:
        pb, c = self._pb, self.client
        params = params or self.nominal_params
        mass = params.cube_mass
        cube = pb.createMultiBody(mass, *self._cube_shapes, list(position), physicsClientId=c)
        pb.changeDynamics(
            cube,
            -1,
            lateralFriction=params.cube_friction,
            activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
            physicsClientId=c,
        )
        return cube

    def _make_lifter(self) -> int:
        pb, c = self._pb, self.client
        palm = pb.createCollisionShape(
            pb.GEOM_BOX,
            halfExtents=[0.03, 0.09, 0.01],
            collisionFramePosition=[0, 0, 0.05],
            physicsClientId=c,
        )
        palm_vis = pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=[0.03, 0.09, 0.01],
            visualFramePosition=[0, 0, 0.05],
            rgbaColor=[0.3, 0.3, 0.35, 1],
            physicsClientId=c,
        )
        finger = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[0.02, 0.005, 0.03], physicsClientId=c
        )
        finger_vis = pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=[0.02, 0.005, 0.03],
            rgbaColor=[0.2, 0.4, 0.8, 1],
            physicsClientId=c,
        )
        return pb.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=-1,
            basePosition=[0, 0, 0],
            linkMasses=[0.5, 0.1, 0.1],
            linkCollisionShapeIndices=[palm, finger, finger],
            linkVisualShapeIndices=[palm_vis, finger_vis, finger_vis],
            linkPositions=[[0, 0, 0]] * 3,
            linkOrientations=[[0, 0, 0, 1]] * 3,
            linkInertialFramePositions=[[0, 0, 0]] * 3,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 3,
            linkParentIndices=[0, 1, 1],
            linkJointTypes=[pb.JOINT_PRISMATIC] * 3,
            linkJointAxis=[[0, 0, 1], [0, 1, 0], [0, -1, 0]],
            physicsClientId=c,
        )

    # ----- state ---------------------------------------------------------------------------
    def _set_state(self, state: np.ndarray, params: CubeLiftParams | None = None) -> None:
        """Put the cube and the lifter at ``state`` (6,), at rest, in the one PyBullet client.

        Resetting the bodies explicitly costs five API calls and, unlike ``restoreState`` (which
        we measured to leave results dependent on the previous rollout), makes a rollout depend
        only on its start state and controls.
        """
        pb, c = self._pb, self.client
        # A new cube body drops the contact manifolds cached from the previous rollout.
        pb.removeBody(self.cube, physicsClientId=c)
        self.cube = self._make_cube(state[:3], params)
        for j, q in enumerate(state[3:]):
            pb.resetJointState(self.lifter, j, q, 0.0, physicsClientId=c)
        self._targets = np.array(state[3:], dtype=np.float64)
        self._ready = True

    def _apply(self, action: np.ndarray) -> None:
        """Advance the joint targets by one control step and simulate it."""
        pb, c = self._pb, self.client
        t = self._targets
        t[0] = np.clip(t[0] + self.dt * LIFT_SPEED * action[0], *LIFT_RANGE)
        t[1:] = np.clip(t[1:] - self.dt * GRIP_SPEED * action[1], *FINGER_RANGE)
        pb.setJointMotorControlArray(
            self.lifter,
            [0, 1, 2],
            pb.POSITION_CONTROL,
            targetPositions=t.tolist(),
            forces=[30.0, 15.0, 15.0],
            positionGains=[0.3, 0.3, 0.3],
            physicsClientId=c,
        )
        for _ in range(self.substeps):
            pb.stepSimulation(physicsClientId=c)

    def cube_pose(self) -> np.ndarray:
        """Cube position (3, m) and quaternion (4, xyzw), float64."""
        pos, quat = self._pb.getBasePositionAndOrientation(self.cube, physicsClientId=self.client)
        return np.array([*pos, *quat])

    def _observe(self) -> np.ndarray:
        pb, c = self._pb, self.client
        pos, _ = pb.getBasePositionAndOrientation(self.cube, physicsClientId=c)
        vel, _ = pb.getBaseVelocity(self.cube, physicsClientId=c)
        joints = [s[0] for s in pb.getJointStates(self.lifter, [0, 1, 2], physicsClientId=c)]
        return np.array([*pos, *vel, *joints], dtype=np.float32)

    def _true_state(self) -> np.ndarray:
        """The state ``(6,)`` float64 in the layout of ``options["state"]``."""
        pb, c = self._pb, self.client
        pos, _ = pb.getBasePositionAndOrientation(self.cube, physicsClientId=c)
        joints = [s[0] for s in pb.getJointStates(self.lifter, [0, 1, 2], physicsClientId=c)]
        return np.array([*pos, *joints], dtype=np.float64)

    # ----- Gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        where = type(self).__name__
        options = _check_options(options, where)
        params = self._episode_params(options)
        if "state" in options:
            state = self._checker.check_state(options["state"], 1, where)[0]
        else:
            sampler = options.get("state_sampler") or self.sample_initial
            state = _sample(self._checker, sampler, self.np_random, 1, where)[0]
        self._set_state(state, params)
        return self._observe(), {"state": self._true_state()}

    def step(self, action):
        if not self._ready:
            raise RuntimeError("CubeLiftEnv: call reset() before step()")
        a = self._checker.check_action(action, None, "CubeLiftEnv")
        self._apply(a)
        obs = self._observe()
        z = float(obs[2])
        z_target = CUBE_HALF + TARGET_HEIGHT
        terminated = abs(z - z_target) < 0.01 or z < -0.05
        info = {"state": self._true_state(), "cube_height": z}
        return obs, -abs(z - z_target), bool(terminated), False, info

    def rollout_open_loop(self, controls, state=None) -> np.ndarray:
        """Final cube poses after open-loop control sequences, from a saved state.

        Args:
            controls: ``(T, 2)`` one sequence or ``(B, T, 2)`` a batch, in ``[-1, 1]`` (outside:
                ``ValueError``, the policy of every ``course/`` env; clip them yourself).
            state: start state ``(6,)`` (layout of :class:`CubeLiftEnv`); default the nominal one.

        Returns:
            ``(7,)`` or ``(B, 7)``: cube position (m) and quaternion (xyzw) after the last control.
            The env's current simulation is left at the end of the last rollout (call reset).
        """
        u = np.asarray(controls, dtype=np.float64)
        single = u.ndim == 2
        if single:
            u = u[None]
        if u.ndim != 3 or u.shape[2] != 2:
            raise ValueError(
                f"CubeLiftEnv.rollout_open_loop: controls must have shape (T, 2) or (B, T, 2), "
                f"got {np.shape(controls)}"
            )
        if not np.isfinite(u).all():
            raise ValueError("CubeLiftEnv.rollout_open_loop: controls contain NaN or inf")
        if np.abs(u).max(initial=0.0) > 1.0:
            raise ValueError(
                "CubeLiftEnv.rollout_open_loop: controls must be in [-1, 1] (out-of-range "
                f"actions raise, as in every course/ env), got max |u| = {np.abs(u).max():.3g}"
            )
        start = (
            DEFAULT_STATE
            if state is None
            else self._checker.check_state(state, 1, "CubeLiftEnv.rollout_open_loop")[0]
        )
        out = np.empty((len(u), 7))
        for b, seq in enumerate(u):
            self._set_state(start)
            for a in seq:
                self._apply(a)
            out[b] = self.cube_pose()
        return out[0] if single else out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from course_lib.viz.pybullet_camera import camera_image

        return camera_image(self.client, target=(0, 0, 0.05), distance=0.45, yaw=50, pitch=-25)

    def close(self):
        if getattr(self, "client", None) is not None:
            self._pb.disconnect(physicsClientId=self.client)
            self.client = None


def rollout_open_loop(controls, state=None, env: CubeLiftEnv | None = None) -> np.ndarray:
    """Module-level black box: final cube pose(s) of :meth:`CubeLiftEnv.rollout_open_loop`.

    Reuses one hidden env (one PyBullet client) across calls unless ``env`` is given.
    """
    global _SHARED
    if env is None:
        if _SHARED is None or _SHARED.client is None:
            _SHARED = CubeLiftEnv()
        env = _SHARED
    return env.rollout_open_loop(controls, state)


_SHARED: CubeLiftEnv | None = None
