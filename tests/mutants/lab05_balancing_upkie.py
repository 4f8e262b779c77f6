"""Plausible wrong answers to lab 5; each must earn less than full marks."""

import numpy as np

from course_lib.robots import components, rewards
from course_lib.robots.pipeline import DEFAULT_RANDOMIZATION, TrainedBalancer, plain_config


def tip_with_cos(obs, leg_length=0.58, sigma=0.05):
    """Uses cos(pitch) for the horizontal offset of the tip."""
    p_tip = obs[:, 1] + leg_length * np.cos(obs[:, 0])
    return np.exp(-np.square(p_tip / sigma))


def tip_without_leg(obs, leg_length=0.58, sigma=0.05):
    """Forgets the leg: rewards the wheel's position only."""
    return np.exp(-np.square(obs[:, 1] / sigma))


def tip_not_squared(obs, leg_length=0.58, sigma=0.05):
    """exp(-|p_tip| / sigma): a Laplace bump instead of the Gaussian one."""
    return np.exp(-np.abs(rewards.tip_position(obs, leg_length)) / sigma)


def tip_sigma_ignored(obs, leg_length=0.58, sigma=0.05):
    """Hard-codes sigma = 0.05."""
    return rewards.tip_reward(obs, leg_length, 0.05)


def history_newest_first(history, pair):
    """History in the wrong order: the newest pair is put first."""
    return np.concatenate([pair[:, None, :], history[:, :-1]], axis=1)


def history_drops_newest(history, pair):
    """Drops the newest old entry instead of the oldest one."""
    return np.concatenate([history[:, :-1], pair[:, None, :]], axis=1)


def history_in_place(history, pair):
    """Shifts the caller's array in place (and returns it)."""
    history[:, :-1] = history[:, 1:].copy()
    history[:, -1] = pair
    return history


def filter_coefficient_inverted(filtered, action, dt, time_constant):
    """alpha = T / (T + dt) instead of dt / (T + dt): the filter follows too fast, or not at all."""
    alpha = time_constant / (time_constant + dt)
    return filtered + alpha * (action - filtered)


def filter_alpha_dt_over_t(filtered, action, dt, time_constant):
    """alpha = dt / T: explodes at T = 0, slightly too fast otherwise."""
    alpha = dt / max(time_constant, 1e-12)
    return filtered + min(alpha, 1.0) * (action - filtered)


def filter_forgets_state(filtered, action, dt, time_constant):
    """Returns alpha * a: forgets the previous output."""
    return dt / (time_constant + dt) * np.asarray(action)


def random_ignores_seed(ranges, n, seed):
    """Randomization that ignores its seed (a fresh generator every call)."""
    rng = np.random.default_rng()
    return {k: rng.uniform(lo, hi, size=n) for k, (lo, hi) in ranges.items()}


def random_one_draw_for_all(ranges, n, seed):
    """Reuses one uniform draw for every parameter: parameters perfectly correlated."""
    u = np.random.default_rng(seed).uniform(size=n)
    return {k: lo + (hi - lo) * u for k, (lo, hi) in ranges.items()}


def random_ignores_ranges(ranges, n, seed):
    """Draws in [0, 1] whatever the range."""
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(size=n) for k in ranges}


def random_reseeds_generator(ranges, n, seed):
    """Turns a Generator into a fixed seed: the same draws at every reset."""
    if isinstance(seed, np.random.Generator):
        seed = 0
    return components.sample_randomization(ranges, n, seed)


def design_the_nominal_run():
    """Lecture 6's starting point as it is: trained on the nominal model only (no noise,
    randomization or history), it falls on PyBullet."""
    return plain_config()


def design_lecture_7_recipe():
    """Lecture 7's recipe copied value by value (not called): it transfers to the calibrated
    PyBullet Upkie; on the lab's crooked one it balances on the wrong angle, and rolls away at
    some training seeds and CPUs, not at others (``benchmarks/lab05_designs.py`` measures it)."""
    start = plain_config()
    return start.replace(
        randomization=dict(DEFAULT_RANDOMIZATION),
        action_noise=0.05,
        observation_noise=(0.005, 0.001, 0.05, 0.01),
        history=10,
        acceleration=True,
        reward_sigma=0.3,
        ppo={**start.ppo, "gamma": 0.995},
        curriculum={**start.curriculum, "init_pitch_rate": 0.4},
        validation_tolerance=0.01,
    )


def design_returns_a_trained_balancer():
    """Submits a policy instead of a configuration: another route to the outcome."""
    return TrainedBalancer(None, plain_config())


MUTANTS = {
    "grade_tip_reward": [tip_with_cos, tip_without_leg, tip_not_squared, tip_sigma_ignored],
    "grade_push_history": [history_newest_first, history_drops_newest, history_in_place],
    "grade_low_pass_step": [
        filter_coefficient_inverted,
        filter_alpha_dt_over_t,
        filter_forgets_state,
    ],
    "grade_sample_randomization": [
        random_ignores_seed,
        random_one_draw_for_all,
        random_ignores_ranges,
        random_reseeds_generator,
    ],
    # design_lecture_7_recipe is not listed: on an AVX2 CPU without AVX-512 (2026-12-23) the
    # recipe, trained at seed 0, passed both crooked robots (10/10 at 0.275 m and 10/10 at
    # 0.436 m median drift) where it rolled 0.6-5.9 m away at seeds 0-2 on the machine the lab
    # was calibrated on. The check does not reliably reject it; that is the lab's defect,
    # recorded in RESULTS ("Lab 5 on two CPU paths") and open in issues 24 and 25, not a mutant.
    "grade_design": [
        design_the_nominal_run,
        design_returns_a_trained_balancer,
    ],
}
