"""Public checks of lab 4: GAE, advantage normalization, PPO's losses, a PPO run that solves
CartPole, and the PPO doctor (diagnose broken runs from their metrics, repair one).

Graded functions (their names in the lab notebook):

- ``gae(rewards, values, next_values, terminated, dones, gamma, lam) -> ndarray`` ``(T, N)``.
- ``normalize_advantages(advantages) -> ndarray``: mean 0, standard deviation 1 over all samples.
- ``clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip_range) -> scalar tensor``.
- ``value_loss(values, returns) -> scalar tensor``: mean squared error.
- ``train_ppo(seed) -> TrainResult``: the lab's (given) call of the library's trainer with the
  student's four functions plugged in; the check evaluates the policy it returns, and checks that it
  came by that route (:mod:`course_lib.grading.training`): the lab's configuration at the seed
  asked for, the student's four functions called and their outputs used (the first iterations
  replayed), one run, and another seed honoured (a probe). A run that ignores the seed, or trains
  with other functions or settings, earns nothing.
- ``diagnosis() -> {run: setting}``: for each of the doctor's runs ``A``-``F``
  (:mod:`course_lib.rl.doctor`: the lab's configuration with one setting wrong, only their
  metrics published), the broken setting, one of ``doctor.SETTINGS``. The public check (1 point)
  validates the form only; the hidden checks (half a point per run, 3 points) compare with the
  answer key, which only the instructor's ``graders/lab04_ppo.py`` holds (as digests). Nothing
  is random: no check can reject a right answer. Guessing earns the form point and, per run, half
  a point with probability 1/5 (five settings): 0.6 of the 3 hidden points on average, all 3 with
  probability 5^-6 = 6.4e-5.
- ``fixed_config() -> TrainConfig``: the doctor's patient (a published configuration, not the
  lab's, with one setting wrong) with exactly one *training* setting changed (not the budget,
  the seed or the evaluation: :data:`NOT_A_FIX`); the library's PPO trains it and must solve
  CartPole within the patient's budget (the trainer's own evaluation reaches 475, as in part 5;
  then 20 fresh deterministic episodes must average at least :data:`FIX_MIN_SCORE`, 250), at
  seed 0 in the public check, at seeds 1 and 2 in a hidden one, which also requires, as another
  hidden check does alone, that the changed setting is the broken one (a change elsewhere that
  compensates is not a repair: raising the learning rate or setting ``gae_lambda=1`` makes the
  patient train at seed 0 with its fault left in place).
  Calibration: training is deterministic for a seed on a given machine, so the reference fix
  passes these three seeds every time. What a correct fix with another value risks was
  measured (Dec 2026, this machine) on the reference fix at seeds 0-59: all 60 solved, in
  13-29k of the 100k env steps (1.2-3.4 s of CPU each), fresh 20-episode means 478-500 except
  one of 433 (seed 17): below part 5's bar of 450, which is why this check's bar is 250. 0 of 60
  below 250 bounds the per-seed failure rate by 5% only (95%, rule of three); the margin (the
  lowest mean is 183 above the bar, the budget 3.4 times the slowest solve) is the argument,
  not the count. vf_coef 0.1, 0.25, 1 and 2 solve at seeds 0-2 too (fresh means 499-500).

The references and hidden checks are in ``graders/lab04_ppo.py`` (instructor edition).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from course_lib.grading.checks import CheckFailed, Grader, assert_close, fresh_rng
from course_lib.grading.training import TrainingRoute, check_cartpole_run, check_training
from course_lib.rl import TrainConfig, doctor, presets, train

ENV_ID = "course/CartPole-v1"
SOLVED = 475.0

LAB = "lab04_ppo"
ADVANTAGES = ("course_lib.rl.advantages.gae", "course_lib.rl.advantages.returns_to_go")
NORMALIZE = ("course_lib.rl.advantages.normalize_advantages",)
SURROGATE = ("course_lib.rl.losses.clipped_surrogate_loss", "course_lib.rl.losses.reinforce_loss")
VALUE_LOSS = ("course_lib.rl.losses.value_loss",)


# ----------------------------------------------------------------------------------------------
# gae


def random_rollout(rng: np.random.Generator) -> tuple:
    """A (T, N) rollout with terminations and truncations, values and bootstrap values."""
    shape = (int(rng.integers(4, 40)), int(rng.integers(1, 6)))
    rewards, values, next_values = rng.normal(size=(3, *shape))
    ends = rng.random(shape) < 0.2
    terminated = ends & (rng.random(shape) < 0.5)
    return (rewards, values, next_values, terminated, ends, float(rng.uniform(0.8, 0.999)), float(rng.uniform(0.5, 1.0)))  # fmt: skip


grade_gae = Grader("gae", lab=LAB, hidden_points=2, off_limits=ADVANTAGES)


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


# ----------------------------------------------------------------------------------------------
# normalize_advantages

grade_normalize_advantages = Grader(
    "normalize_advantages", lab=LAB, hidden_points=1, off_limits=NORMALIZE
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


def _compare_torch(student, expected_fn, arrays, extra, label):
    """Loss and gradient of ``student`` against ``expected_fn(arrays, extra) -> (loss, grad)``."""
    want, want_grad = expected_fn(arrays, extra)
    got, got_grad = _torch_loss(student, arrays, extra)
    assert_close(got, want, what=f"loss, {label}", rtol=1e-4, atol=1e-6)
    assert_close(got_grad, want_grad, what=f"gradient, {label}", rtol=1e-4, atol=1e-6)


def random_ppo_batch(rng: np.random.Generator, size: int):
    old = -rng.exponential(1.0, size=size)
    new = old + rng.normal(0.0, 0.3, size=size)  # ratios roughly in [0.4, 2.5]: some clipped
    return [new, old, rng.normal(0.0, 1.0, size=size)]


def _reference_pair(reference, arrays, extra):
    return _torch_loss(reference, arrays, extra)


grade_clipped_surrogate_loss = Grader(
    "clipped_surrogate_loss", lab=LAB, hidden_points=1, off_limits=SURROGATE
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
    rng = fresh_rng()

    def expected(arrays, extra):
        return grade_clipped_surrogate_loss.expected(arrays, extra, using=_reference_pair)

    for size in (1, 16, 200):
        _compare_torch(student, expected, random_ppo_batch(rng, size), (0.2,), f"{size} random samples, clip 0.2")  # fmt: skip


grade_value_loss = Grader("value_loss", lab=LAB, hidden_points=1, off_limits=VALUE_LOSS)


@grade_value_loss.check(points=1)
def by_hand(student):
    value, grad = _torch_loss(student, [np.array([1.0, 2.0, 3.0]), np.array([0.0, 2.0, 5.0])])
    assert_close(value, 5.0 / 3.0, what="values [1, 2, 3], returns [0, 2, 5]", rtol=1e-5)
    assert_close(grad, [2 / 3, 0.0, -4 / 3], what="its gradient with respect to values", rtol=1e-5, atol=1e-7)  # fmt: skip


# ----------------------------------------------------------------------------------------------
# train_ppo: the student's pieces inside the library's trainer


def lab_config(seed: int):
    """The configuration the given ``train_ppo`` trains with (the benchmark's PPO)."""
    return presets.cartpole_ppo(ENV_ID, seed=seed)


ROUTE = TrainingRoute(
    "train_ppo",
    lab_config,
    (
        ("advantage_fn", "gae"),
        ("normalize_fn", "normalize_advantages"),
        ("policy_loss_fn", "clipped_surrogate_loss"),
        ("value_loss_fn", "value_loss"),
    ),
    replayed_iterations=3,
)


def _check_run(student, seed: int, eval_seed: int):
    check_training(
        student,
        ROUTE,
        seed=seed,
        probe_seed=int(fresh_rng().integers(2, 2**31)),
        algorithm="PPO",
        eval_seed=eval_seed,
        env_id=ENV_ID,
        solved=SOLVED,
    )


grade_train_ppo = Grader(
    "train_ppo",
    outcome=True,
    lab=LAB,
    hidden_points=1,
    off_limits=(*ADVANTAGES, *NORMALIZE, *SURROGATE, *VALUE_LOSS),
)


@grade_train_ppo.check(points=2, time_limit=120)
def solves_cartpole_seed_0(student):
    _check_run(student, seed=0, eval_seed=1_000)


# ----------------------------------------------------------------------------------------------
# diagnosis: which setting is broken in each of the doctor's runs


def diagnosis_of(student) -> dict[str, str]:
    """``student()``, checked for form: a dict run -> one of ``doctor.SETTINGS``, for every run."""
    answer = student()
    if not isinstance(answer, dict):
        raise CheckFailed(
            f"diagnosis() must return a dict run -> setting, got {type(answer).__name__}"
        )
    keys = {str(k) for k in answer}
    missing = [r for r in doctor.BROKEN_RUNS if r not in answer]
    unknown = sorted(keys - set(doctor.BROKEN_RUNS))
    if missing or unknown:
        raise CheckFailed(
            f"diagnosis() must name one setting for each run {', '.join(doctor.BROKEN_RUNS)}"
            + (f"; missing {missing}" if missing else "")
            + (f"; unknown runs {unknown}" if unknown else "")
        )
    for run in doctor.BROKEN_RUNS:
        if not isinstance(answer[run], str) or answer[run] not in doctor.SETTINGS:
            raise CheckFailed(
                f"run {run}: {answer[run]!r} is not one of the settings {list(doctor.SETTINGS)}"
            )
    return {run: answer[run] for run in doctor.BROKEN_RUNS}


grade_diagnosis = Grader("diagnosis", lab=LAB, hidden_points=3)


@grade_diagnosis.check(points=1)
def one_named_setting_per_run(student):
    diagnosis_of(student)


# ----------------------------------------------------------------------------------------------
# fixed_config: the patient's configuration with its broken setting repaired

#: fields a fix may not change: what is trained on, for how long, how it is judged, the seed
NOT_A_FIX = (
    "algo", "env_id", "env_kwargs", "seed", "total_timesteps", "total_episodes", "eval_every",
    "eval_episodes", "eval_trigger", "trigger_episodes", "eval_seed", "solved_threshold",
    "solved_length", "keep_best", "keep_best_within", "log_dir",
)  # fmt: skip
#: the training seeds of the fix's checks (public; hidden) and the fresh evaluations' seeds
FIX_SEEDS = (0, (1, 2))
FIX_EVAL_SEED = 5_000
#: the fresh evaluation's bar after the trainer's own evaluation reached SOLVED (see the docstring)
FIX_MIN_SCORE = 250.0


def changed_setting(student) -> tuple[TrainConfig, str]:
    """``(config, the one field it changes)`` of ``student()``, against the patient's config."""
    config = student()
    if not isinstance(config, TrainConfig):
        raise CheckFailed(
            f"fixed_config() must return a TrainConfig, got {type(config).__name__} "
            "(start from patient.config.replace(...))"
        )
    base = doctor.patient_config()
    changed = [
        f.name
        for f in dataclasses.fields(TrainConfig)
        if f.name not in ("seed", "log_dir") and getattr(config, f.name) != getattr(base, f.name)
    ]
    if not changed:
        raise CheckFailed("fixed_config() returns the patient's configuration unchanged")
    if len(changed) > 1:
        raise CheckFailed(f"fixed_config() changes {changed}: change one setting only")
    if changed[0] in NOT_A_FIX:
        raise CheckFailed(
            f"fixed_config() changes {changed[0]}: that is the task, the budget or how the run "
            "is judged, not a training setting"
        )
    return config, changed[0]


def train_fixed(config: TrainConfig, seed: int, eval_seed: int) -> None:
    """Train ``config`` at ``seed`` with the library's PPO; fail unless it solves CartPole."""
    result = train(config.replace(seed=seed, log_dir=None), show_progress=False)
    check_cartpole_run(
        result,
        algorithm="PPO with your fix",
        function="fixed_config",
        seed=seed,
        eval_seed=eval_seed,
        env_id=ENV_ID,
        solved=SOLVED,
        min_score=FIX_MIN_SCORE,
    )


grade_fixed_config = Grader("fixed_config", outcome=True, lab=LAB, hidden_points=2)


@grade_fixed_config.check(points=1, time_limit=120)
def one_setting_changed_and_it_trains_at_seed_0(student):
    config, _ = changed_setting(student)
    train_fixed(config, FIX_SEEDS[0], FIX_EVAL_SEED)
