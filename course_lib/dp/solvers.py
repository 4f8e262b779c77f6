"""Value iteration, Q-value iteration, policy evaluation, policy iteration and modified policy iteration.

All solvers work on a :class:`course_lib.dp.mdp.FiniteMDP` and sweep every state at once (compiled
kernels of :mod:`course_lib.dp.kernels`). Values are in reward units (e.g. the negative cost of the
pendulum), one entry per state.

Stopping rules. ``tol`` is the **guaranteed error** of the returned values, ``||V - V*||_inf <= tol``
(reward units), as in lab 2 — not the size of the last step. With the Bellman operator ``T`` a
``gamma``-contraction in the sup-norm, after ``V_{k+1} = T V_k``:

- ``"sup"``: ``||V_{k+1} - V*||_inf <= gamma / (1 - gamma) ||V_{k+1} - V_k||_inf``, so stop when
  ``||V_{k+1} - V_k||_inf <= tol (1 - gamma) / gamma`` (then the residual
  ``||T V_{k+1} - V_{k+1}|| <= tol (1 - gamma)`` too).
- ``"span"`` (no terminal states): return ``V_k + mid(T V_k - V_k) / (1 - gamma)``. Adding a
  constant ``c`` to ``V`` adds ``gamma c`` to ``T V``, so the shifted vector has Bellman residual
  exactly ``r = span(T V_k - V_k) / 2`` and error at most ``r / (1 - gamma)``: stop when
  ``r <= tol (1 - gamma)``. The span contracts at the rate the controlled chain mixes, often much
  faster than ``gamma`` (MacQueen's bounds; relative value iteration).
- With ``gamma = 1`` (episodic MDPs with terminal states) there is no contraction bound: ``tol``
  is then the threshold of the sup-norm step itself, and ``error_bound`` is inf.

Discount 1. :class:`~course_lib.dp.mdp.FiniteMDP` refuses an MDP in which some state cannot reach
a terminal state by any action. A *policy* may still never terminate from some states (a loop):
exact policy evaluation refuses it with one ``ValueError`` naming a state (a singular system),
policy iteration starts from a policy that terminates when the greedy one does not
(:meth:`~course_lib.dp.mdp.FiniteMDP.proper_policy`), and value iteration that has not converged
within its budget while its greedy policy loops raises ``ValueError`` (values that grow without
bound: a cycle of positive reward). Nothing is written to stderr.

:func:`stopping_threshold` gives the threshold on the stopping quantity for a ``tol``.

Every result carries the Bellman residual of the returned values, measured by one extra sweep.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from course_lib.dp import kernels
from course_lib.dp.mdp import FiniteMDP

STOPPING_RULES = ("sup", "span")


@dataclass
class DPResult:
    """The outcome of a dynamic-programming solver.

    Attributes:
        values: ``(S,)`` value estimate.
        policy: ``(S,)`` int, greedy with respect to ``values``.
        iterations: Bellman sweeps (value iteration) or improvement steps (policy iteration).
        residuals: ``(iterations,)`` stopping quantity of each iteration (sup-norm of the change,
            or half the span of ``T V - V``).
        residual: ``||T values - values||_inf`` of the returned values.
        error_bound: a guaranteed bound on ``||values - V*||_inf`` (inf when ``gamma = 1``).
        converged: whether the stopping rule was met within the iteration budget.
        seconds: wall-clock time of the solve.
        q_values: ``(S, A)`` Q-values (Q-value iteration only).
    """

    values: np.ndarray
    policy: np.ndarray
    iterations: int
    residuals: np.ndarray
    residual: float
    error_bound: float
    converged: bool
    seconds: float
    q_values: np.ndarray | None = None


def bellman_backup(mdp: FiniteMDP, V: np.ndarray) -> np.ndarray:
    """Q-values ``(S, A)`` of acting once then following ``V``: ``R + gamma P V`` (terminals: ``R``)."""
    V = mdp.check_values(V)
    Q = np.empty((mdp.num_states, mdp.num_actions))
    kernels.bellman_q(mdp.next_index, mdp.weights, mdp.rewards, mdp.discount, mdp.terminal, V, Q)
    return Q


def bellman_optimality(mdp: FiniteMDP, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(T V, greedy policy)``: ``(S,)`` float and ``(S,)`` int, in one fused sweep."""
    V = mdp.check_values(V)
    TV = np.empty(mdp.num_states)
    policy = np.empty(mdp.num_states, dtype=np.int64)
    _sweep(mdp, V, TV, policy)
    return TV, policy


def greedy_policy(mdp: FiniteMDP, V: np.ndarray) -> np.ndarray:
    """``argmax_a Q[s, a]`` for ``Q = bellman_backup(mdp, V)``: ``(S,)`` int (first maximizer)."""
    return bellman_optimality(mdp, V)[1]


def bellman_residual(mdp: FiniteMDP, V: np.ndarray) -> float:
    """``||T V - V||_inf``: zero exactly at the optimal values."""
    TV, _ = bellman_optimality(mdp, V)
    return float(np.max(np.abs(TV - V))) if V.size else 0.0


def value_iteration(
    mdp: FiniteMDP,
    tol: float = 1e-6,
    *,
    max_iterations: int = 100_000,
    V0: np.ndarray | None = None,
    stopping: str = "sup",
    callback: Callable[[int, np.ndarray], None] | None = None,
) -> DPResult:
    """Iterate ``V <- T V`` until the stopping rule (module docstring) holds at ``tol``.

    Args:
        mdp: the MDP.
        tol: guaranteed error ``||V - V*||_inf`` of the returned values, reward units (module
            docstring; with ``gamma = 1``, the threshold of the sup-norm step).
        max_iterations: sweep budget; ``converged`` is False when it runs out.
        V0: ``(S,)`` initial values (default zeros).
        stopping: ``"sup"`` or ``"span"`` (the latter only without terminal states and with gamma < 1).
        callback: ``callback(k, V_k)`` after each sweep (e.g. to record the error to V*).
    """
    _check_solver_args(mdp, tol, max_iterations, stopping)
    threshold = stopping_threshold(mdp, tol, stopping)
    start = time.perf_counter()
    V = np.zeros(mdp.num_states) if V0 is None else mdp.check_values(V0, "V0").copy()
    TV = np.empty_like(V)
    policy = np.empty(mdp.num_states, dtype=np.int64)
    residuals = []
    converged = False
    for k in range(1, max_iterations + 1):  # noqa: B007 (k is returned)
        _sweep(mdp, V, TV, policy)
        diff = TV - V
        if stopping == "sup":
            r = float(np.max(np.abs(diff)))
            V, TV = TV, V
        else:
            lo, hi = float(diff.min()), float(diff.max())
            r = (hi - lo) / 2
            if r <= threshold:
                V = V + (lo + hi) / 2 / (1 - mdp.discount)
            else:
                V, TV = TV, V
        residuals.append(r)
        if callback is not None:
            callback(k, V)
        if r <= threshold:
            converged = True
            break
    _check_bounded(mdp, V, converged, "value_iteration")
    return _finish(mdp, V, k, residuals, converged, start, stopping)


def q_value_iteration(
    mdp: FiniteMDP,
    tol: float = 1e-6,
    *,
    max_iterations: int = 100_000,
    Q0: np.ndarray | None = None,
) -> DPResult:
    """Iterate ``Q <- R + gamma P max_a' Q`` until ``||Q - Q*||_inf <= tol`` is guaranteed.

    (That is, until ``||Q_{k+1} - Q_k||_inf <= tol (1 - gamma) / gamma``; see the module docstring.)

    Returns a :class:`DPResult` whose ``q_values`` is ``(S, A)`` and ``values = q_values.max(1)``.
    """
    _check_solver_args(mdp, tol, max_iterations, "sup")
    threshold = stopping_threshold(mdp, tol, "sup")
    start = time.perf_counter()
    S, A = mdp.num_states, mdp.num_actions
    Q = np.zeros((S, A)) if Q0 is None else np.array(Q0, dtype=float)
    if Q.shape != (S, A):
        raise ValueError(f"Q0 must have shape ({S}, {A}), got {Q.shape}")
    Q_new = np.empty_like(Q)
    residuals = []
    converged = False
    for k in range(1, max_iterations + 1):  # noqa: B007 (k is returned)
        kernels.bellman_q(
            mdp.next_index,
            mdp.weights,
            mdp.rewards,
            mdp.discount,
            mdp.terminal,
            Q.max(axis=1),
            Q_new,
        )
        r = float(np.max(np.abs(Q_new - Q)))
        Q, Q_new = Q_new, Q
        residuals.append(r)
        if r <= threshold:
            converged = True
            break
    _check_bounded(mdp, Q.max(axis=1), converged, "q_value_iteration")
    result = _finish(mdp, Q.max(axis=1), k, residuals, converged, start, "sup")
    result.q_values = Q
    return result


def policy_evaluation(
    mdp: FiniteMDP,
    policy: np.ndarray,
    *,
    method: str = "exact",
    tol: float = 1e-10,
    max_iterations: int = 1_000_000,
    V0: np.ndarray | None = None,
) -> np.ndarray:
    """Values ``(S,)`` of a deterministic ``policy`` (``(S,)`` int).

    ``method="exact"`` solves the sparse linear system ``(I - gamma P_pi) V = R_pi`` (SuperLU);
    ``method="iterative"`` repeats ``V <- T_pi V`` until the sup-norm change is at most ``tol``.
    With ``gamma = 1`` the policy must reach a terminal state (otherwise the system is singular).
    """
    policy = mdp.check_policy(policy).astype(np.int64)
    if method not in ("exact", "iterative"):
        raise ValueError(
            f"policy_evaluation: method must be 'exact' or 'iterative', got {method!r}"
        )
    if method == "exact" and mdp.discount >= 1.0:
        _check_policy_terminates(mdp, policy, "policy_evaluation")  # else a singular system
    if method == "exact":
        P, R = mdp.policy_matrix(policy)
        A = (sp.identity(mdp.num_states, format="csc") - mdp.discount * P).tocsc()
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", spla.MatrixRankWarning)
            V = spla.spsolve(A, R)
        if not np.all(np.isfinite(V)):
            raise ValueError(
                "policy_evaluation: singular system (with gamma = 1, does the policy reach a terminal state?)"
            )
        return np.asarray(V, dtype=float)
    V = np.zeros(mdp.num_states) if V0 is None else mdp.check_values(V0, "V0").copy()
    out = np.empty_like(V)
    for _ in range(max_iterations):
        _policy_sweep(mdp, policy, V, out)
        change = float(np.max(np.abs(out - V))) if V.size else 0.0
        V, out = out, V
        if change <= tol:
            return V
    raise RuntimeError(f"policy_evaluation: no convergence to {tol:g} in {max_iterations} sweeps")


def policy_iteration(
    mdp: FiniteMDP,
    *,
    policy0: np.ndarray | None = None,
    max_iterations: int = 1_000,
    evaluation: str = "exact",
) -> DPResult:
    """Alternate exact policy evaluation and greedy improvement until the policy is stable.

    Improvement keeps the current action unless another one is better by more than 1e-12 (no
    cycling between ties). ``residuals`` holds the number of changed actions per iteration.

    With ``gamma = 1`` the default start is the greedy policy of zero values where it reaches a
    terminal state, and a step toward the terminal states where it does not (module docstring);
    a ``policy0`` that never terminates from some state, or an improvement that leads to one
    (values without bound), raises ``ValueError``.
    """
    if int(max_iterations) < 1:
        raise ValueError(
            f"policy_iteration: max_iterations must be at least 1, got {max_iterations}"
        )
    start = time.perf_counter()
    policy = (
        greedy_policy(mdp, np.zeros(mdp.num_states))
        if policy0 is None
        else mdp.check_policy(policy0).astype(np.int64).copy()
    )
    if policy0 is None and mdp.discount >= 1.0:
        looping = mdp.states_never_terminating(policy)
        if looping.size:  # the greedy start loops there: step toward the terminals instead
            policy[looping] = mdp.proper_policy()[looping]
    changes = []
    converged = False
    s = np.arange(mdp.num_states)
    for k in range(1, max_iterations + 1):  # noqa: B007 (k is returned)
        V = policy_evaluation(mdp, policy, method=evaluation)
        Q = bellman_backup(mdp, V)
        best = Q.argmax(axis=1)
        improve = Q[s, best] > Q[s, policy] + 1e-12 * np.maximum(1.0, np.abs(Q[s, policy]))
        changes.append(int(improve.sum()))
        if not improve.any():
            converged = True
            break
        policy = np.where(improve, best, policy)
        if mdp.discount >= 1.0 and mdp.states_never_terminating(policy).size:
            state = int(mdp.states_never_terminating(policy)[0])
            raise ValueError(
                "policy_iteration: with a discount of 1 the improved policy never reaches a "
                f"terminal state from state {state} and earns more there: the values grow "
                "without bound (a cycle of positive reward that avoids the terminal states)"
            )
    result = _finish(mdp, V, k, changes, converged, start, "exact")
    result.policy = policy
    return result


def modified_policy_iteration(
    mdp: FiniteMDP,
    tol: float = 1e-6,
    *,
    sweeps: int = 20,
    max_iterations: int = 100_000,
    V0: np.ndarray | None = None,
    stopping: str = "sup",
) -> DPResult:
    """Greedy step, then ``sweeps`` sweeps of ``T_pi`` (partial evaluation), repeated.

    ``sweeps = 0`` is value iteration; ``sweeps -> inf`` is policy iteration. The stopping rule is
    tested on the greedy step ``T V - V`` as in :func:`value_iteration`.
    """
    _check_solver_args(mdp, tol, max_iterations, stopping)
    if sweeps < 0:
        raise ValueError(f"sweeps must be >= 0, got {sweeps}")
    threshold = stopping_threshold(mdp, tol, stopping)
    start = time.perf_counter()
    V = np.zeros(mdp.num_states) if V0 is None else mdp.check_values(V0, "V0").copy()
    U = np.empty_like(V)
    tmp = np.empty_like(V)
    policy = np.empty(mdp.num_states, dtype=np.int64)
    residuals = []
    converged = False
    for k in range(1, max_iterations + 1):  # noqa: B007 (k is returned)
        _sweep(mdp, V, U, policy)
        diff = U - V
        if stopping == "sup":
            r = float(np.max(np.abs(diff)))
            if r <= threshold:
                V = U
        else:
            lo, hi = float(diff.min()), float(diff.max())
            r = (hi - lo) / 2
            if r <= threshold:
                V = V + (lo + hi) / 2 / (1 - mdp.discount)
        residuals.append(r)
        if r <= threshold:
            converged = True
            break
        if sweeps:
            idx, w, r, g = _policy_arrays(mdp, policy)
            for _ in range(sweeps):
                kernels.policy_sweep(idx, w, r, g, U, tmp)
                U, tmp = tmp, U
        V, U = U, V
    _check_bounded(mdp, V, converged, "modified_policy_iteration")
    return _finish(mdp, V, k, residuals, converged, start, stopping)


# ----------------------------------------------------------------------------------------------


def _sweep(mdp: FiniteMDP, V, out_V, out_policy):
    kernels.bellman_max(
        mdp.next_index, mdp.weights, mdp.rewards, mdp.discount, mdp.terminal, V, out_V, out_policy
    )


def _policy_sweep(mdp: FiniteMDP, policy, V, out_V):
    kernels.bellman_policy(
        mdp.next_index, mdp.weights, mdp.rewards, mdp.discount, mdp.terminal, policy, V, out_V
    )


def _policy_arrays(mdp: FiniteMDP, policy):
    """Compact ``(S, K)`` successors and weights, ``(S,)`` rewards and discounts of ``policy``."""
    s = np.arange(mdp.num_states)
    discounts = np.where(mdp.terminal, 0.0, mdp.discount)
    return mdp.next_index[s, policy], mdp.weights[s, policy], mdp.rewards[s, policy], discounts


def stopping_threshold(mdp: FiniteMDP, tol: float, stopping: str = "sup") -> float:
    """The value of the stopping quantity (sup-norm step, or half-span) that guarantees ``tol``.

    ``tol (1 - gamma) / gamma`` for ``"sup"``, ``tol (1 - gamma)`` for ``"span"``, ``tol`` when
    ``gamma = 1`` (no guarantee then) or ``gamma = 0`` (one sweep is exact).
    """
    gamma = float(mdp.discount)
    if gamma >= 1 or gamma <= 0:
        return float(tol)
    return float(tol) * (1 - gamma) / (gamma if stopping == "sup" else 1.0)


def _check_policy_terminates(mdp: FiniteMDP, policy, where: str) -> None:
    """With a discount of 1, raise ``ValueError`` if ``policy`` never terminates from a state."""
    looping = mdp.states_never_terminating(policy)
    if looping.size:
        raise ValueError(
            f"{where}: with a discount of 1, the policy never reaches a terminal state from "
            f"{looping.size} state(s) (e.g. state {int(looping[0])}): its values there are "
            "infinite or undetermined (the system (I - P_pi) V = R_pi is singular); evaluate a "
            "policy that terminates, or use a discount below 1"
        )


def _check_bounded(mdp: FiniteMDP, V, converged: bool, where: str) -> None:
    """With a discount of 1, a run that did not converge and whose greedy policy never reaches a
    terminal state from some state has, there, values that grow without bound (a cycle of
    positive reward): raise ``ValueError`` naming a state instead of returning them."""
    if converged or mdp.discount < 1.0:
        return
    looping = mdp.states_never_terminating(greedy_policy(mdp, V))
    if looping.size:
        raise ValueError(
            f"{where}: with a discount of 1 the values did not converge, and from "
            f"{looping.size} state(s) (e.g. state {int(looping[0])}, value {V[looping[0]]:.3g}) "
            "the greedy policy never reaches a terminal state: a cycle of positive reward makes "
            "the values grow without bound; use a discount below 1 or make the cycle costly"
        )


def _check_solver_args(mdp: FiniteMDP, tol: float, max_iterations: int, stopping: str):
    if not isinstance(mdp, FiniteMDP):
        raise TypeError(f"expected a FiniteMDP, got {type(mdp).__name__}")
    if not tol > 0:
        raise ValueError(f"tol must be positive, got {tol}")
    if int(max_iterations) < 1:
        raise ValueError(f"max_iterations must be at least 1, got {max_iterations}")
    if stopping not in STOPPING_RULES:
        raise ValueError(f"stopping must be one of {STOPPING_RULES}, got {stopping!r}")
    if stopping == "span" and (mdp.terminal.any() or mdp.discount >= 1):
        raise ValueError(
            "the span stopping rule needs gamma < 1 and no terminal states (a constant shift of V "
            "then shifts T V by gamma times the constant); use stopping='sup'"
        )


def _finish(mdp, V, iterations, residuals, converged, start, stopping) -> DPResult:
    """Greedy policy and measured residual of the returned values (one extra sweep)."""
    V = np.ascontiguousarray(V, dtype=float)
    TV, policy = bellman_optimality(mdp, V)
    residual = float(np.max(np.abs(TV - V))) if V.size else 0.0
    gamma = mdp.discount
    # ||V - V*|| <= ||T V - V|| / (1 - gamma), and after a sup-norm stop also gamma/(1-gamma) r_k
    bound = residual / (1 - gamma) if gamma < 1 else np.inf
    if stopping == "sup" and residuals and gamma < 1 and converged:
        bound = min(bound, gamma / (1 - gamma) * residuals[-1])
    return DPResult(
        values=V,
        policy=policy,
        iterations=int(iterations),
        residuals=np.asarray(residuals, dtype=float),
        residual=residual,
        error_bound=float(bound),
        converged=converged,
        seconds=time.perf_counter() - start,
    )
