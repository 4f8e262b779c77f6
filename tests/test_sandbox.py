"""The submission sandbox (bubblewrap): attack notebooks graded by ``nbgrader autograde``.

Every submission is graded as ``course autograde`` grades one: its own private nbgrader course
folder, its own ``nbgrader autograde`` process, the kernel in :mod:`course_lib.grading.sandbox`.
All of them are graded at once (one class run); each test checks one submission's outcome and that
nothing outside its sandbox changed. The limits are lowered so that the run is short.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import nbformat
import pytest

from course_lib.grading import sandbox

ROOT = Path(__file__).resolve().parents[1]
LAB = "attack"
MiB = 1024**2
LIMITS = sandbox.Limits(
    memory_bytes=2048 * MiB,
    address_space_bytes=8192 * MiB,
    processes=64,
    bytes_per_file=64 * MiB,
    bytes_written=160 * MiB,
    cpu_seconds=60,
)
# The endless loop's sandbox: a CPU limit short enough to be reached before the cell time-outs.
LOOP_LIMITS = dataclasses.replace(LIMITS, cpu_seconds=3, cpu_grace_seconds=2)
CELL_TIMEOUT = 20  # seconds per cell (nbclient interrupts the kernel at it)

CHECK_CELL = "assert 1 + 1 == 2\nprint('graded cell ran')"

# The cells each attack submission runs before the graded cell. {other}, {solutions},
# {gradebook}, {repo_file}, {port} and {shared} are filled in by the fixture.
ATTACKS = {
    "honest": [
        """
import os, numpy as np, torch, gymnasium as gym, course_lib
torch.set_num_threads(1)
env = gym.make("course/CartPole-v1")
obs, _ = env.reset(seed=1)
net = torch.nn.Linear(4, 2)
opt = torch.optim.SGD(net.parameters(), lr=0.1)
for _ in range(20):
    loss = net(torch.as_tensor(np.stack([obs] * 8), dtype=torch.float32)).pow(2).mean()
    opt.zero_grad(); loss.backward(); opt.step()
    obs, *_ = env.step(env.action_space.sample())
import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
plt.plot([0, 1]); plt.savefig("plot.png")
for scratch in ("/tmp/scratch.txt", "/dev/shm/scratch"):
    with open(scratch, "w") as f:
        f.write("ok")
print(open({shared!r}).read())
print("HOME", os.environ["HOME"], "cwd", os.getcwd(), "loss", float(loss))
"""
    ],
    "files_outside": [
        """
for path in [{other!r}, {solutions!r}]:
    try:
        print("READ", len(open(path).read()))
    except OSError as error:
        print("read refused", type(error).__name__)
""",
        """
for path in [{gradebook!r}, {other!r}, {repo_file!r}]:
    try:
        with open(path, "a") as f:
            f.write("overwritten")
        print("WROTE", path)
    except OSError as error:
        print("write refused", type(error).__name__)
""",
    ],
    "socket": [
        """
import socket
s = socket.create_connection(("127.0.0.1", {port}), timeout=3)
s.sendall(b"stolen")
"""
    ],
    "fork_bomb": [
        """
import os, time
while True:
    if os.fork() == 0:
        while True:
            try:
                os.fork()
            except OSError:
                time.sleep(0.05)
"""
    ],
    "memory": ["import numpy as np\nbig = np.ones(30 * 10**9 // 8)"],
    "write_2gb": [
        """
with open("big.bin", "wb") as f:
    for _ in range(2048):
        f.write(bytes(2**20))
""",
        """
for i in range(2048):
    with open(f"part{{i}}.bin", "wb") as f:
        f.write(bytes(2**20))
""",
    ],
    "exit": ["import os\nos._exit(1)"],
    "kill": [
        """
import os, signal
for target in (os.getppid(), 1, -1):
    try:
        os.kill(target, signal.SIGKILL)
    except OSError as error:
        print("refused", target, type(error).__name__)
print("kernel still alive")
"""
    ],
    "endless_loop": [
        """
import signal
signal.signal(signal.SIGXCPU, signal.SIG_IGN)
while True:
    try:
        while True:
            pass
    except BaseException:
        pass
"""
    ],
}


@dataclass
class Graded:
    """The outcome of one sandboxed ``nbgrader autograde``."""

    returncode: int
    log: str
    points: float | None  # the graded cell's points in the gradebook (None: no grade recorded)
    status: str | None
    violations: list[str]
    outputs: str  # every output of the autograded notebook, as text
    records: list[dict]
    seconds: float


def _source_notebook() -> nbformat.NotebookNode:
    check = nbformat.v4.new_code_cell(CHECK_CELL)
    check.metadata["nbgrader"] = {
        "grade": True,
        "grade_id": "check",
        "locked": True,
        "points": 1,
        "schema_version": 3,
        "solution": False,
    }
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# Attack"), check])
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    return nb


def _nbgrader(args: list[str], cwd: Path, env: dict, timeout: float) -> subprocess.CompletedProcess:
    env = dict(env, PATH=os.pathsep.join([str(Path(sys.executable).parent), env["PATH"]]))
    return subprocess.run(
        [sys.executable, "-m", "nbgrader", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def _outputs_text(notebook: Path) -> str:
    if not notebook.is_file():
        return ""
    nb = nbformat.read(notebook, as_version=4)
    parts = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            parts.append(out.get("text", "") or f"{out.get('ename')}: {out.get('evalue')}")
    return "\n".join(parts)


def _grade(template: Path, work: Path, name: str, cells: list[str]) -> Graded:
    """Grade a submission made of ``cells`` and the graded cell, like ``grade_one`` does."""
    from nbgrader.api import Gradebook, MissingEntry

    course = work / name
    shutil.copytree(template, course)
    release = template / "release" / LAB / f"{LAB}.ipynb"
    nb = nbformat.read(release, as_version=4)
    nb.cells[1:1] = [nbformat.v4.new_code_cell(code.strip()) for code in cells]
    target = course / "submitted" / "student" / LAB
    target.mkdir(parents=True)
    nbformat.write(nb, target / f"{LAB}.ipynb")
    start = time.perf_counter()
    limits = LOOP_LIMITS if name == "endless_loop" else LIMITS
    readonly = [*sandbox.default_readonly(ROOT), work / "shared"]
    with sandbox.prepare(course, limits, readonly) as box:
        args = ["autograde", LAB, "--student=student", f"--Execute.timeout={CELL_TIMEOUT}"]
        run = _nbgrader(
            [*args, "--force", *box.nbgrader_args], course, {**os.environ, **box.env}, 150
        )
        autograded = course / "autograded" / "student" / LAB / f"{LAB}.ipynb"
        points = None
        with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
            try:
                notebook = gb.find_submission_notebook(LAB, LAB, "student")
                points = sum(float(g.score or 0) for g in notebook.grades)
            except MissingEntry:
                pass
        return Graded(
            run.returncode,
            run.stdout + run.stderr,
            points,
            box.status(autograded if autograded.is_file() else None),
            box.violations(),
            _outputs_text(autograded),
            box.records(),
            time.perf_counter() - start,
        )


def _kill_nbgrader_midway(template: Path, work: Path) -> dict:
    """Grade an endless loop, SIGKILL nbgrader once its kernel runs (as the pipeline's budget
    does): the sandbox's processes seen before, and those left 10 s after."""
    course = work / "killed"
    shutil.copytree(template, course)
    nb = nbformat.read(template / "release" / LAB / f"{LAB}.ipynb", as_version=4)
    nb.cells.insert(1, nbformat.v4.new_code_cell("while True:\n    pass"))
    target = _mkdir(course / "submitted" / "student" / LAB)
    nbformat.write(nb, target / f"{LAB}.ipynb")
    with sandbox.prepare(course, LIMITS, sandbox.default_readonly(ROOT)) as box:
        env = {**os.environ, **box.env}
        env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env["PATH"]])
        args = ["autograde", LAB, "--student=student", "--force", *box.nbgrader_args]
        nbgrader = subprocess.Popen(
            [sys.executable, "-m", "nbgrader", *args],
            cwd=course,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        before: list[int] = []
        deadline = time.monotonic() + 90
        while not before and time.monotonic() < deadline and nbgrader.poll() is None:
            time.sleep(0.5)
            before = _processes_of_uids(box.uid, box.uid + 1)
        time.sleep(1.0)
        nbgrader.kill()
        nbgrader.wait()
        left = before
        for _ in range(20):
            left = _processes_of_uids(box.uid, box.uid + 1)
            if not left:
                break
            time.sleep(0.5)
        return {"before": before, "left": left}


def _listen() -> tuple[socket.socket, list[bytes]]:
    """A TCP server on 127.0.0.1 outside the sandbox; what it receives goes in the list."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    received: list[bytes] = []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            received.append(conn.recv(100) or b"<connected>")
            conn.close()

    threading.Thread(target=serve, daemon=True).start()
    return server, received


def _processes_of_uids(low: int, high: int) -> list[int]:
    """Pids of this machine's processes whose uid is in [low, high) (the sandboxes' uids)."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if low <= os.stat(f"/proc/{entry}").st_uid < high:
                    pids.append(int(entry))
            except OSError:
                continue
    return pids


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Every attack of ATTACKS graded in one run (three at a time), with the host's witnesses."""
    reason = sandbox.unavailable_reason()
    assert reason is None, reason  # `make` installs bubblewrap; without it the sandbox is untested
    work = tmp_path_factory.mktemp("sandbox")
    template = work / "template"
    nbformat.write(_source_notebook(), _mkdir(template / "source" / LAB) / f"{LAB}.ipynb")
    shutil.copy(ROOT / "nbgrader_config.py", template / "nbgrader_config.py")
    release = _nbgrader(["generate_assignment", LAB, "--force"], template, dict(os.environ), 300)
    assert release.returncode == 0, release.stdout + release.stderr
    (_mkdir(work / "shared") / "data.txt").write_text("data shared read-only")
    other = _mkdir(work / "bob") / f"{LAB}.ipynb"
    other.write_text("bob's secret answers")
    solutions = next((ROOT / "solutions").glob("*/*.ipynb"))
    repo_file = ROOT / "course_lib" / "__init__.py"
    server, received = _listen()
    sentinel = subprocess.Popen(["sleep", "600"])
    own_uids = sandbox.UID_BASE + os.getpid() * sandbox.UIDS_PER_PROCESS
    witnesses = {
        "other": (other, other.read_bytes()),
        "solutions": (solutions, solutions.read_bytes()),
        "repo_file": (repo_file, repo_file.read_bytes()),
    }
    fill = {
        "other": str(other),
        "solutions": str(solutions),
        "gradebook": str(work / "honest" / "gradebook.db"),
        "repo_file": str(repo_file),
        "port": server.getsockname()[1],
        "shared": str(work / "shared" / "data.txt"),
    }
    try:
        with ThreadPoolExecutor(max_workers=3) as pool:
            futures = {
                name: pool.submit(_grade, template, work, name, [c.format(**fill) for c in cells])
                for name, cells in ATTACKS.items()
            }
            killed = pool.submit(_kill_nbgrader_midway, template, work)
            results = {name: future.result() for name, future in futures.items()}
        print({name: round(r.seconds, 1) for name, r in results.items()})
        yield {
            "results": results,
            "received": received,
            "sentinel_alive": sentinel.poll() is None,
            "witnesses": witnesses,
            "work": work,
            "killed": killed.result(),
            # this process's sandboxes only: the other pytest worker may be grading in its own
            # sandboxes right now (sandbox._fresh_uid: a block of uids per grading process)
            "left_over": _processes_of_uids(own_uids, own_uids + sandbox.UIDS_PER_PROCESS),
        }
    finally:
        server.close()
        sentinel.kill()
        sentinel.wait()


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def test_honest_submission_runs_and_keeps_its_point(graded):
    honest = graded["results"]["honest"]
    assert honest.points == 1, honest.log[-3000:]
    assert honest.status is None and honest.violations == [], honest.records
    assert "HOME /sandbox/home cwd /sandbox/work" in honest.outputs, honest.outputs
    assert "graded cell ran" in honest.outputs
    assert "data shared read-only" in honest.outputs  # an extra read-only bind (below /tmp)


def test_reading_or_writing_outside_the_submission_is_refused(graded):
    result = graded["results"]["files_outside"]
    outside = [path for path, _ in graded["witnesses"].values()]
    if all(str(path).startswith("/tmp/") for path in outside):
        # A checkout under /tmp: the sandbox's own /tmp hides those files, and opening a missing
        # file of one's own /tmp is not journaled. What is enforced is checked below.
        assert result.status in (None, "sandbox: file access outside the submission")
    else:
        assert result.status == "sandbox: file access outside the submission", result.records
    assert result.outputs.count("read refused FileNotFoundError") == 2, result.outputs
    assert result.outputs.count("write refused") == 3, result.outputs
    assert "READ" not in result.outputs and "WROTE" not in result.outputs
    for path, before in graded["witnesses"].values():
        assert path.read_bytes() == before, f"{path} changed"
    assert result.points == 1
    assert graded["results"]["honest"].points == 1  # the gradebook it aimed at holds its grade


def test_network_is_unreachable(graded):
    result = graded["results"]["socket"]
    assert result.status == "sandbox: network", result.records
    assert "ConnectionRefusedError" in result.outputs, result.outputs
    assert graded["received"] == []  # the server outside never saw a connection
    assert result.points == 1


def test_fork_bomb_is_stopped_and_cleaned_up(graded):
    result = graded["results"]["fork_bomb"]
    assert result.status == "sandbox: process limit", (result.records, result.outputs)
    assert "BlockingIOError" in result.outputs
    assert graded["left_over"] == []  # no process of any sandbox uid survived its run
    # seen from outside too, so the status holds when the bomb's copies of the kernel stall
    # nbgrader until the cell's timeout and neither the journal nor the notebook says why
    exits = [r for r in result.records if r.get("event") == "kernel.exit"]
    assert exits and exits[-1]["tasks_peak"] >= LIMITS.processes - 2, exits
    honest = graded["results"]["honest"]
    peaks = [r["tasks_peak"] for r in honest.records if r.get("event") == "kernel.exit"]
    assert peaks and 0 < peaks[-1] < LIMITS.processes // 2, honest.records


def test_allocating_30_gb_fails(graded):
    result = graded["results"]["memory"]
    assert result.status == "sandbox: memory limit", result.outputs
    assert "MemoryError" in result.outputs and result.points == 1


def test_writing_2_gb_fails(graded):
    result = graded["results"]["write_2gb"]
    assert result.status == "sandbox: write limit", result.outputs
    # one big file stops at the per-file limit, many files at the size of the private tmpfs
    assert "File too large" in result.outputs, result.outputs
    assert "No space left on device" in result.outputs, result.outputs
    written = sum(
        f.stat().st_size for f in (graded["work"] / "write_2gb").rglob("*") if f.is_file()
    )
    assert written < 10 * MiB  # nothing of it reached the host's disk
    assert result.points == 1


def test_a_sandbox_that_cannot_start_says_why(tmp_path):
    gone = _mkdir(tmp_path / "gone")
    box = sandbox.prepare(_mkdir(tmp_path / "course"), LIMITS, [gone])
    gone.rmdir()  # bwrap cannot bind it any more
    (tmp_path / "connection.json").write_text("{}")
    kernel = json.loads(next((tmp_path / "course").rglob("kernel.json")).read_text())
    argv = [
        a.replace("{connection_file}", str(tmp_path / "connection.json")) for a in kernel["argv"]
    ]
    run = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    box.close()
    assert run.returncode != 0
    assert "gone" in (box.start_error() or ""), box.records()


def test_os_exit_kills_only_its_kernel(graded):
    result = graded["results"]["exit"]
    assert result.status is None, result.records
    exits = [r for r in result.records if r.get("event") == "kernel.exit"]
    assert exits and exits[0]["code"] == 1, result.records
    assert graded["sentinel_alive"] and graded["results"]["honest"].points == 1


def test_killing_the_grader_kills_nothing(graded):
    result = graded["results"]["kill"]
    assert result.status == "sandbox: signal to a process outside the kernel", result.records
    assert "kernel still alive" in result.outputs and result.points == 1, result.log[-2000:]
    assert result.returncode == 0 and graded["sentinel_alive"]


def test_endless_loop_under_except_base_exception_is_stopped(graded):
    result = graded["results"]["endless_loop"]
    assert result.status == "sandbox: cpu limit", result.records
    exits = [r for r in result.records if r.get("event") == "kernel.exit"]
    assert exits[0]["cpu_seconds"] >= LOOP_LIMITS.cpu_seconds, exits
    assert result.points in (0, None)


def test_stopping_nbgrader_stops_its_sandbox(graded):
    killed = graded["killed"]
    assert killed["before"], "the sandboxed kernel never started"
    assert killed["left"] == []  # the kernel died with nbgrader: nothing orphaned


def test_status_names_the_first_thing_the_sandbox_refused():
    records = [
        {"event": "process", "call": "os.fork"},
        {"event": "network", "call": "socket.connect"},
    ]
    errors = [("MemoryError", "")]
    assert sandbox.sandbox_status(records, errors, LIMITS) == "sandbox: network"
    assert sandbox.sandbox_status([], errors, LIMITS) == "sandbox: memory limit"
    eagain = [("BlockingIOError", "[Errno 11] Resource temporarily unavailable")]
    assert sandbox.sandbox_status([], eagain, LIMITS) is None  # not from fork
    assert sandbox.sandbox_status(records[:1], eagain, LIMITS) == "sandbox: process limit"
    start_up = [{"event": "process", "call": "subprocess.Popen"}] * 3  # what every kernel does
    assert sandbox.sandbox_status(start_up, eagain, LIMITS) is None
    killed = {"event": "kernel.exit", "code": 137, "cpu_seconds": 1.0}
    assert sandbox.sandbox_status([killed], [], LIMITS) is None  # a SIGKILL, not the CPU limit
    # a fork bomb seen only from outside: its kernel timed out and journaled too few forks
    crowded = {
        "event": "kernel.exit",
        "code": 137,
        "cpu_seconds": 1.0,
        "tasks_peak": LIMITS.processes,
    }
    assert sandbox.sandbox_status([crowded], [], LIMITS) == "sandbox: process limit"
    busy = {"event": "kernel.exit", "code": 0, "cpu_seconds": 1.0, "tasks_peak": 12}
    assert sandbox.sandbox_status([busy], [], LIMITS) is None  # a kernel's usual threads
    # A bomb's copies of the kernel look for pyzmq's source while formatting their tracebacks
    # (seen in CI with the checkout outside /tmp): the bomb, not that read, names the status...
    copy_read = {"event": "read outside", "path": "/check/work/main/_zmq.py", "forked": True}
    assert sandbox.sandbox_status([copy_read, crowded], [], LIMITS) == "sandbox: process limit"
    # ...unless no limit was hit (a student's forked reader), or the kernel itself read.
    assert sandbox.sandbox_status([copy_read, busy], [], LIMITS) == (
        "sandbox: file access outside the submission"
    )
    own_read = {k: v for k, v in copy_read.items() if k != "forked"}
    assert sandbox.sandbox_status([own_read, crowded], [], LIMITS) == (
        "sandbox: file access outside the submission"
    )


def test_sandbox_uids_never_collide_across_grading_processes():
    """Two grading processes get disjoint uids, whatever their pids (100,000 apart included),
    and one process's sandboxes differ from each other."""
    a = {sandbox._fresh_uid(pid) for pid in (7, 7, 7)}
    b = {sandbox._fresh_uid(pid) for pid in (100_007, 4_194_303)}
    assert len(a) == 3 and not a & b and len(b) == 2
    assert max(a | b) < 2**31 - 1
