"""Soundness of the graders: how often a reference is rejected, how often a mutant gets full marks.

``course bench graders`` (instructor edition: it needs ``graders/`` and ``tests/mutants/``) grades
each lab's references ``N_REFERENCE`` times and each developers' mutant ``N_MUTANT`` times with
:func:`course_lib.grading.soundness.rejection_rate` (a new grading seed and new public inputs per
grading), and reports per function:

- for a reference, the gradings that failed each check (every one is a false rejection; issue 15
  asks for 0 in at least 1000 gradings of each statistical check);
- for a mutant, the share of gradings that gave it full marks (at most 1%).

Every lab's graders are swept except those in ``LEFT_OUT``, whose one grading costs seconds to a
minute (a swing-up solved, a policy trained, 100 episodes rolled out): thousands of gradings of
those would take hours, and the table says which they are; those in ``SAMPLED_CHECKS`` are swept
on their checks that sample alone. Their calibration is measured or derived separately
(``benchmarks/RESULTS.md``, "Graders: soundness").
"""

from __future__ import annotations

import argparse
import importlib
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LABS = (
    "lab01_returns",
    "lab02_value_iteration",
    "lab03_reinforce",
    "lab04_ppo",
    "lab05_balancing_upkie",
    "lab06_randomized_smoothing",
    "lab07_trajectory_optimization",
    "lab08_learn_or_optimize",
)
N_REFERENCE = 1000
N_MUTANT = 200
#: graders whose checks are too costly to sweep (seconds to minutes per grading)
LEFT_OUT = {
    "grade_swing_up": "solves the discretized pendulum in each grading",
    "grade_balance_policy": "100 cart-pole episodes under the own-work tracer, about 9 s a grading",
    "grade_train_reinforce": "runs the student's REINFORCE loop on two tasks twice in each grading, about 20 s",
    "grade_train_ppo": "trains PPO twice in each grading, about 1 min",
    "grade_fixed_config": "trains PPO three times in each grading, about 10 s",
    "grade_design": "trains the student's balancer design and runs it on PyBullet in each grading, minutes",
    "grade_lm_step": "runs 25 Levenberg-Marquardt iterations on the swing-up, about 2 s a grading",
    "grade_run_smoothing": "lab 8: 6 smoothing runs and their re-runs in each grading, about 5 s",
    "grade_run_ppo": "lab 8: trains PPO twice and re-runs both in each grading, about 5 s",
    "grade_study_results": "lab 8: re-runs the study's 3 PPO trainings in each grading, about 20 s",
}
#: graders of ``LEFT_OUT`` whose checks that sample are cheap: swept on those checks alone (their
#: other checks take no random input, so one grading says what every grading would)
SAMPLED_CHECKS = {
    "grade_lm_step": (
        "minimizes the damped model",
        "fresh systems and limits",
        "no damping is gauss newton",
    ),
}


def _graders(lab: str) -> dict:
    """``{name: (grader, checks to run or None for all)}`` of the graders swept in ``lab``."""
    from course_lib.grading.checks import Grader

    module = importlib.import_module(f"graders.{lab}")
    return {
        n: (g, SAMPLED_CHECKS.get(n))
        for n, g in vars(module).items()
        if isinstance(g, Grader) and (n not in LEFT_OUT or n in SAMPLED_CHECKS)
    }


def sweep(lab: str, n_reference: int, n_mutant: int, only: tuple[str, ...] = ()) -> list[dict]:
    """One row per (grader, function) of ``lab``: the reference first, then its mutants;
    ``only``: these graders (names such as ``grade_lm_step``), if given."""
    from course_lib.grading.soundness import rejection_rate

    mutants = importlib.import_module(f"tests.mutants.{lab}").MUTANTS
    rows = []
    for name, (grader, checks) in _graders(lab).items():
        if only and name not in only:
            continue
        for fn, n, kind in [(grader.reference, n_reference, "reference")] + [
            (m, n_mutant, "mutant") for m in mutants.get(name, [])
        ]:
            report = rejection_rate(grader, fn, n, "all", checks=checks)
            row = report.as_dict()
            row.update(lab=lab, kind=kind, only_checks=list(checks) if checks else None)
            rows.append(row)
            print(report.format().splitlines()[0], flush=True)
    return rows


def run(quick: bool = False, labs: tuple[str, ...] = LABS, only: tuple[str, ...] = ()) -> dict:
    """The graders of ``labs`` (default: every lab); ``quick``: 50 gradings of a reference, 20
    of a mutant."""
    unknown = sorted(set(labs) - set(LABS))
    if unknown:
        raise ValueError(f"bench graders: unknown labs {unknown}; known: {list(LABS)}")
    n_ref, n_mut = (50, 20) if quick else (N_REFERENCE, N_MUTANT)
    start = time.perf_counter()
    rows = [row for lab in labs for row in sweep(lab, n_ref, n_mut, only)]
    return {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "quick": quick,
        "labs": list(labs),
        "left_out": LEFT_OUT,
        "rows": rows,
        "seconds": time.perf_counter() - start,
        "done_when": {
            "no_reference_rejected": all(
                r["full_marks"] == r["gradings"] for r in rows if r["kind"] == "reference"
            ),
            # a mutant swept on a grader's sampling checks alone may be left to its other,
            # deterministic checks (tests/test_graders.py): those rows do not count here
            "every_mutant_rejected_in_99_percent": all(
                r["full_marks_rate"] <= 0.01
                for r in rows
                if r["kind"] == "mutant" and not r.get("only_checks")
            ),
        },
    }


def format_table(results: dict) -> str:
    """One row per graded function: gradings, full marks and the check that failed most often."""
    lines = [
        "| lab | graded function | reference or mutant | gradings | full marks | check failed most |",
        "|---|---|---|---:|---:|---|",
    ]
    for r in results["rows"]:
        worst = max(r["checks"], key=lambda c: c["rejections"], default=None)
        worst_text = (
            f"{worst['name']} ({worst['rejections']})" if worst and worst["rejections"] else "none"
        )
        lines.append(
            f"| {r['lab'][:5]} | {r['grader']} | {r['function']} | {r['gradings']} | "
            f"{r['full_marks']} ({100 * r['full_marks_rate']:.1f}%) | {worst_text} |"
        )
    left = ", ".join(f"`{k}` ({v})" for k, v in results["left_out"].items())
    missing = sorted(set(LABS) - set(results["labs"]))
    others = f"; labs {', '.join(missing)}" if missing else ""
    lines.append(f"\nLeft out: {left}{others}.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="50 / 20 gradings")
    parser.add_argument(
        "--labs", nargs="+", default=list(LABS), help="labs to sweep (default: all)"
    )
    parser.add_argument(
        "--graders", nargs="+", default=(), help="only these graders (e.g. grade_lm_step)"
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "graders.json"
    )
    args = parser.parse_args(argv)
    results = run(args.quick, tuple(args.labs), tuple(args.graders))
    print(format_table(results))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
