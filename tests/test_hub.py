"""A class on a real JupyterHub (``course hub``), driven in Debian's Chromium through Playwright.

One test, in order (a class is one story: it cannot be split across pytest-xdist workers):

1. ``course hub`` starts with an instructor (``teach``) and two students (``alice``, ``bob``) and
   prints its URL; all three log in through the hub's login page. The instructor's Nbgrader menu
   has the course tools (Formgrader), the students' only the Assignment List.
2. The instructor releases lab 1 (``nbgrader release_assignment``, in a terminal of the
   instructor's server, as an instructor would).
3. Each student clicks Fetch in the Assignments tab, edits the notebook (through their server's
   contents API) and clicks Submit, twice: alice first submits the untouched lab, then the right
   answers; bob first the right answers, then a wrong ``discounted_return``. The last counts.
   Then bob, in his terminal, submits his wrong work as alice's (``--student=alice``), after
   her last: the instructor's collect leaves it out (his uid made it), and alice's right work
   is what is graded.
4. The instructor collects (``nbgrader collect``), autogrades what was collected (``course
   autograde``, sandboxed) and returns the feedback (``course hub --return-feedback``), all in the
   terminal; ``grades.csv`` equals a direct ``course autograde`` run on copies of the same
   notebooks with the same grading seeds.
5. Each student clicks Fetch Feedback and opens the page: their own id and score, not the other's.
6. With bob's own token, the other users' servers (alice's, the instructor's) answer 403, paths out
   of bob's home are refused (403 or 404), the course tools are absent (404), and his Fetch
   Feedback brings only his own page. In bob's own terminal (his jail), he is his own uid, his
   ``course_lib`` is the student edition's, the repository (``solutions/``, ``graders/``,
   ``.git``), the hub's state and the other users' homes do not exist, and the exchange's
   ``inbound/`` and ``feedback/`` cannot be listed.
7. SIGINT (Ctrl-C) stops the hub; no process that it started is left, and none runs in its folder.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import copy
import csv
import json
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import nbformat
import psutil
import pytest
import requests

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SHOTS = ROOT / "course_output" / "screenshots"
LAB = "lab01_returns"
COURSE = "learn-or-optimize"
PASSWORD = "trial-password-28"
ROSTER = (
    "id,name,role\nteach,Ada Teacher,instructor\nalice,Alice Right,student\nbob,Bob Wrong,student\n"
)
WRONG_RETURN = (
    "def discounted_return(rewards, gamma):\n"
    '    """No discount at all: wrong for any gamma < 1."""\n'
    "    return float(np.sum(rewards))\n"
)

pytestmark = pytest.mark.slow


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the hub ---------------------------------------------------------------------------------


class Hub:
    """``course hub`` as a child process; its stdout collected by a thread."""

    def __init__(self, tmp: Path):
        self.dir = tmp / "hub"
        roster = tmp / "roster.csv"
        roster.write_text(ROSTER)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        env = {
            "PATH": "/usr/bin:/bin",  # not an activated shell: the hub finds its own bin
            "HOME": str(tmp / "home"),
            "LANG": "C.UTF-8",
            "COURSE_PROGRESS": "0",
            "MPLBACKEND": "Agg",
        }
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [str(BIN / "course"), "hub", "--roster", str(roster), "--dir", str(self.dir)]
            + ["--port", str(self.port), "--password", PASSWORD, "--isolation", "jail"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_ready(self, timeout: float = 120) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(line.startswith(f"course hub: {self.url}") for line in self.lines):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.2)
        log = self.dir / "state" / "jupyterhub.log"
        tail = log.read_text()[-3000:] if log.is_file() else ""
        raise RuntimeError(f"course hub did not start: {self.lines}\n{tail}")

    def descendants(self) -> list[psutil.Process]:
        try:
            return psutil.Process(self.proc.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            return []

    def kill(self) -> None:
        """Last resort (a failed test): the hub's whole tree."""
        left = self.descendants()
        if self.proc.poll() is None:
            self.proc.kill()
        for p in left:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
        self.proc.wait(timeout=30)


@pytest.fixture
def hub(tmp_path):
    hub = Hub(tmp_path)
    try:
        hub.wait_ready()
        yield hub
    finally:
        hub.kill()


# --- a user in the browser ------------------------------------------------------------------


class User:
    """A logged-in user: a browser page on their JupyterLab, and an API token of their own."""

    def __init__(self, browser, hub: Hub, name: str):
        self.name, self.hub = name, hub
        self.context = browser.new_context(viewport={"width": 1280, "height": 900})
        self.page = self.context.new_page()
        self.page.goto(hub.url + "hub/login")
        self.page.fill("#username_input", name)
        self.page.fill("#password_input", PASSWORD)
        self.page.click("#login_submit")  # the hub starts the server: ready() waits for it

    def ready(self) -> User:
        """Wait for the user's JupyterLab; make an API token of theirs."""
        name, hub = self.name, self.hub
        self.page.wait_for_url(f"**/user/{name}/lab**", timeout=120_000)
        self.page.wait_for_selector(".lm-MenuBar-item", timeout=120_000)
        # The hub's own XSRF cookie (each user's server sets one of its own under /user/NAME/).
        xsrf = next(
            c["value"]
            for c in self.context.cookies()
            if c["name"] == "_xsrf" and c["path"].startswith("/hub")
        )
        response = self.context.request.post(
            hub.url + f"hub/api/users/{name}/tokens",
            headers={"X-XSRFToken": xsrf},
            data={"note": "test_hub"},
        )
        assert response.status == 201, response.text()
        self.token = response.json()["token"]
        return self

    def api(self, method: str, path: str, **kwargs) -> requests.Response:
        """An HTTP request with this user's token (``path`` relative to the hub's URL)."""
        headers = {"Authorization": f"token {self.token}"}
        return requests.request(
            method,
            self.hub.url + path,
            headers=headers,
            timeout=60,
            allow_redirects=False,
            **kwargs,
        )

    def nbgrader_menu(self) -> list[str]:
        self.page.locator(".lm-MenuBar-item", has_text="Nbgrader").click()
        items = [
            t.strip() for t in self.page.locator(".lm-Menu-item").all_inner_texts() if t.strip()
        ]
        self.page.keyboard.press("Escape")
        return items

    def open_assignments(self) -> None:
        self.page.locator(".lm-MenuBar-item", has_text="Nbgrader").click()
        self.page.locator(".lm-Menu-item", has_text="Assignment List").click()
        self.page.wait_for_selector("#assignments", timeout=60_000)

    def assignments(self) -> list[dict]:
        response = self.api("GET", f"user/{self.name}/assignments?course_id={COURSE}")
        assert response.status_code == 200, response.text
        return response.json()["value"]

    def submissions(self) -> list[dict]:
        return [
            s
            for a in self.assignments()
            if a["assignment_id"] == LAB and a["status"] == "submitted"
            for s in a["submissions"]
        ]

    def click(self, panel: str, button: str) -> None:
        """Click ``button`` of the lab's row in the Assignments tab's ``panel`` list."""
        row = self.page.locator(f"#{panel} .list_item", has_text=LAB).first
        row.locator("button", has_text=re.compile(f"^{button}$")).first.click()

    def wait(self, what, condition, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return
            time.sleep(0.5)
        SHOTS.mkdir(parents=True, exist_ok=True)
        self.page.screenshot(path=str(SHOTS / f"hub_{self.name}_timeout.png"))
        raise AssertionError(f"{self.name}: {what} within {timeout} s")

    def put_notebook(self, nb) -> None:
        response = self.api(
            "PUT",
            f"user/{self.name}/api/contents/{LAB}/{LAB}.ipynb",
            json={"type": "notebook", "format": "json", "content": json.loads(nbformat.writes(nb))},
        )
        assert response.status_code in (200, 201), response.text

    def fetch_and_submit(self, first, last) -> None:
        """Fetch in the Assignments tab; submit ``first``, then ``last`` (the one that counts)."""
        self.open_assignments()
        self.wait(
            "the released lab shows",
            lambda: (
                self.page.locator("#released_assignments_list .list_item", has_text=LAB).count() > 0
            ),
        )
        self.click("released_assignments_list", "Fetch")
        self.wait("fetched", lambda: any(a["status"] == "fetched" for a in self.assignments()))
        for n, nb in enumerate((first, last), start=1):
            self.put_notebook(nb)
            self.page.locator("#refresh_assignments_list").click()
            self.wait(
                "the lab is listed to submit",
                lambda: (
                    self.page.locator("#fetched_assignments_list .list_item", has_text=LAB).count()
                    > 0
                ),
            )
            self.click("fetched_assignments_list", "Submit")
            self.wait(f"submission {n} listed", lambda n=n: len(self.submissions()) == n)
            time.sleep(1.1)  # nbgrader's timestamps: two submissions never share a second


def run_in_terminal(user: User, command: str, timeout: float) -> str:
    """Run ``command`` in a new terminal of ``user``'s server; return its output (exit 0 asserted)."""
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    response = user.api("POST", f"user/{user.name}/api/terminals")
    assert response.status_code == 200, response.text
    name = response.json()["name"]
    ws_url = user.hub.url.replace("http", "ws", 1)
    ws_url += f"user/{user.name}/terminals/websocket/{name}"
    request = HTTPRequest(ws_url, headers={"Authorization": f"token {user.token}"})

    async def run() -> str:
        ws = await websocket_connect(request)
        await ws.write_message(json.dumps(["stdin", f"{command}; echo END-$?-OF\r"]))
        seen = ""
        while not re.search(r"END-\d+-OF", seen):
            message = await ws.read_message()
            if message is None:
                break
            kind, *content = json.loads(message)
            if kind == "stdout":
                seen += content[0]
        ws.close()
        return seen

    # In a thread of its own: Playwright's sync API holds this thread's event loop.
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        seen = pool.submit(asyncio.run, asyncio.wait_for(run(), timeout)).result()
    user.api("DELETE", f"user/{user.name}/api/terminals/{name}")
    status = re.search(r"END-(\d+)-OF", seen)
    assert status and status.group(1) == "0", f"{command!r} failed:\n{seen[-3000:]}"
    return seen


def jail_check(student: User, hub: Hub) -> None:
    """What a jailed student's own terminal can see (see the module docstring, step 6)."""
    report = f"{hub.dir}/users/{student.name}/home/jail-check.txt"
    exchange = f"{hub.dir}/exchange/{COURSE}"
    hidden = [ROOT / "solutions", ROOT / "graders", ROOT / ".git", hub.dir / "state"]
    hidden += [
        hub.dir / "users" / other for other in ("alice", "bob", "teach") if other != student.name
    ]
    probes = [
        "echo uid $(id -u)",
        "python -c 'import course_lib; print(\"lib\", course_lib.__file__)'",
        *(f"if test -e {p}; then echo seen {p}; else echo absent {p}; fi" for p in hidden),
        f"ls {exchange}/inbound || echo unlisted inbound",
        f"ls {exchange}/feedback || echo unlisted feedback",
    ]
    run_in_terminal(student, "{ " + "; ".join(probes) + "; } > " + report + " 2>&1", 60)
    lines = (hub.dir / "users" / student.name / "home" / "jail-check.txt").read_text().splitlines()
    uids = json.loads((hub.dir / "state" / "uids.json").read_text())
    assert f"uid {uids[student.name]}" in lines and uids[student.name] > 0, lines
    assert f"lib {hub.dir}/edition/course_lib/__init__.py" in lines, lines
    assert all(f"absent {p}" in lines for p in hidden), lines
    assert "unlisted inbound" in lines and "unlisted feedback" in lines, lines
    assert sum("Permission denied" in line for line in lines) == 2, lines


# --- the notebooks ----------------------------------------------------------------------------


def lab_notebooks():
    """(released, right, wrong): lab 1 as released, with the reference answers, with one wrong."""
    from tests.submissions import answered_release

    released = nbformat.read(ROOT / "labs" / LAB / f"{LAB}.ipynb", as_version=4)
    solution = nbformat.read(ROOT / "solutions" / LAB / f"{LAB}.ipynb", as_version=4)
    right = answered_release(released, solution)
    wrong = copy.deepcopy(right)
    cell = next(
        c
        for c in wrong.cells
        if c.metadata.get("nbgrader", {}).get("grade_id") == "discounted_return"
    )
    cell.source = WRONG_RETURN
    return released, right, wrong


def solution_sources(nb) -> dict[str, str]:
    return {
        c.metadata.nbgrader["grade_id"]: c.source
        for c in nb.cells
        if c.metadata.get("nbgrader", {}).get("solution") and c.cell_type == "code"
    }


def read_grades(path: Path) -> dict[str, dict]:
    with open(path, newline="") as f:
        return {row["student"]: row for row in csv.DictReader(f)}


# --- the test -------------------------------------------------------------------------------


def test_a_class_on_the_hub_from_release_to_feedback(hub, browser, tmp_path):
    start = time.perf_counter()
    released, right, wrong = lab_notebooks()
    course = hub.dir / "users" / "teach" / "home" / "course"

    def lap(what):
        print(f"{time.perf_counter() - start:6.1f} s  {what}", flush=True)

    users = [User(browser, hub, name) for name in ("teach", "alice", "bob")]  # spawns at once
    teach, alice, bob = (user.ready() for user in users)
    assert "Formgrader" in " ".join(teach.nbgrader_menu())
    for student in (alice, bob):
        assert student.nbgrader_menu() == ["Assignment List"], student.name
    servers = {p.pid for p in hub.descendants()}  # the hub, its proxy and three servers
    assert len(servers) >= 5, servers

    lap("logged in")
    # Release, in the instructor's terminal.
    run_in_terminal(teach, f"cd ~/course && nbgrader release_assignment {LAB}", 120)

    lap("released")
    # Fetch, edit, submit twice each: the last counts.
    alice.fetch_and_submit(released, right)
    bob.fetch_and_submit(right, wrong)
    SHOTS.mkdir(parents=True, exist_ok=True)
    bob.page.screenshot(path=str(SHOTS / "hub_bob_submitted.png"))

    lap("submitted")
    # Collect, autograde (sandboxed), return the feedback: the instructor's terminal.
    grades_dir = "~/course/grades-lab01"
    # Bob, in his own terminal, submits his wrong work under alice's name, after her last.
    time.sleep(1.1)
    run_in_terminal(bob, f"cd ~ && nbgrader submit {LAB} --student=alice", 120)
    inbound = hub.dir / "exchange" / COURSE / "inbound"
    uids = json.loads((hub.dir / "state" / "uids.json").read_text())
    forged = [p for p in inbound.glob(f"alice+{LAB}+*") if p.stat().st_uid == uids["bob"]]
    assert len(forged) == 1, sorted(p.name for p in inbound.iterdir())
    collected = run_in_terminal(teach, f"cd ~/course && nbgrader collect {LAB}", 120)
    assert f"left out {forged[0].name}: it claims to be alice's" in collected, collected[-2000:]
    for student, expected in (("alice", right), ("bob", wrong)):
        collected = nbformat.read(
            course / "submitted" / student / LAB / f"{LAB}.ipynb", as_version=4
        )
        assert solution_sources(collected) == solution_sources(expected), student
    direct_subs = tmp_path / "direct-submissions"
    shutil.copytree(course / "submitted", direct_subs)
    output = run_in_terminal(
        teach, f"course autograde lab01 ~/course/submitted --jobs 2 --out {grades_dir}", 420
    )
    assert "2 submission(s) graded now, 2 rows in all" in output, output[-2000:]
    lap("autograded")
    hub_grades = read_grades(course / "grades-lab01" / "grades.csv")
    # The direct run, with the same seeds, runs while the students fetch their feedback.
    direct = subprocess.Popen(
        [str(BIN / "course"), "autograde", "lab01", str(direct_subs), "--jobs", "2"]
        + [
            "--out",
            str(tmp_path / "direct"),
            "--seeds-from",
            str(course / "grades-lab01" / "grades.csv"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        output = run_in_terminal(
            teach, f"course hub --return-feedback {grades_dir} --lab lab01 --course ~/course", 120
        )
        assert "released to 2 student(s): alice, bob" in output, output[-2000:]

        lap("feedback returned")
        # Each student fetches their feedback in the Assignments tab and opens it.
        pages = {}
        for student in (alice, bob):
            student.page.locator("#refresh_assignments_list").click()
            student.wait(
                "Fetch Feedback shows",
                lambda s=student: (
                    s.page.locator(
                        "#submitted_assignments_list button", has_text="Fetch Feedback"
                    ).count()
                    > 0
                ),
            )
            student.page.locator(
                "#submitted_assignments_list button", has_text="Fetch Feedback"
            ).last.click()
            student.wait(
                "feedback fetched",
                lambda s=student: any(x["has_local_feedback"] for x in s.submissions()),
            )
            (path,) = [
                x["local_feedback_path"] for x in student.submissions() if x["has_local_feedback"]
            ]  # the feedback folder of the last submission, the one collected
            student.page.goto(hub.url + f"user/{student.name}/files/{path}/{LAB}.html")
            student.page.wait_for_selector("text=Score:", timeout=60_000)
            pages[student.name] = student.page.inner_text("body")
            student.page.screenshot(path=str(SHOTS / f"hub_{student.name}_feedback.png"))
        for name, other in (("alice", "bob"), ("bob", "alice")):
            row = hub_grades[name]
            assert f"{LAB}: {name}" in pages[name]
            assert f"Score: {row['total']} / {row['max']}" in pages[name], pages[name][:500]
            assert f"{LAB}: {other}" not in pages[name]
        assert float(hub_grades["alice"]["total"]) > float(hub_grades["bob"]["total"])
        assert hub_grades["bob"]["test_discounted_return"] == "0"
        assert float(hub_grades["alice"]["test_discounted_return"]) == 3

        lap("feedback fetched")
        # What bob's token cannot reach.
        for path in (
            "user/alice/api/contents",
            f"user/alice/files/{LAB}/{LAB}.ipynb",
            "user/teach/api/contents/course",
            "user/teach/api/contents/course/grades-lab01/grades.csv",
        ):
            assert bob.api("GET", path).status_code == 403, path
        for path in (
            "user/bob/api/contents/..%2Falice",
            "user/bob/files/..%2F..%2F..%2Fexchange%2Flearn-or-optimize%2Ffeedback",
        ):  # out of bob's home: refused (the server answers 403 or 404)
            assert bob.api("GET", path).status_code in (403, 404), path
        for path in ("user/bob/formgrader", "user/bob/formgrader/api/submissions"):
            assert bob.api("GET", path).status_code == 404, path
        assert bob.api("GET", "hub/api/users/alice").status_code in (403, 404)
        response = bob.api(
            "POST",
            "user/bob/assignments/fetch_feedback",
            data={"course_id": COURSE, "assignment_id": LAB},
        )
        assert response.status_code == 200 and response.json()["success"], response.text
        bob_pages = list((hub.dir / "users" / "bob" / "home" / LAB / "feedback").rglob("*.html"))
        assert len(bob_pages) == 1 and f"{LAB}: bob" in bob_pages[0].read_text(), bob_pages
        assert all("alice" not in p.read_text() for p in bob_pages)

        jail_check(bob, hub)

        lap("isolation checked")
        # The direct run agrees, row by row.
        assert direct.wait(timeout=420) == 0, direct.stdout.read()
    finally:
        if direct.poll() is None:
            direct.kill()
    assert read_grades(tmp_path / "direct" / "grades.csv") == hub_grades
    for user in (teach, alice, bob):
        user.context.close()

    lap("direct run done")
    # Ctrl-C: the hub stops, and nothing it started is left.
    servers |= {p.pid for p in hub.descendants()}
    hub.proc.send_signal(signal.SIGINT)
    assert hub.proc.wait(timeout=90) == 0, hub.lines
    assert hub.lines[-1] == "course hub: stopped", hub.lines
    alive = [
        pid
        for pid in servers
        if psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    ]
    assert not alive, alive
    inside = []
    for proc in psutil.process_iter(["pid", "cmdline", "cwd"]):
        text = " ".join(proc.info["cmdline"] or []) + " " + (proc.info["cwd"] or "")
        if str(hub.dir) in text:
            inside.append((proc.info["pid"], text))
    assert not inside, inside
    print(f"the class's story took {time.perf_counter() - start:.0f} s")
