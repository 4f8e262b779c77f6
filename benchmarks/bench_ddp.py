"""The DDP benchmark: ``python benchmarks/bench_ddp.py [--quick] [--out FILE]``.

The library's box-constrained DDP (:mod:`course_lib.oc.ddp`) against Crocoddyl's box-FDDP
(``crocoddyl.SolverBoxFDDP``) on the same problems, one after the other in one run, so that
they share the machine's load:

1. the cart-pole swing-up (:func:`course_lib.oc.tasks.swing_up_cartpole`, 100 steps of 20 ms)
   with the force limited to ``|u| <= 10`` N;
2. the Upkie-like recovery from a 0.1 rad lean (:func:`course_lib.oc.ddp.upkie_recovery_problem`,
   200 steps of 5 ms, command within +-0.5 m/s).

Both solvers start from the same controls (zeros) and its rollout, and stop by the same kind of
rule: the library's when a full step is predicted to lower the cost by less than
``tol (1 + |J|)``, Crocoddyl's when its stopping criterion (the expected improvement) is below
``th_stop`` (its default, 5e-5). Each row gives iterations, final cost (recomputed by the
library's :class:`~course_lib.oc.ddp.QuadraticCost` for both), the largest control against the
limit, and wall time (median of ``repeats`` solves).

Why Crocoddyl gets a custom action model. The ``crocoddyl`` 3.2.1 wheel is built against
Pinocchio 3 (its ``crocoddylConfig.cmake`` asks for ``pinocchio 3.1.0``) while the course pins
``pin`` 4.1.0: with it, ``DifferentialActionModelFreeFwdDynamics`` returns the cart-pole's
accelerations without gravity (and uninitialized values on Pinocchio's sample manipulator), an
ABI mismatch. So each node is a :class:`crocoddyl.ActionModelAbstract` written in Python whose
``calc``/``calcDiff`` are the problem's own step, Jacobians (the same Pinocchio derivatives the
library uses) and quadratic cost: the two solvers see the same problem exactly (checked: the
rollouts agree to the last bit), and differ only in their algorithm. Crocoddyl's timings include
the Python callbacks of those nodes, as the library's include the same calls.

``run(quick=...)`` and ``format_table(results)`` follow the protocol of ``course bench``: wiring
this module in as ``course bench ddp`` is one line of ``BENCH_MODULES``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from course_lib.oc.ddp import (  # noqa: E402
    BoxDDPProblem,
    cartpole_swing_up_problem,
    solve_box_ddp,
    upkie_recovery_problem,
)
from course_lib.oc.tasks import swing_up_cartpole  # noqa: E402

MAX_FORCE = 10.0  # N, the cart-pole's force limit
LIBRARY_TOL = 1e-5  # relative predicted decrease at which the library's DDP stops
CROCODDYL_TH_STOP = 5e-5  # Crocoddyl's default th_stop
MAX_ITERATIONS = 500


def _action_model_class():
    import crocoddyl

    class ProblemActionModel(crocoddyl.ActionModelAbstract):
        """One node of a :class:`BoxDDPProblem` as a Crocoddyl action model (running or
        terminal): dynamics, Jacobians and the quadratic cost are the problem's own."""

        def __init__(self, problem: BoxDDPProblem, terminal: bool = False):
            n, m = problem.x0.size, problem.shape[1]
            crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(n), m, 0)
            self.problem, self.terminal = problem, terminal
            self.u_lb, self.u_ub = problem.lower.copy(), problem.upper.copy()

        def calc(self, data, x, u=None):
            c = self.problem.cost
            x = np.asarray(x)
            if u is None or self.terminal:
                d = x - c.x_goal
                data.cost = float(d @ c.Q_T @ d)
                return
            u = np.asarray(u)
            data.xnext = self.problem.step(x, u)
            dx, du = x - c.x_ref, u - c.u_ref
            data.cost = float(dx @ c.Q @ dx + du @ c.R @ du)

        def calcDiff(self, data, x, u=None):
            c = self.problem.cost
            x = np.asarray(x)
            if u is None or self.terminal:
                data.Lx = 2.0 * c.Q_T @ (x - c.x_goal)
                data.Lxx = 2.0 * c.Q_T
                return
            u = np.asarray(u)
            A, B = self.problem.derivatives(x[None], u[None])
            data.Fx, data.Fu = A[0], B[0]
            data.Lx = 2.0 * c.Q @ (x - c.x_ref)
            data.Lu = 2.0 * c.R @ (u - c.u_ref)
            data.Lxx, data.Luu = 2.0 * c.Q, 2.0 * c.R
            data.Lxu = np.zeros((x.size, u.size))

    return ProblemActionModel


def crocoddyl_problem(problem: BoxDDPProblem):
    """The same problem as a ``crocoddyl.ShootingProblem`` (one running model shared by the
    ``T`` nodes, one terminal model)."""
    import crocoddyl

    model = _action_model_class()
    running, terminal = model(problem), model(problem, terminal=True)
    return crocoddyl.ShootingProblem(problem.x0, [running] * problem.horizon, terminal)


def solve_crocoddyl(
    problem: BoxDDPProblem, us0=None, th_stop: float = CROCODDYL_TH_STOP, max_iterations=500
):
    """Crocoddyl's box-FDDP from ``us0`` (default zeros) and its rollout.

    Returns ``dict(us (T, m), xs (T + 1, n), iterations, converged, seconds)``.
    """
    import crocoddyl

    shooting = crocoddyl_problem(problem)
    us0 = np.zeros(problem.shape) if us0 is None else np.asarray(us0, dtype=float)
    solver = crocoddyl.SolverBoxFDDP(shooting)
    solver.th_stop = th_stop
    start = time.perf_counter()
    xs0 = shooting.rollout(list(us0))
    converged = solver.solve(xs0, list(us0), max_iterations, True, 1e-9)
    seconds = time.perf_counter() - start
    return {
        "us": np.array(solver.us),
        "xs": np.array(solver.xs),
        "iterations": int(solver.iter),
        "converged": bool(converged),
        "seconds": seconds,
    }


def problems() -> dict[str, BoxDDPProblem]:
    """The benchmark's problems by name."""
    return {
        f"cart-pole swing-up, force within {MAX_FORCE:g} N": cartpole_swing_up_problem(
            swing_up_cartpole(), MAX_FORCE
        ),
        "Upkie-like recovery from 0.1 rad, command within 0.5 m/s": upkie_recovery_problem(),
    }


def compare(problem: BoxDDPProblem, repeats: int = 3) -> dict:
    """Both solvers on ``problem``, ``repeats`` times each (median wall time)."""
    library_times, crocoddyl_times = [], []
    for _ in range(repeats):
        ours = solve_box_ddp(problem, tol=LIBRARY_TOL, max_iterations=MAX_ITERATIONS)
        library_times.append(ours.seconds)
        theirs = solve_crocoddyl(problem, max_iterations=MAX_ITERATIONS)
        crocoddyl_times.append(theirs["seconds"])
    limit = float(np.max(np.abs(problem.upper)))
    rows = {}
    for name, us, iterations, converged, seconds in (
        ("library box-DDP", ours.us, ours.iterations, ours.converged, library_times),
        (
            "Crocoddyl box-FDDP",
            theirs["us"],
            theirs["iterations"],
            theirs["converged"],
            crocoddyl_times,
        ),
    ):
        xs = problem.rollout(us)
        rows[name] = {
            "iterations": iterations,
            "converged": converged,
            "cost": problem.cost.total(xs, us),
            "max_abs_control": float(np.max(np.abs(us))),
            "limit": limit,
            "within_limits": bool(np.all(us >= problem.lower) and np.all(us <= problem.upper)),
            "seconds_median": statistics.median(seconds),
            "seconds_all": seconds,
        }
    ref = rows["Crocoddyl box-FDDP"]["cost"]
    rows["library box-DDP"]["cost_vs_crocoddyl_percent"] = 100.0 * (
        rows["library box-DDP"]["cost"] / ref - 1.0
    )
    return rows


def run(quick: bool = False) -> dict:
    """The benchmark (module docstring); ``quick``: one solve per solver instead of three."""
    import crocoddyl

    start = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    results = {
        "started": start,
        "machine": platform.platform(),
        "crocoddyl": crocoddyl.__version__,
        "library_tol": LIBRARY_TOL,
        "crocoddyl_th_stop": CROCODDYL_TH_STOP,
        "problems": {name: compare(p, 1 if quick else 3) for name, p in problems().items()},
    }
    return results


def format_table(results: dict) -> str:
    """Markdown table: one row per problem and solver."""
    lines = [
        f"Box-constrained DDP: the library against Crocoddyl {results['crocoddyl']} "
        f"(started {results['started']})",
        "",
        "| problem | solver | iterations | converged | final cost | vs Crocoddyl | "
        "max abs control / limit | wall time (median) |",
        "|---|---|---:|---|---:|---:|---|---:|",
    ]
    for problem, rows in results["problems"].items():
        for solver, r in rows.items():
            versus = r.get("cost_vs_crocoddyl_percent")
            lines.append(
                f"| {problem} | {solver} | {r['iterations']} | {r['converged']} | "
                f"{r['cost']:.6f} | {'' if versus is None else f'{versus:+.3f}%'} | "
                f"{r['max_abs_control']:.3f} / {r['limit']:g} | {r['seconds_median']:.2f} s |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one solve per solver, not three")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "ddp.json")
    args = parser.parse_args(argv)
    results = run(quick=args.quick)
    print(format_table(results))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2, default=str))
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
