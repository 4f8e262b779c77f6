"""The check framework: points, time limits, messages, and nothing on stderr."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from course_lib.grading.checks import (
    CheckFailed,
    Grader,
    assert_close,
    compare_with_reference,
    format_report,
)


def make_grader() -> Grader:
    grader = Grader("square", reference=lambda x: x * x)

    @grader.check(points=2)
    def of_three(student):
        assert_close(student(3.0), 9.0, what="square of 3")

    @grader.check(points=1, hidden=True, time_limit=0.5)
    def on_random_inputs(student):
        compare_with_reference(student, grader.reference, lambda rng: (rng.normal(size=4),))

    return grader


def test_points_are_the_sum_of_passed_checks(capsys):
    grader = make_grader()
    assert grader(lambda x: x * x) == 2.0
    assert grader(lambda x: x * x, part="hidden") == 1.0
    assert grader(lambda x: x * x, part="all") == 3.0
    assert grader(lambda x: x + 6, part="all") == 2.0  # right at 3 only
    out = capsys.readouterr()
    assert "square (all checks): 2 / 3 points" in out.out and "[FAIL] on random inputs" in out.out
    assert out.err == ""


def test_max_points_by_part():
    grader = make_grader()
    assert (grader.max_points("public"), grader.max_points("hidden"), grader.max_points()) == (
        2.0,
        1.0,
        3.0,
    )
    with pytest.raises(ValueError, match="part must be one of"):
        grader.select("secret")


def test_an_infinite_loop_is_interrupted_at_the_time_limit():
    grader = make_grader()

    def loops(x):
        while True:
            pass

    results = grader.evaluate(loops, "hidden")
    assert results[0].points == 0
    assert "took longer than 0.5 s" in results[0].message
    assert results[0].seconds < 2


def test_student_exceptions_become_one_line_messages():
    grader = make_grader()

    def broken(x):
        return undefined_name  # noqa: F821

    (result,) = grader.evaluate(broken, "public")
    assert result.points == 0
    assert result.message.startswith("your code raised NameError")
    assert "in broken" in result.message
    (stub,) = grader.evaluate(lambda x: (_ for _ in ()).throw(NotImplementedError()), "public")
    assert "not implemented" in stub.message


def test_warnings_and_stderr_writes_never_reach_stderr(capsys):
    import sys

    grader = make_grader()

    def noisy(x):
        warnings.warn("careful", RuntimeWarning, stacklevel=1)
        print("debug output", file=sys.stderr)
        return x * x

    assert grader(noisy, part="all") == 3.0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert "debug output" in captured.out


def test_shape_and_value_mismatches_are_explained():
    with pytest.raises(CheckFailed, match=r"expected shape \(3,\), got shape \(2,\)"):
        assert_close(np.zeros(2), np.zeros(3), what="x")
    with pytest.raises(CheckFailed, match="largest difference 0.5"):
        assert_close([1.0, 2.5], [1.0, 2.0], what="x")
    with pytest.raises(CheckFailed, match="expected numbers"):
        assert_close("abc", 1.0, what="x")


def test_in_place_modification_of_inputs_is_caught():
    def doubles_in_place(x):
        x *= 2
        return x / 2

    with pytest.raises(CheckFailed, match="modified its input array in place"):
        compare_with_reference(doubles_in_place, lambda x: x, lambda rng: (rng.normal(size=3),))


def test_a_non_function_is_rejected():
    (result, *_) = make_grader().evaluate(42, "all")
    assert result.points == 0 and "expected a function" in result.message


def test_report_format():
    results = make_grader().evaluate(lambda x: x * x, "all")
    text = format_report("square", results, "all")
    assert text.splitlines()[0].startswith("square")


def test_varied_public_inputs_change_only_the_public_draws(monkeypatch):
    """Soundness sweeps salt the public inputs; grading itself never does."""
    from course_lib.grading.checks import fresh_rng, varied_public_inputs

    drawn: dict[str, list] = {"public": [], "hidden": []}
    grader = Grader("draws")

    @grader.check(points=1)
    def public(student):
        drawn["public"].append(fresh_rng().integers(1 << 30))

    @grader.check(points=1, hidden=True)
    def hidden(student):
        drawn["hidden"].append(fresh_rng().integers(1 << 30))

    monkeypatch.setenv("COURSE_GRADING_SEED", "17")
    for salt in (None, None, 0, 0, 1):
        with varied_public_inputs(salt):
            grader.evaluate(lambda: None, "all", own_work=False)
    plain, again, salt0, salt0_again, salt1 = drawn["public"]
    assert plain == again and salt0 == salt0_again
    assert len({plain, salt0, salt1}) == 3
    assert len(set(drawn["hidden"])) == 1  # the grading seed alone decides the hidden inputs


def test_stored_expectations_compare_up_to_the_last_bits_only():
    """The drift gate's comparison: a 1-ulp difference agrees, a real change does not."""
    import numpy as np

    from course_lib.grading.expectations import difference

    x = np.linspace(0.1, 1.0, 64)
    assert difference((np.exp(x), 3, "a"), (np.nextafter(np.exp(x), 2), 3, "a")) is None
    assert difference((x + 1e-6, 3), (x, 3)) is not None
    assert difference({"k": 1.0}, {"k": 1.0 + 1e-6}) is not None
    assert difference([x], [x[:-1]]) is not None
    assert difference((x, 3), (x, 4)) is not None


def test_stored_expectations_are_found_by_their_inputs_not_their_bytes(monkeypatch, tmp_path):
    """An input whose last bits differ (another CPU's SIMD exp) finds its stored output; another
    input finds none, and the check says the store is at fault, never the answer."""
    from course_lib.grading import expectations

    monkeypatch.setattr(expectations, "STORE", tmp_path)
    grader = Grader("exp_sum", lab="lab_test", reference=lambda x: float(np.exp(x).sum()))

    @grader.check(points=1)
    def on_fixed_inputs(student):
        x = np.exp(np.linspace(0.1, 1.0, 17))
        assert_close(student(x), grader.expected(x), what="sum")

    with expectations.recording({"exp_sum": grader.reference}) as values:
        grader.evaluate(grader.reference, "public", own_work=False)
    expectations.write_store("lab_test", values)
    x = np.exp(np.linspace(0.1, 1.0, 17))
    with expectations.stored_only():
        assert expectations.lookup(grader, (np.nextafter(x, 0),), {}, None) == pytest.approx(
            float(np.exp(x).sum())
        )
        with pytest.raises(expectations.ExpectationMissing):
            expectations.lookup(grader, (x + 1e-3,), {}, None)

        def shifted(student):
            y = np.exp(np.linspace(0.1, 1.0, 17)) + 1e-3
            assert_close(student(y), grader.expected(y), what="sum")

        grader.checks.append(grader.checks[0].__class__("shifted inputs", 1.0, shifted))
        results = grader.evaluate(grader.reference, "public", own_work=False)
    assert [r.passed for r in results] == [True, False]
    assert results[1].unchecked and "no fault of your answer" in results[1].message
    assert "[NOT CHECKED] shifted inputs" in format_report("exp_sum", results)
    expectations._loaded.pop("lab_test", None)


def test_without_a_thread_to_spare_the_limit_falls_back_to_the_process_clock(monkeypatch):
    """A kernel at its process limit cannot start the watcher thread: the check is still stopped
    at its CPU limit (by the process's CPU timer) instead of failing to start."""
    import threading

    def refuse(self):
        raise RuntimeError("can't start new thread")

    def loops(x):
        while True:
            pass

    monkeypatch.setattr(threading.Thread, "start", refuse)
    results = make_grader().evaluate(loops, "hidden")
    assert results[0].points == 0 and "took longer than 0.5 s of CPU time" in results[0].message
