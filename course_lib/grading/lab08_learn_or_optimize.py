"""Public checks of lab 8: a learn-or-optimize study on a variant lecture 10 does not show.

The variant: lecture 10's dry-friction cart-pole (50 steps of 20 ms, cart 0 -> 1 m, pole hanging
at both ends) with **friction coefficient** ``MU = 0.5`` instead of 0.3: a Coulomb force of
``mu (m_c + m_p) g = 5.4 N``, above lecture 10's initial smoothing noise (3 N) and more than half
of PPO's actuator (10 N). Lecture 10 shows ``mu = 0.3`` trained and optimized, and ``mu`` in
``[0.2, 0.4]`` only as a model mismatch for a solution found at 0.3 (and PPO at 0.4 for 15k steps
on top of a residual): no method is run from scratch at 0.5. The best cost found at 0.5 is about
0.023 (first-order smoothing, seeds 0-2, 2026-12-17), so a run *reaches the target* when its cost
is at most ``TARGET = 0.03`` (about 1.3x that, as lecture 10's 0.02 is at 0.3).

Graded (their names in the lab notebook); a *row* is a dict:

- ``run_smoothing(seed, iterations=120) -> row``: first-order randomized smoothing (one perturbed
  exact gradient per iteration, Adam, geometric noise ``max(0.1, sigma0 decay^k)``) from ``u = 0``
  on the variant, with the student's ``sigma0``, ``decay`` and ``lr``, declared in the row:
  ``{"method": "first_order", "seed", "iterations", "sigma0", "decay", "lr", "steps_to_target",
  "best_cost", "final_cost", "seconds"}``;
- ``run_ppo(seed, total_timesteps) -> row``: lecture 10's PPO (``compare.ppo_config``) on the
  variant: ``{"method": "ppo", "seed", "total_timesteps", "steps_to_target", "best_cost",
  "final_cost", "seconds"}``;
- the study's table ``results``: one row of each method for each of the seeds ``SEEDS``, graded
  through ``study()`` (a function of the test cell that returns it).

Entries, as in lecture 10 (:mod:`course_lib.compare.learn_or_optimize`): ``steps_to_target``
counts simulator steps (50 per rollout; first order: the rollouts up to and including the first
iteration ``k`` with ``L(u_k) <= TARGET``; PPO: the training env steps at the first evaluation of
its deterministic policy with cost ``<= TARGET``), ``None`` if never; ``best_cost`` is the lowest
monitored cost (``min_k L(u_k)``; PPO: the best evaluation); ``final_cost`` is the cost of what
the run returns (``L`` of the last controls; PPO: its deterministic policy's episode);
``seconds`` is the run's wall time.

How the checks know that the numbers come from the runs declared
--------------------------------------------------------------------
The grader **re-runs** every declared configuration itself (:func:`rerun_smoothing`,
:func:`rerun_ppo`: the library's optimizer and trainer, with the row's settings, seed and budget)
and compares the deterministic entries: ``steps_to_target`` exactly, ``best_cost`` and
``final_cost`` to ``RTOL = 1e-6``. A table typed by hand, copied from lecture 10 (another
friction: other numbers), or made with another seed, budget or setting than the row declares
does not match. The functions are re-run the same way at a seed and budget the check chooses
(fixed in the public checks, from the grading seed in the hidden ones), so a function that
ignores its arguments or returns numbers it did not measure earns nothing.

Why a correct answer always matches: both runs are seeded and deterministic. Smoothing draws all
its noise from ``default_rng(seed)``; PPO (``course_lib.rl.train``) seeds numpy and torch from the
config's seed and runs on CPU. Measured (2026-12-17): PPO at seeds 0 and 1 (8000 steps) gives
bit-identical costs and evaluation steps in one process and in fresh processes with 1 or 2 torch
threads; the notebook's study (seeds 0-2, PPO at 40,000 steps, smoothing at 120 iterations) and
the grader's re-runs of it agree in every autograding run of the solution; and
``tests/test_lab08_study.py`` checks it in CI (same configuration twice in a process, and in a
fresh one with two threads). The tolerance only absorbs last-bit differences of another CPU
(numpy's SIMD kernels): no sampling is involved, so these checks never reject a correct answer
on a given machine (probability 0, not merely small); the one check that is not exact is the
wall-time plausibility below.

Wall times are not reproducible and are checked only for plausibility: a row's ``seconds`` must
be positive, and within a factor ``WALL_FACTOR = 10`` of the re-run's or within ``WALL_SLACK =
5`` s of it (the slack is for the half-second smoothing runs, which a busy machine can stretch
several-fold). Under autograding both are measured on the same machine minutes apart (the
notebook's table is recomputed when it is graded). Measured with other jobs sharing the two cores
(2026-12-17): PPO at seed 0, 40,000 steps, took 13.8 s of wall time (6.6 s of CPU) in one run
and 4.3 s in another, the largest spread seen (a factor 3.2); a smoothing run takes 0.5-1.1 s,
so its 5 s slack covers a 5-10x stretch. This check is not statistical; it cannot tell a typed plausible time from a
measured one, and does not try to: the costs and steps are what the table is graded on.

Off limits (own-work rule): lecture 10's runners (``compare.run_smoothing``, ``compare.run_ppo``,
``compare._row``) and this module's re-runs. The library's optimizer (``smoothed_minimize``), the
PPO trainer (``course_lib.rl.train``) and configuration (``compare.ppo_config``), the env and
``policy_controls`` are the tools of the study: use them.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from course_lib.grading.checks import CheckFailed, Grader

LAB = "lab08_learn_or_optimize"
MU = 0.5
TARGET = 0.03
SEEDS = (0, 1, 2)
SIGMA_MIN = 0.1  # the schedule's floor, N
MAX_ITERATIONS = 150  # smoothing budget a row may declare
MAX_PPO_STEPS = 50_000  # PPO budget a row may declare (the grader re-runs it: ~8 s of CPU)
RTOL, ATOL = 1e-6, 1e-9
WALL_FACTOR = 10.0
WALL_SLACK = 5.0  # s
OFF_LIMITS = (
    "course_lib.compare.learn_or_optimize.run_smoothing",
    "course_lib.compare.learn_or_optimize.run_ppo",
    "course_lib.compare.learn_or_optimize._row",
    "course_lib.grading.lab08_learn_or_optimize.rerun_smoothing",
    "course_lib.grading.lab08_learn_or_optimize.rerun_ppo",
    "course_lib.grading.lab08_learn_or_optimize._measure_smoothing",
    "course_lib.grading.lab08_learn_or_optimize._measure_ppo",
)
SMOOTHING_KEYS = (
    "method",
    "seed",
    "iterations",
    "sigma0",
    "decay",
    "lr",
    "steps_to_target",
    "best_cost",
    "final_cost",
    "seconds",
)
PPO_KEYS = (
    "method",
    "seed",
    "total_timesteps",
    "steps_to_target",
    "best_cost",
    "final_cost",
    "seconds",
)
MEASURED = ("steps_to_target", "best_cost", "final_cost")


def variant_task():
    """The lab's task: lecture 10's dry-friction cart-pole with ``mu = MU``."""
    from course_lib.oc.tasks import cartpole_task

    return cartpole_task(friction_coefficient=MU)


# ----------------------------------------------------------------------------------------------
# The grader's own runs (cached: each configuration is deterministic, so one run per process)


def _first_hit(costs, steps) -> int | None:
    hit = np.nonzero(np.asarray(costs) <= TARGET)[0]
    return None if len(hit) == 0 else int(np.asarray(steps)[hit[0]])


@functools.lru_cache(maxsize=64)
def _measure_smoothing(seed: int, iterations: int, sigma0: float, decay: float, lr: float):
    from course_lib.smoothing import schedules
    from course_lib.smoothing.optimize import smoothed_minimize

    task = variant_task()
    start = time.perf_counter()
    result = smoothed_minimize(
        task.batch_loss,
        task.zeros(),
        schedules.geometric(sigma0, decay, SIGMA_MIN),
        iterations=iterations,
        num_samples=1,
        lr=lr,
        estimator="first_order",
        grad_fn=task.batch_grad,
        rng=seed,
        show_progress=False,
    )
    return {
        "steps_to_target": _first_hit(result.losses, task.horizon * result.rollouts),
        "best_cost": float(np.min(result.losses)),
        "final_cost": float(task.loss(result.u)),
        "seconds": time.perf_counter() - start,
    }


def rerun_smoothing(row: dict) -> dict:
    """The grader's run of a first-order row's declared settings: its measured entries."""
    return dict(
        _measure_smoothing(
            int(row["seed"]),
            int(row["iterations"]),
            float(row["sigma0"]),
            float(row["decay"]),
            float(row["lr"]),
        )
    )


@functools.lru_cache(maxsize=16)
def _measure_ppo(seed: int, total_timesteps: int):
    from course_lib.compare.learn_or_optimize import ppo_config
    from course_lib.compare.reach_env import policy_controls, register
    from course_lib.rl import train

    task = variant_task()
    config = ppo_config(seed, total_timesteps).replace(env_id=register(), env_kwargs={"task": task})
    result = train(config, show_progress=False)
    evaluations = np.array(result.evaluations)  # (timesteps, seconds, return = -cost)
    return {
        "steps_to_target": _first_hit(-evaluations[:, 2], evaluations[:, 0]),
        "best_cost": float(np.min(-evaluations[:, 2])),
        "final_cost": float(task.loss(policy_controls(result.policy, task))),
        "seconds": float(result.wall_time),
    }


def rerun_ppo(row: dict) -> dict:
    """The grader's run of a PPO row's declared seed and budget: its measured entries."""
    return dict(_measure_ppo(int(row["seed"]), int(row["total_timesteps"])))


# ----------------------------------------------------------------------------------------------
# Checking a row


def _number(row: dict, key: str, what: str, integer: bool = False, optional: bool = False):
    value = row[key]
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise CheckFailed(f"{what}: {key} must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise CheckFailed(f"{what}: {key} must be finite, got {value!r}")
    if integer and float(value) != int(value):
        raise CheckFailed(f"{what}: {key} must be an integer, got {value!r}")
    return int(value) if integer else float(value)


def check_row(row, method: str, what: str) -> dict:
    """The row's layout: a dict with the method's keys, numbers where numbers are due."""
    keys = SMOOTHING_KEYS if method == "first_order" else PPO_KEYS
    if not isinstance(row, dict):
        raise CheckFailed(f"{what}: a row must be a dict, got {type(row).__name__}")
    missing = [k for k in keys if k not in row]
    if missing:
        raise CheckFailed(f"{what}: the row has no {missing} (it needs {list(keys)})")
    if row["method"] != method:
        raise CheckFailed(f"{what}: method must be {method!r}, got {row['method']!r}")
    _number(row, "seed", what, integer=True)
    _number(row, "steps_to_target", what, integer=True, optional=True)
    for key in ("best_cost", "final_cost", "seconds"):
        _number(row, key, what)
    if not _number(row, "seconds", what) > 0:
        raise CheckFailed(
            f"{what}: seconds must be the run's wall time (> 0), got {row['seconds']}"
        )
    if method == "first_order":
        iterations = _number(row, "iterations", what, integer=True)
        if not 1 <= iterations <= MAX_ITERATIONS:
            raise CheckFailed(
                f"{what}: iterations must be in [1, {MAX_ITERATIONS}], got {iterations}"
            )
        sigma0, decay, lr = (_number(row, k, what) for k in ("sigma0", "decay", "lr"))
        if not (sigma0 > 0 and 0 < decay <= 1 and lr > 0):
            raise CheckFailed(
                f"{what}: needs sigma0 > 0, 0 < decay <= 1 and lr > 0, got sigma0 = {sigma0}, "
                f"decay = {decay}, lr = {lr}"
            )
    else:
        steps = _number(row, "total_timesteps", what, integer=True)
        if not 1 <= steps <= MAX_PPO_STEPS:
            raise CheckFailed(
                f"{what}: total_timesteps must be in [1, {MAX_PPO_STEPS:,d}] (the grader re-runs "
                f"it), got {steps}"
            )
    return row


def compare_with_rerun(row: dict, rerun: dict, what: str, wall_time: bool = True) -> None:
    """The row's measured entries against the grader's run of its declared configuration."""
    declared = f"seed {row['seed']}, " + (
        f"{row['iterations']} iterations, sigma0 = {row['sigma0']}, decay = {row['decay']}, "
        f"lr = {row['lr']}"
        if row["method"] == "first_order"
        else f"{row['total_timesteps']:,d} env steps"
    )
    for key in MEASURED:
        got, want = row[key], rerun[key]
        if key == "steps_to_target":
            same = (got is None and want is None) or (
                got is not None and want is not None and int(got) == int(want)
            )
        else:
            same = math.isclose(float(got), want, rel_tol=RTOL, abs_tol=ATOL)
        if not same:
            raise CheckFailed(
                f"{what}: {key} is {got!r}, but the grader's run of what the row declares "
                f"({declared}) gives {want!r}: the numbers must come from that run"
            )
    if wall_time:
        seconds, other = float(row["seconds"]), rerun["seconds"]
        ratio = seconds / max(other, 1e-3)
        if not (1 / WALL_FACTOR <= ratio <= WALL_FACTOR or abs(seconds - other) <= WALL_SLACK):
            raise CheckFailed(
                f"{what}: seconds is {seconds:.3g}, the grader's run took {other:.3g} s (a wall "
                f"time within a factor {WALL_FACTOR:g} or {WALL_SLACK:g} s of it is expected)"
            )


def call_runner(student, method: str, seed: int, budget: int, what: str) -> dict:
    row = check_row(student(seed, budget), method, what)
    budget_key = "iterations" if method == "first_order" else "total_timesteps"
    if int(row["seed"]) != seed or int(row[budget_key]) != budget:
        raise CheckFailed(
            f"{what}: asked for seed {seed} and {budget_key} = {budget}, the row declares seed "
            f"{row['seed']} and {budget_key} = {row[budget_key]}"
        )
    return row


# ----------------------------------------------------------------------------------------------
# run_smoothing

grade_run_smoothing = Grader(
    "run_smoothing", lab=LAB, hidden_points=1, off_limits=OFF_LIMITS, outcome=True
)


@grade_run_smoothing.check(points=1, time_limit=30)
def reports_its_own_run(student):
    """40 iterations at seed 5: the row is what its settings give."""
    row = call_runner(student, "first_order", 5, 40, "run_smoothing(5, 40)")
    compare_with_rerun(row, rerun_smoothing(row), "run_smoothing(5, 40)", wall_time=False)


@grade_run_smoothing.check(points=2, time_limit=60, name="reaches the target on seeds 0, 1 and 2")
def reaches_the_target_on_seeds_0_1_2(student):
    """Your settings: 120 iterations reach the target cost on each seed of the study."""
    for seed in SEEDS:
        what = f"run_smoothing({seed}, 120)"
        row = call_runner(student, "first_order", seed, 120, what)
        compare_with_rerun(row, rerun_smoothing(row), what, wall_time=False)
        if row["steps_to_target"] is None:
            raise CheckFailed(
                f"{what}: with sigma0 = {row['sigma0']}, decay = {row['decay']}, lr = "
                f"{row['lr']} the cost never reaches {TARGET} (best {row['best_cost']:.4f}): "
                "what does a perturbation need to do to move a cart that sticks?"
            )


# ----------------------------------------------------------------------------------------------
# run_ppo

grade_run_ppo = Grader("run_ppo", lab=LAB, hidden_points=1, off_limits=OFF_LIMITS, outcome=True)

PROBE_STEPS = 4000  # five PPO updates: about 1 s


@grade_run_ppo.check(points=1, time_limit=60, name="reports its own run")
def reports_its_own_run_ppo(student):
    """4000 env steps at seed 5: the row is what PPO gives on the variant."""
    what = f"run_ppo(5, {PROBE_STEPS})"
    row = call_runner(student, "ppo", 5, PROBE_STEPS, what)
    compare_with_rerun(row, rerun_ppo(row), what, wall_time=False)


# ----------------------------------------------------------------------------------------------
# the study's table

grade_study_results = Grader("results", lab=LAB, hidden_points=2, outcome=True)


def table_rows(student) -> dict:
    """``{(method, seed): row}`` of the table ``student()`` returns, its layout checked."""
    rows = student()
    if not isinstance(rows, list | tuple):
        raise CheckFailed(f"results must be a list of rows (dicts), got {type(rows).__name__}")
    table = {}
    for i, row in enumerate(rows):
        method = row.get("method") if isinstance(row, dict) else None
        if method not in ("first_order", "ppo"):
            raise CheckFailed(f"row {i}: method must be 'first_order' or 'ppo', got {method!r}")
        check_row(row, method, f"row {i} ({method})")
        key = (method, int(row["seed"]))
        if key in table:
            raise CheckFailed(f"row {i}: two rows for {method}, seed {key[1]}")
        table[key] = row
    wanted = {(m, s) for m in ("first_order", "ppo") for s in SEEDS}
    if set(table) != wanted:
        raise CheckFailed(
            f"results must hold one row per method (first_order, ppo) and seed {list(SEEDS)}: "
            f"missing {sorted(wanted - set(table))}, extra {sorted(set(table) - wanted)}"
        )
    for method, keys in (
        ("first_order", ("iterations", "sigma0", "decay", "lr")),
        ("ppo", ("total_timesteps",)),
    ):
        declared = {tuple(table[(method, s)][k] for k in keys) for s in SEEDS}
        if len(declared) != 1:
            raise CheckFailed(
                f"the {method} rows declare different settings {sorted(declared)}: one study, "
                "one configuration per method, several seeds"
            )
    return table


@grade_study_results.check(points=1, time_limit=120)  # study() may run the study when first called
def one_row_per_method_and_seed(student):
    table_rows(student)


@grade_study_results.check(points=2, time_limit=60)
def smoothing_rows_are_reproduced(student):
    table = table_rows(student)
    for seed in SEEDS:
        row = table[("first_order", seed)]
        compare_with_rerun(row, rerun_smoothing(row), f"first_order, seed {seed}")


@grade_study_results.check(points=1, time_limit=90)
def ppo_row_of_seed_0_is_reproduced(student):
    row = table_rows(student)[("ppo", 0)]
    compare_with_rerun(row, rerun_ppo(row), "ppo, seed 0")
