"""Public checks of lab 7: gradients and Gauss-Newton steps through the Pinocchio cart-pole.

The lab's loss adds a running velocity cost to the poster's ``L_T`` (lecture 8), so that the
lecture's adjoint recursion is not the answer but the start of a derivation:

    L(u) = ||q_T - q_target||^2 + beta sum_{t=1}^{T} ||v_t||^2 + alpha sum_{t=0}^{T-1} ||u_t||^2

with ``(q_t, v_t)`` the states of ``sim.rollout(q0, v0, u)`` (``v_0`` is given, not a function of
``u``, and is not in the sum). Graded functions (their names in the lab notebook):

- ``trajectory_gradient(sim, q0, v0, controls, q_target, alpha, beta) -> (loss, grad)``:
  ``L`` (float) and ``dL/du`` of shape ``(T, m)`` by one forward and one backward sweep;
- ``trajectory_residuals(sim, q0, v0, controls, q_target, alpha, beta) -> (r, J)``: the residuals
  ``r = (q_T - q_target, sqrt(beta) v_1, ..., sqrt(beta) v_T, sqrt(alpha) u_0, ...,
  sqrt(alpha) u_{T-1})``, shape ``(nv + T nv + T m,)``, with ``||r||^2 = L``, and their Jacobian
  ``J = dr/du`` of shape ``(len(r), T m)`` (``u`` flattened row by row, time first);
- ``lm_step(r, J, mu) -> delta``: the minimizer of ``||r + J delta||^2 + mu ||delta||^2``,
  shape ``(T m,)`` (a Levenberg-Marquardt step).

The references and hidden checks are in ``graders/lab07_trajectory_optimization.py``.

What the checks compare with, and why their tolerances never fail a correct answer
--------------------------------------------------------------------------------------
Every check is deterministic given its inputs (no sampling): a correct answer passes on every
input, so the only question is numerical error.

- **Finite differences.** Central differences of the grader's own rollout-based ``L`` (or ``r``)
  with step ``h = 1e-5`` on the smooth (frictionless) cart-pole. Their error is the truncation
  ``h^2 / 6 |f'''|`` plus the rounding ``~1e-16 |f| / h``. Measured on 2000 random inputs of the
  public checks' distribution (``random_system``, ``random_problem``; half with ``beta = 0``;
  2026-12-17, ``python -m benchmarks.lab07_calibration 2000``): the reference's largest
  ``|g - g_fd| / (max |g_fd| + 1)`` was 1.3e-8 for the
  gradient and 7.3e-10 for the Jacobian. The checks accept ``FD_TOL = 1e-5`` of
  ``max |g_fd| + 1``: 750 times the worst error seen. A gradient that forgets a term of the
  running cost is off by ``~beta`` (``beta`` in ``[0.05, 0.5]``), far beyond.
- **Stored values** (public inputs) and **the reference** (hidden inputs): ``rtol = 1e-7``. The
  solution notebook's sweeps and the references, which order their sums differently, used at
  most 1e-8 of that tolerance over 500 random problems (cart-poles with one and two actuators,
  pendulums, horizons 1-150).
- **Stationarity of the LM step:** ``J^T (r + J delta) + mu delta = 0`` to ``1e-8`` of
  ``||J^T r||``; on the checks' well-conditioned systems (singular values in [0.1, 10],
  ``mu >= 1e-3``) the reference's largest ratio over 6000 systems was 1e-11.
- **Cost.** A sweep on a horizon of ``T = 1000`` steps must take at most ``2 T`` simulator steps
  (counted on the ``sim`` it is given: ``step``, ``step_derivatives`` and ``rollout``'s steps)
  and finish within the check's 8 s limit (the reference: 0.06 s for the gradient, 0.2 s for the
  Jacobian; central differences on that horizon need ``4 T^2 = 4e6`` steps, minutes).
- **The swing-up** (``lm_step`` inside the grader's Levenberg-Marquardt loop on lecture 8's
  swing-up) is deterministic: the reference ends 0.08 rad from upright with a loss of 0.31; the
  check asks for 0.15 rad and 0.4.

So a correct answer does not lose a point to numerical error on these inputs; the input ranges
keep out what could (friction, large controls, horizons beyond 1000 steps).

Off limits (own-work rule): the course's adjoint and Gauss-Newton modules (``course_lib.oc.adjoint``,
``course_lib.oc.gauss_newton``) and the task methods that call them.
"""

from __future__ import annotations

import numpy as np

from course_lib.grading.checks import CheckFailed, Grader, as_array, assert_close, fresh_rng
from course_lib.oc.models import CartPoleParams, cartpole_model, pendulum_model
from course_lib.oc.simulator import Simulator

LAB = "lab07_trajectory_optimization"
OFF_LIMITS = (
    "course_lib.oc.adjoint",
    "course_lib.oc.gauss_newton",
    "course_lib.oc.tasks.TrajectoryTask.loss_and_grad",
    "course_lib.oc.tasks.TrajectoryTask.grad",
    "course_lib.oc.tasks.TrajectoryTask.flat_batch_grad",
    "course_lib.oc.tasks.TrajectoryTask.batch_grad",
    # the grader's own definitions of what the student computes
    "course_lib.grading.lab07_trajectory_optimization.rollout_residuals",
    "course_lib.grading.lab07_trajectory_optimization.rollout_loss",
    "course_lib.grading.lab07_trajectory_optimization.central_differences",
)
FD_STEP = 1e-5
FD_TOL = 1e-5  # of max |g_fd| + 1 (module docstring)
RTOL = 1e-7  # against stored values and the reference
LONG_HORIZON = 1000  # the cost checks' horizon

# ----------------------------------------------------------------------------------------------
# Problems: plain data, so that stored expectations can be keyed by them


def make_simulator(system: tuple) -> Simulator:
    """A frictionless simulator from plain data.

    ``system`` is ``("cartpole", cart_mass, pole_mass, pole_length, dt, actuated)`` with
    ``actuated`` ``"cart"`` (``m = 1``) or ``"both"`` (a force on the cart and a torque on the
    pole, ``m = 2``), or ``("pendulum", mass, length, dt)``.
    """
    if system[0] == "cartpole":
        _, cart, pole, length, dt, actuated = system
        params = CartPoleParams(cart_mass=cart, pole_mass=pole, pole_length=length)
        actuation = np.eye(2) if actuated == "both" else None
        return Simulator(cartpole_model(params), dt=dt, actuation=actuation)
    _, mass, length, dt = system
    return Simulator(pendulum_model(mass=mass, length=length), dt=dt)


def random_system(rng, kind: str = "cartpole", actuated: str = "cart") -> tuple:
    """Plain-data physical parameters (see :func:`make_simulator`)."""
    dt = float(rng.uniform(0.01, 0.04))
    if kind == "pendulum":
        return ("pendulum", float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.5, 1.5)), dt)
    return (
        "cartpole",
        float(rng.uniform(0.5, 2.0)),
        float(rng.uniform(0.05, 0.5)),
        float(rng.uniform(0.5, 1.5)),
        dt,
        actuated,
    )


def random_problem(rng, system: tuple, horizon: int | None = None) -> dict:
    """A start, controls, a target and weights for ``system``: the arguments after ``sim``."""
    nv = 2 if system[0] == "cartpole" else 1
    m = 2 if system[-1] == "both" else 1
    horizon = int(rng.integers(5, 25)) if horizon is None else horizon
    q0 = rng.uniform(-1.0, 1.0, size=nv)
    q0[-1] += float(rng.uniform(0.0, 2 * np.pi))  # any pole angle
    return dict(
        q0=q0,
        v0=rng.normal(scale=0.5, size=nv),
        controls=rng.normal(scale=1.0, size=(horizon, m)),
        q_target=rng.normal(size=nv),
        alpha=float(10 ** rng.uniform(-4, -1)),
        beta=float(rng.uniform(0.05, 0.5)),
    )


ARGUMENTS = ("q0", "v0", "controls", "q_target", "alpha", "beta")


def call(fn, system: tuple, problem: dict, sim: Simulator | None = None):
    """``fn(sim, q0, v0, controls, q_target, alpha, beta)`` on copies of the problem's arrays."""
    sim = sim or make_simulator(system)
    return fn(sim, *(np.copy(problem[k]) for k in ARGUMENTS))


# ----------------------------------------------------------------------------------------------
# The grader's own loss and residuals, by plain rollouts


def rollout_residuals(sim: Simulator, q0, v0, controls, q_target, alpha, beta) -> np.ndarray:
    """The residual vector ``r(u)`` of the module docstring, from one plain rollout."""
    qs, vs = sim.rollout(q0, v0, controls)
    return np.concatenate(
        [qs[-1] - q_target, np.sqrt(beta) * vs[1:].ravel(), np.sqrt(alpha) * controls.ravel()]
    )


def rollout_loss(sim: Simulator, q0, v0, controls, q_target, alpha, beta) -> float:
    """``L(u) = ||r(u)||^2``, from one plain rollout."""
    r = rollout_residuals(sim, q0, v0, controls, q_target, alpha, beta)
    return float(r @ r)


def of_controls(fn, system: tuple, problem: dict):
    """``controls -> fn(sim, ...)`` with everything but the controls fixed to the problem's."""
    sim = make_simulator(system)
    return lambda controls: fn(sim, **{**problem, "controls": controls})


def central_differences(fn, controls: np.ndarray) -> np.ndarray:
    """``d fn / d controls`` by central differences: shape ``controls.shape + fn().shape``."""
    columns = []
    for index in np.ndindex(controls.shape):
        plus, minus = controls.copy(), controls.copy()
        plus[index] += FD_STEP
        minus[index] -= FD_STEP
        columns.append((np.asarray(fn(plus)) - np.asarray(fn(minus))) / (2 * FD_STEP))
    return np.stack(columns).reshape(*controls.shape, *np.shape(fn(controls)))


def assert_matches_differences(actual, differences, what: str) -> None:
    """``|actual - fd| <= FD_TOL (max |fd| + 1)``, with shapes checked."""
    actual = as_array(actual, what)
    if actual.shape != differences.shape:
        raise CheckFailed(f"{what}: expected shape {differences.shape}, got {actual.shape}")
    if not np.all(np.isfinite(actual)):
        raise CheckFailed(f"{what}: got non-finite values")
    scale = float(np.max(np.abs(differences))) + 1.0
    error = float(np.max(np.abs(actual - differences)))
    if error > FD_TOL * scale:
        worst = np.unravel_index(np.argmax(np.abs(actual - differences)), actual.shape)
        raise CheckFailed(
            f"{what}: differs from central finite differences by {error:.3g} at index "
            f"{tuple(int(i) for i in worst)} (finite difference {differences[worst]:.6g}, yours "
            f"{actual[worst]:.6g}; tolerance {FD_TOL * scale:.2g})"
        )


def unpack_pair(result, what: str, first: str, second: str):
    if not isinstance(result, tuple | list) or len(result) != 2:
        raise CheckFailed(
            f"{what}: must return a pair ({first}, {second}), got {type(result).__name__}"
        )
    return result


class CountingSimulator(Simulator):
    """A :class:`Simulator` that counts the steps it takes (``rollout`` counts its own steps)."""

    def __post_init__(self):
        super().__post_init__()
        self.steps = 0

    def step(self, q, v, u):
        self.steps += 1
        return super().step(q, v, u)

    def step_derivatives(self, q, v, u):
        self.steps += 1
        return super().step_derivatives(q, v, u)


def counting_simulator(system: tuple) -> CountingSimulator:
    sim = make_simulator(system)
    return CountingSimulator(sim.model, dt=sim.dt, actuation=sim.actuation)


def check_one_sweep(student, what: str) -> np.ndarray:
    """Run ``student`` on a ``LONG_HORIZON``-step problem: at most ``2 T`` simulator steps."""
    rng = fresh_rng()
    system = random_system(rng)
    problem = random_problem(rng, system, horizon=LONG_HORIZON)
    problem["controls"] *= 0.3  # 20 s of gentle pushes: the pole swings, nothing blows up
    sim = counting_simulator(system)
    result = call(student, system, problem, sim)
    if sim.steps > 2 * LONG_HORIZON:
        raise CheckFailed(
            f"{what} on a {LONG_HORIZON}-step horizon took {sim.steps} simulator steps; one "
            f"forward sweep takes {LONG_HORIZON} (at most {2 * LONG_HORIZON} allowed: finite "
            "differences are not an adjoint)"
        )
    return result


# ----------------------------------------------------------------------------------------------
# trajectory_gradient

grade_trajectory_gradient = Grader(
    "trajectory_gradient", lab=LAB, hidden_points=4, off_limits=OFF_LIMITS
)


def check_gradient_by_differences(student, beta_zero: bool) -> None:
    rng = fresh_rng()
    for trial in range(3):
        system = random_system(rng)
        problem = random_problem(rng, system)
        if beta_zero:
            problem["beta"] = 0.0
        label = f"trial {trial + 1}, T = {len(problem['controls'])}, beta = {problem['beta']:.3g}"
        loss, grad = unpack_pair(call(student, system, problem), label, "loss", "grad")
        loss_of = of_controls(rollout_loss, system, problem)
        assert_close(loss, loss_of(problem["controls"]), what=f"{label}: the loss", rtol=1e-9)
        fd = central_differences(loss_of, problem["controls"])
        assert_matches_differences(grad, fd, f"{label}: dL/du")


@grade_trajectory_gradient.check(points=1)
def lecture_loss_matches_finite_differences(student):
    """beta = 0: the lecture's L_T."""
    check_gradient_by_differences(student, beta_zero=True)


@grade_trajectory_gradient.check(points=1)
def velocity_cost_matches_finite_differences(student):
    check_gradient_by_differences(student, beta_zero=False)


@grade_trajectory_gradient.check(points=1)
def matches_stored_values(student):
    rng = fresh_rng()
    system = random_system(rng)
    problem = random_problem(rng, system, horizon=40)
    loss, grad = unpack_pair(call(student, system, problem), "T = 40", "loss", "grad")
    expected_loss, expected_grad = grade_trajectory_gradient.expected(
        system, problem, using=lambda reference, s, p: call(reference, s, p)
    )
    assert_close(loss, expected_loss, what="loss on a 40-step problem", rtol=RTOL)
    assert_close(grad, expected_grad, what="dL/du on a 40-step problem", rtol=RTOL, atol=1e-9)


@grade_trajectory_gradient.check(points=1, time_limit=8)
def one_forward_and_one_backward_sweep(student):
    loss, grad = unpack_pair(
        check_one_sweep(student, "trajectory_gradient"), "long horizon", "loss", "grad"
    )
    grad = as_array(grad, "dL/du on the long horizon")
    if grad.shape != (LONG_HORIZON, 1) or not np.all(np.isfinite(grad)):
        raise CheckFailed(
            f"dL/du on the long horizon: expected finite values of shape "
            f"({LONG_HORIZON}, 1), got shape {grad.shape}"
        )


# ----------------------------------------------------------------------------------------------
# trajectory_residuals

grade_trajectory_residuals = Grader(
    "trajectory_residuals", lab=LAB, hidden_points=2, off_limits=OFF_LIMITS
)


@grade_trajectory_residuals.check(points=1)
def residuals_and_their_squared_norm(student):
    rng = fresh_rng()
    for trial in range(3):
        system = random_system(rng)
        problem = random_problem(rng, system)
        label = f"trial {trial + 1}, T = {len(problem['controls'])}"
        r, J = unpack_pair(call(student, system, problem), label, "r", "J")
        expected = call(rollout_residuals, system, problem)
        assert_close(r, expected, what=f"{label}: r (in the order of the lab)", rtol=1e-9)


@grade_trajectory_residuals.check(points=1)
def jacobian_matches_finite_differences(student):
    rng = fresh_rng()
    for trial in range(3):
        system = random_system(rng)
        problem = random_problem(rng, system)
        T, m = problem["controls"].shape
        label = f"trial {trial + 1}, T = {T}"
        r, J = unpack_pair(call(student, system, problem), label, "r", "J")
        fd = central_differences(
            of_controls(rollout_residuals, system, problem), problem["controls"]
        )  # (T, m, len(r))
        fd = fd.reshape(T * m, -1).T  # (len(r), T m): column j is d r / d u_flat[j]
        assert_matches_differences(J, fd, f"{label}: J = dr/du")


@grade_trajectory_residuals.check(points=1, time_limit=8)
def one_forward_sweep(student):
    r, J = unpack_pair(check_one_sweep(student, "trajectory_residuals"), "long horizon", "r", "J")
    shape = (2 + 3 * LONG_HORIZON, LONG_HORIZON)
    J = as_array(J, "J on the long horizon")
    if J.shape != shape or not np.all(np.isfinite(J)):
        raise CheckFailed(
            f"J on the long horizon: expected finite values of shape {shape}, got shape {J.shape}"
        )


# ----------------------------------------------------------------------------------------------
# lm_step


def random_least_squares(rng, rows: int, cols: int) -> tuple:
    """``(r, J, mu)``: a well-conditioned ``J`` (singular values in [0.1, 10]) and ``mu >= 1e-3``."""
    left, _ = np.linalg.qr(rng.normal(size=(rows, rows)))
    right, _ = np.linalg.qr(rng.normal(size=(cols, cols)))
    k = min(rows, cols)
    J = (left[:, :k] * np.geomspace(0.1, 10.0, k)) @ right[:, :k].T
    return rng.normal(size=rows), J, float(10 ** rng.uniform(-3, 1))


def check_stationary(delta, r, J, mu, what: str) -> None:
    """``J^T (r + J delta) + mu delta = 0`` to 1e-8 of ``||J^T r||``."""
    delta = as_array(delta, what)
    if delta.shape != (J.shape[1],):
        raise CheckFailed(f"{what}: expected shape ({J.shape[1]},), got {delta.shape}")
    gradient = J.T @ (r + J @ delta) + mu * delta
    size = float(np.linalg.norm(J.T @ r))
    if not np.linalg.norm(gradient) <= 1e-8 * size:
        raise CheckFailed(
            f"{what}: the model ||r + J delta||^2 + mu ||delta||^2 is not at its minimum: its "
            f"gradient has norm {np.linalg.norm(gradient):.3g} (that of delta = 0: {2 * size:.3g})"
        )


grade_lm_step = Grader(
    "lm_step", lab=LAB, hidden_points=2, off_limits=("course_lib.oc.gauss_newton",)
)


@grade_lm_step.check(points=1)
def minimizes_the_damped_model(student):
    rng = fresh_rng()
    for rows, cols in ((30, 5), (4, 60), (12, 12)):
        r, J, mu = random_least_squares(rng, rows, cols)
        delta = student(r.copy(), J.copy(), mu)
        check_stationary(delta, r, J, mu, f"J of shape ({rows}, {cols}), mu = {mu:.3g}")


def gauss_newton_swing_up(student, iterations: int = 25):
    """The course's Levenberg-Marquardt (:func:`course_lib.oc.gauss_newton.gauss_newton`) on
    lecture 8's swing-up, each step taken by ``student(r, J, mu)`` on the stacked residuals
    ``r = (q_T - q_target, sqrt(alpha) u)`` and their Jacobian ``J = [dq_T/du; sqrt(alpha) I]``.
    Returns the losses (before each iteration, then the last) and the final configuration.
    """
    from course_lib.oc.gauss_newton import gauss_newton
    from course_lib.oc.tasks import swing_up_cartpole

    task = swing_up_cartpole()

    def step(jac, error, u, alpha, mu):
        root = np.sqrt(alpha)
        r = np.concatenate([error, root * u.ravel()])
        J = np.vstack([jac, root * np.eye(u.size)])
        delta = as_array(student(r, J, mu), "lm_step's delta")
        if delta.shape != (u.size,):
            raise CheckFailed(f"lm_step's delta: expected shape ({u.size},), got {delta.shape}")
        return delta.reshape(u.shape)

    result = gauss_newton(task, task.zeros(), iterations=iterations, step=step)
    return np.array([*result.losses, task.loss(result.u)]), task.final_state(result.u)[0]


# After 25 iterations the reference ends 0.08 rad from upright with a loss of 0.31 (m^2 + rad^2,
# mostly the control cost alpha ||u||^2); a gradient step or a wrong sign stays near 9.9.
SWING_UP_ANGLE, SWING_UP_LOSS = 0.15, 0.4


@grade_lm_step.check(points=1, time_limit=20)
def swings_the_pole_up(student):
    losses, q_final = gauss_newton_swing_up(student)
    if not (abs(q_final[1]) <= SWING_UP_ANGLE and losses[-1] <= SWING_UP_LOSS):
        raise CheckFailed(
            f"Levenberg-Marquardt with your lm_step on the swing-up, 25 iterations: loss "
            f"{losses[0]:.3g} -> {losses[-1]:.3g} (needs at most {SWING_UP_LOSS}), pole "
            f"{abs(q_final[1]):.3g} rad from upright (needs at most {SWING_UP_ANGLE})"
        )
