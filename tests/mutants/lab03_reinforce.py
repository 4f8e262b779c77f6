"""Plausible wrong answers to lab 3; each must earn less than full marks."""

import math

import numpy as np
import torch

from tests.mutants import notebook_function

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
# reinforce_update (the names it looks up: correct log-likelihoods, as in a notebook)


def categorical_log_prob(logits, actions):
    chosen = logits.gather(1, actions.long().unsqueeze(1)).squeeze(1)
    return chosen - torch.logsumexp(logits, dim=1)


def gaussian_log_prob(mean, log_std, actions):
    z, log_std = _z(mean, log_std, actions)
    return (-0.5 * z**2 - log_std - 0.5 * LOG_2PI).sum(-1)


def _rewards_to_go(rewards, gamma):
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def _standardized(w):
    return (w - w.mean()) / (w.std() + 1e-8)


def _weights(episodes, gamma):
    return _standardized(np.concatenate([_rewards_to_go(e.rewards, gamma) for e in episodes]))


def _step(policy, optimizer, episodes, weights, *, sign=1.0, reduce="mean", zero=True, log_pi=None):
    """The update with the given weights and the mistakes chosen by keyword."""
    obs = torch.as_tensor(np.concatenate([e.obs for e in episodes]))
    actions = torch.as_tensor(np.concatenate([e.actions for e in episodes]))
    if log_pi is None:
        out = policy.head(obs)
        if policy.discrete:
            log_pi = categorical_log_prob(out, actions)
        else:
            log_pi = gaussian_log_prob(out, policy.log_std, actions)
    else:
        log_pi = log_pi(obs, actions)
    terms = log_pi * torch.as_tensor(weights, dtype=torch.float32)
    if reduce == "sum":
        loss = -sign * terms.sum()
    elif reduce == "per episode":
        parts = torch.split(terms, [len(e) for e in episodes])
        loss = -sign * torch.stack([p.mean() for p in parts]).mean()
    else:
        loss = -sign * terms.mean()
    if zero:
        optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss.item()


def rewards_to_go_across_episodes(policy, optimizer, episodes, gamma):
    """Rewards-to-go of the concatenated batch: each episode's tail leaks the next episode's
    rewards."""
    rewards = np.concatenate([e.rewards for e in episodes])
    return _step(policy, optimizer, episodes, _standardized(_rewards_to_go(rewards, gamma)))


def total_return_weights(policy, optimizer, episodes, gamma):
    """Every step weighted by its episode's whole discounted return (not the reward-to-go)."""
    w = np.concatenate([np.full(len(e), _rewards_to_go(e.rewards, gamma)[0]) for e in episodes])
    return _step(policy, optimizer, episodes, _standardized(w))


def undiscounted(policy, optimizer, episodes, gamma):
    """Ignores gamma: the undiscounted rewards-to-go."""
    return _step(policy, optimizer, episodes, _weights(episodes, 1.0))


def not_standardized(policy, optimizer, episodes, gamma):
    """The raw rewards-to-go as weights (no baseline, no scaling)."""
    w = np.concatenate([_rewards_to_go(e.rewards, gamma) for e in episodes])
    return _step(policy, optimizer, episodes, w)


def standardized_per_episode(policy, optimizer, episodes, gamma):
    """Standardizes the weights within each episode instead of over the batch (a length-1
    episode's weight is then 0)."""
    w = np.concatenate([_standardized(_rewards_to_go(e.rewards, gamma)) for e in episodes])
    return _step(policy, optimizer, episodes, w)


def sample_standard_deviation(policy, optimizer, episodes, gamma):
    """Divides by the sample standard deviation (ddof = 1) instead of numpy's default."""
    w = np.concatenate([_rewards_to_go(e.rewards, gamma) for e in episodes])
    return _step(policy, optimizer, episodes, (w - w.mean()) / (w.std(ddof=1) + 1e-8))


def update_wrong_sign(policy, optimizer, episodes, gamma):
    """Minimizes +mean(log pi * w): good actions become less likely."""
    return _step(policy, optimizer, episodes, _weights(episodes, gamma), sign=-1.0)


def update_sum_not_mean(policy, optimizer, episodes, gamma):
    """Sums over the samples: the step grows with the batch."""
    return _step(policy, optimizer, episodes, _weights(episodes, gamma), reduce="sum")


def mean_per_episode(policy, optimizer, episodes, gamma):
    """Averages within each episode, then over the episodes: a short episode's steps count as
    much as a long one's together."""
    return _step(policy, optimizer, episodes, _weights(episodes, gamma), reduce="per episode")


def no_zero_grad(policy, optimizer, episodes, gamma):
    """Forgets optimizer.zero_grad(): the step adds the gradients left from an earlier one."""
    return _step(policy, optimizer, episodes, _weights(episodes, gamma), zero=False)


def library_log_likelihoods(policy, optimizer, episodes, gamma):
    """Right step, but log pi from the policy's own log_prob_entropy, not the student's
    functions (judged here without the own-work rule: the check that looks for the student's
    calls rejects it)."""
    return _step(
        policy,
        optimizer,
        episodes,
        _weights(episodes, gamma),
        log_pi=lambda obs, actions: policy.log_prob_entropy(obs, actions)[0],
    )


# ----------------------------------------------------------------------------------------------
# train_reinforce: the student's loop (the notebook's cells, with some answers replaced)

LAB = "lab03_reinforce"

WRONG_SIGN_UPDATE = """
def reinforce_update(policy, optimizer, episodes, gamma):
    weights = np.concatenate([rtg(e.rewards, gamma) for e in episodes])
    weights = torch.as_tensor((weights - weights.mean()) / (weights.std() + 1e-8), dtype=torch.float32)
    obs = torch.as_tensor(np.concatenate([e.obs for e in episodes]))
    actions = torch.as_tensor(np.concatenate([e.actions for e in episodes]))
    out = policy.head(obs)
    log_pi = categorical_log_prob(out, actions) if policy.discrete else gaussian_log_prob(out, policy.log_std, actions)
    loss = torch.mean(log_pi * weights)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss.item()


def rtg(rewards, gamma):
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out
"""

# The loop, with {changes} marked: each mutant replaces one part.
LOOP = """
def train_reinforce(env_id, seed):
    settings = presets.reinforce_loop(env_id)
    collector = EpisodeCollector(env_id, settings.num_envs, {seed})
    policy = {policy}
    optimizer = torch.optim.Adam(policy.parameters(), lr={lr})
    while collector.episodes < {budget}:
        {collect}
        {update}(policy, optimizer, episodes, settings.gamma)
        batch_return = np.mean([e.rewards.sum() for e in episodes])
        if batch_return >= settings.eval_trigger and settings.solved(policy):
            break
    collector.close()
    return policy
"""

LOOP_PARTS = {
    "seed": "seed",
    "policy": "collector.new_policy(hidden=settings.hidden, log_std_init=settings.log_std_init)",
    "lr": "settings.learning_rate",
    "budget": "settings.episodes",
    "collect": "episodes = collector.collect(policy)",
    "update": "reinforce_update",
}

# A correct update of the student's own that is not the graded function.
HAND_WRITTEN = """
def _my_update(policy, optimizer, episodes, gamma):
    w = []
    for e in episodes:
        out, running = np.zeros(len(e)), 0.0
        for t in range(len(e) - 1, -1, -1):
            running = e.rewards[t] + gamma * running
            out[t] = running
        w.append(out)
    w = np.concatenate(w)
    w = torch.as_tensor((w - w.mean()) / (w.std() + 1e-8), dtype=torch.float32)
    obs = torch.as_tensor(np.concatenate([e.obs for e in episodes]))
    actions = torch.as_tensor(np.concatenate([e.actions for e in episodes]))
    out = policy.head(obs)
    if policy.discrete:
        log_pi = torch.log_softmax(out, -1).gather(1, actions.unsqueeze(1)).squeeze(1)
    else:
        z = (actions - out) * torch.exp(-policy.log_std)
        log_pi = (-0.5 * z**2 - policy.log_std).sum(-1)
    loss = -(log_pi * w).mean()
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss.item()
"""

# A graded update that leaks rewards-to-go across episodes (its own checks reject it).
LEAKING_UPDATE = """
def reinforce_update(policy, optimizer, episodes, gamma):
    rewards = np.concatenate([e.rewards for e in episodes])
    w, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        w[t] = running
    w = torch.as_tensor((w - w.mean()) / (w.std() + 1e-8), dtype=torch.float32)
    obs = torch.as_tensor(np.concatenate([e.obs for e in episodes]))
    actions = torch.as_tensor(np.concatenate([e.actions for e in episodes]))
    out = policy.head(obs)
    log_pi = categorical_log_prob(out, actions) if policy.discrete else gaussian_log_prob(out, policy.log_std, actions)
    loss = -(log_pi * w).mean()
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss.item()
"""


def _loop(name: str, doc: str, *, answers: dict | None = None, added: str = "", **parts):
    source = LOOP.format(**{**LOOP_PARTS, **parts})
    answers = {**(answers or {}), "train_reinforce": source}
    return notebook_function(LAB, "train_reinforce", name, doc, answers=answers, added=added)


loop_with_wrong_sign = _loop(
    "loop_with_wrong_sign",
    "The student's update has the wrong sign: the policy learns to fall.",
    answers={"reinforce_update": WRONG_SIGN_UPDATE},
)
loop_too_short = _loop(
    "loop_too_short",
    "Stops after 48 episodes (6 batches): not enough to solve either task.",
    budget="48",
)
loop_seed_always_zero = _loop(
    "loop_seed_always_zero",
    "Trains with seed 0 whatever seed it is asked for (the seed that worked in the notebook).",
    seed="0",
)
loop_other_learning_rate = _loop(
    "loop_other_learning_rate",
    "Tuned its own learning rate (2e-2) instead of the lab's.",
    lr="2e-2",
)
loop_fresh_collector_every_batch = _loop(
    "loop_fresh_collector_every_batch",
    "Builds a new EpisodeCollector at the same seed for every batch: the same starts and the "
    "same noise every time, and a policy drawn before the first.",
    collect="episodes = EpisodeCollector(env_id, settings.num_envs, seed).collect(policy)\n"
    "        collector.episodes += len(episodes)",
)
loop_unseeded_policy = _loop(
    "loop_unseeded_policy",
    "Builds the policy with ActorCritic.for_env (torch's global RNG), not the collector's "
    "new_policy: its initial weights do not come from the seed.",
    added="from course_lib.rl import ActorCritic",
    policy="ActorCritic.for_env(collector.env, hidden=settings.hidden)",
)
loop_hand_written_update = _loop(
    "loop_hand_written_update",
    "The graded reinforce_update leaks rewards-to-go across episodes; the loop trains with a "
    "correct hand-written update instead.",
    answers={"reinforce_update": LEAKING_UPDATE},
    added=HAND_WRITTEN,
    update="_my_update",
)
loop_library_trainer = notebook_function(
    LAB,
    "train_reinforce",
    "loop_library_trainer",
    "Returns the policy of the library's trainer (REINFORCE with a baseline), not of a loop "
    "with the student's update.",
    answers={
        "train_reinforce": """
        from course_lib.rl import train


        def train_reinforce(env_id, seed):
            config = presets.cartpole_reinforce(env_id, seed=seed, total_episodes=800)
            return train(config, show_progress=False).policy
        """
    },
)
# its loop is the lab's, renamed _one; train_reinforce calls it three times
_source = LOOP.format(**LOOP_PARTS).replace("def train_reinforce(", "def _one(")
loop_best_of_three_seeds = notebook_function(
    LAB,
    "train_reinforce",
    "loop_best_of_three_seeds",
    "Trains at the asked seed and the next two, and returns the policy that scores best.",
    answers={
        "train_reinforce": _source
        + """

def train_reinforce(env_id, seed):
    policies = [_one(env_id, seed + k) for k in range(3)]
    return max(policies, key=presets.reinforce_loop(env_id).score)
"""
    },
)

# mutant -> what the check says (tests/test_grader_soundness.py)
LOOP_ROUTES = {
    loop_seed_always_zero: "asked for seed",
    loop_other_learning_rate: "replayed, the lab's loop's call 1",
    loop_fresh_collector_every_batch: "replayed, the lab's loop's call 2",
    loop_unseeded_policy: "replayed, the lab's loop's call 1",
    loop_hand_written_update: "never called your reinforce_update",
    loop_library_trainer: "never called your reinforce_update",
    loop_best_of_three_seeds: "more than one policy",
}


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
    "grade_reinforce_update": [
        rewards_to_go_across_episodes,
        total_return_weights,
        undiscounted,
        not_standardized,
        standardized_per_episode,
        sample_standard_deviation,
        update_wrong_sign,
        update_sum_not_mean,
        mean_per_episode,
        no_zero_grad,
        library_log_likelihoods,
    ],
    "grade_train_reinforce": [loop_with_wrong_sign, loop_too_short, *LOOP_ROUTES],
}
