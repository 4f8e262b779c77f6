"""The smoothing benchmark: ``python benchmarks/bench_smoothing.py [OPTIONS]`` is ``course bench smoothing``.

It prints a table and writes ``benchmarks/results/smoothing.json``; ``--help`` lists the options.
"""

import sys

from course_lib.cli.main import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "smoothing", *sys.argv[1:]]))
