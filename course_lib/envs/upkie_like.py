"""``course/UpkieLike-v0``: a wheeled inverted pendulum with Upkie's physical constants.

State layout = observation layout (Upkie's pendulum env): ``[pitch, ground_position, pitch_rate,
ground_velocity]`` in rad, m, rad/s, m/s. Pitch is the body's lean from the vertical, positive
forward (toward +p). Ground position and velocity are wheel odometry, as on Upkie: the wheel
angle *relative to the leg* times the wheel radius (the contact point itself moves at
``ground_velocity + r * pitch_rate``).

Model (a planar wheeled inverted pendulum, Lagrangian of wheel + body, rolling without slipping):

- body: a point mass ``M`` at ``leg_length`` from the wheel axle; wheels: mass ``m_w``, axial
  inertia ``I_w``, radius ``r``;
- the motor torque ``tau`` acts between leg and wheels, so the body feels ``-tau``; the wheel
  velocity servo is Upkie's (moteus-like) damping law ``tau = k_d (v* - v) / r``, saturated at the
  wheels' effort limit: with the body held still it is a first-order lag of time constant
  ``actuator_time_constant = A r^2 / k_d`` (``A = M + m_w + I_w / r^2``) from the commanded to the
  actual ground velocity;
- a lumped ground damping ``-ground_damping * (contact velocity)`` on the robot (see below).

Where the numbers come from (parsed from ``upkie_description``'s URDF by :func:`upkie_constants`):
``M`` = sum of all link masses (5.339 kg) minus the wheel assemblies (the links below the
``*_wheel`` joints, 2 x 0.185 kg); ``I_w`` = sum of those links' axial inertias (``izz``);
the effort limit is the ``*_wheel`` joints' ``effort`` (2 x 1.7 N m); ``k_d`` = 1 N m s/rad per wheel
is the PyBullet backend's default ``torque_control_kd``. ``leg_length`` = 0.58 m is the length
Upkie's MPC balancer and PPO reward use. Wheel radius: 0.05 m, the URDF tire (the value
``upkie.model`` parses and the PyBullet simulation rolls on), rather than the 0.06 m of Upkie's C++
controllers: ``course/UpkiePyBullet-v0`` is the robot we transfer to, so we match its geometry.

Why the ground damping: for any rigid wheel-body model driven through a velocity servo, a
controller ``v* = K pitch`` leaves a slow unstable mode whatever ``K`` (the determinant of the
linearized dynamics does not depend on ``K``: a pure velocity command cannot hold a lean). The
PyBullet Upkie, with its compliant legs and soft tire contacts, is nevertheless balanced by the
slides' ``action = 10 * pitch``. A ground-fixed damping of 100 N s/m is the simplest term that
gives the model the same behaviour (it makes the steady lean depend on the commanded velocity);
set ``ground_damping=0`` to study the ideal rigid model. Integration: 4 semi-implicit Euler
substeps per 5 ms control step, the stiff servo term treated implicitly.

Reward (slides): ``exp(-(p_tip / sigma)^2)`` with ``p_tip = p + leg_length * sin(pitch)`` and
``sigma = 0.05`` m. Terminates when ``|pitch| > 1.0`` rad (Upkie's ``fall_pitch``); truncated at
2000 steps (10 s at 200 Hz). Action: commanded ground velocity in ``[-3, 3]`` m/s (Upkie's
``max_ground_velocity``); an action outside it, of the wrong shape or NaN raises ``ValueError``
(the policy of every ``course/`` env; nothing is clipped silently). Initial state: pitch and pitch rate uniform in ``[-0.05, 0.05]``
(``init_pitch``, ``init_pitch_rate``), position and velocity 0.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from course_lib.envs.batched import BatchedModel, ModelEnv, ModelVectorEnv, check_params

FALL_PITCH = 1.0  # rad, upkie's UpkiePendulum default
MAX_GROUND_VELOCITY = 3.0  # m/s, upkie's UpkiePendulum default
FREQUENCY = 200.0  # Hz
LEG_LENGTH = 0.58  # m, Upkie's MPC balancer and PPO reward
WHEEL_RADIUS = 0.05  # m, URDF tire
REWARD_SIGMA = 0.05  # m


@functools.lru_cache(maxsize=1)
def upkie_constants() -> dict:
    """Masses and inertias parsed from the ``upkie_description`` URDF.

    Returns:
        dict with ``total_mass`` (kg), ``wheel_mass`` (both wheel assemblies, kg),
        ``wheel_inertia`` (both, axial, kg m^2), ``wheel_radius`` (tire, m), ``wheel_effort``
        (per wheel, N m), ``body_mass`` (kg).
    """
    import upkie_description

    root = ET.parse(upkie_description.URDF_PATH).getroot()
    mass = {}
    izz = {}
    for link in root.findall("link"):
        m = link.find("inertial/mass")
        if m is not None:
            mass[link.get("name")] = float(m.get("value"))
            izz[link.get("name")] = float(link.find("inertial/inertia").get("izz"))
    children: dict[str, list[str]] = {}
    wheel_joints = []
    for joint in root.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(
            joint.find("child").get("link")
        )
        if joint.get("name") in ("left_wheel", "right_wheel"):
            wheel_joints.append(joint)

    def below(link):
        return [link] + [d for c in children.get(link, []) for d in below(c)]

    wheel_links = [d for j in wheel_joints for d in below(j.find("child").get("link"))]
    tire = root.find("link[@name='left_wheel_tire']/collision/geometry/cylinder")
    total = sum(mass.values())
    wheel_mass = sum(mass.get(k, 0.0) for k in wheel_links)
    return {
        "total_mass": total,
        "wheel_mass": wheel_mass,
        "wheel_inertia": sum(izz.get(k, 0.0) for k in wheel_links),
        "wheel_radius": float(tire.get("radius")),
        "wheel_effort": float(wheel_joints[0].find("limit").get("effort")),
        "body_mass": total - wheel_mass,
    }


@dataclass
class UpkieParams:
    """Parameters of the Upkie-like model (floats, or arrays ``(n,)`` for one value per env)."""

    body_mass: float = 4.970  # kg (URDF, see module docstring)
    wheel_mass: float = 0.369  # kg, both wheels
    wheel_inertia: float = 3.45e-4  # kg m^2, both wheels, axial
    wheel_radius: float = WHEEL_RADIUS  # m
    leg_length: float = LEG_LENGTH  # m
    max_torque: float = 3.4  # N m, both wheels
    actuator_time_constant: float | None = None  # s; None: from k_d = 1 N m s/rad per wheel
    ground_damping: float = 100.0  # N s/m
    gravity: float = 9.81  # m/s^2
    dt: float = 1.0 / FREQUENCY  # s
    substeps: int = 4

    def __post_init__(self):
        check_params(
            self,
            "UpkieParams",
            positive=(
                "body_mass",
                "wheel_mass",
                "wheel_radius",
                "leg_length",
                "max_torque",
                "actuator_time_constant",
                "gravity",
                "dt",
                "substeps",
            ),
            nonnegative=("wheel_inertia", "ground_damping"),
        )

    def nominal_actuator_time_constant(self):
        """The actuator time constant in s, also when the field is None (from ``k_d``)."""
        if self.actuator_time_constant is not None:
            return self.actuator_time_constant
        return self.translational_mass() * self.wheel_radius**2 / self.servo_gain()

    @classmethod
    def from_urdf(cls, **overrides) -> UpkieParams:
        """Parameters with the masses, inertia and effort limit parsed from the URDF."""
        c = upkie_constants()
        values = dict(
            body_mass=c["body_mass"],
            wheel_mass=c["wheel_mass"],
            wheel_inertia=c["wheel_inertia"],
            wheel_radius=c["wheel_radius"],
            max_torque=2 * c["wheel_effort"],
        )
        values.update(overrides)
        return cls(**values)

    def translational_mass(self):
        """``A = M + m_w + I_w / r^2`` in kg."""
        return self.body_mass + self.wheel_mass + self.wheel_inertia / self.wheel_radius**2

    def servo_gain(self):
        """Total wheel damping gain ``k_d`` in N m s/rad."""
        if self.actuator_time_constant is None:
            return 2.0  # 1 N m s/rad per wheel, upkie's PyBullet torque_control_kd
        return self.translational_mass() * self.wheel_radius**2 / self.actuator_time_constant


def upkie_substeps(theta, pos, dtheta, vel, v_cmd, p: UpkieParams):
    """One control step on scalars or arrays ``(n,)``: pitch (rad), ground position (m), pitch
    rate (rad/s), ground velocity (m/s) and commanded ground velocity (m/s); returns the tuple
    of the four state variables ``p.dt`` seconds later."""
    r, l, M = p.wheel_radius, p.leg_length, p.body_mass
    A = p.translational_mass()
    J = M * l * l
    kd_r = p.servo_gain() / r  # torque per (m/s) of velocity error
    h = p.dt / p.substeps
    for _ in range(p.substeps):
        s, c = np.sin(theta), M * l * np.cos(theta)
        det = A * J - c * c
        e1 = M * l * s * dtheta * dtheta - p.ground_damping * (vel + r * dtheta)
        e2 = M * p.gravity * l * s
        # accelerations are affine in the motor torque: acc = acc0 + acc1 * tau
        pdd0, pdd1 = (J * e1 - c * e2) / det, (J / r + c) / det
        tdd0, tdd1 = (A * e2 - c * e1) / det, (-A - c / r) / det
        vd0, vd1 = pdd0 - r * tdd0, pdd1 - r * tdd1
        tau = kd_r * (v_cmd - vel - h * vd0) / (1.0 + kd_r * h * vd1)  # implicit servo
        tau = np.clip(tau, -p.max_torque, p.max_torque)
        dtheta = dtheta + h * (tdd0 + tdd1 * tau)
        vel = vel + h * (vd0 + vd1 * tau)
        theta = theta + h * dtheta
        pos = pos + h * vel
    return theta, pos, dtheta, vel


def upkie_step(state: np.ndarray, v_cmd: np.ndarray, p: UpkieParams) -> np.ndarray:
    """:func:`upkie_substeps` on a batch: states ``(n, 4)``, commands ``(n,)`` in m/s."""
    columns = upkie_substeps(state[:, 0], state[:, 1], state[:, 2], state[:, 3], v_cmd, p)
    return np.stack(columns).T  # (n, 4) view, contiguous per variable


class UpkieLikeModel(BatchedModel):
    """The Upkie-like balancer as a batched model (documented in the module docstring)."""

    state_dim = 4
    name = "UpkieLike"
    max_episode_steps = 2000

    def __init__(
        self,
        params: UpkieParams | None = None,
        init_pitch: float = 0.05,
        init_pitch_rate: float = 0.05,
        reward_sigma: float = REWARD_SIGMA,
        fall_pitch: float = FALL_PITCH,
    ):
        self.params = params or UpkieParams.from_urdf()
        self.dt = self.params.dt
        self.init_pitch = init_pitch
        self.init_pitch_rate = init_pitch_rate
        self.reward_sigma = reward_sigma
        self.fall_pitch = fall_pitch
        high = np.array([np.pi, np.inf, np.inf, np.inf], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(
            -MAX_GROUND_VELOCITY, MAX_GROUND_VELOCITY, shape=(1,), dtype=np.float32
        )

    def sample_initial(self, rng, n):
        state = np.zeros((n, 4))
        state[:, 0] = rng.uniform(-self.init_pitch, self.init_pitch, size=n)
        state[:, 2] = rng.uniform(-self.init_pitch_rate, self.init_pitch_rate, size=n)
        return state

    def step(self, state, action):
        return upkie_step(state, action[:, 0], self.params)

    def step_one(self, state, action):
        return np.array(upkie_substeps(*state, action[0], self.params))

    def terminated_one(self, state):
        return bool(abs(state[0]) > self.fall_pitch)

    def terminated(self, state):
        return np.abs(state[:, 0]) > self.fall_pitch

    def reward(self, state, action, next_state, terminated):
        return tip_reward(next_state, self.params.leg_length, self.reward_sigma)

    def render_state(self, state):
        from course_lib.viz.render import render_wheeled_pendulum

        return render_wheeled_pendulum(
            state, float(np.mean(self.params.leg_length)), float(np.mean(self.params.wheel_radius))
        )


def tip_position(obs: np.ndarray, leg_length: float = LEG_LENGTH) -> np.ndarray:
    """Ground position of the tip of the leg, ``p + l sin(pitch)`` in m; obs ``(n, 4)`` -> ``(n,)``."""
    return obs[:, 1] + leg_length * np.sin(obs[:, 0])


def tip_reward(obs: np.ndarray, leg_length: float = LEG_LENGTH, sigma: float = REWARD_SIGMA):
    """Slides' reward ``exp(-(p_tip / sigma)^2)``, ``p_tip`` the :func:`tip_position`; obs
    ``(n, 4)`` -> ``(n,)``. The course's one tip reward: the env's, and behind
    :func:`course_lib.robots.rewards.tip_reward` (which checks its input first)."""
    return np.exp(-np.square(tip_position(obs, leg_length) / sigma))


class UpkieLikeEnv(ModelEnv):
    """``course/UpkieLike-v0`` (see the module docstring).

    ## Action Space

    ``Box(-3, 3, (1,))`` float32: the commanded ground velocity in m/s (Upkie's
    ``max_ground_velocity``); outside it, wrongly shaped or NaN raises ``ValueError``.

    ## Observation Space

    ``Box(4,)`` float32, the state ``[pitch, ground_position, pitch_rate, ground_velocity]`` (rad,
    m, rad/s, m/s), Upkie's pendulum observation.

    ## Rewards

    :func:`tip_reward`, ``exp(-(p_tip / sigma)^2)`` with ``p_tip = p + leg_length sin(pitch)`` and
    ``sigma = reward_sigma`` = 0.05 m: 1 when the leg's tip stands above the start.

    ## Starting State

    Pitch and pitch rate uniform in ``[-init_pitch, init_pitch]`` and ``[-init_pitch_rate,
    init_pitch_rate]`` (0.05 rad, 0.05 rad/s); ground position and velocity 0.

    ## Episode End

    Terminated when ``|pitch| > fall_pitch`` (1 rad, Upkie's fall detection); truncated after
    2000 steps (10 s at 200 Hz).

    ## Arguments

    Keyword arguments go to :class:`UpkieParams` (``leg_length``, ``wheel_radius``,
    ``body_mass``, ``actuator_time_constant``, ``ground_damping``, ...) or to the model
    (``init_pitch``, ``init_pitch_rate``, ``reward_sigma``, ``fall_pitch``);
    ``render_mode="rgb_array"``; ``gym.make_vec(..., num_envs=N)`` gives the batched numpy env.

    ## Version History

    * v0 (2026-12-12): initial version (constants from ``upkie_description``'s URDF, ground
      damping, 4 semi-implicit substeps per 5 ms step).
    * 2026-12-15: the environment contract's reset options,
      ``info["state"]``, ``dt`` from the model; an out-of-range, wrongly shaped or NaN action
      raises ``ValueError``.
    """

    def __init__(self, render_mode: str | None = None, **kwargs):
        super().__init__(_make_model(kwargs), render_mode)


class UpkieLikeVectorEnv(ModelVectorEnv):
    """Batched ``course/UpkieLike-v0``."""

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, **kwargs):
        super().__init__(_make_model(kwargs), num_envs, max_episode_steps, render_mode)


_MODEL_KEYS = ("init_pitch", "init_pitch_rate", "reward_sigma", "fall_pitch")


def _make_model(kwargs: dict) -> UpkieLikeModel:
    model_kwargs = {k: kwargs.pop(k) for k in _MODEL_KEYS if k in kwargs}
    return UpkieLikeModel(UpkieParams.from_urdf(**kwargs), **model_kwargs)
