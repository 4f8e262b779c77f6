"""CSV files that a spreadsheet opens as data, whatever a submission put in them.

A cell that starts with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return is read by
spreadsheets as a formula (CSV injection: a student id ``=2+5`` or a check message a submission
chose). Such a cell is written with a leading ``'``, which spreadsheets show as text; numbers,
negative ones included, are written as they are. A cell that itself starts with ``'`` gets one
more, so :func:`read_rows` gives back exactly what was written.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from pathlib import Path

FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def safe_cell(value) -> str:
    """``value`` as CSV text that no spreadsheet evaluates."""
    text = "" if value is None else str(value)
    if text.startswith("'"):
        return "'" + text
    if not text.startswith(FORMULA_STARTS):
        return text
    try:
        float(text)
    except ValueError:
        return "'" + text
    return text


def write_csv(path: Path, columns: Sequence[str], rows: Iterable[Sequence]) -> None:
    """Write ``rows`` under ``columns`` to ``path`` atomically (a temporary file, then a rename),
    every cell through :func:`safe_cell`."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([safe_cell(c) for c in columns])
        writer.writerows([safe_cell(c) for c in row] for row in rows)
    tmp.replace(path)


def original(cell: str) -> str:
    """The value :func:`safe_cell` wrote as ``cell``."""
    return cell[1:] if cell.startswith("'") else cell


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV file written by :func:`write_csv`, as ``{column: value}``."""
    with open(path, newline="") as f:
        return [
            {original(k): original(v or "") for k, v in row.items()} for row in csv.DictReader(f)
        ]
