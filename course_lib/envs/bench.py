"""Steps per second of the course's environments, side by side in one process (``course bench envs``).

:func:`run` measures, with pre-drawn random actions and the median of 3 repeats:

- ``course/CartPole-v1`` batched at 1, 64, 1024, 4096 envs against Gymnasium's
  ``CartPoleVectorEnv`` and ``SyncVectorEnv`` (the latter at 1 and 64 only in quick mode), and
  both single envs;
- ``course/UpkieLike-v0`` batched against ``course/UpkiePyBullet-v0``;
- ``course/CubeLift-v0`` (env steps and ``rollout_open_loop`` of 40-step sequences).
"""

from __future__ import annotations

import datetime
import os
import platform
import time

import gymnasium as gym
import numpy as np


def _median_rate(step_once, steps_per_call: int, calls: int, repeats: int = 3) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for i in range(calls):
            step_once(i)
        rates.append(steps_per_call * calls / (time.perf_counter() - start))
    return float(np.median(rates))


def _vector_rate(venv, actions) -> float:
    venv.reset(seed=0)
    return _median_rate(lambda i: venv.step(actions[i]), venv.num_envs, len(actions))


def _interleaved_rates(venvs: dict, actions, repeats: int = 5) -> dict:
    """Median steps/s of several batched envs measured in alternation (fair under load)."""
    rates = {name: [] for name in venvs}
    for _ in range(repeats):
        for name, venv in venvs.items():
            venv.reset(seed=0)
            start = time.perf_counter()
            for a in actions:
                venv.step(a)
            rates[name].append(venv.num_envs * len(actions) / (time.perf_counter() - start))
    return {name: float(np.median(r)) for name, r in rates.items()}


def _single_rate(env, actions) -> float:
    env.reset(seed=0)

    def once(i):
        _, _, terminated, truncated, _ = env.step(actions[i])
        if terminated or truncated:
            env.reset()

    return _median_rate(once, 1, len(actions))


def _row(system, implementation, num_envs, rate):
    return {
        "system": system,
        "implementation": implementation,
        "num_envs": num_envs,
        "steps_per_s": rate,
    }


def _cartpole(quick: bool, rng) -> list[dict]:
    import course_lib  # noqa: F401

    rows = []
    sizes = (1, 64, 1024) if quick else (1, 64, 1024, 4096)
    for n in sizes:
        calls = 200 if n >= 1024 else 1000
        actions = rng.integers(2, size=(calls, n))
        pair = {
            "course batched": gym.make_vec("course/CartPole-v1", num_envs=n),
            "gymnasium CartPoleVectorEnv": gym.make_vec(
                "CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"
            ),
        }
        for name, rate in _interleaved_rates(pair, actions).items():
            rows.append(_row("CartPole-v1", name, n, rate))
        if n <= (64 if quick else 1024):
            sync = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync")
            sync_actions = actions[: max(20, calls // max(1, n // 8))]
            rows.append(
                _row("CartPole-v1", "gymnasium SyncVectorEnv", n, _vector_rate(sync, sync_actions))
            )
            sync.close()
    actions = rng.integers(2, size=3000)
    rows.append(
        _row(
            "CartPole-v1", "course single", 1, _single_rate(gym.make("course/CartPole-v1"), actions)
        )
    )
    rows.append(
        _row("CartPole-v1", "gymnasium single", 1, _single_rate(gym.make("CartPole-v1"), actions))
    )
    return rows


def _upkie(quick: bool, rng) -> list[dict]:
    import course_lib  # noqa: F401

    rows = []
    for n in (1, 64, 1024) if quick else (1, 64, 1024, 4096):
        calls = 100 if n >= 1024 else 500
        actions = rng.uniform(-0.5, 0.5, size=(calls, n, 1))
        venv = gym.make_vec("course/UpkieLike-v0", num_envs=n)
        rows.append(_row("UpkieLike-v0", "course batched", n, _vector_rate(venv, actions)))
    env = gym.make("course/UpkiePyBullet-v0")
    actions = rng.uniform(-0.5, 0.5, size=(200 if quick else 1000, 1))
    rows.append(_row("UpkiePyBullet-v0", "upkie PyBullet (single)", 1, _single_rate(env, actions)))
    env.close()
    return rows


def _cube(quick: bool, rng) -> list[dict]:
    import course_lib  # noqa: F401

    env = gym.make("course/CubeLift-v0")
    actions = rng.uniform(-1, 1, size=(100 if quick else 300, 2))
    rows = [_row("CubeLift-v0", "PyBullet env step", 1, _single_rate(env, actions))]
    controls = rng.uniform(-1, 1, size=(8, 40, 2))
    inner = env.unwrapped
    rate = _median_rate(lambda i: inner.rollout_open_loop(controls), 8, 1 if quick else 3)
    rows.append(_row("CubeLift-v0", "rollout_open_loop (rollouts/s, T=40)", 1, rate))
    env.close()
    return rows


def run(quick: bool = False, seed: int = 0) -> dict:
    """Run the environment benchmark; returns a JSON-ready dict (machine, date, rows, ratios)."""
    rng = np.random.default_rng(seed)
    rows = _cartpole(quick, rng) + _upkie(quick, rng) + _cube(quick, rng)

    def rate(system, implementation, n):
        for r in rows:
            if (r["system"], r["implementation"], r["num_envs"]) == (system, implementation, n):
                return r["steps_per_s"]
        return float("nan")

    ratios = {
        "cartpole_course_over_gymnasium_vector_at_1024": rate("CartPole-v1", "course batched", 1024)
        / rate("CartPole-v1", "gymnasium CartPoleVectorEnv", 1024),
        "upkie_like_1024_over_pybullet": rate("UpkieLike-v0", "course batched", 1024)
        / rate("UpkiePyBullet-v0", "upkie PyBullet (single)", 1),
    }
    return {
        "benchmark": "envs",
        "quick": quick,
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": {
            "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "gymnasium": gym.__version__,
        },
        "rows": rows,
        "ratios": ratios,
    }


def format_table(results: dict) -> str:
    """A Markdown table of :func:`run`'s results, with the two ratios of the done criteria."""
    lines = [
        "| system | implementation | envs | steps/s |",
        "|---|---|---:|---:|",
    ]
    for r in results["rows"]:
        lines.append(
            f"| {r['system']} | {r['implementation']} | {r['num_envs']} | {r['steps_per_s']:,.0f} |"
        )
    ratios = results["ratios"]
    lines.append("")
    lines.append(
        "course CartPole / gymnasium CartPoleVectorEnv at 1024 envs: "
        f"{ratios['cartpole_course_over_gymnasium_vector_at_1024']:.2f}x"
    )
    lines.append(
        "course UpkieLike at 1024 envs / UpkiePyBullet: "
        f"{ratios['upkie_like_1024_over_pybullet']:,.0f}x"
    )
    return "\n".join(lines)
