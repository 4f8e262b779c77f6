"""Lab 8's references and hidden checks (instructor edition only).

The public checks are in :mod:`course_lib.grading.lab08_learn_or_optimize`. The hidden checks
call the student's runners at a seed and budget drawn from the submission's grading seed, and
re-run the table's PPO rows of the seeds the public check leaves out (1 and 2).
"""

from __future__ import annotations

import functools
import time

import numpy as np

from course_lib.grading import lab08_learn_or_optimize as public
from course_lib.grading.checks import fresh_rng
from course_lib.grading.lab08_learn_or_optimize import (
    SEEDS,
    TARGET,
    call_runner,
    compare_with_rerun,
    rerun_ppo,
    rerun_smoothing,
    table_rows,
)

# ----------------------------------------------------------------------------------------------
# Reference implementations (what the lab's solution cells do)

# sigma0 above the 5.4 N stiction threshold, so that perturbed forces move the cart from the
# first iteration; a faster decay and a larger step than lecture 10's, which the measurements
# of the module docstring show reach the target in 40-60 iterations on seeds 0-2.
SIGMA0, DECAY, LR = 8.0, 0.97, 0.5
PPO_STEPS = 40_000


def _first(costs, steps):
    hit = np.nonzero(np.asarray(costs) <= TARGET)[0]
    return int(np.asarray(steps)[hit[0]]) if len(hit) else None


def reference_run_smoothing(seed, iterations=120):
    from course_lib.oc.tasks import cartpole_task
    from course_lib.smoothing import schedules
    from course_lib.smoothing.optimize import smoothed_minimize

    task = cartpole_task(friction_coefficient=0.5)
    start = time.perf_counter()
    result = smoothed_minimize(
        task.batch_loss,
        task.zeros(),
        schedules.geometric(SIGMA0, DECAY, 0.1),
        iterations=iterations,
        num_samples=1,
        lr=LR,
        estimator="first_order",
        grad_fn=task.batch_grad,
        rng=seed,
        show_progress=False,
    )
    seconds = time.perf_counter() - start
    return {
        "method": "first_order",
        "seed": seed,
        "iterations": iterations,
        "sigma0": SIGMA0,
        "decay": DECAY,
        "lr": LR,
        "steps_to_target": _first(result.losses, task.horizon * result.rollouts),
        "best_cost": float(result.losses.min()),
        "final_cost": float(task.loss(result.u)),
        "seconds": seconds,
    }


def reference_run_ppo(seed, total_timesteps):
    from course_lib.compare.learn_or_optimize import ppo_config
    from course_lib.compare.reach_env import policy_controls, register
    from course_lib.oc.tasks import cartpole_task
    from course_lib.rl import train

    task = cartpole_task(friction_coefficient=0.5)
    config = ppo_config(seed, total_timesteps).replace(env_id=register(), env_kwargs={"task": task})
    result = train(config, show_progress=False)
    evaluations = np.array(result.evaluations)
    costs = -evaluations[:, 2]
    return {
        "method": "ppo",
        "seed": seed,
        "total_timesteps": total_timesteps,
        "steps_to_target": _first(costs, evaluations[:, 0]),
        "best_cost": float(costs.min()),
        "final_cost": float(task.loss(policy_controls(result.policy, task))),
        "seconds": float(result.wall_time),
    }


@functools.lru_cache(maxsize=1)
def _reference_table() -> tuple:
    rows = []
    for seed in SEEDS:
        rows.append(reference_run_smoothing(seed))
        rows.append(reference_run_ppo(seed, PPO_STEPS))
    return tuple(rows)


def reference_results():
    """The study's table (computed once per process)."""
    return [dict(r) for r in _reference_table()]


grade_run_smoothing = public.grade_run_smoothing.extend(reference=reference_run_smoothing)
grade_run_ppo = public.grade_run_ppo.extend(reference=reference_run_ppo)
grade_study_results = public.grade_study_results.extend(reference=reference_results)

# ----------------------------------------------------------------------------------------------
# Hidden checks


@grade_run_smoothing.check(points=1, hidden=True, time_limit=30)
def a_fresh_seed_and_budget(student):
    rng = fresh_rng()
    seed, iterations = int(rng.integers(3, 2**31)), int(rng.integers(20, 81))
    what = f"run_smoothing({seed}, {iterations})"
    row = call_runner(student, "first_order", seed, iterations, what)
    compare_with_rerun(row, rerun_smoothing(row), what, wall_time=False)


@grade_run_ppo.check(points=1, hidden=True, time_limit=60, name="a fresh seed and budget")
def a_fresh_seed_and_budget_ppo(student):
    rng = fresh_rng()
    seed, steps = int(rng.integers(3, 2**31)), int(rng.integers(2, 6)) * 800
    what = f"run_ppo({seed}, {steps})"
    row = call_runner(student, "ppo", seed, steps, what)
    compare_with_rerun(row, rerun_ppo(row), what, wall_time=False)


@grade_study_results.check(points=2, hidden=True, time_limit=150)
def ppo_rows_of_seeds_1_and_2_are_reproduced(student):
    table = table_rows(student)
    for seed in SEEDS[1:]:
        row = table[("ppo", seed)]
        compare_with_rerun(row, rerun_ppo(row), f"ppo, seed {seed}")
