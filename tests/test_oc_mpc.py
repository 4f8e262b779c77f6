"""Receding-horizon MPC (course_lib.oc.mpc) on the dry-friction cart-pole and the Upkie-like model.

The cart-pole tests replay lecture 10's friction mismatch: the MPC plans with mu = 0.3 and acts on
a cart with mu = 0.2 or 0.4. Its first plan is the model's open-loop optimum, found by the box DDP
from lecture 10's first-order smoothing solution (seed 0). The reference "full re-solve with the
true friction" is the best open-loop optimum of the true model from three starts (that solution,
the nominal optimum, and first-order smoothing run on the true model).
"""

import numpy as np
import pytest

from course_lib.envs.upkie_like import UpkieParams
from course_lib.oc import ddp as D
from course_lib.oc import mpc as M
from course_lib.oc.tasks import cartpole_task, dry_friction_cartpole
from course_lib.smoothing import schedules
from course_lib.smoothing.optimize import smoothed_minimize

MISMATCHED = (0.2, 0.4)  # the real friction coefficients; the model's is 0.3


def first_order_solution(task, seed=0):
    """Lecture 10's first-order smoothing run (section 3) on ``task``: forces ``(T, 1)`` in N."""
    return smoothed_minimize(
        task.batch_loss,
        task.zeros(),
        schedules.geometric(3.0, 0.98, 0.1),
        iterations=120,
        num_samples=1,
        lr=0.3,
        estimator="first_order",
        grad_fn=lambda p: np.stack([task.grad(u) for u in p]),
        rng=seed,
        show_progress=False,
    ).u


@pytest.fixture(scope="module")
def cartpole():
    """The model, its open-loop optimum, and for each real friction: the task, the MPC's run, the
    open-loop replay's cost and the true-friction re-solve."""
    model = dry_friction_cartpole()
    u_smooth = first_order_solution(model)
    nominal = M.best_open_loop(model, [u_smooth])
    controller = M.cartpole_reach_mpc(model, nominal.us)
    out = {"model": model, "nominal": nominal, "controller": controller}
    for mu in MISMATCHED:
        real = cartpole_task(friction_coefficient=mu)
        guesses = [nominal.us, u_smooth, first_order_solution(real)]
        out[mu] = {
            "real": real,
            "run": M.run_cartpole_reach(controller, real),
            "open_loop": real.loss(nominal.us),
            "resolve": M.best_open_loop(real, guesses),
        }
    return out


@pytest.mark.parametrize("mu", MISMATCHED)
def test_mpc_beats_the_open_loop_plan_under_mismatch(cartpole, mu):
    c = cartpole[mu]
    # measured: 0.0079 vs 0.278 (mu 0.2) and 0.0170 vs 0.283 (mu 0.4)
    assert c["run"].cost < 0.1 * c["open_loop"], (c["run"].cost, c["open_loop"])


@pytest.mark.parametrize("mu", MISMATCHED)
def test_mpc_cost_is_within_20_percent_of_the_true_friction_resolve(cartpole, mu):
    c = cartpole[mu]
    ratio = c["run"].cost / c["resolve"].cost
    # the re-solve knows the true friction: the MPC (which does not) cannot beat it by much
    assert 0.98 < ratio < 1.2, (c["run"].cost, c["resolve"].cost)


def test_without_mismatch_the_closed_loop_is_the_open_loop_optimum(cartpole):
    """Planning on the real system itself, each shifted plan is still optimal: the closed loop
    must reproduce the nominal optimum (an off-by-one shift, or a plan not kept, breaks this)."""
    run = M.run_cartpole_reach(cartpole["controller"], cartpole["model"])
    nominal = cartpole["nominal"]
    assert run.cost == pytest.approx(nominal.cost, rel=1e-6)
    np.testing.assert_allclose(run.controls, nominal.us, atol=1e-4)


def test_cartpole_mpc_is_faster_than_real_time(cartpole):
    """One DDP iteration per 20 ms step: measured 7-8 ms of CPU per step (real-time factor 2.5)
    with the machine's two cores shared; the wall-clock factor is printed, not tested (it counts
    the time spent waiting for a core)."""
    for mu in MISMATCHED:
        run = cartpole[mu]["run"]
        print(f"mu {mu}: {run.summary()}")
        assert np.all(run.iterations == 1)
        assert run.cpu_real_time_factor > 1.5, run.summary()


def test_a_cold_start_never_leaves_the_stiction_plateau(cartpole):
    """From zero forces the cart sticks, the exact gradient is zero and DDP stops at once: a
    cold-started MPC leaves the cart at rest (cost 1, the squared 1 m distance), every step."""
    real = cartpole[0.4]["real"]
    cold = M.cartpole_reach_mpc(cartpole["model"], cartpole["nominal"].us, warm_start=False)
    run = M.run_cartpole_reach(cold, real)
    assert np.all(run.states[:, 0] == 0.0)
    assert run.cost == pytest.approx(1.0, abs=1e-3)
    assert cartpole[0.4]["run"].cost < 0.02


def test_the_force_limit_is_never_violated_and_is_reached():
    """A 6 N limit, below the 7.3-7.7 N the optimum uses: every plan of every step and every force
    applied stay within it, and the applied forces reach it (the limit is active)."""
    model = dry_friction_cartpole()
    nominal = M.best_open_loop(model, [first_order_solution(model)], max_force=6.0)
    controller = M.cartpole_reach_mpc(model, nominal.us, max_force=6.0)
    plans = []

    def recording(x):
        result = controller.plan(x)
        plans.append(result.us)
        return result.us[0]

    recording.reset = controller.reset
    run = M.run_cartpole_reach(recording, cartpole_task(friction_coefficient=0.4))
    every = np.concatenate(plans)
    assert len(plans) == 50 and len(every) == 50 * 51 // 2  # the horizon shrank by one a step
    assert np.all(np.abs(every) <= 6.0)
    assert np.max(np.abs(run.controls)) == 6.0


def test_the_shift_keeps_the_plan_tail():
    model = dry_friction_cartpole(horizon=5)
    plan = np.linspace(4.0, 8.0, 5)[:, None]
    shrinking = M.cartpole_reach_mpc(model, plan, max_iterations=3)
    result = shrinking.plan(np.array([0.0, np.pi, 0.0, 0.0]))
    np.testing.assert_array_equal(shrinking.guess(), result.us[1:])
    upkie = M.upkie_balance_mpc(horizon=4)
    result = upkie.plan(np.array([0.1, 0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(upkie.guess(), np.concatenate([result.us[1:], result.us[-1:]]))
    cold = M.upkie_balance_mpc(horizon=4, warm_start=False)
    cold.plan(np.array([0.1, 0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(cold.guess(), np.zeros((4, 1)))


def test_upkie_mpc_recovers_from_a_lean_faster_than_real_time():
    """From 0.1 rad at rest, 1 s: the MPC (10-step plans, the LQR's cost-to-go as terminal
    cost, one iteration per 5 ms step) brings the robot back near upright, with a cost close to
    the open-loop optimum of the whole second (which knows when the second ends)."""
    run = M.run_upkie_recovery(M.upkie_balance_mpc(), pitch0=0.1)
    optimum = D.solve_box_ddp(D.upkie_recovery_problem(0.1), tol=1e-9)
    print(run.summary(), "open-loop optimum", optimum.cost)
    pitch, position = run.states[-1, :2]
    assert abs(pitch) < 0.02 and abs(position) < 0.1, run.states[-1]
    assert np.max(np.abs(run.controls)) <= 0.5
    assert run.cost < 1.1 * optimum.cost, (run.cost, optimum.cost)  # measured: 3.60 vs 3.49
    # Faster than real time in CPU seconds, the claim of lecture 10: 2.1 CPU ms per 5 ms step on
    # a quiet machine, 3.6 ms (factor 1.39) in a CI rehearsal at load 5-6, where the cores' caches
    # are shared (2026-12-24); a margin above 1 would test the machine's load, not the MPC.
    assert run.cpu_real_time_factor > 1.0, run.summary()


def test_upkie_shifted_warm_start_cuts_iterations_against_a_cold_start():
    """Solved to the same tolerance at each step (up to 20 iterations): from the shifted plan
    the DDP needs a third fewer iterations than from zeros (measured 286 vs 428), for the same
    closed loop."""
    warm = M.run_upkie_recovery(M.upkie_balance_mpc(max_iterations=20), pitch0=0.1)
    cold = M.run_upkie_recovery(
        M.upkie_balance_mpc(max_iterations=20, warm_start=False), pitch0=0.1
    )
    assert warm.iterations.sum() < 0.8 * cold.iterations.sum()
    assert warm.cost == pytest.approx(cold.cost, rel=1e-3)


def test_upkie_mpc_under_a_heavier_body():
    """Planning on the URDF's body, acting on one 20% heavier: still upright after 1 s."""
    nominal = UpkieParams.from_urdf()
    heavier = UpkieParams.from_urdf(body_mass=1.2 * nominal.body_mass)
    run = M.run_upkie_recovery(M.upkie_balance_mpc(nominal), pitch0=0.1, real_params=heavier)
    optimum = D.solve_box_ddp(D.upkie_recovery_problem(0.1, params=heavier), tol=1e-9)
    assert abs(run.states[-1, 0]) < 0.02
    assert run.cost < 1.1 * optimum.cost, (run.cost, optimum.cost)


def test_bad_arguments_are_refused():
    model = dry_friction_cartpole(horizon=3)
    with pytest.raises(ValueError, match="initial_plan must be a finite array of shape"):
        M.cartpole_reach_mpc(model, np.zeros((4, 1)))
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        M.upkie_balance_mpc(horizon=0)
    controller = M.cartpole_reach_mpc(model, np.full((3, 1), 5.0))
    with pytest.raises(ValueError, match="state must be a finite array of shape"):
        controller(np.zeros(3))
    for _ in range(3):
        controller(np.array([0.0, np.pi, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shrinking horizon of 3 steps is used up"):
        controller(np.array([0.0, np.pi, 0.0, 0.0]))
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        M.closed_loop(controller, lambda x, u: x, np.zeros(4), 0, lambda x, u: 0.0, 0.02)
    with pytest.raises(ValueError, match="give at least one initial guess"):
        M.best_open_loop(model, [])
