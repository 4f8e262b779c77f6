"""Learn or optimize? The dry-friction cart-pole task solved by smoothed trajectory optimization
and by PPO, measured the same way.

Both optimize the same thing: the open-loop loss ``L_T(u)`` of
:func:`course_lib.oc.tasks.dry_friction_cartpole` (PPO through
:mod:`course_lib.compare.reach_env`, whose episode return is ``-L_T``). A run *reaches the target*
the first time the cost of its current solution is at most ``target`` (default 0.02, about 1.3x
the best cost found): for smoothing, ``L(u_k)``; for PPO, the cost of its deterministic policy,
evaluated every ``eval_every`` env steps. **Simulator steps** count what the method needed
(rollouts x 50 steps; for PPO the training env steps) and not the monitoring rollouts. First-order
steps also compute derivatives and an adjoint pass, which is why wall time is reported too.
"""

from __future__ import annotations

import time

import numpy as np

from course_lib.oc.optimize import minimize
from course_lib.oc.tasks import dry_friction_cartpole
from course_lib.smoothing import schedules
from course_lib.smoothing.gaussian import GibbsGaussian, gibbs_minimize
from course_lib.smoothing.optimize import smoothed_minimize

TARGET = 0.02
METHODS = ("gradient_descent", "zero_order", "zero_order_antithetic", "first_order", "gibbs_kl")


def _row(method, seed, losses, steps, seconds, final_cost, target, derivatives=False) -> dict:
    """One result row: first step count and time at which ``losses <= target``."""
    losses = np.asarray(losses)
    hit = np.nonzero(losses <= target)[0]
    first = int(hit[0]) if len(hit) else None
    return {
        "method": method,
        "seed": seed,
        "reached": first is not None,
        "steps_to_target": None if first is None else int(steps[first]),
        "seconds_to_target": None if first is None else float(seconds[first]),
        "final_cost": float(final_cost),
        "best_cost": float(np.min(losses)),
        "total_steps": int(steps[-1]),
        "total_seconds": float(seconds[-1]),
        "with_derivatives": derivatives,
    }


def run_smoothing(method: str, seed: int = 0, target: float = TARGET, iterations: int = 200):
    """One seeded run of a trajectory optimizer on the dry-friction task -> a result row."""
    task = dry_friction_cartpole()
    horizon = task.horizon
    geometric = schedules.geometric(3.0, 0.98, 0.1)
    if method == "gradient_descent":
        start = time.perf_counter()
        result = minimize(
            task.loss_and_grad, task.zeros(), method="gd", lr=1.0, iterations=iterations
        )
        seconds = np.linspace(0, time.perf_counter() - start, iterations + 1)[1:]
        steps = horizon * np.arange(1, iterations + 1)
        return _row(method, seed, result.losses, steps, seconds, task.loss(result.u), target, True)
    if method == "zero_order":
        result = smoothed_minimize(
            task.batch_loss,
            task.zeros(),
            schedules.geometric(3.0, 0.99, 0.1),
            iterations=iterations,
            num_samples=32,
            lr=0.3,
            rng=seed,
        )
    elif method == "zero_order_antithetic":
        result = smoothed_minimize(
            task.batch_loss,
            task.zeros(),
            schedules.geometric(3.0, 0.99, 0.1),
            iterations=iterations,
            num_samples=16,
            lr=0.3,
            antithetic=True,
            rng=seed,
        )
    elif method == "first_order":
        result = smoothed_minimize(
            task.batch_loss,
            task.zeros(),
            geometric,
            iterations=min(iterations, 120),
            num_samples=1,
            lr=0.3,
            estimator="first_order",
            grad_fn=task.batch_grad,
            rng=seed,
        )
    elif method == "gibbs_kl":
        settings = GibbsGaussian(tau=1e-4, sigma0=3.0, lr_mu=0.3, lr_log_sigma=0.02, num_samples=32)
        result = gibbs_minimize(task.batch_loss, task.zeros(), settings, iterations, rng=seed)
    else:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    return _row(
        method,
        seed,
        result.losses,
        horizon * result.rollouts,
        result.seconds,
        task.loss(result.u),
        target,
        method == "first_order",
    )


def ppo_config(seed: int = 0, total_timesteps: int = 100_000, eval_every: int = 1000):
    """PPO settings for the reach task (16 envs x 50 steps = 16 episodes per update)."""
    from course_lib.compare.reach_env import register
    from course_lib.rl import TrainConfig

    return TrainConfig(
        algo="ppo",
        env_id=register(),
        seed=seed,
        num_envs=16,
        n_steps=50,
        total_timesteps=total_timesteps,
        gamma=0.99,
        gae_lambda=0.95,
        n_epochs=10,
        batch_size=200,
        learning_rate=3e-4,
        lr_schedule="linear",
        hidden=(64, 64),
        log_std_init=-0.5,
        eval_every=eval_every,
        eval_episodes=1,
    )


def run_ppo(
    seed: int = 0,
    target: float = TARGET,
    total_timesteps: int = 100_000,
    eval_every: int = 1000,
    stop_at_target: bool = False,
):
    """PPO (``course_lib.rl``) on the same task -> ``(result row, TrainResult)``."""
    from course_lib.compare.reach_env import policy_controls
    from course_lib.rl import train

    config = ppo_config(seed, total_timesteps, eval_every)
    if stop_at_target:
        config = config.replace(solved_threshold=-target)
    result = train(config, show_progress=False)
    evaluations = np.array(result.evaluations)  # (timesteps, seconds, return = -cost)
    task = dry_friction_cartpole()
    final_cost = task.loss(policy_controls(result.policy, task))
    row = _row(
        "ppo", seed, -evaluations[:, 2], evaluations[:, 0], evaluations[:, 1], final_cost, target
    )
    row["total_steps"], row["total_seconds"] = int(result.timesteps), float(result.wall_time)
    return row, result


def summarize(rows: list[dict]) -> dict:
    """Per method: runs that reached the target and medians over seeds."""
    out = {}
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        reached = [r for r in mine if r["reached"]]

        def median(key, pool=reached):
            return float(np.median([r[key] for r in pool])) if pool else None

        out[method] = {
            "reached": len(reached),
            "seeds": len(mine),
            "median_steps_to_target": median("steps_to_target"),
            "median_seconds_to_target": median("seconds_to_target"),
            "median_final_cost": median("final_cost", mine),
            "median_best_cost": median("best_cost", mine),
        }
    return out
