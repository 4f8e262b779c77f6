"""Policy-optimization benchmark: our PPO / VPG / REINFORCE against SB3's PPO, one run.

Usage: ``python benchmarks/bench_rl.py [--quick] [--seeds N]`` (the same as ``course bench rl``).
Prints a table and writes benchmarks/results/rl.json.
"""

import argparse
import json
from pathlib import Path

from course_lib.rl.bench import format_table, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="CartPole PPO only (ours and SB3)")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per algorithm (default 5)")
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).parent / "results" / "rl.json"
    )
    args = parser.parse_args()
    results = run(quick=args.quick, seeds=args.seeds)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(results, indent=2))
    print(format_table(results))
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    main()
