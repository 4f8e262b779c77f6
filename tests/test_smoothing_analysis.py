"""Bias of the estimators at a discontinuity, and the zero gradient of the cube before contact."""

import numpy as np

from course_lib.smoothing import analysis
from course_lib.smoothing.cube import CubeLiftProblem


def test_first_order_is_biased_near_a_jump_and_zero_order_is_not():
    sigma = 0.2
    for u, fo_biased in ((0.05, True), (2.0, False)):
        zo, fo = analysis.estimates_1d(
            analysis.step_with_slope, analysis.step_with_slope_grad, u, sigma, 64, 2000, rng=0
        )
        exact = analysis.step_with_slope_smoothed_grad(u, sigma)
        zo_bias, zo_std = analysis.bias_and_std(zo, exact)
        fo_bias, fo_std = analysis.bias_and_std(fo, exact)
        assert zo_bias < 5 * zo_std / np.sqrt(2000)
        assert fo_std < zo_std  # first order is always the less noisy one
        assert (fo_bias > 1.0) == fo_biased


def test_cube_loss_is_flat_before_contact():
    cube = CubeLiftProblem()
    basis = np.eye(8).reshape(8, *cube.shape) * 1e-3
    values = np.concatenate([cube.batch_loss(basis), cube.batch_loss(-basis)])
    assert np.all(values == values[0])  # the fingers never touch the cube: zero gradient
    assert abs(values[0] - 1.0) < 1e-3
