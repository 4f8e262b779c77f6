"""What a student sees of the labs: Run All, the points shown, validate's output, feedback pages."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest

from course_lib.grading import pipeline

ROOT = pipeline.course_root()
LAB1 = "lab01_returns"


@pytest.mark.parametrize("lab", [LAB1, "lab07_trajectory_optimization", "lab08_learn_or_optimize"])
def test_run_all_reaches_every_test_cell_of_an_unanswered_lab(lab):
    """Executed as Run All does (stop at the first error), the release reaches its test cells:
    every cell that calls a student's function before it is written is tagged."""
    from nbclient import NotebookClient

    nb = nbformat.read(ROOT / "labs" / lab / f"{lab}.ipynb", 4)
    NotebookClient(
        nb,
        timeout=120,
        kernel_name="python3",
        allow_errors=False,  # like Run All: a raising cell stops the run unless tagged
        resources={"metadata": {"path": str(ROOT / "labs" / lab)}},
    ).execute()
    for cell in nb.cells:
        if cell.cell_type == "code" and cell.metadata.get("nbgrader", {}).get("grade"):
            printed = "".join(o.get("text", "") for o in cell.outputs if o.get("name") == "stdout")
            assert "[FAIL]" in printed and "hidden checks worth" in printed, cell.source


def test_the_public_report_says_what_hidden_checks_are_worth(capsys):
    from course_lib.grading import lab01_returns as public

    def stub(rewards, gamma):
        raise NotImplementedError

    assert public.grade_rewards_to_go(stub) == 0
    out = capsys.readouterr().out
    assert "rewards_to_go: 0 / 2 points (public checks; hidden checks worth 2 more points" in out


def test_validate_names_the_file_it_graded():
    score = pipeline.CellScore("test_x", 1.0, 2.0, checks=["[PASS] a (1/1)"])
    text = pipeline.format_scores([score], Path("labs/lab01_returns/lab01_returns.ipynb"))
    first = text.splitlines()[0]
    assert str(Path("labs/lab01_returns/lab01_returns.ipynb").resolve()) in first
    assert "as saved on disk" in first


def test_a_misnamed_notebook_is_reported_with_the_name_found(tmp_path):
    (tmp_path / "ana").mkdir()
    (tmp_path / "ana" / f"{LAB1}-Copy1.ipynb").write_text("{}")
    (sub,) = pipeline.find_submissions(LAB1, tmp_path)
    spec = pipeline.LabSpec(LAB1, {"t": 1.0}, {})
    fatal, _ = pipeline.precheck(sub, spec)
    assert fatal.startswith("missing") and f"{LAB1}-Copy1.ipynb" in fatal


def test_the_feedback_summary_lists_every_failed_check():
    spec = pipeline.LabSpec(LAB1, {"test_a": 2.0}, {})
    grade = pipeline.StudentGrade("ana", {"test_a": 1.0}, 2.0)
    grade.checks = [
        {
            "cell": "test_a",
            "grader": "rollout",
            "part": "hidden",
            "checks": [
                {"name": "random seeds", "points": 0.0, "max": 1.0, "message": "wrong at seed 4"},
                {"name": "by hand", "points": 1.0, "max": 1.0, "message": ""},
            ],
        }
    ]
    page = pipeline.feedback_page(grade, spec)
    assert "random seeds" in page and "wrong at seed 4" in page and "(hidden)" in page
    assert "by hand" not in page.split("Checks that failed")[1]


@pytest.mark.parametrize("lab", pipeline.list_labs(ROOT))
def test_feedback_never_shows_hidden_test_code(lab, tmp_path):
    source = nbformat.read(ROOT / "solutions" / lab / f"{lab}.ipynb", 4)
    path = tmp_path / "nb.ipynb"
    nbformat.write(source, path)
    pipeline.hide_hidden_tests(path)
    text = path.read_text()
    assert "instructor." not in text and "from graders" not in text
    assert pipeline.HIDDEN_PLACEHOLDER.strip() in text


def test_feedback_pages_load_mathjax_from_beside_them(tmp_path):
    spec = pipeline.LabSpec(LAB1, {"t": 1.0}, {})
    grade = pipeline.StudentGrade("ana", {"t": 1.0}, 1.0)
    grade.feedback_html = (
        "<html><head><script src='https://cdnjs.cloudflare.com/ajax/libs/mathjax/2.7.7/"
        "MathJax.js?config=TeX-AMS_CHTML-full,Safe'></script></head><body>$x^2$</body></html>"
    )
    page = pipeline.feedback_page(grade, spec)
    assert "cdnjs" not in page and pipeline.MATHJAX_COPY in page
    pipeline.copy_mathjax(tmp_path)
    assert (tmp_path / pipeline.MATHJAX_COPY).stat().st_size > 100_000
