"""Lab 5's references and hidden checks (instructor edition only).

The public checks are in :mod:`course_lib.grading.lab05_balancing_upkie`.
"""

from __future__ import annotations

import numpy as np

from course_lib.grading import lab05_balancing_upkie as public
from course_lib.grading.checks import CheckFailed, assert_close, fresh_rng
from course_lib.grading.lab05_balancing_upkie import (
    CHECK_ROBOTS,
    RANGES,
    _draw,
    _history_inputs,
    _random_obs,
    check_design_transfers,
)
from course_lib.robots import components, rewards
from course_lib.robots.pipeline import DEFAULT_RANDOMIZATION, BalancerConfig, plain_config

# ----------------------------------------------------------------------------------------------
# Reference implementations (the library's)

reference_tip_reward = rewards.tip_reward
reference_push_history = components.push_history
reference_low_pass_step = components.low_pass_step
reference_sample_randomization = components.sample_randomization


def reference_design() -> BalancerConfig:
    """The reference design: lecture 7's recipe written out from lecture 6's starting point,
    with the crooked IMU's bias randomized over a range wider than the robot's 0.06 rad."""
    start = plain_config()
    return start.replace(
        # what the robot does that the model does not: randomize the model around the gap...
        # ...and the IMU's mounting: the policy must not take the pitch reading's zero for upright
        randomization={**DEFAULT_RANDOMIZATION, "pitch_bias": (-0.08, 0.08)},
        action_noise=0.05,
        observation_noise=(0.005, 0.001, 0.05, 0.01),
        # let the policy see its recent commands, and command an acceleration, not a jump
        history=10,
        acceleration=True,
        # stay near the start: a 0.3 m tip kernel that a 1 s horizon can see
        reward_sigma=0.3,
        ppo={**start.ppo, "gamma": 0.995},
        # train from starts wider than the robot's, keep the latest near-best validated policy
        curriculum={**start.curriculum, "init_pitch_rate": 0.4},
        validation_tolerance=0.01,
    )


grade_tip_reward = public.grade_tip_reward.extend(reference=reference_tip_reward)
grade_push_history = public.grade_push_history.extend(reference=reference_push_history)
grade_low_pass_step = public.grade_low_pass_step.extend(reference=reference_low_pass_step)
grade_sample_randomization = public.grade_sample_randomization.extend(
    reference=reference_sample_randomization
)
grade_design = public.grade_design.extend(reference=reference_design)

# ----------------------------------------------------------------------------------------------
# Hidden checks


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


@grade_push_history.check(points=1, hidden=True)
def history_of_length_one(student):
    history, pair = _history_inputs(fresh_rng(), k=1)
    assert_close(student(history, pair), pair[:, None, :], what="push_history with k = 1")
    history, pair = _history_inputs(fresh_rng(), n=1, k=3, d=2)
    assert_close(student(history, pair), reference_push_history(history, pair), what="one env")


@grade_low_pass_step.check(points=1, hidden=True)
def zero_time_constant_passes_the_action_through(student):
    rng = fresh_rng()
    y, a = rng.normal(size=(4, 2)), rng.normal(size=(4, 2))
    assert_close(student(y, a, 0.005, 0.0), a, what="low_pass_step with time_constant = 0")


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


@grade_design.check(points=2, hidden=True, time_limit=600)
def keeps_the_other_crooked_upkie_up_from_other_states(student):
    check_design_transfers(student, *CHECK_ROBOTS[1])
