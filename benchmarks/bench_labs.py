"""What autograding one lab costs: ``course bench labs`` (instructor edition).

For each lab, one submission (the released notebook with the solution's answers filled in, as a
student hands it in) is graded alone by :func:`course_lib.grading.pipeline.autograde` with one job
and the sandbox, as ``course autograde`` does. Per lab it reports:

- **wall time**: the whole ``autograde`` call (nbgrader's assignment generation, the sandboxed
  kernel, feedback and the class gradebook), what a teaching assistant waits for one submission;
- **kernel CPU**: the CPU time of the submission's kernel, the part that grows on a slower laptop
  and does not grow with the machine's load;
- the points earned (automatic points; written answers wait for a person) and the status.

The issue's target is at most 3 minutes of wall time per lab on this 2-core machine. Run it with
the machine otherwise idle: the wall time includes any load beside it, the kernel CPU does not.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 180.0


def grade_one(lab: str, tmp: Path) -> dict:
    """Autograde the answered release of ``lab`` alone; its row (times in s)."""
    from course_lib.grading import pipeline
    from tests.submissions import answered_release

    released = nbformat.read(ROOT / "labs" / lab / f"{lab}.ipynb", as_version=4)
    solution = nbformat.read(ROOT / "solutions" / lab / f"{lab}.ipynb", as_version=4)
    folder = tmp / "submissions" / "student"
    folder.mkdir(parents=True)
    nbformat.write(answered_release(released, solution), folder / f"{lab}.ipynb")
    start = time.perf_counter()
    (grade,) = pipeline.autograde(lab, tmp / "submissions", tmp / "out", jobs=1, root=ROOT)
    wall = time.perf_counter() - start
    spec = pipeline.lab_spec(ROOT / "labs" / lab / f"{lab}.ipynb", lab)
    return {
        "lab": lab,
        "wall_s": round(wall, 1),
        "kernel_cpu_s": None if grade.cpu_seconds is None else round(grade.cpu_seconds, 1),
        "points": grade.total,
        "automatic_max": grade.max_points - spec.manual_points,
        "written_points": spec.manual_points,
        "status": grade.status,
        "within_target": wall <= TARGET_S,
    }


def run(quick: bool = False, labs: tuple[str, ...] | None = None) -> dict:
    """One row per lab (``quick``: lab 1 only)."""
    from course_lib.grading import pipeline

    names = list(labs or pipeline.list_labs(ROOT))
    if quick:
        names = names[:1]
    rows = []
    for lab in names:
        with tempfile.TemporaryDirectory(prefix=f"bench-{lab}-") as tmp:
            rows.append(grade_one(lab, Path(tmp)))
        print(
            f"{lab}: {rows[-1]['wall_s']} s wall, {rows[-1]['kernel_cpu_s']} s kernel CPU",
            flush=True,
        )
    return {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "target_s": TARGET_S,
        "rows": rows,
    }


def format_table(results: dict) -> str:
    lines = [
        "| lab | wall time | kernel CPU | points (automatic) | written (by a person) | status |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        lines.append(
            f"| {r['lab']} | {r['wall_s']:.0f} s | {r['kernel_cpu_s']:.0f} s | "
            f"{r['points']:g} / {r['automatic_max']:g} | {r['written_points']:g} | {r['status']} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    import argparse
    import json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--labs", nargs="+", default=None, help="labs to time (default: all)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "labs.json")
    args = parser.parse_args()
    results = run(labs=tuple(args.labs) if args.labs else None)
    print(format_table(results))
    args.out.write_text(json.dumps(results, indent=2))
