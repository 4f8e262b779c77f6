"""The concept map (docs/CONCEPTS.md) names, for every seed concept, lecture sections that exist
and that compute something (issue 13: no row that is only asserted)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONCEPTS = ROOT / "docs" / "CONCEPTS.md"
LECTURES = {p.stem.split("_")[0]: p for p in (ROOT / "lectures").glob("*.ipynb")}
#: A cell computes when it shows a result: it prints, plots, animates or renders a table.
SHOWS = re.compile(
    r"\bprint\(|\.plot\(|\.semilogy\(|\.loglog\(|\.bar\(|\.step\(|\.imshow\(|\.boxplot\(|"
    r"plot_seeds\(|plot_observations\(|show_table\(|display\(|notebook_animation\("
)
TOKEN = re.compile(r'\b(01b|\d\d)\b(?!\.)|§(\d+)([a-z]?)(?:-(\d+))?|"([^"]+)"')


def rows() -> list[list[str]]:
    table = [line for line in CONCEPTS.read_text().splitlines() if line.startswith("| ")]
    parsed = [[cell.strip() for cell in line.strip("|").split(" | ")] for line in table]
    assert parsed[0][:3] == ["seed concept", "source", "computed in (lecture, section)"]
    return parsed[1:]


def references(computed_in: str) -> list[tuple[str, str]]:
    """``(lecture, section)`` pairs of a "computed in" cell; parentheses are comments."""
    text = re.sub(r"\([^()]*\)", " ", computed_in)
    refs, lecture = [], None
    for m in TOKEN.finditer(text):
        if m.group(1):
            lecture = m.group(1)
        elif lecture is None:
            raise AssertionError(f"a section before any lecture in {computed_in!r}")
        elif m.group(5):
            refs.append((lecture, m.group(5)))
        else:
            first, suffix, last = int(m.group(2)), m.group(3), m.group(4)
            for k in range(first, int(last or first) + 1):
                refs.append((lecture, f"{k}{suffix}"))
    return refs


def sections(path: Path) -> list[tuple[str, int, list[dict]]]:
    """``(heading, level, cells under it)`` of a notebook, down to its next heading."""
    out = []
    for cell in json.loads(path.read_text())["cells"]:
        text = "".join(cell["source"])
        if cell["cell_type"] == "markdown":
            for line in text.splitlines():
                if line.startswith("#"):
                    level = len(line) - len(line.lstrip("#"))
                    out.append((line.lstrip("#").strip(), level, []))
        if out:
            out[-1][2].append(cell)
    return out


def computing_cells(path: Path, section: str) -> list[dict]:
    """Code cells that show a result in ``section`` ("3", "6b" or a heading's title) and its
    subsections."""
    found, level, cells = False, None, []
    for heading, lvl, under in sections(path):
        if found and lvl <= level:
            break
        number = re.match(r"(\d+[a-z]?)\. ", heading)
        if not found and (
            (number and number.group(1) == section)
            or (not section[0].isdigit() and heading.startswith(section))
        ):
            found, level = True, lvl
        if found:
            cells += [c for c in under if c["cell_type"] == "code"]
    assert found, f"{path.name} has no section {section!r}"
    return [c for c in cells if SHOWS.search("".join(c["source"]))]


def test_references_are_parsed_with_ranges_titles_and_comments():
    assert references('05 §3 (ent_coef 0.01) and "An unhealthy run"; 10 §3-4, §5b') == [
        ("05", "3"),
        ("05", "An unhealthy run"),
        ("10", "3"),
        ("10", "4"),
        ("10", "5b"),
    ]


@pytest.mark.parametrize("row", rows(), ids=lambda r: r[0][:40])
def test_every_concept_names_a_lecture_cell_that_computes_it(row):
    concept, _, computed_in = row[:3]
    refs = references(computed_in)
    assert refs, f"{concept!r}: no lecture section computes it ({computed_in!r})"
    for lecture, section in refs:
        assert lecture in LECTURES, f"{concept!r}: no lecture {lecture}"
        assert computing_cells(LECTURES[lecture], section), (
            f"{concept!r}: lecture {lecture} section {section!r} has no cell that prints or plots"
        )


def test_a_section_of_prose_only_does_not_count_as_computed(tmp_path):
    nb = {
        "cells": [
            {"cell_type": "markdown", "source": ["## 1. Prose\n", "Asserted."]},
            {"cell_type": "code", "source": ["import numpy as np"]},
            {"cell_type": "markdown", "source": ["## 2. Computed"]},
            {"cell_type": "code", "source": ["print(np.pi)"]},
        ]
    }
    path = tmp_path / "99_x.ipynb"
    path.write_text(json.dumps(nb))
    assert computing_cells(path, "1") == []
    assert len(computing_cells(path, "2")) == 1
    with pytest.raises(AssertionError, match="no section '3'"):
        computing_cells(path, "3")
