"""The ``course`` command: help texts, and one-line errors for bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest

from course_lib.cli.main import build_parser, main

COMMANDS = ["demo", "lab", "release", "validate", "autograde", "bench"]


def course(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "course_lib", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_every_command():
    result = course("--help")
    assert result.returncode == 0
    for command in COMMANDS:
        assert command in result.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_each_command_explains_itself(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert f"usage: course {command}" in text
    description = build_parser()._subparsers._group_actions[0].choices[command].description
    assert description and len(description) > 40


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["release", "lab99"], "unknown lab 'lab99'; available labs: lab01"),
        (
            ["autograde", "lab01", "/no/such/folder"],
            "submissions folder /no/such/folder does not exist",
        ),
        (["autograde", "lab99", "."], "unknown lab 'lab99'"),
        (["autograde", "lab01", ".", "--jobs", "0"], "--jobs must be at least 1"),
        (["validate", "/no/such.ipynb"], "notebook /no/such.ipynb does not exist"),
        (["autograde", "lab01", ".", "--bogus"], "unrecognized arguments: --bogus"),
        (["bench", "gpu"], "invalid choice: 'gpu'"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
def test_bad_input_is_one_clear_line(args, message):
    result = course(*args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert message in lines[0]
    assert "Traceback" not in result.stderr


def test_validate_prints_points_per_check(tmp_path):
    from course_lib.grading.pipeline import course_root

    lab = course_root() / "solutions" / "lab01_returns" / "lab01_returns.ipynb"
    result = course("validate", str(lab))
    assert result.returncode == 0, result.stderr
    assert "test_discounted_return  3 / 3" in result.stdout
    assert "written_discount        - / 2  (written: graded by a person)" in result.stdout
    assert "total" in result.stdout and "12 / 16" in result.stdout


def test_validate_of_the_release_scores_zero():
    from course_lib.grading.pipeline import course_root

    lab = course_root() / "labs" / "lab01_returns" / "lab01_returns.ipynb"
    result = course("validate", str(lab))
    assert result.returncode == 0, result.stderr
    assert "total                   0 / 16" in result.stdout


def test_lab_starts_jupyterlab_in_the_course_folder(monkeypatch):
    from course_lib.grading.pipeline import course_root

    calls = []
    monkeypatch.setattr("os.execve", lambda exe, args, env: calls.append(args))
    assert main(["lab", "--no-browser", "--port", "8899"]) == 0
    (args,) = calls
    assert args[1:3] == ["-m", "jupyterlab"]
    assert f"--notebook-dir={course_root()}" in args
    assert "--no-browser" in args and "--port=8899" in args
