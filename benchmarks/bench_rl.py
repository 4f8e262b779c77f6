"""The rl benchmark: ``python benchmarks/bench_rl.py [OPTIONS]`` is ``course bench rl``.

It prints a table and writes ``benchmarks/results/rl.json``; ``--help`` lists the options.
"""

import sys

from course_lib.cli.main import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "rl", *sys.argv[1:]]))
