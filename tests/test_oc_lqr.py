"""LQR (course_lib.oc.lqr): linearizations, the Riccati solution, balancing, HJB -> Riccati."""

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import course_lib  # noqa: F401  (registers the course/ environments)
from course_lib.dp import Grid, discretize, value_iteration
from course_lib.oc import lqr as L
from course_lib.oc.models import pendulum_model
from course_lib.oc.simulator import Simulator


def test_cartpole_pinocchio_derivatives_match_finite_differences():
    A, B = L.cartpole_linearization(method="analytic")
    A_fd, B_fd = L.cartpole_linearization(method="finite_difference")
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-7)
    # the upright is an unstable equilibrium and the force reaches every state
    assert np.max(np.abs(np.linalg.eigvals(A))) > 1.05
    ctrb = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(4)])
    assert np.linalg.matrix_rank(ctrb) == 4


def test_upkie_linearization_predicts_small_deviations_to_second_order():
    """The central-difference (A, B) of the Upkie-like step: the error of the linear prediction
    of one step shrinks as the cube of the deviation (8x per halving): the step is odd about
    upright (f(-x, -u) = -f(x, u)), so it has no second-order term. A wrong A or B would leave
    a first-order error (2x per halving)."""
    A, B = L.upkie_linearization()
    step = L.upkie_batch_step()
    direction = np.array([1.0, 0.5, -2.0, 1.0, 0.3])  # (pitch, p, rate, v, command)
    errors = []
    for scale in (4e-3, 2e-3, 1e-3):
        x, u = scale * direction[:4], scale * direction[4:]
        exact = step(x[None], u[None])[0]
        errors.append(np.linalg.norm(exact - (A @ x + B @ u)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 7.0) & (ratios < 9.0)), (errors, ratios)
    assert np.max(np.abs(np.linalg.eigvals(A))) > 1.0  # it falls without control


@pytest.mark.parametrize("model", ["cartpole", "upkie"])
@pytest.mark.parametrize("discount", [1.0, 0.95])
def test_riccati_iteration_matches_scipy(model, discount):
    if model == "cartpole":
        A, B = L.cartpole_linearization()
        Q, R = L.CARTPOLE_Q, L.CARTPOLE_R
    else:
        A, B = L.upkie_linearization()
        Q, R = L.UPKIE_Q, L.UPKIE_R
    K, P = L.lqr(A, B, Q, R, discount)
    # A discounted LQR is the plain one of (sqrt(gamma) A, sqrt(gamma) B).
    s = np.sqrt(discount)
    P_ref = scipy.linalg.solve_discrete_are(s * A, s * B, Q, R)
    K_ref = np.linalg.solve(R + discount * B.T @ P_ref @ B, discount * B.T @ P_ref @ A)
    np.testing.assert_allclose(P, P_ref, rtol=1e-6, atol=1e-8 * np.abs(P_ref).max())
    np.testing.assert_allclose(K, K_ref, rtol=1e-6, atol=1e-8 * np.abs(K_ref).max())
    if discount == 1.0:
        assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1.0  # the closed loop is stable


def test_lqr_rejects_bad_input():
    A, B = L.cartpole_linearization()
    with pytest.raises(ValueError, match="A must have shape"):
        L.lqr(A[:3, :3], B, L.CARTPOLE_Q, L.CARTPOLE_R)
    with pytest.raises(ValueError, match="R must have shape"):
        L.lqr(A, B, L.CARTPOLE_Q, np.eye(2))
    with pytest.raises(ValueError, match="positive definite"):
        L.lqr(A, B, L.CARTPOLE_Q, np.zeros((1, 1)))
    with pytest.raises(ValueError, match="discount"):
        L.lqr(A, B, L.CARTPOLE_Q, L.CARTPOLE_R, discount=0.0)
    with pytest.raises(ValueError, match="eps must be positive"):
        L.finite_difference_jacobians(L.upkie_batch_step(), np.zeros(4), np.zeros(1), eps=0.0)
    with pytest.raises(ValueError, match="method"):
        L.cartpole_linearization(method="symbolic")
    with pytest.raises(ValueError, match="observation indices"):
        L.LinearFeedback(np.ones((1, 4)), order=(0, 1))
    with pytest.raises(ValueError, match="low < high"):
        L.LinearFeedback(np.ones((1, 4)), order=(0, 1, 2, 3), low=1.0, high=-1.0)
    with pytest.raises(ValueError, match="observations must have shape"):
        L.upkie_balancer()(np.zeros(4))
    with pytest.raises(RuntimeError, match="stabilizable"):  # a mode that no control reaches
        L.riccati_iteration(
            np.diag([2.0, 0.5]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1), max_iterations=200
        )


def _run(env_id, controller, states, steps):
    """Roll ``controller`` on the batched env from ``states``; ``(still up, true final states)``."""
    env = gym.make_vec(
        env_id,
        num_envs=len(states),
        vectorization_mode="vector_entry_point",
        max_episode_steps=steps,
    )
    obs, _ = env.reset(seed=list(range(len(states))), options={"state": states})
    up = np.ones(len(states), dtype=bool)
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(controller(obs))
        up &= ~terminated
        final = info["state"].copy() if truncated.all() else None
    env.close()
    return up, final


def test_lqr_balances_the_gym_cartpole_for_the_full_horizon():
    """Designed on the Pinocchio model (semi-implicit Euler), run on course/CartPoleContinuous-v0
    (Gymnasium's explicit Euler) from 32 seeded tilts up to 0.15 rad."""
    rng = np.random.default_rng(0)
    states = rng.uniform(-1, 1, (32, 4)) * np.array([0.2, 0.2, 0.15, 0.2])  # x, x_dot, th, th_dot
    controller = L.cartpole_balancer()
    up, final = _run("course/CartPoleContinuous-v0", controller, states, 500)
    assert up.all(), np.flatnonzero(~up)
    assert np.abs(final).max() < 1e-2  # and it has come to rest upright at the centre
    # without it (zero force) these starts fall: the test can tell
    up_without, _ = _run(
        "course/CartPoleContinuous-v0", lambda o: np.zeros((len(o), 1)), states, 500
    )
    assert not up_without.any()


def test_lqr_balances_the_upkie_like_model_for_the_full_horizon():
    """course/UpkieLike-v0 from 32 starts of the transfer's law (pitch up to 0.15 rad, pitch
    rate 0.3 rad/s, velocity 0.2 m/s), 2000 steps (10 s): all up, back near the start."""
    rng = np.random.default_rng(1)
    states = rng.uniform(-1, 1, (32, 4)) * np.array([0.15, 0.0, 0.3, 0.2])
    up, final = _run("course/UpkieLike-v0", L.upkie_balancer(), states, 2000)
    assert up.all(), np.flatnonzero(~up)
    assert np.abs(final[:, 1]).max() < 0.05  # m from the start
    up_without, _ = _run("course/UpkieLike-v0", lambda o: np.zeros((len(o), 1)), states, 2000)
    assert not up_without.any()


def test_value_iteration_on_a_fine_grid_agrees_with_riccati():
    """HJB -> Riccati. The pendulum (Pinocchio, dt = 50 ms) linearized about upright, stage
    reward ``-(x'x + 0.1 u^2)``, discount 0.9: value iteration on a 121 x 121 grid with 81
    torques (course_lib.dp) against ``V*(x) = -x'Px`` of the discounted Riccati equation.

    Tolerance: one semi-Lagrangian backup differs from the exact Bellman operator by (i) the
    multilinear interpolation of the quadratic ``V*`` over a cell, at most
    ``e_I = (P_11 h_1^2 + P_22 h_2^2) / 4`` (the cross term is interpolated exactly), seen
    through the discount, and (ii) the torque grid, at most ``e_u = (R + gamma B'PB) (du/2)^2``
    above the optimal step. The errors add up over the discounted future:
    ``|V_grid - V*| <= (gamma e_I + e_u) / (1 - gamma) + tol``. It holds away from the grid's
    edges (where next states are clamped back onto the grid): we compare on the inner half
    of the box, where ``|V*|`` reaches 9. A P 5% off, or the undiscounted P, fails the test.
    """
    sim = Simulator(pendulum_model(), dt=0.05)
    A, B = L.simulator_jacobians(sim, np.zeros(2), np.zeros(1))
    Q, R, gamma = np.eye(2), np.array([[0.1]]), 0.9
    K, P = L.lqr(A, B, Q, R, gamma)

    n, half = 121, np.array([0.5, 2.5])  # rad, rad/s
    grid = Grid(low=-half, high=half, counts=(n, n))
    u_max = 1.05 * float(np.max(np.abs(grid.points() @ K.T)))  # every optimal torque on the grid
    torques = np.linspace(-u_max, u_max, 81)

    def step(x, u):
        return x @ A.T + u[..., None] * B[:, 0]

    def reward(x, u):
        return -(np.einsum("...i,ij,...j->...", x, Q, x) + R[0, 0] * u**2)

    tol = 1e-6
    system = discretize(step, reward, grid, torques, gamma)
    values = system.grid_values(value_iteration(system.mdp, tol=tol).values)

    X = grid.points().reshape(n, n, 2)
    inner = (np.abs(X[..., 0]) <= half[0] / 2) & (np.abs(X[..., 1]) <= half[1] / 2)
    h, du = 2 * half / (n - 1), torques[1] - torques[0]
    e_interp = (P[0, 0] * h[0] ** 2 + P[1, 1] * h[1] ** 2) / 4
    e_torque = (R[0, 0] + gamma * (B.T @ P @ B)[0, 0]) * (du / 2) ** 2
    bound = (gamma * e_interp + e_torque) / (1 - gamma) + tol

    def error(P_candidate):
        return np.max(np.abs(values + np.einsum("...i,ij,...j->...", X, P_candidate, X))[inner])

    assert error(P) <= bound, (error(P), bound)
    assert bound < 0.01 * np.max(np.einsum("...i,ij,...j->...", X, P, X)[inner])  # it is tight
    assert error(1.05 * P) > bound
    assert error(L.lqr(A, B, Q, R, 1.0)[1]) > bound


def test_lqr_balancer_passes_the_pybullet_transfer_check():
    """Lab 5's transfer check on the PyBullet Upkie (``check_transfer``: seeded starts, 10 s,
    within 0.5 m), with the LQR of the Upkie-like model deployed as a velocity command. Four
    episodes to keep the test short (about 5 s of CPU each), at most one may fail; the
    50-episode figure is in benchmarks/RESULTS.md."""
    from course_lib.robots.lqr_balancer import ControllerPolicy, controller_config
    from course_lib.robots.transfer import check_transfer

    passed, result, message = check_transfer(
        ControllerPolicy(L.upkie_balancer()), controller_config(), episodes=4, seed=0, share=0.75
    )
    assert passed, message  # measured: 4 of 4 (47 of the 50 of RESULTS, where 40 are required)
    assert np.median(result.drift) < 0.4, message  # measured: 0.21 m


def test_controller_policy_checks_the_controller_output():
    from course_lib.robots.lqr_balancer import ControllerPolicy

    policy = ControllerPolicy(L.upkie_balancer())
    action = policy.predict(np.array([0.1, 0.0, 0.0, 0.0]))
    assert action.shape == (1,) and -1.0 <= action[0] <= 1.0
    # 0.1 rad of lean gives the LQR's command, in units of the 3 m/s action scale
    expected = -L.upkie_balancer().gain[0, 0] * 0.1 / 3.0
    assert action[0] == pytest.approx(expected, rel=1e-5)
    with pytest.raises(ValueError, match=r"\(B, 1\)"):
        ControllerPolicy(lambda obs: np.zeros(len(obs))).predict(np.zeros((2, 4)))
