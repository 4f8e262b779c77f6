"""The CSVs that course autograde writes open in a spreadsheet as data (issue 23)."""

from __future__ import annotations

import csv

from course_lib.grading.spreadsheet import read_rows, safe_cell, write_csv


def test_formula_cells_are_written_as_text_and_numbers_as_numbers():
    assert safe_cell("=2+5") == "'=2+5"
    assert safe_cell("@SUM(A1)") == "'@SUM(A1)"
    assert safe_cell("+cmd|' /C calc'!A0") == "'+cmd|' /C calc'!A0"
    assert safe_cell("-1+HYPERLINK(x)") == "'-1+HYPERLINK(x)"
    assert safe_cell("\t=1") == "'\t=1"
    assert safe_cell("-1.5") == "-1.5" and safe_cell(3) == "3" and safe_cell(None) == ""
    assert safe_cell("alice") == "alice"


def test_what_is_written_reads_back_exactly(tmp_path):
    rows = [["=2+5", "-3", "'quoted", "''twice"], ["ok", "@x", "", "a,b"]]
    path = tmp_path / "grades.csv"
    write_csv(path, ["student", "total", "notes", "other"], rows)
    with open(path, newline="") as f:
        raw = list(csv.reader(f))
    assert not any(c.startswith(("=", "+", "@")) for row in raw for c in row)
    back = read_rows(path)
    assert [list(r.values()) for r in back] == rows
    assert not list(tmp_path.glob("*.tmp"))
