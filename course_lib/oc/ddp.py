"""Box-constrained DDP (iLQR with control limits, Tassa, Mansard and Todorov, ICRA 2014).

Minimize over the controls ``u_0 .. u_{T-1}`` (each ``(m,)``, within ``lower <= u <= upper``)

    J = sum_t (x_t - x_ref)'Q(x_t - x_ref) + (u_t - u_ref)'R(u_t - u_ref)
        + (x_T - x_goal)'Q_T(x_T - x_goal),      x_{t+1} = f(x_t, u_t),  x_0 given.

Each iteration linearizes ``f`` along the current trajectory (``A_t = df/dx``, ``B_t = df/du``;
Gauss-Newton: no second derivatives of ``f``, as in iLQR and Crocoddyl's FDDP), then:

1. **Backward pass** (dynamic programming on quadratic models of the cost-to-go ``V``): at each
   step the ``Q``-function's expansion ``Q_u, Q_uu, Q_ux`` gives a small QP in ``du``,
   ``min 0.5 du'Q_uu du + Q_u'du`` subject to ``lower <= u_t + du <= upper``, solved by projected
   Newton (:func:`box_qp`, warm-started at the last step's ``k_t``). Its solution is the
   feed-forward ``k_t``; the feedback ``K_t = -Q_uu,ff^-1 Q_ux,f`` acts on the controls that are
   *free* at that solution and is zero on the clamped ones (moving ``x`` does not unclamp them
   to first order). ``Q_uu + mu I`` is regularized (Levenberg-Marquardt): ``mu`` grows when a
   pass fails or a step is rejected, and shrinks after a success.
2. **Forward pass with a line search**: ``u_t = clip(u_t + a k_t + K_t (x_new_t - x_t))`` for
   ``a = 1, 1/2, 1/4, ...``, accepted when the actual decrease is at least 0.1 of the decrease
   the quadratic model predicts (``-a dV_0 - a^2 dV_1``). The clip keeps every iterate within the
   limits: the limits are never violated, at any iteration.

It stops when the predicted decrease of a full step falls below ``tol (1 + |J|)``.

Problems: :func:`cartpole_swing_up_problem` (the course's swing-up task, Pinocchio derivatives
through :meth:`Simulator.step_derivatives`) and :func:`upkie_recovery_problem` (the Upkie-like
model, central differences of its control step over the whole trajectory at once).

Why our own: a student reads the whole algorithm here, in Python; Crocoddyl's box-FDDP (C++) is
its reference on the same problems (``tests/test_oc_ddp.py``, ``benchmarks/bench_ddp.py``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from course_lib.envs.upkie_like import UpkieParams, upkie_substeps
from course_lib.oc.simulator import Simulator
from course_lib.oc.tasks import TrajectoryTask

StepFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
DerivativesFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


# --- the problem -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class QuadraticCost:
    """Running and terminal quadratic costs (module docstring), weights symmetric PSD.

    Attributes:
        Q: ``(n, n)`` state weight per step; R: ``(m, m)`` control weight per step (positive
            definite); Q_T: ``(n, n)`` terminal weight.
        x_ref: ``(n,)`` running state reference; u_ref: ``(m,)``; x_goal: ``(n,)`` terminal target.
    """

    Q: np.ndarray
    R: np.ndarray
    Q_T: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    x_goal: np.ndarray

    def __post_init__(self):
        n, m = np.shape(self.x_ref)[0], np.shape(self.u_ref)[0]
        for name, shape in (
            ("Q", (n, n)),
            ("R", (m, m)),
            ("Q_T", (n, n)),
            ("x_ref", (n,)),
            ("u_ref", (m,)),
            ("x_goal", (n,)),
        ):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ValueError(f"QuadraticCost.{name} must have shape {shape}, got {value.shape}")
            object.__setattr__(self, name, value)
        if np.min(np.linalg.eigvalsh(0.5 * (self.R + self.R.T))) <= 0:
            raise ValueError("QuadraticCost.R must be positive definite")

    def total(self, xs: np.ndarray, us: np.ndarray) -> float:
        """``J`` of states ``(T + 1, n)`` and controls ``(T, m)``."""
        dx, du, dT = xs[:-1] - self.x_ref, us - self.u_ref, xs[-1] - self.x_goal
        running = np.einsum("ti,ij,tj->", dx, self.Q, dx) + np.einsum("ti,ij,tj->", du, self.R, du)
        return float(running + dT @ self.Q_T @ dT)


@dataclass(frozen=True, eq=False)
class BoxDDPProblem:
    """A control-limited trajectory optimization problem.

    Attributes:
        x0: ``(n,)`` initial state.
        horizon: ``T`` steps.
        step: ``step(x (n,), u (m,)) -> (n,)``, the discrete-time dynamics.
        derivatives: ``derivatives(xs (T, n), us (T, m)) -> (A (T, n, n), B (T, n, m))``.
        cost: the :class:`QuadraticCost`.
        lower, upper: ``(m,)`` control bounds (``-inf``/``inf`` for none).
    """

    x0: np.ndarray
    horizon: int
    step: StepFn
    derivatives: DerivativesFn
    cost: QuadraticCost
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self):
        n, m = self.cost.x_ref.size, self.cost.u_ref.size
        x0 = np.asarray(self.x0, dtype=float)
        if x0.shape != (n,):
            raise ValueError(f"BoxDDPProblem.x0 must have shape ({n},), got {x0.shape}")
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise ValueError(
                f"BoxDDPProblem.horizon must be a positive integer, got {self.horizon}"
            )
        lower = np.broadcast_to(np.asarray(self.lower, dtype=float), (m,)).copy()
        upper = np.broadcast_to(np.asarray(self.upper, dtype=float), (m,)).copy()
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower > upper):
            raise ValueError(
                f"BoxDDPProblem: need lower <= upper for every control, got lower={lower}, "
                f"upper={upper}"
            )
        for name, value in (("x0", x0), ("lower", lower), ("upper", upper)):
            object.__setattr__(self, name, value)

    @property
    def shape(self) -> tuple[int, int]:
        """``(T, m)``, the shape of a control sequence."""
        return (int(self.horizon), self.cost.u_ref.size)

    def rollout(self, us: np.ndarray) -> np.ndarray:
        """States ``(T + 1, n)`` of the controls ``us`` ``(T, m)`` from ``x0``."""
        xs = np.empty((len(us) + 1, self.x0.size))
        xs[0] = self.x0
        for t, u in enumerate(us):
            xs[t + 1] = self.step(xs[t], u)
        return xs

    def check_controls(self, us) -> np.ndarray:
        """``us`` as a float ``(T, m)`` array within the bounds, or a ValueError."""
        us = np.asarray(us, dtype=float)
        if us.shape != self.shape:
            raise ValueError(f"controls must have shape {self.shape}, got {us.shape}")
        if np.any(us < self.lower) or np.any(us > self.upper) or not np.all(np.isfinite(us)):
            raise ValueError(
                f"initial controls must be finite and within [{self.lower}, {self.upper}]"
            )
        return us


# --- the box QP ------------------------------------------------------------------------------


def box_qp(
    H, g, lower, upper, x0=None, *, max_iterations: int = 100, tol: float = 1e-10
) -> tuple[np.ndarray, np.ndarray]:
    """``argmin 0.5 x'Hx + g'x`` subject to ``lower <= x <= upper`` by projected Newton.

    At each iteration the variables at a bound whose gradient pushes outward are *clamped*; a
    Newton step on the free ones is projected back onto the box with an Armijo backtracking
    search (Tassa et al. 2014, Algorithm 1).

    Args:
        H: ``(m, m)`` symmetric positive definite; g: ``(m,)``; lower, upper: ``(m,)``.
        x0: ``(m,)`` warm start (clipped into the box), default zeros.

    Returns:
        ``(x, free)``: the minimizer ``(m,)`` and the ``(m,)`` bool mask of the free variables.
    """
    H, g = np.asarray(H, dtype=float), np.asarray(g, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    m = g.size
    if H.shape != (m, m) or lower.shape != (m,) or upper.shape != (m,):
        raise ValueError(
            f"box_qp: H must be ({m}, {m}) and the bounds ({m},), got {H.shape}, "
            f"{lower.shape}, {upper.shape}"
        )
    if np.any(lower > upper):
        raise ValueError(f"box_qp: lower bound above upper bound: {lower} > {upper}")
    unconstrained = -np.linalg.solve(H, g)
    if np.all(unconstrained >= lower) and np.all(unconstrained <= upper):
        return unconstrained, np.ones(m, dtype=bool)  # the Newton step is feasible: done
    x = np.clip(np.zeros(m) if x0 is None else np.asarray(x0, dtype=float), lower, upper)

    def value(z):
        return 0.5 * z @ H @ z + g @ z

    for _ in range(max_iterations):
        grad = g + H @ x
        free = ~_clamped(x, grad, lower, upper)
        if not free.any() or np.linalg.norm(grad[free]) <= tol:
            break
        step = np.zeros(m)
        step[free] = -np.linalg.solve(H[np.ix_(free, free)], grad[free])
        f0, a = value(x), 1.0
        while True:  # Armijo backtracking along the projected arc
            candidate = np.clip(x + a * step, lower, upper)
            if value(candidate) - f0 <= 0.1 * grad @ (candidate - x) or a < 1e-10:
                break
            a *= 0.5
        done = np.max(np.abs(candidate - x)) <= 1e-14
        x = candidate
        if done:
            break
    return x, ~_clamped(x, g + H @ x, lower, upper)


def _clamped(x, grad, lower, upper) -> np.ndarray:
    """Variables at a bound that the gradient pushes outward, ``(m,)`` bool."""
    return ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))


# --- the solver ------------------------------------------------------------------------------


@dataclass
class DDPResult:
    """The outcome of :func:`solve_box_ddp`.

    Attributes:
        us: ``(T, m)`` optimized controls (within the bounds); xs: ``(T + 1, n)`` their rollout.
        cost: ``J(us)``; costs: ``(iterations + 1,)`` the cost after each iteration (first: the
            initial guess).
        gains: ``(T, m, n)`` the last backward pass's feedback ``K_t``.
        iterations: completed backward passes (each followed by a line search, but the last
            when it converged).
        converged: whether the predicted decrease fell below the tolerance.
        seconds: wall-clock time of the solve.
        steps: the accepted line-search step sizes ``a``.
        regularization: ``mu`` after each backward pass or failed attempt.
    """

    us: np.ndarray
    xs: np.ndarray
    cost: float
    costs: np.ndarray
    gains: np.ndarray
    iterations: int
    converged: bool
    seconds: float
    steps: list = field(default_factory=list)
    regularization: list = field(default_factory=list)


def solve_box_ddp(
    problem: BoxDDPProblem,
    us0=None,
    *,
    max_iterations: int = 200,
    tol: float = 1e-5,
    mu0: float = 1e-6,
) -> DDPResult:
    """Box-constrained DDP (module docstring) from the controls ``us0`` (``(T, m)``, default
    zeros clipped into the bounds); it stops when a full step is predicted to lower ``J`` by
    less than ``tol (1 + |J|)``, or after ``max_iterations`` backward passes."""
    if max_iterations < 1 or not tol > 0 or not mu0 > 0:
        raise ValueError(
            f"solve_box_ddp: need max_iterations >= 1, tol > 0 and mu0 > 0, got "
            f"{max_iterations}, {tol}, {mu0}"
        )
    start = time.perf_counter()
    if us0 is None:
        us0 = np.clip(np.zeros(problem.shape), problem.lower, problem.upper)
    us = problem.check_controls(us0).copy()
    xs = problem.rollout(us)
    J = problem.cost.total(xs, us)
    costs, steps, mus = [J], [], []
    mu, converged, iterations = mu0, False, 0
    k = np.zeros(problem.shape)
    K = np.zeros((*problem.shape, problem.x0.size))
    while iterations < max_iterations:
        A, B = problem.derivatives(xs[:-1], us)
        passed = backward_pass(problem, xs, us, A, B, mu, k)
        if passed is None:  # Q_uu not positive definite: regularize more
            mu = _increase(mu)
            mus.append(mu)
            if mu > 1e10:
                break
            continue
        k, K, dV = passed
        iterations += 1
        if -(dV[0] + dV[1]) < tol * (1.0 + abs(J)):
            converged = True
            break
        accepted = line_search(problem, xs, us, k, K, dV, J)
        if accepted is None:
            mu = _increase(mu)
            mus.append(mu)
            if mu > 1e10:
                break
            continue
        xs, us, J, a = accepted
        costs.append(J)
        steps.append(a)
        mu = max(mu / 4.0, 1e-9)
        mus.append(mu)
    seconds = time.perf_counter() - start
    return DDPResult(us, xs, J, np.array(costs), K, iterations, converged, seconds, steps, mus)


def _increase(mu: float) -> float:
    return max(10.0 * mu, 1e-6)


def backward_pass(problem: BoxDDPProblem, xs, us, A, B, mu: float, k_warm):
    """One backward pass along ``(xs (T + 1, n), us (T, m))`` with Jacobians ``A (T, n, n)``,
    ``B (T, n, m)`` and regularization ``mu``.

    Returns ``(k (T, m), K (T, m, n), dV (2,))`` with ``dV`` the linear and quadratic
    coefficients of the predicted change of ``J`` along the step (``a dV_0 + a^2 dV_1``), or
    None if a regularized ``Q_uu`` is not positive definite.
    """
    c = problem.cost
    T, m = problem.shape
    n = problem.x0.size
    k, K = np.zeros((T, m)), np.zeros((T, m, n))
    dV = np.zeros(2)
    # the cost's derivatives (factor 2 from x'Qx)
    Vx = 2.0 * c.Q_T @ (xs[-1] - c.x_goal)
    Vxx = 2.0 * c.Q_T
    for t in range(T - 1, -1, -1):
        lx = 2.0 * c.Q @ (xs[t] - c.x_ref)
        lu = 2.0 * c.R @ (us[t] - c.u_ref)
        Qx = lx + A[t].T @ Vx
        Qu = lu + B[t].T @ Vx
        Qxx = 2.0 * c.Q + A[t].T @ Vxx @ A[t]
        Quu = 2.0 * c.R + B[t].T @ Vxx @ B[t]
        Qux = B[t].T @ Vxx @ A[t]
        H = 0.5 * (Quu + Quu.T) + mu * np.eye(m)
        try:
            np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return None
        du, free = box_qp(H, Qu, problem.lower - us[t], problem.upper - us[t], k_warm[t])
        k[t] = du
        if free.all():
            K[t] = -np.linalg.solve(H, Qux)
        elif free.any():
            K[t][free] = -np.linalg.solve(H[np.ix_(free, free)], Qux[free])
        dV += np.array([du @ Qu, 0.5 * du @ Quu @ du])
        Vx = Qx + K[t].T @ Quu @ du + K[t].T @ Qu + Qux.T @ du
        Vxx = Qxx + K[t].T @ Quu @ K[t] + K[t].T @ Qux + Qux.T @ K[t]
        Vxx = 0.5 * (Vxx + Vxx.T)
    return k, K, dV


def line_search(
    problem: BoxDDPProblem, xs, us, k, K, dV, J, *, min_step: float = 1e-4, accept: float = 0.1
):
    """Forward passes with steps ``a = 1, 1/2, ...`` down to ``min_step`` (module docstring);
    a step is accepted when ``J`` falls by at least ``accept`` times the predicted decrease.

    Returns the first accepted ``(xs, us, J, a)``, or None.
    """
    a = 1.0
    while a >= min_step:
        new_xs = np.empty_like(xs)
        new_us = np.empty_like(us)
        new_xs[0] = xs[0]
        for t in range(len(us)):
            u = us[t] + a * k[t] + K[t] @ (new_xs[t] - xs[t])
            new_us[t] = np.clip(u, problem.lower, problem.upper)
            new_xs[t + 1] = problem.step(new_xs[t], new_us[t])
        new_J = problem.cost.total(new_xs, new_us)
        predicted = -(a * dV[0] + a * a * dV[1])
        if np.isfinite(new_J) and J - new_J >= accept * predicted and new_J < J:
            return new_xs, new_us, new_J, a
        a *= 0.5
    return None


# --- the course's problems -------------------------------------------------------------------


def simulator_functions(sim: Simulator) -> tuple[StepFn, DerivativesFn]:
    """``step`` and ``derivatives`` of a Pinocchio :class:`Simulator` on ``x = (q, v)``: the
    Jacobians are Pinocchio's analytic ones (:meth:`Simulator.step_derivatives`)."""
    nv = sim.nv

    def step(x, u):
        return np.concatenate(sim.step(x[:nv], x[nv:], u))

    def derivatives(xs, us):
        pairs = [sim.step_derivatives(x[:nv], x[nv:], u)[2:] for x, u in zip(xs, us)]
        return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])

    return step, derivatives


def cartpole_swing_up_problem(task: TrajectoryTask, max_force: float) -> BoxDDPProblem:
    """The swing-up ``task`` (:func:`course_lib.oc.tasks.swing_up_cartpole`) with ``|u| <=
    max_force`` N: ``J = ||q_T - q_target||^2 + alpha ||u||^2``, exactly ``task.loss``."""
    if not max_force > 0:
        raise ValueError(f"cartpole_swing_up_problem: max_force must be positive, got {max_force}")
    nv, m = task.sim.nv, task.sim.nu
    step, derivatives = simulator_functions(task.sim)
    Q_T = np.zeros((2 * nv, 2 * nv))
    Q_T[:nv, :nv] = np.eye(nv)
    cost = QuadraticCost(
        Q=np.zeros((2 * nv, 2 * nv)),
        R=task.alpha * np.eye(m),
        Q_T=Q_T,
        x_ref=np.zeros(2 * nv),
        u_ref=np.zeros(m),
        x_goal=np.concatenate([task.q_target, np.zeros(nv)]),
    )
    return BoxDDPProblem(
        x0=np.concatenate([task.q0, task.v0]),
        horizon=task.horizon,
        step=step,
        derivatives=derivatives,
        cost=cost,
        lower=-max_force * np.ones(m),
        upper=max_force * np.ones(m),
    )


def upkie_functions(params: UpkieParams, eps: float = 1e-6) -> tuple[StepFn, DerivativesFn]:
    """``step`` and ``derivatives`` of the Upkie-like control step (state ``[pitch, position,
    pitch rate, velocity]``, command in m/s); the Jacobians by central differences, every step
    of the trajectory and every perturbation in one batched call."""

    def batch(X, U):
        return np.stack(upkie_substeps(X[:, 0], X[:, 1], X[:, 2], X[:, 3], U[:, 0], params), 1)

    def step(x, u):  # on Python floats: 3x faster than on arrays of one element
        return np.array(upkie_substeps(*np.asarray(x).tolist(), float(u[0]), params))

    def derivatives(xs, us):
        T, n = xs.shape
        m = us.shape[1]
        delta = eps * np.eye(n + m)
        points = np.concatenate([delta, -delta])  # (2 (n + m), n + m)
        X = (xs[:, None, :] + points[None, :, :n]).reshape(-1, n)
        U = (us[:, None, :] + points[None, :, n:]).reshape(-1, m)
        out = batch(X, U).reshape(T, 2 * (n + m), n)
        jac = (out[:, : n + m] - out[:, n + m :]).transpose(0, 2, 1) / (2 * eps)
        return jac[:, :, :n], jac[:, :, n:]

    return step, derivatives


def upkie_recovery_problem(
    pitch0: float = 0.1,
    horizon: int = 200,
    params: UpkieParams | None = None,
    max_velocity: float = 0.5,
) -> BoxDDPProblem:
    """Catch the Upkie-like robot leaning ``pitch0`` rad and bring it back upright at its start
    within ``horizon`` control steps (5 ms each), commanding at most ``max_velocity`` m/s (the
    env allows 3; at 0.5 the limit is active for about 10 steps).

    The wheels' servo saturates at ``max_torque`` inside the step, where the command's
    derivative vanishes: with larger tilts or limits the solve needs many more iterations.

    Cost per step ``10 pitch^2 + p^2 + 0.1 (pitch rate^2 + v^2) + 0.01 v_cmd^2``, terminal
    ``100 (pitch^2 + p^2) + 10 (pitch rate^2 + v^2)`` (SI units).
    """
    if not max_velocity > 0:
        raise ValueError(
            f"upkie_recovery_problem: max_velocity must be positive, got {max_velocity}"
        )
    step, derivatives = upkie_functions(params or UpkieParams.from_urdf())
    cost = QuadraticCost(
        Q=np.diag([10.0, 1.0, 0.1, 0.1]),
        R=np.array([[0.01]]),
        Q_T=np.diag([100.0, 100.0, 10.0, 10.0]),
        x_ref=np.zeros(4),
        u_ref=np.zeros(1),
        x_goal=np.zeros(4),
    )
    return BoxDDPProblem(
        x0=np.array([pitch0, 0.0, 0.0, 0.0]),
        horizon=horizon,
        step=step,
        derivatives=derivatives,
        cost=cost,
        lower=np.array([-max_velocity]),
        upper=np.array([max_velocity]),
    )
