"""Greedy controllers that run a grid value function on the continuous system.

Two ways to act at a state ``x`` that is not a grid point:

- ``"lookahead"`` (default): simulate one step for every action and pick
  ``argmax_a r(x, u_a) + gamma V(f(x, u_a))`` with ``V`` interpolated on the grid. This is the
  greedy policy of the Bellman equation evaluated at ``x`` itself.
- ``"q"``: interpolate each action's Q-values (``Q = R + gamma P V`` on the grid) at ``x`` and
  pick the largest; cheaper (no simulation) but coarser.
"""

from __future__ import annotations

import numpy as np

from course_lib.dp.discretize import DiscretizedSystem
from course_lib.dp.solvers import bellman_backup

MODES = ("lookahead", "q")


class GreedyController:
    """Greedy policy of a value function ``V`` of a :class:`DiscretizedSystem`, on continuous states.

    Args:
        system: the discretized system whose MDP ``values`` solves.
        values: ``(S,)`` values of the MDP's states.
        mode: ``"lookahead"`` or ``"q"`` (module docstring).

    Calling the controller on states ``(..., d)`` returns the controls ``(...)`` (e.g. torques).
    """

    def __init__(self, system: DiscretizedSystem, values: np.ndarray, mode: str = "lookahead"):
        if mode not in MODES:
            raise ValueError(f"GreedyController: mode must be one of {MODES}, got {mode!r}")
        self.system = system
        self.values = system.mdp.check_values(values, "values")
        self.mode = mode
        self.q_values = bellman_backup(system.mdp, self.values) if mode == "q" else None

    def action_index(self, x: np.ndarray) -> np.ndarray:
        """Index ``(...)`` of the greedy action at states ``x`` (``(..., d)``)."""
        sys = self.system
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (sys.grid.ndim,):
            raise ValueError(
                f"GreedyController: states must have shape (..., {sys.grid.ndim}), got {x.shape}"
            )
        S = sys.grid.size
        if self.mode == "q":
            q = sys.grid.interpolate(self.q_values[:S].T, x)  # (A, ...)
            return np.argmax(q, axis=0)
        A = sys.actions.size
        xs = np.broadcast_to(x[..., None, :], x.shape[:-1] + (A, x.shape[-1]))
        us = np.broadcast_to(sys.actions, x.shape[:-1] + (A,))
        nxt = sys.step(xs, us)
        future = sys.grid.interpolate(self.values[:S], nxt)
        if sys.failure is not None:
            future = np.where(sys.failure(nxt), self.values[S], future)
        q = sys.reward(xs, us) + sys.discount * future
        return np.argmax(q, axis=-1)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.system.actions[self.action_index(x)]


def simulate(system: DiscretizedSystem, controller, x0: np.ndarray, steps: int) -> dict:
    """Run ``controller`` on the continuous dynamics of ``system`` from states ``x0`` (``(N, d)``).

    Returns a dict of ``states`` ``(steps + 1, N, d)``, ``actions`` ``(steps, N)`` and ``rewards``
    ``(steps, N)``; with a ``failure`` predicate also ``alive`` ``(steps + 1, N)`` (False from the
    first failed state on; the simulation keeps going so that shapes stay fixed).
    """
    x = np.atleast_2d(np.asarray(x0, dtype=float))
    states, actions, rewards = [x], [], []
    alive = [np.ones(x.shape[0], bool)]
    for _ in range(int(steps)):
        u = controller(x)
        rewards.append(system.reward(x, u))
        x = system.step(x, u)
        actions.append(u)
        states.append(x)
        if system.failure is not None:
            alive.append(alive[-1] & ~system.failure(x))
    out = {"states": np.stack(states), "actions": np.stack(actions), "rewards": np.stack(rewards)}
    if system.failure is not None:
        out["alive"] = np.stack(alive)
    return out


def run_on_gym_pendulum(
    controller, *, steps: int = 200, initial_state=(np.pi, 0.0), seed: int = 0
) -> dict:
    """Run a pendulum controller on Gymnasium's own ``Pendulum-v1`` from ``initial_state``.

    The env is reset with ``seed`` and its state then set to ``initial_state`` (``[theta, theta_dot]``,
    default hanging at rest). Returns ``states`` ``(steps + 1, 2)`` (theta wrapped to [-pi, pi)),
    ``torques`` ``(steps,)`` and ``rewards`` ``(steps,)``.
    """
    import gymnasium as gym

    from course_lib.envs.pendulum import state_from_observation

    env = gym.make("Pendulum-v1", max_episode_steps=steps)
    try:
        env.reset(seed=seed)
        env.unwrapped.state = np.array(initial_state, dtype=float)
        obs = env.unwrapped._get_obs()
        states, torques, rewards = [state_from_observation(obs)], [], []
        for _ in range(int(steps)):
            u = float(controller(states[-1]))
            obs, r, terminated, truncated, _ = env.step(np.array([u], dtype=np.float32))
            states.append(state_from_observation(obs))
            torques.append(u)
            rewards.append(r)
            if terminated or truncated:
                break
    finally:
        env.close()
    return {"states": np.array(states), "torques": np.array(torques), "rewards": np.array(rewards)}
