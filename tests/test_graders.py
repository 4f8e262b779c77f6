"""Gate d: every graded function's checks accept the reference, reject its mutants, give 0 to stubs.

Graders are the instructor's, discovered from ``graders/lab*.py`` (each extends the public checks of
``course_lib/grading/lab*.py`` with a reference and hidden checks); mutants from ``tests/mutants/``
(one module per lab, same name). A lab without mutants, or a grader with fewer than two, fails.
"""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import graders
from course_lib.grading.checks import Grader

MIN_MUTANTS = 2


def lab_modules() -> list[str]:
    return sorted(
        m.name for m in pkgutil.iter_modules(graders.__path__) if m.name.startswith("lab")
    )


def graders_of(module_name: str) -> dict[str, Grader]:
    module = importlib.import_module(f"graders.{module_name}")
    return {name: g for name, g in vars(module).items() if isinstance(g, Grader)}


def mutants_of(module_name: str) -> dict:
    try:
        module = importlib.import_module(f"tests.mutants.{module_name}")
    except ModuleNotFoundError:
        pytest.fail(f"tests/mutants/{module_name}.py is missing: every lab needs mutants")
    return module.MUTANTS


# Lab 5's design is judged by training it (once or twice, 3-6 minutes here): on make test's CPU
# path the solution gate (tests/test_labs.py) runs the same checks on the same design in the
# sandbox, so its reference runs on the second path only (make test-second-cpu).
TRAINED = {("lab05_balancing_upkie", "grade_design")}
CASES = [(m, name) for m in lab_modules() for name in graders_of(m)]
REFERENCE_CASES = [
    pytest.param(m, name, marks=[pytest.mark.second_path_only] if (m, name) in TRAINED else [])
    for m, name in CASES
]


def test_there_are_graded_labs():
    assert len(lab_modules()) >= 1 and CASES


# The second CPU path runs this one (every check, public and hidden, on each reference, lab 5's
# training included) rather than the sandboxed solution runs, which cost twice as much.
@pytest.mark.cpu_paths
@pytest.mark.parametrize(("module", "name"), REFERENCE_CASES)
def test_reference_earns_full_marks(module, name):
    grader = graders_of(module)[name]
    assert grader.reference is not None, f"{module}.{name} has no reference implementation"
    results = grader.evaluate(grader.reference, "all", own_work=False)
    failed = [f"{r.name}: {r.message}" for r in results if not r.passed]
    assert not failed, f"{module}.{name} rejects its own reference: {failed}"
    assert grader.select("public") and grader.select("hidden"), (
        f"{module}.{name} needs both public and hidden checks"
    )


@pytest.mark.parametrize(("module", "name"), CASES)
def test_stub_earns_zero(module, name):
    grader = graders_of(module)[name]

    def stub(*args, **kwargs):
        raise NotImplementedError()

    results = grader.evaluate(stub, "all")
    assert sum(r.points for r in results) == 0
    assert all("not implemented" in r.message for r in results)


@pytest.mark.parametrize(("module", "name"), CASES)
def test_mutants_are_rejected(module, name):
    grader = graders_of(module)[name]
    mutants = mutants_of(module).get(name, [])
    assert len(mutants) >= MIN_MUTANTS, (
        f"{module}.{name}: {len(mutants)} mutants in tests/mutants/{module}.py, "
        f"need at least {MIN_MUTANTS}"
    )
    accepted = accepted_mutants(grader, mutants)
    assert not accepted, f"{module}.{name} gives full marks to wrong answers: {accepted}"


def accepted_mutants(grader: Grader, mutants) -> list[str]:
    """The mutants that earn full marks (described by name and docstring)."""
    full = grader.max_points("all")
    accepted = []
    for mutant in mutants:  # judged on correctness alone (some mutants reuse the reference)
        earned = sum(r.points for r in grader.evaluate(mutant, "all", own_work=False))
        if earned >= full:
            accepted.append(f"{mutant.__name__} ({(mutant.__doc__ or '').strip()})")
    return accepted


def test_a_correct_mutant_is_caught():
    """Gate d itself fails when a 'mutant' is in fact right."""
    from graders import lab01_returns

    grader = lab01_returns.grade_discounted_return
    wrong = mutants_of("lab01_returns")["grade_discounted_return"][0]
    assert accepted_mutants(grader, [wrong]) == []

    def right(rewards, gamma):  # correct, and the student's own
        return float(sum(r * gamma**t for t, r in enumerate(rewards)))

    assert len(accepted_mutants(grader, [right])) == 1


def test_every_mutant_module_matches_a_lab():
    import tests.mutants as mutants_pkg

    names = {m.name for m in pkgutil.iter_modules(mutants_pkg.__path__)}
    assert names <= set(lab_modules()), f"mutants for unknown labs: {names - set(lab_modules())}"
    for module in names:
        unknown = set(mutants_of(module)) - set(graders_of(module))
        assert not unknown, f"tests/mutants/{module}.py names unknown graders: {unknown}"
