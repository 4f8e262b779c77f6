"""Dynamic programming: finite MDPs, discretization of continuous systems, value and policy iteration.

Modules, one job each:

- :mod:`~course_lib.dp.mdp`: the finite MDP type (sparse fixed-fan-out transitions, validation).
- :mod:`~course_lib.dp.kernels`: compiled Bellman sweeps (why not numpy or scipy CSR: see there).
- :mod:`~course_lib.dp.solvers`: value iteration, Q-value iteration, policy evaluation, policy
  iteration, modified policy iteration, greedy policies.
- :mod:`~course_lib.dp.grid`: regular grids and multilinear interpolation.
- :mod:`~course_lib.dp.discretize`: a continuous system on a grid -> a finite MDP.
- :mod:`~course_lib.dp.systems`: pendulum swing-up, cart-pole balance, gridworld.
- :mod:`~course_lib.dp.controller`: greedy controllers on the continuous system, rollouts.
- :mod:`~course_lib.dp.animation`: pendulum frames for :mod:`course_lib.viz.animation`.
- :mod:`~course_lib.dp.bench`: the ``course bench dp`` benchmark.
"""

from course_lib.dp.controller import GreedyController, run_on_gym_pendulum, simulate
from course_lib.dp.discretize import DiscretizedSystem, discretize
from course_lib.dp.grid import Grid
from course_lib.dp.mdp import FiniteMDP
from course_lib.dp.solvers import (
    DPResult,
    bellman_backup,
    bellman_optimality,
    bellman_residual,
    greedy_policy,
    modified_policy_iteration,
    policy_evaluation,
    policy_iteration,
    q_value_iteration,
    value_iteration,
)
from course_lib.dp.systems import cartpole_balance, gridworld, pendulum_swingup

__all__ = [
    "DPResult",
    "DiscretizedSystem",
    "FiniteMDP",
    "GreedyController",
    "Grid",
    "bellman_backup",
    "bellman_optimality",
    "bellman_residual",
    "cartpole_balance",
    "discretize",
    "greedy_policy",
    "gridworld",
    "modified_policy_iteration",
    "pendulum_swingup",
    "policy_evaluation",
    "policy_iteration",
    "q_value_iteration",
    "run_on_gym_pendulum",
    "simulate",
    "value_iteration",
]
