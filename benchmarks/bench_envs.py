"""Benchmark of the course's environments (thin script over :mod:`course_lib.envs.bench`).

Usage: ``python benchmarks/bench_envs.py [--quick] [--output PATH]``; prints a table and writes
JSON (default ``benchmarks/results/envs.json``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from course_lib.envs.bench import format_table, run

DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "envs.json"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and steps")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON output path")
    args = parser.parse_args(argv)
    results = run(quick=args.quick)
    print(format_table(results))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
