"""Benchmark ``course bench smoothing``: simulator throughput, and learn-or-optimize in one run.

1. Throughput of the cart-pole simulators: Pinocchio forward rollouts, Pinocchio rollouts with
   derivatives and the adjoint pass (``loss_and_grad``), and the batched numpy cart-pole used by the
   zero-order estimators (256 rollouts at once). Steps per second, medians of 5 repeats.
2. The dry-friction task (:mod:`course_lib.compare.learn_or_optimize`): each trajectory optimizer and PPO,
   seed by seed, interleaved so machine load affects all alike; simulator steps and wall time to
   reach the target cost, final cost.
"""

from __future__ import annotations

import platform
import statistics
import time

import numpy as np

from course_lib.compare import learn_or_optimize as compare
from course_lib.oc.tasks import dry_friction_cartpole


def _rate(fn, steps: int, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return steps / statistics.median(times)


def throughput(quick: bool = False) -> dict:
    """Steps per second of the three cart-pole simulators (slide regime, random forces)."""
    task = dry_friction_cartpole()
    rng = np.random.default_rng(0)
    u = rng.normal(scale=5.0, size=task.shape)
    batch = rng.normal(scale=5.0, size=(256, *task.shape))
    repeats = 3 if quick else 5
    return {
        "pinocchio_forward_steps_per_s": _rate(lambda: task.loss(u), task.horizon, repeats),
        "pinocchio_with_derivatives_steps_per_s": _rate(
            lambda: task.loss_and_grad(u), task.horizon, repeats
        ),
        "batched_numpy_steps_per_s": _rate(
            lambda: task.batch_loss(batch), 256 * task.horizon, repeats
        ),
    }


def run(quick: bool = False) -> dict:
    """The whole benchmark (``quick``: 1 seed and a shorter PPO run; else 3 seeds)."""
    import torch

    torch.set_num_threads(1)
    seeds = 1 if quick else 3
    ppo_steps = 60_000 if quick else 100_000
    rows = []
    for seed in range(seeds):
        for method in compare.METHODS:
            rows.append(compare.run_smoothing(method, seed))
        rows.append(compare.run_ppo(seed, total_timesteps=ppo_steps)[0])
    summary = compare.summarize(rows)
    ratio = None
    ppo, fo = summary.get("ppo", {}), summary.get("first_order", {})
    if ppo.get("median_steps_to_target") and fo.get("median_steps_to_target"):
        ratio = ppo["median_steps_to_target"] / fo["median_steps_to_target"]
    return {
        "task": "dry-friction cart-pole, 50 steps of 20 ms, cart 0 -> 1 m (course_lib.oc.tasks)",
        "target_cost": compare.TARGET,
        "quick": quick,
        "seeds": seeds,
        "machine": {"platform": platform.platform(), "torch_threads": 1},
        "throughput": throughput(quick),
        "rows": rows,
        "summary": summary,
        "ppo_over_first_order_steps": ratio,
    }


def _fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_table(results: dict) -> str:
    """Markdown: throughput, then the per-method summary and the per-seed rows."""
    t = results["throughput"]
    lines = [
        "| simulator | steps/s |",
        "|---|---|",
        f"| Pinocchio rollout | {t['pinocchio_forward_steps_per_s']:,.0f} |",
        f"| Pinocchio rollout + derivatives + adjoint | "
        f"{t['pinocchio_with_derivatives_steps_per_s']:,.0f} |",
        f"| batched numpy (256 rollouts) | {t['batched_numpy_steps_per_s']:,.0f} |",
        "",
        f"Target cost {results['target_cost']} on {results['task']}; {results['seeds']} seed(s). "
        f"PPO / first-order smoothing, median simulator steps to target: "
        f"{_fmt(results['ppo_over_first_order_steps'], '.1f')}x",
        "",
        "| method | reached | median steps to target | median time to target (s) "
        "| median final cost | median best cost |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in results["summary"].items():
        lines.append(
            f"| {name} | {s['reached']}/{s['seeds']} | {_fmt(s['median_steps_to_target'], ',.0f')} "
            f"| {_fmt(s['median_seconds_to_target'], '.2f')} | {_fmt(s['median_final_cost'], '.4f')} "
            f"| {_fmt(s['median_best_cost'], '.4f')} |"
        )
    lines += [
        "",
        "| method | seed | steps to target | time (s) | final cost | total steps |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        lines.append(
            f"| {r['method']} | {r['seed']} | {_fmt(r['steps_to_target'], ',d')} "
            f"| {_fmt(r['seconds_to_target'], '.2f')} | {r['final_cost']:.4f} | {r['total_steps']:,d} |"
        )
    return "\n".join(lines)
