"""Public checks of lab 5: the pieces of the balancer pipeline, and a balancer that transfers.

Graded functions (their names in the lab notebook):

- ``tip_reward(obs, leg_length=0.58, sigma=0.05) -> (n,)``: the slides' reward.
- ``push_history(history (n, k, d), pair (n, d)) -> (n, k, d)``: drop the oldest entry, append
  the newest (oldest first).
- ``low_pass_step(filtered, action, dt, time_constant) -> (n, m)``: one step of a first-order
  low-pass filter.
- ``sample_randomization(ranges, n, seed) -> {name: (n,)}``: uniform draws, reproducible.
- ``design() -> BalancerConfig``: the student's training run (reward, history, filter, action,
  noise, randomization, curriculum), without lecture 7's ``robust_config`` (:data:`RECIPE`).
  The grader trains it (the library's pieces, seed 0 and, if that run misses a check, seed 1:
  :data:`DESIGN_SEEDS`; the lab's budget: :data:`NOT_A_DESIGN`) and requires that at least
  ``SHARE`` of 10 seeded PyBullet episodes stay
  up 10 s and end within 0.5 m of their start, on the lab's robot: a PyBullet Upkie whose IMU
  is mounted crooked, its pitch reading :data:`PITCH_BIAS` rad off one way (public check), then
  the other way, from 10 other states (hidden). Lecture 7's recipe keeps that robot up but
  leans on the wrong angle; how far it then rolls depends on the run (``benchmarks/RESULTS.md``:
  0.6-5.9 m at three seeds on one machine, within 0.5 m at seed 0 on an AVX2 one), so this
  check does not reliably reject a copy of it (an open defect: the lab needs a part that only
  understanding passes, issue 25). The student submits a
  configuration, never a policy: no policy trained by another route can reach the check.
  Calibration: the check has no random input (fixed states, fixed training seeds,
  deterministic training and simulation on a machine), so on one machine a design passes or
  fails every grading alike. Across machines PPO's outcome moves (another SIMD path is another
  training run): what the reference design and the recipe do at other training seeds and on two
  CPU paths is measured in ``benchmarks/RESULTS.md`` ("Lab 5: the reference design", "Lab 5 on
  two CPU paths"), which is why a check has two training seeds.
"""

from __future__ import annotations

import numpy as np

from course_lib.grading.checks import (
    CheckFailed,
    Grader,
    compare_with_reference,
    fresh_rng,
)
from course_lib.robots.pipeline import (
    BalancerConfig,
    TrainedBalancer,
    robust_config,
    train_balancer,
)
from course_lib.robots.transfer import check_transfer

SHARE = 0.8  # share of PyBullet episodes the balancer must keep up for 10 s
EPISODES = 10

LAB = "lab05_balancing_upkie"
REWARDS = (
    "course_lib.robots.rewards.tip_reward",
    "course_lib.robots.rewards.tip_position",
    "course_lib.robots.rewards.slides_reward",
    "course_lib.robots.rewards.shaped_reward",
    "course_lib.robots.rewards.alive_tip_reward",
)
HISTORY = ("course_lib.robots.components.push_history",)
LOW_PASS = ("course_lib.robots.components.low_pass_step",)
SAMPLER = ("course_lib.robots.components.sample_randomization",)


def _random_obs(rng, n=64):
    scale = np.array([0.5, 0.3, 2.0, 1.0])
    return rng.normal(size=(n, 4)) * scale


# ----------------------------------------------------------------------------------------------
# tip_reward

grade_tip_reward = Grader("tip_reward", lab=LAB, hidden_points=1, off_limits=REWARDS)


@grade_tip_reward.check(points=2)
def matches_reference_on_random_states(student):
    compare_with_reference(
        student, grade_tip_reward.expected, make_inputs=lambda rng: (_random_obs(rng),)
    )


# ----------------------------------------------------------------------------------------------
# push_history

grade_push_history = Grader("push_history", lab=LAB, hidden_points=1, off_limits=HISTORY)


def _history_inputs(rng, n=5, k=4, d=5):
    return rng.normal(size=(n, k, d)), rng.normal(size=(n, d))


@grade_push_history.check(points=2)
def oldest_first_newest_last(student):
    compare_with_reference(student, grade_push_history.expected, make_inputs=_history_inputs)


@grade_push_history.check(points=1)
def does_not_modify_its_input(student):
    history, pair = _history_inputs(fresh_rng())
    before = history.copy()
    student(history, pair)
    if not np.array_equal(history, before):
        raise CheckFailed("push_history changed the history it was given: return a new array")


# ----------------------------------------------------------------------------------------------
# low_pass_step

grade_low_pass_step = Grader("low_pass_step", lab=LAB, hidden_points=1, off_limits=LOW_PASS)


@grade_low_pass_step.check(points=2)
def matches_reference(student):
    def inputs(rng):
        return (
            rng.normal(size=(6, 1)),
            rng.normal(size=(6, 1)),
            0.005,
            float(rng.uniform(0.01, 0.2)),
        )

    compare_with_reference(student, grade_low_pass_step.expected, make_inputs=inputs)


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


# ----------------------------------------------------------------------------------------------
# sample_randomization

grade_sample_randomization = Grader(
    "sample_randomization", lab=LAB, hidden_points=2, off_limits=SAMPLER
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


# ----------------------------------------------------------------------------------------------
# design: the student's training run, trained by the grader, judged on PyBullet

#: initial-state seeds of the public and the hidden check (10 episodes each)
STATE_SEEDS = (100, 200)
#: the lab's robot: its pitch reads this many rad off (3.4 degrees), + on the public check's
#: robot, - on the hidden one's (the true state judges the episode)
PITCH_BIAS = 0.06
#: the robot of each check: (initial-state seed, pitch bias in rad)
CHECK_ROBOTS = ((STATE_SEEDS[0], PITCH_BIAS), (STATE_SEEDS[1], -PITCH_BIAS))
#: the training seeds of every grading, tried in order: a check passes if the run of the first
#: seed passes it, or else the run of the second (trained only then). Training is deterministic
#: for a seed on one machine, but PPO's outcome moves with the seed and with the CPU's SIMD path
#: (another ``exp``, ``tanh`` and matmul in the last bits): the reference design misses the
#: check at seed 0 on one path and passes on the other ("Lab 5 on two CPU paths" in RESULTS),
#: so one run alone would grade a correct design by its machine.
DESIGN_SEEDS = (0, 1)
DESIGN_SEED = DESIGN_SEEDS[0]
#: the lab's budget and how a run is judged, the same for every design: the grader sets these
#: fields (then these PPO fields) to the lab's values, whatever ``design()`` says. Everything else
#: (reward, history, filter, action, noise, randomization, curriculum, the other PPO settings,
#: which validated policy is kept) is the student's to choose.
NOT_A_DESIGN = ("episode_steps", "validation_every", "validation_episodes")
NOT_A_DESIGN_PPO = ("total_timesteps", "num_envs", "hidden")
#: lecture 7's recipe: the design is the student's own
RECIPE = ("course_lib.robots.pipeline.robust_config",)

_RUNS: dict = {}  # the last design's runs in this process: {key: (balancer, result, transfers)}


def design_config(student, seed: int = DESIGN_SEED) -> BalancerConfig:
    """``student()``, checked to be a :class:`BalancerConfig`, with the lab's budget
    (:data:`NOT_A_DESIGN`) and the training seed ``seed``."""
    config = student()
    if not isinstance(config, BalancerConfig):
        raise CheckFailed(
            f"design() must return a BalancerConfig, got {type(config).__name__} (start from "
            "plain_config(...) or BalancerConfig(...))"
        )
    budget = robust_config()
    ppo = {**config.ppo, **{k: budget.ppo[k] for k in NOT_A_DESIGN_PPO}}
    fixed = {f: getattr(budget, f) for f in NOT_A_DESIGN}
    return config.replace(seed=seed, name="your design", ppo=ppo, **fixed)


def design_run(student, seed: int = DESIGN_SEED):
    """``(balancer, training result, {(states seed, bias): TransferResult})`` of ``student``'s
    design trained at ``seed``: trained once per process (the checks and the plots after them
    share it), about a minute."""
    config = design_config(student, seed)
    key = repr(config.to_dict())
    design = repr(config.replace(seed=DESIGN_SEED).to_dict())
    if key not in _RUNS:
        if any(k != design for k, _ in _RUNS.values()):  # another design: forget its runs
            _RUNS.clear()
        result = train_balancer(config, show_progress=False)
        _RUNS[key] = (design, (TrainedBalancer(result.policy, config), result, {}))
    return _RUNS[key][1]


def last_design_run():
    """The last run of a check of this process (the one it passed with, else the last trained),
    or None if no design was trained (the notebook plots it after the check, without training
    again)."""
    if _LAST and _LAST[0] in _RUNS:
        return _RUNS[_LAST[0]][1]
    return next(reversed([run for _, run in _RUNS.values()]), None)


_LAST: list = []  # the key of the run that decided the last check


def check_design_transfers(student, seed: int, pitch_bias: float):
    """At least ``SHARE`` of ``EPISODES`` PyBullet episodes from the states of ``seed`` up 10 s
    and within 0.5 m of the start, on the Upkie whose pitch reads ``pitch_bias`` rad off, for the
    run of the first of :data:`DESIGN_SEEDS` that passes (the second is trained only if the
    first misses)."""
    missed = []
    for training_seed in DESIGN_SEEDS:
        balancer, _, transfers = design_run(student, training_seed)
        passed, result, message = check_transfer(
            balancer.policy, balancer.config, EPISODES, seed, share=SHARE, pitch_bias=pitch_bias
        )
        transfers[(seed, pitch_bias)] = result
        _LAST[:] = [repr(balancer.config.to_dict())]
        if passed:
            return
        missed.append(f"trained at seed {training_seed}: {message}")
    raise CheckFailed(
        f"your design, on the Upkie whose pitch reads {pitch_bias:+.2f} rad off, missed with "
        f"both training seeds {DESIGN_SEEDS}: " + "; ".join(missed)
    )


grade_design = Grader("design", outcome=True, lab=LAB, hidden_points=2, off_limits=RECIPE)


@grade_design.check(points=4, time_limit=600)
def keeps_the_crooked_upkie_up_and_near_its_start(student):
    check_design_transfers(student, *CHECK_ROBOTS[0])
