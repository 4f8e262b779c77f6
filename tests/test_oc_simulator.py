"""The Pinocchio simulator: exact gradients (adjoint vs finite differences), dry friction, batching."""

import numpy as np
import pytest

from course_lib.oc.adjoint import finite_difference_gradient
from course_lib.oc.models import CartPoleParams, cartpole_model
from course_lib.oc.optimize import minimize
from course_lib.oc.simulator import Simulator
from course_lib.oc.tasks import dry_friction_cartpole, pendulum_task, smooth_cartpole


def relative_error(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("seed", [0, 1])
def test_adjoint_gradient_matches_finite_differences_on_smooth_cartpole(seed):
    task = smooth_cartpole(horizon=30)
    task.alpha = 1e-3
    u = np.random.default_rng(seed).normal(scale=2.0, size=task.shape)
    _, grad = task.loss_and_grad(u)
    assert relative_error(grad, finite_difference_gradient(task.loss, u)) < 1e-6


def test_adjoint_gradient_matches_finite_differences_while_sliding():
    task = dry_friction_cartpole(horizon=20)
    u = np.random.default_rng(3).normal(scale=4.0, size=task.shape)
    _, grad = task.loss_and_grad(u)
    assert relative_error(grad, finite_difference_gradient(task.loss, u)) < 1e-6


def test_pendulum_gradient_matches_finite_differences():
    task = pendulum_task(horizon=25)
    u = np.random.default_rng(4).normal(size=task.shape)
    assert relative_error(task.grad(u), finite_difference_gradient(task.loss, u)) < 1e-6


def test_step_jacobians_match_finite_differences_when_sticking():
    sim = dry_friction_cartpole().sim
    q, v, u = np.array([0.3, 2.5]), np.array([0.0, 0.7]), np.array([0.5])
    _, _, fx, fu = sim.step_derivatives(q, v, u)
    z0, eps = np.concatenate([q, v, u]), 1e-6
    numeric = np.empty((4, 5))
    for i in range(5):
        plus, minus = z0.copy(), z0.copy()
        plus[i] += eps
        minus[i] -= eps
        forward = [np.concatenate(sim.step(z[:2], z[2:4], z[4:])) for z in (plus, minus)]
        numeric[:, i] = (forward[0] - forward[1]) / (2 * eps)
    np.testing.assert_allclose(np.hstack([fx, fu]), numeric, atol=1e-6)
    assert np.all(fu == 0.0)  # the force is absorbed by friction


def test_dry_friction_sticks_and_its_gradient_is_exactly_zero():
    task = dry_friction_cartpole()
    for u in (task.zeros(), np.full(task.shape, 1.5), np.linspace(-2, 2, task.horizon)[:, None]):
        q_final, v_final = task.final_state(u)
        assert q_final[0] == 0.0 and v_final[0] == 0.0
        _, grad = task.loss_and_grad(u)
        np.testing.assert_array_equal(grad, 2 * task.alpha * u)  # only the regularizer
    result = minimize(task.loss_and_grad, task.zeros(), method="gd", lr=10.0, iterations=20)
    assert np.all(result.losses == result.losses[0]) and np.all(result.u == 0.0)


def test_batched_cartpole_matches_pinocchio():
    rng = np.random.default_rng(5)
    for task in (smooth_cartpole(), dry_friction_cartpole()):
        controls = rng.normal(scale=5.0, size=(8, *task.shape))
        exact = np.array([task.loss(u) for u in controls])
        np.testing.assert_allclose(task.batch_loss(controls), exact, rtol=1e-9, atol=1e-12)


def test_adam_moves_the_smooth_cartpole_to_its_target():
    task = smooth_cartpole()
    result = minimize(task.loss_and_grad, task.zeros(), method="adam", lr=0.5, iterations=150)
    assert result.losses[-1] < 0.05 * result.losses[0]


def test_bad_inputs_raise_clear_errors():
    sim = Simulator(cartpole_model(CartPoleParams()))
    with pytest.raises(ValueError, match="u must have shape"):
        sim.step(np.zeros(2), np.zeros(2), np.zeros(3))
    task = smooth_cartpole(horizon=5)
    with pytest.raises(ValueError, match="controls must have shape"):
        task.loss(np.zeros((4, 1)))
    with pytest.raises(ValueError, match="NaN"):
        task.loss(np.full((5, 1), np.nan))
    with pytest.raises(ValueError, match="pole_mass"):
        CartPoleParams(pole_mass=-1.0)


def test_gauss_newton_jacobian_and_fast_convergence():
    from course_lib.oc.gauss_newton import gauss_newton, terminal_jacobian

    task = smooth_cartpole(horizon=30)
    u = np.random.default_rng(6).normal(size=task.shape)
    _, jac = terminal_jacobian(task, u)
    for i in range(task.horizon):
        plus, minus = u.copy(), u.copy()
        plus[i] += 1e-6
        minus[i] -= 1e-6
        numeric = (task.final_state(plus)[0] - task.final_state(minus)[0]) / 2e-6
        np.testing.assert_allclose(jac[:, i, 0], numeric, rtol=1e-5, atol=1e-9)
    task = smooth_cartpole()
    result = gauss_newton(task, task.zeros(), iterations=8)
    adam = minimize(task.loss_and_grad, task.zeros(), method="adam", lr=0.5, iterations=200)
    assert task.loss(result.u) <= 1.05 * adam.losses[-1]  # 8 iterations against 200
    stuck = gauss_newton(dry_friction_cartpole(), dry_friction_cartpole().zeros(), iterations=5)
    assert np.all(stuck.u == 0.0)
