"""Lab 3's references and hidden checks (instructor edition only).

The public checks are in :mod:`course_lib.grading.lab03_reinforce`. The hidden checks of the two
log-likelihoods draw their inputs from the grading seed and compare the student's values and
gradients with the reference and with an independent computation (numpy, float64): the
log-sum-exp with the maximum taken out and ``onehot - softmax`` for the categorical; the logarithm
of the product of the 1-D densities and the closed-form gradients ``(a - mu) / sigma^2`` and
``z^2 - 1`` for the Gaussian. The hidden checks of the update compare the step of every parameter
with the reference's on fresh batches (both kinds of policy, a length-1 episode in each, gamma
drawn, then gamma 0 and 1 and 200-step episodes); those of the loop run it on both tasks at seed 1
with a probe seed drawn from the grading seed.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from course_lib.grading import lab03_reinforce as public
from course_lib.grading.checks import assert_close, fresh_rng
from course_lib.grading.lab03_reinforce import (
    CATEGORICAL_LABELS,
    CONTINUOUS_ENV_ID,
    ENV_ID,
    GAUSSIAN_LABELS,
    _compare_loss,
    _describe,
    _lengths,
    _loss_and_grad,
    categorical_values,
    check_loop,
    compare_steps,
    compare_values,
    gaussian_values,
    random_gaussian,
    step_outcome,
    update_case,
)
from course_lib.rl import presets, reinforce_loss
from course_lib.rl.episodes import EpisodeCollector

# ----------------------------------------------------------------------------------------------
# Reference implementations


def reference_categorical_log_prob(logits: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """``logits[i, a_i] - logsumexp(logits[i])``: (N, K), (N,) int64 -> (N,)."""
    chosen = logits.gather(1, actions.long().unsqueeze(1)).squeeze(1)
    return chosen - torch.logsumexp(logits, dim=1)


def reference_gaussian_log_prob(mean, log_std, actions) -> torch.Tensor:
    """Diagonal Gaussian log-density, summed over the d dimensions: (N, d), (d,) or (N, d),
    (N, d) -> (N,)."""
    log_std = log_std.expand_as(mean)
    z = (actions - mean) * torch.exp(-log_std)
    return (-0.5 * z**2 - log_std).sum(-1) - 0.5 * mean.shape[-1] * math.log(2 * math.pi)


reference_reinforce_loss = reinforce_loss

# The names the reference update and loop look up when they run, as a notebook's would.
categorical_log_prob = reference_categorical_log_prob
gaussian_log_prob = reference_gaussian_log_prob


def reference_reinforce_update(policy, optimizer, episodes, gamma: float) -> float:
    """One REINFORCE step: discounted rewards-to-go within each episode, standardized over the
    batch (mean 0, standard deviation 1 with ``ddof = 0``, plus 1e-8), ``-mean(log pi * w)``
    with log pi from ``categorical_log_prob`` or ``gaussian_log_prob``; returns the loss."""
    weights = []
    for episode in episodes:
        rewards = np.asarray(episode.rewards, dtype=np.float64)
        rtg, running = np.zeros(len(rewards)), 0.0
        for t in range(len(rewards) - 1, -1, -1):
            running = rewards[t] + gamma * running
            rtg[t] = running
        weights.append(rtg)
    w = np.concatenate(weights)
    w = torch.as_tensor((w - w.mean()) / (w.std() + 1e-8), dtype=torch.float32)
    obs = torch.as_tensor(np.concatenate([e.obs for e in episodes]))
    actions = torch.as_tensor(np.concatenate([e.actions for e in episodes]))
    out = policy.head(obs)
    if policy.discrete:
        log_pi = categorical_log_prob(out, actions)
    else:
        log_pi = gaussian_log_prob(out, policy.log_std, actions)
    loss = -(log_pi * w).mean()
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss.item()


reinforce_update = reference_reinforce_update


def reference_train_reinforce(env_id: str, seed: int):
    """The lab's loop: collect, update (``reinforce_update``, looked up when it runs), stop when
    solved or out of budget; returns the policy."""
    settings = presets.reinforce_loop(env_id)
    collector = EpisodeCollector(env_id, settings.num_envs, seed)
    policy = collector.new_policy(hidden=settings.hidden, log_std_init=settings.log_std_init)
    optimizer = torch.optim.Adam(policy.parameters(), lr=settings.learning_rate)
    while collector.episodes < settings.episodes:
        episodes = collector.collect(policy)
        reinforce_update(policy, optimizer, episodes, settings.gamma)
        batch_return = np.mean([e.rewards.sum() for e in episodes])
        if batch_return >= settings.eval_trigger and settings.solved(policy):
            break
    collector.close()
    return policy


def _reference_loss(log_probs, weights):
    return _loss_and_grad(reference_reinforce_loss, log_probs, weights)


grade_categorical_log_prob = public.grade_categorical_log_prob.extend(
    reference=reference_categorical_log_prob
)
grade_gaussian_log_prob = public.grade_gaussian_log_prob.extend(
    reference=reference_gaussian_log_prob
)
grade_reinforce_loss = public.grade_reinforce_loss.extend(reference=reference_reinforce_loss)
grade_reinforce_update = public.grade_reinforce_update.extend(reference=reference_reinforce_update)
grade_train_reinforce = public.grade_train_reinforce.extend(reference=reference_train_reinforce)

# ----------------------------------------------------------------------------------------------
# Hidden checks: the categorical


def _dtype_of(array: np.ndarray):
    return torch.float32 if array.dtype == np.float32 else torch.float64


def _closed_form_categorical(logits: np.ndarray, actions: np.ndarray):
    """Independent of the reference: float64 numpy, the maximum taken out of the log-sum-exp."""
    x = logits.astype(np.float64)
    m = x.max(axis=1, keepdims=True)
    lse = m + np.log(np.exp(x - m).sum(axis=1, keepdims=True))
    onehot = np.eye(x.shape[1])[actions]
    return (x - lse)[np.arange(len(x)), actions], onehot - np.exp(x - lse)


def _fresh_categorical(rng: np.random.Generator):
    n, k = int(rng.integers(1, 60)), int(rng.integers(1, 9))
    scale = float(rng.choice([0.5, 5.0, 50.0, 1e3]))
    dtype = np.float32 if rng.random() < 0.3 else np.float64
    logits = rng.normal(0.0, scale, size=(n, k)) + rng.normal(0.0, 10.0, size=(n, 1))
    return logits.astype(dtype), rng.integers(0, k, size=n).astype(np.int64)


@grade_categorical_log_prob.check(points=1, hidden=True)
def fresh_inputs_match_reference_and_closed_form(student):
    rng = fresh_rng()
    for trial in range(10):
        logits, actions = _fresh_categorical(rng)
        actual = categorical_values(student, logits, actions)
        what = f"fresh batch {trial + 1} ({_describe([logits])})"
        reference = categorical_values(reference_categorical_log_prob, logits, actions)
        compare_values(actual, reference, CATEGORICAL_LABELS, what, (logits,))
        compare_values(
            actual,
            _closed_form_categorical(logits, actions),
            CATEGORICAL_LABELS,
            what + ", against the log-sum-exp in float64",
            (logits,),
        )


@grade_categorical_log_prob.check(points=1, hidden=True)
def normalized_shift_invariant_and_one_action(student):
    rng = fresh_rng()
    n, k = int(rng.integers(2, 20)), int(rng.integers(2, 7))
    logits = rng.normal(0.0, 4.0, size=(n, k))
    # every action of every row: the probabilities of a row sum to 1
    every = np.repeat(logits, k, axis=0)
    values = categorical_values(student, every, np.tile(np.arange(k), n))[0]
    assert_close(
        np.exp(values).reshape(n, k).sum(axis=1),
        np.ones(n),
        what=f"the probabilities of all {k} actions summed, for each of {n} rows",
        rtol=1e-9,
        atol=1e-9,
    )
    # a constant added to a row's logits does not change its distribution
    actions = rng.integers(0, k, size=n)
    shift = rng.uniform(-500.0, 500.0, size=(n, 1))
    base = categorical_values(student, logits, actions)
    shifted = categorical_values(student, logits + shift, actions)
    compare_values(
        shifted, base, CATEGORICAL_LABELS, "logits shifted by a constant per row", (logits,)
    )
    # a single action has probability 1
    values, grad = categorical_values(
        student, rng.normal(0.0, 100.0, size=(n, 1)), np.zeros(n, int)
    )
    assert_close(values, np.zeros(n), what="K = 1 (one action: log 1)", atol=1e-9)
    assert_close(grad, np.zeros((n, 1)), what="its gradient for K = 1", atol=1e-9)


# ----------------------------------------------------------------------------------------------
# Hidden checks: the Gaussian


def _density_product(mean: np.ndarray, log_std: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Independent of the reference: the log of the product of the 1-D densities (float64)."""
    std = np.exp(np.broadcast_to(log_std, mean.shape).astype(np.float64))
    z = (actions.astype(np.float64) - mean) / std
    return np.log(np.prod(np.exp(-0.5 * z**2) / (std * np.sqrt(2 * np.pi)), axis=1))


def _closed_form_gradients(mean, log_std, actions):
    """d/dmean = (a - mu) / sigma^2; d/dlog_std = z^2 - 1 (summed over samples for a (d,) one)."""
    full = np.broadcast_to(log_std, mean.shape).astype(np.float64)
    diff = actions.astype(np.float64) - mean
    d_mean = diff * np.exp(-2 * full)
    d_log_std = (diff * np.exp(-full)) ** 2 - 1.0
    return d_mean, (d_log_std if log_std.ndim == 2 else d_log_std.sum(axis=0))


@grade_gaussian_log_prob.check(points=1, hidden=True)
def fresh_inputs_match_reference_and_density(student):
    rng = fresh_rng()
    for trial in range(10):
        dtype = np.float32 if trial % 4 == 3 else np.float64
        inputs = random_gaussian(rng, per_sample_std=bool(rng.random() < 0.5), dtype=dtype)
        actual = gaussian_values(student, *inputs)
        what = f"fresh batch {trial + 1} (mean, log_std, actions: {_describe(inputs)})"
        reference = gaussian_values(reference_gaussian_log_prob, *inputs)
        compare_values(actual, reference, GAUSSIAN_LABELS, what, inputs)
        assert_close(
            actual[0],
            _density_product(*inputs),
            what=what + ", against the log of the product of the 1-D densities",
            **public.tolerance(_dtype_of(inputs[0]), *inputs),
        )


@grade_gaussian_log_prob.check(points=1, hidden=True)
def gradients_in_closed_form_and_shared_std(student):
    rng = fresh_rng()
    for trial in range(6):
        mean, log_std, actions = random_gaussian(rng, per_sample_std=trial % 2 == 0)
        d = mean.shape[1]
        _, d_mean, d_log_std = gaussian_values(student, mean, log_std, actions)
        want_mean, want_log_std = _closed_form_gradients(mean, log_std, actions)
        what = f"batch {trial + 1} (mean {mean.shape}, log_std {log_std.shape})"
        assert_close(
            d_mean, want_mean, what="gradient with respect to mean, " + what, rtol=1e-7, atol=1e-9
        )
        assert_close(
            d_log_std,
            want_log_std,
            what="gradient with respect to log_std, " + what,
            rtol=1e-7,
            atol=1e-9,
        )
        if log_std.ndim == 1:  # a shared (d,) log_std is the same as each row holding it
            tiled = np.tile(log_std, (len(mean), 1))
            assert_close(
                gaussian_values(student, mean, log_std, actions)[0],
                gaussian_values(student, mean, tiled, actions)[0],
                what=f"log_std ({d},) against the same log_std repeated on every row",
                rtol=1e-12,
                atol=1e-12,
            )


# ----------------------------------------------------------------------------------------------
# Hidden checks: the loss and the run


@grade_reinforce_loss.check(points=1, hidden=True)
def large_batch(student):
    _compare_loss(student, fresh_rng(), 1000, _reference_loss)


# ----------------------------------------------------------------------------------------------
# Hidden checks: the update


@grade_reinforce_update.check(points=1, hidden=True)
def fresh_batches_match_reference(student):
    rng = fresh_rng()
    for trial in range(6):
        discrete = trial % 2 == 0
        lengths = [1, *rng.integers(1, 30, size=int(rng.integers(1, 6)))]
        rng.shuffle(lengths)
        gamma = float(rng.choice([0.9, 0.99, rng.uniform(0.5, 1.0)]))
        case = update_case(rng, discrete, [int(n) for n in lengths], gamma)
        compare_steps(
            step_outcome(student, case),
            step_outcome(reference_reinforce_update, case),
            f"fresh batch {trial + 1} ({'discrete' if discrete else 'Gaussian'} policy, "
            f"episodes of lengths {_lengths(case)}, gamma {gamma:.3f})",
        )


@grade_reinforce_update.check(points=1, hidden=True)
def long_episodes_and_extreme_discounts(student):
    """gamma 0 (each step's own reward), gamma 1 (undiscounted), and 200-step episodes."""
    rng = fresh_rng()
    for gamma in (0.0, 1.0, float(rng.uniform(0.9, 0.999))):
        discrete = bool(rng.random() < 0.5)
        case = update_case(rng, discrete, [200, 1, int(rng.integers(50, 150))], gamma)
        compare_steps(
            step_outcome(student, case),
            step_outcome(reference_reinforce_update, case),
            f"{'discrete' if discrete else 'Gaussian'} policy, episodes of lengths "
            f"{_lengths(case)}, gamma {gamma:g}",
        )


# ----------------------------------------------------------------------------------------------
# Hidden checks: the runs


@grade_train_reinforce.check(points=1, hidden=True, time_limit=90)
def solves_cartpole_seed_1(student):
    check_loop(student, ENV_ID, seed=1, eval_seed=2_000, probe_seed=_probe_seed())


@grade_train_reinforce.check(points=1, hidden=True, time_limit=90)
def continuous_cartpole_seed_1(student):
    check_loop(student, CONTINUOUS_ENV_ID, seed=1, eval_seed=2_000, probe_seed=_probe_seed())


def _probe_seed() -> int:
    return int(fresh_rng().integers(2, 2**31))
