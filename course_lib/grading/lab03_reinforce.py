"""Public checks of lab 3: the policy's log-likelihoods, the REINFORCE loss, the whole REINFORCE
update from a batch of episodes, and the student's own loop that solves two tasks with them.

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
- ``reinforce_update(policy, optimizer, episodes, gamma) -> float``: one REINFORCE step from a
  batch of finished episodes (:class:`course_lib.rl.episodes.Episode`): the discounted
  rewards-to-go within each episode, standardized over the batch (``ddof = 0``, plus 1e-8), log pi
  of the actions from the student's ``categorical_log_prob`` or ``gaussian_log_prob`` on
  ``policy.head(obs)``, the loss ``-mean(log pi * w)`` over all samples, the optimizer's
  gradients cleared, one step; returns the loss. Checked on a small seeded policy with SGD at a
  known learning rate and stale gradients in its parameters: the step of every parameter against
  the reference's (stored) for discrete and Gaussian policies, episodes of different lengths
  (a length-1 episode among them); without a reference, episodes of one step each (the step
  computed by autograd in the check), and invariance to the episodes' order and to each episode
  given twice (rewards-to-go stay in their episode; a mean, not a sum); and that it called the
  student's log-likelihoods. Hidden: fresh random batches, gamma 0 and 1, 200-step episodes.
- ``train_reinforce(env_id, seed) -> ActorCritic``: the student's own loop (the lab specifies its
  settings, :func:`course_lib.rl.presets.reinforce_loop`, and the one piece it gives, the
  :class:`~course_lib.rl.episodes.EpisodeCollector`). Checked on ``course/CartPole-v1`` and
  ``course/CartPoleContinuous-v0``: the route (:mod:`course_lib.grading.training`, with
  :func:`replay_loop`: the first iterations replayed with the student's ``reinforce_update``,
  another seed probed), one policy trained and returned, at most the budget of episodes learned
  from, the loop's own evaluation reached (mean deterministic return 475 on its 20 episodes)
  and 20 fresh episodes averaging at least :data:`MIN_FRESH_SCORE`. Known limit: episodes that
  the loop collects and never hands to the update are not counted.

Neither lab nor lecture gives the two log-likelihoods as formulas (lectures 3 and 5 define the
policies: a softmax over logits, a diagonal Gaussian with a learned log standard deviation): the
student derives them. Off limits (own-work rule): ``torch.distributions``' categorical and normal
families, ``torch.nn.functional.cross_entropy`` and ``gaussian_nll_loss``, ``scipy.stats``' normal
densities, and the library's ``ActorCritic.log_prob_entropy``; torch's elementary tensor
operations are the student's to use. The update and the loop may not run the library's returns,
normalization or losses (``course_lib.rl.advantages``, ``course_lib.rl.losses``) nor the trainer
(``course_lib.rl.train`` and its ``_update``, ``_prepare``, ``_log_prob_entropy``); the loop may
not run :func:`replay_loop`. The rewards-to-go formula is lecture 3's and lab 1's: the lab does
not repeat it.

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

import contextlib
import dataclasses
import functools
import math

import numpy as np
import torch

from course_lib.grading.checks import (
    CheckFailed,
    Grader,
    assert_close,
    fresh_rng,
)
from course_lib.grading.training import TrainingRoute, check_training_route, record_run
from course_lib.rl import evaluate, presets

LAB = "lab03_reinforce"
ENV_ID = "course/CartPole-v1"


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
# reinforce_update: one REINFORCE step from a batch of finished episodes

# What would do the update for the student (own-work rule): the library's returns, losses,
# normalization and log-likelihoods, and the trainer's update and its pieces.
UPDATE_OFF_LIMITS = (
    *LOG_PROBS,
    *LOSSES,
    "course_lib.rl.advantages.returns_to_go",
    "course_lib.rl.advantages.gae",
    "course_lib.rl.advantages.normalize_advantages",
    "course_lib.rl.trainer.train",
    "course_lib.rl.trainer._update",
    "course_lib.rl.trainer._prepare",
    "course_lib.rl.trainer._log_prob_entropy",
)

grade_reinforce_update = Grader(
    "reinforce_update", lab=LAB, hidden_points=2, off_limits=UPDATE_OFF_LIMITS
)

# Tolerance on a step (parameters after minus before): two correct float32 implementations differ
# in the last bits of the weights and gradients; every mutant is off by a large fraction.
STEP_RTOL, STEP_ATOL = 1e-3, 1e-4


def update_case(rng: np.random.Generator, discrete: bool, lengths, gamma: float) -> dict:
    """Plain data for one update: a small policy (by its sizes and a seed), episodes of the
    given ``lengths``, ``gamma``, an SGD learning rate, and stale gradients' seed."""
    obs_dim = int(rng.integers(2, 6))
    out = int(rng.integers(2, 5)) if discrete else int(rng.integers(1, 4))
    episodes = []
    for length in lengths:
        obs = rng.normal(0.0, 1.0, size=(length, obs_dim)).astype(np.float32)
        if discrete:
            actions = rng.integers(0, out, size=length).astype(np.int64)
        else:
            actions = rng.normal(0.0, 1.0, size=(length, out)).astype(np.float32)
        rewards = rng.normal(1.0, 1.0, size=length).astype(np.float32)
        episodes.append((obs, actions, rewards, bool(rng.random() < 0.7)))
    return {
        "obs_dim": obs_dim,
        "discrete": discrete,
        "out": out,
        "hidden": (8,) if rng.random() < 0.5 else (16, 8),
        "init_seed": int(rng.integers(0, 2**31)),
        "episodes": tuple(episodes),
        "gamma": float(gamma),
        "lr": 0.05,
        "log_std_init": float(rng.uniform(-1.0, 0.5)),
    }


def case_policy(case: dict):
    """The case's policy, its weights drawn from its seed (the global torch RNG left alone)."""
    from course_lib.rl.policies import ActorCritic

    n = case["out"]
    spec = {"kind": "discrete", "n": n} if case["discrete"] else {
        "kind": "box", "low": [-1.0] * n, "high": [1.0] * n
    }  # fmt: skip
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(case["init_seed"])
        policy = ActorCritic(
            case["obs_dim"], spec, hidden=case["hidden"], log_std_init=case["log_std_init"]
        )
        for p in policy.parameters():  # stale gradients of an earlier step, to be cleared
            p.grad = torch.randn_like(p)
    return policy


def case_episodes(case: dict) -> list:
    from course_lib.rl.episodes import Episode

    return [Episode(o.copy(), a.copy(), r.copy(), t) for o, a, r, t in case["episodes"]]


def _parameters(policy) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy().copy() for k, v in policy.named_parameters()}  # float32


def step_outcome(fn, case: dict, episodes: list | None = None) -> dict:
    """``fn(policy, optimizer, episodes, gamma)`` with SGD at the case's learning rate: the step
    each parameter took (after minus before) and the value it returned."""
    policy = case_policy(case)
    before = _parameters(policy)
    optimizer = torch.optim.SGD(policy.parameters(), lr=case["lr"])
    episodes = case_episodes(case) if episodes is None else episodes
    kept = [(e.obs.copy(), e.actions.copy(), e.rewards.copy()) for e in episodes]
    value = fn(policy, optimizer, episodes, case["gamma"])
    for e, (o, a, r) in zip(episodes, kept):
        if not (np.array_equal(e.obs, o) and np.array_equal(e.actions, a)):
            raise CheckFailed("reinforce_update modified an episode's observations or actions")
        if not np.array_equal(e.rewards, r):
            raise CheckFailed("reinforce_update modified an episode's rewards in place")
    if isinstance(value, torch.Tensor):
        if value.ndim != 0:
            raise CheckFailed(f"reinforce_update must return the loss (a number), got shape "
                              f"{tuple(value.shape)}")  # fmt: skip
        value = value.item()
    if not isinstance(value, float | int | np.floating):
        raise CheckFailed(
            f"reinforce_update must return the loss's value (a float), got {type(value).__name__}"
        )
    after = _parameters(policy)
    return {"step": {k: after[k] - before[k] for k in before}, "loss": float(value)}


def compare_steps(actual: dict, expected: dict, what: str) -> None:
    """Each parameter's step, and the loss, against ``expected``."""
    scale = max(float(np.max(np.abs(v), initial=0.0)) for v in expected["step"].values())
    for name, step in expected["step"].items():
        label = name.replace("pi.", "policy network ").replace("vf.", "value network ")
        if not np.any(actual["step"][name]) and np.any(step):
            raise CheckFailed(
                f"{what}: {label} did not move (was the optimizer's step taken, on a loss "
                "that reaches the policy's parameters?)"
            )
        assert_close(
            actual["step"][name],
            step,
            what=f"{what}: the step of {label} (SGD, lr {0.05})",
            rtol=STEP_RTOL,
            atol=STEP_ATOL * scale + 1e-9,
        )
    assert_close(actual["loss"], expected["loss"], what=f"{what}: the loss returned", rtol=1e-4,
                 atol=1e-5)  # fmt: skip


def _lengths(case: dict) -> list[int]:
    return [len(e[2]) for e in case["episodes"]]


def public_step(case: dict) -> dict:
    return grade_reinforce_update.expected(case, using=step_outcome)


@grade_reinforce_update.check(points=1)
def one_step_episodes(student):
    """Episodes of one step each: every weight is the reward of its step, standardized over the
    batch; the step is computed here, by autograd."""
    rng = np.random.default_rng(31)
    case = update_case(rng, True, [1] * 12, gamma=0.9)
    actual = step_outcome(student, case)
    policy = case_policy(case)
    rewards = np.array([e[2][0] for e in case["episodes"]], dtype=np.float64)
    z = torch.tensor((rewards - rewards.mean()) / (rewards.std() + 1e-8), dtype=torch.float32)
    obs = torch.from_numpy(np.concatenate([e[0] for e in case["episodes"]]))
    actions = torch.from_numpy(np.concatenate([e[1] for e in case["episodes"]]))
    logits = policy.head(obs)
    log_pi = logits.gather(1, actions.unsqueeze(1)).squeeze(1) - torch.logsumexp(logits, 1)
    loss = -(log_pi * z).mean()
    params = dict(policy.named_parameters())
    grads = torch.autograd.grad(loss, list(params.values()), allow_unused=True)
    step = {
        k: np.zeros(p.shape) if g is None else -case["lr"] * g.numpy().astype(np.float64)
        for (k, p), g in zip(params.items(), grads)
    }
    compare_steps(
        actual,
        {"step": step, "loss": float(loss.detach())},
        "12 episodes of one step each (discrete policy, stale gradients in the parameters)",
    )


@grade_reinforce_update.check(points=1)
def discrete_batch(student):
    case = update_case(np.random.default_rng(32), True, [1, 7, 3, 12], gamma=0.9)
    compare_steps(step_outcome(student, case), public_step(case),
                  f"discrete policy, episodes of lengths {_lengths(case)}, gamma 0.9")  # fmt: skip


@grade_reinforce_update.check(points=1)
def gaussian_batch(student):
    case = update_case(np.random.default_rng(33), False, [5, 1, 9], gamma=0.95)
    compare_steps(step_outcome(student, case), public_step(case),
                  f"Gaussian policy (its log_std included), episodes of lengths {_lengths(case)}, "
                  "gamma 0.95")  # fmt: skip


@grade_reinforce_update.check(points=1)
def order_and_copies_of_episodes(student):
    """Without a reference: the same episodes in another order, or each twice, give the same
    step (rewards-to-go stay in their episode; the loss is a mean over the samples)."""
    for discrete, seed in ((True, 34), (False, 35)):
        case = update_case(np.random.default_rng(seed), discrete, [4, 1, 6, 2], gamma=0.9)
        base = step_outcome(student, case)
        kind = "discrete" if discrete else "Gaussian"
        lengths = _lengths(case)
        reversed_case = {**case, "episodes": case["episodes"][::-1]}
        compare_steps(
            step_outcome(student, reversed_case),
            base,
            f"{kind} policy: episodes of lengths {lengths[::-1]} against the same in the order "
            f"{lengths}",
        )
        twice = {**case, "episodes": case["episodes"] * 2}
        compare_steps(
            step_outcome(student, twice),
            base,
            f"{kind} policy: each of the episodes of lengths {lengths} twice, against once",
        )


@contextlib.contextmanager
def counted_calls(namespace: dict | None, names: tuple[str, ...]):
    """``namespace``'s functions ``names`` replaced by counters inside the block: yields
    ``{name: calls}`` (``None`` for a name not defined there)."""
    counts: dict[str, int | None] = {n: None for n in names}
    saved = {}
    if namespace is not None:
        for name in names:
            fn = namespace.get(name)
            if callable(fn):
                counts[name] = 0
                saved[name] = fn

                def counter(*args, _fn=fn, _name=name, **kwargs):
                    counts[_name] += 1
                    return _fn(*args, **kwargs)

                namespace[name] = counter
    try:
        yield counts
    finally:
        if namespace is not None:
            namespace.update(saved)


@grade_reinforce_update.check(points=1)
def uses_your_log_likelihoods(student):
    """log pi comes from the student's own categorical_log_prob (discrete policy) and
    gaussian_log_prob (Gaussian policy), found where the update is defined (the notebook)."""
    from course_lib.grading.training import student_namespace

    namespace = student_namespace(student)
    for discrete, name in ((True, "categorical_log_prob"), (False, "gaussian_log_prob")):
        case = update_case(np.random.default_rng(36), discrete, [3, 5], gamma=0.9)
        with counted_calls(namespace, (name,)) as counts:
            step_outcome(student, case)
        if counts[name] is None:
            raise CheckFailed(
                f"no function {name} where reinforce_update is defined (the notebook)"
            )
        if counts[name] == 0:
            raise CheckFailed(
                f"reinforce_update never called your {name} on a "
                f"{'discrete' if discrete else 'Gaussian'} policy: log pi must come from it"
            )


# ----------------------------------------------------------------------------------------------
# train_reinforce: the student's own loop on CartPole and on the continuous cart-pole

CONTINUOUS_ENV_ID = "course/CartPoleContinuous-v0"
TASKS = (ENV_ID, CONTINUOUS_ENV_ID)

# A REINFORCE policy that reached 475 on the loop's evaluation episodes can score a little less
# on fresh ones: the reference's policies scored 469-500 on 20 fresh episodes (training seeds 0-4
# of both tasks, evaluation seeds 1000 and 2000, measured 2026-12-17).
MIN_FRESH_SCORE = 425.0


def lab_config(env_id: str, seed: int):
    """The settings the loop runs with, and the seed: ``(ReinforceLoop, seed)``."""
    return presets.reinforce_loop(env_id), seed


def replay_loop(config, *, update):
    """The loop the lab's text specifies, run for the replay (it is stopped after the calls it
    compares: no budget and no evaluation here). Off limits to the student's loop."""
    from course_lib.rl.episodes import EpisodeCollector

    settings, seed = config
    collector = EpisodeCollector(settings.env_id, settings.num_envs, seed)
    try:
        policy = collector.new_policy(hidden=settings.hidden, log_std_init=settings.log_std_init)
        optimizer = torch.optim.Adam(policy.parameters(), lr=settings.learning_rate)
        while True:
            update(policy, optimizer, collector.collect(policy), settings.gamma)
    finally:
        collector.close()


def update_snapshot(value):
    """What the route keeps of an argument of ``reinforce_update``: a policy's parameters, an
    optimizer's settings, episodes' arrays; numbers as they are."""
    from course_lib.rl.episodes import Episode
    from course_lib.rl.policies import ActorCritic

    if isinstance(value, ActorCritic):
        return {k: v.detach().clone() for k, v in value.state_dict().items()}
    if isinstance(value, torch.optim.Optimizer):
        kept = {"optimizer": type(value).__name__}
        for i, group in enumerate(value.param_groups):  # lr, eps, weight_decay, betas, ...
            for key, setting in group.items():
                number = isinstance(setting, float | int) and not isinstance(setting, bool)
                if number or key == "betas":
                    kept[f"{key} of group {i}"] = setting
            kept[f"parameters of group {i}"] = len(group["params"])
        return kept
    if isinstance(value, list | tuple) and value and all(isinstance(e, Episode) for e in value):
        return {
            "lengths": np.array([len(e) for e in value]),
            "observations": np.concatenate([e.obs for e in value]),
            "actions": np.concatenate([e.actions for e in value]),
            "rewards": np.concatenate([e.rewards for e in value]),
        }
    if isinstance(value, tuple):
        return np.array(value, dtype=np.float64)
    return value


def observe_update(run, args, kwargs) -> None:
    """Every call of the update: the policy it trains (one run: the same object throughout) and
    the episodes it learns from (the budget)."""
    values = list(args) + list(kwargs.values())
    policy = values[0] if values else None
    episodes = values[2] if len(values) > 2 else []
    run.extra.setdefault("policies", set()).add(id(policy))
    run.extra["policy"] = policy
    try:
        run.extra["episodes"] = run.extra.get("episodes", 0) + len(episodes)
    except TypeError:
        pass


ROUTE = TrainingRoute(
    "train_reinforce",
    lab_config,
    (("update", "reinforce_update"),),
    replayed_iterations=4,
    runner=replay_loop,
    snapshot=update_snapshot,
    observe=observe_update,
)


def bound_route(env_id: str) -> TrainingRoute:
    return dataclasses.replace(ROUTE, config=functools.partial(lab_config, env_id))


def check_loop(student, env_id: str, seed: int, eval_seed: int, probe_seed: int) -> None:
    """The student's ``train_reinforce(env_id, seed)``: the lab's loop with their update (route),
    one run within the budget of episodes, and a policy that solves the task."""
    from course_lib.rl.policies import ActorCritic

    settings = presets.reinforce_loop(env_id)
    route = bound_route(env_id)
    run_at = functools.partial(student, env_id)
    where = f"train_reinforce({env_id!r}, {seed})"
    run = record_run(run_at, route, seed)
    try:
        check_training_route(run_at, route, run, probe_seed)
    except CheckFailed as error:
        raise CheckFailed(f"{env_id}: {error}") from None
    policy = run.result
    if not isinstance(policy, ActorCritic):
        raise CheckFailed(f"{where} must return the trained policy, got {type(policy).__name__}")
    if len(run.extra.get("policies", ())) != 1 or run.extra.get("policy") is not policy:
        raise CheckFailed(
            f"{where} trained more than one policy, or returned another than it trained: one run, "
            "and return its policy"
        )
    if run.extra.get("episodes", 0) > settings.episodes:
        raise CheckFailed(
            f"{where} learned from {run.extra['episodes']} episodes: the budget is "
            f"{settings.episodes}"
        )
    score = settings.score(policy)
    if score < settings.target:
        raise CheckFailed(
            f"{where}: the policy returned averages {score:.0f} on the lab's evaluation episodes "
            f"(need {settings.target:g}) after {run.extra.get('episodes', 0)} episodes"
        )
    fresh = float(np.mean(evaluate(policy, env_id, n_episodes=20, seed=eval_seed)))
    if fresh < MIN_FRESH_SCORE:
        raise CheckFailed(
            f"{where}: the policy averages {fresh:.0f} on 20 fresh episodes "
            f"(need {MIN_FRESH_SCORE:g})"
        )


grade_train_reinforce = Grader(
    "train_reinforce",
    outcome=True,
    lab=LAB,
    hidden_points=2,
    off_limits=(*UPDATE_OFF_LIMITS, "course_lib.grading.lab03_reinforce.replay_loop"),
)


@grade_train_reinforce.check(points=1, time_limit=90)
def solves_cartpole_seed_0(student):
    check_loop(student, ENV_ID, seed=0, eval_seed=1_000, probe_seed=12_345)


@grade_train_reinforce.check(points=1, time_limit=90)
def continuous_cartpole_seed_0(student):
    check_loop(student, CONTINUOUS_ENV_ID, seed=0, eval_seed=1_000, probe_seed=12_345)
