"""The dp benchmark: ``python benchmarks/bench_dp.py [OPTIONS]`` is ``course bench dp``.

It prints a table and writes ``benchmarks/results/dp.json``; ``--help`` lists the options.
"""

import sys

from course_lib.cli.main import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "dp", *sys.argv[1:]]))
