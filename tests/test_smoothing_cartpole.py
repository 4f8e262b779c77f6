"""Done-when checks: smoothing moves the dry-friction cart-pole; the KL variant shrinks its sigma."""

import numpy as np

from course_lib.oc.optimize import minimize
from course_lib.oc.tasks import dry_friction_cartpole
from course_lib.smoothing import closed_form as cf
from course_lib.smoothing import schedules
from course_lib.smoothing.gaussian import GibbsGaussian, gibbs_minimize, kl_gradients
from course_lib.smoothing.optimize import smoothed_minimize


def test_gradient_descent_is_stuck_but_zero_order_smoothing_reaches_the_target():
    task = dry_friction_cartpole()
    stuck = minimize(task.loss_and_grad, task.zeros(), method="gd", lr=1.0, iterations=200)
    assert np.all(stuck.grad_norms == 0.0) and stuck.losses[-1] == stuck.losses[0]
    smoothed = smoothed_minimize(
        task.batch_loss,
        task.zeros(),
        schedules.geometric(3.0, 0.99, 0.1),
        iterations=200,
        num_samples=32,
        lr=0.3,
        rng=0,
    )
    assert task.loss(smoothed.u) <= stuck.losses[0] / 5


def test_first_order_smoothing_also_escapes_the_stiction():
    task = dry_friction_cartpole(horizon=30)

    def batch_grad(points):
        return np.stack([task.grad(u) for u in points])

    result = smoothed_minimize(
        task.batch_loss,
        task.zeros(),
        schedules.geometric(3.0, 0.98, 0.1),
        iterations=60,
        num_samples=4,
        lr=0.5,
        estimator="first_order",
        grad_fn=batch_grad,
        rng=0,
    )
    assert task.loss(result.u) < 0.5 * task.loss(task.zeros())


def test_kl_sigma_gradient_is_the_derivative_of_the_smoothed_loss():
    # For a quadratic ||u||^2 in d dims, E[L(mu + sigma eps)] = ||mu||^2 + d sigma^2,
    # so dF/dlog sigma = 2 d sigma^2 - tau d.
    mu, sigma, tau = np.array([0.5, -1.0, 2.0]), 0.7, 0.1
    _, g, _ = kl_gradients(cf.quadratic, mu, sigma, tau, 400_000, rng=0)
    assert abs(g - (2 * 3 * sigma**2 - tau * 3)) < 0.05


def test_learned_sigma_grows_on_the_plateau_then_shrinks_as_it_converges():
    def toy(points):
        return cf.plateau(points.reshape(len(points), -1))

    settings = GibbsGaussian(tau=1e-3, sigma0=0.5, lr_mu=0.05, lr_log_sigma=0.05, num_samples=16)
    result = gibbs_minimize(toy, np.array([-2.0]), settings, 300, rng=0)
    assert result.sigmas.max() > 2 * settings.sigma0  # widens until it feels the slope
    assert abs(result.u[0] - 2.0) < 0.1
    assert result.sigmas[-1] < 0.2 * result.sigmas.max()


def test_learned_sigma_shrinks_on_the_dry_friction_cartpole():
    task = dry_friction_cartpole()
    settings = GibbsGaussian(tau=1e-4, sigma0=3.0, lr_mu=0.3, lr_log_sigma=0.02, num_samples=32)
    result = gibbs_minimize(task.batch_loss, task.zeros(), settings, 300, rng=0)
    assert result.losses[-1] < 0.1 * result.losses[0]
    assert result.sigmas[-1] < 0.5 * result.sigmas.max()
