"""LQR: linearize a model about upright, solve the discrete Riccati equation, balance.

The discrete-time linear-quadratic regulator of ``x' = A x + B u`` with the stage cost
``x'Qx + u'Ru`` and discount ``gamma`` (1 for the plain LQR): the optimal cost-to-go is
``V(x) = x'Px`` and the optimal control ``u = -K x``, where ``P`` is the fixed point of the
Riccati map (dynamic programming on quadratics, the HJB equation's discrete-time form)

    P <- Q + gamma A'PA - gamma^2 A'PB (R + gamma B'PB)^-1 B'PA,
    K  = gamma (R + gamma B'PB)^-1 B'PA.

:func:`riccati_iteration` iterates that map from ``P = Q`` (value iteration on quadratics: the
course's own solver, so that a student reads the recursion; ``scipy.linalg.solve_discrete_are``
is the tests' oracle). Linearizations come from Pinocchio's analytic derivatives
(:func:`simulator_jacobians`, through :meth:`Simulator.step_derivatives`) or from central finite
differences of any batched step (:func:`finite_difference_jacobians`); the tests check one
against the other.

Two models, each with a ready balancer (:class:`LinearFeedback`, a batched ``obs -> action``):

- the cart-pole (:func:`cartpole_linearization`, the Pinocchio model of :mod:`.models` under the
  semi-implicit Euler of :mod:`.simulator`), balancing ``course/CartPoleContinuous-v0``
  (:func:`cartpole_balancer`: force ``10 a`` N, Gymnasium's state order);
- the Upkie-like wheeled pendulum (:func:`upkie_linearization`, central differences of its
  200 Hz control step :func:`course_lib.envs.upkie_like.upkie_substeps`), balancing
  ``course/UpkieLike-v0`` (:func:`upkie_balancer`: a ground-velocity command in m/s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from course_lib.envs.upkie_like import MAX_GROUND_VELOCITY, UpkieParams, upkie_substeps
from course_lib.oc.models import CartPoleParams, cartpole_model
from course_lib.oc.simulator import Simulator

BatchStep = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: Gymnasium's CartPole-v1 constants in the Pinocchio model's terms (g = 9.8, 1 m pole).
GYM_CARTPOLE = CartPoleParams(cart_mass=1.0, pole_mass=0.1, pole_length=1.0, gravity=9.8)
CARTPOLE_DT = 0.02  # s, Gymnasium's tau
CARTPOLE_FORCE = 10.0  # N per unit action of course/CartPoleContinuous-v0
#: Gymnasium's observation [x, x_dot, theta, theta_dot] -> the simulator's (q, v) = [x, theta, x_dot, theta_dot].
GYM_TO_PINOCCHIO = (0, 2, 1, 3)

# Default weights per step, in the models' own state orders (SI units). Cart-pole (q, v): the
# angle 10x the cart position; the force cheap (1 N^2 costs as much as a 0.03 rad tilt), so
# that small tilts are caught within the 10 N of the env.
CARTPOLE_Q = np.diag([1.0, 10.0, 0.1, 0.1])
CARTPOLE_R = np.array([[0.01]])
# Upkie [pitch, position, pitch rate, velocity]: the pitch 100x the position; the command at
# 1 per (m/s)^2. Chosen among a few on 4 PyBullet episodes (a pitch weight of 10 fell on 3 of 4:
# the PyBullet robot needs the stiffer pitch gain, about 9.5 m/s per rad like the slides' 10).
UPKIE_Q = np.diag([100.0, 1.0, 0.1, 0.1])
UPKIE_R = np.array([[1.0]])


# --- linearization ---------------------------------------------------------------------------


def finite_difference_jacobians(
    step: BatchStep, x, u, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Central finite differences of a batched step at one point.

    Args:
        step: ``step(X (N, n), U (N, m)) -> (N, n)``, the discrete-time dynamics.
        x: ``(n,)`` state; u: ``(m,)`` control.
        eps: perturbation (in the units of each entry); the error is ``O(eps^2)``.

    Returns:
        ``(A, B)`` of shapes ``(n, n)`` and ``(n, m)``: ``d step / dx`` and ``d step / du``.
    """
    x, u = _vector(x, "x"), _vector(u, "u")
    if not eps > 0:
        raise ValueError(f"finite_difference_jacobians: eps must be positive, got {eps}")
    n, m = x.size, u.size
    delta = eps * np.eye(n + m)
    points = np.concatenate([delta, -delta])  # (2 (n + m), n + m): +e_i then -e_i
    X = x + points[:, :n]
    U = u + points[:, n:]
    out = np.asarray(step(X, U), dtype=float)
    if out.shape != (2 * (n + m), n):
        raise ValueError(
            f"finite_difference_jacobians: step returned shape {out.shape}, "
            f"expected {(2 * (n + m), n)}"
        )
    jac = (out[: n + m] - out[n + m :]).T / (2 * eps)  # (n, n + m)
    return jac[:, :n], jac[:, n:]


def simulator_jacobians(sim: Simulator, x, u) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's analytic Jacobians of one simulator step at ``x = (q, v)`` (``(2 nv,)``) and
    ``u`` (``(m,)``): ``(A (2 nv, 2 nv), B (2 nv, m))``."""
    x = _vector(x, "x")
    if x.size != 2 * sim.nv:
        raise ValueError(f"simulator_jacobians: x must have shape ({2 * sim.nv},), got {x.shape}")
    _, _, fx, fu = sim.step_derivatives(x[: sim.nv], x[sim.nv :], _vector(u, "u"))
    return fx, fu


def simulator_batch_step(sim: Simulator) -> BatchStep:
    """The simulator's step on batches: ``(X (N, 2 nv), U (N, m)) -> (N, 2 nv)`` (a loop)."""
    nv = sim.nv

    def step(X, U):
        return np.stack([np.concatenate(sim.step(x[:nv], x[nv:], u)) for x, u in zip(X, U)])

    return step


def cartpole_simulator(params: CartPoleParams = GYM_CARTPOLE, dt: float = CARTPOLE_DT):
    """The frictionless Pinocchio cart-pole (force on the cart in N, ``m = 1``)."""
    return Simulator(cartpole_model(params), dt=dt)


def cartpole_linearization(
    params: CartPoleParams = GYM_CARTPOLE, dt: float = CARTPOLE_DT, method: str = "analytic"
) -> tuple[np.ndarray, np.ndarray]:
    """``(A (4, 4), B (4, 1))`` of the cart-pole step about upright at rest, in the
    simulator's order ``[x (m), theta (rad), x_dot (m/s), theta_dot (rad/s)]``, force in N.

    ``method``: ``"analytic"`` (Pinocchio's ABA derivatives) or ``"finite_difference"``.
    """
    sim = cartpole_simulator(params, dt)
    x0, u0 = np.zeros(4), np.zeros(1)
    if method == "analytic":
        return simulator_jacobians(sim, x0, u0)
    if method == "finite_difference":
        return finite_difference_jacobians(simulator_batch_step(sim), x0, u0)
    raise ValueError(
        f"cartpole_linearization: method must be 'analytic' or 'finite_difference', got {method!r}"
    )


def upkie_batch_step(params: UpkieParams | None = None) -> BatchStep:
    """The Upkie-like control step on batches: states ``(N, 4)`` ``[pitch, position, pitch rate,
    velocity]`` and commands ``(N, 1)`` in m/s -> ``(N, 4)`` one control period (5 ms) later."""
    p = params or UpkieParams.from_urdf()

    def step(X, U):
        return np.stack(upkie_substeps(X[:, 0], X[:, 1], X[:, 2], X[:, 3], U[:, 0], p), axis=1)

    return step


def upkie_linearization(
    params: UpkieParams | None = None, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """``(A (4, 4), B (4, 1))`` of the Upkie-like control step about upright at rest, by central
    differences (the step has an implicit servo and a torque clip, inactive near upright)."""
    return finite_difference_jacobians(upkie_batch_step(params), np.zeros(4), np.zeros(1), eps)


# --- Riccati ---------------------------------------------------------------------------------


def riccati_iteration(
    A,
    B,
    Q,
    R,
    discount: float = 1.0,
    *,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
) -> np.ndarray:
    """The discrete algebraic Riccati solution ``P`` (``(n, n)``, symmetric) by iterating the
    Riccati map from ``P = Q`` (module docstring) until the relative change is below ``tol``.

    Args:
        A: ``(n, n)``; B: ``(n, m)``; Q: ``(n, n)`` symmetric positive semi-definite state
            weight; R: ``(m, m)`` symmetric positive-definite control weight.
        discount: ``gamma`` in ``(0, 1]``.

    Raises:
        ValueError: bad shapes or weights; RuntimeError: no convergence (e.g. ``(A, B)`` not
        stabilizable), naming the last change.
    """
    A, B, Q, R = _check_lqr(A, B, Q, R, discount)
    P = Q.copy()
    change = np.inf
    for _ in range(int(max_iterations)):
        P_next = Q + discount * A.T @ P @ A - discount * A.T @ P @ B @ _gain(A, B, R, P, discount)
        P_next = 0.5 * (P_next + P_next.T)
        if not np.all(np.isfinite(P_next)):
            break
        change = np.max(np.abs(P_next - P)) / max(1.0, np.max(np.abs(P_next)))
        P = P_next
        if change <= tol:
            return P
    raise RuntimeError(
        f"riccati_iteration: no convergence in {max_iterations} iterations (last relative "
        f"change {change:.2e}, P diverges past {np.max(np.abs(P)):.2e}); is (A, B) stabilizable?"
    )


def _gain(A, B, R, P, discount):
    """``K = gamma (R + gamma B'PB)^-1 B'PA``, ``(m, n)``."""
    return np.linalg.solve(R + discount * B.T @ P @ B, discount * B.T @ P @ A)


def lqr(A, B, Q, R, discount: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(K (m, n), P (n, n))``: the optimal feedback ``u = -K x`` and cost-to-go ``x'Px``."""
    P = riccati_iteration(A, B, Q, R, discount)
    A, B, Q, R = _check_lqr(A, B, Q, R, discount)
    return _gain(A, B, R, P, discount), P


def _check_lqr(A, B, Q, R, discount):
    A, B, Q, R = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, Q, R))
    n, m = B.shape[0], B.shape[1]
    for name, M, shape in (("A", A, (n, n)), ("Q", Q, (n, n)), ("R", R, (m, m))):
        if M.shape != shape:
            raise ValueError(f"lqr: {name} must have shape {shape} (B is {B.shape}), got {M.shape}")
    if not 0 < discount <= 1:
        raise ValueError(f"lqr: discount must be in (0, 1], got {discount}")
    if not (np.allclose(Q, Q.T) and np.allclose(R, R.T)):
        raise ValueError("lqr: Q and R must be symmetric")
    if np.min(np.linalg.eigvalsh(Q)) < -1e-12 or np.min(np.linalg.eigvalsh(R)) <= 0:
        raise ValueError("lqr: Q must be positive semi-definite and R positive definite")
    return A, B, Q, R


# --- balancers -------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinearFeedback:
    """A batched state feedback ``action = clip(-K obs[:, order] / scale, low, high)``.

    Attributes:
        gain: ``K``, ``(m, n)``, in the model's state order and physical units.
        order: index of each model state entry in the observation (``(n,)``).
        scale: physical units per unit of action (e.g. 10 N for the cart-pole's ``[-1, 1]``).
        low, high: action bounds (the env's action space): a command is saturated, never out
            of range.
    """

    gain: np.ndarray
    order: tuple[int, ...]
    scale: float = 1.0
    low: float = -np.inf
    high: float = np.inf

    def __post_init__(self):
        gain = np.atleast_2d(np.asarray(self.gain, dtype=float))
        if gain.shape[1] != len(self.order):
            raise ValueError(
                f"LinearFeedback: gain {gain.shape} needs {gain.shape[1]} observation indices, "
                f"got order {self.order}"
            )
        if not self.scale > 0 or not self.low < self.high:
            raise ValueError(
                f"LinearFeedback: need scale > 0 and low < high, got {self.scale}, "
                f"[{self.low}, {self.high}]"
            )
        object.__setattr__(self, "gain", gain)

    def __call__(self, obs) -> np.ndarray:
        """Actions ``(B, m)`` (float32) for observations ``(B, obs_dim)``."""
        obs = np.asarray(obs, dtype=float)
        if obs.ndim != 2 or obs.shape[1] <= max(self.order):
            raise ValueError(
                f"LinearFeedback: observations must have shape (B, >{max(self.order)}), "
                f"got {obs.shape}"
            )
        action = -obs[:, list(self.order)] @ self.gain.T / self.scale
        return np.clip(action, self.low, self.high).astype(np.float32)


def cartpole_balancer(Q=CARTPOLE_Q, R=CARTPOLE_R, params: CartPoleParams = GYM_CARTPOLE):
    """LQR of the Pinocchio cart-pole for ``course/CartPoleContinuous-v0``: observations in
    Gymnasium's order, actions in ``[-1, 1]`` (force ``10 a`` N)."""
    A, B = cartpole_linearization(params)
    K, _ = lqr(A, B, Q, R)
    return LinearFeedback(K, GYM_TO_PINOCCHIO, CARTPOLE_FORCE, -1.0, 1.0)


def upkie_balancer(Q=UPKIE_Q, R=UPKIE_R, params: UpkieParams | None = None):
    """LQR of the Upkie-like model for ``course/UpkieLike-v0``: actions are ground-velocity
    commands in m/s, saturated at +-3 m/s."""
    A, B = upkie_linearization(params)
    K, _ = lqr(A, B, Q, R)
    return LinearFeedback(K, (0, 1, 2, 3), 1.0, -MAX_GROUND_VELOCITY, MAX_GROUND_VELOCITY)


def _vector(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {a.shape}")
    return a
