"""Randomized-smoothing benchmark: simulator throughput, smoothed trajectory optimization vs PPO.

Usage: ``python benchmarks/bench_smoothing.py [--quick]`` (the same as ``course bench smoothing``).
Prints a table and writes benchmarks/results/smoothing.json.
"""

import argparse
import json
from pathlib import Path

from course_lib.compare.bench import format_table, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="one seed, shorter PPO run")
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).parent / "results" / "smoothing.json"
    )
    args = parser.parse_args()
    results = run(quick=args.quick)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(results, indent=2))
    print(format_table(results))
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    main()
