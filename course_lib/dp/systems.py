"""The course's discretized systems: pendulum swing-up, cart-pole balance, and a small gridworld.

- :func:`pendulum_swingup`: Gymnasium's ``Pendulum-v1`` (torque at most 2 N m, too weak to lift
  the pendulum directly), on an (angle, angular velocity) grid, reward ``-cost`` of Pendulum-v1.
- :func:`cartpole_balance`: Gymnasium's ``CartPole-v1`` around upright on a 4-D grid; falling
  (|theta| > 12 deg or |x| > 2.4 m) leads to an absorbing terminal state; reward 1 per step.
- :func:`gridworld`: a slippery maze from a list of strings, for intuition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.dp.discretize import DiscretizedSystem, discretize
from course_lib.dp.grid import Grid
from course_lib.dp.mdp import FiniteMDP
from course_lib.envs import pendulum
from course_lib.envs.cartpole import CartPoleParams
from course_lib.envs.cartpole import cartpole_step as envs_cartpole_step

CARTPOLE = CartPoleParams()  # Gymnasium's CartPole-v1 constants
CARTPOLE_THETA_LIMIT = 12 * 2 * np.pi / 360  # rad
CARTPOLE_X_LIMIT = 2.4  # m


def pendulum_swingup(
    n_theta: int = 201,
    n_omega: int = 201,
    n_torques: int = 5,
    discount: float = 0.99,
    *,
    dtype=np.float64,
) -> DiscretizedSystem:
    """Pendulum-v1 on an ``n_theta x n_omega`` grid with ``n_torques`` torques in ``[-2, 2]`` N m.

    The angle axis is periodic over ``[-pi, pi)`` (rad, 0 upright), the velocity axis spans
    ``[-8, 8]`` rad/s (Pendulum-v1 clips the velocity there). States are ``i_theta * n_omega + i_omega``.
    """
    grid = Grid(
        low=[-np.pi, -pendulum.MAX_SPEED],
        high=[np.pi, pendulum.MAX_SPEED],
        counts=(n_theta, n_omega),
        periodic=(True, False),
        names=("angle theta (rad)", "angular velocity (rad/s)"),
    )
    torques = np.linspace(-pendulum.MAX_TORQUE, pendulum.MAX_TORQUE, n_torques)
    return discretize(
        pendulum.pendulum_step, pendulum.pendulum_reward, grid, torques, discount, dtype=dtype
    )


def cartpole_step(state: np.ndarray, force: np.ndarray) -> np.ndarray:
    """CartPole-v1's step (:func:`course_lib.envs.cartpole.cartpole_step`) for any batch shape.

    Args:
        state: ``(..., 4)`` ``[x (m), x_dot (m/s), theta (rad), theta_dot (rad/s)]``.
        force: ``(...)`` horizontal force on the cart (N).
    """
    state = np.asarray(state, dtype=float)
    if state.shape[-1:] != (4,):
        raise ValueError(f"a cart-pole state has 4 entries, got shape {state.shape}")
    force = np.broadcast_to(np.asarray(force, dtype=float), state.shape[:-1])
    flat = envs_cartpole_step(state.reshape(-1, 4), force.reshape(-1), CARTPOLE)
    return np.ascontiguousarray(flat).reshape(state.shape)


def cartpole_failed(state: np.ndarray) -> np.ndarray:
    """CartPole-v1's termination: ``|x| > 2.4`` m or ``|theta| > 12`` deg; ``(..., 4) -> (...)``."""
    state = np.asarray(state, dtype=float)
    return (np.abs(state[..., 0]) > CARTPOLE_X_LIMIT) | (
        np.abs(state[..., 2]) > CARTPOLE_THETA_LIMIT
    )


def cartpole_balance(
    counts=(11, 11, 17, 17),
    discount: float = 0.99,
    *,
    max_x_dot: float = 2.0,
    max_theta_dot: float = 2.5,
    forces=(-CARTPOLE.force_mag, CARTPOLE.force_mag),
    dtype=np.float64,
) -> DiscretizedSystem:
    """CartPole-v1 around upright on a ``counts`` grid over ``(x, x_dot, theta, theta_dot)``.

    The grid spans the termination box in ``x`` and ``theta`` and ``[-max, max]`` in the velocities
    (faster states are clamped to the boundary). Reward 1 per step before falling, as in CartPole-v1;
    the values count discounted steps survived.
    """
    grid = Grid(
        low=[-CARTPOLE_X_LIMIT, -max_x_dot, -CARTPOLE_THETA_LIMIT, -max_theta_dot],
        high=[CARTPOLE_X_LIMIT, max_x_dot, CARTPOLE_THETA_LIMIT, max_theta_dot],
        counts=tuple(counts),
        names=("cart position (m)", "cart velocity (m/s)", "pole angle (rad)", "pole rate (rad/s)"),
    )
    return discretize(
        cartpole_step,
        lambda x, u: np.ones(np.shape(u)),
        grid,
        forces,
        discount,
        failure=cartpole_failed,
        dtype=dtype,
    )


MOVES = np.array([[-1, 0], [0, 1], [1, 0], [0, -1]])  # up, right, down, left (row, column)
MOVE_NAMES = ("up", "right", "down", "left")


@dataclass(frozen=True, eq=False)
class GridWorld:
    """A maze MDP and how its states map to cells.

    Attributes:
        mdp: the MDP (actions up, right, down, left).
        cells: ``(S, 2)`` (row, column) of each state.
        shape: ``(rows, columns)`` of the maze.
        layout: the maze's strings.
    """

    mdp: FiniteMDP
    cells: np.ndarray
    shape: tuple[int, int]
    layout: tuple[str, ...]

    def as_image(self, values: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """``(rows, columns)`` array of per-state ``values`` (``fill`` on walls)."""
        image = np.full(self.shape, fill, dtype=float)
        image[self.cells[:, 0], self.cells[:, 1]] = values
        return image


def gridworld(
    layout=("#######", "#....G#", "#.#.#X#", "#.....#", "#######"),
    *,
    slip: float = 0.1,
    discount: float = 0.95,
    step_reward: float = -1.0,
    goal_reward: float = 0.0,
    pit_reward: float = -20.0,
) -> GridWorld:
    """A slippery maze: ``#`` wall, ``.`` free, ``G`` goal and ``X`` pit (both terminal).

    Each move goes the intended way with probability ``1 - slip`` and sideways (either
    perpendicular direction) with ``slip / 2`` each; moving into a wall stays put. Every move from a
    free cell earns ``step_reward``; a terminal cell's value is its reward.
    """
    chars = np.array([list(row) for row in layout])
    if chars.ndim != 2:
        raise ValueError("gridworld: every row of the layout must have the same length")
    if not 0 <= slip <= 1:
        raise ValueError(f"gridworld: slip must be a probability, got {slip}")
    unknown = set(np.unique(chars)) - set("#.GXS")
    if unknown:
        raise ValueError(f"gridworld: unknown layout characters {sorted(unknown)} (use # . G X S)")
    cells = np.argwhere(chars != "#")
    state_of = -np.ones(chars.shape, dtype=np.int64)
    state_of[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    kinds = chars[cells[:, 0], cells[:, 1]]
    # successors for (intended, left-slip, right-slip) of each (state, action)
    directions = np.stack([np.arange(4), (np.arange(4) + 3) % 4, (np.arange(4) + 1) % 4], axis=-1)
    target = cells[:, None, None, :] + MOVES[directions][None]  # (S, 4, 3, 2)
    inside = (
        (target[..., 0] >= 0)
        & (target[..., 0] < chars.shape[0])
        & (target[..., 1] >= 0)
        & (target[..., 1] < chars.shape[1])
    )
    rows = np.clip(target[..., 0], 0, chars.shape[0] - 1)
    cols = np.clip(target[..., 1], 0, chars.shape[1] - 1)
    nxt = np.where(inside, state_of[rows, cols], -1)
    stay = np.broadcast_to(np.arange(len(cells))[:, None, None], nxt.shape)
    next_index = np.where(nxt >= 0, nxt, stay)
    weights = np.broadcast_to(np.array([1 - slip, slip / 2, slip / 2]), next_index.shape)
    terminal = np.isin(kinds, ["G", "X"])
    reward = np.where(kinds == "G", goal_reward, np.where(kinds == "X", pit_reward, step_reward))
    rewards = np.repeat(reward[:, None], 4, axis=1)
    mdp = FiniteMDP(next_index.astype(np.int32), weights, rewards, discount, terminal)
    return GridWorld(mdp, cells, chars.shape, tuple(layout))
