"""Pinocchio models built in code: the cart-pole and the pendulum.

Conventions (both models): the world's z axis points up, gravity is ``(0, 0, -9.81)`` m/s^2, the
pole turns about the y axis and its angle is 0 when it stands **upright** (pi when it hangs down).
A positive angle tips the pole towards +x. Lengths in m, masses in kg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class CartPoleParams:
    """Physical constants of the cart-pole (SI units).

    Attributes:
        cart_mass: mass of the cart, kg.
        pole_mass: mass of the pole, kg (a uniform rod).
        pole_length: full length of the pole, m (its centre of mass is at half of it).
        gravity: magnitude of gravity, m/s^2.
    """

    cart_mass: float = 1.0
    pole_mass: float = 0.1
    pole_length: float = 1.0
    gravity: float = 9.81

    def __post_init__(self):
        for name in ("cart_mass", "pole_mass", "pole_length", "gravity"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"CartPoleParams.{name} must be a positive number, got {value}")

    @property
    def com_distance(self) -> float:
        """Distance from the pivot to the pole's centre of mass, m."""
        return 0.5 * self.pole_length

    @property
    def pole_inertia(self) -> float:
        """Moment of inertia of the rod about its centre of mass (y axis), kg m^2."""
        return self.pole_mass * self.pole_length**2 / 12.0


def _rod(mass: float, length: float) -> pin.Inertia:
    """Inertia of a thin uniform rod along +z from its joint (com at length / 2)."""
    com = np.array([0.0, 0.0, 0.5 * length])
    rotational = mass * length**2 / 12.0
    return pin.Inertia(mass, com, np.diag([rotational, rotational, 1e-9 * mass]))


def cartpole_model(params: CartPoleParams | None = None) -> pin.Model:
    """The cart-pole: a prismatic cart along x (joint 1) carrying a revolute pole about y (joint 2).

    Returns:
        a ``pin.Model`` with ``nq = nv = 2``; ``q = [cart position (m), pole angle (rad)]``.
    """
    p = params or CartPoleParams()
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -p.gravity])
    cart = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "cart")
    model.appendBodyToJoint(
        cart, pin.Inertia.FromBox(p.cart_mass, 0.3, 0.2, 0.1), pin.SE3.Identity()
    )
    pole = model.addJoint(cart, pin.JointModelRY(), pin.SE3.Identity(), "pole")
    model.appendBodyToJoint(pole, _rod(p.pole_mass, p.pole_length), pin.SE3.Identity())
    return model


def pendulum_model(mass: float = 1.0, length: float = 1.0, gravity: float = 9.81) -> pin.Model:
    """A rod pendulum on a fixed revolute joint about y: ``nq = nv = 1``, angle 0 upright."""
    if min(mass, length, gravity) <= 0:
        raise ValueError(
            f"pendulum_model: mass, length and gravity must be positive, got "
            f"{mass}, {length}, {gravity}"
        )
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    joint = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "pendulum")
    model.appendBodyToJoint(joint, _rod(mass, length), pin.SE3.Identity())
    return model
