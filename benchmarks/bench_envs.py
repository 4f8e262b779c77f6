"""The envs benchmark: ``python benchmarks/bench_envs.py [OPTIONS]`` is ``course bench envs``.

It prints a table and writes ``benchmarks/results/envs.json``; ``--help`` lists the options.
"""

import sys

from course_lib.cli.main import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "envs", *sys.argv[1:]]))
