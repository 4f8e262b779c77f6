"""Smoothed-gradient estimators against closed-form Gaussian smoothing; schedules; seeds."""

import numpy as np
import pytest

from course_lib.smoothing import closed_form as cf
from course_lib.smoothing import schedules
from course_lib.smoothing.estimators import (
    blended_gradient,
    first_order_gradient,
    first_order_hessian,
    zero_order_gradient,
    zero_order_hessian,
)

U = np.array([-0.7, 0.1, 0.4])
SIGMA = 0.5


def relu_grad_batch(points):
    return (points > 0).astype(float)


@pytest.mark.parametrize("antithetic", [False, True])
@pytest.mark.parametrize(
    "fn, expected",
    [
        (lambda p: cf.quadratic(p, 1.0), cf.quadratic_smoothed_gradient(U, SIGMA, 1.0)),
        (cf.relu, cf.relu_smoothed_gradient(U, SIGMA)),
        (cf.step, cf.step_smoothed_gradient(U, SIGMA)),
    ],
)
def test_zero_order_is_unbiased(fn, expected, antithetic):
    estimate = zero_order_gradient(fn, U, SIGMA, 200_000, rng=0, antithetic=antithetic)
    np.testing.assert_allclose(estimate, expected, atol=0.02)


def test_first_order_is_unbiased_on_relu_and_biased_on_a_step():
    estimate = first_order_gradient(relu_grad_batch, U, SIGMA, 100_000, rng=1)
    np.testing.assert_allclose(estimate, cf.relu_smoothed_gradient(U, SIGMA), atol=0.01)
    # The exact gradient of a step is 0 almost everywhere: first order sees nothing.
    step_fo = first_order_gradient(np.zeros_like, U, SIGMA, 1000, rng=1)
    assert np.all(step_fo == 0) and np.all(cf.step_smoothed_gradient(U, SIGMA) > 0.25)


def test_baseline_removes_the_variance_of_the_loss_level():
    def shifted(points):
        return 1000.0 + cf.quadratic(points)

    def spread(**kw):
        runs = [zero_order_gradient(shifted, U, SIGMA, 100, rng=s, **kw) for s in range(30)]
        return np.std(runs, axis=0).mean()

    assert spread(baseline=False) > 50 * spread(baseline=True)
    assert spread(antithetic=True) < spread(baseline=True)


def test_variance_falls_with_the_sample_count():
    def spread(n):
        return np.std(
            [zero_order_gradient(cf.step, U, SIGMA, n, rng=s) for s in range(40)], 0
        ).mean()

    assert spread(1000) < 0.2 * spread(10)


def test_seeds_are_respected():
    a = zero_order_gradient(cf.relu, U, SIGMA, 50, rng=7)
    np.testing.assert_array_equal(a, zero_order_gradient(cf.relu, U, SIGMA, 50, rng=7))
    assert not np.array_equal(a, zero_order_gradient(cf.relu, U, SIGMA, 50, rng=8))
    b = first_order_gradient(relu_grad_batch, U, SIGMA, 50, np.random.default_rng(3))
    np.testing.assert_array_equal(b, first_order_gradient(relu_grad_batch, U, SIGMA, 50, 3))


def test_estimators_keep_the_shape_of_the_controls():
    u = np.zeros((4, 2))
    grad = zero_order_gradient(lambda p: cf.quadratic(p.reshape(len(p), -1)), u, 0.1, 8, rng=0)
    assert grad.shape == (4, 2)


def test_hessian_estimators_on_a_quadratic():
    a = np.diag([1.0, 2.0, 3.0])

    def loss(points):
        return 0.5 * np.einsum("ni,ij,nj->n", points, a, points)

    zo = zero_order_hessian(loss, U, 0.3, 200_000, rng=0)
    fo = first_order_hessian(lambda p: p @ a, U, 0.3, 20_000, rng=0)
    np.testing.assert_allclose(zo, a, atol=0.1)
    np.testing.assert_allclose(fo, a, atol=0.05)


def test_blend_interpolates():
    zo = blended_gradient(cf.relu, relu_grad_batch, U, SIGMA, 50_000, alpha=0.5, rng=0)
    np.testing.assert_allclose(zo, cf.relu_smoothed_gradient(U, SIGMA), atol=0.03)
    with pytest.raises(ValueError, match="alpha"):
        blended_gradient(cf.relu, relu_grad_batch, U, SIGMA, 10, alpha=2.0)


def test_schedules():
    geo = schedules.geometric(2.0, decay=0.5, sigma_min=0.1)
    assert [geo(k) for k in range(6)] == [2.0, 1.0, 0.5, 0.25, 0.125, 0.1]
    assert schedules.power(1.0, 0.8)(9) == pytest.approx(10**-0.8)
    assert schedules.constant(0.3)(100) == 0.3
    with pytest.raises(ValueError, match="decay"):
        schedules.geometric(1.0, decay=1.5)


def test_bad_inputs():
    with pytest.raises(ValueError, match="sigma"):
        zero_order_gradient(cf.relu, U, 0.0, 10)
    with pytest.raises(ValueError, match="num_samples"):
        zero_order_gradient(cf.relu, U, 0.1, 0)
    with pytest.raises(ValueError, match="even"):
        zero_order_gradient(cf.relu, U, 0.1, 3, antithetic=True)
    with pytest.raises(ValueError, match="loss_fn must map"):
        zero_order_gradient(lambda p: p, U, 0.1, 4)
    with pytest.raises(TypeError, match="rng"):
        zero_order_gradient(cf.relu, U, 0.1, 4, rng="seed")
