"""``course/UpkiePyBullet-v0``: the PyBullet Upkie behind the Upkie-like observation, action, reward.

An adapter over upkie's ``Upkie-PyBullet-Pendulum`` (``gui=False``, ``regulate_frequency=False``,
200 Hz): observation ``[pitch, ground_position, pitch_rate, ground_velocity]`` (rad, m, rad/s, m/s),
action ``[commanded ground velocity]`` in ``[-3, 3]`` m/s, reward ``exp(-(p_tip / 0.05)^2)`` with
``p_tip = p + 0.58 sin(pitch)`` (as ``course/UpkieLike-v0``), termination at ``|pitch| > 1`` rad
(upkie's fall detection), truncation at 2000 steps by ``gym.make``'s TimeLimit.

Initial state: ``reset(options={"state": [pitch, p, pitch_rate, v]})`` places the robot with its
wheels on the ground at that pitch, with that pitch rate and base velocity ``v``; the ground
position ``p`` cannot be chosen (upkie's wheel odometry restarts at 0 on reset) and must be 0.
Without options, pitch and pitch rate are uniform in ``[-0.05, 0.05]`` like ``UpkieLike-v0``.

Domain randomization: ``inertia_variation=0.2`` scales every link mass and inertia by a factor
uniform in ``[0.8, 1.2]``, resampled at each reset from the env's seeded generator.

Reset options (the environment contract of ``docs/DESIGN.md``): ``"state"`` (above),
``"state_sampler"`` (``sampler(rng, 1) -> (1, 4)`` in place of the default draw, ground position
0), ``"params"`` and ``"param_sampler"`` (``sampler(1) -> {name: (1,)}``) for the parameters that
PyBullet exposes, :class:`UpkiePyBulletParams`: ``body_mass`` and ``wheel_mass`` (kg; every link
of the body, or of the two wheel assemblies, has its mass and inertia scaled by one factor),
``wheel_friction`` (the tires' lateral friction coefficient) and ``gravity`` (m/s^2). The
Upkie-like model's other parameters (``leg_length``, ``wheel_radius``, ``ground_damping``...)
have no PyBullet counterpart and raise ``ValueError``, as do unknown options. A reset without
parameters returns to the URDF's values; ``env.unwrapped.params`` reads the current ones back from
PyBullet, ``env.unwrapped.nominal_params`` holds the URDF's.

True state: ``info["state"]`` after each reset and step is the pendulum state
``[pitch, p, pitch_rate, v]`` (as the observation: this env adds no noise). Control period:
``dt = 0.005`` s (``env.unwrapped.dt``).

Out-of-range actions: a command outside ``[-3, 3]`` m/s, of the wrong shape or NaN raises
``ValueError`` (the policy of every ``course/`` env); nothing is clipped silently.

Several robots in one process: upkie's backend calls PyBullet's module functions without a
client id (so, by default, on client 0). Its module keeps PyBullet in a global that it fills on
first use; we fill it first with :class:`_ClientBoundPyBullet`, the same functions bound to the
client of the env being reset or stepped (each env connects its own DIRECT client). Two
``course/UpkiePyBullet-v0`` then step independently, and CubeLift can be open at the same time.
``close()`` disconnects the env's client.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from course_lib.envs._quiet import import_pybullet, import_upkie_envs
from course_lib.envs.batched import (
    BatchedModel,
    _check_options,
    _sample,
    check_params,
    single_episode_params,
)
from course_lib.envs.upkie_like import FREQUENCY, MAX_GROUND_VELOCITY, tip_reward


class _ClientBoundPyBullet:
    """The ``pybullet`` module as upkie's backend sees it: each call goes to ``client``.

    ``connect`` records the new client id; every other function gets
    ``physicsClientId=client`` unless the caller gave one. :func:`_bound` sets ``client`` for
    the duration of one call into an env.
    """

    def __init__(self, pybullet):
        self._pybullet = pybullet
        self.client: int | None = None

    def connect(self, *args, **kwargs):
        self.client = self._pybullet.connect(*args, **kwargs)
        return self.client

    def __getattr__(self, name):
        value = getattr(self._pybullet, name)
        if not callable(value):
            return value

        def call(*args, **kwargs):
            if self.client is None:
                if name == "disconnect":  # an unclosed env's backend, garbage-collected
                    return None
                raise RuntimeError(f"upkie's backend called pybullet.{name} outside an env call")
            kwargs.setdefault("physicsClientId", self.client)
            return value(*args, **kwargs)

        return call


_BOUND: _ClientBoundPyBullet | None = None


def _bound_pybullet() -> _ClientBoundPyBullet:
    """Install (once) the client-bound view of PyBullet in upkie's backend module."""
    global _BOUND
    if _BOUND is None:
        pybullet, pybullet_data = import_pybullet()
        import upkie.envs.backends.pybullet_backend as backend

        if backend.pybullet is not None and not isinstance(backend.pybullet, _ClientBoundPyBullet):
            raise RuntimeError(
                "upkie's PyBullet backend was used before course_lib.envs.upkie_pybullet: "
                "create PyBullet Upkies through course/UpkiePyBullet-v0 only"
            )
        _BOUND = _ClientBoundPyBullet(pybullet)
        backend.pybullet, backend.pybullet_data = _BOUND, pybullet_data
    return _BOUND


class _bound:
    """Context: upkie's backend talks to ``client`` (None while an env connects)."""

    def __init__(self, client):
        self.client = client

    def __enter__(self):
        self.bound = _bound_pybullet()
        self.saved = self.bound.client
        self.bound.client = self.client
        return self.bound

    def __exit__(self, *exc):
        self.bound.client = self.saved


@dataclass
class UpkiePyBulletParams:
    """The PyBullet Upkie's parameters that a reset can set (see the module docstring)."""

    body_mass: float  # kg, every link but the wheel assemblies (base included)
    wheel_mass: float  # kg, both wheel assemblies (the links below the *_wheel joints)
    wheel_friction: float  # lateral friction coefficient of the tires
    gravity: float = 9.81  # m/s^2

    def __post_init__(self):
        self.validate("UpkiePyBulletParams")

    def validate(self, where: str) -> None:
        """Raise one ``ValueError`` naming the first non-positive, negative or NaN field."""
        check_params(
            self,
            where,
            positive=("body_mass", "wheel_mass", "gravity"),
            nonnegative=("wheel_friction",),
        )


#: Fields of ``UpkieParams`` (the Upkie-like model) that the PyBullet robot cannot change.
_NOT_IN_PYBULLET = (
    "wheel_inertia",
    "wheel_radius",
    "leg_length",
    "max_torque",
    "actuator_time_constant",
    "ground_damping",
    "dt",
    "substeps",
)


# Wheel axle below the base frame (URDF, neutral configuration) and tire radius, in m.
_AXLE_BELOW_BASE = 0.507
_TIRE_RADIUS = 0.05


class UpkiePyBulletEnv(gym.Env):
    """``course/UpkiePyBullet-v0``: Upkie in PyBullet, headless and unregulated (see the module
    docstring).

    ## Action Space

    ``Box(-3, 3, (1,))`` float32: the commanded ground velocity in m/s, as ``course/UpkieLike-v0``;
    outside it, wrongly shaped or NaN raises ``ValueError``.

    ## Observation Space

    ``Box(4,)`` float32, ``[pitch, ground_position, pitch_rate, ground_velocity]`` (rad, m, rad/s,
    m/s), upkie's ``Upkie-PyBullet-Pendulum`` observation.

    ## Rewards

    ``course/UpkieLike-v0``'s tip reward, ``exp(-(p_tip / 0.05)^2)``, ``p_tip = p + 0.58 sin(pitch)``.

    ## Starting State

    Wheels on the ground, pitch and pitch rate uniform in ``[-0.05, 0.05]``; ``"state"`` or
    ``"state_sampler"`` to choose (ground position 0: upkie's odometry restarts on reset).

    ## Episode End

    Terminated when ``|pitch| > 1`` rad (upkie's fall detection); truncated after 2000 steps by
    ``gym.make``'s TimeLimit.

    ## Arguments

    ``inertia_variation`` (default 0: every link mass and inertia scaled by a factor uniform in
    ``[1 - v, 1 + v]`` at each reset), ``render_mode="rgb_array"``; per-episode
    :class:`UpkiePyBulletParams` through the reset options.

    ## Version History

    * v0 (2026-12-12): initial version (an adapter over upkie's ``Upkie-PyBullet-Pendulum``).
    * 2026-12-15: one PyBullet client per env (several in a
      process); an out-of-range, wrongly shaped or NaN action raises ``ValueError``.
    * 2026-12-23 (same id): the environment contract's reset options (``state_sampler``,
      ``params``, ``param_sampler`` for the parameters PyBullet exposes; others raise
      ``ValueError``), ``info["state"]``, ``dt`` from the env.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}
    dt = 1.0 / FREQUENCY  # s, control period

    def __init__(
        self,
        render_mode: str | None = None,
        inertia_variation: float = 0.0,
        init_pitch: float = 0.05,
        init_pitch_rate: float = 0.05,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"UpkiePyBulletEnv: unsupported render_mode {render_mode!r}")
        import_upkie_envs()
        # UpkiePendulum(UpkieGyropod(UpkieServos)): step the pendulum wrapper, set the initial
        # state on the servos env (its ``init_state``) and randomize through its backend.
        with _bound(None) as bound:
            self._pendulum_env = gym.make(
                "Upkie-PyBullet-Pendulum",
                frequency=FREQUENCY,
                gui=False,
                regulate_frequency=False,
                disable_env_checker=True,
            )
            self.client = bound.client
        self._servos_env = self._pendulum_env.unwrapped
        self.render_mode = render_mode
        self.inertia_variation = float(inertia_variation)
        self.init_pitch = init_pitch
        self.init_pitch_rate = init_pitch_rate
        self.observation_space = spaces.Box(
            -np.array([np.pi, np.inf, np.inf, np.inf], dtype=np.float32),
            np.array([np.pi, np.inf, np.inf, np.inf], dtype=np.float32),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(
            -MAX_GROUND_VELOCITY, MAX_GROUND_VELOCITY, shape=(1,), dtype=np.float32
        )
        self._checker = _ActionChecker(self.action_space)
        self._closed = False
        self._links = self._read_links()
        self.nominal_params = self._read_params()
        self._applied = self.nominal_params  # what PyBullet holds now

    # ----- parameters ----------------------------------------------------------------------
    def _read_links(self) -> dict:
        """Link ids of the body, the wheel assemblies and the tires, with their URDF masses,
        inertias and friction (read once, before any change)."""
        pybullet, _ = import_pybullet()
        robot, c = self._servos_env.backend.robot_id, self.client
        parent, names = {}, {}
        for j in range(pybullet.getNumJoints(robot, physicsClientId=c)):
            info = pybullet.getJointInfo(robot, j, physicsClientId=c)
            names[j], parent[j] = (info[1].decode(), info[12].decode()), info[16]

        def in_wheel(j):
            while j >= 0:
                if names[j][0] in ("left_wheel", "right_wheel"):
                    return True
                j = parent[j]
            return False

        links = {"body": [], "wheel": [], "tire": [], "dynamics": {}}
        for j in [-1, *names]:
            links["wheel" if j >= 0 and in_wheel(j) else "body"].append(j)
            if j >= 0 and names[j][1].endswith("_wheel_tire"):
                links["tire"].append(j)
            info = pybullet.getDynamicsInfo(robot, j, physicsClientId=c)
            links["dynamics"][j] = (info[0], list(info[2]), info[1])  # mass, inertia, friction
        return links

    def _read_params(self) -> UpkiePyBulletParams:
        """The parameters PyBullet holds now (read back from the simulation)."""
        pybullet, _ = import_pybullet()
        robot, c = self._servos_env.backend.robot_id, self.client
        mass = {
            j: pybullet.getDynamicsInfo(robot, j, physicsClientId=c)[0]
            for j in self._links["dynamics"]
        }
        tire = self._links["tire"][0]
        gravity = pybullet.getPhysicsEngineParameters(physicsClientId=c)["gravityAccelerationZ"]
        return UpkiePyBulletParams(
            body_mass=float(sum(mass[j] for j in self._links["body"])),
            wheel_mass=float(sum(mass[j] for j in self._links["wheel"])),
            wheel_friction=float(pybullet.getDynamicsInfo(robot, tire, physicsClientId=c)[1]),
            gravity=float(-gravity),
        )

    @property
    def params(self) -> UpkiePyBulletParams:
        """The current episode's parameters, read back from PyBullet."""
        return self._read_params()

    def _episode_params(self, options: dict) -> UpkiePyBulletParams:
        """The parameters of the episode a reset starts: nominal, then the sampler's, then
        ``options["params"]`` (checked)."""
        where = type(self).__name__
        params = single_episode_params(
            self.nominal_params,
            options,
            where,
            refuse=lambda name: (
                "cannot be set on the PyBullet robot (its geometry and actuators come from the "
                "URDF and upkie's backend)"
                if name in _NOT_IN_PYBULLET
                else None
            ),
        )
        asked = set(options.get("params") or {}) | {
            f.name
            for f in dataclasses.fields(params)
            if getattr(params, f.name) != getattr(self.nominal_params, f.name)
        }
        if self.inertia_variation > 0.0 and {"body_mass", "wheel_mass"} & asked:
            raise ValueError(
                f"{where}: options['params'] cannot set body_mass or wheel_mass when "
                "inertia_variation > 0 (upkie's randomization resets every link mass)"
            )
        return params

    def _apply(self, params: UpkiePyBulletParams) -> None:
        """Put ``params`` into PyBullet (only what differs from what it holds)."""
        if params == self._applied:
            return
        pybullet, _ = import_pybullet()
        robot, c = self._servos_env.backend.robot_id, self.client
        nominal, dynamics = self.nominal_params, self._links["dynamics"]
        for group, name in (("body", "body_mass"), ("wheel", "wheel_mass")):
            if getattr(params, name) == getattr(self._applied, name):
                continue
            factor = getattr(params, name) / getattr(nominal, name)
            for j in self._links[group]:
                mass, inertia, _ = dynamics[j]
                if factor == 1.0:  # back to the URDF's values, exactly
                    new_mass, new_inertia = mass, inertia
                else:
                    new_mass, new_inertia = mass * factor, [i * factor for i in inertia]
                pybullet.changeDynamics(
                    robot, j, mass=new_mass, localInertiaDiagonal=new_inertia, physicsClientId=c
                )
        if params.wheel_friction != self._applied.wheel_friction:
            for j in self._links["tire"]:
                pybullet.changeDynamics(
                    robot, j, lateralFriction=params.wheel_friction, physicsClientId=c
                )
        if params.gravity != self._applied.gravity:
            pybullet.setGravity(0, 0, -params.gravity, physicsClientId=c)
        self._applied = params

    def sample_initial(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``(n, 4)`` initial states: pitch and pitch rate uniform in ``[-init_pitch,
        init_pitch]`` and ``[-init_pitch_rate, init_pitch_rate]``, ground position and velocity 0."""
        s = np.zeros((n, 4))
        for i in range(n):  # scalar draws, in the order the env has always made them
            s[i, 0] = rng.uniform(-self.init_pitch, self.init_pitch)
            s[i, 2] = rng.uniform(-self.init_pitch_rate, self.init_pitch_rate)
        return s

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from scipy.spatial.transform import Rotation
        from upkie.utils.robot_state import RobotState

        where = type(self).__name__
        options = _check_options(options, where)
        params = self._episode_params(options)
        if "state" in options:
            s = self._checker.check_state(options["state"], 1, where)[0]
            what = "options['state']"
        else:
            sampler = options.get("state_sampler") or self.sample_initial
            s = _sample(self._checker, sampler, self.np_random, 1, where)[0]
            what = "the state sampler's state"
        if s[1] != 0.0:
            raise ValueError(
                f"{where}: {what}[1] (ground position) must be 0: upkie's odometry restarts at "
                f"0 on reset, got {s[1]}"
            )
        self._apply(params)
        pitch, _, pitch_rate, velocity = s
        servos = self._servos_env
        base = np.array(
            [
                _AXLE_BELOW_BASE * np.sin(pitch),
                0.0,
                _TIRE_RADIUS + _AXLE_BELOW_BASE * np.cos(pitch) + 0.002,
            ]
        )
        servos.init_state = RobotState(
            orientation_base_in_world=Rotation.from_euler("y", pitch),
            position_base_in_world=base,
            angular_velocity_base_in_base=np.array([0.0, pitch_rate, 0.0]),
            linear_velocity_base_to_world_in_world=np.array([velocity, 0.0, 0.0]),
        )
        if self.inertia_variation > 0.0:
            backend = servos.backend
            backend._PyBulletBackend__rng = np.random.default_rng(  # seed upkie's generator
                self.np_random.integers(2**63)
            )
            with _bound(self.client):
                backend.randomize_inertias(self.inertia_variation)
        inner_seed = int(self.np_random.integers(2**31))
        with _bound(self.client):
            obs, _ = self._pendulum_env.reset(seed=inner_seed)
        return np.asarray(obs, dtype=np.float32), {"state": np.asarray(obs, dtype=np.float64)}

    def step(self, action):
        a = self._checker.check_action(action, None, "UpkiePyBulletEnv")
        with _bound(self.client):
            obs, _, terminated, truncated, _ = self._pendulum_env.step(a.astype(np.float32))
        state = np.asarray(obs, dtype=np.float64)
        reward = float(tip_reward(state[None])[0])
        return np.asarray(obs, dtype=np.float32), reward, bool(terminated), False, {"state": state}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from course_lib.viz.pybullet_camera import camera_image

        pybullet, _ = import_pybullet()
        robot = self._servos_env.backend.robot_id
        pos, _ = pybullet.getBasePositionAndOrientation(robot, physicsClientId=self.client)
        return camera_image(
            self.client, target=(pos[0], 0.0, 0.3), distance=1.4, yaw=0.0, pitch=-10.0
        )

    def close(self):
        if not self._closed:
            with _bound(self.client):
                self._pendulum_env.close()
            self._closed = True


class _ActionChecker(BatchedModel):
    """Reuses :class:`BatchedModel`'s input checks for the Box action and the 4-D state."""

    state_dim = 4

    def __init__(self, action_space):
        self.action_space = action_space
