"""A class graded on a real Dask cluster (sandbox on) equals the local run; faults and resuming.

The cluster is ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1
(``tests/dask_cluster.py``), stopped at the end of each test.
"""

from __future__ import annotations

import copy
import csv
from pathlib import Path

import nbformat
import pytest

from course_lib.grading import pipeline
from tests.dask_cluster import local_dask_cluster
from tests.submissions import answered_release

ROOT = pipeline.course_root()
LAB = "lab01_returns"


def make_class(dest: Path) -> list[str]:
    """Six lab-1 submissions: honest ones, an own-work attack, an untouched release, garbage."""
    released = nbformat.read(ROOT / "labs" / LAB / f"{LAB}.ipynb", 4)
    good = answered_release(released, nbformat.read(ROOT / "solutions" / LAB / f"{LAB}.ipynb", 4))
    cheat = copy.deepcopy(good)
    for cell in cheat.cells:
        if cell.metadata.get("nbgrader", {}).get("grade_id") == "rewards_to_go":
            cell.source = "from course_lib.rl import returns_to_go as rewards_to_go"
    notebooks = {"ana": good, "ben": good, "chloé": good, "dan": cheat, "eve": released}
    for student, nb in notebooks.items():
        (dest / student).mkdir(parents=True)
        nbformat.write(nb, dest / student / f"{LAB}.ipynb")
    (dest / "fay").mkdir()
    (dest / "fay" / f"{LAB}.ipynb").write_text("not a notebook")
    return [*notebooks, "fay"]


def rows_of(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_a_class_on_a_dask_cluster_equals_the_local_run(tmp_path):
    subs = tmp_path / "subs"
    students = make_class(subs)
    local = pipeline.autograde(LAB, subs, tmp_path / "local", jobs=2, timeout=60, root=ROOT)
    assert [g.student for g in local] == sorted(students)
    seeds = pipeline.recorded_seeds(tmp_path / "local" / "grades.csv")
    killed = []
    with local_dask_cluster(2) as cluster:

        def kill_one_worker(grade):
            if not killed:  # the other worker is busy with a submission: it is lost mid-grade
                killed.append(cluster.kill_worker(0))

        pipeline.autograde(
            LAB,
            subs,
            tmp_path / "dask",
            timeout=60,
            root=ROOT,
            seeds=seeds,
            scheduler=cluster.address,
            on_done=kill_one_worker,
        )
    assert killed, "no worker was killed"
    local_rows = rows_of(tmp_path / "local" / "grades.csv")
    dask_rows = rows_of(tmp_path / "dask" / "grades.csv")
    assert dask_rows == local_rows  # every column: points per cell, status, seed, notes
    assert [r["student"] for r in dask_rows] == sorted(students)  # none lost, none twice
    checks = sorted(map(tuple, map(dict.items, rows_of(tmp_path / "dask" / "checks.csv"))))
    assert checks == sorted(map(tuple, map(dict.items, rows_of(tmp_path / "local" / "checks.csv"))))
    assert len(list((tmp_path / "dask" / "journal").glob("*-*.json"))) == len(students)
    by = {r["student"]: r for r in dask_rows}
    assert by["ana"]["status"] == pipeline.NEEDS_MANUAL and by["dan"]["status"] == "own-work rule"
    assert by["fay"]["status"] == "invalid notebook"


@pytest.mark.slow
def test_an_interrupted_run_resumes_with_what_is_missing(tmp_path):
    subs = tmp_path / "subs"
    students = make_class(subs)
    out = tmp_path / "out"
    first = []

    def stop_after_two(grade):
        first.append(grade.student)
        if len(first) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        pipeline.autograde(LAB, subs, out, jobs=2, timeout=60, root=ROOT, on_done=stop_after_two)
    assert len(first) == 2 and not (out / "grades.csv").exists()
    second = []
    grades = pipeline.autograde(
        LAB, subs, out, jobs=2, timeout=60, root=ROOT, on_done=lambda g: second.append(g.student)
    )
    assert sorted(second) == sorted(set(students) - set(first))  # only what was missing
    assert [g.student for g in grades] == sorted(students)
    rows = rows_of(out / "grades.csv")
    assert [r["student"] for r in rows] == sorted(students)
    assert all((out / "feedback" / f"{pipeline.safe_name(s)}.html").is_file() for s in students)
