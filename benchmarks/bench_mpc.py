"""The MPC benchmark: ``python benchmarks/bench_mpc.py [--quick] [--seeds N] [--out FILE]``.

The receding-horizon MPC of :mod:`course_lib.oc.mpc` (box DDP re-solved at every control step,
warm-started from the shifted plan) on two systems, with the wall clock and the thread's CPU time
of every control step's planning:

1. **The dry-friction cart-pole reach with lecture 10's friction mismatch.** The MPC plans with
   mu = 0.3 and acts on carts with mu = 0.2, 0.3 (no mismatch, the control) and 0.4, for the
   task's 50 steps of 20 ms; its first plan is the model's open-loop optimum (the box DDP, forces
   within 10 N, from lecture 10's first-order smoothing solution of seed ``s``). Compared with:
   that plan replayed open loop; the **full re-solve with the true friction**, the best open-loop
   optimum of the true model from the starts at hand (each seed's smoothing solution and nominal
   optimum, and first-order smoothing run on the true model with each seed); the MPC with up to
   3 iterations per step instead of 1; and a cold-started MPC (zero forces at every step).
2. **The Upkie-like balancer's recovery** from a lean of 0.1 and 0.2 rad at rest, 1 s (200 steps
   of 5 ms), command within 0.5 m/s, on the URDF's model and on a body 20% heavier than the one
   the MPC plans with. Compared with the LQR of the same weights (its command clipped), and with
   the open-loop optimum of the whole second on the real model (``upkie_recovery_problem``,
   which knows when the second ends). And the warm start against a cold one (zeros), each
   solved to ``tol = 1e-6`` (up to 20 iterations) at every step.

Costs are the tasks' own: lecture 10's ``L_T`` for the cart-pole, ``upkie_recovery_problem``'s
cost for the Upkie. Real-time factor: control period / mean compute per step, by the wall clock
and by CPU time (the machine's two cores are shared with other jobs: the load average is
recorded before and after).

``run(quick=..., seeds=...)`` and ``format_table(results)`` follow the protocol of ``course
bench`` (``course bench mpc``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from course_lib.envs.upkie_like import UpkieParams  # noqa: E402
from course_lib.oc import ddp as D  # noqa: E402
from course_lib.oc import mpc as M  # noqa: E402
from course_lib.oc.tasks import cartpole_task, dry_friction_cartpole  # noqa: E402
from course_lib.smoothing import schedules  # noqa: E402
from course_lib.smoothing.optimize import smoothed_minimize  # noqa: E402

MODEL_MU = 0.3
REAL_MUS = (0.2, 0.3, 0.4)
MAX_FORCE = 10.0  # N
UPKIE_PITCHES = (0.1, 0.2)  # rad
UPKIE_MAX_VELOCITY = 0.5  # m/s
HEAVIER = 1.2  # the real body's mass over the model's


def first_order_solution(task, seed: int) -> np.ndarray:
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


def cartpole(seeds) -> dict:
    """Part 1 of the module docstring, for each seed of the initial plan."""
    model = dry_friction_cartpole(friction_coefficient=MODEL_MU)
    smooth = {s: first_order_solution(model, s) for s in seeds}
    nominal = {s: M.best_open_loop(model, [u], max_force=MAX_FORCE) for s, u in smooth.items()}
    out = {"model_mu": MODEL_MU, "max_force": MAX_FORCE, "real": {}}
    for mu in REAL_MUS:
        real = cartpole_task(friction_coefficient=mu)
        guesses = [*smooth.values(), *(r.us for r in nominal.values())]
        guesses += [first_order_solution(real, s) for s in seeds]
        resolve = M.best_open_loop(real, guesses, max_force=MAX_FORCE)
        rows = {}
        for s in seeds:
            plan = nominal[s].us
            one = M.run_cartpole_reach(M.cartpole_reach_mpc(model, plan), real)
            three = M.run_cartpole_reach(M.cartpole_reach_mpc(model, plan, max_iterations=3), real)
            cold = M.run_cartpole_reach(M.cartpole_reach_mpc(model, plan, warm_start=False), real)
            rows[s] = {
                "nominal_cost_on_model": nominal[s].cost,
                "open_loop": real.loss(plan),
                "mpc": one.summary(),
                "mpc_3_iterations": three.summary(),
                "mpc_cold": cold.summary(),
                "mpc_over_resolve": one.cost / resolve.cost,
            }
        out["real"][str(mu)] = {
            "resolve_cost": resolve.cost,
            "resolve_starts": len(guesses),
            "seeds": rows,
        }
    return out


def upkie(quick: bool) -> dict:
    """Part 2 of the module docstring."""
    nominal = UpkieParams.from_urdf()
    systems = {"URDF model": nominal}
    if not quick:
        systems[f"body {HEAVIER:g}x heavier"] = UpkieParams.from_urdf(
            body_mass=HEAVIER * nominal.body_mass
        )
    out = {"max_velocity": UPKIE_MAX_VELOCITY, "horizon": 10, "runs": []}
    for name, real in systems.items():
        for pitch0 in UPKIE_PITCHES if not quick else UPKIE_PITCHES[:1]:
            mpc = M.run_upkie_recovery(
                M.upkie_balance_mpc(nominal, max_velocity=UPKIE_MAX_VELOCITY),
                pitch0=pitch0,
                real_params=real,
                max_velocity=UPKIE_MAX_VELOCITY,
            )
            lqr = M.upkie_lqr_recovery(
                pitch0=pitch0,
                real_params=real,
                model_params=nominal,
                max_velocity=UPKIE_MAX_VELOCITY,
            )
            optimum = D.solve_box_ddp(
                D.upkie_recovery_problem(pitch0, 200, real, UPKIE_MAX_VELOCITY), tol=1e-9
            )
            out["runs"].append(
                {
                    "system": name,
                    "pitch0": pitch0,
                    "mpc": mpc.summary(),
                    "mpc_final_state": mpc.states[-1].tolist(),
                    "lqr_cost": lqr.cost,
                    "open_loop_optimum": optimum.cost,
                }
            )
    warm = M.run_upkie_recovery(M.upkie_balance_mpc(max_iterations=20), pitch0=0.1)
    cold = M.run_upkie_recovery(
        M.upkie_balance_mpc(max_iterations=20, warm_start=False), pitch0=0.1
    )
    out["warm_vs_cold"] = {"warm": warm.summary(), "cold": cold.summary()}
    return out


def run(quick: bool = False, seeds: int = 3) -> dict:
    """The benchmark (module docstring); ``quick``: seed 0 only, one Upkie case."""
    seeds = [0] if quick else list(range(seeds))
    results = {
        "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "machine": platform.platform(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
        "load_before": os.getloadavg(),
        "seeds": seeds,
    }
    start = time.perf_counter()
    results["cartpole"] = cartpole(seeds)
    results["upkie"] = upkie(quick)
    results["seconds"] = time.perf_counter() - start
    results["load_after"] = os.getloadavg()
    return results


def format_table(results: dict) -> str:
    """Markdown tables: the cart-pole's costs and timings by friction and seed, the Upkie's."""
    c = results["cartpole"]
    load = ", ".join(f"{a:.1f}" for a in results["load_before"])
    load_after = ", ".join(f"{a:.1f}" for a in results["load_after"])
    lines = [
        f"MPC (box DDP re-solved every step), started {results['started']} on "
        f"{results['machine']}, {results['cpus']} CPUs; load average {load} before, "
        f"{load_after} after; seeds {results['seeds']}; {results['seconds']:.0f} s",
        "",
        f"Dry-friction cart-pole reach, model mu = {c['model_mu']}, |u| <= {c['max_force']:g} N, "
        "50 steps of 20 ms. Costs L_T; real-time factor = 20 ms / mean compute per step.",
        "",
        "| real mu | seed | open loop | MPC (1 it./step) | true-mu re-solve | MPC / re-solve | "
        "MPC (<= 3 it./step) | cold MPC | compute per step, wall mean / max (ms) | "
        "CPU mean / max (ms) | real-time factor wall / CPU | steps over 20 ms |",
        "|---|---|---:|---:|---:|---:|---:|---:|---|---|---|---:|",
    ]
    for mu, block in c["real"].items():
        for s, r in block["seeds"].items():
            m = r["mpc"]
            lines.append(
                f"| {mu} | {s} | {r['open_loop']:.4f} | {m['cost']:.5f} | "
                f"{block['resolve_cost']:.5f} | {r['mpc_over_resolve']:.3f} | "
                f"{r['mpc_3_iterations']['cost']:.5f} | {r['mpc_cold']['cost']:.4f} | "
                f"{m['wall_ms_mean']:.1f} / {m['wall_ms_max']:.1f} | "
                f"{m['cpu_ms_mean']:.1f} / {m['cpu_ms_max']:.1f} | "
                f"{m['real_time_factor']:.2f} / {m['cpu_real_time_factor']:.2f} | "
                f"{m['late_steps']} of {m['steps']} |"
            )
    u = results["upkie"]
    lines += [
        "",
        f"Upkie-like recovery, 200 steps of 5 ms, command within {u['max_velocity']} m/s, "
        f"{u['horizon']}-step plans with the LQR's cost-to-go as terminal cost, 1 iteration per "
        "step; the MPC and the LQR plan on the URDF's model.",
        "",
        "| real system | lean (rad) | MPC cost | clipped LQR | open-loop optimum (1 s) | "
        "MPC / optimum | final pitch (rad), position (m) | compute per step, wall / CPU "
        "mean (ms) | real-time factor wall / CPU | steps over 5 ms |",
        "|---|---:|---:|---:|---:|---:|---|---|---|---:|",
    ]
    for r in u["runs"]:
        m = r["mpc"]
        pitch, position = r["mpc_final_state"][:2]
        lines.append(
            f"| {r['system']} | {r['pitch0']} | {m['cost']:.4f} | {r['lqr_cost']:.4f} | "
            f"{r['open_loop_optimum']:.4f} | {m['cost'] / r['open_loop_optimum']:.3f} | "
            f"{pitch:+.4f}, {position:+.4f} | {m['wall_ms_mean']:.2f} / {m['cpu_ms_mean']:.2f} | "
            f"{m['real_time_factor']:.2f} / {m['cpu_real_time_factor']:.2f} | "
            f"{m['late_steps']} of {m['steps']} |"
        )
    w, k = u["warm_vs_cold"]["warm"], u["warm_vs_cold"]["cold"]
    lines += [
        "",
        f"Upkie, solved to tol 1e-6 at every step (up to 20 iterations), lean 0.1 rad: shifted "
        f"warm start {w['iterations']} iterations (cost {w['cost']:.4f}, CPU "
        f"{w['cpu_ms_mean']:.2f} ms per step), cold start from zeros {k['iterations']} "
        f"(cost {k['cost']:.4f}, CPU {k['cpu_ms_mean']:.2f} ms per step).",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="seed 0 and one Upkie case")
    parser.add_argument("--seeds", type=int, default=3, help="seeds of the initial plan")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "mpc.json")
    args = parser.parse_args(argv)
    results = run(quick=args.quick, seeds=args.seeds)
    print(format_table(results))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2, default=str))
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
