"""A differentiable simulator on Pinocchio: semi-implicit Euler on ``pin.aba``, with dry friction.

One step from ``x = (q, v)`` under the control ``u`` (shape ``(m,)``, generalized forces through
the actuation matrix ``B``, shape ``(nv, m)``):

    v' = v + dt * aba(q, v, B u + e_c f)        q' = q + dt * v'

where ``f`` is the Coulomb friction force on the friction joint ``c`` (the cart), computed
implicitly so that stiction holds: ``f`` is the force that would stop joint ``c`` within the step,
clipped to ``[-F_c, F_c]``. While it is inside that interval the joint *sticks* (``v'_c = 0``):
the control is absorbed by friction and nothing downstream depends on it, so the exact gradient
with respect to ``u`` is exactly zero. The Jacobians of the step come from
``pin.computeABADerivatives``; in the sticking case they are projected onto ``v'_c = 0``.

Joints must be Euclidean (``nq == nv``: prismatic, revolute about one axis, not RUBY/free).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin


@dataclass
class Simulator:
    """A Pinocchio model stepped by semi-implicit Euler, with optional dry friction on one joint.

    Attributes:
        model: the ``pin.Model`` (``nq == nv``).
        dt: time step, s.
        actuation: ``B``, shape ``(nv, m)``: generalized force = ``B @ u``. Default: joint 0 only.
        friction: Coulomb friction force magnitude ``F_c`` on joint ``friction_joint`` (N or N m);
            0 gives the smooth system.
        friction_joint: index (in v) of the joint with dry friction.
    """

    model: pin.Model
    dt: float = 0.02
    actuation: np.ndarray | None = None
    friction: float = 0.0
    friction_joint: int = 0
    data: pin.Data = field(init=False, repr=False)

    def __post_init__(self):
        if self.model.nq != self.model.nv:
            raise ValueError(
                f"Simulator needs nq == nv (Euclidean joints), got nq={self.model.nq}, "
                f"nv={self.model.nv}"
            )
        if not self.dt > 0:
            raise ValueError(f"Simulator.dt must be positive, got {self.dt}")
        if self.friction < 0:
            raise ValueError(f"Simulator.friction must be >= 0, got {self.friction}")
        nv = self.model.nv
        if self.actuation is None:
            self.actuation = np.eye(nv)[:, :1]
        self.actuation = np.asarray(self.actuation, dtype=float)
        if self.actuation.ndim != 2 or self.actuation.shape[0] != nv:
            raise ValueError(
                f"Simulator.actuation must have shape (nv={nv}, m), got {self.actuation.shape}"
            )
        if not 0 <= self.friction_joint < nv:
            raise ValueError(
                f"Simulator.friction_joint must be in [0, {nv}), got {self.friction_joint}"
            )
        self.data = self.model.createData()

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def nu(self) -> int:
        """Number of controls ``m``."""
        return self.actuation.shape[1]

    def _check(self, q, v, u):
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        u = np.asarray(u, dtype=float)
        for name, x, n in (("q", q, self.nv), ("v", v, self.nv), ("u", u, self.nu)):
            if x.shape != (n,):
                raise ValueError(f"Simulator.step: {name} must have shape ({n},), got {x.shape}")
        return q, v, u

    def _friction_force(self, q, v, tau) -> tuple[float, bool, np.ndarray]:
        """Implicit Coulomb force on the friction joint: ``(f, sticking, Minv)``."""
        minv = pin.computeMinverse(self.model, self.data, q)
        minv = np.triu(minv) + np.triu(minv, 1).T  # Pinocchio may fill only the upper triangle
        if self.friction == 0.0:
            return 0.0, False, minv
        c = self.friction_joint
        v_free = v[c] + self.dt * pin.aba(self.model, self.data, q, v, tau)[c]
        f_stop = -v_free / (self.dt * minv[c, c])
        if abs(f_stop) <= self.friction:
            return f_stop, True, minv
        return float(np.sign(f_stop)) * self.friction, False, minv

    def step(self, q, v, u) -> tuple[np.ndarray, np.ndarray]:
        """One step: ``(q', v')``, each of shape ``(nv,)``."""
        q, v, u = self._check(q, v, u)
        tau = self.actuation @ u
        f, sticking, _ = self._friction_force(q, v, tau)
        tau = tau.copy()
        tau[self.friction_joint] += f
        v_next = v + self.dt * pin.aba(self.model, self.data, q, v, tau)
        if sticking:
            v_next[self.friction_joint] = 0.0
        return q + self.dt * v_next, v_next

    def step_derivatives(self, q, v, u):
        """One step and its Jacobians.

        Returns:
            ``(q', v', Fx, Fu)`` with ``Fx = d(q', v') / d(q, v)`` of shape ``(2 nv, 2 nv)`` and
            ``Fu = d(q', v') / du`` of shape ``(2 nv, m)``.
        """
        q, v, u = self._check(q, v, u)
        n, dt, c = self.nv, self.dt, self.friction_joint
        tau = self.actuation @ u
        f, sticking, _ = self._friction_force(q, v, tau)
        tau = tau.copy()
        tau[c] += f
        a = pin.aba(self.model, self.data, q, v, tau)
        da_dq, da_dv, minv = pin.computeABADerivatives(self.model, self.data, q, v, tau)
        minv = np.triu(minv) + np.triu(minv, 1).T
        # Jacobians of v' = v + dt a with the friction force held fixed (the sliding case).
        jv = np.hstack([dt * da_dq, np.eye(n) + dt * da_dv])  # (n, 2n)
        ju = dt * (minv @ self.actuation)  # (n, m)
        v_next = v + dt * a
        if sticking:
            # f adjusts so that v'_c stays 0: project onto that constraint. Writing the ratio
            # first makes the control column exactly zero when B acts on joint c only.
            v_next[c] = 0.0
            col = minv[:, c]
            jv = jv - np.outer(col, jv[c] / minv[c, c])
            ju = dt * (
                minv @ self.actuation - np.outer(col, (minv[c] @ self.actuation) / minv[c, c])
            )
            jv[c] = 0.0
            ju[c] = 0.0
        fx = np.vstack([np.hstack([np.eye(n), np.zeros((n, n))]) + dt * jv, jv])
        fu = np.vstack([dt * ju, ju])
        return q + dt * v_next, v_next, fx, fu

    def rollout(self, q0, v0, controls) -> tuple[np.ndarray, np.ndarray]:
        """Simulate ``T`` steps: ``controls`` of shape ``(T, m)`` -> ``(qs, vs)``, each ``(T + 1, nv)``."""
        controls = check_controls(controls, self.nu)
        qs = np.empty((len(controls) + 1, self.nv))
        vs = np.empty_like(qs)
        qs[0], vs[0] = np.asarray(q0, float), np.asarray(v0, float)
        for t, u in enumerate(controls):
            qs[t + 1], vs[t + 1] = self.step(qs[t], vs[t], u)
        return qs, vs


def check_controls(controls, m: int) -> np.ndarray:
    """``controls`` as a float array of shape ``(T, m)``, or a clear ValueError."""
    controls = np.asarray(controls, dtype=float)
    if controls.ndim != 2 or controls.shape[1] != m:
        raise ValueError(f"controls must have shape (T, {m}), got {controls.shape}")
    if not np.all(np.isfinite(controls)):
        raise ValueError("controls contain NaN or infinite values")
    return controls
