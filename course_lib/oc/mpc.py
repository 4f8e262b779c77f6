"""Receding-horizon model-predictive control (MPC): re-plan at every control step.

At each control step ``t`` the controller measures the real system's state ``x_t`` (shape
``(n,)``), solves a trajectory optimization problem *on its model* from ``x_t``, applies the first
control of the plan, and keeps the rest of the plan, shifted by one step, as the next solve's
initial guess (the *warm start*):

    plan_t = argmin_u J_model(x_t, u)     from   guess_t = (plan_{t-1}[1], ..., plan_{t-1}[H-1], tail)
    u_t = plan_t[0]                        x_{t+1} = f_real(x_t, u_t)

Two ways to choose the plan's length:

- **shrinking** horizon (a task with a fixed final time, the cart-pole reach of lectures 9-10):
  the plan at step ``t`` covers the ``T - t`` steps left, its terminal cost is the task's, and the
  shifted plan needs no tail;
- **receding** horizon (a task without an end, balancing): every plan has ``H`` steps, the
  shifted plan is completed by repeating its last control, and the terminal cost should stand for
  the cost-to-go beyond ``H`` steps (:func:`upkie_balance_mpc` uses the LQR's ``x'Px``: the
  infinite-horizon cost of the linearization, lecture 2's value function in the MPC).

**The optimizer.** The box-constrained DDP of :mod:`.ddp`, on both systems, because (1) it keeps
the control limits exactly (the forward pass clips every control: the box is never violated, at
any iteration, which is what a controller sending commands to motors needs), (2) its cost per
iteration is linear in the horizon, and (3) one iteration from a warm start is a Newton-like step
on the whole plan: :func:`cartpole_reach_mpc` takes *one* iteration per control step (the
"real-time iteration" idea of Diehl et al., 2005); more iterations per step barely change the
closed-loop cost (``course bench mpc``, ``benchmarks/RESULTS.md``). On the dry-friction cart-pole
it runs on the non-smooth model itself, with the simulator's exact (stiction-projected)
Jacobians: the warm start keeps the cart sliding, where those Jacobians are informative. Lecture 9's obstacle is the *cold* start:
from zero forces the cart sticks, every control's gradient is exactly zero, and the DDP stops at
once with the cart at rest (cost 1, ``tests/test_oc_mpc.py``); the first plan therefore comes
from outside (lecture 10's first-order smoothing, handed in as ``initial_plan``). Not the
others: the Gauss-Newton of :mod:`.gauss_newton` has no control limits, and first-order smoothing
(lecture 10's re-optimization, 30 noisy iterations per re-solve) needs many iterations where DDP
from the shifted plan needs one.

**Timing.** :func:`closed_loop` times each control step's planning (building the problem and
solving it) by the wall clock and by the thread's CPU time, and reports the real-time factor
``control period / mean compute per step`` (above 1: faster than real time). On a machine shared
with other jobs the wall clock also counts the time the process waited for a core; the CPU time
does not, and is what a dedicated controller would spend.

Units: the cart-pole's state ``(x [m], theta [rad], x_dot [m/s], theta_dot [rad/s])``, force in N,
control period 20 ms; the Upkie-like model's ``[pitch (rad), position (m), pitch rate (rad/s),
velocity (m/s)]``, ground-velocity command in m/s, control period 5 ms.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from course_lib.envs.upkie_like import UpkieParams
from course_lib.oc import ddp as D
from course_lib.oc.lqr import lqr, upkie_linearization
from course_lib.oc.tasks import TrajectoryTask

__all__ = [
    "ClosedLoopResult",
    "RecedingHorizonMPC",
    "best_open_loop",
    "cartpole_reach_mpc",
    "closed_loop",
    "run_cartpole_reach",
    "run_upkie_recovery",
    "upkie_balance_mpc",
    "upkie_lqr_recovery",
]


class RecedingHorizonMPC:
    """Re-plan at every control step with the box DDP, warm-started from the shifted plan.

    Args:
        step: the *model's* dynamics, ``step(x (n,), u (m,)) -> (n,)``.
        derivatives: ``derivatives(xs (H, n), us (H, m)) -> (A (H, n, n), B (H, n, m))``.
        cost: the :class:`~course_lib.oc.ddp.QuadraticCost` of one plan (its terminal weight
            applies at the plan's last state).
        lower, upper: ``(m,)`` control bounds.
        horizon: ``H``, steps per plan; with ``shrinking``, the steps to the final time ``T``.
        control_period: s, the time between two control steps (the real-time budget of a step).
        shrinking: fixed final time: the plan at step ``t`` has ``H - t`` steps, and the
            controller refuses a step at ``t >= H``.
        max_iterations: DDP iterations (backward passes) per control step.
        tol: DDP's stopping tolerance (relative predicted decrease).
        warm_start: True: start each solve from the previous plan shifted by one step (its last
            control repeated in the receding case); False (a *cold* start): from ``cold_plan``
            at every step.
        initial_plan: ``(H, m)`` guess for the first solve after each :meth:`reset` (default
            zeros), clipped into the box.
        cold_plan: ``(H, m)`` guess of every cold-started solve (default zeros), clipped into the
            box; in the shrinking case, step ``t`` starts from its last ``H - t`` rows.

    Attributes:
        t: the number of control steps planned since :meth:`reset`.
        last: the :class:`~course_lib.oc.ddp.DDPResult` of the last solve (None before one).
    """

    def __init__(
        self,
        step: D.StepFn,
        derivatives: D.DerivativesFn,
        cost: D.QuadraticCost,
        lower,
        upper,
        horizon: int,
        control_period: float,
        *,
        shrinking: bool = False,
        max_iterations: int = 1,
        tol: float = 1e-6,
        warm_start: bool = True,
        initial_plan=None,
        cold_plan=None,
    ):
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(
                f"RecedingHorizonMPC: horizon must be a positive integer, got {horizon}"
            )
        if not control_period > 0:
            raise ValueError(
                f"RecedingHorizonMPC: control_period must be positive (s), got {control_period}"
            )
        if int(max_iterations) != max_iterations or max_iterations < 1 or not tol > 0:
            raise ValueError(
                f"RecedingHorizonMPC: need an integer max_iterations >= 1 and tol > 0, got "
                f"{max_iterations}, {tol}"
            )
        self.step, self.derivatives, self.cost = step, derivatives, cost
        m = cost.u_ref.size
        self.lower = np.broadcast_to(np.asarray(lower, dtype=float), (m,)).copy()
        self.upper = np.broadcast_to(np.asarray(upper, dtype=float), (m,)).copy()
        if np.any(np.isnan(self.lower)) or np.any(np.isnan(self.upper)):
            raise ValueError("RecedingHorizonMPC: control bounds must not be NaN")
        if np.any(self.lower > self.upper):
            raise ValueError(
                f"RecedingHorizonMPC: need lower <= upper, got {self.lower} and {self.upper}"
            )
        self.horizon, self.control_period = int(horizon), float(control_period)
        self.shrinking, self.warm_start = bool(shrinking), bool(warm_start)
        self.max_iterations, self.tol = int(max_iterations), float(tol)
        self.cold_plan = self._as_plan(cold_plan, "cold_plan")
        self.initial_plan = self._as_plan(initial_plan, "initial_plan")
        self.reset()

    @property
    def state_dim(self) -> int:
        """``n``."""
        return self.cost.x_ref.size

    @property
    def control_dim(self) -> int:
        """``m``."""
        return self.cost.u_ref.size

    def _as_plan(self, plan, name: str) -> np.ndarray:
        shape = (self.horizon, self.control_dim)
        if plan is None:
            return np.clip(np.zeros(shape), self.lower, self.upper)
        plan = np.asarray(plan, dtype=float)
        if plan.shape != shape or not np.all(np.isfinite(plan)):
            raise ValueError(
                f"RecedingHorizonMPC: {name} must be a finite array of shape {shape}, got "
                f"{plan.shape}"
            )
        return np.clip(plan, self.lower, self.upper)

    def reset(self, initial_plan=None) -> None:
        """Start again at ``t = 0`` from ``initial_plan`` (``(H, m)``; default: the one given
        to the constructor)."""
        if initial_plan is None:
            self._plan = self.initial_plan.copy()
        else:
            self._plan = self._as_plan(initial_plan, "initial_plan")
        self.t, self.last = 0, None

    def steps_left(self) -> int:
        """The length of the next plan: ``H - t`` (shrinking) or ``H``."""
        return self.horizon - self.t if self.shrinking else self.horizon

    def guess(self) -> np.ndarray:
        """The next solve's initial controls, ``(steps_left(), m)``: the shifted previous plan
        (warm start) or the cold plan."""
        if self.warm_start:
            return self._plan
        return self.cold_plan[self.t :] if self.shrinking else self.cold_plan

    def plan(self, x) -> D.DDPResult:
        """Solve from the measured state ``x`` (``(n,)``) and keep the shifted plan.

        Returns the :class:`~course_lib.oc.ddp.DDPResult`; ``result.us[0]`` is the control to
        apply now (within the bounds).
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (self.state_dim,) or not np.all(np.isfinite(x)):
            raise ValueError(
                f"RecedingHorizonMPC: the state must be a finite array of shape "
                f"({self.state_dim},), got {x.shape}"
            )
        if self.steps_left() < 1:
            raise ValueError(
                f"RecedingHorizonMPC: the shrinking horizon of {self.horizon} steps is used up "
                "(reset() to start again)"
            )
        problem = D.BoxDDPProblem(
            x0=x,
            horizon=self.steps_left(),
            step=self.step,
            derivatives=self.derivatives,
            cost=self.cost,
            lower=self.lower,
            upper=self.upper,
        )
        result = D.solve_box_ddp(
            problem, self.guess(), max_iterations=self.max_iterations, tol=self.tol
        )
        shifted = result.us[1:]
        if not self.shrinking:
            shifted = np.concatenate([shifted, result.us[-1:]])
        self._plan, self.last = shifted, result
        self.t += 1
        return result

    def __call__(self, x) -> np.ndarray:
        """The control ``(m,)`` to apply at the measured state ``x`` (re-plans)."""
        return self.plan(x).us[0].copy()


# --- the closed loop -------------------------------------------------------------------------


@dataclass
class ClosedLoopResult:
    """A run of a controller on the real system.

    Attributes:
        states: ``(N + 1, n)`` the real system's states; controls: ``(N, m)`` the controls applied.
        cost: the closed-loop cost of the run on the real system (the ``cost`` given to
            :func:`closed_loop`).
        iterations: ``(N,)`` DDP iterations of each control step's solve.
        wall_seconds, cpu_seconds: ``(N,)`` each control step's planning time, by the wall
            clock and by the thread's CPU time (s).
        control_period: s.
    """

    states: np.ndarray
    controls: np.ndarray
    cost: float
    iterations: np.ndarray
    wall_seconds: np.ndarray
    cpu_seconds: np.ndarray
    control_period: float

    @property
    def real_time_factor(self) -> float:
        """``control period / mean wall-clock compute per step`` (> 1: faster than real time)."""
        return self.control_period / float(np.mean(self.wall_seconds))

    @property
    def cpu_real_time_factor(self) -> float:
        """``control period / mean CPU time per step``: the same, without the time spent waiting
        for a core on a shared machine."""
        return self.control_period / float(np.mean(self.cpu_seconds))

    @property
    def late_steps(self) -> int:
        """How many steps' wall-clock compute exceeded the control period."""
        return int(np.sum(self.wall_seconds > self.control_period))

    def summary(self) -> dict:
        """Plain numbers (JSON-ready): cost, iterations, compute per step (ms), real-time factors."""
        return {
            "cost": float(self.cost),
            "steps": int(len(self.controls)),
            "iterations": int(np.sum(self.iterations)),
            "control_period_ms": 1e3 * self.control_period,
            "wall_ms_mean": 1e3 * float(np.mean(self.wall_seconds)),
            "wall_ms_max": 1e3 * float(np.max(self.wall_seconds)),
            "cpu_ms_mean": 1e3 * float(np.mean(self.cpu_seconds)),
            "cpu_ms_max": 1e3 * float(np.max(self.cpu_seconds)),
            "real_time_factor": self.real_time_factor,
            "cpu_real_time_factor": self.cpu_real_time_factor,
            "late_steps": self.late_steps,
            "max_abs_control": float(np.max(np.abs(self.controls))),
        }


def closed_loop(
    controller: Callable[[np.ndarray], np.ndarray],
    real_step: D.StepFn,
    x0,
    steps: int,
    cost: Callable[[np.ndarray, np.ndarray], float],
    control_period: float,
) -> ClosedLoopResult:
    """Run ``controller`` (``x (n,) -> u (m,)``) on the real system for ``steps`` control steps.

    Args:
        real_step: the real system, ``real_step(x (n,), u (m,)) -> (n,)``.
        x0: ``(n,)`` the real initial state.
        cost: ``cost(states (N + 1, n), controls (N, m)) -> float``, the closed-loop cost.
        control_period: s.

    Each call of ``controller`` is timed (wall clock and thread CPU time); the real system's
    step is not. A :class:`RecedingHorizonMPC`'s DDP iterations are recorded (0 for another
    controller).
    """
    if int(steps) != steps or steps < 1:
        raise ValueError(f"closed_loop: steps must be a positive integer, got {steps}")
    x = np.asarray(x0, dtype=float).copy()
    states, controls, iterations, wall, cpu = [x], [], [], [], []
    for _ in range(int(steps)):
        w0, c0 = time.perf_counter(), time.thread_time()
        u = np.asarray(controller(x), dtype=float)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
        last = getattr(controller, "last", None)
        iterations.append(last.iterations if last is not None else 0)
        x = np.asarray(real_step(x, u), dtype=float)
        states.append(x)
        controls.append(u)
    states, controls = np.array(states), np.array(controls)
    return ClosedLoopResult(
        states=states,
        controls=controls,
        cost=float(cost(states, controls)),
        iterations=np.array(iterations),
        wall_seconds=np.array(wall),
        cpu_seconds=np.array(cpu),
        control_period=float(control_period),
    )


# --- the dry-friction cart-pole reach (lectures 9-10) ----------------------------------------


def cartpole_reach_mpc(
    model: TrajectoryTask,
    initial_plan,
    *,
    max_force: float = 10.0,
    max_iterations: int = 1,
    tol: float = 1e-6,
    warm_start: bool = True,
    cold_plan=None,
) -> RecedingHorizonMPC:
    """A shrinking-horizon MPC of the cart-pole reach, planning on ``model`` (e.g.
    :func:`~course_lib.oc.tasks.dry_friction_cartpole`, mu = 0.3).

    Each plan minimizes the task's own loss over the steps left, ``||q_T - q_target||^2 +
    alpha sum_t ||u_t||^2`` (:func:`~course_lib.oc.ddp.cartpole_swing_up_problem`, whose cost is
    the task's), with ``|u| <= max_force`` N (10 N: the reach env's force range).

    Args:
        model: the planning model's task (its horizon ``T`` and 20 ms period are the loop's).
        initial_plan: ``(T, m)`` forces (N) for the first solve, e.g. the model's open-loop
            optimum: from zero forces the cart sticks and the DDP cannot start (module docstring).
        max_iterations, tol, warm_start, cold_plan: as for :class:`RecedingHorizonMPC`.
    """
    problem = D.cartpole_swing_up_problem(model, max_force)
    return RecedingHorizonMPC(
        problem.step,
        problem.derivatives,
        problem.cost,
        problem.lower,
        problem.upper,
        model.horizon,
        model.sim.dt,
        shrinking=True,
        max_iterations=max_iterations,
        tol=tol,
        warm_start=warm_start,
        initial_plan=initial_plan,
        cold_plan=cold_plan,
    )


def run_cartpole_reach(controller, real: TrajectoryTask) -> ClosedLoopResult:
    """``controller`` (e.g. :func:`cartpole_reach_mpc`) on the real system ``real`` (the same
    task with, e.g., another friction) for its ``T`` steps; ``cost`` is ``real.loss`` of the
    forces applied, the lecture's ``L_T``."""
    if hasattr(controller, "reset"):
        controller.reset()
    step, _ = D.simulator_functions(real.sim)
    return closed_loop(
        controller,
        step,
        np.concatenate([real.q0, real.v0]),
        real.horizon,
        lambda states, controls: real.loss(controls),
        real.sim.dt,
    )


def best_open_loop(task: TrajectoryTask, guesses, *, max_force: float = 10.0, tol: float = 1e-9):
    """The open-loop optimum of ``task`` with ``|u| <= max_force`` N: the box DDP solved from
    each of ``guesses`` (each ``(T, m)``, clipped into the box) to ``tol``; returns the
    :class:`~course_lib.oc.ddp.DDPResult` of lowest cost (the dry-friction problem has several
    local minima, so "the" re-solve is the best of several starts)."""
    problem = D.cartpole_swing_up_problem(task, max_force)
    results = [
        D.solve_box_ddp(problem, np.clip(g, -max_force, max_force), tol=tol, max_iterations=500)
        for g in guesses
    ]
    if not results:
        raise ValueError("best_open_loop: give at least one initial guess")
    return min(results, key=lambda r: r.cost)


# --- the Upkie-like balancer -----------------------------------------------------------------


def upkie_balance_mpc(
    params: UpkieParams | None = None,
    *,
    horizon: int = 10,
    max_velocity: float = 0.5,
    max_iterations: int = 1,
    tol: float = 1e-6,
    warm_start: bool = True,
) -> RecedingHorizonMPC:
    """A receding-horizon balancing and recovery MPC of the Upkie-like model (planning on
    ``params``, default the URDF's).

    Each plan covers ``horizon`` control steps (10 x 5 ms = 50 ms) with the running cost of
    :func:`~course_lib.oc.ddp.upkie_recovery_problem` (``10 pitch^2 + p^2 + 0.1 (pitch rate^2 +
    v^2) + 0.01 v_cmd^2``) and, as its terminal cost, the LQR's cost-to-go ``x'Px`` of the same
    weights about upright (:func:`~course_lib.oc.lqr.lqr` on
    :func:`~course_lib.oc.lqr.upkie_linearization`), so that a short plan still weighs what
    happens after it. The ground-velocity command is kept within ``+-max_velocity`` m/s.
    """
    params = params or UpkieParams.from_urdf()
    base = D.upkie_recovery_problem(params=params, max_velocity=max_velocity)
    c = base.cost
    A, B = upkie_linearization(params)
    _, P = lqr(A, B, c.Q, c.R)
    cost = D.QuadraticCost(Q=c.Q, R=c.R, Q_T=P, x_ref=c.x_ref, u_ref=c.u_ref, x_goal=c.x_goal)
    return RecedingHorizonMPC(
        base.step,
        base.derivatives,
        cost,
        base.lower,
        base.upper,
        horizon,
        params.dt,
        max_iterations=max_iterations,
        tol=tol,
        warm_start=warm_start,
    )


def run_upkie_recovery(
    controller,
    *,
    pitch0: float = 0.1,
    steps: int = 200,
    real_params: UpkieParams | None = None,
    max_velocity: float = 0.5,
) -> ClosedLoopResult:
    """``controller`` on the real Upkie-like model (``real_params``, default the URDF's) from a
    lean of ``pitch0`` rad at rest, for ``steps`` control steps (5 ms each); ``cost`` is the
    cost of :func:`~course_lib.oc.ddp.upkie_recovery_problem` with ``horizon=steps`` (its
    running cost summed, plus its terminal cost at the last state), so that it compares with
    that problem's open-loop optimum."""
    real_params = real_params or UpkieParams.from_urdf()
    problem = D.upkie_recovery_problem(pitch0, steps, real_params, max_velocity)
    if hasattr(controller, "reset"):
        controller.reset()
    return closed_loop(
        controller, problem.step, problem.x0, steps, problem.cost.total, real_params.dt
    )


def upkie_lqr_recovery(
    *,
    pitch0: float = 0.1,
    steps: int = 200,
    real_params: UpkieParams | None = None,
    model_params: UpkieParams | None = None,
    max_velocity: float = 0.5,
) -> ClosedLoopResult:
    """The baseline of :func:`run_upkie_recovery`: the LQR of the same weights about upright
    (on ``model_params``), its command clipped to ``+-max_velocity`` m/s."""
    model_params = model_params or UpkieParams.from_urdf()
    c = D.upkie_recovery_problem(params=model_params).cost
    A, B = upkie_linearization(model_params)
    K, _ = lqr(A, B, c.Q, c.R)

    def controller(x):
        return np.clip(-K @ x, -max_velocity, max_velocity)

    return run_upkie_recovery(
        controller,
        pitch0=pitch0,
        steps=steps,
        real_params=real_params,
        max_velocity=max_velocity,
    )
