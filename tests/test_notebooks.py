"""Gate a: every lecture notebook executes top to bottom within its time budget.

Each lecture runs once per test session and is saved, executed, into the cache of executed
lectures (``course_output/executed/``, :mod:`course_lib.site.cache`) with its source's hash and
the time it ran: the course site (``course site``, ``tests/test_browser.py``) shows those outputs
instead of executing the lectures again. If the site's fixture of the same session executed a
lecture first, this test reuses that run (and its measured time).

(Solution notebooks are executed by the autograding gate of test_labs.py, which runs each one
top to bottom through nbgrader and checks the same things.) Every notebook of the course is
also checked statically: no committed outputs, the course kernel, a time budget.
"""

from __future__ import annotations

import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from course_lib.site import cache

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "course_output" / "executed"
LECTURES = sorted((ROOT / "lectures").glob("*.ipynb"))
ALL_NOTEBOOKS = (
    LECTURES
    + sorted((ROOT / "solutions").glob("*/*.ipynb"))
    + sorted((ROOT / "labs").glob("*/*.ipynb"))
)


def run_notebook(path: Path, workdir: Path, budget: float) -> float:
    """Execute a copy of ``path`` in ``workdir``; raise on any error; return the seconds taken."""
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=max(60, int(budget)),
        kernel_name="python3",
        resources={"metadata": {"path": str(workdir)}},
    )
    start = time.perf_counter()
    client.execute()
    return time.perf_counter() - start


def budget_of(path: Path) -> float:
    return float(
        nbformat.read(path, as_version=4).metadata.get("course", {}).get("time_budget_s", 0)
    )


@pytest.mark.parametrize("path", ALL_NOTEBOOKS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_notebook_is_committed_clean(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    with_outputs = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and c.outputs]
    assert not with_outputs, f"{path.name}: cells {with_outputs} have outputs (strip them)"
    counts = [c.execution_count for c in nb.cells if c.cell_type == "code"]
    assert not any(counts), f"{path.name}: execution counts committed"
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3", f"{path.name}: kernel"
    assert budget_of(path) > 0, f"{path.name}: metadata course.time_budget_s is missing"


@pytest.mark.slow
@pytest.mark.cpu_paths
@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.name)
def test_lecture_runs_within_budget(path, testrun_uid):
    budget = budget_of(path)
    # Executed in this session (here, or by the site's fixture on another worker), then cached.
    entry = cache.get(CACHE, path, budget, run_id=testrun_uid)
    assert entry.run_id == testrun_uid and entry.source_sha256 == cache.source_hash(path)
    seconds = entry.seconds
    assert seconds <= budget, f"{path.name} took {seconds:.0f} s, over its budget of {budget:.0f} s"


def test_a_failing_notebook_fails_the_gate(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("x = 1"), nbformat.v4.new_code_cell("1 / 0")]
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    path = tmp_path / "broken.ipynb"
    nbformat.write(nb, path)
    with pytest.raises(CellExecutionError, match="ZeroDivisionError"):
        run_notebook(path, tmp_path, 60)
