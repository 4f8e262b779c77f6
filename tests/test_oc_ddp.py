"""Box-constrained DDP (course_lib.oc.ddp): the box QP, the solver, and Crocoddyl's box-FDDP."""

import dataclasses

import numpy as np
import pytest
import scipy.optimize

from benchmarks import bench_ddp  # Crocoddyl's side of the comparison
from course_lib.envs.upkie_like import UpkieParams
from course_lib.oc import ddp as D
from course_lib.oc import lqr as L
from course_lib.oc.tasks import swing_up_cartpole


def test_box_qp_matches_scipy_on_random_problems():
    rng = np.random.default_rng(0)
    for _ in range(20):
        M = rng.normal(size=(3, 3))
        H, g = M @ M.T + 0.1 * np.eye(3), rng.normal(size=3) * 3
        lower, upper = -rng.uniform(0.1, 1, 3), rng.uniform(0.1, 1, 3)
        x, free = D.box_qp(H, g, lower, upper, x0=rng.uniform(lower, upper))
        ref = scipy.optimize.minimize(
            lambda z, H=H, g=g: 0.5 * z @ H @ z + g @ z,
            np.zeros(3),
            jac=lambda z, H=H, g=g: H @ z + g,
            bounds=list(zip(lower, upper)),
            method="L-BFGS-B",
            options={"ftol": 1e-14, "gtol": 1e-12},
        ).x
        np.testing.assert_allclose(x, ref, atol=1e-6)
        at_bound = np.isclose(x, lower) | np.isclose(x, upper)
        assert np.all(free | at_bound)  # only variables at a bound are clamped


def test_box_qp_rejects_bad_input():
    with pytest.raises(ValueError, match="lower bound above upper bound"):
        D.box_qp(np.eye(2), np.zeros(2), np.array([0.0, 1.0]), np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="must be"):
        D.box_qp(np.eye(3), np.zeros(2), np.zeros(2), np.ones(2))


def _linear_problem(horizon=50):
    """The Upkie-like model linearized about upright, with the recovery problem's cost."""
    A, B = L.upkie_linearization()
    base = D.upkie_recovery_problem(pitch0=0.1, horizon=horizon)

    def derivatives(xs, us):
        return np.broadcast_to(A, (len(xs), 4, 4)), np.broadcast_to(B, (len(xs), 4, 1))

    problem = dataclasses.replace(
        base, step=lambda x, u: A @ x + B @ u, derivatives=derivatives, lower=-np.inf, upper=np.inf
    )
    return problem, A, B


def test_ddp_solves_a_linear_quadratic_problem_in_one_step():
    """Linear dynamics and a quadratic cost: one Newton step is exact. Oracle: the same cost
    written as a least-squares problem in the stacked controls, solved by lstsq."""
    problem, A, B = _linear_problem(horizon=50)
    result = D.solve_box_ddp(problem, tol=1e-12, mu0=1e-12)  # (no regularization bias)
    assert result.converged and result.iterations <= 2
    T, c = problem.horizon, problem.cost
    # x_t = A^t x0 + sum_s A^(t-1-s) B u_s: x = F x0 + G u
    F = np.stack([np.linalg.matrix_power(A, t) for t in range(T + 1)])  # (T+1, 4, 4)
    G = np.zeros((T + 1, 4, T))
    for t in range(1, T + 1):
        for s in range(t):
            G[t, :, s] = (np.linalg.matrix_power(A, t - 1 - s) @ B)[:, 0]
    rows, rhs = [], []
    for t in range(T):
        W = np.linalg.cholesky(c.Q).T  # x'Qx = ||W x||^2
        rows.append(W @ G[t])
        rhs.append(-W @ F[t] @ problem.x0)
    W_T = np.linalg.cholesky(c.Q_T).T
    rows += [W_T @ G[T], np.sqrt(c.R[0, 0]) * np.eye(T)]
    rhs += [-W_T @ F[T] @ problem.x0, np.zeros(T)]
    u_ref = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    np.testing.assert_allclose(result.us[:, 0], u_ref, rtol=1e-6, atol=1e-8)


def _recording(problem):
    """``problem`` whose step records every control it is asked to simulate."""
    seen = []

    def step(x, u):
        seen.append(np.array(u, dtype=float))
        return problem.step(x, u)

    return dataclasses.replace(problem, step=step), seen


def test_ddp_is_within_one_percent_of_crocoddyl_on_the_limited_swing_up():
    """The cart-pole swing-up with |u| <= 10 N (Pinocchio derivatives): the library's DDP ends
    within 1% of Crocoddyl's box-FDDP cost from the same start, swings the pole up, and never
    simulates a control outside the limits (every forward pass and line-search trial is
    recorded)."""
    task = swing_up_cartpole()
    problem, seen = _recording(D.cartpole_swing_up_problem(task, 10.0))
    ours = D.solve_box_ddp(problem, tol=5e-5)
    theirs = bench_ddp.solve_crocoddyl(D.cartpole_swing_up_problem(task, 10.0))
    croc_cost = task.loss(theirs["us"])  # the course's own loss, for both
    assert ours.converged and theirs["converged"]
    assert ours.cost == pytest.approx(task.loss(ours.us), rel=1e-12)  # J is exactly task.loss
    assert ours.cost <= 1.01 * croc_cost, (ours.cost, croc_cost)
    # the limits are active and were never crossed, by either solver
    seen = np.array(seen)
    assert len(seen) > ours.iterations * task.horizon
    assert np.all(np.abs(seen) <= 10.0) and np.all(np.abs(theirs["us"]) <= 10.0)
    assert np.sum(np.abs(ours.us) >= 10.0 - 1e-9) >= 5
    q_T, _ = task.final_state(ours.us)
    assert abs(q_T[1]) < 0.1 and ours.cost < 0.05 * task.loss(task.zeros())  # swung up
    # Crocoddyl solved the very same problem: its rollout is ours to the last bit
    np.testing.assert_array_equal(theirs["xs"], problem.rollout(theirs["us"]))


def test_ddp_recovers_the_upkie_like_model_within_the_command_limit():
    """From a 0.1 rad lean, |v*| <= 0.5 m/s (central differences of the control step): the
    solve converges with the limit active, does better than the clipped LQR it starts from,
    and ends upright near the start."""
    problem, seen = _recording(D.upkie_recovery_problem(pitch0=0.1, horizon=200))
    controller = L.upkie_balancer()
    xs, us = [problem.x0], []
    for _ in range(problem.horizon):
        us.append(np.clip(controller(xs[-1][None])[0], problem.lower, problem.upper))
        xs.append(problem.step(xs[-1], us[-1]))
    lqr_cost = problem.cost.total(np.array(xs), np.array(us))
    result = D.solve_box_ddp(problem, np.array(us, dtype=float), tol=1e-6)
    assert result.converged
    assert result.cost < 0.99 * lqr_cost
    assert np.all(np.abs(np.array(seen)) <= 0.5)
    assert np.sum(np.abs(result.us) >= 0.5 - 1e-9) >= 3  # the limit is active
    assert np.all(np.abs(result.xs[-1][[0, 2]]) < 0.02) and abs(result.xs[-1][1]) < 0.1


def test_upkie_trajectory_derivatives_match_the_linearization():
    step, derivatives = D.upkie_functions(UpkieParams.from_urdf())
    A, B = derivatives(np.zeros((3, 4)), np.zeros((3, 1)))
    A0, B0 = L.upkie_linearization()
    np.testing.assert_allclose(A, np.broadcast_to(A0, A.shape), atol=1e-9)
    np.testing.assert_allclose(B, np.broadcast_to(B0, B.shape), atol=1e-9)


def test_problem_and_solver_reject_bad_input():
    task = swing_up_cartpole(horizon=10)
    problem = D.cartpole_swing_up_problem(task, 10.0)
    with pytest.raises(ValueError, match="lower <= upper"):
        dataclasses.replace(problem, lower=np.array([1.0]), upper=np.array([-1.0]))
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        dataclasses.replace(problem, horizon=0)
    with pytest.raises(ValueError, match=r"x0 must have shape \(4,\)"):
        dataclasses.replace(problem, x0=np.zeros(3))
    with pytest.raises(ValueError, match="max_force must be positive"):
        D.cartpole_swing_up_problem(task, 0.0)
    with pytest.raises(ValueError, match=r"controls must have shape \(10, 1\)"):
        D.solve_box_ddp(problem, np.zeros((9, 1)))
    with pytest.raises(ValueError, match="within"):
        D.solve_box_ddp(problem, 20.0 * np.ones((10, 1)))
    with pytest.raises(ValueError, match="max_iterations"):
        D.solve_box_ddp(problem, max_iterations=0)
    with pytest.raises(ValueError, match="R must be positive definite"):
        dataclasses.replace(problem.cost, R=np.zeros((1, 1)))
