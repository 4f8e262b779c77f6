"""Compiled Bellman sweeps over the ``(S, A, K)`` layout of :class:`course_lib.dp.mdp.FiniteMDP`.

Why compiled loops and not numpy or scipy. On the 10^6-state pendulum grid (5 actions, K = 4,
float32 weights) one sweep ``V <- max_a (R + gamma P V)`` measured here (2-core Xeon, 2026-12):

====================================================  ==========
numpy gather ``(w * V[idx]).sum(-1)`` then ``max``     ~270 ms
numpy gather, K-major and chunked in cache             ~62 ms
scipy CSR ``(S A, S)`` mat-vec then ``max``            ~53 ms
numba, fused gather + sum + max, 1 thread              ~30 ms
numba, fused, ``prange`` over states (2 threads)       ~22 ms (idle machine)
====================================================  ==========

numpy materializes ``V[idx]`` and its products (several ``S A K`` temporaries), so it moves three
to five times the bytes of the model; CSR also stores float64 weights and a row pointer and writes
``S A`` Q-values before the max. The fused loop reads each index and weight once and writes only
``V``: it is the one that reaches a sizeable fraction of the memory bandwidth (see
:mod:`course_lib.dp.bench`). numba is already a dependency of QuantEcon. The kernels are cached on
disk (the serial ones), so their compilation (about 1 s) is paid once per machine.

Terminal states (``terminal[s]`` true) do not bootstrap: their Q-values are their rewards.
"""

from __future__ import annotations

import numba
import numpy as np

PARALLEL_MIN_ENTRIES = 4_000_000
"""Models with at least this many ``S * A * K`` entries use the 2-thread kernels. Smaller sweeps
take under a millisecond serially, and on a shared machine a parallel sweep waits for the
slowest thread (measured: median 8 ms instead of 0.7 ms at 201 x 201 with the other core busy)."""


def _bellman_max(next_index, weights, rewards, discount, terminal, V, out_V, out_policy):
    """``out_V[s] = max_a Q[s, a]`` and ``out_policy[s] = argmax_a Q[s, a]`` (first maximizer)."""
    S, A, K = next_index.shape
    for s in numba.prange(S):
        best = -np.inf
        best_a = 0
        gamma = 0.0 if terminal[s] else discount
        for a in range(A):
            acc = 0.0
            for k in range(K):
                acc += weights[s, a, k] * V[next_index[s, a, k]]
            q = rewards[s, a] + gamma * acc
            if q > best:
                best = q
                best_a = a
        out_V[s] = best
        out_policy[s] = best_a


def _bellman_max_k4(next_index, weights, rewards, discount, terminal, V, out_V, out_policy):
    """:func:`_bellman_max` unrolled for ``K = 4`` (bilinear grids): about 10 % faster sweeps."""
    S, A, K = next_index.shape
    for s in numba.prange(S):
        best = -np.inf
        best_a = 0
        gamma = 0.0 if terminal[s] else discount
        for a in range(A):
            w = weights[s, a]
            i = next_index[s, a]
            acc = (w[0] * V[i[0]] + w[1] * V[i[1]]) + (w[2] * V[i[2]] + w[3] * V[i[3]])
            q = rewards[s, a] + gamma * acc
            if q > best:
                best = q
                best_a = a
        out_V[s] = best
        out_policy[s] = best_a


def _bellman_q(next_index, weights, rewards, discount, terminal, V, out_Q):
    """``out_Q[s, a] = R[s, a] + gamma * sum_k w[s, a, k] V[idx[s, a, k]]`` (``(S, A)``)."""
    S, A, K = next_index.shape
    for s in numba.prange(S):
        gamma = 0.0 if terminal[s] else discount
        for a in range(A):
            acc = 0.0
            for k in range(K):
                acc += weights[s, a, k] * V[next_index[s, a, k]]
            out_Q[s, a] = rewards[s, a] + gamma * acc


def _bellman_policy(next_index, weights, rewards, discount, terminal, policy, V, out_V):
    """``out_V[s] = Q[s, policy[s]]``: one sweep of policy evaluation (``T_pi V``)."""
    S, A, K = next_index.shape
    for s in numba.prange(S):
        a = policy[s]
        gamma = 0.0 if terminal[s] else discount
        acc = 0.0
        for k in range(K):
            acc += weights[s, a, k] * V[next_index[s, a, k]]
        out_V[s] = rewards[s, a] + gamma * acc


def _policy_sweep(next_index, weights, rewards, discounts, V, out_V):
    """``out_V[s] = r[s] + discounts[s] * sum_k w[s, k] V[idx[s, k]]`` on a policy's own arrays."""
    S, K = next_index.shape
    for s in numba.prange(S):
        acc = 0.0
        for k in range(K):
            acc += weights[s, k] * V[next_index[s, k]]
        out_V[s] = rewards[s] + discounts[s] * acc


# Reassociation lets LLVM schedule the short sums freely; no "nnan"/"ninf", since the max starts at -inf.
_FASTMATH = {"reassoc", "contract", "nsz", "arcp"}


def _compile(fn, parallel: bool):
    # numba's disk cache keys on the Python function and the signature, not on the compile flags:
    # caching both variants of one function would let one load the other's machine code. Only the
    # serial kernels (the ones small problems use) are cached.
    return numba.njit(nogil=True, cache=not parallel, parallel=parallel, fastmath=_FASTMATH)(fn)


def _unsigned(index: np.ndarray) -> np.ndarray:
    """View validated (non-negative) int32 indices as uint32: numba then skips the negative-index
    wrap-around test on every gather (measured: about 15 % faster sweeps)."""
    return index.view(np.uint32) if index.dtype == np.int32 else index


_KERNELS = (_bellman_max, _bellman_max_k4, _bellman_q, _bellman_policy, _policy_sweep)
_SERIAL = {f.__name__: _compile(f, False) for f in _KERNELS}
_PARALLEL = {f.__name__: _compile(f, True) for f in _KERNELS}


def _pick(name: str, next_index, parallel: bool | None):
    if parallel is None:
        parallel = next_index.size >= PARALLEL_MIN_ENTRIES
    return (_PARALLEL if parallel else _SERIAL)[name]


def bellman_max(
    next_index, weights, rewards, discount, terminal, V, out_V, out_policy, parallel=None
):
    """Fused optimality sweep: ``out_V = max_a Q``, ``out_policy = argmax_a Q`` (in place)."""
    name = "_bellman_max_k4" if next_index.shape[2] == 4 else "_bellman_max"
    _pick(name, next_index, parallel)(
        _unsigned(next_index), weights, rewards, discount, terminal, V, out_V, out_policy
    )


def bellman_q(next_index, weights, rewards, discount, terminal, V, out_Q, parallel=None):
    """Q-values ``(S, A)`` into ``out_Q`` (in place)."""
    _pick("_bellman_q", next_index, parallel)(
        _unsigned(next_index), weights, rewards, discount, terminal, V, out_Q
    )


def bellman_policy(
    next_index, weights, rewards, discount, terminal, policy, V, out_V, parallel=None
):
    """Policy sweep ``out_V = T_pi V`` (in place)."""
    _pick("_bellman_policy", next_index, parallel)(
        _unsigned(next_index), weights, rewards, discount, terminal, policy, V, out_V
    )


def policy_sweep(next_index, weights, rewards, discounts, V, out_V, parallel=None):
    """``out_V = r_pi + gamma_s P_pi V`` on compact ``(S, K)`` arrays of one policy (in place).

    Extracting a policy's ``(S, K)`` rows once (``A`` times fewer bytes than the full model) makes
    the partial evaluations of modified policy iteration cheap.
    """
    _pick("_policy_sweep", next_index, parallel)(
        _unsigned(next_index), weights, rewards, discounts, V, out_V
    )
