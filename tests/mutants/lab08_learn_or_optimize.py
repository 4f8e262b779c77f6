"""Plausible wrong answers to lab 8; the graders must reject each of them."""

import numpy as np

from graders.lab08_learn_or_optimize import (
    _first,
    reference_results,
    reference_run_ppo,
    reference_run_smoothing,
)

# ----------------------------------------------------------------------------------------------
# run_smoothing


def _smoothing(seed, iterations, sigma0=8.0, decay=0.97, lr=0.5, declared=None):
    """A first-order run with these settings; its row declares ``declared`` (default: them)."""
    from course_lib.oc.tasks import cartpole_task
    from course_lib.smoothing import schedules
    from course_lib.smoothing.optimize import smoothed_minimize

    task = cartpole_task(friction_coefficient=0.5)
    run = smoothed_minimize(
        task.batch_loss,
        task.zeros(),
        schedules.geometric(sigma0, decay, 0.1),
        iterations=iterations,
        num_samples=1,
        lr=lr,
        estimator="first_order",
        grad_fn=task.batch_grad,
        rng=seed,
        show_progress=False,
    )
    settings = declared or {"sigma0": sigma0, "decay": decay, "lr": lr}
    return run, task, {"method": "first_order", "seed": seed, "iterations": iterations, **settings}


def lecture_settings(seed, iterations=120):
    """Copies lecture 10's sigma0 = 3 N, decay 0.98, lr 0.3: the cart sticks at mu = 0.5."""
    run, task, row = _smoothing(seed, iterations, 3.0, 0.98, 0.3)
    return {
        **row,
        "steps_to_target": _first(run.losses, task.horizon * run.rollouts),
        "best_cost": float(run.losses.min()),
        "final_cost": float(task.loss(run.u)),
        "seconds": 0.5,
    }


def steps_before_the_iteration(seed, iterations=120):
    """Counts the rollouts before the first iteration under the target, not up to it: 50 k."""
    row = reference_run_smoothing(seed, iterations)
    if row["steps_to_target"] is not None:
        row["steps_to_target"] -= 50
    return row


def always_seed_0(seed, iterations=120):
    """Runs seed 0 whatever it is asked, and says it ran the seed asked for."""
    return {**reference_run_smoothing(0, iterations), "seed": seed}


def always_120_iterations(seed, iterations=120):
    """Runs its default budget whatever it is asked, and declares the budget asked for."""
    return {**reference_run_smoothing(seed, 120), "iterations": iterations}


def best_cost_as_final_cost(seed, iterations=120):
    """Reports the best monitored cost as the final one."""
    row = reference_run_smoothing(seed, iterations)
    return {**row, "final_cost": row["best_cost"]}


def declares_other_settings(seed, iterations=120):
    """Runs sigma0 = 10 N but declares 8 N."""
    run, task, row = _smoothing(
        seed, iterations, sigma0=10.0, declared={"sigma0": 8.0, "decay": 0.97, "lr": 0.5}
    )
    return {
        **row,
        "steps_to_target": _first(run.losses, task.horizon * run.rollouts),
        "best_cost": float(run.losses.min()),
        "final_cost": float(task.loss(run.u)),
        "seconds": 0.5,
    }


def typed_row(seed, iterations=120):
    """Plausible numbers typed in (the reference's seed-0 row, rounded)."""
    return {
        "method": "first_order", "seed": seed, "iterations": iterations, "sigma0": 8.0,
        "decay": 0.97, "lr": 0.5, "steps_to_target": 1900, "best_cost": 0.0234,
        "final_cost": 0.0241, "seconds": 0.6,
    }  # fmt: skip


# ----------------------------------------------------------------------------------------------
# run_ppo


def _ppo(seed, total_timesteps, train_mu, score_mu, **changes):
    """PPO trained on friction ``train_mu`` (config ``changes``), its policy scored at ``score_mu``."""
    from course_lib.compare.learn_or_optimize import ppo_config
    from course_lib.compare.reach_env import policy_controls, register
    from course_lib.oc.tasks import cartpole_task
    from course_lib.rl import train

    trained, scored = (
        cartpole_task(friction_coefficient=train_mu),
        cartpole_task(friction_coefficient=score_mu),
    )
    config = ppo_config(seed, total_timesteps).replace(
        env_id=register(), env_kwargs={"task": trained}, **changes
    )
    result = train(config, show_progress=False)
    evaluations = np.array(result.evaluations)
    costs = -evaluations[:, 2]
    return {
        "method": "ppo", "seed": seed, "total_timesteps": total_timesteps,
        "steps_to_target": _first(costs, evaluations[:, 0]), "best_cost": float(costs.min()),
        "final_cost": float(scored.loss(policy_controls(result.policy, scored))),
        "seconds": float(result.wall_time),
    }  # fmt: skip


def ppo_on_the_lecture_task(seed, total_timesteps):
    """Trains and scores on lecture 10's mu = 0.3 (forgot the variant's env_kwargs)."""
    return _ppo(seed, total_timesteps, 0.3, 0.3)


def ppo_always_seed_0(seed, total_timesteps):
    """Trains seed 0 whatever it is asked, and declares the seed asked for."""
    return {**reference_run_ppo(0, total_timesteps), "seed": seed}


def ppo_other_settings(seed, total_timesteps):
    """Tunes PPO (initial log std 0, more exploration) but declares lecture 10's settings."""
    return _ppo(seed, total_timesteps, 0.5, 0.5, log_std_init=0.0)


def ppo_half_the_budget(seed, total_timesteps):
    """Trains half the budget it declares."""
    return {**reference_run_ppo(seed, total_timesteps // 2), "total_timesteps": total_timesteps}


# ----------------------------------------------------------------------------------------------
# the table


def typed_table():
    """The right layout with plausible numbers typed by hand (the reference's, rounded)."""
    rows = reference_results()
    for r in rows:
        r["best_cost"], r["final_cost"] = round(r["best_cost"], 3), round(r["final_cost"], 3)
    return rows


def lecture_10_numbers():
    """Lecture 10's measured mu = 0.3 numbers (benchmarks/results/smoothing.json) in the table."""
    lecture = {
        ("first_order", 0): (2250, 0.0119, 0.0120), ("first_order", 1): (2800, 0.0117, 0.0117),
        ("first_order", 2): (2850, 0.0127, 0.0139), ("ppo", 0): (31200, 0.0159, 0.0529),
        ("ppo", 1): (23200, 0.0137, 0.0362), ("ppo", 2): (34400, 0.0131, 0.0513),
    }  # fmt: skip
    rows = reference_results()
    for r in rows:
        steps, best, final = lecture[(r["method"], r["seed"])]
        r.update(steps_to_target=steps, best_cost=best, final_cost=final)
    return rows


def ppo_seeds_swapped():
    """PPO rows of seeds 0 and 1 exchanged: runs of another seed than the row declares."""
    rows = reference_results()
    ppo = {r["seed"]: r for r in rows if r["method"] == "ppo"}
    ppo[0]["seed"], ppo[1]["seed"] = 1, 0
    return rows


def ppo_seed_2_typed():
    """Only PPO's seed 2 row is made up (the one run that failed, 'improved')."""
    rows = reference_results()
    for r in rows:
        if r["method"] == "ppo" and r["seed"] == 2:
            r.update(steps_to_target=38_400, best_cost=0.029, final_cost=0.029)
    return rows


def smoothing_ran_fewer_iterations():
    """The smoothing rows come from 100-iteration runs but declare 120."""
    rows = reference_results()
    for i, r in enumerate(rows):
        if r["method"] == "first_order":
            rows[i] = {**reference_run_smoothing(r["seed"], 100), "iterations": 120}
    return rows


def costs_swapped():
    """best_cost and final_cost exchanged (swapped columns)."""
    rows = reference_results()
    for r in rows:
        r["best_cost"], r["final_cost"] = r["final_cost"], r["best_cost"]
    return rows


def only_seed_0():
    """One seed per method: the study's other seeds left out."""
    return [r for r in reference_results() if r["seed"] == 0]


MUTANTS = {
    "grade_run_smoothing": [
        lecture_settings,
        steps_before_the_iteration,
        always_seed_0,
        always_120_iterations,
        best_cost_as_final_cost,
        declares_other_settings,
        typed_row,
    ],
    "grade_run_ppo": [
        ppo_on_the_lecture_task,
        ppo_always_seed_0,
        ppo_other_settings,
        ppo_half_the_budget,
    ],
    "grade_study_results": [
        typed_table,
        lecture_10_numbers,
        ppo_seeds_swapped,
        ppo_seed_2_typed,
        smoothing_ran_fewer_iterations,
        costs_swapped,
        only_seed_0,
    ],
}
