"""Outcome checks shared by the labs whose last part is a training run, and the route to the outcome.

A lab's training function is given (a locked cell): it builds the lab's configuration at the seed
it is asked for and hands the student's functions to the course trainer (``course_lib.rl.train``).
Its check judges the outcome, a policy that solves the task (:func:`check_cartpole_run`), *and* that
the outcome came by that route (:func:`check_training_route`), so that another route to a trained
policy earns nothing: a seed other than the one asked for, a run that does not use the student's
functions (hand-written copies, other pieces, another algorithm of the library), another budget or
other hyperparameters, or several runs of which one is returned.

How the route is checked (:class:`TrainingRoute` says what the given function does):

1. **The student's functions** are the ones the training function finds by their names in its
   module, the notebook (``train_ppo.__globals__["gae"]``), which is where the given
   cell looks them up. While the graded run lasts, each is replaced there by a recorder that calls
   it, counts its calls and keeps a copy of the inputs of the first ones (calls the trainer makes:
   a call from one of the student's functions to another is not counted); the names are put back
   afterwards.
2. Each function must have been called; the run returned must have been made with the lab's
   configuration at the asked seed (``result.config``; every field but ``log_dir``); the function
   the trainer calls once per iteration (log-probabilities or advantages) must have been called
   once per iteration of the returned run (more calls: more than one run).
3. **Replay**: the course trainer runs the lab's configuration at the asked seed with the student's
   functions for the first ``replayed_iterations`` iterations (and the next rollout), and every
   call it makes must be the recorded one, same function, same inputs. The inputs of a call carry
   the outputs of the calls before it (the log-probabilities or weights a loss gets come from
   the student's other function; the next rollout comes from the policy the loss updated), so the replay shows that the student's
   outputs were used, not only that the functions were called.
4. **Probe**: the training function is called with another seed (fixed in the public check, drawn
   from the grading seed in the hidden one) and stopped at the start of its second iteration; the
   trainer's first iteration at that seed must be what it ran. A function that always trains
   with seed 0 passes step 3 when asked for seed 0, and fails here.

A lab whose students write the loop themselves (lab 3) gives the route the loop its text
specifies (``TrainingRoute.runner``) in place of the trainer, what to keep of the pieces' arguments
(``snapshot``: a policy's parameters, an optimizer's settings, the episodes) and what to count
over the whole run (``observe``); the configuration and iteration-count checks of step 2 are then
the lab's own (one policy trained and returned, the budget of episodes).

The replay and the probe cost a few iterations each: under 1 s on top of the graded run.
Neither can reject a correct solution: the trainer is deterministic for a given seed and given
functions (bit-identical calls in the same process), so the given cell's run and the replay make
the same calls; the comparison still allows differences in the last bits (relative 1e-6).

Known limit: past the replayed iterations the route rests on the configuration and the call
count, so a run written to call the student's functions as the trainer does and then, later in
the run, to use other outputs is not seen. Such a run needs a correct copy of the functions,
which could as well have been handed in (the similarity report is where a copy shows).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import inspect
import os
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from course_lib.grading.checks import CheckFailed
from course_lib.rl import evaluate, train

# Tolerance of the replay's comparison (the replay is deterministic: this only absorbs last bits).
REPLAY_RTOL, REPLAY_ATOL = 1e-6, 1e-7
# Config fields that do not change what is trained.
NEUTRAL_FIELDS = ("log_dir",)


def check_cartpole_run(
    result,
    *,
    algorithm: str,
    function: str,
    seed: int,
    eval_seed: int,
    env_id: str,
    solved: float,
    min_score: float = 450.0,
) -> None:
    """Fail unless ``result`` (of ``course_lib.rl.train``) solved the task and still does.

    The trainer's own evaluation must have reached ``solved``, and the final policy must average
    at least ``min_score`` on 20 fresh deterministic episodes seeded from ``eval_seed``.
    """
    _check_is_train_result(result, function)
    if not result.solved:
        last = [round(e[2]) for e in result.evaluations[-3:]]
        raise CheckFailed(
            f"{algorithm} (seed {seed}) did not reach a deterministic mean return of {solved:g} "
            f"within {result.timesteps} steps ({result.episodes} episodes); last evaluations {last}"
        )
    score = float(np.mean(evaluate(result.policy, env_id, n_episodes=20, seed=eval_seed)))
    if score < min_score:
        raise CheckFailed(
            f"the trained policy averages {score:.0f} on 20 fresh episodes (need {min_score:g})"
        )


def _check_is_train_result(result, function: str) -> None:
    if not hasattr(result, "policy") or not hasattr(result, "timesteps"):
        raise CheckFailed(
            f"{function} must return the result of train(), got {type(result).__name__}"
        )


# ----------------------------------------------------------------------------------------------
# The route


@dataclass(frozen=True)
class TrainingRoute:
    """What a lab's given training function does.

    Attributes:
        function: its name in the notebook (``"train_ppo"``).
        config: ``config(seed) -> TrainConfig``, the lab's configuration.
        pieces: ``(trainer keyword, the student's function name)`` pairs it hands to the trainer;
            the first is the one the trainer calls once per iteration.
        replayed_iterations: iterations of the graded run the replay compares.
        runner: ``runner(config, **pieces)`` runs the lab's loop with the given pieces (the
            replay's); default: the course trainer (``train(config, **pieces)``). A lab whose
            students write the loop themselves (lab 3) gives the loop its text specifies.
        snapshot: ``snapshot(value)``, what is kept of each argument of a recorded call and
            compared in the replay (default: a copy of tensors and arrays, other values as they
            are); a lab whose pieces take a policy or an optimizer keeps their numbers.
        observe: ``observe(run, args, kwargs)``, called on every call of the per-iteration
            function (kept or not): what the lab's check needs of the whole run (``run.extra``).
    """

    function: str
    config: Callable
    pieces: tuple[tuple[str, str], ...]
    replayed_iterations: int = 3
    runner: Callable | None = None
    snapshot: Callable | None = None
    observe: Callable | None = None

    @property
    def names(self) -> list[str]:
        return [name for _, name in self.pieces]

    @property
    def per_iteration(self) -> str:
        return self.pieces[0][1]


class StopRun(BaseException):
    """Raised into a training run to stop it (a ``BaseException``: ``except Exception`` lets it
    through, like :class:`~course_lib.grading.checks.CheckTimeout`)."""


class _Diverged(Exception):
    """The replay made a call that the recorded run did not."""


@dataclass
class Call:
    """One call of a student's function: its name and a copy of its inputs."""

    name: str
    iteration: int
    args: tuple
    kwargs: dict


@dataclass
class RecordedRun:
    """What :func:`record_run` saw: the result, the first calls in full, and every call counted."""

    seed: int
    result: object = None
    calls: list[Call] = field(default_factory=list)
    counts: Counter = field(default_factory=Counter)
    iterations: int = 0  # calls of the per-iteration function
    truncated: bool = False  # ``calls`` holds only the first iterations
    stopped: bool = False  # the run was stopped (a probe)
    missing: list[str] = field(default_factory=list)  # functions not found where expected
    pieces: dict = field(default_factory=dict)  # name -> the student's function (unwrapped)
    extra: dict = field(default_factory=dict)  # what ``route.observe`` kept of the whole run


def _snapshot(value):
    if isinstance(value, dict):
        return {k: _snapshot(v) for k, v in value.items()}
    if isinstance(value, torch.Tensor):
        return value.detach().clone()
    if isinstance(value, np.ndarray):
        return value.copy()
    return value


class _Recorder:
    """Wraps the student's functions: counts every call, keeps the first ``keep`` iterations'."""

    def __init__(self, run: RecordedRun, route: TrainingRoute, keep: int, stop_after: int | None):
        self.run, self.route, self.keep, self.stop_after = run, route, keep, stop_after
        self.depth = 0

    def wrap(self, name: str, fn: Callable) -> Callable:
        run = self.run

        def recorded(*args, **kwargs):
            if self.depth:  # called by another of the student's functions, not by the trainer
                return fn(*args, **kwargs)
            if name == self.route.per_iteration:
                run.iterations += 1
                if self.route.observe is not None:
                    self.route.observe(run, args, kwargs)
            run.counts[name] += 1
            # keep iterations 1..keep, and the per-iteration call that starts iteration keep + 1
            if run.iterations <= self.keep or (
                run.iterations == self.keep + 1 and name == self.route.per_iteration
            ):
                keep = self.route.snapshot or _snapshot
                run.calls.append(
                    Call(name, run.iterations, tuple(map(keep, args)),
                         {k: keep(v) for k, v in kwargs.items()})
                )  # fmt: skip
            else:
                run.truncated = True
            if self.stop_after is not None and run.iterations > self.stop_after:
                run.stopped = True
                raise StopRun()
            self.depth += 1
            try:
                return fn(*args, **kwargs)
            finally:
                self.depth -= 1

        recorded.__name__ = getattr(fn, "__name__", name)
        return recorded


def student_namespace(student: Callable) -> dict | None:
    """The globals where the graded function looks its names up (a notebook's namespace)."""
    fn = student
    for _ in range(4):  # the own-work tracer's wrapper, a partial (a check binds arguments)
        fn = getattr(fn, "__wrapped_student__", fn)
        if isinstance(fn, functools.partial):
            fn = fn.func
    fn = inspect.unwrap(fn)  # a decorated function
    namespace = getattr(fn, "__globals__", None)
    return namespace if isinstance(namespace, dict) else None


@contextlib.contextmanager
def _plugged(namespace: dict | None, wrappers: dict[str, Callable]):
    """``namespace``'s functions replaced by ``wrappers`` inside the block."""
    saved = {name: namespace[name] for name in wrappers} if namespace is not None else {}
    try:
        if namespace is not None:
            namespace.update(wrappers)
        yield
    finally:
        if namespace is not None:
            namespace.update(saved)


@contextlib.contextmanager
def _no_progress_bars():
    previous = os.environ.get("COURSE_PROGRESS")
    os.environ["COURSE_PROGRESS"] = "0"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("COURSE_PROGRESS", None)
        else:
            os.environ["COURSE_PROGRESS"] = previous


def _found_pieces(namespace: dict | None, route: TrainingRoute) -> dict[str, Callable]:
    if namespace is None:
        return {}
    return {name: namespace[name] for name in route.names if callable(namespace.get(name))}


def record_run(
    student: Callable, route: TrainingRoute, seed: int, *, stop_after: int | None = None
) -> RecordedRun:
    """Call ``student(seed)`` with the student's functions recorded (see the module docstring).

    ``stop_after``: stop the run (:class:`StopRun`) when iteration ``stop_after + 1`` starts.
    Exceptions of the student's code propagate (a stub's NotImplementedError, say).
    """
    namespace = student_namespace(student)
    pieces = _found_pieces(namespace, route)
    run = RecordedRun(seed, missing=[n for n in route.names if n not in pieces], pieces=pieces)
    keep = route.replayed_iterations if stop_after is None else stop_after
    recorder = _Recorder(run, route, keep, stop_after)
    wrappers = {name: recorder.wrap(name, fn) for name, fn in pieces.items()}
    with _plugged(namespace, wrappers):
        if stop_after is None:
            run.result = student(seed)
        else:
            try:
                with _no_progress_bars():
                    run.result = student(seed)
            except StopRun:
                pass
            else:
                if run.stopped:
                    raise CheckFailed(
                        f"{route.function}({seed}) went on after the check stopped its run "
                        "(it caught the check's interruption)"
                    )
    return run


def _names_of(fn: Callable, count: int) -> list[str]:
    try:
        names = [
            p.name for p in inspect.signature(fn).parameters.values()
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]  # fmt: skip
    except (TypeError, ValueError):
        names = []
    return names[:count] + [f"argument {i + 1}" for i in range(len(names), count)]


def _as_numbers(value):
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    if isinstance(value, np.ndarray | float | int | bool | np.number):
        return np.asarray(value)
    return None


def _value_difference(want, got) -> str | None:
    """How ``got`` differs from ``want`` (None: the same, up to the last bits)."""
    if isinstance(want, dict) and isinstance(got, dict):
        if set(want) != set(got):
            return f"{sorted(got)} instead of {sorted(want)}"
        for key in want:
            diff = _value_difference(want[key], got[key])
            if diff:
                return f"{key}: {diff}"
        return None
    a, b = _as_numbers(want), _as_numbers(got)
    if a is None or b is None:
        return None if want is got or want == got else f"{got!r} instead of {want!r}"
    if a.shape != b.shape:
        return f"shape {b.shape} instead of {a.shape}"
    if a.dtype == bool or b.dtype == bool or (a.dtype.kind in "iu" and b.dtype.kind in "iu"):
        bad = int(np.sum(a != b))
        return f"{bad} of {a.size} entries differ" if bad else None
    a, b = a.astype(np.float64), b.astype(np.float64)
    if np.allclose(a, b, rtol=REPLAY_RTOL, atol=REPLAY_ATOL, equal_nan=True):
        return None
    err = float(np.nanmax(np.abs(a - b))) if a.size else 0.0
    return f"largest difference {err:.3g}"


def _call_difference(want: Call, name: str, args: tuple, kwargs: dict, fn: Callable) -> str | None:
    if want.name != name:
        return f"the trainer called {name} where the run called {want.name}"
    if len(want.args) != len(args) or set(want.kwargs) != set(kwargs):
        return f"{name} got {len(want.args)} arguments in the run, {len(args)} from the trainer"
    labels = _names_of(fn, len(args))
    for label, w, g in zip(labels, want.args, args):
        diff = _value_difference(w, g)
        if diff:
            return f"{name}'s {label}: {diff}"
    for key in want.kwargs:
        diff = _value_difference(want.kwargs[key], kwargs[key])
        if diff:
            return f"{name}'s {key}: {diff}"
    return None


def replay(route: TrainingRoute, pieces: dict[str, Callable], run: RecordedRun) -> str | None:
    """Run the course trainer at ``run.seed`` with ``pieces`` over ``run.calls``.

    Returns the first difference, described, or None when the trainer made the recorded calls.
    """
    position = 0

    def replaying(name: str, fn: Callable) -> Callable:
        def replayed(*args, **kwargs):
            nonlocal position
            if position == len(run.calls):
                if run.truncated or run.stopped:
                    raise StopRun()  # every recorded call was made: the replay is done
                raise _Diverged(
                    f"the run made {len(run.calls)} calls of your functions and stopped; the "
                    f"{'trainer' if route.runner is None else 'loop'} goes on"
                )
            want = run.calls[position]
            keep = route.snapshot
            if keep is None:
                diff = _call_difference(want, name, args, kwargs, fn)
            else:
                kept = {k: keep(v) for k, v in kwargs.items()}
                diff = _call_difference(want, name, tuple(map(keep, args)), kept, fn)
            if diff:
                raise _Diverged(f"call {position + 1} (iteration {want.iteration}): {diff}")
            position += 1
            return fn(*args, **kwargs)

        return replayed

    keywords = {kw: replaying(name, pieces[name]) for kw, name in route.pieces}
    try:
        if route.runner is None:
            train(route.config(run.seed), show_progress=False, **keywords)
        else:
            route.runner(route.config(run.seed), **keywords)
    except StopRun:
        pass
    except _Diverged as error:
        return str(error)
    if position < len(run.calls):
        return (
            f"the {'trainer' if route.runner is None else 'loop'} finished after {position} calls "
            "of your functions; the run made more "
            f"({len(run.calls)} recorded)"
        )
    return None


def _config_difference(config, expected) -> str | None:
    if not dataclasses.is_dataclass(config) or type(config) is not type(expected):
        return f"its result has no training configuration ({type(config).__name__})"
    got, want = config.to_dict(), expected.to_dict()
    fields = [k for k in want if k not in NEUTRAL_FIELDS and got.get(k) != want[k]]
    if not fields:
        return None
    return ", ".join(f"{k} {got.get(k)!r} (the lab's: {want[k]!r})" for k in fields)


def check_training_route(
    student: Callable, route: TrainingRoute, run: RecordedRun, probe_seed: int
) -> None:
    """Fail unless ``run`` (of :func:`record_run`) is the given function's route (module docstring).

    Calls ``student(probe_seed)`` once (stopped after its first iteration).
    """
    f = route.function
    names = route.names
    listed = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    route_name = "trainer" if route.runner is None else "loop"  # the given cell's, or the student's
    asked = f"the lab's {route_name} with your {listed} at the seed asked for"
    if run.missing:
        raise CheckFailed(
            f"{f} must find your {', '.join(run.missing)} where it is defined (the notebook): "
            "no such function there"
        )
    for name in route.names:
        if not run.counts[name]:
            raise CheckFailed(
                f"{f}({run.seed}) never called your {name}: the run must be {asked} "
                "(a run by another route earns nothing)"
            )
    if route.runner is None:  # the given cell's run of the course trainer
        _check_trainer_result(f, route, run)
    loop = f"{route_name}'s" if route.runner is None else "lab's loop's"
    diff = replay(route, run.pieces, run)
    if diff:
        raise CheckFailed(
            f"{f}({run.seed}) is not {asked}: replayed, the {loop} {diff} (were your "
            "functions' outputs used, with the lab's configuration?)"
        )
    probe = record_run(student, route, probe_seed, stop_after=1)
    diff = "no call of your functions" if not probe.calls else replay(route, run.pieces, probe)
    if diff:
        raise CheckFailed(
            f"asked for seed {probe_seed}, {f} did not train with it: the {loop} first "
            f"iteration at seed {probe_seed} differs from what it ran ({diff})"
        )


def _check_trainer_result(f: str, route: TrainingRoute, run: RecordedRun) -> None:
    """The run returned is one run of the course trainer with the lab's configuration."""
    _check_is_train_result(run.result, f)
    diff = _config_difference(getattr(run.result, "config", None), route.config(run.seed))
    if diff:
        raise CheckFailed(
            f"{f}({run.seed}) returned a run with another configuration than the lab's: {diff}"
        )
    series = getattr(getattr(run.result, "log", None), "series", None)
    if not callable(series):
        raise CheckFailed(f"{f} must return the result of train(): its result has no training log")
    iterations = len(series("time/total_timesteps")[0])
    if run.counts[route.per_iteration] != iterations:
        raise CheckFailed(
            f"{f}({run.seed}) called your {route.per_iteration} {run.counts[route.per_iteration]} "
            f"times, but the run it returned has {iterations} iterations (one call each): "
            "was more than one run trained?"
        )


def check_training(
    student: Callable,
    route: TrainingRoute,
    *,
    seed: int,
    probe_seed: int,
    **outcome,
) -> None:
    """The route (:func:`check_training_route`), then the outcome (:func:`check_cartpole_run`)."""
    run = record_run(student, route, seed)
    check_training_route(student, route, run, probe_seed)
    check_cartpole_run(run.result, function=route.function, seed=seed, **outcome)
