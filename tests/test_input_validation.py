"""Bad input is refused with one message naming what was wrong, and nothing on stderr (issue 27):
training configs check types as well as ranges, discount-1 MDPs that never terminate are refused
by the solvers, and a grid refuses to interpolate at NaN."""

import warnings

import numpy as np
import pytest

from course_lib.dp import FiniteMDP, Grid
from course_lib.dp.solvers import (
    modified_policy_iteration,
    policy_evaluation,
    policy_iteration,
    q_value_iteration,
    value_iteration,
)
from course_lib.rl.config import TrainConfig


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"num_envs": 2.5}, "num_envs must be an integer"),
        ({"n_steps": 3.7}, "n_steps must be an integer"),
        ({"num_envs": 2.0}, "num_envs must be an integer"),
        ({"seed": -1}, "seed must be >= 0"),
        ({"eval_seed": -3}, "eval_seed must be >= 0"),
        ({"num_envs": True}, "num_envs must be an integer"),  # a bool is not an int
        ({"total_episodes": 1.5}, "total_episodes must be an integer or None"),
        ({"normalize_obs": 1}, "normalize_obs must be True or False"),
        ({"hidden": (64, 32.5)}, "hidden must be a sequence of integers"),
        ({"learning_rate": "3e-4"}, "learning_rate must be a real number"),
        ({"algo": 3}, "algo must be a string"),
    ],
)
def test_train_config_checks_types_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"TrainConfig: {field}"):
        TrainConfig(**kwargs)


def test_train_config_keeps_good_values_and_normalizes_integers():
    config = TrainConfig(seed=np.int64(3), hidden=[32, 32], normalize_obs=np.bool_(True))
    assert type(config.seed) is int and config.seed == 3 and config.hidden == (32, 32)
    assert TrainConfig.from_dict(TrainConfig().to_dict()) == TrainConfig()


def _looping_mdp(loop_reward):
    """State 0: action 0 loops on itself with ``loop_reward``, action 1 ends (state 1 terminal)."""
    P = np.array([[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]])
    R = np.array([[loop_reward, 0.0], [0.0, 0.0]])
    return FiniteMDP.from_dense(P, R, 1.0, terminal=np.array([False, True]))


@pytest.mark.parametrize(
    "solve, message",
    [
        (lambda m: value_iteration(m, max_iterations=500), "value_iteration: with a discount of 1"),
        (lambda m: q_value_iteration(m, max_iterations=500), "q_value_iteration: with a discount"),
        (lambda m: modified_policy_iteration(m, max_iterations=50), "modified_policy_iteration"),
        (lambda m: policy_iteration(m), "policy_iteration: with a discount of 1"),
        (lambda m: policy_evaluation(m, np.array([0, 0])), "policy_evaluation: with a discount"),
    ],
)
def test_discount_one_mdp_with_a_rewarding_loop_is_refused_quietly(solve, message, capfd):
    """Before: value iteration ran its whole budget, policy iteration printed scipy's
    MatrixRankWarning on stderr."""
    mdp = _looping_mdp(1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any numpy/scipy warning fails the test
        with pytest.raises(ValueError, match=rf"{message}.*state 0"):
            solve(mdp)
    assert capfd.readouterr().err == ""


def test_discount_one_mdp_with_a_free_loop_is_solved():
    """A loop of reward 0 is fine (values 0); before, policy iteration started on the loop and
    raised a singular-system error after a warning on stderr."""
    mdp = _looping_mdp(0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = policy_iteration(mdp)
    np.testing.assert_array_equal(result.values, [0.0, 0.0])
    assert result.policy[0] == 1  # the start that terminates
    np.testing.assert_array_equal(value_iteration(mdp).values, [0.0, 0.0])
    costly = _looping_mdp(-1.0)
    np.testing.assert_array_equal(policy_iteration(costly).values, [0.0, 0.0])
    assert list(costly.proper_policy()[:1]) == [1]
    assert list(costly.states_never_terminating(np.array([0, 0]))) == [0]


def test_grid_interpolation_at_nan_raises_instead_of_warning(capfd):
    grid = Grid([0.0, -np.pi], [1.0, np.pi], (3, 4), periodic=(False, True))
    values = np.arange(12.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(
            ValueError, match=r"Grid.interpolation: point coordinate \(1, 0\) is NaN"
        ):
            grid.interpolate(values, np.array([[0.5, 0.0], [np.nan, 0.0]]))
        with pytest.raises(ValueError, match="infinite along the periodic dimension 1"):
            grid.interpolate(values, np.array([0.5, np.inf]))
        # an infinite coordinate on a bounded dimension is clamped, as documented
        assert grid.interpolate(values, np.array([np.inf, 0.0])) == grid.interpolate(
            values, np.array([1.0, 0.0])
        )
    assert capfd.readouterr().err == ""
