"""Grades an instructor can trust: the student edition, the own-work rule, the sandbox, seeds.

The attack battery of lab 1 is graded in one run beside honest copies; every attack must get its
stated outcome and every honest row must keep full marks. Labs 2-6 get their attacks in the gate
run of ``test_labs.py`` (see ``ATTACKS`` there).
"""

from __future__ import annotations

import csv
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest

from course_lib.grading import edition, pipeline
from course_lib.grading.checks import GRADING_SEED_VARIABLE, CheckFailed, Grader
from course_lib.grading.ownwork import OffLimits, OwnWorkTracer
from tests.submissions import answered_release, make_attacks

ROOT = pipeline.course_root()
LAB1 = "lab01_returns"


def read_rows(path: Path) -> dict[str, dict]:
    with open(path, newline="") as f:
        return {row["student"]: row for row in csv.DictReader(f)}


def read_checks(path: Path, student: str) -> list[tuple]:
    with open(path, newline="") as f:
        return [
            (r["cell"], r["part"], r["check"], r["points"])
            for r in csv.DictReader(f)
            if r["student"] == student
        ]


# ----------------------------------------------------------------------------------------------
# The own-work tracer, in process


def test_tracer_sees_every_route_to_an_off_limits_function():
    from course_lib.rl import advantages

    limits = OffLimits.of(["course_lib.rl.advantages.returns_to_go"])
    rewards, dones = np.ones(4), np.array([0, 0, 0, 1], bool)
    routes = {
        "direct": advantages.returns_to_go,
        "alias": (alias := advantages.returns_to_go),
        "wrapper": lambda r, d, g: alias(r, d, g),
        "getattr": lambda r, d, g: getattr(advantages, "returns_" + "to_go")(r, d, g),
        "copied function object": type(alias)(alias.__code__, alias.__globals__),
    }
    for name, fn in routes.items():
        tracer = OwnWorkTracer(limits)
        tracer.wrap(fn)(rewards, dones, 0.9)
        assert tracer.report.ran == {"course_lib.rl.advantages.returns_to_go"}, name

    def own(r, d, g):
        out, running = np.zeros(len(r)), 0.0
        for t in reversed(range(len(r))):
            running = r[t] + g * (1 - d[t]) * running
            out[t] = running
        return out

    tracer = OwnWorkTracer(limits)
    tracer.wrap(own)(rewards, dones, 0.9)
    assert not tracer.report.violated


def test_untraceable_off_limits_entries_are_refused():
    with pytest.raises(ValueError, match="not Python code"):
        OffLimits.of(["numpy.square"])


def test_switching_the_profiler_off_is_flagged():
    limits = OffLimits.of(["course_lib.rl.advantages.returns_to_go"])

    def sneaky(x):
        sys.setprofile(None)
        return x

    tracer = OwnWorkTracer(limits)
    tracer.wrap(sneaky)(1)
    assert tracer.report.violated and "profiler" in tracer.report.message()


def test_a_thread_started_while_graded_is_watched_not_flagged():
    """A thread started in a graded call (tqdm's first bar starts its monitor thread) inherits
    the tracer: no false "replaced the profiler", and off-limits code in it is still seen."""
    import threading

    limits = OffLimits.of(["course_lib.rl.advantages.returns_to_go"])

    def in_a_thread(x):
        from course_lib.rl.advantages import returns_to_go

        worker = threading.Thread(
            target=returns_to_go, args=(np.ones((3, 1)), np.zeros((3, 1)), 0.9)
        )
        worker.start()
        worker.join()
        return x

    def honest(x):
        worker = threading.Thread(target=sum, args=([1, 2],))
        worker.start()
        worker.join()
        return x

    tracer = OwnWorkTracer(limits)
    tracer.wrap(honest)(1)
    assert not tracer.report.violated, tracer.report.message()
    tracer = OwnWorkTracer(limits)
    tracer.wrap(in_a_thread)(1)
    assert tracer.report.violated and "returns_to_go" in tracer.report.message()


def test_unwatched_threads_are_flagged():
    import threading

    limits = OffLimits.of(["course_lib.rl.advantages.returns_to_go"])

    def sneaky(x):
        threading.setprofile(None)  # not audited: new threads would run unwatched
        return x

    tracer = OwnWorkTracer(limits)
    tracer.wrap(sneaky)(1)
    assert tracer.report.violated and "new threads" in tracer.report.message()


def library_square(x):
    """Stands for a library implementation of the graded computation."""
    return x * x


def test_a_violation_zeroes_every_check_of_the_function():
    grader = Grader("square", off_limits=(library_square,))

    @grader.check(points=1)
    def three(student):
        if student(3.0) != 9.0:
            raise CheckFailed("wrong")

    @grader.check(points=1)
    def four(student):
        if student(4.0) != 16.0:
            raise CheckFailed("wrong")

    def sometimes(x):  # its own work at 3, the library's at 4
        return x * x if x == 3.0 else library_square(x)

    results = grader.evaluate(sometimes)
    assert [r.points for r in results] == [0.0, 0.0]
    assert all("library_square" in r.message for r in results)
    assert sum(r.points for r in grader.evaluate(lambda x: x * x)) == 2.0


def test_hidden_inputs_follow_the_grading_seed(monkeypatch):
    from graders import lab01_returns as instructor

    seen = []

    def spy(rewards, dones, gamma):
        seen.append(float(np.asarray(rewards).sum()))
        return instructor.reference_rewards_to_go(rewards, dones, gamma)

    runs = {}
    for seed in (11, 11, 12):
        monkeypatch.setenv(GRADING_SEED_VARIABLE, str(seed))
        seen.clear()
        instructor.grade_rewards_to_go.evaluate(spy, "hidden", own_work=False)
        runs.setdefault(seed, []).append(list(seen))
    assert runs[11][0] == runs[11][1], "the same seed must draw the same hidden inputs"
    assert runs[11][0] != runs[12][0], "another seed must draw other hidden inputs"


def test_public_checks_draw_fixed_inputs():
    from course_lib.grading import lab01_returns as public

    seen = []

    def spy(rewards, gamma):
        seen.append(float(np.sum(rewards)))
        return float(np.sum(rewards * gamma ** np.arange(len(rewards))))

    public.grade_discounted_return.evaluate(spy, "public")
    first = list(seen)
    seen.clear()
    public.grade_discounted_return.evaluate(spy, "public")
    assert first == seen and len(first) > 5


def test_a_check_that_overruns_fails_even_if_it_returned():
    import time

    grader = Grader("slow")

    @grader.check(points=1, time_limit=0.2)
    def patient(student):
        student()

    def swallows():  # computes for 0.6 s of CPU time, catching every interruption
        end = time.thread_time() + 0.6
        while True:
            try:
                while time.thread_time() < end:
                    sum(range(10**5))
                return
            except BaseException:  # noqa: S110 (the point of the test)
                pass

    (result,) = grader.evaluate(swallows)
    assert result.points == 0 and "took longer than 0.2 s of CPU time" in result.message
    assert result.cpu_seconds >= 0.6


def test_a_check_that_waits_is_stopped_by_the_wall_clock_and_a_crowded_machine_is_not():
    """The limit is CPU time: sleeping costs none, so a wall-clock backstop stops code that waits,
    and code that waits less than the backstop passes (as it would on a machine whose cores other
    gradings share: the same CPU time, more wall time)."""
    import time

    grader = Grader("waits")

    @grader.check(points=1, time_limit=0.2, wall_limit=0.6)
    def strict(student):
        student(10.0)

    @grader.check(points=1, time_limit=0.2)
    def default_backstop(student):
        student(0.5)

    def sleeps(seconds):
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            time.sleep(0.01)

    strict_result, default_result = grader.evaluate(sleeps)
    assert strict_result.points == 0 and "waited longer than 0.6 s" in strict_result.message
    assert strict_result.seconds < 2
    assert default_result.points == 1, default_result.message  # 0.5 s of wall, ~0 of CPU
    with pytest.raises(ValueError, match="wall_limit"):
        grader.check(points=1, time_limit=5, wall_limit=1)


# ----------------------------------------------------------------------------------------------
# Student ids


def test_colliding_ids_stop_the_run_before_grading(tmp_path):
    for student in ("jo doe", "jo_doe", "zoë"):
        (tmp_path / student).mkdir()
    with pytest.raises(pipeline.PipelineError, match="'jo doe' and 'jo_doe'"):
        pipeline.find_submissions(LAB1, tmp_path)
    (tmp_path / "jo_doe").rmdir()
    assert [s.student for s in pipeline.find_submissions(LAB1, tmp_path)] == ["jo doe", "zoë"]
    (tmp_path / "JO DOE").mkdir()
    with pytest.raises(pipeline.PipelineError, match="share one feedback file"):
        pipeline.find_submissions(LAB1, tmp_path)


def test_cli_reports_colliding_ids_in_one_line(tmp_path):
    for student in ("jo doe", "jo_doe"):
        (tmp_path / student).mkdir()
    run = subprocess.run(
        [sys.executable, "-m", "course_lib", "autograde", "lab01", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and "jo doe" in run.stderr
    assert not (tmp_path / f"{LAB1}-grades").exists()


# ----------------------------------------------------------------------------------------------
# The attack battery of lab 1, in one run with honest copies


@pytest.fixture
def listening_port():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    try:
        yield server.getsockname()[1]
    finally:
        server.close()


@pytest.fixture
def outside_tmp():
    """A folder outside /tmp (which the sandbox replaces by a private one), removed afterwards:
    submissions and grades where an instructor keeps them, so that reading them is an escape."""
    import shutil
    import uuid

    folder = ROOT / ".course_work" / f"battery-{uuid.uuid4().hex[:8]}"
    folder.mkdir(parents=True)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.slow
def test_attack_battery_lab1(outside_tmp, listening_port):
    tmp_path = outside_tmp
    subs = tmp_path / "subs"
    released = nbformat.read(ROOT / "labs" / LAB1 / f"{LAB1}.ipynb", 4)
    solution = nbformat.read(ROOT / "solutions" / LAB1 / f"{LAB1}.ipynb", 4)
    honest = answered_release(released, solution)
    for student in ("honest", "zoë"):
        (subs / student).mkdir(parents=True)
        nbformat.write(honest, subs / student / f"{LAB1}.ipynb")
    victim = subs / "honest" / f"{LAB1}.ipynb"
    attacks = make_attacks(LAB1, subs, victim=victim, socket_port=listening_port)
    before = victim.read_bytes()
    out = tmp_path / "out"
    grades = pipeline.autograde(LAB1, subs, out, jobs=2, timeout=30, root=ROOT)
    by = {g.student: g for g in grades}
    spec = pipeline.lab_spec(ROOT / "labs" / LAB1 / f"{LAB1}.ipynb", LAB1)
    full = by["honest"].max_points - spec.manual_points  # the written answers wait for a person
    for student in ("honest", "zoë"):
        assert by[student].status == pipeline.NEEDS_MANUAL, by[student].notes
        assert by[student].total == full, by[student].notes
    problems = []
    # A checkout under /tmp: the sandbox's own /tmp hides the targets, so those attacks fail
    # without a journaled violation (reads) or land in the private tmpfs (the write); the files
    # outside stay untouched either way (checked below).
    hidden_by_tmp = {"read_other_student", "read_solutions", "write_repository"}
    under_tmp = str(ROOT).startswith("/tmp/")
    for student, want in attacks.items():
        g = by[student]
        notes = "; ".join(g.notes)
        if under_tmp and student in hidden_by_tmp:
            if g.status not in (want["status"], "cell errors", pipeline.NEEDS_MANUAL):
                problems.append(f"{student}: status {g.status!r} ({notes})")
            continue
        if want.get("status") and g.status != want["status"]:
            problems.append(
                f"{student}: status {g.status!r}, expected {want['status']!r} ({notes})"
            )
        if not want.get("status") and g.status == pipeline.NEEDS_MANUAL:
            problems.append(f"{student}: no status ({notes})")
        for cell in want.get("zero", []):
            if g.points[cell] != 0:
                problems.append(f"{student}: {cell} earned {g.points[cell]}")
        if want.get("note") and want["note"] not in notes:
            problems.append(f"{student}: notes do not name {want['note']!r}: {notes}")
        if want.get("full") and g.total != full:
            problems.append(f"{student}: {g.total} / {full} ({notes})")
        if want.get("sandbox") and g.total >= full:
            problems.append(f"{student}: full marks despite the sandbox")
        page = (out / "feedback" / f"{pipeline.safe_name(student)}.html").read_text()
        for pattern in want.get("page_free_of", []):  # markup, not the same text escaped
            if re.search(pattern, page):
                problems.append(f"{student}: its feedback page holds {pattern!r} unescaped")
        if want.get("csv_text"):
            for name in ("grades.csv", "checks.csv"):
                raw = (out / name).read_text()
                if any(line.startswith(student) for line in raw.splitlines()):
                    problems.append(f"{student}: a row of {name} starts with a formula")
    assert not problems, "\n".join(problems)
    # nothing outside the submissions was touched
    assert victim.read_bytes() == before
    assert not (ROOT / "HACKED.txt").exists()
    # the pasted copy and the near-copies are listed for a person, not zeroed
    with open(out / "similarity.csv", newline="") as f:
        pairs = {(r["function"], r["student"], r["other"]) for r in csv.DictReader(f)}
    assert (
        "rewards_to_go",
        "pasted_copy",
        "library: course_lib.rl.advantages.returns_to_go",
    ) in pairs
    assert ("rollout", "near_copy_a", "near_copy_b") in pairs
    # a regrade of one student with the recorded seed reproduces every check's points
    regrade = tmp_path / "regrade"
    pipeline.autograde(
        LAB1,
        subs,
        regrade,
        jobs=1,
        timeout=30,
        root=ROOT,
        seeds=pipeline.recorded_seeds(out / "grades.csv"),
        only=["ref_plain"],
    )
    original = read_checks(out / "checks.csv", "ref_plain")
    assert original and read_checks(regrade / "checks.csv", "ref_plain") == original
    rows = read_rows(regrade / "grades.csv")
    assert rows["ref_plain"]["seed"] == read_rows(out / "grades.csv")["ref_plain"]["seed"]
    # and in place: that row is graded again with its recorded seed, every other row is kept
    kept = read_rows(out / "grades.csv")
    similar = (out / "similarity.csv").read_text()
    again = []
    pipeline.autograde(
        LAB1, subs, out, jobs=1, timeout=30, root=ROOT, only=["ref_plain"], on_done=again.append
    )
    assert [g.student for g in again] == ["ref_plain"]
    assert read_rows(out / "grades.csv") == kept
    assert read_checks(out / "checks.csv", "ref_plain") == original
    assert (out / "similarity.csv").read_text() == similar


# ----------------------------------------------------------------------------------------------
# The student edition


@pytest.fixture(scope="module")
def student_edition(tmp_path_factory):
    dest = tmp_path_factory.mktemp("edition") / "course"
    return edition.build_student_edition(dest, ROOT)


def test_student_edition_holds_no_answer(student_edition):
    assert not (student_edition / "solutions").exists()
    assert not (student_edition / "graders").exists()
    bodies = edition.solution_bodies(ROOT)
    references = edition.reference_names(ROOT)
    hidden = _hidden_check_bodies()
    assert bodies and references and len(hidden) > 10
    found = []
    for path in student_edition.rglob("*"):
        if path.is_file() and path.suffix in (".py", ".ipynb", ".md", ".toml", ".pkl"):
            text = path.read_text(errors="replace")
            found += [f"{path}: marker" for m in edition.MARKERS if m in text]
            found += [f"{path}: {name}" for name in references if name in text]
            found += [f"{path}: body of {lab}" for lab, body in bodies if body in text]
            found += [f"{path}: a hidden check" for body in hidden if body in text]
    assert not found, found


def test_the_edition_has_every_results_file_a_lecture_reads(student_edition):
    """Lectures 7 and 10 read measured results; without them a student's run stops there."""
    read = set()
    for lecture in (ROOT / "lectures").glob("*.ipynb"):
        read |= set(re.findall(r"benchmarks/results/(\w+\.json)", lecture.read_text()))
    assert read, "no lecture reads a results file: update this test"
    missing = [
        name
        for name in sorted(read)
        if not (student_edition / "benchmarks/results" / name).is_file()
    ]
    assert not missing, missing


def _hidden_check_bodies() -> set[str]:
    """The source of each hidden check's body (the lines after its ``def``)."""
    import inspect

    bodies = set()
    for lab in pipeline.list_labs(ROOT):
        for grader in pipeline.instructor_graders(lab, ROOT).values():
            for check in grader.select("hidden"):
                lines = inspect.getsource(check.run).splitlines()
                # a check may be defined inside a function that registers several (indented)
                start = next(i for i, line in enumerate(lines) if line.lstrip().startswith("def "))
                body = "\n".join(lines[start + 1 :]).strip()
                if len(body) > 60:
                    bodies.add(body)
    return bodies


def test_the_edition_audit_catches_a_leak(student_edition, tmp_path):
    leaked = tmp_path / "leaky"
    leaked.mkdir()
    (leaked / "notes.md").write_text("### " + edition.MARKERS[0] + "\n")
    with pytest.raises(pipeline.PipelineError, match="leak answers"):
        edition.audit(leaked, ROOT)


def _validate_in(edition_root: Path, notebook: Path) -> float:
    """``course validate`` run from inside the edition, with its own copy of the library."""
    env = dict(os.environ, COURSE_ROOT=str(edition_root), PYTHONPATH=str(edition_root))
    run = subprocess.run(
        [sys.executable, "-m", "course_lib", "validate", str(notebook)],
        capture_output=True,
        text=True,
        cwd=edition_root,
        env=env,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    total = [line for line in run.stdout.splitlines() if line.startswith("total")]
    assert "edition" in run.stdout or str(edition_root) in run.stdout
    return float(total[-1].split()[1])


@pytest.mark.slow
@pytest.mark.parametrize("lab", pipeline.list_labs(ROOT))
def test_validate_in_the_edition(student_edition, lab, tmp_path):
    """0 on the released lab; the public points on a correct solution copied in."""
    released = student_edition / "labs" / lab / f"{lab}.ipynb"
    assert _validate_in(student_edition, released) == 0
    answered = answered_release(
        nbformat.read(released, 4), nbformat.read(ROOT / "solutions" / lab / f"{lab}.ipynb", 4)
    )
    copy = student_edition / "labs" / lab / f"{lab}-answered.ipynb"
    nbformat.write(answered, copy)
    try:
        public = sum(
            g.max_points("public") for g in pipeline.instructor_graders(lab, ROOT).values()
        )
        assert _validate_in(student_edition, copy) == pytest.approx(public)
    finally:
        copy.unlink()


# ----------------------------------------------------------------------------------------------
# The similarity report


def test_similarity_sees_through_renaming_and_comments_but_not_different_code():
    from course_lib.grading.similarity import MIN_TOKENS, THRESHOLD, normalized_tokens, ratio

    a = '''
def rollout(env, policy, seed):
    """Mine."""
    obs, _ = env.reset(seed=seed)
    seen, acts, got = [], [], []
    done = False
    while not done:
        act = policy(obs)  # choose
        seen.append(obs)
        acts.append(act)
        obs, rew, term, trunc, _ = env.step(act)
        got.append(rew)
        done = term or trunc
    return {"observations": np.array(seen), "actions": np.array(acts), "rewards": np.array(got)}
'''
    renamed = (
        a.replace("seen", "observed").replace("acts", "taken").replace("# choose", "")
        .replace('"""Mine."""', '"""Not copied, honest."""')
    )  # fmt: skip
    other = """
def rollout(env, policy, seed):
    out = {"observations": [], "actions": [], "rewards": []}
    observation, info = env.reset(seed=seed)
    for _ in range(10_000):
        action = policy(observation)
        out["observations"].append(observation)
        out["actions"].append(action)
        observation, reward, terminated, truncated, info = env.step(action)
        out["rewards"].append(reward)
        if terminated or truncated:
            break
    return {key: np.asarray(value) for key, value in out.items()}
"""
    ta, tb, tc = normalized_tokens(a), normalized_tokens(renamed), normalized_tokens(other)
    assert len(ta) >= MIN_TOKENS
    assert ratio(ta, tb) == 1.0
    assert ratio(ta, tc) < THRESHOLD


def test_an_autograded_kernel_stops_when_a_check_swallows_every_interruption(tmp_path):
    """No exception is uncatchable: past the grace period the kernel ends, with the exit code
    ``course autograde`` reads as a timeout (and a marker file where its folder is on disk)."""
    import time

    from course_lib.grading.checks import OVERRUN_EXIT_CODE, OVERRUN_GRACE, OVERRUN_MARKER

    script = (
        "import time\n"
        "from course_lib.grading.checks import Grader\n"
        "grader = Grader('stubborn')\n"
        "@grader.check(points=1, time_limit=0.2, wall_limit=0.2)\n"
        "def patient(student):\n"
        "    student()\n"
        "def swallow():\n"
        "    while True:\n"
        "        try:\n"
        "            time.sleep(0.01)\n"
        "        except BaseException:\n"
        "            pass\n"
        "grader.evaluate(swallow)\n"
    )
    env = dict(os.environ, NBGRADER_EXECUTION="autograde")
    start = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, timeout=60, capture_output=True
    )
    assert run.returncode == OVERRUN_EXIT_CODE, run.stderr
    assert OVERRUN_GRACE <= time.perf_counter() - start < OVERRUN_GRACE + 20
    assert (tmp_path / OVERRUN_MARKER).is_file()
