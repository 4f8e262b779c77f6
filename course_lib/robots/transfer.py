"""Transfer of a balancer to the PyBullet Upkie (or back to the Upkie-like model).

An episode succeeds when the robot is still up after ``steps`` control steps (2000 = 10 s at
200 Hz) **and** ends within :data:`DRIFT_BOUND` (0.5 m) of where it started: a balancer that
rolls away would hit a wall. Initial states are drawn from a seeded generator, episode ``i`` from
``[seed, i]``, so every policy meets the same 50 starts. The drift is the final
``|ground position|`` in m, read from the true state ``info["state"]`` (never from the policy's
observation); ``max_drift`` is the largest one along the episode. Times in s use the control
period the env exposes (:func:`~course_lib.envs.wrappers.control_period`), recorded in each
:class:`TransferResult` as ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from course_lib.envs.wrappers import control_period
from course_lib.robots.pipeline import BalancerConfig, add_robot_wrappers, make_robot_env
from course_lib.viz.progress import progress

PYBULLET = "course/UpkiePyBullet-v0"
UPKIE_LIKE = "course/UpkieLike-v0"
DRIFT_BOUND = 0.5  # m: a successful episode ends this close to its start


@dataclass
class TransferResult:
    """Per-episode outcomes: ``up`` (n,) bool (still up at the end), ``lengths`` (n,) steps,
    ``drift`` (n,) final ``|ground position|`` in m, ``max_drift`` (n,) its largest value,
    ``pitch`` the first episode's pitch trace (rad), ``frames`` its camera frames if recorded,
    ``dt`` the control period in s of the env the episodes ran on (read from it)."""

    env_id: str
    up: np.ndarray
    lengths: np.ndarray
    drift: np.ndarray
    pitch: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frames: list = field(default_factory=list)
    max_drift: np.ndarray | None = None
    drift_bound: float = DRIFT_BOUND
    dt: float | None = None

    @property
    def success(self) -> np.ndarray:
        """``(n,)`` bool: up at the end and within ``drift_bound`` of the start."""
        return np.asarray(self.up, dtype=bool) & (np.asarray(self.drift) <= self.drift_bound)

    @property
    def success_rate(self) -> float:
        """Share of episodes up and within the drift bound."""
        return float(np.mean(self.success))

    @property
    def up_rate(self) -> float:
        """Share of episodes still up at the end (wherever the robot is)."""
        return float(np.mean(self.up))

    def summary(self) -> dict:
        """Shares successful and kept up, mean time up (s), median and max final drift (m)."""
        if self.dt is None:
            raise ValueError(
                "TransferResult: no control period dt (the env's, recorded by run_episodes and "
                "evaluate_transfer); cannot give the time up in seconds"
            )
        return {
            "env": self.env_id,
            "episodes": int(len(self.up)),
            "success_rate": self.success_rate,
            "up_rate": self.up_rate,
            "drift_bound_m": self.drift_bound,
            "mean_time_up_s": float(np.mean(self.lengths) * self.dt),
            "median_drift_m": float(np.median(self.drift)),
            "max_drift_m": float(np.max(self.drift)),
        }


def initial_states(n: int, seed: int, pitch=0.15, pitch_rate=0.3, velocity=0.2) -> np.ndarray:
    """``(n, 4)`` initial states, uniform within the given half-widths (rad, rad/s, m/s); the
    ground position is 0. Row ``i`` comes from the generator seeded with ``[seed, i]``."""
    half = np.array([pitch, 0.0, pitch_rate, velocity])
    rows = [np.random.default_rng([seed, i]).uniform(-1.0, 1.0, 4) * half for i in range(n)]
    return np.array(rows).reshape(n, 4)


def initial_state_sampler_like_transfer(pitch=0.15, pitch_rate=0.3, velocity=0.2):
    """A ``state_sampler(rng, n)`` drawing states as :func:`initial_states` does (uniform within
    the same half-widths), from the env's generator: for validation on the Upkie-like model."""
    half = np.array([pitch, 0.0, pitch_rate, velocity])

    def sample(rng, n):
        return rng.uniform(-1.0, 1.0, size=(n, 4)) * half

    return sample


def _act(policy, obs):
    with torch.inference_mode():
        return policy.predict(np.asarray(obs, dtype=np.float32)[None], deterministic=True)[0]


def run_episodes(
    policy,
    config: BalancerConfig,
    states: np.ndarray,
    env_id: str = PYBULLET,
    steps: int = 2000,
    frame_every: int = 0,
    show_progress: bool | None = None,
    delay: int = 0,
    max_failures: int | None = None,
    pitch_bias: float = 0.0,
) -> TransferResult:
    """Run the deterministic policy from each initial state (one env, one episode at a time);
    ``delay``: command delay in steps added on the robot's side; ``pitch_bias``: offset in rad
    of the robot's pitch reading; ``max_failures``: stop early
    once more episodes than that have failed, fallen or ended beyond the drift bound (the result
    then holds fewer episodes)."""
    kwargs = {"render_mode": "rgb_array"} if frame_every else {}
    env = make_robot_env(config, env_id, delay=delay, pitch_bias=pitch_bias, **kwargs)
    dt = control_period(env)
    up, lengths, drift, far_all, frames, pitch = [], [], [], [], [], []
    failures = 0
    try:
        for i in progress(
            range(len(states)), desc=f"episodes on {env_id}", disable=_off(show_progress)
        ):
            obs, info = env.reset(seed=i, options={"state": states[i]})
            far, fell, t = 0.0, False, 0
            position = float(info["state"][1])
            raw = env.unwrapped
            for t in range(1, steps + 1):
                if i == 0 and frame_every and (t - 1) % frame_every == 0:
                    frames.append(raw.render())
                obs, _, terminated, truncated, info = env.step(_act(policy, obs))
                state = info["state"]  # the true state, whatever the policy observes
                position = float(state[1])
                far = max(far, abs(position))
                if i == 0:
                    pitch.append(float(state[0]))
                if terminated:
                    fell = True
                    break
                if truncated:
                    break
            ok = not fell and t >= steps
            up.append(ok)
            lengths.append(t)
            drift.append(abs(position))
            far_all.append(far)
            failures += not (ok and abs(position) <= DRIFT_BOUND)
            if max_failures is not None and failures > max_failures:
                break
    finally:
        env.close()
    return TransferResult(
        env_id,
        np.array(up),
        np.array(lengths),
        np.array(drift),
        np.array(pitch),
        frames,
        max_drift=np.array(far_all),
        dt=dt,
    )


def check_transfer(
    policy,
    config: BalancerConfig,
    episodes: int,
    seed: int,
    share: float = 0.8,
    pitch_bias: float = 0.0,
) -> tuple[bool, TransferResult, str]:
    """Lab 5's transfer check: at least ``share`` of ``episodes`` seeded PyBullet episodes up
    10 s **and** within the drift bound (on a robot whose pitch reads ``pitch_bias`` rad off).
    Stops as soon as the check is lost; returns ``(passed, result, message)`` (the message says
    how many episodes fell or drifted)."""
    allowed = int(round(episodes * (1 - share)))
    result = run_episodes(
        policy,
        config,
        initial_states(episodes, seed),
        show_progress=False,
        max_failures=allowed,
        pitch_bias=pitch_bias,
    )
    fell = int((~result.up).sum())
    drifted = int((result.up & ~result.success).sum())
    passed = fell + drifted <= allowed
    message = (
        f"of the first {len(result.up)} of {episodes} seeded PyBullet episodes (seed {seed}), "
        f"{fell} fell and {drifted} ended more than {DRIFT_BOUND} m from the start; at most "
        f"{allowed} may fail. Mean time up {result.summary()['mean_time_up_s']:.1f} s, median "
        f"drift {result.summary()['median_drift_m']:.2f} m"
    )
    return passed, result, message


def trace_episode(
    policy, config: BalancerConfig, state, env_id: str = UPKIE_LIKE, steps: int = 400
):
    """Pitch (rad) and the policy's output in physical units along one episode from ``state``:
    a velocity command in m/s (``3 a``, before the filter), or with ``config.acceleration`` an
    acceleration in m/s^2 (``max_accel a``); returns two ``(T,)`` arrays (shorter if it falls)."""
    scale = config.max_accel if config.acceleration else 3.0
    env = make_robot_env(config, env_id)
    obs, _ = env.reset(seed=0, options={"state": np.asarray(state, dtype=float)})
    pitch, command = [], []
    try:
        for _ in range(steps):
            action = _act(policy, obs)
            obs, _, terminated, _, info = env.step(action)
            pitch.append(float(info["state"][0]))
            command.append(scale * float(np.ravel(action)[0]))
            if terminated:
                break
    finally:
        env.close()
    return np.array(pitch), np.array(command)


def run_batched(
    policy,
    config: BalancerConfig,
    states: np.ndarray,
    steps: int = 2000,
    delay: int = 0,
    pitch_bias: float = 0.0,
):
    """:func:`run_episodes` on the batched ``course/UpkieLike-v0``: all episodes side by side."""
    import gymnasium as gym

    n = len(states)
    env = gym.make_vec(
        UPKIE_LIKE, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=steps
    )
    env = add_robot_wrappers(env, config, delay=delay, pitch_bias=pitch_bias)
    dt = control_period(env)
    obs, _ = env.reset(seed=0, options={"state": states})
    running, fell = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    lengths, drift, far = np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n)
    pitch = []
    try:
        for _ in range(steps):
            with torch.inference_mode():
                action = policy.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            state = info["state"]  # the true states (n, 4)
            lengths += running
            drift = np.where(running, np.abs(state[:, 1]), drift)
            far = np.where(running, np.maximum(far, np.abs(state[:, 1])), far)
            pitch.append(float(state[0, 0]))
            fell |= running & terminated
            running &= ~(terminated | truncated)
            if not running.any():
                break
    finally:
        env.close()
    up = ~fell & (lengths >= steps)
    return TransferResult(
        UPKIE_LIKE, up, lengths, drift, np.array(pitch[: lengths[0]]), max_drift=far, dt=dt
    )


def _off(show_progress):
    return None if show_progress is None else not show_progress


def _worker(args):
    torch.set_num_threads(1)
    import course_lib  # noqa: F401  (registers the environments in the child)

    policy, config, states, env_id, steps, robot = args
    return run_episodes(policy, config, states, env_id, steps, show_progress=False, **robot)


def evaluate_transfer(
    policy,
    config: BalancerConfig,
    n_episodes: int = 50,
    seed: int = 0,
    env_id: str = PYBULLET,
    steps: int = 2000,
    processes: int = 1,
    show_progress: bool | None = None,
    delay: int = 0,
    pitch_bias: float = 0.0,
) -> TransferResult:
    """Share of ``n_episodes`` seeded episodes in which ``policy`` keeps ``env_id`` up.

    ``delay``: command delay (steps) added on the robot's side; ``pitch_bias``: offset (rad) of
    the robot's pitch reading (the success is judged on the true state). ``processes > 1``
    splits the episodes over worker processes (PyBullet allows one robot per process); the
    result does not depend on it.
    """
    if n_episodes < 1 or processes < 1:
        raise ValueError(
            f"evaluate_transfer: need n_episodes >= 1, processes >= 1; got {n_episodes}, {processes}"
        )
    states = initial_states(n_episodes, seed)
    if env_id == UPKIE_LIKE:
        return run_batched(policy, config, states, steps, delay, pitch_bias)
    robot = {"delay": delay, "pitch_bias": pitch_bias}
    if processes == 1:
        return run_episodes(
            policy, config, states, env_id, steps, show_progress=show_progress, **robot
        )
    import multiprocessing as mp

    chunks = np.array_split(np.arange(n_episodes), processes)
    jobs = [(policy, config, states[c], env_id, steps, robot) for c in chunks if len(c)]
    with mp.get_context("spawn").Pool(len(jobs)) as pool:
        parts = pool.map(_worker, jobs)
    return TransferResult(
        env_id,
        np.concatenate([p.up for p in parts]),
        np.concatenate([p.lengths for p in parts]),
        np.concatenate([p.drift for p in parts]),
        parts[0].pitch,
        max_drift=np.concatenate([p.max_drift for p in parts]),
        dt=parts[0].dt,
    )


def success_table(rows: dict[str, dict]) -> str:
    """Markdown table of ``{policy name: {env: TransferResult.summary()}}``."""
    lines = [
        f"| policy | simulator | success (up 10 s, within {DRIFT_BOUND} m) | kept up 10 s | "
        "mean time up (s) | median final drift (m) |",
        "|---|---|---|---|---|---|",
    ]
    for name, by_env in rows.items():
        for env, s in by_env.items():
            lines.append(
                f"| {name} | {env} | {s['success_rate']:.0%} of {s['episodes']} | "
                f"{s['up_rate']:.0%} | {s['mean_time_up_s']:.2f} | {_num(s['median_drift_m'])} |"
            )
    return "\n".join(lines)


def _num(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.3f}"
