"""The student edition's self-checks work without any reference (shipped as tests/test_self_checks.py)."""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

import pytest

import course_lib.grading as grading
from course_lib.grading import pipeline
from course_lib.grading.checks import Grader

ROOT = Path(__file__).resolve().parents[1]
LABS = sorted(p.name for p in (ROOT / "labs").iterdir() if p.is_dir())


def public_modules():
    return sorted(
        m.name for m in pkgutil.iter_modules(grading.__path__) if m.name.startswith("lab")
    )


def test_no_instructor_material():
    assert not (ROOT / "solutions").exists() and not (ROOT / "graders").exists()
    with pytest.raises(ImportError):
        importlib.import_module("graders")


@pytest.mark.parametrize("module", public_modules())
def test_public_graders_have_no_reference(module):
    mod = importlib.import_module(f"course_lib.grading.{module}")
    graders = [g for g in vars(mod).values() if isinstance(g, Grader)]
    assert graders and all(g.reference is None for g in graders)
    assert all(not c.hidden for g in graders for c in g.checks)


def test_a_released_lab_validates_to_zero():
    lab = ROOT / "labs" / "lab01_returns" / "lab01_returns.ipynb"
    scores = pipeline.validate(lab, timeout=120)
    assert scores and sum(s.points for s in scores) == 0
    # written answers (graded by a person) print nothing; every test cell prints its checks
    assert all(s.checks for s in scores if not s.manual), "every test cell printed its check lines"


def test_nbgrader_instructor_controls_are_off():
    """`make` switched off nbgrader's instructor plugins and server extensions in this edition
    (the student's assignment list stays, for a class on a hub)."""
    import subprocess
    import sys

    jupyter = Path(sys.executable).with_name("jupyter")
    lab = subprocess.run([jupyter, "labextension", "list"], capture_output=True, text=True)
    text = lab.stdout + lab.stderr
    for plugin in ("formgrader", "create-assignment", "course-list", "validate-assignment"):
        assert f"@jupyter/nbgrader:{plugin}" in text, (plugin, text)
    assert "@jupyter/nbgrader:assignment-list" not in text, text
    server = subprocess.run(
        [jupyter, "server", "extension", "list"], capture_output=True, text=True
    )
    listed = [x for x in (server.stdout + server.stderr).splitlines() if "formgrader" in x]
    assert listed and all("enabled" not in x or "disabled" in x for x in listed), listed
