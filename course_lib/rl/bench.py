"""Benchmark: our REINFORCE, VPG and PPO against Stable-Baselines3's PPO, same run, same machine.

Every CartPole run is judged the same way (:data:`~course_lib.rl.presets.CARTPOLE_EVAL`): the
deterministic policy is evaluated with :func:`~course_lib.rl.evaluation.evaluate` on 20 episodes at
most every 5000 env steps once the last 10 training episodes average 400, and the run stops when
the evaluation mean reaches 475. Wall time runs from the start of the run (env and model
construction included) to the end of the successful evaluation; evaluations are counted in it.
SB3 uses rl-baselines3-zoo's hyperparameters and the same rule through a callback.
"""

from __future__ import annotations

import math
import platform
import statistics
import time

import gymnasium as gym
import numpy as np
import torch

from course_lib.rl import presets
from course_lib.rl.evaluation import evaluate
from course_lib.rl.trainer import train
from course_lib.rl.vector import make_vec_env


def cartpole_id() -> str:
    """``course/CartPole-v1`` when the course's envs provide it, else Gymnasium's ``CartPole-v1``."""
    import course_lib  # noqa: F401  (registers the course envs)

    return "course/CartPole-v1" if "course/CartPole-v1" in gym.registry else "CartPole-v1"


def _row(name, seed, solved_steps, seconds, steps, episodes=None, score=math.nan) -> dict:
    return {
        "algo": name,
        "seed": seed,
        "solved": solved_steps is not None,
        "steps_to_threshold": solved_steps,
        "wall_time_s": round(seconds, 3),
        "timesteps": steps,
        "episodes_to_threshold": episodes,
        "final_eval": score,
    }


def run_ours(config, name: str) -> dict:
    """Train one of our configs; a row of the results table."""
    result = train(config, show_progress=False)
    seconds = result.solved_time if result.solved else result.wall_time
    score = result.evaluations[-1][2] if result.evaluations else math.nan
    return _row(
        name,
        config.seed,
        result.solved_timesteps,
        seconds,
        result.timesteps,
        result.solved_episodes,
        score,
    )


def run_final(config, name: str, target: float, seed: int = 99_999) -> dict:
    """Train for the whole budget, then judge the final policy on 20 fresh episodes.

    ``steps_to_threshold`` is the first periodic evaluation at or above ``target`` (if any);
    ``solved`` and ``final_eval`` come from the final policy.
    """
    result = train(config, show_progress=False)
    final = float(np.mean(evaluate(result.policy, config.env_id, 20, seed, **config.env_kwargs)))
    first = next((s for s, _, v in result.evaluations if v >= target), None)
    row = _row(name, config.seed, first, result.wall_time, result.timesteps, None, final)
    row["solved"] = final >= target
    return row


def run_sb3(
    env_id: str,
    seed: int,
    total_timesteps: int = 100_000,
    rule: dict | None = None,
    name: str = "sb3_ppo",
    normalize_obs: bool = False,
    **ppo_changes,
) -> dict:
    """SB3 PPO with the zoo's CartPole hyperparameters, stopped by the same evaluation rule.

    Args:
        rule: the evaluation rule, keys of :data:`~course_lib.rl.presets.CARTPOLE_EVAL`
            (default: that rule). Evaluations happen at the start of a rollout, when
            ``model.num_timesteps`` (``n_envs`` per vector step) is at least ``eval_every`` past
            the last one and the last ``trigger_episodes`` training episodes average
            ``eval_trigger``: the points where our trainer evaluates with the same rule.
        name: the row's ``algo``; ppo_changes: keyword arguments of ``PPO`` that replace the
            zoo's (e.g. ``clip_range_vf=0.2``).
        normalize_obs: train in SB3's ``VecNormalize(norm_obs=True, norm_reward=False)``
            (evaluations then see observations normalized by its current statistics).
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    rule = presets.CARTPOLE_EVAL if rule is None else rule
    zoo = presets.ZOO_CARTPOLE_PPO
    start = time.perf_counter()

    class SolvedCallback(BaseCallback):
        """Evaluates at the start of each rollout (after the previous update), like ours."""

        def __init__(self):
            super().__init__()
            self.last_eval, self.solved_steps, self.solved_time, self.score = (
                -math.inf,
                None,
                0.0,
                math.nan,
            )
            self.eval_env = None

        def _on_rollout_start(self) -> None:
            steps = self.model.num_timesteps
            recent = [
                info["r"] for info in list(self.model.ep_info_buffer)[-rule["trigger_episodes"] :]
            ]
            if steps - self.last_eval < rule["eval_every"] or not recent:
                return
            if np.mean(recent) < rule["eval_trigger"]:
                return
            self.last_eval = steps
            if self.eval_env is None:
                self.eval_env = make_vec_env(env_id, rule["eval_episodes"])
            policy = VecNormalizedPolicy(self.model, env) if normalize_obs else self.model
            self.score = float(
                np.mean(evaluate(policy, self.eval_env, rule["eval_episodes"], 10_000))
            )
            if self.score >= rule["solved_threshold"]:
                self.solved_steps, self.solved_time = steps, time.perf_counter() - start

        def _on_step(self) -> bool:
            return self.solved_steps is None

    env = sb3_make_vec_env(env_id, n_envs=zoo["n_envs"], seed=seed)
    if normalize_obs:
        from stable_baselines3.common.vec_env import VecNormalize

        env = VecNormalize(env, norm_obs=True, norm_reward=False)
    settings = {
        "n_steps": zoo["n_steps"],
        "batch_size": zoo["batch_size"],
        "gae_lambda": zoo["gae_lambda"],
        "gamma": zoo["gamma"],
        "n_epochs": zoo["n_epochs"],
        "ent_coef": zoo["ent_coef"],
        "learning_rate": lambda remaining: remaining * zoo["learning_rate"],
        "clip_range": lambda remaining: remaining * zoo["clip_range"],
        **ppo_changes,
    }
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **settings)
    callback = SolvedCallback()
    model.learn(total_timesteps=total_timesteps, callback=callback)
    seconds = (
        callback.solved_time if callback.solved_steps is not None else time.perf_counter() - start
    )
    env.close()
    if callback.eval_env is not None:
        callback.eval_env.close()
    return _row(
        name, seed, callback.solved_steps, seconds, model.num_timesteps, None, callback.score
    )


class VecNormalizedPolicy:
    """An SB3 model that acts on raw observations through a ``VecNormalize``'s statistics."""

    def __init__(self, model, vec_normalize):
        self.model, self.vec_normalize = model, vec_normalize

    def predict(self, obs, deterministic: bool = True):
        return self.model.predict(
            self.vec_normalize.normalize_obs(obs), deterministic=deterministic
        )


def summarize(rows: list[dict]) -> dict:
    """Per algorithm: share solved, median steps / episodes / wall time over solved seeds."""
    out = {}
    for name in dict.fromkeys(r["algo"] for r in rows):
        mine = [r for r in rows if r["algo"] == name]
        solved = [r for r in mine if r["solved"]]

        def median(key, rows=solved):
            values = [r[key] for r in rows if r[key] is not None]
            return float(statistics.median(values)) if values else None

        out[name] = {
            "seeds": len(mine),
            "solved": len(solved),
            "median_steps_to_threshold": median("steps_to_threshold"),
            "median_episodes_to_threshold": median("episodes_to_threshold"),
            "median_wall_time_s": median("wall_time_s"),
            "median_wall_time_all_seeds_s": median("wall_time_s", mine),
        }
    return out


def run(quick: bool = False, seeds: int = 5) -> dict:
    """Run the benchmark; ``quick`` keeps CartPole PPO (ours and SB3) and skips the rest.

    Runs are interleaved seed by seed (ours, then SB3) so that load on the machine affects both.
    """
    if seeds < 1:
        raise ValueError(f"seeds must be at least 1, got {seeds}")
    torch.set_num_threads(1)
    env_id = cartpole_id()
    # warm-up (imports, first-call allocations) so that neither library pays it in a timed run
    run_ours(presets.cartpole_ppo(env_id, total_timesteps=2048, solved_threshold=None), "warmup")
    run_sb3(env_id, seed=0, total_timesteps=512)
    rows = []
    for seed in range(seeds):
        rows.append(run_ours(presets.cartpole_ppo(env_id, seed=seed), "ours_ppo"))
        rows.append(run_sb3(env_id, seed))
        if not quick:
            rows.append(run_ours(presets.cartpole_vpg(env_id, seed=seed), "ours_vpg"))
            rows.append(run_ours(presets.cartpole_reinforce(env_id, seed=seed), "ours_reinforce"))
    extra = []
    if not quick:
        for seed in range(seeds):
            extra.append(
                run_final(
                    presets.pendulum_ppo(seed=seed), "ours_ppo_pendulum", presets.PENDULUM_TARGET
                )
            )
        if "course/UpkieLike-v0" in gym.registry:
            for seed in range(seeds):
                extra.append(run_ours(presets.upkie_like_ppo(seed=seed), "ours_ppo_upkie_like"))
    summary = summarize(rows + extra)
    ours, sb3 = summary["ours_ppo"], summary["sb3_ppo"]
    ratio = None
    if ours["median_wall_time_s"] and sb3["median_wall_time_s"]:
        ratio = sb3["median_wall_time_s"] / ours["median_wall_time_s"]
    return {
        "env_id": env_id,
        "seeds": seeds,
        "quick": quick,
        "machine": {"platform": platform.platform(), "torch": torch.__version__, "threads": 1},
        "rule": presets.CARTPOLE_EVAL,
        "rows": rows + extra,
        "summary": summary,
        "sb3_over_ours_median_time": ratio,
    }


def format_table(results: dict) -> str:
    """A Markdown table of the summary, then the per-seed rows."""
    lines = [
        f"env {results['env_id']}, {results['seeds']} seeds; SB3 / ours median wall time to "
        f"threshold: {_fmt(results['sb3_over_ours_median_time'], '.1f')}x",
        "",
        "| run | solved | median steps | median episodes | median wall time (s) |",
        "|---|---|---|---|---|",
    ]
    for name, s in results["summary"].items():
        lines.append(
            f"| {name} | {s['solved']}/{s['seeds']} | {_fmt(s['median_steps_to_threshold'], '.0f')} "
            f"| {_fmt(s['median_episodes_to_threshold'], '.0f')} | {_fmt(s['median_wall_time_s'], '.2f')} |"
        )
    lines += [
        "",
        "| run | seed | steps to threshold | episodes | wall time (s) | last eval |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        lines.append(
            f"| {r['algo']} | {r['seed']} | {_fmt(r['steps_to_threshold'], 'd')} "
            f"| {_fmt(r['episodes_to_threshold'], 'd')} | {r['wall_time_s']:.2f} | {_fmt(r['final_eval'], '.1f')} |"
        )
    return "\n".join(lines)


def _fmt(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, spec)
