"""A small framework for weighted, time-limited checks of a student's function.

A lab's grader module builds one :class:`Grader` per graded function and registers checks on it::

    grade_discounted_return = Grader("discounted_return", reference=reference_fn)

    @grade_discounted_return.check(points=2)
    def matches_reference(student):
        compare_with_reference(student, reference_fn, make_inputs=random_episode)

    @grade_discounted_return.check(points=1, hidden=True)
    def empty_episode(student):
        assert_close(student(np.zeros(0), 0.9), 0.0, what="return of an empty episode")

A notebook test cell then reads ``grade_discounted_return(discounted_return)``: it runs the public
checks, prints one line per check on stdout, and *ends with the points awarded* (a float), which
nbgrader reads as partial credit. The hidden block of the same cell adds
``grade_discounted_return(discounted_return, part="hidden")``.

Nothing here writes to stderr: warnings are recorded and reported on stdout, exceptions raised by
the student's code become a failed check with a one-line message, and a check that runs past its
time limit is interrupted (SIGALRM, on the main thread) and scores 0.

A time limit is CPU time of the thread that runs the check, so that the verdict does not depend on
how busy the machine is (two gradings sharing a core take twice the wall time, the same CPU time)
nor on the library's worker threads (BLAS, torch). Code that waits instead of computing (a sleep, a
read from a pipe) is stopped by a wall-clock backstop, :data:`WALL_FACTOR` times the limit plus
:data:`WALL_SLACK` seconds.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
import warnings
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PARTS = ("public", "hidden", "all")


class CheckFailed(AssertionError):
    """Raised by a check whose expectation does not hold; its message is shown to the student."""


class CheckTimeout(BaseException):
    """Raised inside a check that ran past its time limit.

    A ``BaseException`` (like ``KeyboardInterrupt``), so that a student's ``except Exception:`` does
    not swallow it; and a check that overruns its limit fails even if something caught it.
    """


GRADING_SEED_VARIABLE = "COURSE_GRADING_SEED"
RESULTS_MIME = "application/vnd.course.grading+json"


@dataclass(frozen=True)
class CheckContext:
    """Which check is running: it seeds :func:`fresh_rng`."""

    grader: str
    check: str
    hidden: bool
    draws: list = field(default_factory=lambda: [0], compare=False)


_CONTEXT: contextvars.ContextVar[CheckContext | None] = contextvars.ContextVar(
    "course_check", default=None
)
_PUBLIC_SALT: contextvars.ContextVar[int | None] = contextvars.ContextVar(
    "course_public_salt", default=None
)


@contextlib.contextmanager
def varied_public_inputs(salt: int | None):
    """Inside the block, public checks draw other fixed inputs, one set per ``salt``.

    For soundness sweeps (:mod:`course_lib.grading.soundness`), which measure how often a check
    rejects a correct answer over its input distribution. The stored expectations hold only the
    unsalted inputs: run such a sweep with the reference recording them (``expectations.recording``).
    ``salt=None`` leaves the public inputs as they are.
    """
    token = _PUBLIC_SALT.set(None if salt is None else int(salt))
    try:
        yield
    finally:
        _PUBLIC_SALT.reset(token)


def grading_seed() -> int | None:
    """The submission's grading seed (``$COURSE_GRADING_SEED``), or None outside grading."""
    value = os.environ.get(GRADING_SEED_VARIABLE)
    if value is None or not value.strip():
        return None
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"{GRADING_SEED_VARIABLE} must be an integer, got {value!r}") from None


@dataclass(frozen=True)
class Check:
    """One graded expectation about a student's function.

    Attributes:
        name: short description shown to the student.
        points: points awarded when the check passes (all or nothing).
        run: ``run(student_fn)``; returns normally when the check passes, raises otherwise.
        time_limit: CPU seconds (of the thread running it) the check may take, student code
            included.
        hidden: hidden checks run only in the hidden-tests block of a test cell.
        wall_limit: wall-clock seconds it may take (None: :func:`wall_backstop` of the limit).
    """

    name: str
    points: float
    run: Callable[[Callable], object]
    time_limit: float = 10.0
    hidden: bool = False
    wall_limit: float | None = None

    @property
    def wall_seconds(self) -> float:
        """The wall-clock backstop, s."""
        return wall_backstop(self.time_limit) if self.wall_limit is None else self.wall_limit


@dataclass
class CheckResult:
    """The outcome of one :class:`Check` (``points`` is 0 or ``max_points``)."""

    name: str
    points: float
    max_points: float
    message: str = ""
    seconds: float = 0.0  # wall clock
    hidden: bool = False
    unchecked: bool = False  # the course had no stored expectation: not the answer's fault
    cpu_seconds: float = 0.0  # of the thread that ran the check

    @property
    def passed(self) -> bool:
        return self.points == self.max_points


@dataclass
class Grader:
    """The checks of one graded function.

    Calling the grader on a student's function runs its checks and returns the points earned
    (a float, so that a notebook test cell ending with the call awards partial credit).

    Attributes:
        name: the graded function's name, as the lab asks for it.
        reference: the reference implementation (instructor edition only: ``graders/``).
        checks: registered checks, in order.
        lab: the lab whose function this is (``lab01_returns``): names its stored expectations.
        off_limits: what the function may not run (own-work rule, :mod:`.ownwork`): dotted names
            of the library's implementations of the same computation, or callables.
        hidden_points: points of the hidden checks, which the student edition does not hold;
            the public report says how many points they are worth.
        outcome: its checks judge what the function achieves (a trained policy, a swing-up),
            never a stored output; recording the stored expectations skips it.
    """

    name: str
    reference: Callable | None = None
    checks: list[Check] = field(default_factory=list)
    lab: str | None = None
    off_limits: tuple = ()
    hidden_points: float = 0.0
    outcome: bool = False

    def extend(self, *, reference: Callable, off_limits: Sequence = ()) -> Grader:
        """The instructor's grader: these checks, a reference, and more off-limits code.

        The reference itself is always off limits: a student who calls it earns 0.
        """
        return Grader(
            self.name,
            reference,
            list(self.checks),
            self.lab,
            (*self.off_limits, reference, *off_limits),
            self.hidden_points,
            self.outcome,
        )

    def expected(self, *args, key: str | None = None, using: Callable | None = None, **kwargs):
        """The reference's output on fixed public inputs, from the lab's stored expectations.

        ``using(reference, *args, **kwargs)``, if given, is what is stored instead of
        ``reference(*args, **kwargs)`` (e.g. a loss and its gradient).
        """
        from course_lib.grading import expectations

        return expectations.lookup(self, args, kwargs, key, using)

    def check(
        self,
        points: float,
        *,
        time_limit: float = 10.0,
        hidden: bool = False,
        name=None,
        wall_limit: float | None = None,
    ):
        """Decorator registering ``fn(student)`` as a check worth ``points``.

        ``time_limit`` is in CPU seconds; ``wall_limit`` (default :func:`wall_backstop`) in
        seconds of the wall clock.
        """
        if points <= 0:
            raise ValueError(f"a check must be worth a positive number of points, got {points}")
        if wall_limit is not None and wall_limit < time_limit:
            raise ValueError(
                f"a check's wall_limit ({wall_limit:g} s) is below its CPU limit ({time_limit:g} s)"
            )

        def register(fn):
            title = name or fn.__name__.replace("_", " ")
            wall = None if wall_limit is None else float(wall_limit)
            self.checks.append(Check(title, float(points), fn, float(time_limit), hidden, wall))
            return fn

        return register

    def select(self, part: str = "public") -> list[Check]:
        """The checks of one part: ``"public"``, ``"hidden"`` or ``"all"``."""
        if part not in PARTS:
            raise ValueError(f"part must be one of {PARTS}, got {part!r}")
        if part == "all":
            return list(self.checks)
        return [c for c in self.checks if c.hidden == (part == "hidden")]

    def max_points(self, part: str = "all") -> float:
        """Total points of the checks of ``part``."""
        return float(sum(c.points for c in self.select(part)))

    def evaluate(
        self, student: Callable, part: str = "all", *, own_work: bool = True
    ) -> list[CheckResult]:
        """Run the checks of ``part`` on ``student`` and return their results (prints nothing).

        The student's function is watched for off-limits code (own-work rule); if it ran any,
        every check of this function scores 0 and says what it ran.
        """
        return self.evaluate_with_report(student, part, own_work=own_work)[0]

    def evaluate_with_report(self, student: Callable, part: str = "all", *, own_work=True):
        """``(results, own_work_report)`` of :meth:`evaluate`.

        ``own_work=False`` skips the own-work rule: for running the reference itself.
        """
        from course_lib.grading.ownwork import OffLimits, OwnWorkTracer

        entries = (*self.off_limits, *instructor_references(self.lab)) if own_work else ()
        tracer = OwnWorkTracer(OffLimits.of(entries))
        watched = tracer.wrap(student)
        results = [run_check(c, watched, self.name) for c in self.select(part)]
        if tracer.report.violated:
            message = tracer.report.message()
            for r in results:
                r.points, r.message = 0.0, message
        return results, tracer.report

    def __call__(self, student: Callable, part: str = "public", *, verbose: bool = True) -> float:
        results, own_work = self.evaluate_with_report(student, part)
        points = round(sum(r.points for r in results), 6)
        if verbose:
            print(format_report(self.name, results, part, self.hidden_points))
            emit_record(self, part, results, own_work)
        return points


def instructor_references(lab: str | None) -> tuple:
    """The instructor's reference functions of ``lab``, where its ``graders`` module exists.

    They are off limits to every graded function of the lab, in the public checks too. The
    student edition has no ``graders`` package: then there is nothing to add.
    """
    if not lab:
        return ()
    import importlib
    import importlib.util

    try:
        if importlib.util.find_spec("graders") is None:
            return ()
        module = importlib.import_module(f"graders.{lab}")
    except ImportError:
        return ()
    return tuple(
        fn for name, fn in vars(module).items() if name.startswith("reference_") and callable(fn)
    )


def run_check(check: Check, student: Callable, grader: str = "") -> CheckResult:
    """Run one check on ``student``, never raising and never writing to stderr.

    A check that runs past its limit fails, whether or not the student's code caught the
    interruption.
    """
    from course_lib.grading.expectations import ExpectationMissing

    start, start_cpu = time.perf_counter(), thread_cpu_seconds()
    unchecked = False
    caught: list[warnings.WarningMessage] = []
    token = _CONTEXT.set(CheckContext(grader, check.name, check.hidden))
    try:
        if not callable(student):
            raise CheckFailed(f"expected a function, got {type(student).__name__}")
        with (
            warnings.catch_warnings(record=True) as caught,
            contextlib.redirect_stderr(sys.stdout),
            time_limit(check.time_limit, check.wall_seconds),
        ):
            warnings.simplefilter("always")
            check.run(student)
        message = ""
        points = check.points
        if check.time_limit and (
            thread_cpu_seconds() - start_cpu > check.time_limit
            or time.perf_counter() - start > check.wall_seconds
        ):
            raise CheckTimeout()
    except CheckTimeout:
        points, message = 0.0, _overrun_message(check, time.perf_counter() - start)
    except NotImplementedError:
        points, message = 0.0, "not implemented yet (the function raises NotImplementedError)"
    except ExpectationMissing as error:  # the release's defect, reported as such
        points, unchecked = 0.0, True
        message = f"not checked here, through no fault of your answer: {error}"
    except CheckFailed as error:
        points, message = 0.0, str(error)
    except AssertionError as error:
        points, message = 0.0, str(error) or "an assertion failed"
    except Exception as error:  # the student's code raised: report where, in one line
        points, message = 0.0, describe_exception(error)
    finally:
        _CONTEXT.reset(token)
    if caught and points and check.points:
        message = f"passed with warning: {caught[0].message}"
    return CheckResult(
        check.name,
        points,
        check.points,
        message,
        time.perf_counter() - start,
        check.hidden,
        unchecked,
        thread_cpu_seconds() - start_cpu,
    )


def _overrun_message(check: Check, wall: float) -> str:
    """What the student reads when ``check`` ran past a limit (``wall`` seconds so far)."""
    if wall > check.wall_seconds:
        return (
            f"waited longer than {check.wall_seconds:g} s without finishing (its limit is "
            f"{check.time_limit:g} s of CPU time): is it sleeping, or waiting for input?"
        )
    return f"took longer than {check.time_limit:g} s of CPU time (infinite loop?)"


def describe_exception(error: BaseException) -> str:
    """``"ValueError: msg (line 12 of cell, in discounted_return)"``: the error and where."""
    frames = traceback.extract_tb(error.__traceback__)
    where = ""
    for frame in reversed(frames):
        if "course_lib" not in frame.filename.replace("\\", "/").split("/")[-3:-1]:
            where = f" (line {frame.lineno}, in {frame.name})"
            break
    return f"your code raised {type(error).__name__}: {error}{where}"


WALL_FACTOR = 4.0  # a check may wait this many times its CPU limit...
WALL_SLACK = 30.0  # ...plus this many seconds (a machine four times oversubscribed still passes)


def wall_backstop(cpu_seconds: float) -> float:
    """The wall-clock seconds a check with a CPU limit of ``cpu_seconds`` may take."""
    return WALL_FACTOR * cpu_seconds + WALL_SLACK


def thread_cpu_seconds(ident: int | None = None) -> float:
    """CPU time (user + system, s) of the thread ``ident`` (default: the calling thread): other
    processes and the library's worker threads do not count. Falls back to the process's CPU
    time where threads have no clock."""
    try:
        if ident is None:
            return time.thread_time()
        return time.clock_gettime(time.pthread_getcpuclockid(ident))
    except (AttributeError, OSError):
        return time.process_time()


POLL_SECONDS = 0.05  # how often the watcher reads the clocks, and re-interrupts after a limit


@contextlib.contextmanager
def time_limit(seconds: float, wall_seconds: float | None = None):
    """Raise :class:`CheckTimeout` in the block once the main thread has used ``seconds`` of CPU
    time, or ``wall_seconds`` (default :func:`wall_backstop`) have passed (main thread, Unix only).

    A watcher thread reads both clocks every :data:`POLL_SECONDS` and interrupts the main thread
    with SIGALRM, again at every poll after the limit: code that catches one interruption gets
    the next. Past :data:`OVERRUN_GRACE` more seconds an autograded kernel is stopped.
    """
    usable = (
        seconds
        and seconds > 0
        and hasattr(signal, "pthread_kill")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return
    wall_seconds = wall_backstop(seconds) if wall_seconds is None else wall_seconds

    done = threading.Event()

    def on_alarm(signum, frame):
        if not done.is_set():  # a late interruption of a block that has ended is dropped
            raise CheckTimeout()

    main = threading.main_thread().ident
    start, start_cpu = time.perf_counter(), thread_cpu_seconds(main)

    def watch():
        over_since = None
        while not done.wait(POLL_SECONDS):
            now = time.perf_counter()
            if over_since is None and (
                thread_cpu_seconds(main) - start_cpu > seconds or now - start > wall_seconds
            ):
                over_since = now
            if over_since is not None:
                if now - over_since > OVERRUN_GRACE:
                    _stop_overrun_kernel(seconds)
                with contextlib.suppress(OSError):  # the main thread may just have ended
                    signal.pthread_kill(main, signal.SIGALRM)

    previous = signal.signal(signal.SIGALRM, on_alarm)
    watcher = threading.Thread(target=watch, name="check-time-limit", daemon=True)
    try:
        watcher.start()
    except RuntimeError:  # no thread to spare (a process limit reached): the kernel's CPU clock
        watcher, previous_prof = None, signal.signal(signal.SIGPROF, on_alarm)
        signal.setitimer(signal.ITIMER_PROF, seconds, POLL_SECONDS)
    try:
        yield
    finally:
        done.set()
        if watcher is None:
            signal.setitimer(signal.ITIMER_PROF, 0)
        else:
            watcher.join()
        _let_pending_signals_run()  # with on_alarm still installed: Python would print a warning
        signal.signal(signal.SIGALRM, previous)  # (stderr) for one caught by the default handler
        if watcher is None:
            signal.signal(signal.SIGPROF, previous_prof)


def _let_pending_signals_run() -> None:
    """A Python-level call: the interpreter runs the handlers of signals that arrived before it."""


OVERRUN_GRACE = 10.0  # seconds past a check's limit before an autograded kernel is stopped
OVERRUN_MARKER = ".course-check-overrun"
OVERRUN_EXIT_CODE = 124


def _stop_overrun_kernel(seconds: float) -> None:
    """While autograding, end a kernel whose check swallowed every interruption.

    No Python exception is uncatchable: code that loops under ``except BaseException`` survives
    every :class:`CheckTimeout`. Under ``nbgrader autograde`` the kernel is then stopped, after a
    marker file that tells ``course autograde`` the submission timed out. Elsewhere (a student's
    own session) nothing is killed.
    """
    if os.environ.get("NBGRADER_EXECUTION") != "autograde":
        return
    with contextlib.suppress(OSError):
        Path(OVERRUN_MARKER).write_text(
            f"a check ran {OVERRUN_GRACE:g} s past its {seconds:g} s limit\n"
        )
    os._exit(OVERRUN_EXIT_CODE)


def format_report(
    name: str, results: Sequence[CheckResult], part: str = "public", hidden_points: float = 0.0
) -> str:
    """A few lines for the student: the total, then one line per check."""
    earned = sum(r.points for r in results)
    total = sum(r.max_points for r in results)
    label = {"public": "", "hidden": " (hidden checks)", "all": " (all checks)"}[part]
    head = f"{name}{label}: {earned:g} / {total:g} points"
    if part == "public" and hidden_points:
        head += (
            f" (public checks; hidden checks worth {hidden_points:g} more point"
            f"{'s' if hidden_points != 1 else ''} run when the lab is graded)"
        )
    lines = [head]
    for r in results:
        mark = "PASS" if r.passed else "NOT CHECKED" if r.unchecked else "FAIL"
        line = f"  [{mark}] {r.name} ({r.points:g}/{r.max_points:g})"
        if r.message:
            line += f": {r.message}"
        lines.append(line)
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# Helpers for writing checks


def emit_record(grader: Grader, part: str, results: Sequence[CheckResult], own_work) -> None:
    """Attach the results to the cell as data (a custom MIME type) for ``course autograde``.

    The notebook shows nothing for it; the pipeline reads it to name, in a student's row, the
    checks that failed and what an own-work violation ran.
    """
    try:
        from IPython import get_ipython
        from IPython.display import display
    except ImportError:
        return
    if get_ipython() is None:
        return
    record = {
        "grader": grader.name,
        "part": part,
        "points": sum(r.points for r in results),
        "max_points": sum(r.max_points for r in results),
        "checks": [
            {"name": r.name, "points": r.points, "max": r.max_points, "message": r.message}
            for r in results
        ],
        "own_work": own_work.message() if own_work.violated else "",
        "seed": grading_seed(),
    }
    display({RESULTS_MIME: json.loads(json.dumps(record)), "text/plain": ""}, raw=True)


def fresh_rng(seed: int | None = None) -> np.random.Generator:
    """A generator for a check's random inputs.

    Public checks draw the same inputs every time (their expected outputs are stored with the
    lab). Hidden checks draw from the submission's grading seed (``$COURSE_GRADING_SEED``, set and
    recorded by ``course autograde``), so a regrade with that seed reproduces every input; without
    one they draw fresh entropy. Each call inside one check gives a new, distinct stream.
    """
    if seed is not None:
        return np.random.default_rng(seed)
    context = _CONTEXT.get()
    if context is None:
        return np.random.default_rng()
    draw = context.draws[0]
    context.draws[0] += 1
    names = [zlib.crc32(context.grader.encode()), zlib.crc32(context.check.encode()), draw]
    if not context.hidden:
        salt = _PUBLIC_SALT.get()
        if salt is not None:  # a marker word first: SeedSequence ignores trailing zero words
            names = [*names, 0x5A17, salt]
        return np.random.default_rng(np.random.SeedSequence(names))
    base = grading_seed()
    if base is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence([base, *names]))


def short(value, limit: int = 120) -> str:
    """A compact one-line repr of an input or output for a failure message."""
    if isinstance(value, np.ndarray):
        with np.printoptions(precision=4, threshold=12, edgeitems=3, suppress=True):
            text = f"array(shape={value.shape}, {np.array2string(value, separator=', ')})"
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def as_array(value, what: str) -> np.ndarray:
    """Convert a student's output to a float array, or fail with a clear message."""
    try:
        if hasattr(value, "detach"):  # torch tensor
            value = value.detach().cpu().numpy()
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise CheckFailed(f"{what}: expected numbers, got {short(value)} ({error})") from None
    return array


def assert_close(actual, expected, *, what: str, rtol: float = 1e-6, atol: float = 1e-8):
    """Fail with a message naming ``what`` unless ``actual`` matches ``expected``."""
    actual_arr = as_array(actual, what)
    expected_arr = np.asarray(expected, dtype=float)
    if actual_arr.shape != expected_arr.shape:
        raise CheckFailed(
            f"{what}: expected shape {expected_arr.shape}, got shape {actual_arr.shape}"
        )
    if not np.all(np.isfinite(actual_arr)) and np.all(np.isfinite(expected_arr)):
        raise CheckFailed(f"{what}: got non-finite values {short(actual_arr)}")
    if not np.allclose(actual_arr, expected_arr, rtol=rtol, atol=atol):
        err = np.max(np.abs(actual_arr - expected_arr)) if actual_arr.size else math.nan
        raise CheckFailed(
            f"{what}: expected {short(expected_arr)}, got {short(actual_arr)} "
            f"(largest difference {err:.3g})"
        )


def compare_with_reference(
    student: Callable,
    reference: Callable,
    make_inputs: Callable[[np.random.Generator], tuple],
    *,
    trials: int = 20,
    rng: np.random.Generator | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    describe: Callable[[tuple], str] | None = None,
):
    """Compare ``student(*inputs)`` with ``reference(*inputs)`` on fresh random inputs.

    Args:
        make_inputs: ``make_inputs(rng) -> tuple`` of positional arguments for one trial.
        trials: number of random input tuples.
        rng: input generator (default: fresh entropy, so answers cannot be memorized).
        describe: ``describe(inputs) -> str`` for failure messages (default: a short repr).

    Inputs are copied before each call so that a function that modifies its arguments in place
    is caught (its output is compared with the reference on the original inputs).
    """
    rng = rng or fresh_rng()
    for trial in range(trials):
        inputs = make_inputs(rng)
        expected = reference(*_copy(inputs))
        given = _copy(inputs)
        actual = student(*given)
        label = describe(inputs) if describe else ", ".join(short(x, 60) for x in inputs)
        assert_close(
            actual, expected, what=f"trial {trial + 1} with inputs ({label})", rtol=rtol, atol=atol
        )
        for before, after in zip(inputs, given):
            if isinstance(before, np.ndarray) and not np.array_equal(before, after, equal_nan=True):
                raise CheckFailed(
                    f"your function modified its input array in place ({short(before, 60)})"
                )


def _copy(inputs: tuple) -> tuple:
    return tuple(x.copy() if isinstance(x, np.ndarray) else x for x in inputs)
