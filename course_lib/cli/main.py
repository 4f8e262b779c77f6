"""The ``course`` command: demo, lab, release, validate, autograde, bench, site, hub and collect.

Every error caused by the user's input (a missing lab, folder or notebook, a bad flag) is reported
as one line on stderr with exit status 2, never as a traceback; so is a closed output pipe
(``course validate ... | head``), which ends the command quietly.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys
from pathlib import Path

BENCH_MODULES = {
    "envs": "course_lib.envs.bench",
    "dp": "course_lib.dp.bench",
    "rl": "course_lib.rl.bench",
    "smoothing": "course_lib.compare.bench",  # the estimators, and smoothing against PPO
    "grading": "benchmarks.bench_grading",  # autograde: jobs, Dask, sandbox (instructor edition)
    "graders": "benchmarks.bench_graders",  # soundness: references rejected, mutants passed
    "labs": "benchmarks.bench_labs",  # what autograding one submission of each lab costs
    "robots": "course_lib.robots.bench",
    "ddp": "benchmarks.bench_ddp",  # box-DDP against Crocoddyl's box-FDDP (instructor edition)
    "mpc": "benchmarks.bench_mpc",  # receding-horizon MPC: mismatch, real-time (instructor edition)
    "ppo-ablation": "benchmarks.bench_ppo_ablation",  # our PPO and SB3's, same settings (issue 29)
    "sysid": "benchmarks.bench_sysid",  # the Upkie-like model identified from PyBullet (issue 26)
}
BENCH_TOPICS = tuple(BENCH_MODULES)


class CourseError(Exception):
    """An error to report in one line."""


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors that point to ``--help``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="course",
        description=(
            "Learn or Optimize: a course on reinforcement learning and optimal control for agile "
            "robots. Lectures are in lectures/, labs in labs/; this command runs the demo, opens "
            "JupyterLab, and releases, checks and grades the labs."
        ),
        epilog="Run 'course COMMAND --help' for the options of each command.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    demo = sub.add_parser(
        "demo",
        help="run the main job headless: train/run controllers, write plots and an animation",
        description=(
            "The course's showcase, headless. Runs what the course has built: balancing "
            "controllers on the cart-pole and the Upkie-like balancer (a trained policy checked "
            "on the PyBullet Upkie once that part exists), then writes plots and an animation "
            "into the output folder, whose path it prints."
        ),
    )
    demo.add_argument(
        "--out",
        type=Path,
        default=Path("course_output/demo"),
        help="output folder (default: course_output/demo)",
    )
    demo.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")

    lab = sub.add_parser(
        "lab",
        help="open JupyterLab on the course",
        description=(
            "Start JupyterLab in the course folder (lectures/ and labs/). Any other option is "
            "passed to JupyterLab as it is, e.g. --allow-root (as root in Docker or WSL), "
            "--ip 0.0.0.0, --IdentityProvider.token=SECRET. The server's terminals find the "
            "'course' command of this installation."
        ),
    )
    lab.add_argument("--no-browser", action="store_true", help="do not open a browser")
    lab.add_argument("--port", type=int, default=None, help="port for JupyterLab")

    site = sub.add_parser(
        "site",
        help="build the course website (lectures with their outputs, labs), offline",
        description=(
            "Build the course as a static website: the syllabus, every lecture with its outputs "
            "and reading list, the labs' student pages, and search. Lectures are taken from the "
            "cache of executed lectures (course_output/executed/, filled by the lecture tests and "
            "by this command) when their source is unchanged; the others are executed first. "
            "Open OUT/index.html in a browser: no network is needed."
        ),
    )
    site.add_argument(
        "--out", type=Path, default=None, help="output folder (default: course_output/site)"
    )
    site.add_argument(
        "--no-execute",
        action="store_true",
        help="do not execute lectures missing from the cache: show them as 'not yet executed'",
    )

    release = sub.add_parser(
        "release",
        help="regenerate labs/ from solutions/ with nbgrader",
        description=(
            "Generate the student version of labs (solutions replaced by stubs, hidden tests "
            "removed) from the instructor's sources solutions/LAB/LAB.ipynb into labs/LAB/."
        ),
    )
    release.add_argument(
        "labs",
        nargs="*",
        metavar="LAB",
        help="labs to release, by name or unique prefix (default: all)",
    )
    release.add_argument(
        "--dest", type=Path, default=None, help="folder to write into instead of labs/"
    )
    release.add_argument(
        "--student-edition",
        type=Path,
        default=None,
        metavar="DIR",
        help=(
            "also write the student edition into DIR (new or empty): lectures, released labs, "
            "the library and its public self-checks, and nothing that answers a lab"
        ),
    )
    release.add_argument(
        "--edition-only",
        action="store_true",
        help="with --student-edition: build it from the committed labs/ without releasing again",
    )

    validate = sub.add_parser(
        "validate",
        help="run one lab notebook and print the points of each check",
        description=(
            "A student's self-check: execute NOTEBOOK top to bottom, as the grader will, and "
            "print the points of each graded cell. Hidden checks run only when the lab is graded."
        ),
    )
    validate.add_argument("notebook", type=Path, metavar="NOTEBOOK", help="path to a lab .ipynb")
    validate.add_argument(
        "--timeout", type=int, default=600, help="per-cell time limit in seconds (default: 600)"
    )

    autograde = sub.add_parser(
        "autograde",
        help="grade a folder of submissions; write grades.csv and feedback",
        description=(
            "Grade every submission of LAB in SUBMISSIONS_DIR, laid out as "
            "<student>/<LAB>.ipynb or <student>/<LAB>/<LAB>.ipynb. Each submission is graded by "
            "nbgrader in its own private folder, so one that loops, crashes or is not a notebook "
            "gets a status in its row and cannot affect any other grade. Writes grades.csv "
            "(points per check, total, max, status) and feedback/<student>.html."
        ),
    )
    autograde.add_argument("lab", metavar="LAB", help="lab name or unique prefix, e.g. lab01")
    autograde.add_argument("submissions", type=Path, metavar="SUBMISSIONS_DIR")
    autograde.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="submissions graded at once (default: number of cores)",
    )
    autograde.add_argument(
        "--timeout",
        type=int,
        default=None,
        help="per-cell time limit in seconds (default: nbgrader_config.py)",
    )
    autograde.add_argument(
        "--out", type=Path, default=None, help="output folder (default: ./LAB-grades)"
    )
    autograde.add_argument(
        "--no-sandbox",
        action="store_true",
        help="run submissions without the bubblewrap sandbox (stamped in every row's notes)",
    )
    autograde.add_argument(
        "--seeds-from",
        type=Path,
        default=None,
        metavar="GRADES_CSV",
        help="reuse the grading seeds recorded in a previous grades.csv (a reproducible regrade)",
    )
    autograde.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help=(
            "grade on an existing Dask cluster: its scheduler's address (tcp://host:port) or "
            "scheduler file (default: $COURSE_DASK_SCHEDULER; neither: local processes)"
        ),
    )
    autograde.add_argument(
        "--student",
        action="append",
        default=None,
        metavar="ID",
        help=(
            "grade only this student (repeatable), again if --out has a row for them (same "
            "seed); every other row is kept"
        ),
    )

    bench = sub.add_parser(
        "bench",
        help="run a benchmark: print a table and write JSON",
        description=(
            "Run one of the side-by-side benchmarks of benchmarks/ and print its table. "
            "Results are written as JSON (default: benchmarks/results/TOPIC.json)."
        ),
    )
    bench.add_argument(
        "topic", choices=BENCH_TOPICS, metavar="TOPIC", help=f"one of: {', '.join(BENCH_TOPICS)}"
    )
    bench.add_argument("--quick", action="store_true", help="a shorter run (smaller sizes)")
    bench.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="seeds per method, for benchmarks that take it (rl, ppo-ablation)",
    )
    bench.add_argument("--out", type=Path, default=None, help="where to write the JSON")

    from course_lib.cli import collect, hub

    hub.add_parser(sub)
    collect.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        try:
            return _run(argv)
        finally:
            sys.stdout.flush()  # a closed pipe shows here, not in Python's exit
    except BrokenPipeError:
        # The reader of our output went away (`course validate ... | head`): stop quietly, and
        # point stdout at devnull so that Python's own flush at exit does not fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a program stopped by a closed pipe


def _run(argv: list[str] | None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra and args.command != "lab":  # only `course lab` passes options on (to JupyterLab)
        parser.parse_args(argv)  # reports the unknown argument and exits 2
    args.extra = extra
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return COMMANDS[args.command](args) or 0
    except KeyboardInterrupt:
        print("course: interrupted", file=sys.stderr)
        return 130
    except CourseError as error:
        print(f"course {args.command}: error: {error}", file=sys.stderr)
        return 2
    except Exception as error:
        from course_lib.grading.pipeline import PipelineError

        if isinstance(error, PipelineError):
            first = str(error)
            print(f"course {args.command}: error: {first}", file=sys.stderr)
            return 2
        raise


def cmd_demo(args) -> int:
    from course_lib.cli.demo import run_demo

    out = run_demo(args.out, seed=args.seed)
    print(f"demo outputs written to {out.resolve()}")
    return 0


def lab_root() -> Path:
    """The folder JupyterLab opens: ``$COURSE_ROOT``, else the course clone holding this package.

    A student edition has no ``solutions/``: ``lectures/`` or ``labs/`` is enough.
    """
    env = os.environ.get("COURSE_ROOT")
    root = Path(env) if env else Path(__file__).resolve().parents[2]
    if not any((root / name).is_dir() for name in ("lectures", "labs")):
        raise CourseError(
            f"no lectures/ or labs/ folder in {root}: run from a clone of the course "
            "(pip install -e .) or set COURSE_ROOT"
        )
    return root


POSIX_SHELLS = {"sh", "bash", "zsh", "dash", "ksh"}


def lab_command(args) -> tuple[list[str], dict[str, str]]:
    """The JupyterLab command line and environment of ``course lab``.

    The interpreter's ``bin`` folder goes first on ``PATH`` so that the server's kernels and
    terminals find this installation's ``course``, ``jupyter`` and ``python`` even when the
    server was not started from an activated shell. A terminal is a login shell when the server
    has no tty, and Debian's ``/etc/profile`` then resets ``PATH``: the terminal's shell command
    puts the folder back after the profile and goes on as an interactive shell.
    """
    root = lab_root()
    bin_dir = str(Path(sys.executable).parent)
    command = [sys.executable, "-m", "jupyterlab", f"--notebook-dir={root}"]
    if args.no_browser:
        command.append("--no-browser")
    if args.port:
        command.append(f"--port={args.port}")
    shell = os.environ.get("SHELL") or shutil.which("sh") or "/bin/sh"
    own_shell = any(a.startswith("--ServerApp.terminado_settings") for a in args.extra)
    if Path(shell).name in POSIX_SHELLS and not own_shell:
        login = f'PATH={shlex.quote(bin_dir)}:"$PATH"; export PATH; exec {shlex.quote(shell)} -i'
        settings = {"shell_command": [shell, "-l", "-c", login]}
        command.append(f"--ServerApp.terminado_settings={json.dumps(settings)}")
    command.extend(args.extra)
    env = dict(os.environ)
    rest = [p for p in env.get("PATH", "").split(os.pathsep) if p and p != bin_dir]
    env["PATH"] = os.pathsep.join([bin_dir, *rest])
    return command, env


def cmd_lab(args) -> int:
    command, env = lab_command(args)
    os.execve(sys.executable, command, env)
    return 0  # not reached


def cmd_site(args) -> int:
    from course_lib.site.build import SiteError, build_site

    try:
        report = build_site(args.out, execute=not args.no_execute)
    except SiteError as error:
        raise CourseError(str(error)) from None
    print(
        f"site written to {(report.out / 'index.html').resolve()} in {report.seconds:.0f} s "
        f"({len(report.cached)} lectures from the cache, {len(report.executed)} executed, "
        f"{len(report.not_executed)} not yet executed)"
    )
    return 0


def cmd_release(args) -> int:
    from course_lib.grading.pipeline import release

    if args.edition_only and args.student_edition is None:
        raise CourseError("--edition-only goes with --student-edition DIR")
    if not args.edition_only:
        for folder in release(args.labs or None, dest=args.dest):
            print(f"released {folder}")
    if args.student_edition is not None:
        from course_lib.grading.edition import build_student_edition
        from course_lib.grading.pipeline import course_root

        edition = build_student_edition(args.student_edition, course_root())
        print(f"student edition written to {edition.resolve()}")
    return 0


def cmd_validate(args) -> int:
    from course_lib.grading.pipeline import format_scores, validate

    scores = validate(args.notebook, timeout=args.timeout)
    print(format_scores(scores, args.notebook))
    return 0


def cmd_autograde(args) -> int:
    from course_lib.grading.pipeline import autograde, recorded_seeds, resolve_lab

    if args.jobs < 1:
        raise CourseError(f"--jobs must be at least 1, got {args.jobs}")
    if args.timeout is not None and args.timeout < 1:
        raise CourseError(f"--timeout must be at least 1 second, got {args.timeout}")
    lab = resolve_lab(args.lab)
    if not args.submissions.is_dir():
        raise CourseError(f"submissions folder {args.submissions} does not exist")
    out = args.out or Path(f"{lab}-grades")

    graded = []

    def report(grade):
        graded.append(grade.student)
        print(
            f"  {grade.student}: {grade.total:g} / {grade.max_points:g} ({grade.status}, "
            f"{grade.seconds:.1f} s)",
            flush=True,
        )

    where = args.scheduler or os.environ.get("COURSE_DASK_SCHEDULER")
    print(
        f"grading {lab} in {args.submissions} "
        + (f"on the Dask cluster {where}..." if where else f"with {args.jobs} job(s)..."),
        flush=True,
    )
    seeds = recorded_seeds(args.seeds_from, lab) if args.seeds_from else None
    grades = autograde(
        lab,
        args.submissions,
        out,
        jobs=args.jobs,
        timeout=args.timeout,
        on_done=report,
        sandbox=not args.no_sandbox,
        seeds=seeds,
        only=args.student,
        scheduler=args.scheduler,
    )
    print(
        f"{len(graded)} submission(s) graded now, {len(grades)} rows in all; wrote "
        f"{out / 'grades.csv'} and {out / 'feedback'}/"
    )
    return 0


def cmd_bench(args) -> int:
    import importlib
    import inspect
    import json

    from course_lib.grading.pipeline import course_root

    if BENCH_MODULES[args.topic].startswith("benchmarks."):
        sys.path.insert(0, str(course_root()))
    try:
        module = importlib.import_module(BENCH_MODULES[args.topic])
    except ModuleNotFoundError as error:
        raise CourseError(f"no benchmark for {args.topic} yet ({error})") from None
    options = {"quick": args.quick}
    if args.seeds is not None:
        if "seeds" not in inspect.signature(module.run).parameters:
            raise CourseError(f"the {args.topic} benchmark takes no --seeds")
        if args.seeds < 1:
            raise CourseError(f"--seeds must be at least 1, got {args.seeds}")
        options["seeds"] = args.seeds
    results = module.run(**options)
    print(module.format_table(results))
    from course_lib.grading.pipeline import course_root

    out = args.out or course_root() / "benchmarks" / "results" / f"{args.topic}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2, default=str))
    print(f"results written to {out}")
    return 0


def cmd_hub(args) -> int:
    from course_lib.cli.hub import cmd_hub as run

    return run(args)


def cmd_collect(args) -> int:
    from course_lib.cli.collect import cmd_collect as run

    return run(args)


COMMANDS = {
    "demo": cmd_demo,
    "lab": cmd_lab,
    "release": cmd_release,
    "validate": cmd_validate,
    "autograde": cmd_autograde,
    "bench": cmd_bench,
    "site": cmd_site,
    "hub": cmd_hub,
    "collect": cmd_collect,
}
