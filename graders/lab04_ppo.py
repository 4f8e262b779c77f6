"""Lab 4's references and hidden checks (instructor edition only).

The public checks are in :mod:`course_lib.grading.lab04_ppo`.

The doctor's answer key is held as digests (``benchmarks/lab04_doctor_runs.py`` prints them and
says how they are made; ``tests/test_lab04_doctor.py`` checks they agree with it): the grading
sandbox can read this file, and a plain table here would be an answer a submission could look up.
Decoding them is what ``reference_diagnosis`` does, and calling it from a graded function earns 0
(the own-work rule), like calling any reference.

Known limit: a submission that reads this module's digests and hashes the five settings itself
(a few lines, once the scheme is known from this file, which the student edition does not ship)
is not caught by the tracer: it runs no reference. Such code sits in the submitted notebook, in
plain sight of whoever reads it; the digests only stop a submission that looks for a table.
"""

from __future__ import annotations

import hashlib

from course_lib.grading import lab04_ppo as public
from course_lib.grading.checks import (
    CheckFailed,
    assert_close,
    compare_with_reference,
    fresh_rng,
)
from course_lib.grading.lab04_ppo import (
    FIX_EVAL_SEED,
    FIX_SEEDS,
    _check_run,
    _compare_torch,
    _torch_loss,
    changed_setting,
    diagnosis_of,
    lab_config,
    random_advantages,
    random_ppo_batch,
    random_rollout,
    train_fixed,
)
from course_lib.rl import (
    clipped_surrogate_loss,
    doctor,
    gae,
    normalize_advantages,
    train,
    value_loss,
)

# ----------------------------------------------------------------------------------------------
# Reference implementations (the library's)

reference_gae = gae
reference_normalize_advantages = normalize_advantages
reference_clipped_surrogate_loss = clipped_surrogate_loss
reference_value_loss = value_loss


def reference_train_ppo(seed: int):
    """Our CartPole PPO (the benchmark's configuration): the given cell's call, with this
    module's four pieces looked up when it runs (where the route check finds and records them,
    as in a notebook)."""
    return train(
        lab_config(seed),
        advantage_fn=gae,
        normalize_fn=normalize_advantages,
        policy_loss_fn=clipped_surrogate_loss,
        value_loss_fn=value_loss,
        show_progress=False,
    )


DIAGNOSIS_DIGESTS = {
    "A": "1f7493b74820971c",
    "B": "998b491816836011",
    "C": "b571fa25eda5e6fe",
    "D": "7b9149f7a8bd7962",
    "E": "e3c9b703ef037882",
    "F": "c7fee5ee3e7bc6f2",
}
PATIENT_DIGEST = "b788901f6118944a"
#: the value the reference fix gives the patient's broken setting (its working configuration's)
PATIENT_FIX_VALUE = 0.5


def _digest(run: str, setting: str) -> str:
    return hashlib.sha256(f"lab04_ppo doctor:{run}:{setting}".encode()).hexdigest()[:16]


def _decoded(run: str, digest: str) -> str:
    return next(s for s in doctor.SETTINGS if _digest(run, s) == digest)


def reference_diagnosis():
    """The broken setting of each of the doctor's runs."""
    return {run: _decoded(run, d) for run, d in DIAGNOSIS_DIGESTS.items()}


def reference_fixed_config():
    """The patient with its broken setting back at its working value."""
    setting = _decoded("patient", PATIENT_DIGEST)
    return doctor.patient_config().replace(**{setting: PATIENT_FIX_VALUE})


def _reference(loss_fn):
    """``(arrays, extra) -> (loss, gradient)`` of a reference loss."""
    return lambda arrays, extra: _torch_loss(loss_fn, arrays, extra)


grade_gae = public.grade_gae.extend(reference=reference_gae)
grade_normalize_advantages = public.grade_normalize_advantages.extend(
    reference=reference_normalize_advantages
)
grade_clipped_surrogate_loss = public.grade_clipped_surrogate_loss.extend(
    reference=reference_clipped_surrogate_loss
)
grade_value_loss = public.grade_value_loss.extend(reference=reference_value_loss)
grade_train_ppo = public.grade_train_ppo.extend(reference=reference_train_ppo)
grade_diagnosis = public.grade_diagnosis.extend(reference=reference_diagnosis)
grade_fixed_config = public.grade_fixed_config.extend(reference=reference_fixed_config)

# ----------------------------------------------------------------------------------------------
# Hidden checks


@grade_gae.check(points=1, hidden=True)
def random_rollouts_with_truncations(student):
    compare_with_reference(student, reference_gae, random_rollout, trials=10)


@grade_gae.check(points=1, hidden=True)
def lambda_limits(student):
    rng = fresh_rng()
    r, v, nv, term, dones, g, _ = random_rollout(rng)
    td = r + g * (1 - term) * nv - v
    assert_close(student(r, v, nv, term, dones, g, 0.0), td, what="lambda 0 (one-step TD errors)")
    compare_with_reference(
        student, reference_gae, lambda q: (*random_rollout(q)[:6], 1.0), trials=5
    )


@grade_normalize_advantages.check(points=1, hidden=True)
def random_batches_and_flat_input(student):
    compare_with_reference(student, reference_normalize_advantages, random_advantages, trials=10, rtol=1e-6, atol=1e-6)  # fmt: skip
    flat = fresh_rng().normal(3.0, 2.0, size=100)
    assert_close(student(flat), reference_normalize_advantages(flat), what="1-D input", rtol=1e-6, atol=1e-6)  # fmt: skip


@grade_clipped_surrogate_loss.check(points=1, hidden=True)
def other_clip_ranges(student):
    rng = fresh_rng()
    for clip in (0.05, 0.1, 0.3):
        _compare_torch(student, _reference(reference_clipped_surrogate_loss), random_ppo_batch(rng, 300), (clip,), f"300 random samples, clip {clip}")  # fmt: skip


@grade_value_loss.check(points=1, hidden=True)
def random_batches_value(student):
    rng = fresh_rng()
    for size in (1, 50, 500):
        arrays = [rng.normal(0, 10, size=size), rng.normal(0, 10, size=size)]
        _compare_torch(
            student, _reference(reference_value_loss), arrays, (), f"{size} random samples"
        )


@grade_train_ppo.check(points=1, hidden=True, time_limit=120)
def solves_cartpole_seed_1(student):
    _check_run(student, seed=1, eval_seed=2_000)


def _diagnosed(run: str):
    def check(student):
        answer = diagnosis_of(student)[run]
        if _digest(run, answer) != DIAGNOSIS_DIGESTS[run]:
            raise CheckFailed(f"run {run}: {answer} is not the setting broken in this run")

    check.__name__ = f"run_{run}"
    return check


for _run in doctor.BROKEN_RUNS:
    grade_diagnosis.check(points=0.5, hidden=True, name=f"run {_run} diagnosed")(_diagnosed(_run))


def _fixes_the_broken_setting(student):
    _, setting = changed_setting(student)
    if _digest("patient", setting) != PATIENT_DIGEST:
        raise CheckFailed(
            f"your fix changes {setting}, which is not what is broken in the patient "
            "(a change elsewhere may compensate, it does not repair)"
        )


@grade_fixed_config.check(points=1, hidden=True)
def changes_the_broken_setting(student):
    _fixes_the_broken_setting(student)


@grade_fixed_config.check(points=1, hidden=True, time_limit=180)
def the_broken_setting_changed_and_it_trains_at_seeds_1_and_2(student):
    _fixes_the_broken_setting(student)
    config, _ = changed_setting(student)
    for k, seed in enumerate(FIX_SEEDS[1]):
        train_fixed(config, seed, FIX_EVAL_SEED + 1 + k)
