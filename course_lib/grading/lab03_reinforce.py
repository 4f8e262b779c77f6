"""Public checks of lab 3: the policy's log-likelihoods, the REINFORCE loss, and a REINFORCE run
that solves CartPole with them.

Graded functions (their names in the lab notebook):

- ``categorical_log_prob(logits, actions) -> (N,) tensor``: the log-probability of each action
  under the softmax policy over ``logits`` ``(N, K)``; ``actions`` ``(N,)`` int64. It must be
  exact and finite for logits of any size (the check with logits of order 1e3 rejects
  ``log(softmax)`` and an unshifted normalizer, which give -inf or NaN there), and differentiable:
  its gradient with respect to the logits is checked too.
- ``gaussian_log_prob(mean, log_std, actions) -> (N,) tensor``: the log-density of each action
  ``(N, d)`` under the diagonal Gaussian with mean ``(N, d)`` and log standard deviation ``(d,)``
  (the policies' state-independent one) or ``(N, d)``: summed over the ``d`` dimensions,
  normalization included; its gradients with respect to ``mean`` and ``log_std`` are checked.
- ``reinforce_loss(log_probs, weights) -> scalar tensor``: a loss whose gradient is minus the
  REINFORCE estimate averaged over the batch (no gradient through ``weights``).
- ``train_reinforce(seed) -> TrainResult``: the lab's (given) call of the library's trainer with
  the student's ``categorical_log_prob`` (``log_prob_fn``: the gradient of the loss flows through
  it) and ``reinforce_loss`` plugged in; the rewards-to-go are the library's (lab 1 grades them).
  The check evaluates the policy it returns, and checks that it came by that route
  (:mod:`course_lib.grading.training`): the lab's configuration at the seed asked for, the
  student's two functions called and their outputs used (the first iterations replayed), one
  run, and another seed honoured (a probe). A run that ignores the seed, or trains with other
  functions or settings, earns nothing.

Neither lab nor lecture gives the two log-likelihoods as formulas (lectures 3 and 5 define the
policies: a softmax over logits, a diagonal Gaussian with a learned log standard deviation): the
student derives them. Off limits (own-work rule): ``torch.distributions``' categorical and normal
families, ``torch.nn.functional.cross_entropy`` and ``gaussian_nll_loss``, ``scipy.stats``' normal
densities, and the library's ``ActorCritic.log_prob_entropy``; torch's elementary tensor
operations are the student's to use.

Tolerances of the log-likelihood checks, values and gradients alike (what a correct
implementation in the inputs' dtype always meets; the reference computes in the same dtype):
float64 inputs ``rtol 1e-7, atol 1e-9``; float32 inputs ``rtol 1e-5, atol 1e-5 * max(1, s)``,
``s`` the largest input magnitude. The float32 ``atol`` grows with the inputs because a
log-probability near 0 is computed from numbers of order ``s``: with logits of order 1e3 each
carries a rounding of up to 6e-5 (float32's spacing at 1e3), and two correct formulations differ
by that much. Every mistake the mutants make is
off by orders of magnitude more (or is infinite, NaN, or of the wrong shape).

The references and hidden checks are in ``graders/lab03_reinforce.py`` (instructor edition).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from course_lib.grading.checks import (
    CheckFailed,
    Grader,
    assert_close,
    fresh_rng,
)
from course_lib.grading.training import TrainingRoute, check_training
from course_lib.rl import presets

LAB = "lab03_reinforce"
ENV_ID = "course/CartPole-v1"
SOLVED = 475.0
EPISODES = 800  # budget of the graded run (the reference needs 150-320 episodes)


# ----------------------------------------------------------------------------------------------
# The log-likelihoods

# Implementations of a policy's log-likelihood that a student's must not run (own-work rule).
LOG_PROBS = (
    "course_lib.rl.policies.ActorCritic.log_prob_entropy",
    "torch.distributions.Categorical",
    "torch.distributions.OneHotCategorical",
    "torch.distributions.Normal",
    "torch.distributions.Independent",
    "torch.distributions.MultivariateNormal",
    "torch.distributions.LowRankMultivariateNormal",
    "torch.nn.functional.cross_entropy",
    "torch.nn.functional.gaussian_nll_loss",
    "scipy.stats._distn_infrastructure.rv_continuous.logpdf",
    "scipy.stats._distn_infrastructure.rv_continuous.pdf",
    "scipy.stats._continuous_distns.norm_gen",
    "scipy.stats._multivariate.multivariate_normal_gen",
    "scipy.stats._multivariate.multivariate_normal_frozen",
)
LOSSES = ("course_lib.rl.losses.reinforce_loss", "course_lib.rl.losses.clipped_surrogate_loss")

# (rtol, atol) by input dtype: see the module docstring.
TOLERANCE = {torch.float64: (1e-7, 1e-9), torch.float32: (1e-5, 1e-5)}


def tolerance(dtype, *arrays: np.ndarray) -> dict:
    """``assert_close``'s tolerances for inputs ``arrays`` of ``dtype`` (module docstring)."""
    rtol, atol = TOLERANCE[dtype]
    if dtype == torch.float32:
        atol *= max([1.0, *(float(np.max(np.abs(a), initial=0.0)) for a in arrays)])
    return {"rtol": rtol, "atol": atol}


def _as_tensor(value: np.ndarray, grad: bool) -> torch.Tensor:
    value = np.array(value)
    if value.dtype.kind in "iu":  # actions: int64, as the trainer passes them (whatever the OS)
        value = value.astype(np.int64)
    t = torch.from_numpy(value)
    return t.requires_grad_(True) if grad else t


def _log_probs_and_grads(fn, *arrays, grads: tuple[bool, ...], n: int, name: str):
    """``fn`` on tensors made from ``arrays`` (those flagged in ``grads`` with gradient):
    ``(values (n,), gradient of values.sum() for each flagged input)`` as float64 arrays."""
    tensors = [_as_tensor(a, g) for a, g in zip(arrays, grads)]
    originals = [t.detach().clone() for t in tensors]
    out = fn(*tensors)
    if not isinstance(out, torch.Tensor):
        raise CheckFailed(
            f"{name} must return a torch tensor (the loss differentiates through it), "
            f"got {type(out).__name__}"
        )
    if tuple(out.shape) != (n,):
        raise CheckFailed(
            f"{name} must return one log-probability per sample, shape ({n},); got shape "
            f"{tuple(out.shape)}"
        )
    for t, before in zip(tensors, originals):
        if not torch.equal(t.detach(), before):
            raise CheckFailed(f"{name} modified one of its input tensors in place")
    wanted = [t for t, g in zip(tensors, grads) if g]
    if not out.requires_grad:
        raise CheckFailed(
            f"{name}'s output has no gradient: compute it with torch operations on the inputs "
            "(a detour through numpy or .item() cuts the policy's gradient)"
        )
    found = torch.autograd.grad(out.sum(), wanted, allow_unused=True)
    gradients = []
    for g, t in zip(found, wanted):
        gradients.append(np.zeros(t.shape) if g is None else g.numpy().astype(np.float64))
    return (out.detach().numpy().astype(np.float64), *gradients)


def categorical_values(fn, logits: np.ndarray, actions: np.ndarray):
    """``(log-probabilities, their sum's gradient with respect to the logits)``."""
    return _log_probs_and_grads(
        fn, logits, actions, grads=(True, False), n=len(actions), name="categorical_log_prob"
    )


def gaussian_values(fn, mean: np.ndarray, log_std: np.ndarray, actions: np.ndarray):
    """``(log-densities, gradients of their sum with respect to mean and log_std)``."""
    return _log_probs_and_grads(
        fn,
        mean,
        log_std,
        actions,
        grads=(True, True, False),
        n=len(mean),
        name="gaussian_log_prob",
    )


def compare_values(actual: tuple, expected: tuple, labels: tuple[str, ...], what: str, inputs):
    """Values and gradients ``actual`` against ``expected``, at the tolerance of ``inputs``."""
    dtype = torch.float32 if inputs[0].dtype == np.float32 else torch.float64
    for a, e, label in zip(actual, expected, labels):
        assert_close(a, e, what=f"{label}, {what}", **tolerance(dtype, *inputs))


CATEGORICAL_LABELS = ("log-probabilities", "gradient with respect to the logits")
GAUSSIAN_LABELS = (
    "log-densities",
    "gradient with respect to mean",
    "gradient with respect to log_std",
)


def random_categorical(rng: np.random.Generator, scale: float = 3.0, dtype=np.float64):
    n, k = int(rng.integers(1, 40)), int(rng.integers(2, 8))
    logits = (rng.normal(0.0, scale, size=(n, k)) + rng.normal(0.0, scale, size=(n, 1))).astype(
        dtype
    )
    return logits, rng.integers(0, k, size=n).astype(np.int64)


def random_gaussian(rng: np.random.Generator, per_sample_std: bool, dtype=np.float64):
    n, d = int(rng.integers(1, 30)), int(rng.integers(1, 6))
    mean = rng.normal(0.0, 2.0, size=(n, d))
    log_std = rng.uniform(-2.0, 1.0, size=(n, d) if per_sample_std else (d,))
    actions = mean + np.exp(log_std) * rng.normal(0.0, 1.5, size=(n, d))
    return mean.astype(dtype), log_std.astype(dtype), actions.astype(dtype)


def _describe(arrays) -> str:
    return ", ".join(f"{a.shape} {a.dtype}" for a in arrays)


grade_categorical_log_prob = Grader(
    "categorical_log_prob", lab=LAB, hidden_points=2, off_limits=LOG_PROBS
)


@grade_categorical_log_prob.check(points=1)
def by_hand(student):
    logits = np.array([[0.0, math.log(3.0), 0.0], [2.0, 2.0, 2.0], [5.0, 5.0 + math.log(4.0), 1.0]])
    actions = np.array([1, 2, 0])
    values, grad = categorical_values(student, logits, actions)
    assert_close(
        values,
        np.log([3 / 5, 1 / 3, 1 / (5 + math.exp(-4))]),
        what="logits [[0, log 3, 0], [2, 2, 2], [5, 5 + log 4, 1]], actions [1, 2, 0]: "
        "probabilities 3/5, 1/3 and 1/(5 + e^-4)",
        rtol=1e-9,
    )
    assert_close(
        grad[0],
        [-0.2, 0.4, -0.2],
        what="gradient of log pi(1) at logits [0, log 3, 0] (probabilities 1/5, 3/5, 1/5)",
        rtol=1e-9,
        atol=1e-12,
    )


@grade_categorical_log_prob.check(points=1)
def random_batches(student):
    rng = fresh_rng()
    for trial in range(6):
        dtype = np.float32 if trial % 3 == 2 else np.float64
        logits, actions = random_categorical(rng, dtype=dtype)
        expected = grade_categorical_log_prob.expected(logits, actions, using=categorical_values)
        compare_values(
            categorical_values(student, logits, actions),
            expected,
            CATEGORICAL_LABELS,
            f"random batch {trial + 1} (logits {_describe([logits])})",
            (logits,),
        )


@grade_categorical_log_prob.check(points=1)
def large_logits(student):
    """Logits of order 1e3 (a nearly deterministic policy): the probabilities of most actions
    underflow to 0 in floating point, their logarithms do not."""
    rng = fresh_rng()
    for trial, dtype in enumerate((np.float64, np.float32, np.float64)):
        logits, actions = random_categorical(rng, scale=1e3, dtype=dtype)
        expected = grade_categorical_log_prob.expected(logits, actions, using=categorical_values)
        compare_values(
            categorical_values(student, logits, actions),
            expected,
            CATEGORICAL_LABELS,
            f"logits of order 1e3, batch {trial + 1} ({_describe([logits])})",
            (logits,),
        )


grade_gaussian_log_prob = Grader(
    "gaussian_log_prob", lab=LAB, hidden_points=2, off_limits=LOG_PROBS
)


@grade_gaussian_log_prob.check(points=1)
def by_hand_densities(student):
    (values, _, _) = gaussian_values(student, np.zeros((1, 1)), np.zeros(1), np.zeros((1, 1)))
    assert_close(
        values,
        [-0.5 * math.log(2 * math.pi)],
        what="1-D standard normal at its mean (density 1/sqrt(2 pi))",
        rtol=1e-9,
    )
    mean = np.array([[1.0, -1.0], [0.0, 0.0]])
    actions = np.array([[3.0, -1.0], [0.0, 0.0]])
    log_std = np.log([2.0, 1.0])
    (values, _, _) = gaussian_values(student, mean, log_std, actions)
    density = [
        math.exp(-0.5) / (2 * math.sqrt(2 * math.pi)) / math.sqrt(2 * math.pi),
        1 / (2 * math.sqrt(2 * math.pi)) / math.sqrt(2 * math.pi),
    ]
    assert_close(
        values,
        np.log(density),
        what="d = 2, std (2, 1): at one std from the mean in dimension 0 and at the mean, then "
        "at the mean (densities e^-0.5 / (4 pi) and 1 / (4 pi))",
        rtol=1e-9,
    )


@grade_gaussian_log_prob.check(points=1)
def random_gaussian_batches(student):
    rng = fresh_rng()
    for trial in range(6):
        dtype = np.float32 if trial == 5 else np.float64
        inputs = random_gaussian(rng, per_sample_std=trial % 2 == 1, dtype=dtype)
        expected = grade_gaussian_log_prob.expected(*inputs, using=gaussian_values)
        compare_values(
            gaussian_values(student, *inputs),
            expected,
            GAUSSIAN_LABELS,
            f"random batch {trial + 1} (mean, log_std, actions: {_describe(inputs)})",
            inputs,
        )


# ----------------------------------------------------------------------------------------------
# reinforce_loss

grade_reinforce_loss = Grader("reinforce_loss", lab=LAB, hidden_points=1, off_limits=LOSSES)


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


def _compare_loss(student, rng, size: int, expected_fn):
    """Loss and gradient of ``student`` against ``expected_fn(log_probs, weights)``."""
    log_probs = -rng.exponential(1.0, size=size)
    weights = rng.normal(2.0, 3.0, size=size)
    expected, expected_grad = expected_fn(log_probs, weights)
    actual, grad = _loss_and_grad(student, log_probs, weights)
    assert_close(actual, expected, what=f"loss on {size} random samples", rtol=1e-4, atol=1e-5)
    assert_close(
        grad, expected_grad, what="gradient with respect to log_probs", rtol=1e-4, atol=1e-6
    )


def public_loss(log_probs, weights):
    """The stored loss and gradient of the reference on fixed inputs."""
    return grade_reinforce_loss.expected(log_probs, weights, using=_loss_and_grad)


@grade_reinforce_loss.check(points=1, name="by hand")
def loss_by_hand(student):
    value, grad = _loss_and_grad(student, np.log([0.5, 0.25]), np.array([2.0, -1.0]))
    expected = -(np.log(0.5) * 2.0 + np.log(0.25) * -1.0) / 2
    assert_close(value, expected, what="log_probs log([0.5, 0.25]), weights [2, -1]", rtol=1e-5)
    assert_close(
        grad,
        [-1.0, 0.5],
        what="its gradient (a descent step must raise log pi of good actions)",
        rtol=1e-5,
    )


@grade_reinforce_loss.check(points=1, name="random batches")
def random_loss_batches(student):
    rng = fresh_rng()
    for size in (1, 7, 64):
        _compare_loss(student, rng, size, public_loss)


# ----------------------------------------------------------------------------------------------
# train_reinforce: the student's pieces inside the library's trainer


# A REINFORCE policy can lose a little after the run that solved it: on 20 fresh episodes the
# reference's final policies averaged 443, 466, 500 and 500 (seeds 1-4, measured 2026-12-15).
MIN_FRESH_SCORE = 425.0


def lab_config(seed: int):
    """The configuration the given ``train_reinforce`` trains with."""
    return presets.cartpole_reinforce(ENV_ID, seed=seed, total_episodes=EPISODES)


# categorical_log_prob first: the trainer calls it once per iteration (one minibatch, one epoch)
ROUTE = TrainingRoute(
    "train_reinforce",
    lab_config,
    (("log_prob_fn", "categorical_log_prob"), ("policy_loss_fn", "reinforce_loss")),
    replayed_iterations=5,
)


def _check_run(student, seed: int, eval_seed: int):
    check_training(
        student,
        ROUTE,
        seed=seed,
        probe_seed=int(fresh_rng().integers(2, 2**31)),
        algorithm="REINFORCE",
        eval_seed=eval_seed,
        env_id=ENV_ID,
        solved=SOLVED,
        min_score=MIN_FRESH_SCORE,
    )


grade_train_reinforce = Grader(
    "train_reinforce",
    outcome=True,
    lab=LAB,
    hidden_points=2,
    off_limits=(*LOG_PROBS, "course_lib.rl.losses.reinforce_loss"),
)


@grade_train_reinforce.check(points=2, time_limit=120)
def solves_cartpole_seed_0(student):
    _check_run(student, seed=0, eval_seed=1_000)
