"""Plausible wrong answers to lab 7; the graders must reject each of them."""

import numpy as np

from course_lib.grading.lab07_trajectory_optimization import rollout_loss, rollout_residuals
from graders.lab07_trajectory_optimization import (
    _forward,
    reference_lm_step,
    reference_trajectory_gradient,
    reference_trajectory_residuals,
)

# ----------------------------------------------------------------------------------------------
# trajectory_gradient


def _sweep(
    sim,
    q0,
    v0,
    controls,
    q_target,
    alpha,
    beta,
    *,
    terminal_v=True,
    running=True,
    running_v0=False,
    transpose=True,
    control_cost=2.0,
):
    """The reference sweep with one of its pieces changed (the mistakes below)."""
    controls = np.asarray(controls, dtype=float)
    qs, vs, fxs, fus = _forward(sim, q0, v0, controls)
    n = sim.nv
    error = qs[-1] - q_target
    loss = float(error @ error + beta * np.sum(vs[1:] ** 2) + alpha * np.sum(controls**2))
    costate = np.concatenate([2 * error, 2 * beta * vs[-1] if terminal_v else np.zeros(n)])
    grad = np.empty_like(controls)
    for t in range(len(controls) - 1, -1, -1):
        grad[t] = fus[t].T @ costate + control_cost * alpha * controls[t]
        costate = (fxs[t].T if transpose else fxs[t]) @ costate
        if running and (t > 0 or running_v0):
            costate[n:] += 2 * beta * vs[t]
    return loss, grad


def gradient_of_the_lecture_loss(sim, q0, v0, controls, q_target, alpha, beta):
    """Transcribes lecture 8: the velocity cost is in the loss but not in the costate."""
    loss, _ = reference_trajectory_gradient(sim, q0, v0, controls, q_target, alpha, beta)
    _, grad = reference_trajectory_gradient(sim, q0, v0, controls, q_target, alpha, 0.0)
    return loss, grad


def velocity_cost_only_at_the_end(sim, q0, v0, controls, q_target, alpha, beta):
    """Puts 2 beta v_T in lambda_T and forgets the running cost of the earlier states."""
    return _sweep(sim, q0, v0, controls, q_target, alpha, beta, running=False)


def running_cost_without_the_last_state(sim, q0, v0, controls, q_target, alpha, beta):
    """Adds 2 beta v_t on the way back but leaves v_T out of lambda_T."""
    return _sweep(sim, q0, v0, controls, q_target, alpha, beta, terminal_v=False)


def costate_without_transpose(sim, q0, v0, controls, q_target, alpha, beta):
    """Propagates the costate with Fx instead of Fx^T."""
    return _sweep(sim, q0, v0, controls, q_target, alpha, beta, transpose=False)


def control_cost_not_doubled(sim, q0, v0, controls, q_target, alpha, beta):
    """Differentiates alpha ||u||^2 as alpha u."""
    return _sweep(sim, q0, v0, controls, q_target, alpha, beta, control_cost=1.0)


def running_cost_shifted_by_one_step(sim, q0, v0, controls, q_target, alpha, beta):
    """Adds v_{t+1}'s cost to lambda_t (an off-by-one in the backward loop)."""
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
        costate[n:] += 2 * beta * vs[t + 1] if t + 1 < len(controls) else 0.0
    return loss, grad


def charges_the_initial_velocity(sim, q0, v0, controls, q_target, alpha, beta):
    """Sums beta ||v_t||^2 from t = 0: a loss off by beta ||v_0||^2 (the gradient is right)."""
    loss, grad = reference_trajectory_gradient(sim, q0, v0, controls, q_target, alpha, beta)
    return loss + beta * float(np.sum(np.asarray(v0) ** 2)), grad


def finite_differences_in_disguise(sim, q0, v0, controls, q_target, alpha, beta):
    """Central differences of rollouts: right to 1e-9, but 4 T^2 simulator steps."""
    controls = np.asarray(controls, dtype=float)

    def loss_of(u):
        return rollout_loss(sim, q0, v0, u, q_target, alpha, beta)

    grad = np.empty_like(controls)
    for index in np.ndindex(controls.shape):
        plus, minus = controls.copy(), controls.copy()
        plus[index] += 1e-6
        minus[index] -= 1e-6
        grad[index] = (loss_of(plus) - loss_of(minus)) / 2e-6
    return loss_of(controls), grad


def assumes_one_control(sim, q0, v0, controls, q_target, alpha, beta):
    """Keeps only the first column of Fu (right for the cart-pole with one force only)."""
    loss, grad = reference_trajectory_gradient(sim, q0, v0, controls, q_target, alpha, beta)
    grad = grad.copy()
    grad[:, 1:] = 2 * alpha * np.asarray(controls)[:, 1:]
    return loss, grad


# ----------------------------------------------------------------------------------------------
# trajectory_residuals


def residuals_without_square_roots(sim, q0, v0, controls, q_target, alpha, beta):
    """Weights the residuals by beta and alpha instead of their square roots."""
    r, J = reference_trajectory_residuals(sim, q0, v0, controls, q_target, alpha, beta)
    T, m = np.shape(controls)
    n = sim.nv
    r, J = r.copy(), J.copy()
    weights = np.concatenate(
        [np.ones(n), np.full(T * n, np.sqrt(beta)), np.full(T * m, np.sqrt(alpha))]
    )
    return r * weights, J * weights[:, None]


def jacobian_of_the_terminal_state_only(sim, q0, v0, controls, q_target, alpha, beta):
    """Right r, but J holds only dq_T/du and the control block (the velocity rows are 0)."""
    r, J = reference_trajectory_residuals(sim, q0, v0, controls, q_target, alpha, beta)
    J = J.copy()
    n = sim.nv
    J[n : n + len(controls) * n] = 0.0
    return r, J


def sensitivity_not_propagated(sim, q0, v0, controls, q_target, alpha, beta):
    """Each velocity row sees only the control just before it: d v_{t+1} / d u_t, not the rest."""
    controls = np.asarray(controls, dtype=float)
    T, m = controls.shape
    n = sim.nv
    qs, vs, fxs, fus = _forward(sim, q0, v0, controls)
    r = rollout_residuals(sim, q0, v0, controls, q_target, alpha, beta)
    _, J = reference_trajectory_residuals(sim, q0, v0, controls, q_target, alpha, beta)
    J = J.copy()
    J[n : n + T * n] = 0.0
    for t in range(T):
        J[n + t * n : n + (t + 1) * n, t * m : (t + 1) * m] = np.sqrt(beta) * fus[t][n:]
    return r, J


def velocities_from_zero(sim, q0, v0, controls, q_target, alpha, beta):
    """Stacks v_0 .. v_{T-1} instead of v_1 .. v_T."""
    r, J = reference_trajectory_residuals(sim, q0, v0, controls, q_target, alpha, beta)
    n, T = sim.nv, len(controls)
    qs, vs, _, _ = _forward(sim, q0, v0, np.asarray(controls, dtype=float))
    r = r.copy()
    r[n : n + T * n] = np.sqrt(beta) * vs[:-1].ravel()
    return r, J


def jacobian_by_finite_differences(sim, q0, v0, controls, q_target, alpha, beta):
    """Central differences of the residuals: right, but 4 T^2 m simulator steps."""
    controls = np.asarray(controls, dtype=float)
    r = rollout_residuals(sim, q0, v0, controls, q_target, alpha, beta)
    columns = []
    for index in np.ndindex(controls.shape):
        plus, minus = controls.copy(), controls.copy()
        plus[index] += 1e-6
        minus[index] -= 1e-6
        columns.append(
            (
                rollout_residuals(sim, q0, v0, plus, q_target, alpha, beta)
                - rollout_residuals(sim, q0, v0, minus, q_target, alpha, beta)
            )
            / 2e-6
        )
    return r, np.stack(columns, axis=1)


# ----------------------------------------------------------------------------------------------
# lm_step


def lm_without_damping(r, J, mu):
    """Gauss-Newton whatever mu: the least-squares (minimum-norm) solution of J delta = -r."""
    return np.linalg.lstsq(J, -r, rcond=None)[0]


def lm_sign_flipped(r, J, mu):
    """Steps uphill."""
    return -reference_lm_step(r, J, mu)


def lm_marquardt_scaling(r, J, mu):
    """Damps with mu diag(J^T J) (Marquardt's variant), not the mu ||delta||^2 the lab asks for."""
    JtJ = J.T @ J
    return -np.linalg.solve(JtJ + mu * np.diag(np.diag(JtJ)) + 1e-12 * np.eye(len(JtJ)), J.T @ r)


def lm_gradient_step(r, J, mu):
    """A gradient step of length 1 / mu: the large-mu limit used for every mu."""
    return -J.T @ r / mu


def lm_half_the_step(r, J, mu):
    """Solves (2 J^T J + mu I) delta = -J^T r: differentiates one term and not the other."""
    return -np.linalg.solve(2 * J.T @ J + mu * np.eye(J.shape[1]), J.T @ r)


MUTANTS = {
    "grade_trajectory_gradient": [
        gradient_of_the_lecture_loss,
        velocity_cost_only_at_the_end,
        running_cost_without_the_last_state,
        costate_without_transpose,
        control_cost_not_doubled,
        running_cost_shifted_by_one_step,
        charges_the_initial_velocity,
        finite_differences_in_disguise,
        assumes_one_control,
    ],
    "grade_trajectory_residuals": [
        residuals_without_square_roots,
        jacobian_of_the_terminal_state_only,
        sensitivity_not_propagated,
        velocities_from_zero,
        jacobian_by_finite_differences,
    ],
    "grade_lm_step": [
        lm_without_damping,
        lm_sign_flipped,
        lm_marquardt_scaling,
        lm_gradient_step,
        lm_half_the_step,
    ],
}
