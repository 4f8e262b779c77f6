"""Checks of lab 5: the pieces of the balancer pipeline, and a balancer that transfers.

Graded functions (their names in the lab notebook):

- ``tip_reward(obs, leg_length=0.58, sigma=0.05) -> (n,)``: the slides' reward.
- ``push_history(history (n, k, d), pair (n, d)) -> (n, k, d)``: drop the oldest entry, append
  the newest (oldest first).
- ``low_pass_step(filtered, action, dt, time_constant) -> (n, m)``: one step of a first-order
  low-pass filter.
- ``sample_randomization(ranges, n, seed) -> {name: (n,)}``: uniform draws, reproducible.
- ``balancer``: the student's :class:`~course_lib.robots.pipeline.TrainedBalancer`, judged on
  the PyBullet Upkie: kept up for 10 s from at least ``SHARE`` of seeded initial states.
"""

from __future__ import annotations

import functools

import numpy as np

from course_lib.grading.checks import (
    CheckFailed,
    Grader,
    assert_close,
    compare_with_reference,
    fresh_rng,
)
from course_lib.robots import components, rewards
from course_lib.robots.pipeline import TrainedBalancer, robust_config, train_balancer
from course_lib.robots.transfer import initial_states, run_episodes

SHARE = 0.8  # share of PyBullet episodes the balancer must keep up for 10 s
EPISODES = 10

reference_tip_reward = rewards.tip_reward
reference_push_history = components.push_history
reference_low_pass_step = components.low_pass_step
reference_sample_randomization = components.sample_randomization


def lab_config(seed: int = 0):
    """The lab's run: the slides' recipe (randomization, noise, history 2, curriculum)."""
    return robust_config(seed=seed, name="lab 5")


def reference_train(seed: int = 0, **pieces) -> TrainedBalancer:
    """Train the lab's balancer with the given pieces (``reward_fn``, ``push_fn``, ``step_fn``,
    ``sampler``; defaults: the library's)."""
    config = lab_config(seed)
    result = train_balancer(config, show_progress=False, **pieces)
    return TrainedBalancer(result.policy, config)


@functools.lru_cache(maxsize=1)
def _reference_balancer() -> TrainedBalancer:
    return reference_train(0)


def reference_balancer():
    """The reference outcome (trained once per process, deterministic for the seed)."""
    return _reference_balancer()


def _random_obs(rng, n=64):
    scale = np.array([0.5, 0.3, 2.0, 1.0])
    return rng.normal(size=(n, 4)) * scale


# ----------------------------------------------------------------------------------------------
# tip_reward

grade_tip_reward = Grader("tip_reward", reference=reference_tip_reward)


@grade_tip_reward.check(points=2)
def matches_reference_on_random_states(student):
    compare_with_reference(
        student, reference_tip_reward, make_inputs=lambda rng: (_random_obs(rng),)
    )


@grade_tip_reward.check(points=1, hidden=True)
def other_leg_length_and_sigma(student):
    rng = fresh_rng()
    obs = _random_obs(rng, 32)
    assert_close(
        student(obs, 0.4, 0.1),
        reference_tip_reward(obs, 0.4, 0.1),
        what="tip_reward(obs, 0.4, 0.1)",
    )
    upright = np.zeros((3, 4))
    assert_close(student(upright), np.ones(3), what="reward of the upright robot at the origin")


# ----------------------------------------------------------------------------------------------
# push_history

grade_push_history = Grader("push_history", reference=reference_push_history)


def _history_inputs(rng, n=5, k=4, d=5):
    return rng.normal(size=(n, k, d)), rng.normal(size=(n, d))


@grade_push_history.check(points=2)
def oldest_first_newest_last(student):
    compare_with_reference(student, reference_push_history, make_inputs=_history_inputs)


@grade_push_history.check(points=1)
def does_not_modify_its_input(student):
    history, pair = _history_inputs(fresh_rng())
    before = history.copy()
    student(history, pair)
    if not np.array_equal(history, before):
        raise CheckFailed("push_history changed the history it was given: return a new array")


@grade_push_history.check(points=1, hidden=True)
def history_of_length_one(student):
    history, pair = _history_inputs(fresh_rng(), k=1)
    assert_close(student(history, pair), pair[:, None, :], what="push_history with k = 1")
    history, pair = _history_inputs(fresh_rng(), n=1, k=3, d=2)
    assert_close(student(history, pair), reference_push_history(history, pair), what="one env")


# ----------------------------------------------------------------------------------------------
# low_pass_step

grade_low_pass_step = Grader("low_pass_step", reference=reference_low_pass_step)


@grade_low_pass_step.check(points=2)
def matches_reference(student):
    def inputs(rng):
        return (
            rng.normal(size=(6, 1)),
            rng.normal(size=(6, 1)),
            0.005,
            float(rng.uniform(0.01, 0.2)),
        )

    compare_with_reference(student, reference_low_pass_step, make_inputs=inputs)


@grade_low_pass_step.check(points=1)
def step_response_reaches_63_percent_after_one_time_constant(student):
    y, dt, tc = np.zeros((1, 1)), 0.001, 0.05
    for _ in range(int(round(tc / dt))):
        y = student(y, np.ones((1, 1)), dt, tc)
    value = float(np.asarray(y).ravel()[0])
    if not 0.6 < value < 0.66:
        raise CheckFailed(
            f"after one time constant the step response is {value:.3f}, expected 0.63"
        )


@grade_low_pass_step.check(points=1, hidden=True)
def zero_time_constant_passes_the_action_through(student):
    rng = fresh_rng()
    y, a = rng.normal(size=(4, 2)), rng.normal(size=(4, 2))
    assert_close(student(y, a, 0.005, 0.0), a, what="low_pass_step with time_constant = 0")


# ----------------------------------------------------------------------------------------------
# sample_randomization

grade_sample_randomization = Grader(
    "sample_randomization", reference=reference_sample_randomization
)

RANGES = {"body_mass": (0.8, 1.2), "leg_length": (0.5, 1.1), "delay": (0.0, 3.0)}


def _draw(student, ranges, n, seed):
    out = student(ranges, n, seed)
    if not isinstance(out, dict) or set(out) != set(ranges):
        raise CheckFailed(f"expected a dict with keys {sorted(ranges)}, got {type(out).__name__}")
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


@grade_sample_randomization.check(points=1)
def shapes_and_ranges(student):
    out = _draw(student, RANGES, 500, 0)
    for name, (low, high) in RANGES.items():
        v = out[name]
        if v.shape != (500,):
            raise CheckFailed(f"{name}: expected shape (500,), got {v.shape}")
        if v.min() < low or v.max() > high:
            raise CheckFailed(
                f"{name}: values outside [{low}, {high}]: {v.min():.3f}..{v.max():.3f}"
            )


@grade_sample_randomization.check(points=1)
def same_seed_same_draws(student):
    a, b = _draw(student, RANGES, 20, 7), _draw(student, RANGES, 20, 7)
    for name in RANGES:
        if not np.array_equal(a[name], b[name]):
            raise CheckFailed(f"{name}: two calls with seed 7 gave different values")


@grade_sample_randomization.check(points=1)
def different_seeds_different_draws(student):
    a, b = _draw(student, RANGES, 20, 1), _draw(student, RANGES, 20, 2)
    if any(np.array_equal(a[k], b[k]) for k in RANGES):
        raise CheckFailed("seeds 1 and 2 gave the same values")


@grade_sample_randomization.check(points=1, hidden=True)
def uniform_and_independent(student):
    n = 20_000
    out = _draw(student, {"a": (0.0, 1.0), "b": (0.0, 1.0), "c": (2.0, 4.0)}, n, 3)
    for name, (low, high) in {"a": (0.0, 1.0), "c": (2.0, 4.0)}.items():
        mean, std = out[name].mean(), out[name].std()
        if abs(mean - (low + high) / 2) > 0.02 * (high - low) or abs(
            std - (high - low) / 12**0.5
        ) > 0.02 * (high - low):
            raise CheckFailed(
                f"{name}: mean {mean:.3f} and std {std:.3f} are not those of a uniform law"
            )
    corr = np.corrcoef(out["a"], out["b"])[0, 1]
    if abs(corr) > 0.05:
        raise CheckFailed(
            f"parameters a and b are correlated ({corr:.2f}): draw each one separately"
        )


@grade_sample_randomization.check(points=1, hidden=True)
def uses_a_generator_it_is_given(student):
    g1, g2 = np.random.default_rng(5), np.random.default_rng(5)
    a, b = _draw(student, RANGES, 10, g1), _draw(student, RANGES, 10, g2)
    c = _draw(student, RANGES, 10, g1)
    if not all(np.array_equal(a[k], b[k]) for k in RANGES):
        raise CheckFailed("two generators in the same state gave different draws")
    if all(np.array_equal(a[k], c[k]) for k in RANGES):
        raise CheckFailed(
            "a generator given twice gave the same draws: draw from it, do not reseed"
        )


# ----------------------------------------------------------------------------------------------
# the outcome: a balancer that transfers to the PyBullet Upkie

grade_balancer = Grader("balancer", reference=reference_balancer)


def _as_balancer(student) -> TrainedBalancer:
    if not isinstance(student, TrainedBalancer):
        student = student()
    if not isinstance(student, TrainedBalancer):
        raise CheckFailed(f"expected a TrainedBalancer, got {type(student).__name__}")
    return student


def _check_transfer(student, seed: int):
    balancer = _as_balancer(student)
    allowed = int(round(EPISODES * (1 - SHARE)))  # stop as soon as the check is lost
    result = run_episodes(
        balancer.policy,
        balancer.config,
        initial_states(EPISODES, seed),
        show_progress=False,
        max_failures=allowed,
    )
    fallen = len(result.up) - int(result.up.sum())
    if fallen > allowed:
        raise CheckFailed(
            f"the PyBullet Upkie fell in {fallen} of the first {len(result.up)} of {EPISODES} "
            f"seeded episodes (seed {seed}); at most {allowed} may fall. Mean time up: "
            f"{result.summary()['mean_time_up_s']:.1f} s"
        )


@grade_balancer.check(points=2, time_limit=240)
def keeps_the_pybullet_upkie_up(student):
    _check_transfer(student, seed=100)


@grade_balancer.check(points=2, hidden=True, time_limit=240)
def keeps_it_up_from_other_initial_states(student):
    _check_transfer(student, seed=200)
