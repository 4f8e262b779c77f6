"""Dynamic-programming benchmark: prints a table and writes benchmarks/results/dp.json.

Usage: ``python benchmarks/bench_dp.py [--quick]`` (the same as ``course bench dp``).
"""

import argparse
import json
from pathlib import Path

from course_lib.dp.bench import format_table, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--quick", action="store_true", help="fewer grids and repeats (about a minute)"
    )
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).parent / "results" / "dp.json"
    )
    args = parser.parse_args()
    results = run(quick=args.quick)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(results, indent=2, default=str))
    print(format_table(results))
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    main()
