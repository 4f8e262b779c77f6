"""``course collect --from-zip``: an LMS-style archive into ``DIR/<student>/<LAB>.ipynb``.

The archive holds one file per way an LMS names submissions (Moodle, Canvas with a late
resubmission, Blackboard with two attempts and its comment file) and the files it must not
place: a name missing from the roster, a path with ``..``, an absolute path, a symbolic link.
"""

from __future__ import annotations

import json
import stat
import zipfile
from pathlib import Path

import pytest

from course_lib.cli.main import main
from course_lib.grading.pipeline import find_submissions

LAB = "lab01_returns"
ROSTER = """id,name,role
teach,Ada Teacher,instructor
jdoe,Jane Doe,student
asmith,Álvaro Smith,student
cpark,Chris Park,student
bwong,Bo Wong,student
"""


def notebook(tag: str) -> bytes:
    """A minimal notebook whose one cell says whose file it was."""
    cell = {"cell_type": "markdown", "metadata": {}, "source": tag}
    return json.dumps(
        {"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": [cell]}
    ).encode()


PLACED = {  # archive entry -> the student it belongs to
    f"Jane Doe_12345_assignsubmission_file_{LAB}.ipynb": "jdoe",  # Moodle
    f"Álvaro Smith_23456_assignsubmission_file_/{LAB}.ipynb": "asmith",  # Moodle, as folders
    f"parkchris_LATE_34567_89012_{LAB}-1.ipynb": "cpark",  # Canvas, late, resubmitted
    f"Lab 1_bwong_attempt_2026-01-02-09-00-00_{LAB}.ipynb": "bwong",  # Blackboard, latest
}
NOT_PLACED = {  # archive entry -> what its line must say
    f"Lab 1_bwong_attempt_2026-01-01-10-00-00_{LAB}.ipynb": "an older attempt",
    "Lab 1_bwong_attempt_2026-01-02-09-00-00.txt": "not a notebook",
    f"Nobody Known_99999_assignsubmission_file_{LAB}.ipynb": "no student of the roster",
    f"whatever_{LAB}.ipynb": "not named the way",
    f"../{LAB}.ipynb": "'..'",
    f"/tmp/{LAB}.ipynb": "absolute path",
    "Jane Doe_12345_assignsubmission_file_link.ipynb": "symbolic link",
}


@pytest.fixture
def archive(tmp_path) -> Path:
    path = tmp_path / "submissions.zip"
    with zipfile.ZipFile(path, "w") as zf:
        for name in [*PLACED, *NOT_PLACED]:
            if "link" in name:
                info = zipfile.ZipInfo(name)
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
                zf.writestr(info, "/etc/passwd")
            else:
                # ZipFile.writestr keeps the name as given (it does not strip "/" or "..").
                zf.writestr(zipfile.ZipInfo(name), notebook(name))
        zf.writestr("__MACOSX/._junk", b"")
    (tmp_path / "roster.csv").write_text(ROSTER)
    return path


def run(tmp_path: Path, archive: Path, *extra: str, capsys) -> tuple[int, list[str]]:
    code = main(
        [
            "collect",
            "--from-zip",
            str(archive),
            "--roster",
            str(tmp_path / "roster.csv"),
            "--lab",
            "lab01",
            "--out",
            str(tmp_path / "out"),
            *extra,
        ]
    )
    return code, capsys.readouterr().out.splitlines()


def test_an_lms_zip_lands_in_the_autograde_layout_and_says_what_it_left(tmp_path, archive, capsys):
    code, lines = run(tmp_path, archive, capsys=capsys)
    out = tmp_path / "out"
    assert code == 1  # some files were not placed
    for entry, student in PLACED.items():
        placed = out / student / f"{LAB}.ipynb"
        assert json.loads(placed.read_text())["cells"][0]["source"] == entry
        assert f"placed {student}/{LAB}.ipynb <- {entry}" in lines
    for entry, reason in NOT_PLACED.items():
        (line,) = [x for x in lines if x.startswith(f"not placed: {entry}:")]
        assert reason in line, line
    assert not any("__MACOSX" in x for x in lines)
    assert lines[-1] == f"4 placed in {out}, {len(NOT_PLACED)} not placed"
    # Nothing outside OUT, and exactly the layout course autograde grades.
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.ipynb")) == sorted(
        f"out/{s}/{LAB}.ipynb" for s in PLACED.values()
    )
    found = find_submissions(LAB, out)
    assert {s.student: s.path.name for s in found} == {s: f"{LAB}.ipynb" for s in PLACED.values()}


def test_it_never_replaces_a_notebook_silently(tmp_path, archive, capsys):
    mine = tmp_path / "out" / "jdoe" / f"{LAB}.ipynb"
    mine.parent.mkdir(parents=True)
    mine.write_bytes(notebook("graded already"))
    run(tmp_path, archive, capsys=capsys)
    assert json.loads(mine.read_text())["cells"][0]["source"] == "graded already"
    code, lines = run(tmp_path, archive, capsys=capsys)  # again: the others are there already
    assert any(x.startswith("not placed: Jane Doe_") and "exists" in x for x in lines), lines
    assert any(
        "(already there, same content)" in x and x.startswith("placed cpark/") for x in lines
    )
    code, lines = run(tmp_path, archive, "--force", capsys=capsys)
    assert f"placed jdoe/{LAB}.ipynb <- {next(iter(PLACED))} (replaced the one there)" in lines
    assert json.loads(mine.read_text())["cells"][0]["source"] == next(iter(PLACED))


def test_two_notebooks_for_one_student_are_left_for_a_person(tmp_path, capsys):
    path = tmp_path / "two.zip"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr(f"Jane Doe_1_assignsubmission_file_{LAB}.ipynb", notebook("a"))
        zf.writestr(f"Jane Doe_1_assignsubmission_file_{LAB}-v2.ipynb", notebook("b"))
        zf.writestr("Jane Doe_1_assignsubmission_file_draft.ipynb", notebook("c"))
        zf.writestr("parkchris_2_3_other.ipynb", notebook("d"))
        zf.writestr("parkchris_2_3_scratch.ipynb", notebook("e"))
    (tmp_path / "roster.csv").write_text(ROSTER)
    code, lines = run(tmp_path, path, capsys=capsys)
    # The file named after the lab wins over the others (reported); with no such file, none.
    assert f"placed jdoe/{LAB}.ipynb <- Jane Doe_1_assignsubmission_file_{LAB}.ipynb" in lines
    assert sum(x.startswith("not placed:") for x in lines) == 4, lines
    assert not (tmp_path / "out" / "cpark").exists()
    assert all("none placed" in x for x in lines if x.startswith("not placed: parkchris"))


def test_a_bad_roster_is_one_line(tmp_path, archive, capsys):
    (tmp_path / "roster.csv").write_text("id,name,role\nJane Doe,Jane Doe,student\n")
    code = main(
        ["collect", "--from-zip", str(archive), "--roster", str(tmp_path / "roster.csv")]
        + ["--lab", "lab01", "--out", str(tmp_path / "out")]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "roster.csv:2: id 'Jane Doe'" in err and len(err.strip().splitlines()) == 1
