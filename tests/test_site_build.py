"""``course site``: a non-empty ``--out`` that is not a previous build is refused in one line, and
a lecture that raises is one line naming it and the cell, its page marked, the rest built
(issue 27). Tiny fake lectures keep it fast."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from course_lib.site.build import MARKER, SiteError, build_site


def _lecture(path: Path, *codes: str) -> Path:
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell(f"# {path.stem}")]
    nb.cells += [nbformat.v4.new_code_cell(code) for code in codes]
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    nb.metadata["course"] = {"time_budget_s": 60}
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, path)
    return path


@pytest.fixture
def course(tmp_path):
    root = tmp_path / "course"
    _lecture(root / "lectures" / "01_fine.ipynb", "print('fine output')")
    (root / "README.md").write_text("# Tiny course\n")
    return root


def test_a_non_empty_out_that_is_not_a_build_is_refused_and_kept(course, tmp_path):
    """Before: `course site --out DIR` deleted DIR whatever it held (`--out .` a checkout)."""
    precious = tmp_path / "checkout"
    precious.mkdir()
    (precious / "notes.txt").write_text("mine")
    with pytest.raises(SiteError, match=rf"--out {precious} is not empty and is not a site"):
        build_site(precious, root=course, execute=False, log=lambda line: None)
    assert (precious / "notes.txt").read_text() == "mine"
    file = tmp_path / "a_file"
    file.write_text("x")
    with pytest.raises(SiteError, match="is a file"):
        build_site(file, root=course, execute=False, log=lambda line: None)
    # from the command line: one line on stderr, exit status 2, the folder untouched
    result = subprocess.run(
        [sys.executable, "-m", "course_lib", "site", "--out", str(precious), "--no-execute"],
        capture_output=True,
        text=True,
        env={**os.environ, "COURSE_ROOT": str(course)},
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "not a site" in result.stderr
    assert (precious / "notes.txt").read_text() == "mine"


def test_a_failing_lecture_is_one_line_and_the_rest_of_the_site_builds(course, tmp_path):
    _lecture(course / "lectures" / "02_broken.ipynb", "x = 1", "1 / 0", "print('never')")
    out, lines = tmp_path / "site", []
    report = build_site(out, root=course, cache_dir=tmp_path / "cache", log=lines.append)
    summary = "02_broken.ipynb, cell 3: ZeroDivisionError: division by zero"
    assert report.failed == {"02_broken": summary}
    failed_lines = [line for line in lines if "02_broken" in line and "executing" not in line]
    assert failed_lines == [f"lecture failed: {summary} (its page is marked as failed)"]
    assert "01_fine" in report.executed
    assert "fine output" in (out / "lectures" / "01_fine.html").read_text()
    broken = (out / "lectures" / "02_broken.html").read_text()
    assert "Execution failed" in broken and "ZeroDivisionError" in broken
    assert (out / MARKER).is_file() and (out / "index.html").is_file()
    # a previous build may be replaced
    again = build_site(out, root=course, cache_dir=tmp_path / "cache", execute=False, log=print)
    assert again.out == out and (out / "lectures" / "01_fine.html").is_file()
