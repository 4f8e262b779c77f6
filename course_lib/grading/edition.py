"""The student edition: the course without anything that answers a lab.

``course release --student-edition DIR`` writes a self-contained tree an instructor can publish as
it is: its own README (whose two set-up commands, ``make demo`` and ``make test``, work in it), the
lectures (outputs cleared), the released labs, the complete library (``course_lib``, with the public
self-checks and their stored expected outputs) and the library's tests. It leaves out
``solutions/``, ``graders/`` (references and hidden checks), the graders' tests and mutants, and
the benchmarks' instructor tooling. Before returning, :func:`audit` scans the tree and refuses it
if any solution marker, reference function or solution body is found.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import nbformat

from course_lib.grading.markers import MARKERS, SOLUTION, block

# Tests that need the instructor edition (solutions, graders, mutants, the grading pipeline).
INSTRUCTOR_ONLY_TESTS = re.compile(
    r"\bgraders\b|solutions/|\"solutions\"|tests\.submissions|tests\.mutants|course_root\(\)"
)
# Tests the edition leaves to the instructor's CI: the lectures' full runs, the browser, the
# sandbox and the cluster (a student's `make test` checks the installation and the library).
LEFT_OUT_TESTS = {
    "test_notebooks.py",
    "test_browser.py",
    "test_hub.py",  # a class on a JupyterHub: the instructor's
    "test_hub_setup.py",  # the hub's jails: the instructor's
    "test_grading_runs.py",  # course autograde's runs: the instructor's
    "test_oc_ddp.py",  # the comparison with Crocoddyl is benchmarks/bench_ddp.py's
    "test_site.py",
    "test_sandbox.py",
    "test_executor.py",
    "test_trusted_grading.py",
    "test_concepts.py",  # the concept map is the instructor's docs/CONCEPTS.md
    "test_rl_ablation.py",  # runs benchmarks/bench_ppo_ablation.py (not in the edition)
    "test_results_tables.py",  # RESULTS.md against benchmarks/*.py (not in the edition)
}
# Measured results that lectures read (7: the seed sweep; 10: the learn-or-optimize benchmark):
# numbers, not answers, and a lecture without them stops at that section.
EDITION_RESULTS = ("robots.json", "smoothing.json")
EDITION_FILES = ("pyproject.toml", "constraints.txt", "Makefile", ".gitignore", "LICENSE")


def build_student_edition(dest: Path, root: Path, *, inside_ok: bool = False) -> Path:
    """Write the student edition of the course at ``root`` into ``dest`` (new or empty).

    ``inside_ok``: ``dest`` may lie in the repository's git-ignored ``course_output/`` (``course
    hub`` builds the edition its students run there); an edition to publish must lie outside.
    """
    from course_lib.grading.pipeline import PipelineError

    dest = Path(dest)
    if dest.exists() and any(dest.iterdir()):
        raise PipelineError(f"{dest} is not empty: give a new folder for the student edition")
    inside = dest.resolve().is_relative_to(root.resolve())
    if inside and not (
        inside_ok and dest.resolve().is_relative_to(root.resolve() / "course_output")
    ):
        raise PipelineError(f"{dest} is inside the course repository: choose a folder outside it")
    dest.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".ipynb_checkpoints")
    shutil.copytree(root / "course_lib", dest / "course_lib", ignore=ignore)
    shutil.copytree(root / "labs", dest / "labs", ignore=ignore)
    (dest / "lectures").mkdir()
    for lecture in sorted((root / "lectures").glob("*.ipynb")):
        nb = nbformat.read(lecture, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                cell.outputs, cell.execution_count = [], None
        nbformat.write(nb, dest / "lectures" / lecture.name)
    for name in EDITION_FILES:
        if (root / name).is_file():
            shutil.copy(root / name, dest / name)
    results = dest / "benchmarks" / "results"
    results.mkdir(parents=True)
    for name in EDITION_RESULTS:
        shutil.copy(root / "benchmarks" / "results" / name, results / name)
    readme = root / "docs" / "STUDENT_README.md"
    shutil.copy(readme, dest / "README.md")
    (dest / "tests").mkdir()
    for test in sorted((root / "tests").glob("*.py")):
        if test.name not in LEFT_OUT_TESTS and not INSTRUCTOR_ONLY_TESTS.search(test.read_text()):
            shutil.copy(test, dest / "tests" / test.name)
    shutil.copy(root / "docs" / "student_edition_test.py", dest / "tests" / "test_self_checks.py")
    audit(dest, root)
    return dest


def audit(edition: Path, root: Path) -> None:
    """Raise unless ``edition`` holds no marker, reference, hidden check or solution body."""
    from course_lib.grading.pipeline import PipelineError

    problems = []
    bodies = solution_bodies(root)
    references = reference_names(root)
    for path in edition.rglob("*"):
        if not path.is_file() or path.suffix not in (".py", ".ipynb", ".md", ".txt", ".toml"):
            continue
        text = path.read_text(errors="replace")
        rel = path.relative_to(edition)
        problems += [f"{rel}: marker {m!r}" for m in MARKERS if m in text]
        problems += [f"{rel}: reference {name}" for name in references if name in text]
        problems += [f"{rel}: a solution's body ({lab})" for lab, body in bodies if body in text]
    for folder in ("solutions", "graders"):
        if (edition / folder).exists():
            problems.append(f"{folder}/ is present")
    if problems:
        raise PipelineError("the student edition would leak answers: " + "; ".join(problems[:10]))


def solution_bodies(root: Path) -> list[tuple[str, str]]:
    """``(lab, body)`` of each solution block of ``solutions/`` (lines between the markers)."""
    pattern = block(SOLUTION, capture=True)
    bodies = []
    for source in sorted((root / "solutions").glob("*/*.ipynb")):
        nb = nbformat.read(source, as_version=4)
        for cell in nb.cells:
            for body in pattern.findall(cell.source):
                body = body.rstrip().strip("\n")
                if len(body.strip()) > 30:  # a line as short as `return x` proves nothing
                    bodies.append((source.stem, body))
    return bodies


def reference_names(root: Path) -> set[str]:
    """Names of the functions the instructor's graders define (``def reference_...``)."""
    names = set()
    for module in (root / "graders").glob("lab*.py"):
        names.update(re.findall(r"^(?:def )?(reference_\w+)\b", module.read_text(), re.M))
    return names
