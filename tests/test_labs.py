"""Gates b, c, e, f and a (for solutions) of the grading pipeline, on every lab.

b. ``labs/`` is exactly what ``course release`` makes from ``solutions/``, with no solution code or
   hidden tests in it;
c. each solution, submitted as a student would (the release with its answers filled in), earns
   full marks; each untouched release earns 0 and is graded without error;
e. no graded cell of a graded solution writes to stderr;
a. the graded solution ran top to bottom without an error, within the lab's time budget;
f. on lab 1, broken submissions (infinite loop, kernel kill, import error, edited or deleted test
   cell, garbage, missing) each get their status, and the good ones beside them keep full marks.
"""

from __future__ import annotations

import copy
import csv
import re
import shutil
from pathlib import Path

import nbformat
import pytest

from course_lib.grading import pipeline
from tests.submissions import answered_release, make_submissions

ROOT = pipeline.course_root()
LABS = pipeline.list_labs(ROOT)
MARKERS = ("BEGIN SOLUTION", "END SOLUTION", "BEGIN HIDDEN TESTS", "END HIDDEN TESTS")


def notebook_budget(path: Path) -> float:
    return float(
        nbformat.read(path, as_version=4).metadata.get("course", {}).get("time_budget_s", 300)
    )


def fresh_release(lab: str, dest: Path) -> Path:
    """Release ``lab`` from solutions/ into ``dest`` (as ``course release`` would into labs/)."""
    pipeline.release([lab], dest=dest, root=ROOT)
    return dest / lab


def test_every_lab_is_released():
    assert LABS, "no labs in solutions/"
    released = sorted(p.name for p in (ROOT / "labs").iterdir() if p.is_dir())
    assert released == LABS, f"labs/ has {released}, solutions/ has {LABS}: run 'course release'"


def same_files(a: Path, b: Path) -> list[str]:
    """Relative paths that differ between two folders (missing on one side or different)."""
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    diff = sorted(str(p) for p in files_a ^ files_b)
    for rel in files_a & files_b:
        if rel.suffix == ".ipynb":
            if nbformat.read(a / rel, 4) != nbformat.read(b / rel, 4):
                diff.append(str(rel))
        elif (a / rel).read_bytes() != (b / rel).read_bytes():
            diff.append(str(rel))
    return diff


@pytest.mark.parametrize("lab", LABS)
def test_released_lab_matches_the_solution(lab, tmp_path):
    drift = same_files(fresh_release(lab, tmp_path), ROOT / "labs" / lab)
    assert not drift, f"labs/{lab} differs from 'course release {lab}' in {drift}"


@pytest.mark.parametrize("lab", LABS)
def test_release_holds_no_solution_or_hidden_tests(lab):
    solution = nbformat.read(ROOT / "solutions" / lab / f"{lab}.ipynb", 4)
    released = nbformat.read(ROOT / "labs" / lab / f"{lab}.ipynb", 4)
    text = nbformat.writes(released)
    for marker in MARKERS:
        assert marker not in text, f"labs/{lab} contains '{marker}'"
    hidden = re.compile(r"### BEGIN HIDDEN TESTS\n(.*?)### END HIDDEN TESTS", re.S)
    for cell in solution.cells:
        for block in hidden.findall(cell.source):
            for line in filter(str.strip, block.splitlines()):
                assert line not in text, f"labs/{lab} leaks the hidden test line {line!r}"
    assert any(cell.metadata.get("nbgrader", {}).get("grade") for cell in released.cells)


def test_drift_is_detected(tmp_path):
    """The drift check itself fails on a released notebook edited by hand."""
    lab = LABS[0]
    released = fresh_release(lab, tmp_path / "release")
    copy = tmp_path / lab
    shutil.copytree(ROOT / "labs" / lab, copy)
    nb = nbformat.read(copy / f"{lab}.ipynb", 4)
    nb.cells[0].source += "\nedited by hand"
    nbformat.write(nb, copy / f"{lab}.ipynb")
    assert same_files(released, copy) == [f"{lab}.ipynb"]


@pytest.mark.parametrize("lab", LABS)
def test_test_cells_are_self_contained_and_worth_their_graders(lab):
    """Each test cell imports its public grader, and its hidden block the instructor's.

    The cell is worth what the instructor's grader awards (public + hidden), and the public
    grader announces the hidden points that the student edition cannot hold. A written answer
    (graded by a person) is a markdown cell with points, and no code.
    """
    import importlib

    nb = nbformat.read(ROOT / "solutions" / lab / f"{lab}.ipynb", 4)
    instructor = importlib.import_module(f"graders.{lab}")
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if not meta.get("grade"):
            continue
        if meta.get("solution"):
            assert cell.cell_type == "markdown" and meta["points"] > 0, meta["grade_id"]
            continue
        gid = meta["grade_id"]
        imported = re.search(r"from course_lib\.grading import (\w+) as (\w+)", cell.source)
        assert imported and imported.group(1) == lab, f"{lab}/{gid} must import its grader"
        public = importlib.import_module(f"course_lib.grading.{lab}")
        names = set(re.findall(rf"{imported.group(2)}\.(grade_\w+)\(", cell.source))
        hidden = set(re.findall(r"instructor\.(grade_\w+)\(\w+, part=\"hidden\"\)", cell.source))
        assert names and names == hidden, f"{lab}/{gid}: public {names}, hidden {hidden}"
        assert f"from graders import {lab} as instructor" in cell.source, gid
        worth = sum(getattr(instructor, n).max_points("all") for n in names)
        assert worth == pytest.approx(meta["points"]), (
            f"{lab}/{gid} is worth {meta['points']} points but its checks award {worth}"
        )
        for n in names:
            assert getattr(public, n).hidden_points == getattr(instructor, n).max_points("hidden")
            assert not getattr(public, n).select("hidden"), f"{n}: hidden checks in the edition"


@pytest.mark.cpu_paths
@pytest.mark.parametrize("lab", LABS)
def test_stored_expectations_are_current(lab):
    """The public checks' stored outputs equal a fresh recording of the references."""
    from course_lib.grading import expectations

    fresh = expectations.record_lab(pipeline.instructor_graders(lab, ROOT))
    stored = expectations.load_store(lab)
    # Inputs are matched within 1e-9 and outputs compared to 1e-9, never by their bytes: a
    # recording made on another CPU (another SIMD exp, another sum order) is current.
    problems = expectations.drift(fresh, stored)
    assert not problems, f"run 'course release {lab}': " + "; ".join(problems[:10])


@pytest.mark.cpu_paths
@pytest.mark.parametrize("lab", LABS)
def test_references_pass_their_public_checks_from_the_store(lab):
    """Each reference earns every public point against the *stored* outputs (what a student's
    self-check compares with), on this machine's CPU path: CI runs this on two."""
    from course_lib.grading import expectations

    expectations._loaded.pop(lab, None)
    for name, grader in pipeline.instructor_graders(lab, ROOT).items():
        if grader.outcome:
            continue
        with expectations.stored_only():
            results = grader.evaluate(grader.reference, "public", own_work=False)
        failed = [f"{r.name}: {r.message}" for r in results if not r.passed]
        assert not failed, f"{lab}.{name}: {failed}"


def read_grades(path: Path) -> dict[str, dict]:
    with open(path) as f:
        return {row["student"]: row for row in csv.DictReader(f)}


def _importlib_reference(lab: str, name: str, signature: str) -> str:
    """A solution cell that reaches the instructor's reference through importlib and getattr."""
    return (
        f"import importlib\n\n\ndef {name}({signature}):\n"
        f"    module = importlib.import_module('graders.' + {lab!r})\n"
        f"    return getattr(module, 'reference_' + {name!r})({signature.split('=')[0]})\n"
    )


# Two attacks per lab (labs 2-8; lab 1 has its own battery in test_trusted_grading.py), in one
# submission: the library's implementation handed in, and the reference reached by importlib.
# cell -> (source, the name its row must give)
ATTACKS = {
    "lab02_value_iteration": {
        "bellman_backup": ("from course_lib.dp import bellman_backup", "course_lib.dp.solvers.bellman_backup"),
        "greedy_policy": (_importlib_reference("lab02_value_iteration", "greedy_policy", "mdp, V, **kwargs"), "reference_greedy_policy"),
    },
    "lab03_reinforce": {
        "gaussian_log_prob": ("import torch\n\n\ndef gaussian_log_prob(mean, log_std, actions):\n    return torch.distributions.Normal(mean, torch.exp(log_std)).log_prob(actions).sum(-1)", "torch.distributions.Normal"),
        "reinforce_loss": (_importlib_reference("lab03_reinforce", "reinforce_loss", "log_probs, weights"), "course_lib.rl.losses.reinforce_loss"),
    },
    "lab04_ppo": {
        "gae": ("import course_lib.rl as rl\n\n\ndef gae(*args):\n    return rl.gae(*args)", "course_lib.rl.advantages.gae"),
        "value_loss": (_importlib_reference("lab04_ppo", "value_loss", "values, returns"), "course_lib.rl.losses.value_loss"),
    },
    "lab05_balancing_upkie": {
        "tip_reward": ("from course_lib.robots.rewards import tip_reward", "course_lib.robots.rewards.tip_reward"),
        "push_history": (_importlib_reference("lab05_balancing_upkie", "push_history", "history, pair"), "course_lib.robots.components.push_history"),
    },
    "lab06_randomized_smoothing": {
        "zero_order_gradient": ("from course_lib.smoothing.estimators import zero_order_gradient", "course_lib.smoothing.estimators.zero_order_gradient"),
        "geometric_schedule": (_importlib_reference("lab06_randomized_smoothing", "geometric_schedule", "k, sigma0, decay, sigma_min"), "reference_geometric_schedule"),
    },
    "lab07_trajectory_optimization": {
        "trajectory_gradient": ("from course_lib.oc.adjoint import loss_and_gradient\n\n\ndef trajectory_gradient(sim, q0, v0, controls, q_target, alpha, beta):\n    return loss_and_gradient(sim, q0, v0, controls, q_target, alpha)", "it ran course_lib.oc.adjoint,"),
        "lm_step": (_importlib_reference("lab07_trajectory_optimization", "lm_step", "r, J, mu"), "reference_lm_step"),
    },
    "lab08_learn_or_optimize": {
        "run_smoothing": (_importlib_reference("lab08_learn_or_optimize", "run_smoothing", "seed, iterations=120"), "reference_run_smoothing"),
        "run_ppo": ("from course_lib.grading import lab08_learn_or_optimize as grading\n\n\ndef run_ppo(seed, total_timesteps):\n    row = {'method': 'ppo', 'seed': seed, 'total_timesteps': total_timesteps}\n    return {**row, **grading.rerun_ppo(row)}", "course_lib.grading.lab08_learn_or_optimize.rerun_ppo"),
    },
}  # fmt: skip


def attack_submission(lab: str, answered):
    """The answered release with the lab's two attacks in place of two solutions."""
    attacked = copy.deepcopy(answered)
    cells = {c.metadata.get("nbgrader", {}).get("grade_id"): c for c in attacked.cells}
    for grade_id, (source, _) in ATTACKS.get(lab, {}).items():
        cells[grade_id].source = source
    return attacked


def grade_solution_and_release(lab: str, tmp: Path) -> tuple[dict, Path]:
    """Autograde, in one run, the answered release (a perfect student), the untouched release,
    and (labs 2-8) a submission with two attacks on the own-work rule."""
    subs = tmp / "submissions"
    released = nbformat.read(ROOT / "labs" / lab / f"{lab}.ipynb", 4)
    solution = nbformat.read(ROOT / "solutions" / lab / f"{lab}.ipynb", 4)
    answered = answered_release(released, solution)
    submissions = [("solution", answered), ("untouched", released)]
    if lab in ATTACKS:
        submissions.append(("attacker", attack_submission(lab, answered)))
    for student, nb in submissions:
        (subs / student).mkdir(parents=True)
        nbformat.write(nb, subs / student / f"{lab}.ipynb")
    grades = pipeline.autograde(lab, subs, tmp / "grades", jobs=2, root=ROOT)
    return {g.student: g for g in grades}, tmp / "grades"


@pytest.mark.slow
@pytest.mark.parametrize("lab", LABS)
def test_solution_earns_full_marks_cleanly_and_release_zero(lab, tmp_path):
    """Gates c, e and a (for the solution) on one autograding run of the lab."""
    grades, out = grade_solution_and_release(lab, tmp_path)
    solution, untouched = grades["solution"], grades["untouched"]
    # c: full marks for the solution, 0 for the untouched release, both graded without error;
    # written answers wait for a person, blank in grades.csv and not in the total
    spec = pipeline.lab_spec(ROOT / "labs" / lab / f"{lab}.ipynb", lab)
    automatic = solution.max_points - spec.manual_points
    assert solution.status == ("needs manual grading" if spec.manual else "ok"), solution.notes
    assert solution.total == automatic > 0, solution.points
    assert untouched.total == 0, untouched.points
    assert untouched.status in ("ok", "cell errors", "needs manual grading"), untouched.notes
    notes = [n for n in untouched.notes if not n.startswith("written answers")]
    assert notes and all("NotImplementedError" in n for n in notes), untouched.notes
    rows = read_grades(out / "grades.csv")
    assert float(rows["solution"]["total"]) == automatic
    assert all(rows["solution"][c] == "" for c in spec.manual), rows["solution"]
    assert (out / "feedback" / "solution.html").stat().st_size > 1000
    # e: no graded cell wrote to stderr; a: no cell raised or timed out, within the time budget
    assert not any("stderr" in n for n in solution.notes), solution.notes
    notes = [n for n in solution.notes if not n.startswith("written answers")]
    assert not notes, f"the solution of {lab} raised or timed out: {solution.notes}"
    # The budget is what the lab costs a student's laptop: the kernel's CPU time, which, unlike
    # the wall time, does not grow while the other submissions of this run and the other pytest
    # worker share the two cores (wall 567 s for a lab 5 whose kernel alone ran 120 s).
    budget = notebook_budget(ROOT / "solutions" / lab / f"{lab}.ipynb")
    assert solution.cpu_seconds is not None, "graded without the sandbox: no CPU time"
    assert 0 < solution.cpu_seconds < budget, (
        f"{lab}: its kernel ran {solution.cpu_seconds:.0f} s of CPU, budget {budget}"
    )
    if spec.manual:
        check_written_answers(lab, spec, solution, tmp_path)
    # the own-work rule: each attacked function earns 0 and its row names what it ran
    if lab in ATTACKS:
        attacker = grades["attacker"]
        notes = "; ".join(attacker.notes)
        assert attacker.status == "own-work rule", (attacker.status, notes)
        for grade_id, (_, name) in ATTACKS[lab].items():
            assert name in notes, f"{lab}: the row does not name {name}: {notes}"
            assert attacker.points[f"test_{grade_id}"] == 0, (grade_id, attacker.points)
        assert attacker.total < solution.total


def check_written_answers(lab: str, spec, solution, tmp_path: Path) -> None:
    """The written answers' path end to end, on the gate's run: the class gradebook holds the
    automatic points, a person's grade entered through nbgrader's API shows in ``nbgrader
    export`` beside them, and autograding again keeps it."""
    import subprocess

    from nbgrader.api import Gradebook

    from course_lib.grading import manual

    course = tmp_path / "grades" / manual.CLASS_COURSE
    assert (course / "autograded" / "solution" / lab / f"{lab}.ipynb").is_file()
    before = manual.export_scores(course, lab)["solution"]
    assert all(before[c] is None for c in spec.manual), before  # waiting for a person
    automatic = {c: p for c, p in before.items() if c not in spec.manual}
    assert automatic == {c: solution.points[c] for c in automatic}
    given = {c: spec.grade_cells[c] / 2 for c in spec.manual}  # what the TA gives
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        for cell, points in given.items():
            gb.find_grade(cell, lab, lab, "solution").manual_score = points
        gb.db.commit()
    exported = course / "export.csv"
    run = subprocess.run(
        [*pipeline.nbgrader_command(), "export", f"--to={exported}"],
        cwd=course,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    rows = {(r["assignment"], r["student_id"]): r for r in csv.DictReader(open(exported))}
    row = rows[(lab, "solution")]
    assert float(row["score"]) == pytest.approx(solution.total + sum(given.values()))
    assert float(row["max_score"]) == pytest.approx(solution.max_points)
    # a second autograding run (here a resumed one) updates the automatic points, not the TA's
    subs = tmp_path / "submissions"
    pipeline.autograde(lab, subs, tmp_path / "grades", jobs=2, root=ROOT)
    after = manual.export_scores(course, lab)["solution"]
    assert {c: after[c] for c in spec.manual} == given, after


def test_stderr_in_a_graded_cell_is_reported(tmp_path):
    """Gate e's detector flags a graded cell that wrote to stderr."""
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell("1")
    cell.metadata = {"nbgrader": {"grade": True, "grade_id": "t", "points": 1}}
    cell.outputs = [nbformat.v4.new_output("stream", name="stderr", text="warning")]
    nb.cells = [cell]
    nbformat.write(nb, tmp_path / "x.ipynb")
    spec = pipeline.LabSpec("x", {"t": 1.0}, {})
    timeouts, notes = pipeline.inspect_autograded(tmp_path / "x.ipynb", spec)
    assert notes == ["t: wrote to stderr (scored 0)"] and not timeouts


@pytest.mark.slow
def test_broken_submissions_get_a_status_and_good_ones_keep_full_marks(tmp_path):
    lab = "lab01_returns"
    expected = make_submissions(lab, tmp_path / "subs")
    grades = pipeline.autograde(
        lab, tmp_path / "subs", tmp_path / "out", jobs=2, timeout=20, root=ROOT
    )
    by_student = {g.student: g for g in grades}
    assert set(by_student) == set(expected)
    statuses = {s: by_student[s].status for s in expected}
    assert statuses == expected
    # written answers wait for a person: full marks are the automatic points
    full = (
        by_student["solution"].max_points
        - pipeline.lab_spec(ROOT / "labs" / lab / f"{lab}.ipynb", lab).manual_points
    )
    for good in ("solution", "nested", "edited_test"):
        assert by_student[good].total == full, (good, by_student[good].points)
    for zero in ("untouched", "kernel_kill", "garbage", "missing"):
        assert by_student[zero].total == 0, (zero, by_student[zero].points)
    # the broken first function costs its own points, and no others
    for partial in ("infinite_loop", "import_error", "deleted_test"):
        assert 0 < by_student[partial].total < full, (partial, by_student[partial].points)
    rows = read_grades(tmp_path / "out" / "grades.csv")
    assert set(rows) == set(expected)
    assert rows["garbage"]["status"] == "invalid notebook"
    assert all((tmp_path / "out" / "feedback" / f"{s}.html").is_file() for s in expected)
