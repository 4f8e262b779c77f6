"""The poster's trajectory loss and its exact gradient by the adjoint (backward) pass.

    L_T(u) = ||q_T(u) - q_target||^2 + alpha * sum_t ||u_t||^2

Forward: roll out and keep the step Jacobians ``Fx_t, Fu_t``. Backward: the costate
``lambda_T = dL/dx_T = (2 (q_T - q_target), 0)`` and, for ``t = T-1 .. 0``,

    dL/du_t = Fu_t^T lambda_{t+1} + 2 alpha u_t        lambda_t = Fx_t^T lambda_{t+1}.

One forward and one backward sweep give the whole ``(T, m)`` gradient, whatever ``T``.
"""

from __future__ import annotations

import numpy as np

from course_lib.oc.simulator import Simulator, check_controls


def trajectory_loss(sim: Simulator, q0, v0, controls, q_target, alpha: float) -> float:
    """``L_T(u)`` for controls of shape ``(T, m)`` (no derivatives)."""
    controls = check_controls(controls, sim.nu)
    qs, _ = sim.rollout(q0, v0, controls)
    return float(np.sum((qs[-1] - q_target) ** 2) + alpha * np.sum(controls**2))


def loss_and_gradient(sim: Simulator, q0, v0, controls, q_target, alpha: float):
    """``(L_T(u), dL_T/du)``: a float and an array of shape ``(T, m)``."""
    controls = check_controls(controls, sim.nu)
    n = sim.nv
    q, v = np.asarray(q0, float), np.asarray(v0, float)
    jacobians = []
    for u in controls:
        q, v, fx, fu = sim.step_derivatives(q, v, u)
        jacobians.append((fx, fu))
    error = q - np.asarray(q_target, float)
    loss = float(error @ error + alpha * np.sum(controls**2))
    costate = np.concatenate([2.0 * error, np.zeros(n)])
    grad = np.empty_like(controls)
    for t in range(len(controls) - 1, -1, -1):
        fx, fu = jacobians[t]
        grad[t] = fu.T @ costate + 2.0 * alpha * controls[t]
        costate = fx.T @ costate
    return loss, grad


def finite_difference_gradient(loss_fn, controls, eps: float = 1e-6) -> np.ndarray:
    """Central finite differences of ``loss_fn(controls)``, same shape as ``controls``."""
    controls = np.asarray(controls, float)
    grad = np.empty_like(controls)
    for index in np.ndindex(controls.shape):
        plus, minus = controls.copy(), controls.copy()
        plus[index] += eps
        minus[index] -= eps
        grad[index] = (loss_fn(plus) - loss_fn(minus)) / (2 * eps)
    return grad
