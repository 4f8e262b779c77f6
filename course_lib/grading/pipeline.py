"""The nbgrader pipeline behind ``course release``, ``course autograde`` and ``course validate``.

- :func:`release` turns the instructor's sources ``solutions/LAB/`` into the student version
  ``labs/LAB/`` with nbgrader's ``generate_assignment`` (solutions stripped, hidden tests removed).
- :func:`autograde` grades every ``<student>/<LAB>.ipynb`` (or ``<student>/<LAB>/<LAB>.ipynb``) of a
  folder. Each submission is graded by its own ``nbgrader autograde`` process in its own private
  course folder with its own gradebook, so a submission that loops, kills its kernel or is garbage
  cannot touch another student's grade; they run ``jobs`` at a time.
- :func:`validate` executes one notebook and reports the points of each graded cell.

nbgrader is run as a subprocess in a private work folder holding a copy of ``nbgrader_config.py``;
nothing is written inside the repository except by :func:`release` (into ``labs/``).
"""

from __future__ import annotations

import csv
import html
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

INTERNAL_STUDENT = "student"  # the id used inside each private course folder


class PipelineError(Exception):
    """A problem with the course's files or the command's arguments (shown as one line)."""


# ----------------------------------------------------------------------------------------------
# Where things are


def course_root() -> Path:
    """The course repository: ``$COURSE_ROOT``, else the folder above the ``course_lib`` package."""
    env = os.environ.get("COURSE_ROOT")
    root = Path(env) if env else Path(__file__).resolve().parents[2]
    if not (root / "solutions").is_dir():
        raise PipelineError(
            f"no solutions/ folder in {root}: run from a clone of the course "
            "(pip install -e .) or set COURSE_ROOT"
        )
    return root


def list_labs(root: Path | None = None) -> list[str]:
    """Names of the labs (``labNN_name``) that have a source notebook in ``solutions/``."""
    root = root or course_root()
    return sorted(
        p.name
        for p in (root / "solutions").iterdir()
        if p.is_dir() and (p / f"{p.name}.ipynb").is_file()
    )


def resolve_lab(name: str, root: Path | None = None) -> str:
    """The full lab name for ``name``, which may be a unique prefix (``lab01``) or a glob."""
    labs = list_labs(root)
    name = name.rstrip("*/")
    if name in labs:
        return name
    matches = [lab for lab in labs if lab.startswith(name)]
    if len(matches) == 1:
        return matches[0]
    available = ", ".join(labs) or "none"
    if not matches:
        raise PipelineError(f"unknown lab {name!r}; available labs: {available}")
    raise PipelineError(f"lab {name!r} is ambiguous: it matches {', '.join(matches)}")


def nbgrader_command() -> list[str]:
    """How to run nbgrader with the interpreter that runs this code."""
    return [sys.executable, "-m", "nbgrader"]


def _run_nbgrader(args: list[str], cwd: Path, timeout: float | None, log: Path) -> int:
    """Run ``nbgrader ARGS`` in ``cwd``, output to ``log``; return its exit code (-9 on timeout)."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore", COURSE_PROGRESS="0")
    # nbgrader runs helper programs (alembic) found on PATH: use this interpreter's, even when
    # its environment is not activated (as under `make test`).
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    with open(log, "ab") as out:
        try:
            return subprocess.run(
                nbgrader_command() + args,
                cwd=cwd,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                timeout=timeout,
                env=env,
                check=False,
            ).returncode
        except subprocess.TimeoutExpired:
            out.write(
                b"\n[course] nbgrader stopped: the whole submission ran past its time limit\n"
            )
            return -9


def _new_course_dir(lab: str, root: Path, parent: Path) -> Path:
    """A private nbgrader course folder under ``parent`` with ``source/LAB`` and the config."""
    course = Path(tempfile.mkdtemp(prefix=f"{lab}-", dir=parent))
    shutil.copytree(root / "solutions" / lab, course / "source" / lab)
    shutil.copy(root / "nbgrader_config.py", course / "nbgrader_config.py")
    return course


# ----------------------------------------------------------------------------------------------
# Release


def release(labs: list[str] | None = None, dest: Path | None = None, root: Path | None = None):
    """Generate the student version of ``labs`` (default: all) into ``dest`` (default ``labs/``).

    Returns the list of written lab folders. Each ``dest/LAB`` is replaced as a whole.
    """
    root = root or course_root()
    labs = [resolve_lab(lab, root) for lab in labs] if labs else list_labs(root)
    dest = Path(dest) if dest else root / "labs"
    written = []
    with tempfile.TemporaryDirectory(prefix="course-release-") as work:
        for lab in labs:
            course = _new_course_dir(lab, root, Path(work))
            log = course / "release.log"
            code = _run_nbgrader(["generate_assignment", lab, "--force"], course, 600, log)
            out = course / "release" / lab
            if code != 0 or not out.is_dir():
                raise PipelineError(f"nbgrader generate_assignment failed for {lab}:\n{_tail(log)}")
            target = dest / lab
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(out, target)
            written.append(target)
    return written


# ----------------------------------------------------------------------------------------------
# Submissions


@dataclass
class Submission:
    """One student's submission: ``path`` is None when the notebook is missing."""

    student: str
    path: Path | None


def find_submissions(lab: str, directory: Path) -> list[Submission]:
    """Every student folder of ``directory``, with its notebook for ``lab`` if there is one.

    Accepts ``<student>/<LAB>.ipynb`` and nbgrader's ``<student>/<LAB>/<LAB>.ipynb``. Folders whose
    name starts with ``.`` or ``_`` are ignored.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise PipelineError(f"submissions folder {directory} does not exist")
    found = []
    for student_dir in sorted(p for p in directory.iterdir() if p.is_dir()):
        if student_dir.name.startswith((".", "_")):
            continue
        candidates = [student_dir / f"{lab}.ipynb", student_dir / lab / f"{lab}.ipynb"]
        path = next((c for c in candidates if c.is_file()), None)
        found.append(Submission(student_dir.name, path))
    if not found:
        raise PipelineError(
            f"no student folders in {directory}: expected <student>/{lab}.ipynb "
            f"or <student>/{lab}/{lab}.ipynb"
        )
    return found


# ----------------------------------------------------------------------------------------------
# Grades


@dataclass
class StudentGrade:
    """A row of ``grades.csv``."""

    student: str
    points: dict[str, float]  # grade cell id -> points earned
    max_points: float
    status: str = "ok"
    notes: list[str] = field(default_factory=list)
    feedback_html: str | None = None  # nbgrader's feedback page, if one was produced
    seconds: float = 0.0

    @property
    def total(self) -> float:
        return round(sum(self.points.values()), 6)


@dataclass
class LabSpec:
    """What the release of a lab contains: graded cells with their points and checksums."""

    lab: str
    grade_cells: dict[str, float]  # grade id -> points, in notebook order
    checksums: dict[str, str]  # grade id -> checksum of locked cells in the release

    @property
    def max_points(self) -> float:
        return float(sum(self.grade_cells.values()))


def lab_spec(release_notebook: Path, lab: str) -> LabSpec:
    """Read the graded cells of a released notebook."""
    nb = nbformat.read(release_notebook, as_version=4)
    grades, sums = {}, {}
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        gid = meta.get("grade_id")
        if meta.get("grade"):
            grades[gid] = float(meta.get("points", 0))
        if meta.get("locked") and "checksum" in meta:
            sums[gid] = meta["checksum"]
    return LabSpec(lab, grades, sums)


def precheck(submission: Submission, spec: LabSpec) -> tuple[str | None, list[str]]:
    """Problems visible without running: (fatal status or None, notes)."""
    if submission.path is None:
        return f"missing: no {spec.lab}.ipynb in the student's folder", []
    try:
        nb = nbformat.read(submission.path, as_version=4)
    except Exception as error:  # not JSON, not a notebook, wrong encoding...
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        return f"invalid notebook: {first[:160]}", []
    from nbgrader.utils import compute_checksum

    present = {}
    for cell in nb.cells:
        gid = cell.get("metadata", {}).get("nbgrader", {}).get("grade_id")
        if gid:
            present[gid] = cell
    notes = []
    deleted = [gid for gid in spec.grade_cells if gid not in present]
    if deleted:
        notes.append(f"test cells deleted (scored 0): {', '.join(deleted)}")
    edited = [
        gid
        for gid, checksum in spec.checksums.items()
        if gid in present and compute_checksum(present[gid]) != checksum
    ]
    if edited:
        notes.append(f"locked cells edited (restored before grading): {', '.join(edited)}")
    return None, notes


def inspect_autograded(notebook: Path, spec: LabSpec) -> tuple[list[str], list[str]]:
    """Cells that timed out, raised or (graded ones) wrote to stderr: (timeouts, other notes)."""
    nb = nbformat.read(notebook, as_version=4)
    timeouts, notes = [], []
    for index, cell in enumerate(nb.cells):
        gid = cell.get("metadata", {}).get("nbgrader", {}).get("grade_id") or f"cell {index + 1}"
        for output in cell.get("outputs", []):
            kind = output.get("output_type")
            if kind == "error":
                ename = output.get("ename", "error")
                if ename in ("CellTimeoutError", "KeyboardInterrupt", "TimeoutError"):
                    timeouts.append(f"{gid}: interrupted at the time limit")
                else:
                    notes.append(f"{gid}: {ename}: {str(output.get('evalue', ''))[:120]}")
                break
            if kind == "stream" and output.get("name") == "stderr" and gid in spec.grade_cells:
                notes.append(f"{gid}: wrote to stderr (scored 0)")
                break
    return timeouts, notes


def _read_scores(course: Path, lab: str) -> dict[str, float] | None:
    """Points per grade cell from a private gradebook, or None if there is no submission."""
    from nbgrader.api import Gradebook, MissingEntry

    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        try:
            nb = gb.find_submission_notebook(lab, lab, INTERNAL_STUDENT)
        except MissingEntry:
            return None
        return {g.name: float(g.score or 0.0) for g in nb.grades}


def grade_one(
    submission: Submission, lab: str, template: Path, spec: LabSpec, work: Path, timeout: int
) -> StudentGrade:
    """Grade one submission in its own private course folder (never raises)."""
    start = time.perf_counter()
    zero = dict.fromkeys(spec.grade_cells, 0.0)
    grade = StudentGrade(submission.student, dict(zero), spec.max_points)
    try:
        fatal, grade.notes = precheck(submission, spec)
        if fatal:
            grade.status = fatal.split(":")[0]
            grade.notes.insert(0, fatal)
            return grade
        course = work / f"student-{_safe(submission.student)}"
        shutil.copytree(template, course)
        target = course / "submitted" / INTERNAL_STUDENT / lab
        target.mkdir(parents=True)
        shutil.copy(submission.path, target / f"{lab}.ipynb")
        log = course / "autograde.log"
        budget = timeout * (len(spec.grade_cells) + 10) + 120
        code = _run_nbgrader(
            [
                "autograde",
                lab,
                f"--student={INTERNAL_STUDENT}",
                f"--Execute.timeout={timeout}",
                "--force",
            ],
            course,
            budget,
            log,
        )
        text = log.read_text(errors="replace")
        autograded = course / "autograded" / INTERNAL_STUDENT / lab / f"{lab}.ipynb"
        if code == -9:
            grade.status = "timeout"
            grade.notes.append(f"grading stopped after {budget} s")
            return grade
        if "Kernel died" in text or "DeadKernelError" in text:
            grade.status = "kernel died"
            grade.notes.append(
                "the kernel died during execution (os._exit, a crash or out of memory)"
            )
            return grade
        if code != 0 or not autograded.is_file():
            grade.status = "error"
            grade.notes.append(f"nbgrader failed: {_last_error(text)}")
            return grade
        scores = _read_scores(course, lab)
        if scores is None:
            grade.status = "error"
            grade.notes.append("nbgrader recorded no grades")
            return grade
        grade.points.update({gid: scores.get(gid, 0.0) for gid in spec.grade_cells})
        timeouts, problems = inspect_autograded(autograded, spec)
        grade.notes.extend(timeouts + problems)
        if timeouts or "Timeout waiting for execute reply" in text:
            grade.status = "timeout"
        elif any(n.startswith("test cells deleted") for n in grade.notes):
            grade.status = "test cell deleted"
        elif problems:
            grade.status = "cell errors"
        feedback_code = _run_nbgrader(
            ["generate_feedback", lab, f"--student={INTERNAL_STUDENT}", "--force"], course, 300, log
        )
        page = course / "feedback" / INTERNAL_STUDENT / lab / f"{lab}.html"
        if feedback_code == 0 and page.is_file():
            grade.feedback_html = page.read_text(errors="replace")
        return grade
    except Exception as error:  # a bug of ours must not cost other students their grades
        grade.status = "error"
        grade.notes.append(f"grading error: {type(error).__name__}: {error}")
        return grade
    finally:
        grade.seconds = time.perf_counter() - start


def autograde(
    lab: str,
    submissions: Path,
    out: Path,
    *,
    jobs: int | None = None,
    timeout: int | None = None,
    root: Path | None = None,
    on_done=None,
):
    """Grade every submission of ``lab`` in ``submissions``; write ``out/grades.csv`` and feedback.

    Args:
        lab: lab name or unique prefix.
        submissions: folder of ``<student>/<LAB>.ipynb`` or ``<student>/<LAB>/<LAB>.ipynb``.
        out: output folder (created): ``grades.csv`` and ``feedback/<student>.html``.
        jobs: submissions graded at once (default: the number of cores).
        timeout: per-cell time limit in seconds (default: ``c.Execute.timeout`` of the config).
        on_done: optional callback ``on_done(StudentGrade)`` as each submission finishes.

    Returns:
        The list of :class:`StudentGrade`, one per student folder, sorted by student.
    """
    root = root or course_root()
    lab = resolve_lab(lab, root)
    subs = find_submissions(lab, Path(submissions))
    jobs = max(1, jobs or os.cpu_count() or 1)
    timeout = int(timeout or _config_timeout(root))
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="course-autograde-") as tmp:
        work = Path(tmp)
        template = _new_course_dir(lab, root, work)
        log = template / "release.log"
        if _run_nbgrader(["generate_assignment", lab, "--force"], template, 600, log) != 0:
            raise PipelineError(f"nbgrader generate_assignment failed for {lab}:\n{_tail(log)}")
        log.unlink()
        spec = lab_spec(template / "release" / lab / f"{lab}.ipynb", lab)

        def run(sub):
            result = grade_one(sub, lab, template, spec, work, timeout)
            if on_done:
                on_done(result)
            return result

        with ThreadPoolExecutor(max_workers=jobs) as pool:
            grades = list(pool.map(run, subs))
    write_results(grades, spec, out)
    return grades


def _config_timeout(root: Path) -> int:
    match = re.search(r"c\.Execute\.timeout\s*=\s*(\d+)", (root / "nbgrader_config.py").read_text())
    return int(match.group(1)) if match else 30


# ----------------------------------------------------------------------------------------------
# Output


def write_results(grades: list[StudentGrade], spec: LabSpec, out: Path) -> None:
    """``out/grades.csv`` (one row per student) and ``out/feedback/<student>.html``."""
    out.mkdir(parents=True, exist_ok=True)
    feedback = out / "feedback"
    feedback.mkdir(exist_ok=True)
    columns = ["student", *spec.grade_cells, "total", "max", "status", "notes"]
    tmp = out / "grades.csv.tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for g in grades:
            writer.writerow(
                [
                    g.student,
                    *(f"{g.points[c]:g}" for c in spec.grade_cells),
                    f"{g.total:g}",
                    f"{g.max_points:g}",
                    g.status,
                    "; ".join(g.notes),
                ]
            )
    tmp.replace(out / "grades.csv")
    for g in grades:
        (feedback / f"{_safe(g.student)}.html").write_text(feedback_page(g, spec))


def feedback_page(grade: StudentGrade, spec: LabSpec) -> str:
    """nbgrader's feedback page with a status banner, or a summary page when there is none."""
    rows = "".join(
        f"<tr><td>{html.escape(c)}</td><td>{grade.points[c]:g}</td><td>{spec.grade_cells[c]:g}</td></tr>"
        for c in spec.grade_cells
    )
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in grade.notes)
    banner = (
        f'<div style="font-family:sans-serif;border:1px solid #888;padding:8px;margin:8px">'
        f"<h2>{html.escape(spec.lab)}: {html.escape(grade.student)}</h2>"
        f"<p>Score: <b>{grade.total:g} / {grade.max_points:g}</b> &mdash; status: "
        f"<b>{html.escape(grade.status)}</b></p>"
        f"<table border=1 cellpadding=4><tr><th>check</th><th>points</th><th>max</th></tr>{rows}"
        f"</table>{'<ul>' + notes + '</ul>' if notes else ''}</div>"
    )
    if grade.feedback_html and "<body" in grade.feedback_html:
        return re.sub(r"(<body[^>]*>)", lambda m: m.group(1) + banner, grade.feedback_html, count=1)
    return f"<!DOCTYPE html><html><head><meta charset='utf-8'></head><body>{banner}</body></html>"


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.@-]", "_", name) or "_"


def _tail(log: Path, lines: int = 15) -> str:
    return "\n".join(log.read_text(errors="replace").splitlines()[-lines:]) if log.exists() else ""


def _last_error(text: str) -> str:
    errors = [line for line in text.splitlines() if "ERROR" in line or "Error" in line]
    return (errors[-1].strip() if errors else text.strip().splitlines()[-1:] or ["unknown"])[0][
        :200
    ]


# ----------------------------------------------------------------------------------------------
# Validate


@dataclass
class CellScore:
    """Points of one graded cell after executing a notebook."""

    grade_id: str
    points: float
    max_points: float
    message: str = ""
    checks: list[str] = field(default_factory=list)  # the check lines the cell printed
    hidden_later: bool = False  # the cell's hidden checks were stripped (a released notebook)


def validate(notebook: Path, timeout: int = 600) -> list[CellScore]:
    """Execute ``notebook`` (in its folder, as nbgrader would) and score its graded cells."""
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, DeadKernelError
    from nbgrader.utils import determine_grade

    notebook = Path(notebook)
    if not notebook.is_file():
        raise PipelineError(f"notebook {notebook} does not exist")
    try:
        nb = nbformat.read(notebook, as_version=4)
    except Exception as error:
        raise PipelineError(f"{notebook} is not a valid notebook: {error}") from None
    graded = [c for c in nb.cells if c.get("metadata", {}).get("nbgrader", {}).get("grade")]
    if not graded:
        raise PipelineError(f"{notebook} has no graded cells: is it a lab notebook?")
    client = NotebookClient(
        nb,
        timeout=timeout,
        kernel_name="python3",
        allow_errors=True,
        interrupt_on_timeout=True,
        extra_arguments=["--log-level=ERROR"],
        resources={"metadata": {"path": str(notebook.parent.resolve())}},
    )
    message = ""
    previous = os.environ.get("NBGRADER_EXECUTION")
    os.environ["NBGRADER_EXECUTION"] = "validate"  # inherited by the kernel: progress bars off
    try:
        client.execute()
    except DeadKernelError:
        message = "the kernel died"
    except CellExecutionError as error:
        message = str(error).splitlines()[0]
    finally:
        if previous is None:
            os.environ.pop("NBGRADER_EXECUTION", None)
        else:
            os.environ["NBGRADER_EXECUTION"] = previous
    scores = []
    for cell in graded:
        gid = cell.metadata.nbgrader.get("grade_id", "?")
        try:
            points, max_points = determine_grade(cell)
        except Exception as error:
            points, max_points = 0.0, float(cell.metadata.nbgrader.get("points", 0))
            message = f"{type(error).__name__}: {error}"
        if not cell.get("outputs") and message:
            points = 0.0
        printed = "".join(
            o.get("text", "") for o in cell.get("outputs", []) if o.get("name") == "stdout"
        )
        checks = [line.strip() for line in printed.splitlines() if line.strip().startswith("[")]
        errors = [
            f"{o.ename}: {o.evalue}" for o in cell.get("outputs", []) if o.output_type == "error"
        ]
        scores.append(
            CellScore(
                gid, float(points or 0.0), float(max_points), message or "; ".join(errors), checks
            )
        )
    return scores


def format_scores(scores: list[CellScore]) -> str:
    """The table ``course validate`` prints."""
    width = max(len(s.grade_id) for s in scores)
    lines = []
    for s in scores:
        lines.append(f"{s.grade_id:<{width}}  {s.points:g} / {s.max_points:g}")
        lines.extend(f"    {check}" for check in s.checks)
        if s.message and not s.checks:
            lines.append(f"    error: {s.message[:200]}")
    total = sum(s.points for s in scores)
    maximum = sum(s.max_points for s in scores)
    lines.append(f"{'total':<{width}}  {total:g} / {maximum:g}")
    if any(s.hidden_later for s in scores):
        lines.append("(hidden checks, worth the remaining points, run only when the lab is graded)")
    return "\n".join(lines)
