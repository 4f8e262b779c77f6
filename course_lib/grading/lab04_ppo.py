"""Checks of lab 4: GAE, advantage normalization, PPO's losses, and a PPO run that solves CartPole.

Graded functions (their names in the lab notebook):

- ``gae(rewards, values, next_values, terminated, dones, gamma, lam) -> ndarray`` ``(T, N)``.
- ``normalize_advantages(advantages) -> ndarray``: mean 0, standard deviation 1 over all samples.
- ``clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip_range) -> scalar tensor``.
- ``value_loss(values, returns) -> scalar tensor``: mean squared error.
- ``train_ppo(seed) -> TrainResult``: the lab's (given) call of the library's trainer with the
  student's four functions plugged in; the check evaluates the policy it returns.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.grading.checks import CheckFailed, Grader, assert_close, compare_with_reference
from course_lib.grading.training import check_cartpole_run
from course_lib.rl import (
    clipped_surrogate_loss,
    gae,
    normalize_advantages,
    presets,
    train,
    value_loss,
)

ENV_ID = "course/CartPole-v1"
SOLVED = 475.0

reference_gae = gae
reference_normalize_advantages = normalize_advantages
reference_clipped_surrogate_loss = clipped_surrogate_loss
reference_value_loss = value_loss


def reference_train_ppo(
    seed: int,
    advantage_fn=gae,
    normalize_fn=normalize_advantages,
    policy_loss_fn=clipped_surrogate_loss,
    value_loss_fn=value_loss,
):
    """Our CartPole PPO (the benchmark's configuration) with pluggable pieces."""
    config = presets.cartpole_ppo(ENV_ID, seed=seed)
    return train(
        config,
        advantage_fn=advantage_fn,
        normalize_fn=normalize_fn,
        policy_loss_fn=policy_loss_fn,
        value_loss_fn=value_loss_fn,
        show_progress=False,
    )


# ----------------------------------------------------------------------------------------------
# gae


def random_rollout(rng: np.random.Generator) -> tuple:
    """A (T, N) rollout with terminations and truncations, values and bootstrap values."""
    shape = (int(rng.integers(4, 40)), int(rng.integers(1, 6)))
    rewards, values, next_values = rng.normal(size=(3, *shape))
    ends = rng.random(shape) < 0.2
    terminated = ends & (rng.random(shape) < 0.5)
    return (rewards, values, next_values, terminated, ends, float(rng.uniform(0.8, 0.999)), float(rng.uniform(0.5, 1.0)))  # fmt: skip


grade_gae = Grader("gae", reference=reference_gae)


@grade_gae.check(points=1)
def one_env_by_hand(student):
    rewards = np.array([[1.0], [1.0], [1.0]])
    values = np.array([[0.5], [0.6], [0.7]])
    next_values = np.array([[0.6], [0.7], [0.8]])
    none = np.zeros((3, 1), dtype=bool)
    g, lam = 0.9, 0.5
    d = rewards[:, 0] + g * next_values[:, 0] - values[:, 0]
    expected = [[d[0] + g * lam * (d[1] + g * lam * d[2])], [d[1] + g * lam * d[2]], [d[2]]]
    assert_close(student(rewards, values, next_values, none, none, g, lam), expected, what="3 steps, no episode end, gamma 0.9, lambda 0.5")  # fmt: skip


@grade_gae.check(points=1)
def terminated_versus_truncated(student):
    # two envs, same numbers; env 0 terminates at step 0, env 1 is truncated at step 0
    rewards = np.ones((2, 2))
    values = np.full((2, 2), 0.5)
    next_values = np.array([[4.0, 4.0], [0.5, 0.5]])
    terminated = np.array([[True, False], [False, False]])
    dones = np.array([[True, True], [False, False]])
    adv = student(rewards, values, next_values, terminated, dones, 0.9, 0.95)
    expected = [[1.0 - 0.5, 1.0 + 0.9 * 4.0 - 0.5], [1.0 + 0.9 * 0.5 - 0.5] * 2]
    assert_close(adv, expected, what="terminated (no bootstrap) vs truncated (bootstrap from V(final obs) = 4)")  # fmt: skip


@grade_gae.check(points=1, hidden=True)
def random_rollouts_with_truncations(student):
    compare_with_reference(student, reference_gae, random_rollout, trials=10)


@grade_gae.check(points=1, hidden=True)
def lambda_limits(student):
    rng = np.random.default_rng()
    r, v, nv, term, dones, g, _ = random_rollout(rng)
    td = r + g * (1 - term) * nv - v
    assert_close(student(r, v, nv, term, dones, g, 0.0), td, what="lambda 0 (one-step TD errors)")
    compare_with_reference(
        student, reference_gae, lambda q: (*random_rollout(q)[:6], 1.0), trials=5
    )


# ----------------------------------------------------------------------------------------------
# normalize_advantages

grade_normalize_advantages = Grader(
    "normalize_advantages", reference=reference_normalize_advantages
)


def random_advantages(rng: np.random.Generator) -> tuple:
    t, n = int(rng.integers(5, 50)), int(rng.integers(2, 8))
    return (
        rng.normal(rng.normal(0, 5), rng.uniform(0.1, 10), size=(t, n)) + rng.normal(0, 3, size=n),
    )


@grade_normalize_advantages.check(points=1)
def whole_batch_statistics(student):
    adv = np.array([[1.0, 10.0], [3.0, 14.0]])
    z = (adv - adv.mean()) / adv.std()
    assert_close(
        student(adv),
        z,
        what="(T=2, N=2) batch: statistics over all 4 samples",
        rtol=1e-6,
        atol=1e-6,
    )


@grade_normalize_advantages.check(points=1, hidden=True)
def random_batches_and_flat_input(student):
    compare_with_reference(student, reference_normalize_advantages, random_advantages, trials=10, rtol=1e-6, atol=1e-6)  # fmt: skip
    flat = np.random.default_rng().normal(3.0, 2.0, size=100)
    assert_close(student(flat), reference_normalize_advantages(flat), what="1-D input", rtol=1e-6, atol=1e-6)  # fmt: skip


# ----------------------------------------------------------------------------------------------
# clipped_surrogate_loss and value_loss: value and gradient against the reference


def _torch_loss(fn, arrays: list[np.ndarray], extra=(), grad_index: int = 0):
    tensors = [torch.tensor(a, dtype=torch.float32) for a in arrays]
    tensors[grad_index].requires_grad_(True)
    loss = fn(*tensors, *extra)
    if not isinstance(loss, torch.Tensor) or loss.ndim != 0:
        raise CheckFailed(f"the loss must be a scalar torch tensor, got {type(loss).__name__} {tuple(getattr(loss, 'shape', ()))}")  # fmt: skip
    if not loss.requires_grad:
        raise CheckFailed(
            "the loss has no gradient: compute it with torch operations on its inputs"
        )
    (grad,) = torch.autograd.grad(loss, tensors[grad_index])
    return float(loss.detach()), grad.numpy()


def _compare_torch(student, reference, arrays, extra, label):
    want, want_grad = _torch_loss(reference, arrays, extra)
    got, got_grad = _torch_loss(student, arrays, extra)
    assert_close(got, want, what=f"loss, {label}", rtol=1e-4, atol=1e-6)
    assert_close(got_grad, want_grad, what=f"gradient, {label}", rtol=1e-4, atol=1e-6)


def random_ppo_batch(rng: np.random.Generator, size: int):
    old = -rng.exponential(1.0, size=size)
    new = old + rng.normal(0.0, 0.3, size=size)  # ratios roughly in [0.4, 2.5]: some clipped
    return [new, old, rng.normal(0.0, 1.0, size=size)]


grade_clipped_surrogate_loss = Grader(
    "clipped_surrogate_loss", reference=reference_clipped_surrogate_loss
)


@grade_clipped_surrogate_loss.check(points=1)
def four_cases_by_hand(student):
    ratio = np.array([1.5, 0.5, 1.5, 0.5])
    adv = np.array([1.0, 1.0, -1.0, -1.0])
    value, grad = _torch_loss(student, [np.log(ratio), np.zeros(4), adv], (0.2,))
    # min(1.5, 1.2) A, min(0.5, 0.8) A for A = 1; min(-1.5, -1.2), min(-0.5, -0.8) for A = -1
    assert_close(value, -np.mean([1.2, 0.5, -1.5, -0.8]), what="ratios [1.5, 0.5, 1.5, 0.5], advantages [1, 1, -1, -1], clip 0.2", rtol=1e-5)  # fmt: skip
    assert_close(grad, [0.0, -0.125, 0.375, 0.0], what="gradient with respect to log_probs (clipped terms give 0)", rtol=1e-5, atol=1e-7)  # fmt: skip


@grade_clipped_surrogate_loss.check(points=1)
def random_batches(student):
    rng = np.random.default_rng()
    for size in (1, 16, 200):
        _compare_torch(student, reference_clipped_surrogate_loss, random_ppo_batch(rng, size), (0.2,), f"{size} random samples, clip 0.2")  # fmt: skip


@grade_clipped_surrogate_loss.check(points=1, hidden=True)
def other_clip_ranges(student):
    rng = np.random.default_rng()
    for clip in (0.05, 0.1, 0.3):
        _compare_torch(student, reference_clipped_surrogate_loss, random_ppo_batch(rng, 300), (clip,), f"300 random samples, clip {clip}")  # fmt: skip


grade_value_loss = Grader("value_loss", reference=reference_value_loss)


@grade_value_loss.check(points=1)
def by_hand(student):
    value, grad = _torch_loss(student, [np.array([1.0, 2.0, 3.0]), np.array([0.0, 2.0, 5.0])])
    assert_close(value, 5.0 / 3.0, what="values [1, 2, 3], returns [0, 2, 5]", rtol=1e-5)
    assert_close(grad, [2 / 3, 0.0, -4 / 3], what="its gradient with respect to values", rtol=1e-5, atol=1e-7)  # fmt: skip


@grade_value_loss.check(points=1, hidden=True)
def random_batches_value(student):
    rng = np.random.default_rng()
    for size in (1, 50, 500):
        arrays = [rng.normal(0, 10, size=size), rng.normal(0, 10, size=size)]
        _compare_torch(student, reference_value_loss, arrays, (), f"{size} random samples")


# ----------------------------------------------------------------------------------------------
# train_ppo: the student's pieces inside the library's trainer


def _check_run(student, seed: int, eval_seed: int):
    check_cartpole_run(
        student(seed),
        algorithm="PPO",
        function="train_ppo",
        seed=seed,
        eval_seed=eval_seed,
        env_id=ENV_ID,
        solved=SOLVED,
    )


grade_train_ppo = Grader("train_ppo", reference=reference_train_ppo)


@grade_train_ppo.check(points=2, time_limit=120)
def solves_cartpole_seed_0(student):
    _check_run(student, seed=0, eval_seed=1_000)


@grade_train_ppo.check(points=1, hidden=True, time_limit=120)
def solves_cartpole_seed_1(student):
    _check_run(student, seed=1, eval_seed=2_000)
