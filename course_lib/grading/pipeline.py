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

import contextlib
import dataclasses
import html
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

from course_lib.grading import markers
from course_lib.grading.checks import OVERRUN_EXIT_CODE, OVERRUN_MARKER
from course_lib.grading.spreadsheet import read_rows, write_csv

INTERNAL_STUDENT = "student"  # the id used inside each private course folder


class PipelineError(Exception):
    """A problem with the course's files or the command's arguments (shown as one line)."""


# ----------------------------------------------------------------------------------------------
# Where things are


def course_root(instructor: bool = True) -> Path:
    """The course folder: ``$COURSE_ROOT``, else the folder above the ``course_lib`` package.

    ``instructor=True`` (release, autograde) also requires the instructor edition's
    ``solutions/`` and ``graders/``; the student edition has ``lectures/`` and ``labs/`` only.
    """
    env = os.environ.get("COURSE_ROOT")
    root = Path(env) if env else Path(__file__).resolve().parents[2]
    if instructor and not ((root / "solutions").is_dir() and (root / "graders").is_dir()):
        raise PipelineError(
            f"no solutions/ and graders/ in {root}: this command needs the instructor edition "
            "(a clone of the course repository, installed with pip install -e .) or COURSE_ROOT"
        )
    if not instructor and not (root / "labs").is_dir():
        raise PipelineError(f"no labs/ folder in {root}: set COURSE_ROOT to the course folder")
    return root


def is_instructor_edition(root: Path) -> bool:
    return (root / "solutions").is_dir() and (root / "graders").is_dir()


def list_labs(root: Path | None = None) -> list[str]:
    """Names of the labs (``labNN_name``): sources in ``solutions/``, else released ``labs/``."""
    root = root or course_root()
    folder = root / ("solutions" if (root / "solutions").is_dir() else "labs")
    return sorted(
        p.name for p in folder.iterdir() if p.is_dir() and (p / f"{p.name}.ipynb").is_file()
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


def _run_nbgrader(
    args: list[str], cwd: Path, timeout: float | None, log: Path, env_extra: dict | None = None
) -> int:
    """Run ``nbgrader ARGS`` in ``cwd``, output to ``log``; return its exit code (-9 on timeout)."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore", COURSE_PROGRESS="0")
    # nbgrader runs helper programs (alembic) found on PATH: use this interpreter's, even when
    # its environment is not activated (as under `make test`).
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.update(env_extra or {})
    with open(log, "ab") as out:
        try:
            return subprocess.run(
                nbgrader_command() + args,
                preexec_fn=_die_with_parent,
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


def _die_with_parent() -> None:
    """In the nbgrader child: be killed when the grading process dies (a lost Dask worker), so a
    regraded submission never has an orphaned twin. Only an async-signal-safe call, after fork."""
    if _PRCTL is not None:
        _PRCTL(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _libc_prctl():
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _libc_prctl() if sys.platform.startswith("linux") else None


def _new_course_dir(lab: str, root: Path, parent: Path) -> Path:
    """A private nbgrader course folder under ``parent`` with ``source/LAB`` and the config."""
    course = Path(tempfile.mkdtemp(prefix=f"{lab}-", dir=parent))
    shutil.copytree(root / "solutions" / lab, course / "source" / lab)
    shutil.copy(root / "nbgrader_config.py", course / "nbgrader_config.py")
    return course


# ----------------------------------------------------------------------------------------------
# Release


def release(
    labs: list[str] | None = None,
    dest: Path | None = None,
    root: Path | None = None,
    record: bool | None = None,
):
    """Generate the student version of ``labs`` (default: all) into ``dest`` (default ``labs/``).

    Returns the list of written lab folders. Each ``dest/LAB`` is replaced as a whole. With
    ``record`` (default: when writing ``labs/`` itself) the public checks' stored expectations
    are recorded again from the references (``course_lib/grading/expected/``).
    """
    record = dest is None if record is None else record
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
    if record:
        for lab in labs:
            record_expectations(lab, root)
    return written


def instructor_graders(lab: str, root: Path) -> dict:
    """The instructor's graders of ``lab`` (``graders/LAB.py``): ``{name: Grader}``."""
    import importlib

    from course_lib.grading.checks import Grader

    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    module = importlib.import_module(f"graders.{lab}")
    return {name: g for name, g in vars(module).items() if isinstance(g, Grader)}


def record_expectations(lab: str, root: Path | None = None) -> Path:
    """Rewrite ``course_lib/grading/expected/LAB.pkl``: the references' outputs on public inputs."""
    from course_lib.grading import expectations

    root = root or course_root()
    values = expectations.record_lab(instructor_graders(lab, root))
    return expectations.write_store(lab, values)


# ----------------------------------------------------------------------------------------------
# Submissions


@dataclass
class Submission:
    """One student's submission: ``path`` is None when the notebook is missing.

    ``found`` lists the notebooks of the student's folder when none has the lab's name (a
    misnamed copy such as ``lab01_returns-Copy1.ipynb``), so the row can say what was there.
    """

    student: str
    path: Path | None
    found: list[str] = field(default_factory=list)


def find_submissions(lab: str, directory: Path) -> list[Submission]:
    """Every student folder of ``directory``, with its notebook for ``lab`` if there is one.

    Accepts ``<student>/<LAB>.ipynb`` and nbgrader's ``<student>/<LAB>/<LAB>.ipynb``. Folders whose
    name starts with ``.`` or ``_`` are ignored. Student ids whose feedback files would collide
    (``jo doe`` and ``jo_doe``, or ids differing only in case) stop the run before anything is
    graded.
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
        others = (
            []
            if path
            else sorted(str(p.relative_to(student_dir)) for p in student_dir.rglob("*.ipynb"))
        )
        found.append(Submission(student_dir.name, path, others))
    if not found:
        raise PipelineError(
            f"no student folders in {directory}: expected <student>/{lab}.ipynb "
            f"or <student>/{lab}/{lab}.ipynb"
        )
    check_student_ids([s.student for s in found])
    return found


def check_student_ids(students: list[str]) -> None:
    """Raise if two ids would share a feedback file (after sanitizing, case-insensitively)."""
    by_file: dict[str, list[str]] = {}
    for student in students:
        by_file.setdefault(safe_name(student).casefold(), []).append(student)
    clashes = [ids for ids in by_file.values() if len(ids) > 1]
    if clashes:
        listed = "; ".join(" and ".join(repr(i) for i in ids) for ids in clashes)
        raise PipelineError(
            f"student ids {listed} would share one feedback file: rename the folders so that "
            "they differ in more than spaces, punctuation or case (nothing was graded)"
        )


# ----------------------------------------------------------------------------------------------
# Grades


@dataclass
class StudentGrade:
    """A row of ``grades.csv``, and the check-by-check results behind it."""

    student: str
    points: dict[str, float]  # grade cell id -> points earned
    max_points: float
    status: str = "ok"
    notes: list[str] = field(default_factory=list)
    feedback_html: str | None = None  # nbgrader's feedback page, if one was produced
    seconds: float = 0.0  # wall time of the whole grading, s
    cpu_seconds: float | None = None  # CPU time of the kernel, s (sandboxed gradings only)
    seed: int | None = None
    checks: list[dict] = field(default_factory=list)  # the graders' records, in cell order

    @property
    def total(self) -> float:
        return round(sum(self.points.values()), 6)


@dataclass
class LabSpec:
    """What the release of a lab contains: graded cells with their points and checksums."""

    lab: str
    grade_cells: dict[str, float]  # grade id -> points, in notebook order
    checksums: dict[str, str]  # grade id -> checksum of locked cells in the release
    manual: tuple[str, ...] = ()  # grade ids of the written answers, graded by a person

    @property
    def manual_points(self) -> float:
        return float(sum(self.grade_cells[c] for c in self.manual))

    @property
    def max_points(self) -> float:
        return float(sum(self.grade_cells.values()))


def is_written_answer(nbgrader_meta: dict) -> bool:
    """nbgrader's "manually graded answer": a graded solution cell, which a person grades."""
    return bool(nbgrader_meta.get("grade") and nbgrader_meta.get("solution"))


def lab_spec(release_notebook: Path, lab: str) -> LabSpec:
    """Read the graded cells of a released notebook."""
    nb = nbformat.read(release_notebook, as_version=4)
    grades, sums, manual = {}, {}, []
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        gid = meta.get("grade_id")
        if meta.get("grade"):
            grades[gid] = float(meta.get("points", 0))
            if is_written_answer(meta):
                manual.append(gid)
        if meta.get("locked") and "checksum" in meta:
            sums[gid] = meta["checksum"]
    return LabSpec(lab, grades, sums, tuple(manual))


def precheck(submission: Submission, spec: LabSpec) -> tuple[str | None, list[str]]:
    """Problems visible without running: (fatal status or None, notes)."""
    if submission.path is None:
        if submission.found:
            return (
                f"missing: no {spec.lab}.ipynb in the student's folder, but found "
                f"{', '.join(submission.found)} (rename it to {spec.lab}.ipynb)"
            ), []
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


def grading_records(notebook: Path, spec: LabSpec) -> list[dict]:
    """The graders' records (``checks.emit_record``) attached to the lab's test cells.

    Only the test cells count (their source is restored by nbgrader), in notebook order; each
    record gets the cell's grade id.
    """
    from course_lib.grading.checks import RESULTS_MIME

    nb = nbformat.read(notebook, as_version=4)
    records = []
    for cell in nb.cells:
        gid = cell.get("metadata", {}).get("nbgrader", {}).get("grade_id")
        if gid not in spec.grade_cells:
            continue
        for output in cell.get("outputs", []):
            data = output.get("data", {}) if output.get("output_type") == "display_data" else {}
            if RESULTS_MIME in data and isinstance(data[RESULTS_MIME], dict):
                records.append({**data[RESULTS_MIME], "cell": gid})
    return records


HIDDEN_BLOCK = markers.block(markers.HIDDEN_TESTS)
HIDDEN_PLACEHOLDER = "# (hidden checks ran here: their results are printed below)\n"


def hide_hidden_tests(notebook: Path) -> None:
    """Replace the hidden tests' source in ``notebook`` (the feedback shows results, not code),
    and make what the submission wrote inert (:func:`inert_outputs`)."""
    nb = nbformat.read(notebook, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code" and markers.begin(markers.HIDDEN_TESTS) in cell.source:
            cell.source = HIDDEN_BLOCK.sub(HIDDEN_PLACEHOLDER, cell.source)
    inert_outputs(nb)
    nbformat.write(nb, notebook)


#: output types a browser would run or render as markup; the feedback shows them as text
ACTIVE_OUTPUTS = ("text/html", "application/javascript", "image/svg+xml", "text/markdown")
SHOWN_AS_TEXT = 2000  # characters of an active output that the feedback shows as text


def inert_outputs(nb) -> None:
    """Outputs and written answers of a submission, as the feedback page shows them: markup
    and scripts as plain text (a ``<script>`` that a student displayed or wrote would run in
    the reader's browser), everything else (text, images) as it is."""
    for cell in nb.cells:
        if cell.cell_type == "markdown" and cell.metadata.get("nbgrader", {}).get("solution"):
            cell.source = html.escape(cell.source, quote=False)
        for output in cell.get("outputs", []) if cell.cell_type == "code" else []:
            data = output.get("data", {})
            active = [m for m in ACTIVE_OUTPUTS if m in data]
            for mime in active:
                text = data.pop(mime)
                text = "".join(text) if isinstance(text, list) else str(text)
                if not str(data.get("text/plain", "")).strip() or "object>" in str(
                    data.get("text/plain", "")
                ):
                    data["text/plain"] = f"[{mime}, shown as text]\n{text[:SHOWN_AS_TEXT]}"


def _read_scores(course: Path, lab: str) -> dict[str, float] | None:
    """Points per grade cell from a private gradebook, or None if there is no submission."""
    from nbgrader.api import Gradebook, MissingEntry

    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        try:
            nb = gb.find_submission_notebook(lab, lab, INTERNAL_STUDENT)
        except MissingEntry:
            return None
        return {g.name: float(g.score or 0.0) for g in nb.grades}


@dataclass(frozen=True)
class GradingJob:
    """Everything one submission's grading needs (picklable, for the executor's workers)."""

    submission: Submission
    lab: str
    template: Path
    spec: LabSpec
    work: Path
    timeout: int
    seed: int
    root: Path
    sandbox: bool = True
    keep: Path | None = None  # where to copy the autograded notebook (the class gradebook's)


def grade_one(job: GradingJob) -> StudentGrade:
    """Grade one submission in its own private course folder (never raises)."""
    submission, spec, lab, timeout = job.submission, job.spec, job.lab, job.timeout
    start = time.perf_counter()
    zero = dict.fromkeys(spec.grade_cells, 0.0)
    grade = StudentGrade(submission.student, dict(zero), spec.max_points, seed=job.seed)
    box = None
    try:
        fatal, grade.notes = precheck(submission, spec)
        if fatal:
            grade.status = fatal.split(":")[0]
            grade.notes.insert(0, fatal)
            return grade
        job.work.mkdir(parents=True, exist_ok=True)
        course = Path(tempfile.mkdtemp(prefix="student-", dir=job.work))
        shutil.copytree(job.template, course, dirs_exist_ok=True)
        target = course / "submitted" / INTERNAL_STUDENT / lab
        target.mkdir(parents=True)
        shutil.copy(submission.path, target / f"{lab}.ipynb")
        log = course / "autograde.log"
        budget = timeout * (len(spec.grade_cells) + 10) + 120
        env = {GRADING_SEED_ENV: str(job.seed), "PYTHONPATH": str(job.root)}
        args = [
            "autograde",
            lab,
            f"--student={INTERNAL_STUDENT}",
            f"--Execute.timeout={timeout}",
            "--force",
        ]
        if job.sandbox:
            from course_lib.grading import sandbox

            box = sandbox.prepare(course, sandbox.Limits(), sandbox.default_readonly(job.root))
            env.update(box.env)
            args.extend(box.nbgrader_args)
        else:
            grade.notes.append("graded without the sandbox (--no-sandbox)")
        code = _run_nbgrader(args, course, budget, log, env)
        text = log.read_text(errors="replace")
        autograded = course / "autograded" / INTERNAL_STUDENT / lab / f"{lab}.ipynb"
        if box is not None and box.start_error():
            grade.status = "error"
            grade.notes.append(f"the sandbox did not start: {box.start_error()}")
            return grade
        violation = box.status(autograded if autograded.is_file() else None) if box else None
        if violation:
            grade.notes.append(violation)
            grade.notes.extend(f"refused: {line}" for line in box.violations()[:5])
        if code == -9:
            grade.status = violation or "timeout"
            grade.notes.append(f"grading stopped after {budget} s")
            return grade
        overrun = autograded.parent / OVERRUN_MARKER
        stopped = box is not None and any(
            r.get("event") == "kernel.exit" and r.get("code") == OVERRUN_EXIT_CODE
            for r in box.records()
        )
        if stopped or overrun.is_file():
            grade.status = violation or "timeout"
            grade.notes.append("a check ran past its time limit and ignored the interruption")
            return grade
        if "CellTimeoutError" in text and not autograded.is_file():
            grade.status = violation or "timeout"
            grade.notes.append(
                "a cell ran past the time limit and ignored the interruption: nbgrader stopped"
            )
            return grade
        if "Kernel died" in text or "DeadKernelError" in text:
            grade.status = violation or "kernel died"
            grade.notes.append(
                "the kernel died during execution (os._exit, a crash or out of memory): "
                + _last_error(text)
            )
            return grade
        if code != 0 or not autograded.is_file():
            grade.status = violation or "error"
            grade.notes.append(f"nbgrader failed: {_last_error(text)}")
            return grade
        scores = _read_scores(course, lab)
        if scores is None:
            grade.status = "error"
            grade.notes.append("nbgrader recorded no grades")
            return grade
        grade.points.update(
            {gid: 0.0 if gid in spec.manual else scores.get(gid, 0.0) for gid in spec.grade_cells}
        )
        timeouts, problems = inspect_autograded(autograded, spec)
        grade.notes.extend(timeouts + problems)
        grade.checks = grading_records(autograded, spec)
        own_work = {}  # grader -> message; a violation in any part zeroes the whole cell
        for record in grade.checks:
            if record.get("own_work"):
                own_work.setdefault(record["grader"], record["own_work"])
                grade.points[record["cell"]] = 0.0
        grade.notes.extend(f"own-work rule: {g}: {m}" for g, m in own_work.items())
        if violation:
            grade.status = violation
        elif timeouts or "Timeout waiting for execute reply" in text:
            grade.status = "timeout"
        elif any(n.startswith("test cells deleted") for n in grade.notes):
            grade.status = "test cell deleted"
        elif problems:
            grade.status = "cell errors"
        elif own_work:
            grade.status = "own-work rule"
        if spec.manual:
            grade.notes.append(
                f"written answers to be graded by a person: {', '.join(spec.manual)} "
                f"({spec.manual_points:g} points, not in the total yet)"
            )
            if grade.status == "ok":
                grade.status = NEEDS_MANUAL
        if job.keep is not None:
            job.keep.mkdir(parents=True, exist_ok=True)
            shutil.copy(autograded, job.keep / autograded.name)
        hide_hidden_tests(autograded)
        grade.feedback_html = generate_feedback(course, lab, log)
        return grade
    except Exception as error:  # a bug of ours must not cost other students their grades
        grade.status = "error"
        grade.notes.append(f"grading error: {type(error).__name__}: {error}")
        return grade
    finally:
        if box is not None:
            grade.cpu_seconds = box.kernel_cpu_seconds()
            box.close()
        grade.seconds = time.perf_counter() - start


def generate_feedback(course: Path, lab: str, log: Path) -> str | None:
    """nbgrader's feedback page of the private course folder's autograded notebook, rendered in
    this process (nbgrader's own converter and template, the course's ``nbgrader_config.py``):
    the page, or None with the error in ``log``.

    In-process rather than ``nbgrader generate_feedback``: the command's start-up alone cost 3 s
    of CPU per submission. The notebook is already inert (:func:`inert_outputs`) and its hidden
    tests hidden; nothing of it runs.
    """
    import logging

    from nbgrader.converters import GenerateFeedback
    from nbgrader.coursedir import CourseDirectory
    from traitlets.config import PyFileConfigLoader

    config = PyFileConfigLoader("nbgrader_config.py", path=str(course)).load_config()
    config.CourseDirectory.root = str(course)
    config.HTMLExporter.template_name = "feedback"
    coursedir = CourseDirectory(config=config)
    coursedir.assignment_id, coursedir.student_id = lab, INTERNAL_STUDENT
    app = GenerateFeedback(coursedir=coursedir, config=config)
    app.force = True
    handler = logging.FileHandler(log)
    app.log.addHandler(handler)
    app.log.propagate = False
    try:
        app.start()
    except Exception as error:  # nbgrader's NbGraderException, or a template error
        with open(log, "a") as out:
            out.write(f"[course] feedback not generated: {type(error).__name__}: {error}\n")
        return None
    finally:
        app.log.removeHandler(handler)
        handler.close()
    page = course / "feedback" / INTERNAL_STUDENT / lab / f"{lab}.html"
    return page.read_text(errors="replace") if page.is_file() else None


GRADING_SEED_ENV = "COURSE_GRADING_SEED"
NEEDS_MANUAL = "needs manual grading"  # the status of a row whose only gap is written answers


def new_seed() -> int:
    """A fresh grading seed (31 bits, so that it fits every RNG and a spreadsheet)."""
    import secrets

    return secrets.randbits(31)


def recorded_seeds(grades_csv: Path, lab: str | None = None, root: Path | None = None):
    """``{student: seed}`` from a previous run's ``grades.csv`` (for a reproducible regrade).

    With ``lab``, the file must be that lab's: its columns are the lab's graded cells.
    """
    if not Path(grades_csv).is_file():
        raise PipelineError(f"{grades_csv} does not exist")
    rows = read_rows(Path(grades_csv))
    if rows and "seed" not in rows[0]:
        raise PipelineError(f"{grades_csv} has no seed column")
    if lab is not None and rows:
        root = root or course_root()
        cells = list(lab_spec(root / "labs" / lab / f"{lab}.ipynb", lab).grade_cells)
        found = [
            c for c in rows[0] if c not in ("student", "total", "max", "status", "seed", "notes")
        ]
        if found != cells:
            raise PipelineError(
                f"{grades_csv} is not a grades.csv of {lab}: its cells are {found}, {lab}'s are "
                f"{cells}"
            )
    return {r["student"]: int(r["seed"]) for r in rows if r.get("seed", "").strip()}


def autograde(
    lab: str,
    submissions: Path,
    out: Path,
    *,
    jobs: int | None = None,
    timeout: int | None = None,
    root: Path | None = None,
    on_done=None,
    sandbox: bool = True,
    seeds: dict[str, int] | None = None,
    only: list[str] | None = None,
    scheduler: str | None = None,
):
    """Grade every submission of ``lab`` in ``submissions``; write ``out/grades.csv`` and feedback.

    Args:
        lab: lab name or unique prefix.
        submissions: folder of ``<student>/<LAB>.ipynb`` or ``<student>/<LAB>/<LAB>.ipynb``.
        out: output folder (created): ``grades.csv``, ``checks.csv``, ``similarity.csv`` and
            ``feedback/<student>.html``; ``out/journal/`` keeps each finished row, so that a run
            interrupted and started again grades only what is missing.
        jobs: submissions graded at once on this machine (default: the number of cores).
        timeout: per-cell time limit in seconds (default: ``c.Execute.timeout`` of the config).
        on_done: optional callback ``on_done(StudentGrade)`` as each submission finishes.
        sandbox: run each submission's kernel in the bubblewrap sandbox (:mod:`.sandbox`);
            without it, every row says so.
        seeds: grading seeds by student (a regrade); others get a fresh seed, recorded in the row.
        only: grade only these students (ids as in ``submissions``), again if ``out`` has their
            rows already (with the seed their row recorded, unless ``seeds`` gives one); the
            CSVs and the gradebook keep every other student's row as it was.
        scheduler: a Dask scheduler address or file (default ``$COURSE_DASK_SCHEDULER``): grade
            on that cluster instead of local processes (:class:`course_lib.executor.Executor`).
            Its workers need this course installed, bubblewrap, and ``submissions`` and ``out``
            on a shared file system.

    Returns:
        The list of :class:`StudentGrade`, one per student folder with a row in ``out`` (every
        folder, unless ``only`` graded some of a new output folder), sorted by student.
    """

    root = root or course_root()
    lab = resolve_lab(lab, root)
    subs = find_submissions(lab, Path(submissions))
    if only:
        unknown = sorted(set(only) - {s.student for s in subs})
        if unknown:
            raise PipelineError(f"no student folder for {', '.join(unknown)} in {submissions}")
    if sandbox:
        from course_lib.grading import sandbox as sandbox_module

        reason = sandbox_module.unavailable_reason()
        if reason:
            raise PipelineError(f"{reason} (or grade with --no-sandbox, stamped in every row)")
    timeout = int(timeout or _config_timeout(root))
    seeds = dict(seeds or {})
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    with _output_lock(out):
        return _autograde_locked(
            lab, subs, out, jobs, timeout, root, on_done, sandbox, seeds, scheduler, only
        )


@contextlib.contextmanager
def _output_lock(out: Path):
    """Hold ``out``'s lock for the block: two runs writing one output folder would interleave
    their journals and CSVs, so the second stops at once with one line."""
    import fcntl

    handle = open(out / ".course-autograde.lock", "w")
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise PipelineError(
                f"another course autograde is writing to {out}: wait for it, or give another --out"
            ) from None
        yield
    finally:
        handle.close()


def _autograde_locked(
    lab, subs, out, jobs, timeout, root, on_done, sandbox, seeds, scheduler, only=None
):
    """:func:`autograde` once ``out`` is created and locked."""
    from course_lib.executor import Executor, ExecutorError, TaskError
    from course_lib.grading import manual
    from course_lib.journal import Journal, JournalError

    identity = {
        "lab": lab,
        "graders": lab_fingerprint(lab, root),
        "timeout": timeout,
        "sandbox": sandbox,
        "regrade": sorted(seeds),
    }
    try:
        journal = Journal(out / "journal", identity=identity)
    except JournalError as error:
        raise PipelineError(str(error)) from None
    before = journal.rows()
    if only:  # a regrade of these students in place, with the seeds their rows recorded
        todo = [s for s in subs if s.student in set(only)]
        for sub in todo:
            recorded = before.get(sub.student, {}).get("seed")
            if sub.student not in seeds and recorded is not None:
                seeds[sub.student] = int(recorded)
    else:
        todo = [s for s in subs if s.student not in before]
    work = Path(tempfile.mkdtemp(prefix=".work-", dir=out))  # on the output's (shared) disk
    try:
        template = grading_template(lab, root, work)
        spec = lab_spec(template / "release" / lab / f"{lab}.ipynb", lab)
        grading_jobs = [
            GradingJob(
                sub,
                lab,
                template,
                spec,
                work / "submissions",
                timeout,
                seeds.get(sub.student, new_seed()),
                root,
                sandbox,
                out / manual.CLASS_COURSE / "autograded" / sub.student / lab
                if spec.manual
                else None,
            )
            for sub in todo
        ]
        (out / "feedback").mkdir(exist_ok=True)
        copy_mathjax(out / "feedback")
        try:
            with Executor(jobs=jobs, scheduler=scheduler) as executor:
                keys = [job.submission.student for job in grading_jobs]
                for student, grade in executor.map_unordered(grade_one, grading_jobs, keys=keys):
                    page = out / "feedback" / f"{safe_name(student)}.html"
                    page.write_text(feedback_page(grade, spec))
                    grade.feedback_html = None
                    journal.record(student, dataclasses.asdict(grade))
                    if on_done:
                        on_done(grade)
        except (ExecutorError, TaskError) as error:
            raise PipelineError(
                f"{error}; the rows finished so far are kept: run the same command to resume"
            ) from None
        rows = journal.rows()
        subs = [s for s in subs if s.student in rows]  # all, unless `only` began a new folder
        grades = [StudentGrade(**rows[s.student]) for s in subs]
        if spec.manual:
            manual.update_class_gradebook(out / manual.CLASS_COURSE, template, spec, grades)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    write_results(grades, spec, out)
    from course_lib.grading.similarity import similarity_report

    similarity_report(lab, subs, root, out / "similarity.csv")
    return grades


TEMPLATES = Path("course_output") / "templates"  # under the repository: git-ignored


def grading_template(lab: str, root: Path, work: Path) -> Path:
    """A copy in ``work`` of the lab's nbgrader course folder after ``generate_assignment``
    (``source/``, ``release/``, the gradebook with the lab's cells): what each submission's
    private course folder starts from.

    ``generate_assignment`` costs 5 s of CPU, the same for every run on the same solution: its
    result is kept in ``course_output/templates/LAB-DIGEST/``, the digest covering the solution's
    folder, ``nbgrader_config.py`` and nbgrader's version. Where that folder cannot be written
    (a read-only checkout), each run builds its own.
    """
    import hashlib

    import nbgrader

    digest = hashlib.sha256(nbgrader.__version__.encode())
    digest.update((root / "nbgrader_config.py").read_bytes())
    source = root / "solutions" / lab
    for path in sorted(p for p in source.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(source)).encode() + b"\0" + path.read_bytes())
    cached = root / TEMPLATES / f"{lab}-{digest.hexdigest()[:16]}"
    if not cached.is_dir():
        built = _new_course_dir(lab, root, work)
        log = built / "release.log"
        if _run_nbgrader(["generate_assignment", lab, "--force"], built, 600, log) != 0:
            raise PipelineError(f"nbgrader generate_assignment failed for {lab}:\n{_tail(log)}")
        log.unlink()
        staging = None
        try:
            cached.parent.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=f".{lab}-", dir=cached.parent))
            shutil.copytree(built, staging, dirs_exist_ok=True)
            os.rename(staging, cached)  # atomic: a concurrent run's copy, if first, is kept
        except OSError:
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
            if not cached.is_dir():
                return built
    return Path(
        shutil.copytree(
            cached, Path(tempfile.mkdtemp(prefix=f"{lab}-", dir=work)), dirs_exist_ok=True
        )
    )


def lab_fingerprint(lab: str, root: Path) -> str:
    """A digest of what grades ``lab``: its source notebook, public checks and graders.

    A journal of another fingerprint is not resumed: a grader fixed since then regrades all.
    """
    import hashlib

    h = hashlib.sha256()
    for path in (
        root / "solutions" / lab / f"{lab}.ipynb",
        root / "course_lib" / "grading" / f"{lab}.py",
        root / "graders" / f"{lab}.py",
    ):
        h.update(path.read_bytes() if path.is_file() else b"-")
    return h.hexdigest()[:16]


def _config_timeout(root: Path) -> int:
    match = re.search(r"c\.Execute\.timeout\s*=\s*(\d+)", (root / "nbgrader_config.py").read_text())
    return int(match.group(1)) if match else 30


# ----------------------------------------------------------------------------------------------
# Output


def write_results(grades: list[StudentGrade], spec: LabSpec, out: Path) -> None:
    """``grades.csv`` (a row per student), ``checks.csv`` (a row per check) and the feedback."""
    out.mkdir(parents=True, exist_ok=True)
    feedback = out / "feedback"
    feedback.mkdir(exist_ok=True)
    columns = ["student", *spec.grade_cells, "total", "max", "status", "seed", "notes"]
    write_csv(
        out / "grades.csv",
        columns,
        [
            [
                g.student,
                *("" if c in spec.manual else f"{g.points[c]:g}" for c in spec.grade_cells),
                f"{g.total:g}",
                f"{g.max_points:g}",
                g.status,
                "" if g.seed is None else g.seed,
                "; ".join(g.notes),
            ]
            for g in grades
        ],
    )
    write_csv(
        out / "checks.csv",
        ["student", "cell", "function", "part", "check", "points", "max", "message"],
        [
            [
                g.student,
                r["cell"],
                r["grader"],
                r["part"],
                c["name"],
                f"{c['points']:g}",
                f"{c['max']:g}",
                c["message"],
            ]  # fmt: skip
            for g in grades
            for r in g.checks
            for c in r.get("checks", [])
        ],
    )
    for g in grades:  # rows resumed from the journal already have their page
        page = feedback / f"{safe_name(g.student)}.html"
        if g.feedback_html is not None or not page.is_file():
            page.write_text(feedback_page(g, spec))


def feedback_page(grade: StudentGrade, spec: LabSpec) -> str:
    """nbgrader's feedback page with a status banner, or a summary page when there is none.

    The banner lists every check that failed, hidden ones included (by name and message; the
    hidden checks' code is never shown).
    """
    rows = "".join(
        f"<tr><td>{html.escape(c)}</td>"
        f"<td>{'graded by a person' if c in spec.manual else f'{grade.points[c]:g}'}</td>"
        f"<td>{spec.grade_cells[c]:g}</td></tr>"
        for c in spec.grade_cells
    )
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in grade.notes)
    failed = "".join(
        f"<li><b>{html.escape(r['grader'])}</b>{' (hidden)' if r['part'] == 'hidden' else ''}: "
        f"{html.escape(c['name'])} &mdash; {html.escape(c['message'] or 'failed')}</li>"
        for r in grade.checks
        for c in r.get("checks", [])
        if c["points"] < c["max"]
    )
    banner = (
        f'<div style="font-family:sans-serif;border:1px solid #888;padding:8px;margin:8px">'
        f"<h2>{html.escape(spec.lab)}: {html.escape(grade.student)}</h2>"
        f"<p>Score: <b>{grade.total:g} / {grade.max_points:g}</b> &mdash; status: "
        f"<b>{html.escape(grade.status)}</b></p>"
        f"<table border=1 cellpadding=4><tr><th>check</th><th>points</th><th>max</th></tr>{rows}"
        f"</table>{'<ul>' + notes + '</ul>' if notes else ''}"
        f"{'<p>Checks that failed:</p><ul>' + failed + '</ul>' if failed else ''}</div>"
    )
    page = grade.feedback_html or ""
    start = page.find("<body")
    end = page.find(">", start) if start >= 0 else -1
    if end >= 0:  # linear in the page's size, whatever a submission displayed
        return _offline_maths(page[: end + 1] + banner + page[end + 1 :])
    return f"<!DOCTYPE html><html><head><meta charset='utf-8'></head><body>{banner}</body></html>"


MATHJAX_COPY = "mathjax.js"  # beside the feedback pages: one copy for the whole class


def _offline_maths(page: str) -> str:
    """nbgrader's page loads MathJax from a CDN: point it at the copy beside the pages."""
    from course_lib.site.mathjax import MathJaxError, offline_mathjax

    try:
        return offline_mathjax(page, src=MATHJAX_COPY)
    except MathJaxError:  # no MathJax on the page (or not installed): leave it as it is
        return page


def copy_mathjax(feedback: Path) -> None:
    """Put the bundled MathJax beside the feedback pages (they load it from there, offline)."""
    from course_lib.site.mathjax import MathJaxError, mathjax_path

    try:
        shutil.copy(mathjax_path(), feedback / MATHJAX_COPY)
    except MathJaxError:
        pass


def safe_name(name: str) -> str:
    """A file name for a student id: letters (any script), digits, ``.``, ``@``, ``-``; else ``_``."""
    return re.sub(r"[^\w.@-]", "_", name) or "_"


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
    manual: bool = False  # a written answer: a person grades it


def validate(notebook: Path, timeout: int = 600) -> list[CellScore]:
    """Execute ``notebook`` as saved on disk (in its folder, as nbgrader would); score its cells.

    In the instructor edition the hidden tests of a source notebook run too (``graders`` is put
    on the kernel's path); in the student edition only the public checks exist.
    """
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
    root = Path(__file__).resolve().parents[2]
    kernel_env = {"NBGRADER_EXECUTION": "validate"}  # inherited by the kernel: progress bars off
    if is_instructor_edition(root):
        kernel_env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p
        )
    previous = {k: os.environ.get(k) for k in kernel_env}
    os.environ.update(kernel_env)
    try:
        client.execute()
    except DeadKernelError:
        message = "the kernel died"
    except CellExecutionError as error:
        message = str(error).splitlines()[0]
    finally:
        for key, value in previous.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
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
        if is_written_answer(cell.metadata.nbgrader):  # a person grades it, not validate
            scores.append(CellScore(gid, 0.0, float(max_points), manual=True))
            continue
        scores.append(
            CellScore(
                gid, float(points or 0.0), float(max_points), message or "; ".join(errors), checks
            )
        )
    return scores


def format_scores(scores: list[CellScore], notebook: Path | None = None) -> str:
    """The table ``course validate`` prints (``notebook``: the file graded, named first)."""
    width = max(len(s.grade_id) for s in scores)
    lines = []
    if notebook is not None:
        lines.append(
            f"graded {Path(notebook).resolve()} as saved on disk "
            "(save the notebook first to grade your latest changes)"
        )
    for s in scores:
        if s.manual:
            lines.append(
                f"{s.grade_id:<{width}}  - / {s.max_points:g}  (written: graded by a person)"
            )
            continue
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
