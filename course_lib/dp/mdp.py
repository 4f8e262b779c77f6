"""Finite Markov decision processes with a sparse, fixed-fan-out transition model.

Each (state, action) pair leads to at most ``K`` next states, stored as two dense arrays:

- ``next_index[s, a, k]`` (int32): the ``k``-th possible next state of taking ``a`` in ``s``,
- ``weights[s, a, k]`` (float32 or float64): its probability (rows sum to one over ``k``).

A Bellman backup is then ``Q[s, a] = R[s, a] + gamma * sum_k weights[s, a, k] * V[next_index[s, a, k]]``,
a gather followed by a short weighted sum. For a grid discretization with multilinear interpolation
every pair has exactly ``K = 2**d`` neighbours, so this layout has no padding and no per-row pointer
array: a sweep streams ``next_index`` and ``weights`` once, which makes it memory-bandwidth-bound
(see :mod:`course_lib.dp.kernels` for the measured comparison with scipy's CSR format). Pairs with
fewer than ``K`` successors pad with weight 0 (and any valid index).

Terminal states do not bootstrap: their value is their reward, ``Q[s, a] = R[s, a]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

ROW_SUM_TOL = {np.dtype(np.float32): 1e-5, np.dtype(np.float64): 1e-9}


@dataclass(frozen=True, eq=False)
class FiniteMDP:
    """A finite MDP: ``S`` states, ``A`` actions, at most ``K`` successors per (state, action).

    Attributes:
        next_index: ``(S, A, K)`` int32 successor states.
        weights: ``(S, A, K)`` float32/float64 transition probabilities, each ``[s, a, :]`` sums to 1.
        rewards: ``(S, A)`` float64 expected reward of taking ``a`` in ``s``.
        discount: ``gamma`` in ``[0, 1)``, or 1 when every state can reach a terminal state.
        terminal: ``(S,)`` bool; a terminal state's value is its reward (no bootstrapping).

    The constructor validates everything and raises ``ValueError`` saying what is wrong.
    """

    next_index: np.ndarray
    weights: np.ndarray
    rewards: np.ndarray
    discount: float
    terminal: np.ndarray | None = None

    def __post_init__(self):
        idx = np.asarray(self.next_index)
        if idx.ndim != 3:
            raise ValueError(f"FiniteMDP: next_index must have shape (S, A, K), got {idx.shape}")
        if not np.issubdtype(idx.dtype, np.integer):
            raise TypeError(f"FiniteMDP: next_index must hold integers, got dtype {idx.dtype}")
        S, A, K = idx.shape
        w = np.asarray(self.weights)
        if w.dtype not in (np.float32, np.float64):
            w = w.astype(np.float64)
        R = np.asarray(self.rewards, dtype=np.float64)
        term = np.zeros(S, bool) if self.terminal is None else np.asarray(self.terminal)
        if w.shape != idx.shape:
            raise ValueError(
                f"FiniteMDP: weights shape {w.shape} differs from next_index shape {idx.shape}"
            )
        if R.shape != (S, A):
            raise ValueError(f"FiniteMDP: rewards must have shape (S, A) = {(S, A)}, got {R.shape}")
        if term.shape != (S,) or term.dtype != bool:
            raise ValueError(
                f"FiniteMDP: terminal must be a bool array of shape ({S},), got {term.dtype} {term.shape}"
            )
        if idx.size and (idx.min() < 0 or idx.max() >= S):
            bad = np.argwhere((idx < 0) | (idx >= S))[0]
            raise ValueError(
                f"FiniteMDP: next_index{tuple(bad)} = {idx[tuple(bad)]} is not a state in [0, {S})"
            )
        if not np.all(np.isfinite(w)) or not np.all(np.isfinite(R)):
            raise ValueError("FiniteMDP: weights and rewards must be finite (found NaN or inf)")
        if np.any(w < 0):
            bad = np.argwhere(w < 0)[0]
            raise ValueError(
                f"FiniteMDP: negative transition probability {w[tuple(bad)]:.3g} at (state, action, k) = {tuple(bad)}"
            )
        row_sums = w.sum(axis=-1, dtype=np.float64)
        err = np.abs(row_sums - 1.0)
        if err.size and err.max() > ROW_SUM_TOL[w.dtype]:
            s, a = np.unravel_index(np.argmax(err), err.shape)
            raise ValueError(
                f"FiniteMDP: transition probabilities of (state {s}, action {a}) sum to "
                f"{row_sums[s, a]:.6g}, not 1"
            )
        gamma = float(self.discount)
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(
                f"FiniteMDP: discount must be in [0, 1) (or 1 with reachable terminal states), got {gamma}"
            )
        object.__setattr__(self, "next_index", np.ascontiguousarray(idx, dtype=np.int32))
        object.__setattr__(self, "weights", np.ascontiguousarray(w))
        object.__setattr__(self, "rewards", np.ascontiguousarray(R))
        object.__setattr__(self, "terminal", np.ascontiguousarray(term))
        object.__setattr__(self, "discount", gamma)
        if gamma == 1.0:
            self._check_terminal_reachable()

    @property
    def num_states(self) -> int:
        return self.next_index.shape[0]

    @property
    def num_actions(self) -> int:
        return self.next_index.shape[1]

    @property
    def fan_out(self) -> int:
        """``K``, the number of stored successors per (state, action)."""
        return self.next_index.shape[2]

    def model_bytes(self) -> int:
        """Bytes of ``next_index``, ``weights`` and ``rewards``: what one sweep must stream."""
        return self.next_index.nbytes + self.weights.nbytes + self.rewards.nbytes

    def with_discount(self, discount: float) -> FiniteMDP:
        """The same MDP with another discount (validated)."""
        return FiniteMDP(self.next_index, self.weights, self.rewards, discount, self.terminal)

    @classmethod
    def from_dense(cls, P, R, discount: float, terminal=None) -> FiniteMDP:
        """Build from a dense ``P[a, s, s']`` (``(A, S, S)``) and rewards ``R[s, a]`` (``(S, A)``).

        Handy for small examples and tests; ``K`` becomes the largest number of successors.
        """
        P = np.asarray(P, dtype=np.float64)
        if P.ndim != 3 or P.shape[1] != P.shape[2]:
            raise ValueError(f"FiniteMDP.from_dense: P must have shape (A, S, S), got {P.shape}")
        if np.any(P < 0):
            a, s, t = np.argwhere(P < 0)[0]
            raise ValueError(
                f"FiniteMDP: negative transition probability {P[a, s, t]:.3g} from state {s} to {t} under action {a}"
            )
        P = P.transpose(1, 0, 2)  # (S, A, S)
        K = max(1, int((P > 0).sum(axis=-1).max()))
        order = np.argsort(~(P > 0), axis=-1, kind="stable")[..., :K]
        weights = np.take_along_axis(P, order, axis=-1)
        return cls(order.astype(np.int32), weights, R, discount, terminal)

    def to_dense(self) -> np.ndarray:
        """Dense ``P[a, s, s']``, ``(A, S, S)`` (small MDPs only)."""
        S, A, K = self.next_index.shape
        P = np.zeros((S, A, S))
        s = np.broadcast_to(np.arange(S)[:, None, None], self.next_index.shape)
        a = np.broadcast_to(np.arange(A)[None, :, None], self.next_index.shape)
        np.add.at(P, (s, a, self.next_index), self.weights)
        return P.transpose(1, 0, 2)

    def to_csr(self, dtype=np.float64) -> sp.csr_matrix:
        """The ``(S * A, S)`` state-action transition matrix, row ``s * A + a`` (QuantEcon's layout)."""
        S, A, K = self.next_index.shape
        return sp.csr_matrix(
            (
                self.weights.reshape(-1).astype(dtype),
                self.next_index.reshape(-1),
                np.arange(0, S * A * K + 1, K, dtype=np.int64),
            ),
            shape=(S * A, S),
        )

    def policy_matrix(self, policy: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """``(P_pi, R_pi)``: the ``(S, S)`` CSR transition matrix and ``(S,)`` rewards of ``policy``.

        Rows of terminal states are zero (they do not bootstrap).
        """
        policy = self.check_policy(policy)
        S, K = self.num_states, self.fan_out
        s = np.arange(S)
        w = self.weights[s, policy].astype(np.float64) * ~self.terminal[:, None]
        P = sp.csr_matrix(
            (w.reshape(-1), self.next_index[s, policy].reshape(-1), np.arange(0, S * K + 1, K)),
            shape=(S, S),
        )
        P.sum_duplicates()
        return P, self.rewards[s, policy]

    def check_policy(self, policy) -> np.ndarray:
        """Validate a deterministic policy: ``(S,)`` integers in ``[0, A)``."""
        policy = np.asarray(policy)
        if policy.shape != (self.num_states,) or not np.issubdtype(policy.dtype, np.integer):
            raise ValueError(
                f"a policy must be an integer array of shape ({self.num_states},), got "
                f"{policy.dtype} {policy.shape}"
            )
        if policy.size and (policy.min() < 0 or policy.max() >= self.num_actions):
            raise ValueError(
                f"policy actions must lie in [0, {self.num_actions}), got {policy.min()}..{policy.max()}"
            )
        return policy

    def check_values(self, V, what: str = "V") -> np.ndarray:
        """Validate a value vector: ``(S,)`` finite floats."""
        V = np.asarray(V, dtype=np.float64)
        if V.shape != (self.num_states,):
            raise ValueError(f"{what} must have shape ({self.num_states},), got {V.shape}")
        if not np.all(np.isfinite(V)):
            raise ValueError(f"{what} must be finite (found NaN or inf)")
        return V

    def states_never_terminating(self, policy=None) -> np.ndarray:
        """States ``(m,)`` int from which no terminal state can be reached: by any action
        (``policy=None``), or by following the deterministic ``policy`` ``(S,)``.

        With a discount of 1 their values are not finite (or not defined): a solver refuses them.
        """
        S, A, K = self.next_index.shape
        if policy is None:
            src = np.repeat(np.arange(S), A * K)
            dst, w = self.next_index.reshape(-1), self.weights.reshape(-1)
        else:
            policy = self.check_policy(policy)
            s = np.arange(S)
            src = np.repeat(s, K)
            dst, w = self.next_index[s, policy].reshape(-1), self.weights[s, policy].reshape(-1)
        keep = w > 0
        src, dst = src[keep], dst[keep]
        # reverse graph from a virtual source linked to every terminal state
        rows = np.concatenate([dst, np.full(self.terminal.sum(), S)])
        cols = np.concatenate([src, np.flatnonzero(self.terminal)])
        graph = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(S + 1, S + 1))
        reached = csgraph.breadth_first_order(graph, S, directed=True, return_predecessors=False)
        return np.setdiff1d(np.arange(S), reached)

    def proper_policy(self) -> np.ndarray:
        """A deterministic policy ``(S,)`` under which every state reaches a terminal state with
        probability 1: in each state, an action with a successor one step closer to the terminal
        states (raises ``ValueError`` if some state cannot reach one at all)."""
        self._check_terminal_reachable()
        S, A, K = self.next_index.shape
        distance = np.full(S, np.inf)
        distance[self.terminal] = 0.0
        for d in range(1, S + 1):  # breadth-first, over every (state, action) pair at once
            succ = np.where(self.weights > 0, distance[self.next_index], np.inf).min(axis=-1)
            closer = (succ == d - 1) & ~np.isfinite(distance)[:, None]
            newly = closer.any(axis=1)
            if not newly.any():
                break
            distance[newly] = d
        succ = np.where(self.weights > 0, distance[self.next_index], np.inf).min(axis=-1)
        policy = np.argmin(succ, axis=1)  # a successor at distance d - 1 (terminals: any action)
        return policy.astype(np.int64)

    def _check_terminal_reachable(self):
        if not self.terminal.any():
            raise ValueError(
                "FiniteMDP: a discount of 1 needs terminal states (values would be infinite); "
                "use a discount in [0, 1) or mark terminal states"
            )
        stuck = self.states_never_terminating()
        if stuck.size:
            raise ValueError(
                f"FiniteMDP: with a discount of 1, {stuck.size} state(s) cannot reach a terminal "
                f"state (e.g. state {stuck[0]}); their values would be infinite"
            )
