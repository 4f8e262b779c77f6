"""The finite MDP type: validation messages, dense round trip, grid interpolation."""

import numpy as np
import pytest

from course_lib.dp import FiniteMDP, Grid


def random_dense_mdp(rng, S=6, A=3, discount=0.9):
    P = rng.random((A, S, S)) * (rng.random((A, S, S)) < 0.5)
    P[:, np.arange(S), np.arange(S)] += 0.1
    P /= P.sum(axis=-1, keepdims=True)
    return P, rng.standard_normal((S, A))


def test_dense_round_trip():
    P, R = random_dense_mdp(np.random.default_rng(0))
    mdp = FiniteMDP.from_dense(P, R, 0.9)
    np.testing.assert_allclose(mdp.to_dense(), P, atol=1e-15)
    np.testing.assert_allclose(mdp.to_csr().toarray().reshape(6, 3, 6).transpose(1, 0, 2), P)


def test_rows_not_summing_to_one_are_rejected():
    P, R = random_dense_mdp(np.random.default_rng(1))
    P[2, 4] *= 0.9
    with pytest.raises(ValueError, match=r"\(state 4, action 2\) sum to 0.9"):
        FiniteMDP.from_dense(P, R, 0.9)


def test_negative_probabilities_are_rejected():
    idx = np.zeros((2, 1, 2), dtype=np.int32)
    w = np.array([[[1.2, -0.2]], [[1.0, 0.0]]])
    with pytest.raises(ValueError, match="negative transition probability -0.2"):
        FiniteMDP(idx, w, np.zeros((2, 1)), 0.9)


def test_discount_one_needs_reachable_terminal_states():
    P, R = random_dense_mdp(np.random.default_rng(2))
    with pytest.raises(ValueError, match="discount of 1 needs terminal states"):
        FiniteMDP.from_dense(P, R, 1.0)
    # two absorbing states, only state 1 terminal: state 0 can never reach it
    P = np.array([[[1.0, 0.0], [0.0, 1.0]]])
    with pytest.raises(ValueError, match="cannot reach a terminal state"):
        FiniteMDP.from_dense(P, np.zeros((2, 1)), 1.0, terminal=np.array([False, True]))
    P = np.array([[[0.5, 0.5], [0.0, 1.0]]])
    mdp = FiniteMDP.from_dense(P, np.zeros((2, 1)), 1.0, terminal=np.array([False, True]))
    assert mdp.discount == 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"discount": 1.5}, "discount must be in"),
        ({"rewards": np.zeros((3, 2))}, "rewards must have shape"),
        ({"terminal": np.zeros(3)}, "terminal must be a bool array"),
        ({"next_index": np.full((2, 2, 1), 7, dtype=np.int32)}, "is not a state"),
    ],
)
def test_bad_fields_are_named(kwargs, message):
    fields = {
        "next_index": np.zeros((2, 2, 1), dtype=np.int32),
        "weights": np.ones((2, 2, 1)),
        "rewards": np.zeros((2, 2)),
        "discount": 0.9,
    }
    fields.update(kwargs)
    with pytest.raises(ValueError, match=message):
        FiniteMDP(**fields)


def test_multilinear_interpolation_is_exact_on_bilinear_functions():
    grid = Grid([-1.0, 0.0], [2.0, 5.0], (7, 11))
    f = lambda p: 1 + 2 * p[..., 0] - 3 * p[..., 1] + 0.5 * p[..., 0] * p[..., 1]  # noqa: E731
    x = np.random.default_rng(3).uniform([-1, 0], [2, 5], (100, 2))
    np.testing.assert_allclose(grid.interpolate(f(grid.points()), x), f(x), atol=1e-12)
    idx, w = grid.interpolation(x)
    assert idx.shape == (100, 4) and np.all(w >= 0)
    np.testing.assert_allclose(w.sum(axis=-1), 1.0)


def test_periodic_axis_wraps_and_bounded_axis_clamps():
    grid = Grid([-np.pi, -1.0], [np.pi, 1.0], (8, 3), periodic=(True, False))
    values = grid.points()[:, 0] ** 0 * np.repeat(np.arange(8.0), 3)
    # halfway between the last angle (index 7) and the first (index 0, wrapped)
    x = np.array([[np.pi - np.pi / 8, 5.0]])
    np.testing.assert_allclose(grid.interpolate(values, x), [3.5])
    idx, _ = grid.interpolation(x)
    assert set(idx.ravel() // 3) == {0, 7} and set(idx.ravel() % 3) == {1, 2}
