"""Trajectory-optimization tasks: a simulator, a start, a target and the loss weight.

A :class:`TrajectoryTask` exposes what optimizers and smoothing estimators need, over the control
sequence ``u`` of shape ``(T, m)`` (forces in N):

- ``loss(u)`` and ``loss_and_grad(u)`` (exact, Pinocchio + adjoint);
- ``batch_loss(U)`` for ``U`` of shape ``(N, T, m)`` -> ``(N,)``: batched numpy rollouts when the
  system is the cart-pole, a loop over Pinocchio rollouts otherwise; ``batch_grad(U)`` -> ``(N, T, m)``,
  a loop of adjoint passes.

The dry-friction cart-pole (:func:`dry_friction_cartpole`) starts at rest with the pole hanging
(angle pi) and must bring the cart 1 m to the right in ``T * dt = 1`` s with the pole hanging again.
Its Coulomb force (``mu (m_c + m_p) g``, about 3.2 N) exceeds what a small control can overcome,
so from ``u = 0`` the cart sticks and the exact gradient is exactly zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.oc.adjoint import loss_and_gradient, trajectory_loss
from course_lib.oc.batched import BatchedCartPole
from course_lib.oc.models import CartPoleParams, cartpole_model, pendulum_model
from course_lib.oc.simulator import Simulator


@dataclass
class TrajectoryTask:
    """Minimize ``||q_T(u) - q_target||^2 + alpha ||u||^2`` over ``u`` of shape ``(horizon, m)``.

    Attributes:
        sim: the differentiable Pinocchio simulator.
        q0, v0: initial state, shapes ``(nv,)``.
        q_target: target configuration, shape ``(nv,)``.
        horizon: number of steps ``T``.
        alpha: control regularization weight, 1 / N^2.
        batched: optional closed-form batched dynamics of the same system (cart-pole only).
    """

    sim: Simulator
    q0: np.ndarray
    v0: np.ndarray
    q_target: np.ndarray
    horizon: int
    alpha: float = 1e-5
    batched: BatchedCartPole | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(T, m)`` of a control sequence."""
        return (self.horizon, self.sim.nu)

    @property
    def dim(self) -> int:
        """Number of decision variables ``d = T m``."""
        return self.horizon * self.sim.nu

    def zeros(self) -> np.ndarray:
        """The control sequence ``u = 0``, shape ``(T, m)``."""
        return np.zeros(self.shape)

    def _check(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.shape != self.shape:
            raise ValueError(f"controls must have shape {self.shape}, got {u.shape}")
        return u

    def loss(self, u) -> float:
        """``L_T(u)`` (float)."""
        return trajectory_loss(
            self.sim, self.q0, self.v0, self._check(u), self.q_target, self.alpha
        )

    def loss_and_grad(self, u) -> tuple[float, np.ndarray]:
        """``(L_T(u), dL_T/du)``, the gradient of shape ``(T, m)``, by the adjoint pass."""
        u = self._check(u)
        return loss_and_gradient(self.sim, self.q0, self.v0, u, self.q_target, self.alpha)

    def grad(self, u) -> np.ndarray:
        """``dL_T/du``, shape ``(T, m)``."""
        return self.loss_and_grad(u)[1]

    def batch_loss(self, controls) -> np.ndarray:
        """Losses of ``N`` control sequences: ``controls`` ``(N, T, m)`` -> ``(N,)``."""
        controls = np.asarray(controls, dtype=float)
        if controls.ndim != 3 or controls.shape[1:] != self.shape:
            raise ValueError(
                f"batch_loss expects shape (N, {self.shape[0]}, {self.shape[1]}), "
                f"got {controls.shape}"
            )
        if self.batched is not None:
            q_final = self.batched.final_positions(self.q0, self.v0, controls[:, :, 0])
        else:
            q_final = np.stack([self.sim.rollout(self.q0, self.v0, u)[0][-1] for u in controls])
        error = q_final - self.q_target
        return np.sum(error**2, axis=1) + self.alpha * np.sum(controls**2, axis=(1, 2))

    def batch_grad(self, controls) -> np.ndarray:
        """Exact gradients of ``N`` control sequences: ``(N, T, m) -> (N, T, m)`` (a loop of
        adjoint passes), the ``grad_fn`` of first-order smoothing on :meth:`batch_loss`."""
        return np.stack([self.grad(u) for u in np.asarray(controls, dtype=float)])

    def flat_batch_loss(self, points) -> np.ndarray:
        """:meth:`batch_loss` on flattened controls: ``(N, T m) -> (N,)``."""
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != self.dim:
            raise ValueError(f"expected points of shape (N, {self.dim}), got {points.shape}")
        return self.batch_loss(points.reshape(len(points), *self.shape))

    def flat_batch_grad(self, points) -> np.ndarray:
        """Exact gradients of flattened controls, ``(N, T m) -> (N, T m)`` (a loop of adjoint passes)."""
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != self.dim:
            raise ValueError(f"expected points of shape (N, {self.dim}), got {points.shape}")
        return self.batch_grad(points.reshape(len(points), *self.shape)).reshape(len(points), -1)

    def final_state(self, u) -> tuple[np.ndarray, np.ndarray]:
        """``(q_T, v_T)`` of the rollout of ``u``."""
        qs, vs = self.sim.rollout(self.q0, self.v0, self._check(u))
        return qs[-1], vs[-1]


def cartpole_task(
    *,
    friction_coefficient: float = 0.0,
    horizon: int = 50,
    dt: float = 0.02,
    q0=(0.0, np.pi),
    q_target=(1.0, np.pi),
    alpha: float = 1e-5,
    params: CartPoleParams | None = None,
) -> TrajectoryTask:
    """A cart-pole task; ``friction_coefficient`` mu gives a Coulomb force mu (m_c + m_p) g on the cart."""
    if friction_coefficient < 0:
        raise ValueError(f"friction_coefficient must be >= 0, got {friction_coefficient}")
    if horizon < 1:
        raise ValueError(f"horizon must be a positive number of steps, got {horizon}")
    params = params or CartPoleParams()
    friction = friction_coefficient * (params.cart_mass + params.pole_mass) * params.gravity
    sim = Simulator(cartpole_model(params), dt=dt, friction=friction, friction_joint=0)
    return TrajectoryTask(
        sim=sim,
        q0=np.array(q0, dtype=float),
        v0=np.zeros(2),
        q_target=np.array(q_target, dtype=float),
        horizon=horizon,
        alpha=alpha,
        batched=BatchedCartPole(params, dt=dt, friction=friction),
    )


def dry_friction_cartpole(horizon: int = 50, friction_coefficient: float = 0.3) -> TrajectoryTask:
    """The non-smooth task: move the cart from 0 to 1 m in 1 s against dry friction (mu = 0.3)."""
    return cartpole_task(friction_coefficient=friction_coefficient, horizon=horizon)


def smooth_cartpole(horizon: int = 50) -> TrajectoryTask:
    """The same task without friction: a smooth problem where plain gradient descent works."""
    return cartpole_task(friction_coefficient=0.0, horizon=horizon)


def swing_up_cartpole(horizon: int = 100, alpha: float = 1e-4) -> TrajectoryTask:
    """Swing the pole from hanging (pi) to upright (0) with the cart back at 0, in ``horizon * 0.02`` s."""
    return cartpole_task(horizon=horizon, q0=(0.0, np.pi), q_target=(0.0, 0.0), alpha=alpha)


def pendulum_task(horizon: int = 50, dt: float = 0.02, alpha: float = 1e-3) -> TrajectoryTask:
    """Torque-driven rod pendulum, from hanging (pi) to upright (0)."""
    sim = Simulator(pendulum_model(), dt=dt)
    return TrajectoryTask(sim, np.array([np.pi]), np.zeros(1), np.zeros(1), horizon, alpha)
