"""Graders that no other route to the outcome fools, and statistics that never fail a correct answer.

Gate d (``test_graders.py``) shows that each mutant loses points; these tests show *why* for the
outcome checks (a swing-up, a descent on the cart-pole, a training run of labs 3 and 4): the
mutants below reach the outcome, and the check still gives them nothing. They also check the variance formulas that calibrate lab 6's
statistical tolerances, and the soundness sweep (:mod:`course_lib.grading.soundness`).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from course_lib.dp import GreedyController, run_on_gym_pendulum
from course_lib.grading import lab02_value_iteration as lab02
from tests.mutants import lab02_value_iteration as lab02_mutants

ROOT = Path(__file__).resolve().parents[1]

# ----------------------------------------------------------------------------------------------
# Lab 2: a swing-up from values that are not value iteration's


OTHER_ROUTES = [
    lab02_mutants.swing_up_values_shifted,
    lab02_mutants.swing_up_discount_squared,
    lab02_mutants.swing_up_few_sweeps,
    lab02_mutants.vi_no_bound_factor,
]


@pytest.mark.parametrize("mutant", OTHER_ROUTES, ids=lambda m: m.__name__)
def test_swing_up_from_wrong_values_earns_nothing(mutant):
    from graders import lab02_value_iteration as instructor

    system = lab02.pendulum_system()
    V, _ = mutant(system.mdp, lab02.SWING_UP_TOL)
    error = float(np.max(np.abs(V - lab02.optimal_pendulum_values(system))))
    assert error > 2 * lab02.SWING_UP_TOL, f"{mutant.__name__} is not wrong enough to matter"
    # the outcome alone: its greedy controller swings the pendulum up and holds it
    run = run_on_gym_pendulum(GreedyController(system, V), steps=200, initial_state=(np.pi, 0.0))
    assert np.max(np.abs(run["states"][-50:, 0])) <= 0.1, "this route no longer swings up"
    results = instructor.grade_swing_up.evaluate(mutant, "all", own_work=False)
    assert sum(r.points for r in results) == 0, [(r.name, r.points) for r in results]
    assert all("V - V*" in r.message for r in results), [r.message for r in results]


def test_swing_up_reference_values_are_within_the_guarantee():
    from graders import lab02_value_iteration as instructor

    system = lab02.pendulum_system()
    V, _ = instructor.reference_value_iteration(system.mdp, lab02.SWING_UP_TOL)
    error = float(np.max(np.abs(V - lab02.optimal_pendulum_values(system))))
    assert error <= lab02.SWING_UP_TOL
    assert lab02._values_error(system, V) == ""


def test_a_signed_stopping_rule_shows_only_on_cost_mdps():
    """Why the value-iteration checks hold cost MDPs: on reward MDPs the mistake is invisible."""
    from course_lib.dp import policy_iteration

    rng = np.random.default_rng(3)
    rewards_only = lab02.slow_state_mdp(rng)
    costs_only = lab02.slow_state_mdp(rng, costs=True)
    for mdp, visible in ((rewards_only, False), (costs_only, True)):
        V, _ = lab02_mutants.vi_signed_change(mdp, 1e-4)
        error = float(np.max(np.abs(V - policy_iteration(mdp).values)))
        assert (error > 1e-4) == visible, (lab02._describe(mdp), error)


# ----------------------------------------------------------------------------------------------
# Lab 6: the variances that calibrate the tolerances, and a descent that takes another route


def _monte_carlo_variance(term, u, sigma, samples=400_000, seed=0):
    """``Var X_j`` of one estimator term ``term(eps) -> (M, d)``, by Monte Carlo."""
    eps = np.random.default_rng(seed).standard_normal((samples, u.size))
    return term(eps).var(axis=0)


def _lab06_inputs(seed):
    from course_lib.grading import lab06_randomized_smoothing as lab06

    rng = np.random.default_rng(seed)
    u, sigma = lab06._random_point(rng)
    H, center = lab06.random_spd(rng, u.size), rng.normal(size=u.size)
    w, b0 = lab06.random_ridge(rng, u, sigma)
    return u, sigma, H, center, w, b0


@pytest.mark.parametrize("seed", range(3))
def test_stated_variances_match_monte_carlo(seed):
    from course_lib.grading import lab06_randomized_smoothing as lab06
    from course_lib.smoothing import closed_form as cf

    u, sigma, H, center, w, b0 = _lab06_inputs(seed)

    def zo(loss):
        return lambda eps: ((loss(u + sigma * eps) - loss(u[None])[0]) / sigma)[:, None] * eps

    cases = {
        "zo quadratic": (
            zo(lab06.quadratic_form(H, center)),
            lab06.zo_quadratic_variance(u, sigma, H, center),
        ),
        "zo step": (zo(cf.step), lab06.zo_step_variance(u, sigma)),
        "zo ridge step": (
            zo(lab06.ridge_step(w, b0)),
            lab06.zo_ridge_step_variance(u, sigma, w, b0),
        ),
        "fo quadratic": (
            lambda eps: lab06._quadratic_grad(center, H)(u + sigma * eps),
            lab06.fo_quadratic_variance(sigma, H),
        ),
        "fo relu": (
            lambda eps: lab06._relu_grad(u + sigma * eps),
            lab06.fo_relu_variance(u, sigma),
        ),
        "fo ridge relu": (
            lambda eps: lab06.ridge_relu_grad(w, b0)(u + sigma * eps),
            lab06.fo_ridge_relu_variance(u, sigma, w, b0),
        ),
    }
    for name, (term, stated) in cases.items():
        measured = _monte_carlo_variance(term, u, sigma, seed=seed + 10)
        np.testing.assert_allclose(measured, stated, rtol=0.04, err_msg=name)


def test_stated_smoothed_gradients_match_monte_carlo():
    from course_lib.grading import lab06_randomized_smoothing as lab06

    u, sigma, _, _, w, b0 = _lab06_inputs(5)
    eps = np.random.default_rng(1).standard_normal((1_000_000, u.size))
    fo = lab06.ridge_relu_grad(w, b0)(u + sigma * eps).mean(axis=0)
    np.testing.assert_allclose(fo, lab06.fo_ridge_relu_gradient(u, sigma, w, b0), atol=3e-3)
    # the ridge step's smoothed value is Phi(t / s); its gradient by a finite difference
    z = lambda v: lab06.ridge_slope(v, sigma, w, b0)[0]  # noqa: E731
    from scipy.special import ndtr

    h = 1e-6
    numeric = [(ndtr(z(u + h * e)) - ndtr(z(u - h * e))) / (2 * h) for e in np.eye(u.size)]
    np.testing.assert_allclose(numeric, lab06.zo_ridge_step_gradient(u, sigma, w, b0), rtol=1e-5)


def test_reference_estimators_pass_many_varied_gradings():
    """A short soundness sweep (the long one is reported to RESULTS.md): no false rejection."""
    from course_lib.grading.soundness import rejection_rate
    from graders import lab06_randomized_smoothing as instructor

    for grader, reference in (
        (instructor.grade_zero_order_gradient, instructor.reference_zero_order_gradient),
        (instructor.grade_first_order_gradient, instructor.reference_first_order_gradient),
    ):
        report = rejection_rate(grader, reference, 30)
        assert report.full_marks == 30, report.format()


def test_soundness_sweep_varies_the_public_inputs():
    from course_lib.grading.soundness import rejection_rate
    from graders import lab06_randomized_smoothing as instructor
    from tests.mutants import lab06_randomized_smoothing as mutants

    # on fixed public inputs a public check is one sample; varied, the sweep sees many
    seen = set()

    def spy(loss_fn, u, sigma, num_samples, rng):
        seen.add(tuple(np.round(u, 6)))
        return mutants.zo_sign_flipped(loss_fn, u, sigma, num_samples, rng)

    grader = instructor.grade_zero_order_gradient
    report = rejection_rate(grader, spy, 5, "public", checks=["unbiased on a quadratic"])
    assert len(seen) == 5 and report.full_marks == 0
    assert (
        report.checks[0].rejections == 5 and "standard deviations" in report.checks[0].first_message
    )
    seen.clear()
    rejection_rate(grader, spy, 3, "public", checks=["unbiased on a quadratic"], vary_public=False)
    assert len(seen) == 1


# (a rate hard-coded to the cart-pole's 0.3 is right on the cart-pole: the hidden check catches it)
DESCENT_ROUTES = ["descent_reseeds_noise", "descent_recreates_optimizer", "descent_no_schedule",
                  "descent_random_search"]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("name", DESCENT_ROUTES)
def test_descent_by_another_route_earns_nothing(name):
    """Each of these cuts the cart-pole's loss 5x, the outcome alone; its route fails the check."""
    from course_lib.grading import lab06_randomized_smoothing as lab06
    from course_lib.grading.checks import CheckFailed
    from graders import lab06_randomized_smoothing as instructor
    from tests.mutants import lab06_randomized_smoothing as mutants

    mutant = getattr(mutants, name)
    task, u, losses, record = lab06._run_cartpole(mutant, seed=3)
    assert task.loss(u.reshape(task.shape)) <= task.loss(task.zeros()) / 5, "no outcome"
    settings = lab06.CARTPOLE_SETTINGS
    with pytest.raises(CheckFailed):
        lab06.check_descent_route(record, np.zeros(task.dim), u, losses, settings, "cart-pole")
    # the reference's run passes the same route check
    _, u, losses, record = lab06._run_cartpole(instructor.reference_smoothed_descent, seed=3)
    lab06.check_descent_route(record, np.zeros(task.dim), u, losses, settings, "cart-pole")


def test_descent_route_accepts_a_different_order_of_calls():
    """A correct descent that computes the estimate before recording the loss, and draws its
    noise transposed, passes the route check (the check replays, it does not copy one layout)."""
    from course_lib.grading import lab06_randomized_smoothing as lab06
    from course_lib.oc.optimize import Adam
    from course_lib.smoothing import closed_form as cf

    def other_layout(loss_fn, u0, sigma0, decay, lr, iterations, num_samples, seed):
        rng = np.random.default_rng(seed)
        opt, u, losses = Adam(lr), np.array(u0, float), []
        for k in range(iterations):
            sigma = max(0.1, sigma0 * decay**k)
            eps = rng.standard_normal((u.size, num_samples)).T
            values = loss_fn(u + sigma * eps)
            base = loss_fn(u.reshape(1, -1))[0]
            grad = np.mean((values - base)[:, None] * eps, axis=0) / sigma
            losses.append(float(loss_fn(u[None])[0]))
            u = opt.step(u, grad)
        return u, np.array(losses)

    center = np.array([0.5, -1.0, 0.3])
    settings = dict(sigma0=0.5, decay=0.97, lr=0.05, iterations=120, num_samples=10)
    u, losses, record = lab06.run_descent(
        other_layout, lambda p: cf.quadratic(p, center), np.zeros(3), settings, 4
    )
    lab06.check_descent_route(record, np.zeros(3), u, losses, settings, "quadratic")


def test_a_hard_coded_rate_fails_the_hidden_descent_check(monkeypatch):
    from graders import lab06_randomized_smoothing as instructor
    from tests.mutants import lab06_randomized_smoothing as mutants

    monkeypatch.setenv("COURSE_GRADING_SEED", "11")
    grader = instructor.grade_smoothed_descent
    results = grader.evaluate(mutants.descent_hard_coded_rate, "hidden", own_work=False)
    assert sum(r.points for r in results) == 0
    assert "Adam(lr=" in results[0].message or "minimizer" in results[0].message


# ----------------------------------------------------------------------------------------------
# Lab 4: a policy that solves CartPole, trained by another route than the given cell's (lab 3's
# students write their own loop: its routes are tested below)

# mutant -> what the route check says (the step of course_lib.grading.training that rejects it)
TRAINING_ROUTES = {
    "seed_always_zero": "asked for seed",  # at seed 0 only the probe can tell
    "seed_fixed_other": "seed 3 (the lab's: 0)",
    "hand_written_pieces": "never called your",
    "outputs_unused": "replayed, the trainer's call",
    "other_algorithm": "never called your",
    "tuned_hyperparameters": "another configuration than the lab's",
    "bigger_budget": "another configuration than the lab's",
    "best_of_three_seeds": "another configuration than the lab's: seed",
}
TRAINING_LABS = ("lab04_ppo",)


def _training_lab(lab):
    import importlib

    public = importlib.import_module(f"course_lib.grading.{lab}")
    mutants = importlib.import_module(f"tests.mutants.{lab}")
    outcome = dict(algorithm=lab, function=public.ROUTE.function, env_id=public.ENV_ID,
                   solved=public.SOLVED, min_score=getattr(public, "MIN_FRESH_SCORE", 450.0))  # fmt: skip
    return public, mutants, outcome


def test_every_training_route_mutant_is_tested():
    for lab in TRAINING_LABS:
        _, mutants, _ = _training_lab(lab)
        assert sorted(m.__name__ for m in mutants.ROUTES) == sorted(TRAINING_ROUTES), lab


@pytest.mark.slow
@pytest.mark.parametrize("lab", TRAINING_LABS)
@pytest.mark.parametrize("name", sorted(TRAINING_ROUTES))
def test_training_by_another_route_earns_nothing(lab, name):
    """Each of these solves CartPole at the public check's seed, the outcome alone; its route
    fails the check (and the public check gives it 0 points)."""
    from course_lib.grading import training
    from course_lib.grading.checks import CheckFailed

    public, mutants, outcome = _training_lab(lab)
    mutant = getattr(mutants, name)
    run = training.record_run(mutant, public.ROUTE, 0)
    training.check_cartpole_run(run.result, seed=0, eval_seed=1_000, **outcome)
    with pytest.raises(CheckFailed, match=re.escape(TRAINING_ROUTES[name])):
        training.check_training_route(mutant, public.ROUTE, run, probe_seed=12_345)
    grader = getattr(public, f"grade_{public.ROUTE.function}")
    assert sum(r.points for r in grader.evaluate(mutant, "public", own_work=False)) == 0


@pytest.mark.slow
@pytest.mark.parametrize("lab", TRAINING_LABS)
def test_training_route_accepts_the_reference_and_its_replay_is_exact(lab, monkeypatch):
    """The reference's run is replayed bit for bit (no tolerance), at the checks' seeds and at a
    probe seed: the route check cannot reject a correct run by its tolerance."""
    import importlib

    from course_lib.grading import training

    public, _, _ = _training_lab(lab)
    instructor = importlib.import_module(f"graders.{lab}")
    reference = getattr(instructor, f"reference_{public.ROUTE.function}")
    monkeypatch.setattr(training, "REPLAY_RTOL", 0.0)
    monkeypatch.setattr(training, "REPLAY_ATOL", 0.0)
    for seed in (0, 1):
        run = training.record_run(reference, public.ROUTE, seed)
        assert run.truncated and run.iterations > public.ROUTE.replayed_iterations
        assert len({c.iteration for c in run.calls}) == public.ROUTE.replayed_iterations + 1
        training.check_training_route(reference, public.ROUTE, run, probe_seed=98_765 + seed)


@pytest.mark.slow
@pytest.mark.parametrize("lab", TRAINING_LABS)
def test_the_solution_as_a_notebook_keeps_full_marks(lab):
    """The solution's cells in one namespace, as a notebook runs them, graded with the own-work
    rule on: the route check finds the student's functions where the given cell does."""
    import importlib

    from course_lib.viz.progress import progress
    from tests.mutants import notebook_function

    public, _, _ = _training_lab(lab)
    solution = notebook_function(lab, public.ROUTE.function, "solution", "The solution's cells.")
    # The notebook's run cell trains before the check does: its progress bar starts tqdm's
    # monitor thread outside the graded call (a thread started inside it is a blind spot).
    progress(total=1, disable=True).close()
    grader = getattr(importlib.import_module(f"graders.{lab}"), f"grade_{public.ROUTE.function}")
    results = grader.evaluate(solution, "all")
    assert all(r.passed for r in results), [(r.name, r.message) for r in results]


@pytest.mark.slow
def test_a_training_function_that_swallows_the_probes_stop_fails():
    """A rebound train that catches everything (the probe's stop included) and returns something
    else: the probe says so instead of replaying a run that did not end where it was stopped."""
    from course_lib.grading import lab04_ppo as lab04
    from course_lib.grading import training
    from course_lib.grading.checks import CheckFailed
    from tests.mutants import lab04_ppo as mutants

    swallowing = mutants._notebook(
        "swallows_interruptions",
        "Returns None when the run is interrupted.",
        body="""
        try:
            return _train(config, **pieces)
        except BaseException:
            return None
        """,
    )
    run = training.record_run(swallowing, lab04.ROUTE, 0)
    with pytest.raises(CheckFailed, match="went on after the check stopped its run"):
        training.check_training_route(swallowing, lab04.ROUTE, run, probe_seed=5)


def test_a_training_function_found_without_its_pieces_fails_clearly():
    """A training function whose module has no gae (nor the other pieces): a message, not a crash."""
    from course_lib.grading import lab04_ppo as lab04
    from course_lib.grading import training
    from course_lib.grading.checks import CheckFailed
    from course_lib.rl import train

    # this test module defines none of lab 4's pieces
    def train_ppo(seed):
        return train(lab04.lab_config(seed).replace(total_timesteps=2_000), show_progress=False)

    run = training.record_run(train_ppo, lab04.ROUTE, 0)
    assert run.missing == ["gae", "normalize_advantages", "clipped_surrogate_loss", "value_loss"]
    with pytest.raises(CheckFailed, match="no such function there"):
        training.check_training_route(train_ppo, lab04.ROUTE, run, probe_seed=5)


# ----------------------------------------------------------------------------------------------
# Lab 3: the student's own REINFORCE loop


def _lab03_loop_routes():
    from tests.mutants import lab03_reinforce as mutants

    return [(m.__name__, m, message) for m, message in mutants.LOOP_ROUTES.items()]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "mutant", "message"), _lab03_loop_routes(), ids=[r[0] for r in _lab03_loop_routes()]
)
def test_lab03_loop_by_another_route_earns_nothing(name, mutant, message):
    """Each of lab 3's route mutants is rejected by the route check, for its own reason (most of
    them would solve CartPole)."""
    from course_lib.grading import lab03_reinforce as lab03
    from course_lib.grading.checks import CheckFailed

    with pytest.raises(CheckFailed, match=re.escape(message)):
        lab03.check_loop(mutant, lab03.ENV_ID, seed=0, eval_seed=1_000, probe_seed=12_345)


@pytest.mark.slow
def test_lab03_loop_route_accepts_the_reference_and_its_replay_is_exact(monkeypatch):
    """The reference loop is replayed bit for bit (no tolerance) on both tasks, at the checks'
    seeds and a probe seed; its policy is the one it trained."""
    from course_lib.grading import lab03_reinforce as lab03
    from course_lib.grading import training
    from graders import lab03_reinforce as instructor

    monkeypatch.setattr(training, "REPLAY_RTOL", 0.0)
    monkeypatch.setattr(training, "REPLAY_ATOL", 0.0)
    for env_id in lab03.TASKS:
        for seed in (0, 1):
            lab03.check_loop(
                instructor.reference_train_reinforce, env_id, seed, 2_000, probe_seed=98_765 + seed
            )


def test_lab03_loop_without_an_update_fails_clearly():
    """A loop whose module defines no reinforce_update: a message, not a crash."""
    from course_lib.grading import lab03_reinforce as lab03
    from course_lib.grading.checks import CheckFailed

    def train_reinforce(env_id, seed):  # this test module defines no reinforce_update
        return None

    with pytest.raises(CheckFailed, match="no such function there"):
        lab03.check_loop(train_reinforce, lab03.ENV_ID, 0, 1_000, probe_seed=5)


@pytest.mark.slow
def test_lab03_solution_as_a_notebook_keeps_full_marks():
    """The solution's cells in one namespace, graded with the own-work rule on: the update finds
    the student's log-likelihoods and the loop's route its update where a notebook has them."""
    from graders import lab03_reinforce as instructor
    from tests.mutants import notebook_function

    for function in ("reinforce_update", "train_reinforce"):
        solution = notebook_function(
            "lab03_reinforce", "train_reinforce", "solution", "The solution's cells."
        )
        if function == "reinforce_update":
            solution = solution.__globals__["reinforce_update"]
        grader = getattr(instructor, f"grade_{function}")
        results = grader.evaluate(solution, "all")
        assert all(r.passed for r in results), [(r.name, r.message) for r in results]


def test_bench_graders_sweeps_every_grader_and_mutant_of_a_lab():
    """``course bench graders``' sweep: one row per reference and mutant, the reference at full
    marks, no mutant at full marks (a short sweep: 3 gradings of a reference, 2 of a mutant)."""
    from benchmarks import bench_graders

    rows = bench_graders.sweep("lab02_value_iteration", 3, 2)
    graders = {r["grader"] for r in rows}
    assert graders == {"bellman_backup", "value_iteration", "greedy_policy"}, graders
    expected_mutants = sum(
        len(v) for k, v in lab02_mutants.MUTANTS.items() if k != "grade_swing_up"
    )
    assert sum(r["kind"] == "mutant" for r in rows) == expected_mutants
    for r in rows:
        if r["kind"] == "reference":
            assert r["full_marks"] == r["gradings"] == 3, r
        else:
            assert r["full_marks"] == 0 and r["gradings"] == 2, r
    table = bench_graders.format_table(
        {"rows": rows, "left_out": bench_graders.LEFT_OUT, "labs": ["lab02_value_iteration"]}
    )
    assert table.count("\n| lab02 |") == len(rows)


def test_bench_graders_sweeps_every_lab_and_names_what_it_leaves_out():
    """Every lab is swept by default; an unknown lab is refused by name; the graders too costly
    to sweep are left out by name, and only those, but for the ones swept on their sampling
    checks alone (checks that exist)."""
    from benchmarks import bench_graders

    assert set(bench_graders.LABS) == {p.name for p in (ROOT / "solutions").iterdir() if p.is_dir()}
    with pytest.raises(ValueError, match="lab99"):
        bench_graders.run(quick=True, labs=("lab99_nothing",))
    swept = {n for lab in bench_graders.LABS for n in bench_graders._graders(lab)}
    assert swept & set(bench_graders.LEFT_OUT) == set(bench_graders.SAMPLED_CHECKS)
    lab07 = bench_graders._graders("lab07_trajectory_optimization")
    grader, checks = lab07["grade_lm_step"]
    assert set(checks) < {c.name for c in grader.checks}
    assert {"grade_discounted_return", "grade_gae", "grade_tip_reward"} <= swept
