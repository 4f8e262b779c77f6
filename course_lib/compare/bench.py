"""Benchmark ``course bench smoothing``: simulator throughput, and learn-or-optimize in one run.

1. Throughput of the cart-pole simulators: Pinocchio forward rollouts, Pinocchio rollouts with
   derivatives and the adjoint pass (``loss_and_grad``), and the batched numpy cart-pole used by the
   zero-order estimators (256 rollouts at once). Steps per second, medians of 5 repeats.
2. The dry-friction task (:mod:`course_lib.compare.learn_or_optimize`): each trajectory optimizer,
   PPO, and Stable-Baselines3's off-policy SAC and TD3 (:mod:`course_lib.compare.offpolicy`), seed
   by seed, interleaved so machine load affects all alike; simulator steps and wall time to reach
   the target cost, final cost.
3. Each RL agent against first-order smoothing: ratios of median steps and wall time to target.
   A first-order step is a rollout *with* derivatives and an adjoint pass: the throughput table
   gives its cost in plain steps, and the per-method table the first-order steps converted to
   plain-step equivalents.
"""

from __future__ import annotations

import platform
import statistics
import time

import numpy as np

from course_lib.compare import learn_or_optimize as compare
from course_lib.compare import offpolicy
from course_lib.oc.tasks import dry_friction_cartpole
from course_lib.viz.progress import progress
from course_lib.viz.stats import bootstrap_median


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


OFFPOLICY_STEPS = 16_000  # env steps per SAC / TD3 run (about 4 min each on 2 shared cores)
RL_AGENTS = ("ppo", *offpolicy.ALGOS)


def relative_to_first_order(summary: dict, rows: list[dict] | None = None) -> dict:
    """Per RL agent: median steps and wall time to target over first-order smoothing's.

    ``steps``/``seconds`` are None for an agent that never reached the target; then, given the
    ``rows``, ``steps_more_than``/``seconds_more_than`` are lower bounds: the fewest steps (the
    least time) any of its runs used without reaching it, over first order's median.
    """
    fo = summary.get("first_order", {})
    out = {}
    for agent in RL_AGENTS:
        s = summary.get(agent)
        if s is None:
            continue
        ratios = {}
        for key in ("steps", "seconds"):
            mine, ref = s.get(f"median_{key}_to_target"), fo.get(f"median_{key}_to_target")
            ratios[key] = mine / ref if mine and ref else None
            if mine is None and ref and rows:
                used = [r[f"total_{key}"] for r in rows if r["method"] == agent]
                ratios[f"{key}_more_than"] = min(used) / ref if used else None
        out[agent] = ratios
    return out


def run(quick: bool = False, seeds: int | None = None) -> dict:
    """The whole benchmark (``quick``: 1 seed, shorter RL runs; else 3 seeds)."""
    import torch

    torch.set_num_threads(1)
    seeds = seeds or (1 if quick else 3)
    ppo_steps = 60_000 if quick else 100_000
    offpolicy_steps = 4_000 if quick else OFFPOLICY_STEPS
    rows = []
    for seed in progress(range(seeds), desc="seeds"):
        for method in compare.METHODS:
            rows.append(compare.run_smoothing(method, seed))
        rows.append(compare.run_ppo(seed, total_timesteps=ppo_steps)[0])
        for algo in offpolicy.ALGOS:
            rows.append(offpolicy.run_offpolicy(algo, seed, total_timesteps=offpolicy_steps))
    summary = compare.summarize(rows)
    relative = relative_to_first_order(summary, rows)
    ratio = relative.get("ppo", {}).get("steps")
    rates = throughput(quick)
    derivative_cost = (
        rates["pinocchio_forward_steps_per_s"] / rates["pinocchio_with_derivatives_steps_per_s"]
    )
    return {
        "task": "dry-friction cart-pole, 50 steps of 20 ms, cart 0 -> 1 m (course_lib.oc.tasks)",
        "target_cost": compare.TARGET,
        "quick": quick,
        "seeds": seeds,
        "machine": {"platform": platform.platform(), "torch_threads": 1},
        "offpolicy_steps": offpolicy_steps,
        "throughput": rates,
        "derivative_step_cost": derivative_cost,
        "rows": rows,
        "summary": summary,
        "relative_to_first_order": relative,
        "ppo_over_first_order_steps": ratio,
    }


def _fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def steps_interval(rows: list[dict], method: str) -> str:
    """``"2,800 (95% CI 2,250-2,850)"``: median steps to target of ``method``'s seeds that reached
    it, with a percentile-bootstrap interval over those seeds; ``"-"`` if none reached it."""
    steps = [r["steps_to_target"] for r in rows if r["method"] == method and r["reached"]]
    if not steps:
        return "-"
    s = bootstrap_median(steps)
    return f"{s.median:,.0f} ({100 * s.confidence:.0f}% CI {s.low:,.0f}-{s.high:,.0f})"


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
        f"A step with derivatives and the adjoint pass costs "
        f"{results['derivative_step_cost']:.1f} plain Pinocchio steps.",
        "",
        f"Target cost {results['target_cost']} on {results['task']}; {results['seeds']} seed(s). "
        f"PPO / first-order smoothing, median simulator steps to target: "
        f"{_fmt(results['ppo_over_first_order_steps'], '.1f')}x",
        "",
        "| method | steps are | reached | median steps to target (bootstrap CI over the seeds that "
        "reached it) | median time to target (s) | median final cost | median best cost |",
        "|---|---|---|---|---|---|---|",
    ]
    derivatives = {r["method"] for r in results["rows"] if r.get("with_derivatives")}
    for name, s in results["summary"].items():
        kind = "with derivatives" if name in derivatives else "plain"
        lines.append(
            f"| {name} | {kind} | {s['reached']}/{s['seeds']} "
            f"| {steps_interval(results['rows'], name)} "
            f"| {_fmt(s['median_seconds_to_target'], '.2f')} | {_fmt(s['median_final_cost'], '.4f')} "
            f"| {_fmt(s['median_best_cost'], '.4f')} |"
        )
    lines += [
        "",
        "Each RL agent relative to first-order smoothing (median over seeds that reached the "
        "target; first-order steps are steps with derivatives):",
        "",
        "| agent | steps to target / first order's | wall time to target / first order's |",
        "|---|---|---|",
    ]
    for agent, r in results.get("relative_to_first_order", {}).items():
        reached = results["summary"][agent]["reached"]
        n = results["summary"][agent]["seeds"]
        if not reached:
            budget = max(x["total_steps"] for x in results["rows"] if x["method"] == agent)
            more = [r.get("steps_more_than"), r.get("seconds_more_than")]
            steps_text, seconds_text = ("-" if m is None else f"more than {m:.1f}x" for m in more)
            lines.append(
                f"| {agent} | not reached (0/{n} seeds, {budget:,d} steps each): {steps_text} "
                f"| not reached: {seconds_text} |"
            )
        else:
            lines.append(
                f"| {agent} | {r['steps']:.1f}x ({reached}/{n} seeds) | {r['seconds']:.1f}x |"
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


def load_measured(path=None) -> dict:
    """The measured results of ``course bench smoothing`` (``benchmarks/results/smoothing.json``).

    Raises FileNotFoundError naming the file and the command that writes it.
    """
    import json
    from pathlib import Path

    path = (
        Path(path)
        if path
        else Path(__file__).resolve().parents[2] / "benchmarks/results/smoothing.json"
    )
    if not path.is_file():
        raise FileNotFoundError(
            f"no measured results at {path}: run `course bench smoothing` first"
        )
    results = json.loads(path.read_text())
    if "relative_to_first_order" not in results:
        raise ValueError(f"{path} predates the SAC/TD3 rows: rerun `course bench smoothing`")
    return results
