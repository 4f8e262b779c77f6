"""Benchmark of the dynamic-programming solvers (``course bench dp``).

On the discretized pendulum (Pendulum-v1 dynamics, 5 torques, bilinear interpolation, gamma 0.99)
at growing grid sizes:

1. The machine's memory bandwidth: a large ``numpy.copyto`` (bytes read + bytes written per second).
2. One Bellman optimality sweep on the largest grid with each implementation (fused compiled
   kernel serial and 2-thread, scipy CSR mat-vec, numpy gather), and the bytes the fused sweep must
   move (``next_index + weights + rewards`` read, ``V`` read, ``V`` and the greedy policy written)
   divided by its time, as a fraction of the bandwidth.
3. Solving to a sup-norm Bellman residual ``||T V - V||_inf <= 1e-6`` with this package and with
   QuantEcon's ``DiscreteDP`` (state-action pair formulation on the same CSR matrix), family by
   family: value iteration, modified policy iteration, policy iteration.

How the stopping rules are made comparable: every returned ``V`` has its residual measured by the
same independent sweep. QuantEcon's value iteration stops on ``||T v - v|| < eps (1 - b) / (2 b)``,
so ``eps = 2 b / (1 - b) * 1e-6`` gives exactly our sup-norm rule. Its modified policy iteration
stops on the span of ``T v - v`` and returns a shifted ``v`` whose residual is not known in advance:
we use the largest ``eps`` among ``{1, 1/10, 1/100} * b / (1 - b) * 1e-6`` whose returned ``v`` has a
residual of at most 1e-6. Policy iteration is exact for both; QuantEcon's stops only when the
greedy policy repeats exactly, and with tied actions (the 101 x 101 grid has some) it never does, so it
is capped at ``QE_PI_MAX_ITER`` iterations and flagged. Every solve is timed after a warm-up
(numba compilation excluded) and repeated; medians are reported.
"""

from __future__ import annotations

import platform
import time

import numpy as np

from course_lib.dp import kernels
from course_lib.dp.solvers import (
    bellman_residual,
    modified_policy_iteration,
    policy_iteration,
    stopping_threshold,
    value_iteration,
)
from course_lib.dp.systems import pendulum_swingup
from course_lib.viz.progress import progress

TOL = 1e-6


def _tol(mdp, stopping: str) -> float:
    """The solvers' ``tol`` (a guaranteed error to V*) whose stopping rule is the residual rule
    of this benchmark: sup-norm step <= TOL, or half-span <= TOL."""
    return TOL / stopping_threshold(mdp, 1.0, stopping)


DISCOUNT = 0.99
N_TORQUES = 5
QE_PI_MAX_ITER = (
    50  # QuantEcon's policy iteration can cycle between tied actions (it does at 101 x 101)
)


def memory_bandwidth(n_bytes: int = 400_000_000, repeats: int = 5) -> float:
    """Bytes per second of ``np.copyto`` on two ``n_bytes`` arrays (read + write, median)."""
    src = np.ones(n_bytes // 8)
    dst = np.empty_like(src)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        np.copyto(dst, src)
        times.append(time.perf_counter() - t)
    return 2 * src.nbytes / float(np.median(times))


def _median_time(fn, repeats: int) -> float:
    fn()  # warm-up (compilation, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def sweep_throughput(n: int, bandwidth: float, *, repeats: int = 5, dtype=np.float32) -> dict:
    """Time one optimality sweep on the ``n x n`` pendulum grid with every implementation."""
    mdp = pendulum_swingup(n, n, N_TORQUES, DISCOUNT, dtype=dtype).mdp
    S, A, K = mdp.next_index.shape
    V = np.random.default_rng(0).standard_normal(S)
    out = np.empty(S)
    policy = np.empty(S, dtype=np.int64)
    args = (mdp.next_index, mdp.weights, mdp.rewards, mdp.discount, mdp.terminal, V, out, policy)
    bytes_per_sweep = mdp.model_bytes() + V.nbytes + out.nbytes + policy.nbytes
    times = {
        "fused_serial": _median_time(lambda: kernels.bellman_max(*args, parallel=False), repeats),
        "fused_2_threads": _median_time(lambda: kernels.bellman_max(*args, parallel=True), repeats),
    }
    csr = mdp.to_csr()
    rewards = mdp.rewards.reshape(-1)
    times["scipy_csr"] = _median_time(
        lambda: (rewards + DISCOUNT * (csr @ V)).reshape(S, A).max(axis=1), repeats
    )
    w = mdp.weights
    idx = mdp.next_index
    times["numpy_gather"] = _median_time(
        lambda: (mdp.rewards + DISCOUNT * (w * V[idx]).sum(axis=-1)).max(axis=1),
        max(1, repeats // 2),
    )
    best = min(times["fused_serial"], times["fused_2_threads"])
    return {
        "grid": f"{n}x{n}",
        "states": S,
        "actions": A,
        "fan_out": K,
        "weights_dtype": np.dtype(dtype).name,
        "bytes_per_sweep": int(bytes_per_sweep),
        "sweep_seconds": times,
        "backups_per_second": S * A / best,
        "sweep_bandwidth": bytes_per_sweep / best,
        "bandwidth_fraction": bytes_per_sweep / best / bandwidth,
        "bandwidth_fraction_serial": bytes_per_sweep / times["fused_serial"] / bandwidth,
    }


def _quantecon_ddp(mdp):
    from quantecon.markov import DiscreteDP

    S, A = mdp.num_states, mdp.num_actions
    s_indices = np.repeat(np.arange(S), A)
    a_indices = np.tile(np.arange(A), S)
    return DiscreteDP(mdp.rewards.reshape(-1), mdp.to_csr(), mdp.discount, s_indices, a_indices)


def _timed(fn, repeats: int):
    fn()
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def compare_solvers(n: int, *, repeats: int = 3, with_policy_iteration: bool = True) -> dict:
    """Our solvers and QuantEcon's on the ``n x n`` pendulum, each to a residual of ``TOL``."""
    mdp = pendulum_swingup(n, n, N_TORQUES, DISCOUNT).mdp
    ddp = _quantecon_ddp(mdp)
    b = mdp.discount
    V0 = mdp.rewards.max(axis=1)  # QuantEcon's default start for value iteration, given to both
    rows = []

    def add(family, library, setting, fn, values_of, iterations_of):
        seconds, res = _timed(fn, repeats)
        values = values_of(res)
        rows.append(
            {
                "family": family,
                "library": library,
                "setting": setting,
                "seconds": seconds,
                "iterations": int(iterations_of(res)),
                "residual": bellman_residual(mdp, values),
            }
        )
        return values

    ours = lambda r: r.values  # noqa: E731
    its = lambda r: r.iterations  # noqa: E731
    add("value iteration", "course_lib", "sup-norm rule, residual <= 1e-6",
        lambda: value_iteration(mdp, _tol(mdp, "sup"), V0=V0), ours, its)  # fmt: skip
    add("value iteration", "course_lib", "span rule + shift, residual <= 1e-6",
        lambda: value_iteration(mdp, _tol(mdp, "span"), V0=V0, stopping="span"), ours, its)  # fmt: skip
    eps = 2 * b / (1 - b) * TOL
    add("value iteration", "quantecon", f"epsilon {eps:.3g} (sup-norm residual <= 1e-6)",
        lambda: ddp.value_iteration(v_init=V0, epsilon=eps, max_iter=10**6),
        lambda r: r.v, lambda r: r.num_iter)  # fmt: skip
    add("modified policy iteration", "course_lib", "20 sweeps, span rule + shift, residual <= 1e-6",
        lambda: modified_policy_iteration(mdp, _tol(mdp, "span"), sweeps=20, stopping="span"), ours, its)  # fmt: skip
    for factor in (1.0, 0.1, 0.01):
        eps = factor * b / (1 - b) * TOL
        v = ddp.modified_policy_iteration(epsilon=eps, max_iter=10**6, k=20).v
        if bellman_residual(mdp, v) <= TOL:
            break
    add("modified policy iteration", "quantecon", f"k 20, epsilon {eps:.3g}",
        lambda: ddp.modified_policy_iteration(epsilon=eps, max_iter=10**6, k=20),
        lambda r: r.v, lambda r: r.num_iter)  # fmt: skip
    if with_policy_iteration:
        add("policy iteration", "course_lib", "exact sparse solve",
            lambda: policy_iteration(mdp), ours, its)  # fmt: skip
        add("policy iteration", "quantecon", f"exact sparse solve, max_iter {QE_PI_MAX_ITER}",
            lambda: ddp.policy_iteration(max_iter=QE_PI_MAX_ITER), lambda r: r.v, lambda r: r.num_iter)  # fmt: skip
        if rows[-1]["iterations"] >= QE_PI_MAX_ITER:
            rows[-1]["note"] = (
                "never stops: flips between tied actions (exact argmax, no tolerance)"
            )
    for row in rows:
        row["backups_per_second"] = (
            row["iterations"] * mdp.num_states * mdp.num_actions / row["seconds"]
            if row["family"] == "value iteration"
            else None
        )
    return {"grid": f"{n}x{n}", "states": mdp.num_states, "actions": mdp.num_actions, "rows": rows}


def large_solve(n: int) -> dict:
    """Value iteration on the ``n x n`` grid to a residual of ``TOL`` (both stopping rules)."""
    mdp = pendulum_swingup(n, n, N_TORQUES, DISCOUNT, dtype=np.float32).mdp
    value_iteration(mdp, _tol(mdp, "sup"), max_iterations=2)
    out = {"grid": f"{n}x{n}", "states": mdp.num_states}
    for rule in ("span", "sup"):
        res = value_iteration(mdp, _tol(mdp, rule), stopping=rule, max_iterations=5_000)
        out[rule] = {
            "seconds": res.seconds,
            "iterations": res.iterations,
            "residual": res.residual,
            "backups_per_second": res.iterations * mdp.num_states * mdp.num_actions / res.seconds,
        }
    return out


def tol_as_error(n: int = 201) -> dict:
    """What ``value_iteration(mdp, TOL)`` does on the ``n x n`` grid: ``tol`` is a guaranteed
    error to V* (the table's rows stop on a residual of ``TOL`` instead, a looser tol)."""
    mdp = pendulum_swingup(n, n, N_TORQUES, DISCOUNT).mdp
    out = {"grid": f"{n}x{n}", "tol": TOL}
    for rule in ("sup", "span"):
        res = value_iteration(mdp, TOL, stopping=rule)
        out[rule] = {
            "iterations": int(res.iterations),
            "residual": bellman_residual(mdp, res.values),
            "residual_rule_tol": _tol(mdp, rule),
        }
    return out


def run(quick: bool = False) -> dict:
    """Run the benchmark; ``quick`` keeps it to about a minute (fewer grids and repeats)."""
    copy_bytes = 200_000_000 if quick else 400_000_000
    sizes = (51, 201) if quick else (51, 101, 201, 401)
    stages = ["bandwidth", *[f"compare {n}x{n}" for n in sizes], "sweep float32", "sweep float64"]
    if not quick:
        stages.append("solve 1000x1000")
    results = {
        "quick": quick,
        "machine": {
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
        },
        "tolerance": TOL,
        "discount": DISCOUNT,
        "comparisons": [],
        "sweeps": [],
    }
    bandwidth = None
    bar = progress(stages, desc="bench dp")
    for stage in bar:
        bar.set_postfix_str(stage)
        if stage == "bandwidth":
            bandwidth = memory_bandwidth(copy_bytes)
        elif stage.startswith("compare"):
            n = int(stage.split()[1].split("x")[0])
            repeats = 1 if quick or n > 201 else 3
            results["comparisons"].append(
                compare_solvers(n, repeats=repeats, with_policy_iteration=n <= 201)
            )
        elif stage.startswith("sweep"):
            dtype = np.float32 if stage.endswith("32") else np.float64
            results["sweeps"].append(
                sweep_throughput(1000, bandwidth, repeats=3 if quick else 7, dtype=dtype)
            )
        else:
            results["large_solve"] = large_solve(1000)
    results["copy_bandwidth_bytes_per_s"] = [bandwidth, memory_bandwidth(copy_bytes)]
    results["tol_as_error"] = tol_as_error()
    results["done_when"] = done_when(results)
    return results


def done_when(results: dict) -> dict:
    """The issue's performance criteria, evaluated on ``results``."""
    target = next((c for c in results["comparisons"] if c["grid"] == "201x201"), None)
    out = {}
    if target is not None:
        rows = target["rows"]

        def best(family, library):
            return min(
                r["seconds"] for r in rows if r["family"] == family and r["library"] == library
            )

        vi, vi_qe = best("value iteration", "course_lib"), best("value iteration", "quantecon")
        out["vi_201_seconds"] = vi
        out["vi_201_under_3s"] = vi < 3.0
        out["vi_201_speedup_vs_quantecon"] = vi_qe / vi
        same_rule = next(r["seconds"] for r in rows if r["setting"].startswith("sup-norm rule"))
        out["vi_201_same_stopping_rule_speedup_vs_quantecon"] = vi_qe / same_rule
        mpi, mpi_qe = (
            best("modified policy iteration", "course_lib"),
            best("modified policy iteration", "quantecon"),
        )
        out["mpi_201_speedup_vs_quantecon"] = mpi_qe / mpi
        out["all_residuals_within_tol"] = all(
            r["residual"] <= results["tolerance"] * (1 + 1e-9) for r in rows
        )
    fractions = {s["weights_dtype"]: s["bandwidth_fraction"] for s in results["sweeps"]}
    best = max(fractions, key=fractions.get)
    out["sweep_1e6_bandwidth_fraction"] = fractions
    out["sweep_1e6_at_least_quarter"] = f"{fractions[best] >= 0.25} ({best} weights)"
    return out


def format_table(results: dict) -> str:
    """Markdown tables of :func:`run`'s results."""
    bw = results["copy_bandwidth_bytes_per_s"]
    lines = [
        f"Memory bandwidth (numpy copy, read + write): {bw[0] / 1e9:.1f} GB/s before, {bw[1] / 1e9:.1f} GB/s after",
        "",
        "| grid | weights | MB/sweep | fused 1 thread (ms) | fused 2 threads (ms) | scipy CSR (ms) | numpy gather (ms) | backups/s | fraction of bandwidth |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in results["sweeps"]:
        t = s["sweep_seconds"]
        lines.append(
            f"| {s['grid']} | {s['weights_dtype']} | {s['bytes_per_sweep'] / 1e6:.0f} | {t['fused_serial'] * 1e3:.1f} | "
            f"{t['fused_2_threads'] * 1e3:.1f} | {t['scipy_csr'] * 1e3:.1f} | {t['numpy_gather'] * 1e3:.1f} | "
            f"{s['backups_per_second']:.3g} | {s['bandwidth_fraction']:.2f} (1 thread {s['bandwidth_fraction_serial']:.2f}) |"
        )
    lines += [
        "",
        "| grid | family | library | setting | seconds | iterations | residual | backups/s | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in results["comparisons"]:
        for r in c["rows"]:
            bps = f"{r['backups_per_second']:.3g}" if r["backups_per_second"] else ""
            lines.append(
                f"| {c['grid']} | {r['family']} | {r['library']} | {r['setting']} | {r['seconds']:.3f} | "
                f"{r['iterations']} | {r['residual']:.2e} | {bps} | {r.get('note', '')} |"
            )
    if "large_solve" in results:
        ls = results["large_solve"]
        lines += [
            "",
            f"Value iteration on {ls['grid']} ({ls['states']} states) to a residual of 1e-6:",
        ]
        for rule in ("sup", "span"):
            r = ls[rule]
            lines.append(
                f"- {rule} rule: {r['seconds']:.1f} s, {r['iterations']} sweeps, residual {r['residual']:.2e}, "
                f"{r['backups_per_second']:.3g} backups/s"
            )
    if "tol_as_error" in results:
        te = results["tol_as_error"]
        lines += [
            "",
            f"`value_iteration(mdp, tol={te['tol']:g})` on {te['grid']}, tol a guaranteed error to V*:",
        ]
        for rule in ("sup", "span"):
            r = te[rule]
            lines.append(
                f"- {rule} rule: {r['iterations']} sweeps, residual {r['residual']:.2e} (the table's "
                f"residual rule is tol {r['residual_rule_tol']:.3g})"
            )
    d = results["done_when"]
    lines += [
        "",
        "Done-when: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in d.items()),
    ]
    return "\n".join(lines)


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) + "}"
    return str(value)
