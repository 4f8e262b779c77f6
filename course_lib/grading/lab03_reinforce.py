"""Checks of lab 3: returns-to-go, the REINFORCE loss, and a REINFORCE run that solves CartPole.

Graded functions (their names in the lab notebook):

- ``returns_to_go(rewards, dones, gamma) -> ndarray``: ``G_t = r_t + gamma (1 - done_t) G_{t+1}``
  over a time-major buffer ``(T,)`` or ``(T, N)``.
- ``reinforce_loss(log_probs, weights) -> scalar tensor``: ``-mean(log_probs * weights)``.
- ``train_reinforce(seed) -> TrainResult``: the lab's (given) call of the library's trainer with the
  student's two functions plugged in; the check evaluates the policy it returns.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.grading.checks import CheckFailed, Grader, assert_close, compare_with_reference
from course_lib.grading.training import check_cartpole_run
from course_lib.rl import presets, reinforce_loss, returns_to_go, train

ENV_ID = "course/CartPole-v1"
SOLVED = 475.0
EPISODES = 800  # budget of the graded run (the reference needs 150-320 episodes)


# ----------------------------------------------------------------------------------------------
# Reference implementations (the library's)

reference_returns_to_go = returns_to_go
reference_reinforce_loss = reinforce_loss


def reference_train_reinforce(seed: int, returns_fn=returns_to_go, loss_fn=reinforce_loss):
    """REINFORCE with a baseline on CartPole, the lab's configuration."""
    config = presets.cartpole_reinforce(ENV_ID, seed=seed, total_episodes=EPISODES)
    return train(config, returns_fn=returns_fn, policy_loss_fn=loss_fn, show_progress=False)


# ----------------------------------------------------------------------------------------------
# returns_to_go

grade_returns_to_go = Grader("returns_to_go", reference=reference_returns_to_go)


def random_buffer(rng: np.random.Generator) -> tuple:
    shape = (int(rng.integers(3, 30)), int(rng.integers(1, 6)))
    return rng.normal(size=shape), rng.random(shape) < 0.2, float(rng.uniform(0.5, 0.99))


@grade_returns_to_go.check(points=1)
def two_episodes_by_hand(student):
    rewards = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    dones = np.array([False, True, False, False, True])
    g = 0.5
    expected = [1 + g * 2, 2, 3 + g * 4 + g * g * 5, 4 + g * 5, 5]
    assert_close(
        student(rewards, dones, g),
        expected,
        what="rewards [1..5], done after steps 1 and 4, gamma 0.5",
    )


@grade_returns_to_go.check(points=1)
def batched_envs_match_reference(student):
    compare_with_reference(student, reference_returns_to_go, random_buffer, trials=10)


@grade_returns_to_go.check(points=1, hidden=True)
def unfinished_episode_and_late_steps(student):
    # no done at all: an unfinished episode; gamma^t must appear once (late rewards are not
    # discounted by their absolute time step)
    rewards = np.zeros((6, 2))
    rewards[5] = 1.0
    dones = np.zeros((6, 2), dtype=bool)
    expected = np.repeat((0.9 ** (5 - np.arange(6)))[:, None], 2, axis=1)
    assert_close(student(rewards, dones, 0.9), expected, what="reward 1 at the last step, no done")


@grade_returns_to_go.check(points=1, hidden=True)
def edge_cases(student):
    rng = np.random.default_rng()
    rewards, dones, _ = random_buffer(rng)
    assert_close(student(rewards, dones, 0.0), rewards, what="gamma 0 (G_t = r_t)")
    all_done = np.ones_like(dones)
    assert_close(student(rewards, all_done, 0.99), rewards, what="every step ends an episode")
    compare_with_reference(
        student, reference_returns_to_go, lambda r: (*random_buffer(r)[:2], 1.0), trials=5
    )


# ----------------------------------------------------------------------------------------------
# reinforce_loss

grade_reinforce_loss = Grader("reinforce_loss", reference=reference_reinforce_loss)


def _loss_and_grad(fn, log_probs: np.ndarray, weights: np.ndarray):
    logp = torch.tensor(log_probs, dtype=torch.float32, requires_grad=True)
    loss = fn(logp, torch.tensor(weights, dtype=torch.float32))
    if not isinstance(loss, torch.Tensor) or loss.ndim != 0:
        raise CheckFailed(
            f"the loss must be a scalar torch tensor, got {type(loss).__name__} {getattr(loss, 'shape', '')}"
        )
    if not loss.requires_grad:
        raise CheckFailed("the loss has no gradient: compute it with torch operations on log_probs")
    (grad,) = torch.autograd.grad(loss, logp)
    return float(loss.detach()), grad.numpy()


def _compare_loss(student, rng, size: int):
    log_probs = -rng.exponential(1.0, size=size)
    weights = rng.normal(2.0, 3.0, size=size)
    expected, expected_grad = _loss_and_grad(reference_reinforce_loss, log_probs, weights)
    actual, grad = _loss_and_grad(student, log_probs, weights)
    assert_close(actual, expected, what=f"loss on {size} random samples", rtol=1e-4, atol=1e-5)
    assert_close(
        grad, expected_grad, what="gradient with respect to log_probs", rtol=1e-4, atol=1e-6
    )


@grade_reinforce_loss.check(points=1)
def by_hand(student):
    value, grad = _loss_and_grad(student, np.log([0.5, 0.25]), np.array([2.0, -1.0]))
    expected = -(np.log(0.5) * 2.0 + np.log(0.25) * -1.0) / 2
    assert_close(value, expected, what="log_probs log([0.5, 0.25]), weights [2, -1]", rtol=1e-5)
    assert_close(
        grad,
        [-1.0, 0.5],
        what="its gradient (a descent step must raise log pi of good actions)",
        rtol=1e-5,
    )


@grade_reinforce_loss.check(points=1)
def random_batches(student):
    rng = np.random.default_rng()
    for size in (1, 7, 64):
        _compare_loss(student, rng, size)


@grade_reinforce_loss.check(points=1, hidden=True)
def large_batch(student):
    _compare_loss(student, np.random.default_rng(), 1000)


# ----------------------------------------------------------------------------------------------
# train_reinforce: the student's pieces inside the library's trainer


def _check_run(student, seed: int, eval_seed: int):
    check_cartpole_run(
        student(seed),
        algorithm="REINFORCE",
        function="train_reinforce",
        seed=seed,
        eval_seed=eval_seed,
        env_id=ENV_ID,
        solved=SOLVED,
    )


grade_train_reinforce = Grader("train_reinforce", reference=reference_train_reinforce)


@grade_train_reinforce.check(points=2, time_limit=120)
def solves_cartpole_seed_0(student):
    _check_run(student, seed=0, eval_seed=1_000)


@grade_train_reinforce.check(points=2, hidden=True, time_limit=120)
def solves_cartpole_seed_1(student):
    _check_run(student, seed=1, eval_seed=2_000)
