"""Gauss-Newton on the control sequence, for the poster's loss (a sum of squares).

``L_T(u) = ||r(u)||^2`` with residuals ``r(u) = (q_T(u) - q_target, sqrt(alpha) u)``. With
``J = dq_T / du`` (shape ``(nv, d)``, ``d = T m``) the Gauss-Newton model of the loss is quadratic
and its minimizer solves

    (J^T J + alpha I + mu I) du = -(J^T e + alpha u),      e = q_T - q_target,

a ``d x d`` system whose matrix is the identity plus a rank-``nv`` term: the Woodbury identity
reduces it to an ``nv x nv`` solve. ``mu`` (Levenberg-Marquardt damping) grows when a step fails
to lower the loss and shrinks when it succeeds. ``J`` comes from a backward pass with ``nv``
costates at once (one per component of ``q_T``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.oc.tasks import TrajectoryTask


def terminal_jacobian(task: TrajectoryTask, u) -> tuple[np.ndarray, np.ndarray]:
    """``(q_T, dq_T/du)``: shapes ``(nv,)`` and ``(nv, T, m)``."""
    u = task._check(u)
    n = task.sim.nv
    q, v = task.q0.copy(), task.v0.copy()
    jacobians = []
    for u_t in u:
        q, v, fx, fu = task.sim.step_derivatives(q, v, u_t)
        jacobians.append((fx, fu))
    costates = np.hstack([np.eye(n), np.zeros((n, n))])  # d q_T / d x_T, (nv, 2 nv)
    jac = np.empty((n, *u.shape))
    for t in range(len(u) - 1, -1, -1):
        fx, fu = jacobians[t]
        jac[:, t] = costates @ fu
        costates = costates @ fx
    return q, jac


def gauss_newton_step(jac: np.ndarray, error: np.ndarray, u: np.ndarray, alpha: float, mu: float):
    """The damped Gauss-Newton step ``du`` (shape of ``u``); ``jac`` is ``(nv, d)`` flat."""
    c = alpha + mu
    g = jac.T @ error + alpha * u.ravel()
    # (c I + J^T J)^-1 g = (g - J^T (c I + J J^T)^-1 J g) / c   (Woodbury)
    inner = np.linalg.solve(c * np.eye(len(jac)) + jac @ jac.T, jac @ g)
    return -((g - jac.T @ inner) / c).reshape(u.shape)


@dataclass
class GaussNewtonResult:
    """Final controls and the loss before each iteration."""

    u: np.ndarray
    losses: np.ndarray


def gauss_newton(
    task: TrajectoryTask, u0, iterations: int = 20, mu: float = 1e-2, step=gauss_newton_step
):
    """Levenberg-Marquardt iterations on ``task``'s loss from ``u0``.

    ``step(jac, error, u, alpha, mu) -> du`` (default :func:`gauss_newton_step`) computes each
    damped step; a step that lowers the loss is taken and ``mu`` divided by 3, otherwise ``mu`` is
    multiplied by 10.
    """
    u = np.array(u0, dtype=float)
    losses = []
    loss = task.loss(u)
    for _ in range(iterations):
        losses.append(loss)
        q_final, jac = terminal_jacobian(task, u)
        du = step(jac.reshape(len(jac), -1), q_final - task.q_target, u, task.alpha, mu)
        trial = task.loss(u + du)
        if trial < loss:
            u, loss, mu = u + du, trial, mu / 3
        else:
            mu *= 10
    return GaussNewtonResult(u, np.array(losses))
