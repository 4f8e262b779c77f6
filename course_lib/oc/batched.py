"""The same cart-pole step in closed form, batched over samples with numpy.

Zero-order smoothing needs many rollouts and no derivatives; a Python loop over Pinocchio calls
per sample would dominate its cost. This module writes the cart-pole's mass matrix and bias in
closed form (Lagrange), with the same semi-implicit Euler step and implicit Coulomb friction as
:class:`course_lib.oc.simulator.Simulator`; a test checks that both agree.

With ``h`` the pivot-to-com distance, ``I`` the pole's inertia about its com (y axis):

    M(q) = [[M_c + m, m h cos th], [m h cos th, I + m h^2]]
    b(q, v) = [-m h sin(th) th_dot^2, -m g h sin th]         M(q) a = tau - b(q, v)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.oc.models import CartPoleParams


@dataclass(frozen=True)
class BatchedCartPole:
    """Cart-pole dynamics on a batch of states; force on the cart only.

    Attributes:
        params: physical constants (the same as for :func:`course_lib.oc.models.cartpole_model`).
        dt: time step, s.
        friction: Coulomb friction force magnitude on the cart, N.
    """

    params: CartPoleParams
    dt: float = 0.02
    friction: float = 0.0

    def step(self, q, v, force):
        """One step for ``N`` states: ``q, v`` of shape ``(N, 2)``, ``force`` ``(N,)`` in N."""
        p = self.params
        m, h, g = p.pole_mass, p.com_distance, p.gravity
        m11 = p.cart_mass + m
        m22 = p.pole_inertia + m * h**2
        sin, cos = np.sin(q[:, 1]), np.cos(q[:, 1])
        m12 = m * h * cos
        det = m11 * m22 - m12**2
        rhs_x = force + m * h * sin * v[:, 1] ** 2
        rhs_th = m * g * h * sin
        inv_xx, inv_xt, inv_tt = m22 / det, -m12 / det, m11 / det
        if self.friction > 0:
            v_free = v[:, 0] + self.dt * (inv_xx * rhs_x + inv_xt * rhs_th)
            f_stop = -v_free / (self.dt * inv_xx)
            stick = np.abs(f_stop) <= self.friction
            rhs_x = rhs_x + np.where(stick, f_stop, np.sign(f_stop) * self.friction)
        else:
            stick = np.zeros(len(q), dtype=bool)
        a_x = inv_xx * rhs_x + inv_xt * rhs_th
        a_th = inv_xt * rhs_x + inv_tt * rhs_th
        v_next = v + self.dt * np.stack([a_x, a_th], axis=1)
        v_next[:, 0] = np.where(stick, 0.0, v_next[:, 0])
        return q + self.dt * v_next, v_next

    def final_positions(self, q0, v0, forces) -> np.ndarray:
        """``q_T`` of ``N`` rollouts from ``(q0, v0)`` (each ``(2,)``): ``forces`` ``(N, T)`` -> ``(N, 2)``."""
        forces = np.asarray(forces, dtype=float)
        if forces.ndim != 2:
            raise ValueError(f"forces must have shape (N, T), got {forces.shape}")
        n = len(forces)
        q = np.tile(np.asarray(q0, float), (n, 1))
        v = np.tile(np.asarray(v0, float), (n, 1))
        for t in range(forces.shape[1]):
            q, v = self.step(q, v, forces[:, t])
        return q
