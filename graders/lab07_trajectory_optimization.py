"""Lab 7's references and hidden checks (instructor edition only).

The public checks are in :mod:`course_lib.grading.lab07_trajectory_optimization`. The hidden
checks draw their problems from the submission's grading seed: other systems (a pendulum, a
cart-pole with two actuators), other horizons, and the reference in place of finite differences.
"""

from __future__ import annotations

import numpy as np

from course_lib.grading import lab07_trajectory_optimization as public
from course_lib.grading.checks import assert_close, fresh_rng
from course_lib.grading.lab07_trajectory_optimization import (
    RTOL,
    call,
    check_stationary,
    random_least_squares,
    random_problem,
    random_system,
    unpack_pair,
)

# ----------------------------------------------------------------------------------------------
# Reference implementations


def _forward(sim, q0, v0, controls):
    """States and step Jacobians: ``qs, vs`` of shape ``(T + 1, nv)``, ``Fx (T, 2nv, 2nv)``,
    ``Fu (T, 2nv, m)``."""
    T = len(controls)
    n = sim.nv
    qs, vs = np.empty((T + 1, n)), np.empty((T + 1, n))
    fxs, fus = np.empty((T, 2 * n, 2 * n)), np.empty((T, 2 * n, sim.nu))
    qs[0], vs[0] = q0, v0
    for t in range(T):
        qs[t + 1], vs[t + 1], fxs[t], fus[t] = sim.step_derivatives(qs[t], vs[t], controls[t])
    return qs, vs, fxs, fus


def reference_trajectory_gradient(sim, q0, v0, controls, q_target, alpha, beta):
    """``(L, dL/du)``. The costate ``lambda_t = dL/dx_t`` picks up the running cost of each
    state it passes: ``lambda_T = (2 e, 2 beta v_T)``, ``lambda_t = Fx_t^T lambda_{t+1} +
    (0, 2 beta v_t)`` for ``t >= 1``, and ``dL/du_t = Fu_t^T lambda_{t+1} + 2 alpha u_t``."""
    controls = np.asarray(controls, dtype=float)
    qs, vs, fxs, fus = _forward(sim, q0, v0, controls)
    n = sim.nv
    error = qs[-1] - q_target
    loss = float(error @ error + beta * np.sum(vs[1:] ** 2) + alpha * np.sum(controls**2))
    costate = np.concatenate([2 * error, 2 * beta * vs[-1]])
    grad = np.empty_like(controls)
    for t in range(len(controls) - 1, -1, -1):
        grad[t] = fus[t].T @ costate + 2 * alpha * controls[t]
        costate = fxs[t].T @ costate
        costate[n:] += 2 * beta * vs[t]
    return loss, grad


def reference_trajectory_residuals(sim, q0, v0, controls, q_target, alpha, beta):
    """``(r, J)`` by forward sensitivities ``S_t = dx_t/du`` (shape ``(2 nv, T m)``):
    ``S_0 = 0``, ``S_{t+1} = Fx_t S_t + Fu_t E_t`` with ``E_t`` selecting ``u_t``."""
    controls = np.asarray(controls, dtype=float)
    T, m = controls.shape
    n = sim.nv
    qs, vs, fxs, fus = _forward(sim, q0, v0, controls)
    sensitivity = np.zeros((2 * n, T * m))
    velocity_rows = np.empty((T, n, T * m))
    for t in range(T):
        sensitivity = fxs[t] @ sensitivity
        sensitivity[:, t * m : (t + 1) * m] += fus[t]
        velocity_rows[t] = sensitivity[n:]
    r = np.concatenate(
        [qs[-1] - q_target, np.sqrt(beta) * vs[1:].ravel(), np.sqrt(alpha) * controls.ravel()]
    )
    J = np.vstack(
        [
            sensitivity[:n],
            np.sqrt(beta) * velocity_rows.reshape(T * n, T * m),
            np.sqrt(alpha) * np.eye(T * m),
        ]
    )
    return r, J


def reference_lm_step(r, J, mu):
    """``-(J^T J + mu I)^{-1} J^T r``, solved in the smaller of the two dimensions."""
    rows, cols = J.shape
    if rows < cols:  # Woodbury: (J^T J + mu I)^{-1} J^T = J^T (J J^T + mu I)^{-1}
        return -J.T @ np.linalg.solve(J @ J.T + mu * np.eye(rows), r)
    return -np.linalg.solve(J.T @ J + mu * np.eye(cols), J.T @ r)


grade_trajectory_gradient = public.grade_trajectory_gradient.extend(
    reference=reference_trajectory_gradient
)
grade_trajectory_residuals = public.grade_trajectory_residuals.extend(
    reference=reference_trajectory_residuals
)
grade_lm_step = public.grade_lm_step.extend(reference=reference_lm_step)

# ----------------------------------------------------------------------------------------------
# Hidden checks


def _matches_reference(student, system, problem, label: str) -> None:
    """The student's ``(loss, grad)`` equals the reference's on ``problem`` (``rtol = RTOL``)."""
    loss, grad = unpack_pair(call(student, system, problem), label, "loss", "grad")
    expected_loss, expected_grad = call(reference_trajectory_gradient, system, problem)
    assert_close(loss, expected_loss, what=f"{label}: the loss", rtol=RTOL)
    assert_close(grad, expected_grad, what=f"{label}: dL/du", rtol=RTOL, atol=1e-9)


def _other_problems(rng):
    """A cart-pole with a force and a torque (m = 2), and a pendulum on a long horizon."""
    both = random_system(rng, actuated="both")
    pendulum = random_system(rng, kind="pendulum")
    return [
        ("cart-pole with two actuators", both, random_problem(rng, both)),
        ("pendulum, T = 150", pendulum, random_problem(rng, pendulum, horizon=150)),
    ]


@grade_trajectory_gradient.check(points=2, hidden=True)
def other_systems_match_the_reference(student):
    for label, system, problem in _other_problems(fresh_rng()):
        _matches_reference(student, system, problem, label)


@grade_trajectory_gradient.check(points=1, hidden=True)
def fresh_cartpoles_match_the_reference(student):
    rng = fresh_rng()
    for trial in range(5):
        system = random_system(rng)
        problem = random_problem(rng, system)
        _matches_reference(
            student, system, problem, f"trial {trial + 1}, T = {len(problem['controls'])}"
        )


@grade_trajectory_gradient.check(points=1, hidden=True)
def a_single_step_horizon(student):
    """T = 1: the running cost is v_1 only, the one the terminal costate already holds."""
    rng = fresh_rng()
    system = random_system(rng)
    _matches_reference(student, system, random_problem(rng, system, horizon=1), "T = 1")


@grade_trajectory_residuals.check(points=1, hidden=True)
def other_systems_match_the_reference_jacobian(student):
    for label, system, problem in _other_problems(fresh_rng()):
        problem["controls"] = problem["controls"][:40]  # keeps J small
        r, J = unpack_pair(call(student, system, problem), label, "r", "J")
        expected_r, expected_J = call(reference_trajectory_residuals, system, problem)
        assert_close(r, expected_r, what=f"{label}: r", rtol=RTOL, atol=1e-10)
        assert_close(J, expected_J, what=f"{label}: J", rtol=RTOL, atol=1e-9)


@grade_trajectory_residuals.check(points=1, hidden=True)
def gauss_newton_gradient_is_the_adjoint_gradient(student):
    """``2 J^T r`` is ``dL/du``: the residuals and the adjoint describe the same loss."""
    rng = fresh_rng()
    system = random_system(rng)
    problem = random_problem(rng, system, horizon=30)
    r, J = unpack_pair(call(student, system, problem), "T = 30", "r", "J")
    _, grad = call(reference_trajectory_gradient, system, problem)
    assert_close(
        2 * np.asarray(J).T @ np.asarray(r), grad.ravel(), what="2 J^T r", rtol=RTOL, atol=1e-9
    )


@grade_lm_step.check(points=1, hidden=True)
def fresh_systems_and_limits(student):
    rng = fresh_rng()
    for rows, cols in ((int(rng.integers(20, 60)), 6), (3, int(rng.integers(40, 120)))):
        r, J, mu = random_least_squares(rng, rows, cols)
        check_stationary(student(r.copy(), J.copy(), mu), r, J, mu, f"J of shape ({rows}, {cols})")
    # a large damping (relative error ||J||^2 / mu = 1e-8) turns the step into a short gradient step: -J^T r / mu
    r, J, _ = random_least_squares(rng, 8, 5)
    delta = np.asarray(student(r.copy(), J.copy(), 1e10), dtype=float)
    assert_close(delta * 1e10, -J.T @ r, what="mu = 1e10: mu * delta", rtol=1e-6, atol=1e-6)


@grade_lm_step.check(points=1, hidden=True)
def no_damping_is_gauss_newton(student):
    """``mu = 0`` on a tall full-rank ``J``: the least-squares solution of ``J delta = -r``."""
    rng = fresh_rng()
    r, J, _ = random_least_squares(rng, 25, 7)
    delta = student(r.copy(), J.copy(), 0.0)
    expected = np.linalg.lstsq(J, -r, rcond=None)[0]
    assert_close(delta, expected, what="mu = 0, J of shape (25, 7)", rtol=1e-8, atol=1e-10)
