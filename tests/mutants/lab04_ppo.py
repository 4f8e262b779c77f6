"""Plausible wrong answers to lab 4; each must earn less than full marks."""

import numpy as np
import torch

from course_lib.rl import clipped_surrogate_loss, doctor, gae, presets
from tests.mutants import training_route_mutants


def no_bootstrap_on_truncation(rewards, values, next_values, terminated, dones, gamma, lam):
    """Treats every episode end as terminal: V(final obs) is dropped on truncation too."""
    return gae(rewards, values, next_values, dones, dones, gamma, lam)


def no_done_mask(rewards, values, next_values, terminated, dones, gamma, lam):
    """Forgets (1 - done) in the recursion: advantages leak across episodes."""
    return gae(rewards, values, next_values, terminated, np.zeros_like(dones), gamma, lam)


def lambda_forgotten(rewards, values, next_values, terminated, dones, gamma, lam):
    """Carries gamma * A_{t+1} instead of gamma * lambda * A_{t+1}."""
    return gae(rewards, values, next_values, terminated, dones, gamma, 1.0)


def returns_not_advantages(rewards, values, next_values, terminated, dones, gamma, lam):
    """Returns the value targets A + V instead of the advantages A."""
    return gae(rewards, values, next_values, terminated, dones, gamma, lam) + values


def wrong_axis(advantages):
    """Normalizes each env's column separately (statistics over axis 0)."""
    a = np.asarray(advantages, dtype=float)
    return (a - a.mean(axis=0)) / (a.std(axis=0) + 1e-8)


def wrong_axis_time(advantages):
    """Normalizes each time step across envs (statistics over the last axis)."""
    a = np.asarray(advantages, dtype=float)
    return (a - a.mean(axis=-1, keepdims=True)) / (a.std(axis=-1, keepdims=True) + 1e-8)


def not_centered(advantages):
    """Divides by the standard deviation without subtracting the mean."""
    a = np.asarray(advantages, dtype=float)
    return a / (a.std() + 1e-8)


def ratio_inverted(log_probs, old_log_probs, advantages, clip_range):
    """Uses pi_old / pi instead of pi / pi_old."""
    ratio = torch.exp(old_log_probs - log_probs)
    clipped = torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
    return -torch.min(ratio * advantages, clipped * advantages).mean()


def clip_on_advantage(log_probs, old_log_probs, advantages, clip_range):
    """Clips the advantage to [1 - eps, 1 + eps] instead of the ratio."""
    ratio = torch.exp(log_probs - old_log_probs)
    clipped = ratio * torch.clamp(advantages, 1 - clip_range, 1 + clip_range)
    return -torch.min(ratio * advantages, clipped).mean()


def max_instead_of_min(log_probs, old_log_probs, advantages, clip_range):
    """Takes the optimistic max of the two surrogates instead of the pessimistic min."""
    ratio = torch.exp(log_probs - old_log_probs)
    clipped = torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
    return -torch.max(ratio * advantages, clipped * advantages).mean()


def surrogate_not_negated(log_probs, old_log_probs, advantages, clip_range):
    """Returns the objective to maximize instead of the loss to minimize."""
    return -clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip_range)


def absolute_error(values, returns):
    """Mean absolute error instead of mean squared error."""
    return (values - returns).abs().mean()


def summed_squares(values, returns):
    """Sums the squared errors instead of averaging them."""
    return ((values - returns) ** 2).sum()


def no_square(values, returns):
    """Averages the signed errors: positive and negative errors cancel."""
    return (values - returns).mean()


# ----------------------------------------------------------------------------------------------
# train_ppo: the given cell, with what a student can change around it (their four answers, and
# cells that rebind the names it uses)

LAB = "lab04_ppo"

NOT_NEGATED = """
def clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip_range):
    ratio = torch.exp(log_probs - old_log_probs)
    clipped = torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range)
    return torch.min(ratio * advantages, clipped * advantages).mean()
"""

NO_GRADIENT = """
def clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip_range):
    ratio = torch.exp(log_probs - old_log_probs)
    clipped = torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range)
    return 0.0 * -torch.min(ratio * advantages, clipped * advantages).mean()
"""

# GAE that treats every episode end as terminal (the function's own checks reject it).
NO_BOOTSTRAP_GAE = """
def gae(rewards, values, next_values, terminated, dones, gamma, lam):
    rewards = np.asarray(rewards, dtype=float)
    not_done = 1.0 - np.asarray(dones, dtype=float)
    deltas = rewards + gamma * not_done * np.asarray(next_values) - np.asarray(values)
    advantages = np.zeros_like(rewards)
    running = np.zeros_like(rewards[0])
    for t in reversed(range(len(rewards))):
        running = deltas[t] + gamma * lam * not_done[t] * running
        advantages[t] = running
    return advantages
"""

# A value loss with the absolute error (the function's own checks reject it).
ABSOLUTE_VALUE_LOSS = """
def value_loss(values, returns):
    return torch.mean(torch.abs(values - returns))
"""

# Correct hand-written pieces that are not the graded ones, for the routes below.
HAND_WRITTEN = """
def _my_gae(rewards, values, next_values, terminated, dones, gamma, lam):
    delta = rewards + gamma * np.logical_not(terminated) * next_values - values
    out, a = np.zeros_like(delta), np.zeros_like(delta[0])
    for t in range(len(delta) - 1, -1, -1):
        a = delta[t] + gamma * lam * np.logical_not(dones[t]) * a
        out[t] = a
    return out


def _my_normalize(advantages):
    return (advantages - np.mean(advantages)) / (np.std(advantages) + 1e-8)


def _my_clipped(log_probs, old_log_probs, advantages, clip_range):
    ratio = torch.exp(log_probs - old_log_probs)
    return -torch.minimum(ratio * advantages, ratio.clamp(1 - clip_range, 1 + clip_range) * advantages).mean()


def _my_value_loss(values, returns):
    return ((values - returns) ** 2).mean()


def _my_returns(rewards, dones, gamma):
    out = np.zeros(np.shape(rewards))
    g = np.zeros(np.shape(rewards)[1:])
    for t in range(len(rewards) - 1, -1, -1):
        g = rewards[t] + gamma * np.logical_not(dones[t]) * g
        out[t] = g
    return out


def _my_loss(log_probs, weights):
    return -(log_probs * weights).mean()


_train = train
"""


_notebook = training_route_mutants(LAB, "train_ppo", HAND_WRITTEN)


run_with_wrong_sign = _notebook(
    "run_with_wrong_sign",
    "The surrogate is maximized as a loss: the policy learns to fall.",
    answers={"clipped_surrogate_loss": NOT_NEGATED},
)
run_too_short = _notebook(
    "run_too_short",
    "Stops after 5000 steps: not enough to solve CartPole.",
    body="return _train(config.replace(total_timesteps=5_000), **pieces)",
)
run_without_learning = _notebook(
    "run_without_learning",
    "A policy loss with zero gradient: the policy stays random.",
    answers={"clipped_surrogate_loss": NO_GRADIENT},
)

# Routes that reach the outcome (a policy that solves CartPole) by another route.
seed_always_zero = _notebook(
    "seed_always_zero",
    "Trains with seed 0 whatever seed it is asked for (the seed that worked in the notebook).",
    body="return _train(config.replace(seed=0), **pieces)",
)
seed_fixed_other = _notebook(
    "seed_fixed_other",
    "Trains with a fixed seed of its own (3) whatever seed it is asked for.",
    body="return _train(config.replace(seed=3), **pieces)",
)
hand_written_pieces = _notebook(
    "hand_written_pieces",
    "The graded gae drops the bootstrap on truncation; the run trains with correct hand-written "
    "pieces.",
    answers={"gae": NO_BOOTSTRAP_GAE},
    body="return _train(config, advantage_fn=_my_gae, normalize_fn=_my_normalize, "
    "policy_loss_fn=_my_clipped, value_loss_fn=_my_value_loss)",
)
outputs_unused = _notebook(
    "outputs_unused",
    "Calls the graded (absolute-error) value_loss at every step, but trains on a correct copy's "
    "output.",
    answers={"value_loss": ABSOLUTE_VALUE_LOSS},
    body="""
    def both(values, returns):
        pieces["value_loss_fn"](values, returns)
        return _my_value_loss(values, returns)

    return _train(config, **{**pieces, "value_loss_fn": both})
    """,
)
other_algorithm = _notebook(
    "other_algorithm",
    "Trains the library's REINFORCE instead (lab 3's configuration), with hand-written pieces, "
    "at the asked seed: it solves CartPole without the student's four functions.",
    body="return _train(presets.cartpole_reinforce(ENV_ID, seed=config.seed, total_episodes=800), "
    "returns_fn=_my_returns, policy_loss_fn=_my_loss, value_loss_fn=_my_value_loss)",
)
tuned_hyperparameters = _notebook(
    "tuned_hyperparameters",
    "The student's pieces with other hyperparameters (10 epochs, a smaller learning rate).",
    body="return _train(config.replace(n_epochs=10, learning_rate=3e-3), **pieces)",
)
bigger_budget = _notebook(
    "bigger_budget",
    "The student's pieces with 3x the lab's budget of env steps.",
    body="return _train(config.replace(total_timesteps=3 * config.total_timesteps), **pieces)",
)
best_of_three_seeds = _notebook(
    "best_of_three_seeds",
    "Trains at the asked seed and the next two, and returns the run that solved soonest.",
    body="""
    runs = [_train(config.replace(seed=config.seed + k), **pieces) for k in range(3)]
    return min(runs, key=lambda r: r.solved_timesteps or float("inf"))
    """,
)

ROUTES = [
    seed_always_zero,
    seed_fixed_other,
    hand_written_pieces,
    outputs_unused,
    other_algorithm,
    tuned_hyperparameters,
    bigger_budget,
    best_of_three_seeds,
]


# ----------------------------------------------------------------------------------------------
# The doctor: diagnoses that read one metric instead of the whole chart, and fixes that do not
# repair the broken setting


def _key() -> dict:
    from graders.lab04_ppo import reference_diagnosis

    return reference_diagnosis()


def _run_where(setting: str, nth: int = 0) -> str:
    return [run for run, s in _key().items() if s == setting][nth]


def everything_is_the_learning_rate():
    """Blames the learning rate for every run (the first suspect, whatever the chart says)."""
    return dict.fromkeys(doctor.BROKEN_RUNS, "learning_rate")


def clip_fraction_read_as_a_big_step():
    """Reads a high clip_fraction as a too-large step and ignores the tiny approx_kl beside it:
    the clip-range run diagnosed as the learning rate."""
    return {**_key(), _run_where("clip_range"): "learning_rate"}


def entropy_alone():
    """Reads the entropy pinned at its maximum as the entropy bonus, without looking at the
    critic: the frozen run (learning rate too small, critic frozen too) blamed on ent_coef."""
    small_lr = min(
        (r for r, s in _key().items() if s == "learning_rate"),
        key=lambda r: doctor.load_runs()[r]["train/approx_kl"][1][0],
    )
    return {**_key(), small_lr: "ent_coef"}


def tiny_value_loss_is_a_healthy_critic():
    """Takes the value loss of 1e-4 for a critic that fits well, and blames the critic's run on
    gamma instead (the gamma and vf_coef runs swapped)."""
    return {**_key(), _run_where("gamma"): "vf_coef", _run_where("vf_coef"): "gamma"}


def patient_unchanged():
    """Hands back the patient's configuration as it is."""
    return doctor.patient_config()


def the_lab_configuration():
    """Hands back part 5's working configuration instead of repairing the patient's."""
    return presets.cartpole_ppo("course/CartPole-v1")


def compensates_with_the_learning_rate():
    """Changes the learning rate, not the broken setting (a change that does not repair it)."""
    return doctor.patient_config().replace(learning_rate=5e-3)


def compensates_with_lambda():
    """Sets gae_lambda to 1 (Monte-Carlo advantages need no critic), leaving the critic broken."""
    return doctor.patient_config().replace(gae_lambda=1.0)


def repairs_and_retunes():
    """Repairs the broken setting and also changes the learning rate: two settings changed."""
    from graders.lab04_ppo import reference_fixed_config

    return reference_fixed_config().replace(learning_rate=1e-3)


def longer_budget():
    """Gives the patient a bigger budget instead of a repair."""
    return doctor.patient_config().replace(total_timesteps=300_000)


MUTANTS = {
    "grade_gae": [
        no_bootstrap_on_truncation,
        no_done_mask,
        lambda_forgotten,
        returns_not_advantages,
    ],
    "grade_normalize_advantages": [wrong_axis, wrong_axis_time, not_centered],
    "grade_clipped_surrogate_loss": [
        ratio_inverted,
        clip_on_advantage,
        max_instead_of_min,
        surrogate_not_negated,
    ],
    "grade_value_loss": [absolute_error, summed_squares, no_square],
    "grade_train_ppo": [run_with_wrong_sign, run_too_short, run_without_learning, *ROUTES],
    "grade_diagnosis": [
        everything_is_the_learning_rate,
        clip_fraction_read_as_a_big_step,
        entropy_alone,
        tiny_value_loss_is_a_healthy_critic,
    ],
    "grade_fixed_config": [
        patient_unchanged,
        the_lab_configuration,
        compensates_with_the_learning_rate,
        compensates_with_lambda,
        repairs_and_retunes,
        longer_budget,
    ],
}
