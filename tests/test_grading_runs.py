"""One output folder, one run; a regrade's seeds come from the same lab (issue 23, item 6)."""

from __future__ import annotations

from pathlib import Path

import pytest

from course_lib.grading import pipeline
from course_lib.grading.spreadsheet import write_csv

ROOT = Path(__file__).resolve().parents[1]
LAB1, LAB2 = "lab01_returns", "lab02_value_iteration"


def test_a_second_run_on_one_output_folder_stops_before_grading(tmp_path):
    subs = tmp_path / "subs"
    (subs / "alice").mkdir(parents=True)
    (subs / "alice" / f"{LAB1}.ipynb").write_text("{}")
    out = tmp_path / "out"
    out.mkdir()
    with pipeline._output_lock(out):
        with pytest.raises(pipeline.PipelineError, match="another course autograde"):
            pipeline.autograde(LAB1, subs, out, sandbox=False, root=ROOT)
    assert not (out / "journal").exists() and not (out / "grades.csv").exists()


def test_seeds_from_another_labs_grades_are_refused(tmp_path):
    cells = list(pipeline.lab_spec(ROOT / "labs" / LAB1 / f"{LAB1}.ipynb", LAB1).grade_cells)
    path = tmp_path / "grades.csv"
    columns = ["student", *cells, "total", "max", "status", "seed", "notes"]
    write_csv(path, columns, [["alice", *["1"] * len(cells), "9", "9", "ok", "123", ""]])
    assert pipeline.recorded_seeds(path, LAB1, ROOT) == {"alice": 123}
    with pytest.raises(pipeline.PipelineError, match=f"not a grades.csv of {LAB2}"):
        pipeline.recorded_seeds(path, LAB2, ROOT)


def test_the_similarity_report_survives_any_function_in_linear_time():
    """An 800-term sum once exhausted the syntax tree's recursion and left the class without a
    similarity.csv; a function of a million tokens must not stall the run."""
    import time

    from course_lib.grading import similarity

    deep = "def f(x):\n    return " + " + ".join(["x"] * 800) + "\n"
    assert len(similarity.normalized_tokens(deep)) > 1000
    huge = "def f(x):\n    return " + " + ".join(["x"] * 500_000) + "\n"
    start = time.perf_counter()
    tokens = similarity.normalized_tokens(huge)
    assert len(tokens) == similarity.MAX_TOKENS
    pairs = similarity.compare({"f": {"a": huge, "b": huge, "c": deep}}, {})
    assert time.perf_counter() - start < 20
    assert {(p.student, p.other) for p in pairs} == {("a", "b")}
    assert similarity.normalized_tokens("def f(:\n  '''") == []  # broken source: no tokens


def test_feedback_shows_a_submissions_markup_and_scripts_as_text():
    """What a submission displayed (HTML, JavaScript) and what it wrote in a written answer reach
    the feedback page as text, never as markup; images and plain text stay as they are."""
    import copy
    import re

    import nbformat
    from nbconvert import HTMLExporter

    script = "<script>alert('xss')</script><img src=x onerror=alert(2)>"
    cell = nbformat.v4.new_code_cell(f"display(HTML({script!r}))")
    cell.outputs = [
        nbformat.v4.new_output(
            "display_data",
            data={"text/html": script, "text/plain": "<IPython.core.display.HTML object>"},
        ),
        nbformat.v4.new_output(
            "display_data", data={"image/png": "iVBORw0KGgo=", "text/plain": "x"}
        ),
    ]
    answer = nbformat.v4.new_markdown_cell("My answer <script>alert('written')</script>")
    answer.metadata["nbgrader"] = {"solution": True, "grade": True}
    nb = nbformat.v4.new_notebook(cells=[cell, answer])
    exporter = HTMLExporter(template_name="classic")
    before, _ = exporter.from_notebook_node(copy.deepcopy(nb))
    pipeline.inert_outputs(nb)
    after, _ = exporter.from_notebook_node(nb)
    for pattern in (r"<script>alert\(", r"<img[^>]*onerror"):
        assert re.search(pattern, before) and not re.search(pattern, after), pattern
    assert (
        "&lt;script&gt;alert(&#39;written&#39;)" in after
        or "&lt;script&gt;alert('written')" in after
    )
    assert "image/png" in nb.cells[0].outputs[1].data
