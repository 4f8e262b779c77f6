"""The cart-pole family: Gymnasium's CartPole-v1, a continuous-force variant, and dry friction.

State layout (= observation layout, as Gymnasium's CartPole-v1): ``[x, x_dot, theta, theta_dot]``
in m, m/s, rad, rad/s; theta = 0 is upright, positive clockwise (the pole leans toward +x).

All three share :func:`cartpole_step`, the explicit-Euler step of Gymnasium's CartPole-v1 (same
constants, same floating-point operations in the same order), so that ``course/CartPole-v1``
reproduces Gymnasium's observations bit for bit. Dry (Coulomb) friction enters as an extra force
on the cart, computed by :func:`coulomb_friction_force` at the velocity level (an implicit
time-stepping rule): it sticks the cart exactly while the applied force is below the static level.

Out-of-range actions (every ``course/`` env): an action outside the action space (``{0, 1}``, or
``[-1, 1]`` for the continuous variants), of the wrong shape or NaN raises ``ValueError``.
Parameters are validated (:class:`CartPoleParams`): a non-positive mass, length, force or time
step, a negative friction or a NaN raises one ``ValueError`` naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from course_lib.envs.batched import BatchedModel, ModelEnv, ModelVectorEnv, check_params


@dataclass
class CartPoleParams:
    """Physical constants of Gymnasium's CartPole-v1 (``length`` is half the pole's length).

    Any field may be a float or an array of shape ``(n,)`` (one value per env of a batch, as
    domain randomization sets them).
    """

    gravity: float = 9.8  # m/s^2
    masscart: float = 1.0  # kg
    masspole: float = 0.1  # kg
    length: float = 0.5  # m, half the pole length
    force_mag: float = 10.0  # N
    tau: float = 0.02  # s
    friction: float = 0.0  # Coulomb coefficient mu of the cart on the track (dry-friction variant)

    def __post_init__(self):
        check_params(
            self,
            "CartPoleParams",
            positive=("gravity", "masscart", "masspole", "length", "force_mag", "tau"),
            nonnegative=("friction",),
        )


def cartpole_accelerations(theta, theta_dot, force, p: CartPoleParams):
    """Cart and pole accelerations ``(xacc, thetaacc)`` (each like ``theta``) under a cart force.

    The equations and operation order are those of Gymnasium's CartPole-v1 (Florian's
    derivation, pole as a uniform rod).
    """
    total_mass = p.masspole + p.masscart
    polemass_length = p.masspole * p.length
    costheta = np.cos(theta)
    sintheta = np.sin(theta)
    temp = (force + polemass_length * np.square(theta_dot) * sintheta) / total_mass
    thetaacc = (p.gravity * sintheta - costheta * temp) / (
        p.length * (4.0 / 3.0 - p.masspole * np.square(costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    return xacc, thetaacc


def coulomb_friction_force(x_dot, theta, theta_dot, force, p: CartPoleParams):
    """Dry friction force on the cart in N, with stiction (scalars or arrays ``(n,)``).

    Velocity-level (Moreau) rule over one step: the friction force is the one that would stop the
    cart during the step, clipped to ``[-mu N, mu N]`` with ``N = (masscart + masspole) g`` (the
    pole's vertical reaction is neglected). Below the static level the cart sticks exactly; above
    it, the cart slides with kinetic friction ``mu N``; the velocity never overshoots zero.
    """
    total_mass = p.masspole + p.masscart
    xacc, _ = cartpole_accelerations(theta, theta_dot, force, p)
    v_free = x_dot + p.tau * xacc
    # dxacc/dforce: the inverse effective mass of the cart with the pole attached.
    cos2 = np.square(np.cos(theta))
    inv_mass = (4.0 / 3.0) / (total_mass * (4.0 / 3.0 - p.masspole * cos2 / total_mass))
    f_max = p.friction * total_mass * p.gravity
    return np.clip(-v_free / (p.tau * inv_mass), -f_max, f_max)


def cartpole_euler(x, x_dot, theta, theta_dot, force, p: CartPoleParams):
    """One explicit-Euler step of the cart-pole on scalars or arrays ``(n,)``; force in N.

    Returns the tuple ``(x, x_dot, theta, theta_dot)`` after ``p.tau`` seconds.
    """
    xacc, thetaacc = cartpole_accelerations(theta, theta_dot, force, p)
    return (
        x + p.tau * x_dot,
        x_dot + p.tau * xacc,
        theta + p.tau * theta_dot,
        theta_dot + p.tau * thetaacc,
    )


def cartpole_step(state: np.ndarray, force, p: CartPoleParams) -> np.ndarray:
    """:func:`cartpole_euler` on a batch: states ``(n, 4)`` -> ``(n, 4)``, force ``(n,)`` N."""
    columns = cartpole_euler(state[:, 0], state[:, 1], state[:, 2], state[:, 3], force, p)
    # (n, 4) view of a (4, n) array: each state variable stays contiguous for the next step.
    return np.stack(columns).T


class CartPoleModel(BatchedModel):
    """Gymnasium's CartPole-v1 as a batched model.

    Action: ``Discrete(2)``, 0 pushes left and 1 right with ``force_mag`` = 10 N.
    Observation = state ``[x, x_dot, theta, theta_dot]`` (float32).
    Reward 1 per step (including the terminating one). Terminates when ``|theta| > 12 deg`` or
    ``|x| > 2.4 m``; truncated after 500 steps. Initial state uniform in ``[-0.05, 0.05]^4``.
    Stepped again after termination (without reset), the single env returns reward 0 and warns
    once, as Gymnasium's CartPole-v1 does; the batched env autoresets instead (unchanged).
    """

    zero_reward_after_termination = True

    state_dim = 4
    name = "CartPole"
    max_episode_steps = 500
    theta_threshold = 12 * 2 * math.pi / 360
    x_threshold = 2.4

    def __init__(self, params: CartPoleParams | None = None):
        self.params = params or CartPoleParams()
        self.dt = self.params.tau
        high = np.array(
            [self.x_threshold * 2, np.inf, self.theta_threshold * 2, np.inf], dtype=np.float32
        )
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = self._make_action_space()

    def _make_action_space(self):
        return spaces.Discrete(2)

    def force(self, x_dot, theta, theta_dot, action):
        """Cart force in N from checked actions (0: -force_mag, 1: +force_mag); scalars or
        arrays ``(n,)``."""
        mag = self.params.force_mag
        if np.ndim(action) == 0:
            return mag if action == 1 else -mag
        if np.ndim(mag) == 0:
            return np.array([-mag, mag], dtype=np.float64).take(action)
        return np.where(action == 1, mag, -mag)

    def sample_initial(self, rng, n):
        # Drawn as (4, n) like Gymnasium's CartPoleVectorEnv, so the same seed gives the same states.
        return rng.uniform(low=-0.05, high=0.05, size=(4, n)).T

    def step(self, state, action):
        force = self.force(state[:, 1], state[:, 2], state[:, 3], action)
        return cartpole_step(state, force, self.params)

    def step_one(self, state, action):
        x, x_dot, theta, theta_dot = state  # numpy float64 scalars, as Gymnasium's CartPoleEnv
        force = self.force(x_dot, theta, theta_dot, action)
        return np.array(cartpole_euler(x, x_dot, theta, theta_dot, force, self.params))

    def terminated_one(self, state):
        x, theta = state[0], state[2]
        return bool(
            x < -self.x_threshold
            or x > self.x_threshold
            or theta < -self.theta_threshold
            or theta > self.theta_threshold
        )

    def reward_one(self, state, action, next_state, terminated):
        return 1.0

    def terminated(self, state):
        # |x| > t is x < -t or x > t (also for NaN: both False), with fewer array operations.
        return (np.abs(state[:, 0]) > self.x_threshold) | (
            np.abs(state[:, 2]) > self.theta_threshold
        )

    def reward(self, state, action, next_state, terminated):
        return np.ones(len(next_state), dtype=np.float32)

    def render_state(self, state):
        from course_lib.viz.render import render_cartpole

        return render_cartpole(state, self.x_threshold, 2 * float(np.mean(self.params.length)))


class CartPoleContinuousModel(CartPoleModel):
    """Cart-pole with a continuous force: action ``a`` in ``[-1, 1]``, force ``force_mag * a`` N.

    Same state, reward, termination and truncation as :class:`CartPoleModel`.
    """

    name = "CartPoleContinuous"

    def _make_action_space(self):
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def force(self, x_dot, theta, theta_dot, action):
        return self.params.force_mag * action[..., 0]


class CartPoleDryFrictionModel(CartPoleContinuousModel):
    """Continuous cart-pole with Coulomb friction (with stiction) between cart and track.

    Friction coefficient ``mu = params.friction`` (default 0.2, i.e. a static friction force of
    ``mu (m_c + m_p) g`` = 2.16 N): while ``|force| < mu (m_c + m_p) g`` a cart at rest stays at
    rest. The poster's non-smooth system: the final state is a non-differentiable function of the
    controls. At ``friction = 0`` it equals :class:`CartPoleContinuousModel` exactly.
    """

    name = "CartPoleDryFriction"

    def __init__(self, params: CartPoleParams | None = None, friction: float | None = None):
        """``friction`` (mu) overrides ``params.friction``; default 0.2 without ``params``."""
        if params is None:
            params = CartPoleParams(friction=0.2 if friction is None else friction)
        elif friction is not None:
            params = dataclasses.replace(params, friction=friction)
        if np.any(np.asarray(params.friction) < 0):
            raise ValueError(f"CartPoleDryFriction: friction must be >= 0, got {params.friction}")
        super().__init__(params)

    def force(self, x_dot, theta, theta_dot, action):
        applied = self.params.force_mag * action[..., 0]
        return applied + coulomb_friction_force(x_dot, theta, theta_dot, applied, self.params)


class CartPoleEnv(ModelEnv):
    """``course/CartPole-v1``: Gymnasium's CartPole-v1, bit for bit (see :class:`CartPoleModel`).

    ## Action Space

    ``Discrete(2)``: 0 pushes the cart left, 1 right, with ``force_mag`` = 10 N.

    ## Observation Space

    ``Box(4,)`` float32, the state ``[x, x_dot, theta, theta_dot]`` (m, m/s, rad, rad/s); theta = 0
    upright, positive clockwise.

    ## Rewards

    1 per step, the terminating one included; 0 (with a warning) if stepped after termination.

    ## Starting State

    Every state variable uniform in ``[-0.05, 0.05]`` (``reset(options={"state": ...})`` or
    ``"state_sampler"`` to choose).

    ## Episode End

    Terminated when ``|theta| > 12`` deg or ``|x| > 2.4`` m; truncated after 500 steps
    (``max_episode_steps``, ``gym.make``'s TimeLimit or the batched env's own counter).

    ## Arguments

    ``gym.make("course/CartPole-v1", **params)``: any field of :class:`CartPoleParams`
    (``gravity``, ``masscart``, ``masspole``, ``length``, ``force_mag``, ``tau``);
    ``render_mode="rgb_array"``. ``gym.make_vec(..., num_envs=N)`` gives the batched numpy env.

    ## Version History

    * v1 (2026-12-12): initial version, Gymnasium's ``CartPole-v1`` bit for bit (same constants,
      same floating-point operations) on single and batched envs.
    * 2026-12-15: per-episode ``params``, ``param_sampler``,
      ``state`` and ``state_sampler`` reset options, ``info["state"]``, validated parameters; an
      out-of-range, wrongly shaped or NaN action raises ``ValueError``.
    * 2026-12-23 (same id): reward 0 and Gymnasium's warning when stepped after termination
      without a reset (it was 1), as Gymnasium's ``CartPole-v1``.
    """

    def __init__(self, render_mode: str | None = None, **params):
        super().__init__(CartPoleModel(CartPoleParams(**params)), render_mode=render_mode)


class CartPoleVectorEnv(ModelVectorEnv):
    """Batched ``course/CartPole-v1`` (``gym.make_vec("course/CartPole-v1", num_envs=N)``)."""

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, **params):
        super().__init__(
            CartPoleModel(CartPoleParams(**params)), num_envs, max_episode_steps, render_mode
        )


class CartPoleContinuousEnv(ModelEnv):
    """``course/CartPoleContinuous-v0`` (see :class:`CartPoleContinuousModel`).

    ## Action Space

    ``Box(-1, 1, (1,))`` float32: the cart force is ``force_mag * a`` N (``force_mag`` = 10 N).

    ## Observation Space

    As ``course/CartPole-v1``: ``Box(4,)`` float32, ``[x, x_dot, theta, theta_dot]``.

    ## Rewards

    As ``course/CartPole-v1``: 1 per step; 0 (with a warning) if stepped after termination.

    ## Starting State

    As ``course/CartPole-v1``: uniform in ``[-0.05, 0.05]^4``.

    ## Episode End

    As ``course/CartPole-v1``: ``|theta| > 12`` deg or ``|x| > 2.4`` m; truncated after 500 steps.

    ## Arguments

    Any field of :class:`CartPoleParams`; ``render_mode="rgb_array"``; ``gym.make_vec`` batches.

    ## Version History

    * v0 (2026-12-12): initial version (``course/CartPole-v1``'s dynamics with a continuous force).
    * 2026-12-15: the environment contract's reset options
      and ``info["state"]``; an out-of-range, wrongly shaped or NaN action raises ``ValueError``.
    * 2026-12-23 (same id): reward 0 and a warning when stepped after termination (it was 1).
    """

    def __init__(self, render_mode: str | None = None, **params):
        super().__init__(CartPoleContinuousModel(CartPoleParams(**params)), render_mode)


class CartPoleContinuousVectorEnv(ModelVectorEnv):
    """Batched ``course/CartPoleContinuous-v0``."""

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, **params):
        super().__init__(
            CartPoleContinuousModel(CartPoleParams(**params)),
            num_envs,
            max_episode_steps,
            render_mode,
        )


class CartPoleDryFrictionEnv(ModelEnv):
    """``course/CartPoleDryFriction-v0`` (see :class:`CartPoleDryFrictionModel`).

    ## Action Space

    ``Box(-1, 1, (1,))`` float32: applied cart force ``force_mag * a`` N, before dry friction.

    ## Observation Space

    As ``course/CartPole-v1``: ``Box(4,)`` float32, ``[x, x_dot, theta, theta_dot]``.

    ## Rewards

    As ``course/CartPole-v1``: 1 per step; 0 (with a warning) if stepped after termination.

    ## Starting State

    As ``course/CartPole-v1``: uniform in ``[-0.05, 0.05]^4``.

    ## Episode End

    As ``course/CartPole-v1``: ``|theta| > 12`` deg or ``|x| > 2.4`` m; truncated after 500 steps.

    ## Arguments

    ``friction``: the Coulomb coefficient mu of the cart on the track (default 0.2, a static
    friction force of 2.16 N; 0 gives ``course/CartPoleContinuous-v0`` exactly); any other field of
    :class:`CartPoleParams`; ``render_mode="rgb_array"``; ``gym.make_vec`` batches.

    ## Version History

    * v0 (2026-12-12): initial version (velocity-level Coulomb friction with stiction).
    * 2026-12-15: the environment contract's reset options
      and ``info["state"]``; an out-of-range, wrongly shaped or NaN action raises ``ValueError``.
    * 2026-12-23 (same id): reward 0 and a warning when stepped after termination (it was 1).
    """

    def __init__(self, render_mode: str | None = None, friction: float = 0.2, **params):
        model = CartPoleDryFrictionModel(CartPoleParams(friction=friction, **params))
        super().__init__(model, render_mode)


class CartPoleDryFrictionVectorEnv(ModelVectorEnv):
    """Batched ``course/CartPoleDryFriction-v0``."""

    def __init__(
        self, num_envs=1, max_episode_steps=None, render_mode=None, friction=0.2, **params
    ):
        model = CartPoleDryFrictionModel(CartPoleParams(friction=friction, **params))
        super().__init__(model, num_envs, max_episode_steps, render_mode)
