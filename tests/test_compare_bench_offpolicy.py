"""SAC/TD3 rows of the learn-or-optimize benchmark and their ratios to first-order smoothing."""

import numpy as np
import pytest

from course_lib.compare import bench, offpolicy
from course_lib.compare.learn_or_optimize import summarize


def _row(method, seed, steps, seconds, reached=True):
    return {
        "method": method,
        "seed": seed,
        "reached": reached,
        "steps_to_target": steps if reached else None,
        "seconds_to_target": seconds if reached else None,
        "final_cost": 0.01,
        "best_cost": 0.01,
        "total_steps": 16_000,
        "total_seconds": 1.0,
        "with_derivatives": method == "first_order",
    }


def test_ratios_to_first_order_use_medians_and_mark_agents_that_never_reached():
    rows = [_row("first_order", s, 2000 + 100 * s, 1.0 + s) for s in range(3)]
    rows += [_row("ppo", s, 30_000 + 1000 * s, 10.0 * (s + 1)) for s in range(3)]
    rows += [_row("sac", s, None, None, reached=False) for s in range(3)]
    relative = bench.relative_to_first_order(summarize(rows), rows)
    assert relative["ppo"]["steps"] == pytest.approx(31_000 / 2100)
    assert relative["ppo"]["seconds"] == pytest.approx(20.0 / 2.0)
    assert relative["sac"]["steps"] is None and relative["sac"]["seconds"] is None
    assert relative["sac"]["steps_more_than"] == pytest.approx(16_000 / 2100)
    assert relative["sac"]["seconds_more_than"] == pytest.approx(1.0 / 2.0)
    results = {
        "throughput": {
            "pinocchio_forward_steps_per_s": 7.8,
            "batched_numpy_steps_per_s": 1.0,
            "pinocchio_with_derivatives_steps_per_s": 1.0,
        },
        "derivative_step_cost": 7.8,
        "target_cost": 0.02,
        "task": "t",
        "seeds": 3,
        "ppo_over_first_order_steps": relative["ppo"]["steps"],
        "rows": rows,
        "summary": summarize(rows),
        "relative_to_first_order": relative,
    }
    table = bench.format_table(results)
    assert "costs 7.8 plain Pinocchio steps" in table
    assert (
        "| sac | not reached (0/3 seeds, 16,000 steps each): more than 7.6x "
        "| not reached: more than 0.5x |" in table
    )
    assert "| ppo | 14.8x (3/3 seeds) | 10.0x |" in table
    # every comparison over seeds gives its median with a bootstrap interval (issue 13)
    assert "| first_order | with derivatives | 3/3 | 2,100 (95% CI 2,000-2,200) |" in table
    assert "| ppo | plain | 3/3 | 31,000 (95% CI 30,000-32,000) |" in table
    assert "| sac | plain | 0/3 | - |" in table


def test_offpolicy_run_counts_env_steps_and_scores_the_deterministic_policy():
    row = offpolicy.run_offpolicy(
        "td3", seed=0, total_timesteps=1000, eval_every=500, stop_at_target=False
    )
    assert row["method"] == "td3" and row["total_steps"] >= 1000
    assert row["best_cost"] <= row["final_cost"] or row["best_cost"] == pytest.approx(
        row["final_cost"]
    )
    with pytest.raises(ValueError, match="algo must be one of"):
        offpolicy.make_agent("ddpg")
    with pytest.raises(ValueError, match="eval_every"):
        offpolicy.run_offpolicy("sac", total_timesteps=100, eval_every=500)


class _ZeroPolicy:
    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 1))


def test_residual_env_with_zero_action_replays_the_reference_and_its_return_is_minus_the_cost():
    from course_lib.compare.reach_env import ResidualReachVectorEnv, residual_controls
    from course_lib.oc.tasks import cartpole_task

    task = cartpole_task(friction_coefficient=0.4)
    reference = np.linspace(6.0, -4.0, task.horizon)
    forces = residual_controls(_ZeroPolicy(), task, reference)
    np.testing.assert_allclose(forces[:, 0], reference)
    env = ResidualReachVectorEnv(2, task, reference)
    env.reset(seed=0)
    total = np.zeros(2)
    for _ in range(task.horizon):
        _, reward, *_ = env.step(np.array([[0.0], [0.05]]))
        total += reward
    assert total[0] == pytest.approx(-task.loss(reference[:, None]))
    shifted = np.clip(reference + 0.5, -10, 10)[:, None]
    assert total[1] == pytest.approx(-task.loss(shifted))
    with pytest.raises(ValueError, match="reference must have"):
        ResidualReachVectorEnv(1, task, reference[:-1])


def test_lecture_10_reads_the_measured_file_as_its_prose_says():
    """Lecture 10, sections 3b and 4, reads ``benchmarks/results/smoothing.json`` in words: no
    seed of SAC or TD3 reached the target, SAC never left rest (best cost 1.0 on every seed),
    TD3 left it on some seeds, and PPO needed more steps than their whole budget. A rerun of
    ``course bench smoothing`` that changes any of this fails here, so the prose is reread."""
    measured = bench.load_measured()
    rows = {m: [r for r in measured["rows"] if r["method"] == m] for m in ("sac", "td3", "ppo")}
    assert len(rows["sac"]) == len(rows["td3"]) == measured["seeds"] >= 3
    assert not any(r["reached"] for r in rows["sac"] + rows["td3"])
    assert all(r["best_cost"] == pytest.approx(1.0, abs=1e-3) for r in rows["sac"])
    assert any(r["best_cost"] < 0.9 for r in rows["td3"])
    budget = max(r["total_steps"] for r in rows["sac"] + rows["td3"])
    assert all(r["reached"] and r["steps_to_target"] > budget for r in rows["ppo"])
