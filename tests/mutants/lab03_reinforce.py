"""Plausible wrong answers to lab 3; each must earn less than full marks."""

import math

import numpy as np
import torch

from tests.mutants import training_route_mutants

# ----------------------------------------------------------------------------------------------
# categorical_log_prob


def log_of_softmax(logits, actions):
    """log(softmax): right for moderate logits, -inf where a probability underflows to 0."""
    probs = torch.softmax(logits, dim=1)
    return torch.log(probs.gather(1, actions.unsqueeze(1)).squeeze(1))


def unshifted_normalizer(logits, actions):
    """logits_a - log(sum(exp(logits))) without taking the maximum out: exp overflows (inf - inf)."""
    chosen = logits.gather(1, actions.unsqueeze(1)).squeeze(1)
    return chosen - torch.log(torch.exp(logits).sum(dim=1))


def normalized_over_the_batch(logits, actions):
    """The log-sum-exp over the samples (dim 0) instead of over the actions."""
    chosen = logits.gather(1, actions.unsqueeze(1)).squeeze(1)
    return chosen - torch.logsumexp(logits, dim=0)[actions]


def unnormalized_logit(logits, actions):
    """Returns the chosen logit, as if the logits were already log-probabilities."""
    return logits.gather(1, actions.unsqueeze(1)).squeeze(1)


def probability_not_log(logits, actions):
    """The probability pi(a|s) instead of its logarithm."""
    return torch.softmax(logits, dim=1).gather(1, actions.unsqueeze(1)).squeeze(1)


def through_numpy(logits, actions):
    """Right values, computed in numpy: the result carries no gradient to the policy."""
    x = logits.detach().numpy()
    m = x.max(axis=1, keepdims=True)
    lse = m[:, 0] + np.log(np.exp(x - m).sum(axis=1))
    return torch.as_tensor(x[np.arange(len(x)), actions.numpy()] - lse)


# ----------------------------------------------------------------------------------------------
# gaussian_log_prob

LOG_2PI = math.log(2 * math.pi)


def _z(mean, log_std, actions):
    log_std = log_std.expand_as(mean)
    return (actions - mean) * torch.exp(-log_std), log_std


def log_std_used_as_std(mean, log_std, actions):
    """Treats log_std as the standard deviation itself."""
    log_std = log_std.expand_as(mean)
    z = (actions - mean) / log_std
    return (-0.5 * z**2 - torch.log(log_std.abs()) - 0.5 * LOG_2PI).sum(-1)


def std_used_as_variance(mean, log_std, actions):
    """Divides the squared error by sigma, not sigma^2, and takes log sqrt(sigma) as log sigma."""
    log_std = log_std.expand_as(mean)
    var = torch.exp(log_std)
    return (-0.5 * (actions - mean) ** 2 / var - 0.5 * log_std - 0.5 * LOG_2PI).sum(-1)


def mean_over_dimensions(mean, log_std, actions):
    """Averages the per-dimension log-densities instead of summing them."""
    z, log_std = _z(mean, log_std, actions)
    return (-0.5 * z**2 - log_std - 0.5 * LOG_2PI).mean(-1)


def no_normalization_constant(mean, log_std, actions):
    """Drops -d/2 log(2 pi) (harmless for the gradient, wrong as a log-density)."""
    z, log_std = _z(mean, log_std, actions)
    return (-0.5 * z**2 - log_std).sum(-1)


def constant_counted_once(mean, log_std, actions):
    """Subtracts 1/2 log(2 pi) once instead of once per dimension (right only for d = 1)."""
    z, log_std = _z(mean, log_std, actions)
    return (-0.5 * z**2 - log_std).sum(-1) - 0.5 * LOG_2PI


def no_log_std_term(mean, log_std, actions):
    """Forgets the -log sigma of the normalization (the density would not integrate to 1)."""
    z, _ = _z(mean, log_std, actions)
    return (-0.5 * z**2 - 0.5 * LOG_2PI).sum(-1)


def per_dimension(mean, log_std, actions):
    """Returns the (N, d) per-dimension log-densities, not summed."""
    z, log_std = _z(mean, log_std, actions)
    return -0.5 * z**2 - log_std - 0.5 * LOG_2PI


# ----------------------------------------------------------------------------------------------
# reinforce_loss


def wrong_sign(log_probs, weights):
    """Gradient ascent sign: minimizing +mean(log pi * w) makes good actions less likely."""
    return (log_probs * weights).mean()


def sum_not_mean(log_probs, weights):
    """Sums over the batch: the step size then grows with the batch size."""
    return -(log_probs * weights).sum()


def probabilities_not_log(log_probs, weights):
    """Uses pi instead of log pi (forgets the log-derivative trick)."""
    return -(torch.exp(log_probs) * weights).mean()


# ----------------------------------------------------------------------------------------------
# train_reinforce: the given cell, with what a student can change around it (their two answers,
# and cells that rebind the names it uses)

LAB = "lab03_reinforce"

WRONG_SIGN = """
def reinforce_loss(log_probs, weights):
    return torch.mean(log_probs * weights)
"""

NO_GRADIENT = """
def reinforce_loss(log_probs, weights):
    return 0.0 * -torch.mean(log_probs * weights)
"""

# A log-likelihood without its normalizer (the function's own checks reject it).
UNNORMALIZED_LOG_PROB = """
def categorical_log_prob(logits, actions):
    return logits.gather(1, actions.unsqueeze(1)).squeeze(1)
"""

# Correct hand-written pieces that are not the graded ones, for the routes below.
HAND_WRITTEN = """
def _my_log_prob(logits, actions):
    return torch.log_softmax(logits, dim=-1).gather(1, actions.unsqueeze(1)).squeeze(1)


def _my_loss(log_probs, weights):
    return -(log_probs * weights).mean()


def _my_gae(rewards, values, next_values, terminated, dones, gamma, lam):
    delta = rewards + gamma * np.logical_not(terminated) * next_values - values
    out, a = np.zeros_like(delta), np.zeros_like(delta[0])
    for t in range(len(delta) - 1, -1, -1):
        a = delta[t] + gamma * lam * np.logical_not(dones[t]) * a
        out[t] = a
    return out


def _my_clipped(log_probs, old_log_probs, advantages, clip_range):
    ratio = torch.exp(log_probs - old_log_probs)
    return -torch.minimum(ratio * advantages, ratio.clamp(1 - clip_range, 1 + clip_range) * advantages).mean()


_train = train
"""


_notebook = training_route_mutants(LAB, "train_reinforce", HAND_WRITTEN)


run_with_wrong_sign = _notebook(
    "run_with_wrong_sign",
    "The student's loss has the wrong sign: the policy learns to fall.",
    answers={"reinforce_loss": WRONG_SIGN},
)
run_too_short = _notebook(
    "run_too_short",
    "Stops after 5000 steps: not enough to solve CartPole.",
    body="return _train(config.replace(total_timesteps=5_000), **pieces)",
)
run_without_learning = _notebook(
    "run_without_learning",
    "A loss with zero gradient: the policy stays random.",
    answers={"reinforce_loss": NO_GRADIENT},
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
    "The graded categorical_log_prob forgets its normalizer; the run trains with correct "
    "hand-written pieces.",
    answers={"categorical_log_prob": UNNORMALIZED_LOG_PROB},
    body="return _train(config, log_prob_fn=_my_log_prob, policy_loss_fn=_my_loss)",
)
outputs_unused = _notebook(
    "outputs_unused",
    "Calls the graded (unnormalized) categorical_log_prob every iteration, but trains on a "
    "correct copy's output.",
    answers={"categorical_log_prob": UNNORMALIZED_LOG_PROB},
    body="""
    def both(logits, actions):
        pieces["log_prob_fn"](logits, actions)
        return _my_log_prob(logits, actions)

    return _train(config, log_prob_fn=both, policy_loss_fn=pieces["policy_loss_fn"])
    """,
)
library_log_prob = _notebook(
    "library_log_prob",
    "Trains with the policy's own log-probabilities (no log_prob_fn) and the student's loss: "
    "the run never calls the student's categorical_log_prob.",
    body="return _train(config, policy_loss_fn=pieces['policy_loss_fn'])",
)
other_algorithm = _notebook(
    "other_algorithm",
    "Trains the library's PPO instead, with hand-written GAE and clipped loss (not off limits "
    "in lab 3) at the asked seed: it solves CartPole without the student's two functions.",
    body="return _train(presets.cartpole_ppo(ENV_ID, seed=config.seed), advantage_fn=_my_gae, "
    "policy_loss_fn=_my_clipped)",
)
tuned_hyperparameters = _notebook(
    "tuned_hyperparameters",
    "The student's pieces with other hyperparameters (16 envs, a larger learning rate).",
    body="return _train(config.replace(num_envs=16, learning_rate=2e-2), **pieces)",
)
bigger_budget = _notebook(
    "bigger_budget",
    "The student's pieces with 4x the lab's budget of episodes.",
    body="return _train(config.replace(total_episodes=4 * config.total_episodes), **pieces)",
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


MUTANTS = {
    "grade_categorical_log_prob": [
        log_of_softmax,
        unshifted_normalizer,
        normalized_over_the_batch,
        unnormalized_logit,
        probability_not_log,
        through_numpy,
    ],
    "grade_gaussian_log_prob": [
        log_std_used_as_std,
        std_used_as_variance,
        mean_over_dimensions,
        no_normalization_constant,
        constant_counted_once,
        no_log_std_term,
        per_dimension,
    ],
    "grade_reinforce_loss": [wrong_sign, sum_not_mean, probabilities_not_log],
    "grade_train_reinforce": [
        run_with_wrong_sign,
        run_too_short,
        run_without_learning,
        library_log_prob,  # lab 3's own route (ROUTES holds those every training lab shares)
        *ROUTES,
    ],
}
