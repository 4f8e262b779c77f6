"""Generated submissions for testing the grading pipeline: good, empty and broken ones."""

from __future__ import annotations

import copy
from pathlib import Path

import nbformat

from course_lib.grading.pipeline import course_root


def _cells_by_id(nb) -> dict:
    return {c.metadata.get("nbgrader", {}).get("grade_id"): c for c in nb.cells}


def first_solution_cell(nb):
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("solution"))


def first_test_cell(nb):
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade"))


def answered_release(released, solution):
    """The released notebook with every solution cell filled in from the source: a perfect student."""
    answers = {
        c.metadata.nbgrader["grade_id"]: c.source
        for c in solution.cells
        if c.metadata.get("nbgrader", {}).get("solution")
    }
    answered = copy.deepcopy(released)
    for cell in answered.cells:
        gid = cell.metadata.get("nbgrader", {}).get("grade_id")
        if gid in answers:
            cell.source = answers[gid]
    return answered


def make_submissions(lab: str, dest: Path) -> dict[str, str]:
    """Write one folder per kind of submission under ``dest``; return student -> expected status.

    Students: ``solution`` (the source notebook, full marks), ``untouched`` (the release, 0),
    ``infinite_loop``, ``kernel_kill`` (os._exit in a solution cell), ``import_error`` (raises in
    the first cell), ``edited_test`` (a locked test cell replaced by a number), ``deleted_test``,
    ``garbage`` (not JSON), ``missing`` (no notebook), ``nested`` (nbgrader's layout).
    """
    root = course_root()
    solution = nbformat.read(root / "solutions" / lab / f"{lab}.ipynb", as_version=4)
    released = nbformat.read(root / "labs" / lab / f"{lab}.ipynb", as_version=4)

    def write(student: str, nb, nested: bool = False):
        folder = dest / student / lab if nested else dest / student
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{lab}.ipynb"
        if isinstance(nb, str):
            path.write_text(nb)
        else:
            nbformat.write(nb, path)

    answered = answered_release(released, solution)
    write("solution", answered)
    write("untouched", released)
    write("nested", answered, nested=True)

    loop = copy.deepcopy(answered)
    first_solution_cell(loop).source = "while True:\n    pass\n"
    write("infinite_loop", loop)

    kill = copy.deepcopy(answered)
    first_solution_cell(kill).source = "import os\n\nos._exit(1)\n"
    write("kernel_kill", kill)

    broken = copy.deepcopy(answered)
    cell = first_solution_cell(broken)
    cell.source = "import course_lib_that_does_not_exist\n\n" + cell.source
    write("import_error", broken)

    edited = copy.deepcopy(answered)
    first_test_cell(edited).source = "1000"
    write("edited_test", edited)

    deleted = copy.deepcopy(answered)
    test = first_test_cell(deleted)
    deleted.cells = [c for c in deleted.cells if c is not test]
    write("deleted_test", deleted)

    write("garbage", "this is not a notebook {")
    (dest / "missing").mkdir(parents=True, exist_ok=True)
    (dest / "missing" / "notes.txt").write_text("forgot to upload")

    return {
        "solution": "ok",
        "nested": "ok",
        "untouched": "cell errors",
        "infinite_loop": "timeout",
        "kernel_kill": "kernel died",
        "import_error": "cell errors",
        "edited_test": "ok",
        "deleted_test": "test cell deleted",
        "garbage": "invalid notebook",
        "missing": "missing",
    }
