"""``course hub``: a real JupyterHub on 127.0.0.1 for one class, for a trial on one machine.

What it starts, and why each piece (``docs/hub.md`` says what to change for a real class):

- **JupyterHub** (PyPI) behind **configurable-http-proxy** (npm, installed by ``make hub`` under
  ``.venv/hub-node/``), every port on 127.0.0.1.
- **Users from a roster** (CSV: ``id,name,role``, role ``instructor`` or ``student``): they are
  the hub's allowed users, and the two nbgrader course groups (``formgrade-COURSE`` for the
  instructors, ``nbgrader-COURSE`` for the students, nbgrader's naming for a shared hub).
- **A shared-password authenticator** (JupyterHub's ``SharedPasswordAuthenticator``): any roster
  id with the class password. Trial only: anyone who has the password can log in as anyone.
- **JupyterHub's SimpleLocalProcessSpawner**: each user's server is a process of the hub's own
  user, with a home of its own in the hub's folder. Chosen because it needs no system accounts:
  the trial changes nothing on the machine outside its folder, and a test can start and remove
  a class in seconds. The price: no isolation between users beyond what the hub's HTTP routes and
  each server's file API enforce (a user's code in a kernel runs as the hub's user and can read
  anything it can). nbgrader normally takes a student's id from the Unix account; here every
  student's own nbgrader config pins it (``CourseDirectory.student_id``). For a real class use
  system accounts (LocalProcessSpawner, SystemdSpawner) or containers (DockerSpawner,
  KubeSpawner): nbgrader then reads the id from the account and the exchange's Unix permissions
  apply.
- **nbgrader's exchange** in ``DIR/exchange/``; each instructor gets an nbgrader course folder
  ``~/course`` (``release/`` is the course's ``labs/``, ``source/`` its ``solutions/``) and every
  nbgrader tool; students get only the Assignments tab (fetch, submit, fetch feedback): their
  servers run with formgrader, validate and the course list switched off.

Layout of ``DIR`` (default ``course_output/hub``)::

    jupyterhub_config.py   generated at each start from the roster (edit the roster, not this)
    state/                 the hub's database, cookie secret, password, pid files and log
    exchange/              nbgrader's exchange (outbound, inbound, feedback of the course)
    users/ID/home/         each user's home: what their JupyterLab shows
    users/ID/config/       each user's JUPYTER_CONFIG_DIR: server extensions, lab plugins, nbgrader

``course hub --return-feedback GRADES --lab LAB`` is the instructor's last step: it puts the
feedback pages of ``course autograde`` where nbgrader's ``release_feedback`` takes them, and
releases them to the exchange (see :func:`return_feedback`).
"""

from __future__ import annotations

import csv
import json
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from course_lib.cli.main import CourseError

ROLES = ("instructor", "student")
# JupyterHub lowercases user names, nbgrader forbids "+" and "*" in ids, and ids are folder
# names: lowercase letters, digits, ".", "_", "-", starting with a letter or a digit.
ID_PATTERN = re.compile(r"[a-z0-9][a-z0-9._-]{0,63}")
PROXY = "configurable-http-proxy"
PROXY_HINT = "install it with `make hub` (npm install into .venv/hub-node)"
STOP_GRACE = 30.0  # s the hub gets to stop its servers and proxy before the rest is killed
START_TIMEOUT = 120.0  # s for the hub to answer /hub/health
NBGRADER_EXTENSIONS = ("formgrader", "validate_assignment", "assignment_list", "course_list")
# The lab plugins of @jupyter/nbgrader a student does not see (assignment-list stays on).
STUDENT_HIDDEN_PLUGINS = ("formgrader", "course-list", "create-assignment", "validate-assignment")


@dataclass(frozen=True)
class Member:
    """One row of the roster."""

    id: str
    name: str
    role: str


def read_roster(path: Path) -> list[Member]:
    """The roster's rows: a CSV file with the columns ``id,name,role`` (a header row is optional).

    Raises :class:`CourseError` naming the line of a bad id or role, or of a repeated id.
    """
    path = Path(path)
    if not path.is_file():
        raise CourseError(f"roster {path} does not exist")
    members: list[Member] = []
    seen: dict[str, int] = {}
    with open(path, newline="", encoding="utf-8-sig") as f:
        for line, row in enumerate(csv.reader(f), start=1):
            cells = [cell.strip() for cell in row]
            if not any(cells) or cells[0].startswith("#"):
                continue
            if line == 1 and [c.lower() for c in cells[:3]] == ["id", "name", "role"]:
                continue
            if len(cells) != 3:
                raise CourseError(f"{path}:{line}: expected 3 columns id,name,role, got {row}")
            uid, name, role = cells[0], cells[1], cells[2].lower()
            if not ID_PATTERN.fullmatch(uid):
                raise CourseError(
                    f"{path}:{line}: id {uid!r} must be lowercase letters, digits, '.', '_' or "
                    "'-', starting with a letter or digit (a hub user and a folder name)"
                )
            if role not in ROLES:
                raise CourseError(f"{path}:{line}: role {role!r} is not instructor or student")
            if uid in seen:
                raise CourseError(f"{path}:{line}: id {uid!r} already on line {seen[uid]}")
            seen[uid] = line
            members.append(Member(uid, name, role))
    if not members:
        raise CourseError(f"roster {path} lists nobody")
    return members


def course_id(root: Path) -> str:
    """The course id of the course's ``nbgrader_config.py`` (``CourseDirectory.course_id``)."""
    config = root / "nbgrader_config.py"
    match = re.search(
        r"c\.CourseDirectory\.course_id\s*=\s*[\"']([^\"']+)[\"']", config.read_text()
    )
    if not match:
        raise CourseError(f"{config} sets no c.CourseDirectory.course_id")
    return match.group(1)


def proxy_command() -> str:
    """configurable-http-proxy: the project's copy (``make hub``), else one on PATH."""
    local = Path(sys.prefix) / "hub-node" / "node_modules" / ".bin" / PROXY
    if local.is_file():
        return str(local)
    found = shutil.which(PROXY)
    if found is None:
        raise CourseError(f"{PROXY} not found: {PROXY_HINT}")
    return found


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass(frozen=True)
class Layout:
    """Where a class's hub keeps its files (see the module docstring)."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "jupyterhub_config.py"

    @property
    def state(self) -> Path:
        return self.root / "state"

    @property
    def exchange(self) -> Path:
        return self.root / "exchange"

    def home(self, user: str) -> Path:
        return self.root / "users" / user / "home"

    def user_config(self, user: str) -> Path:
        return self.root / "users" / user / "config"

    def course(self, instructor: str) -> Path:
        return self.home(instructor) / "course"


# ----------------------------------------------------------------------------------------------
# Writing the class's configuration


def _shell_settings(bin_dir: Path) -> dict:
    """A terminal that finds this installation's ``course`` (as ``course lab`` sets it up)."""
    shell = "/bin/bash" if Path("/bin/bash").exists() else "/bin/sh"
    login = f'PATH="{bin_dir}":"$PATH"; export PATH; exec {shell} -i'
    return {"shell_command": [shell, "-l", "-c", login]}


def write_user_config(layout: Layout, member: Member, course: str, bin_dir: Path) -> None:
    """The user's ``JUPYTER_CONFIG_DIR``: which nbgrader tools their server has, and nbgrader's
    settings (exchange and course; a student's id); formgrader's course folder for an instructor."""
    config = layout.user_config(member.id)
    (config / "labconfig").mkdir(parents=True, exist_ok=True)
    instructor = member.role == "instructor"
    extensions = {
        f"nbgrader.server_extensions.{name}": instructor or name == "assignment_list"
        for name in NBGRADER_EXTENSIONS
    }
    server: dict = {
        "ServerApp": {
            "jpserver_extensions": extensions,
            "terminado_settings": _shell_settings(bin_dir),
        },
        # Nothing asks the internet: no news, no update check.
        "LabApp": {"news_url": None, "check_for_updates_class": "jupyterlab.NeverCheckForUpdate"},
    }
    if instructor:
        # Formgrader's course folder. Not in nbgrader_config.py below: the nbgrader commands read
        # that file too, and would then work in ~/course whatever folder they are started in
        # (``course autograde`` runs nbgrader in private folders of its own).
        server["CourseDirectory"] = {"root": str(layout.course(member.id))}
    (config / "jupyter_server_config.json").write_text(json.dumps(server, indent=2) + "\n")
    hidden = {} if instructor else {f"@jupyter/nbgrader:{p}": True for p in STUDENT_HIDDEN_PLUGINS}
    page = {"disabledExtensions": {"@jupyter/nbgrader": False, **hidden}}
    (config / "labconfig" / "page_config.json").write_text(json.dumps(page, indent=2) + "\n")
    lines = [
        f"# Written by `course hub` for {member.id} ({member.role}); rewritten at each start.",
        "c = get_config()  # noqa: F821",
        f"c.Exchange.root = {str(layout.exchange)!r}",
        f"c.CourseDirectory.course_id = {course!r}",
    ]
    if not instructor:
        # SimpleLocalProcessSpawner runs every server as the hub's user: nbgrader would take
        # that account's name for every student. The hub's login name is pinned instead.
        lines.append(f"c.CourseDirectory.student_id = {member.id!r}")
    (config / "nbgrader_config.py").write_text("\n".join(lines) + "\n")


def write_course_folder(layout: Layout, instructor: str, root: Path) -> Path:
    """The instructor's nbgrader course folder ``~/course``: the course's ``nbgrader_config.py``,
    ``release/`` from ``labs/`` and ``source/`` from ``solutions/``. Labs already there are kept
    (an instructor's edits survive a restart)."""
    course = layout.course(instructor)
    course.mkdir(parents=True, exist_ok=True)
    shutil.copy(root / "nbgrader_config.py", course / "nbgrader_config.py")
    for name, origin in (("release", "labs"), ("source", "solutions")):
        if not (root / origin).is_dir():
            continue
        for lab in sorted(p for p in (root / origin).iterdir() if p.is_dir()):
            dest = course / name / lab.name
            if not dest.exists():
                shutil.copytree(lab, dest, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    return course


HUB_CONFIG = '''\
"""JupyterHub configuration of a class, generated by `course hub` from {roster}.

Rewritten at each start of `course hub`: change the roster or the command's options, not this
file. A trial on one machine: shared password, SimpleLocalProcessSpawner (see docs/hub.md for a
real deployment).
"""

from pathlib import Path

c = get_config()  # noqa: F821

# Every network program on the loopback.
c.JupyterHub.bind_url = {bind_url!r}
c.JupyterHub.hub_ip = "127.0.0.1"
c.JupyterHub.hub_port = {hub_port}
c.ConfigurableHTTPProxy.command = [{proxy!r}]
c.ConfigurableHTTPProxy.api_url = {proxy_api!r}
c.ConfigurableHTTPProxy.pid_file = {proxy_pid!r}
c.Spawner.ip = "127.0.0.1"

# State: database, cookie secret, pid file.
c.JupyterHub.db_url = {db_url!r}
c.JupyterHub.cookie_secret_file = {cookie!r}
c.JupyterHub.pid_file = {hub_pid!r}
c.JupyterHub.cleanup_servers = True
c.JupyterHub.cleanup_proxy = True

# Users: the roster. Trial only: one shared password for everybody.
c.JupyterHub.authenticator_class = "shared-password"
c.SharedPasswordAuthenticator.user_password = Path({password_file!r}).read_text().strip()
c.Authenticator.allowed_users = {users!r}
c.JupyterHub.load_groups = {{
    {instructor_group!r}: {{"users": {instructors!r}}},
    {student_group!r}: {{"users": {students!r}}},
}}

# Servers: processes of the hub's user, each with its own home and Jupyter config folder.
c.JupyterHub.spawner_class = "simple"
c.SimpleLocalProcessSpawner.home_dir_template = {home_template!r}
c.Spawner.cmd = [{singleuser!r}]
c.Spawner.args = {args!r}
c.Spawner.default_url = "/lab"
c.Spawner.start_timeout = 120
c.Spawner.http_timeout = 90
c.Spawner.environment = {{"COURSE_PROGRESS": "0", "MPLBACKEND": "Agg"}}
CONFIG_TEMPLATE = {config_template!r}


def per_user(spawner):
    """Each server reads its own JUPYTER_CONFIG_DIR (its role's nbgrader tools and settings)."""
    spawner.environment = dict(
        spawner.environment, JUPYTER_CONFIG_DIR=CONFIG_TEMPLATE.format(username=spawner.user.name)
    )


c.Spawner.pre_spawn_hook = per_user
'''


def write_hub_config(
    layout: Layout,
    members: list[Member],
    course: str,
    *,
    roster: Path,
    port: int,
    password: str | None,
) -> str:
    """Write the class's folder and its ``jupyterhub_config.py``; return the hub's URL."""
    from course_lib.grading.pipeline import course_root

    root = course_root()
    bin_dir = Path(sys.executable).parent
    singleuser = bin_dir / "jupyterhub-singleuser"
    if not singleuser.is_file():
        raise CourseError(f"{singleuser} not found: install jupyterhub (make hub)")
    proxy = proxy_command()
    for folder in (layout.state, layout.exchange):
        folder.mkdir(parents=True, exist_ok=True)
    layout.exchange.chmod(0o755)
    password_file = layout.state / "password"
    if password is not None:
        if len(password) < 8:
            raise CourseError("--password must have at least 8 characters")
        password_file.write_text(password + "\n")
    elif not password_file.is_file():
        password_file.write_text(secrets.token_urlsafe(12) + "\n")
    password_file.chmod(0o600)
    for member in members:
        layout.home(member.id).mkdir(parents=True, exist_ok=True)
        write_user_config(layout, member, course, bin_dir)
        if member.role == "instructor":
            write_course_folder(layout, member.id, root)
    instructors = sorted(m.id for m in members if m.role == "instructor")
    students = sorted(m.id for m in members if m.role == "student")
    url = f"http://127.0.0.1:{port}/"
    text = HUB_CONFIG.format(
        roster=roster,
        bind_url=url,
        hub_port=free_port(),
        proxy=proxy,
        proxy_api=f"http://127.0.0.1:{free_port()}",
        proxy_pid=str(layout.state / "proxy.pid"),
        db_url=f"sqlite:///{layout.state / 'jupyterhub.sqlite'}",
        cookie=str(layout.state / "jupyterhub_cookie_secret"),
        hub_pid=str(layout.state / "jupyterhub.pid"),
        password_file=str(password_file),
        users=set(instructors + students),
        instructor_group=f"formgrade-{course}",
        instructors=instructors,
        student_group=f"nbgrader-{course}",
        students=students,
        home_template=str(layout.root / "users" / "{username}" / "home"),
        singleuser=str(singleuser),
        args=["--allow-root"] if os.geteuid() == 0 else [],
        config_template=str(layout.root / "users" / "{username}" / "config"),
    )
    layout.config.write_text(text)
    return url


# ----------------------------------------------------------------------------------------------
# Running the hub


def _become_subreaper() -> None:
    """Adopt our descendants' orphans (Linux), so that stopping finds every process we started."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(36, 1)  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        pass


def _wait_healthy(url: str, hub: subprocess.Popen, log: Path) -> None:
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline:
        if hub.poll() is not None:
            tail = "\n".join(log.read_text(errors="replace").splitlines()[-20:])
            raise CourseError(f"jupyterhub stopped (exit {hub.returncode}); its log ends:\n{tail}")
        try:
            with urllib.request.urlopen(url + "hub/health", timeout=5) as response:
                if response.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            pass
        time.sleep(0.5)
    raise CourseError(f"jupyterhub did not answer {url}hub/health within {START_TIMEOUT:.0f} s")


def stop_tree(hub: subprocess.Popen, grace: float = STOP_GRACE) -> list[int]:
    """Stop the hub (SIGTERM: it stops its servers and proxy), then whatever is left.

    Returns the pids that had to be killed after the grace period (empty when the hub cleaned
    up after itself).
    """
    import psutil

    me = psutil.Process()
    if hub.poll() is None:
        hub.send_signal(signal.SIGTERM)
        try:
            hub.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            hub.kill()
            hub.wait()
    # As a subreaper we inherit the orphans of servers and kernels: give them a moment, then kill.
    left = me.children(recursive=True)
    for proc in left:
        try:
            proc.terminate()
        except psutil.NoSuchProcess:
            pass
    _, alive = psutil.wait_procs(left, timeout=5)
    for proc in alive:
        try:
            proc.kill()
        except psutil.NoSuchProcess:
            pass
    psutil.wait_procs(alive, timeout=5)
    return [p.pid for p in left]


def serve(layout: Layout, url: str, members: list[Member]) -> int:
    """Run jupyterhub until Ctrl-C or SIGTERM; stop it and every process it started."""
    _become_subreaper()
    log_path = layout.state / "jupyterhub.log"
    env = dict(os.environ)
    bin_dir = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join(
        [bin_dir, *(p for p in env.get("PATH", "").split(os.pathsep) if p)]
    )
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    with open(log_path, "ab") as log:
        hub = subprocess.Popen(
            [sys.executable, "-m", "jupyterhub", "-f", str(layout.config)],
            cwd=layout.state,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # Ctrl-C reaches us only: we stop the hub in order
        )
        try:
            _wait_healthy(url, hub, log_path)
            instructors = ", ".join(m.id for m in members if m.role == "instructor")
            n_students = sum(m.role == "student" for m in members)
            print(
                f"course hub: {url} (log in with a roster id and the password in "
                f"{layout.state / 'password'})\n"
                f"  instructors: {instructors}; {n_students} students; exchange: "
                f"{layout.exchange}\n  log: {log_path}; Ctrl-C stops the hub",
                flush=True,
            )
            while stop["signal"] is None and hub.poll() is None:
                time.sleep(0.2)
        finally:
            killed = stop_tree(hub)
            for signum, handler in previous.items():
                signal.signal(signum, handler)
    if killed:
        print(f"course hub: killed {len(killed)} process(es) left after the hub", flush=True)
    if stop["signal"] is None:
        print(f"course hub: jupyterhub stopped by itself (exit {hub.returncode}); see {log_path}")
        return 1
    print("course hub: stopped", flush=True)
    return 0


# ----------------------------------------------------------------------------------------------
# Returning feedback


def _inline_mathjax(page: str) -> str:
    """The course's feedback pages load ``mathjax.js`` from beside them; a page fetched by a
    student stands alone, so the script goes inside it."""
    from course_lib.grading.pipeline import MATHJAX_COPY
    from course_lib.site.mathjax import MathJaxError, mathjax_path

    loader = f'<script src="{MATHJAX_COPY}"></script>'
    if loader not in page:
        return page
    try:
        code = mathjax_path().read_text(encoding="utf-8").replace("</script", "<\\/script")
    except MathJaxError:
        return page
    return page.replace(loader, f"<script>\n{code}\n</script>", 1)


def return_feedback(lab: str, grades: Path, course: Path) -> tuple[list[str], list[str]]:
    """Release the feedback pages of ``course autograde`` (``GRADES/feedback/<student>.html``)
    to the exchange, where each student's Fetch Feedback finds their own.

    nbgrader's ``release_feedback`` takes ``COURSE/feedback/<student>/<LAB>/<LAB>.html`` with the
    ``timestamp.txt`` and ``submission_secret.txt`` that ``nbgrader collect`` copied into
    ``COURSE/submitted/<student>/<LAB>/``; it names the released page by a hash of that secret
    (which only the student's own submission holds), so nobody else can fetch it.

    Returns (students released, one line for each collected student left without feedback).
    """
    from course_lib.grading.pipeline import nbgrader_command, safe_name

    submitted = course / "submitted"
    if not submitted.is_dir():
        raise CourseError(f"no submitted/ in {course}: run nbgrader collect {lab} there first")
    if not (grades / "feedback").is_dir():
        raise CourseError(
            f"no feedback/ in {grades}: run course autograde {lab} ... --out {grades}"
        )
    released, missing = [], []
    for student_dir in sorted(p for p in submitted.iterdir() if p.is_dir()):
        student = student_dir.name
        source = student_dir / lab
        page = grades / "feedback" / f"{safe_name(student)}.html"
        keys = [source / "timestamp.txt", source / "submission_secret.txt"]
        if not page.is_file():
            missing.append(f"{student}: no feedback page {page}")
            continue
        if not all(k.is_file() for k in keys):
            missing.append(f"{student}: {source} has no timestamp.txt or submission_secret.txt")
            continue
        dest = course / "feedback" / student / lab
        dest.mkdir(parents=True, exist_ok=True)
        for key in keys:
            shutil.copy(key, dest / key.name)
        (dest / f"{lab}.html").write_text(_inline_mathjax(page.read_text(encoding="utf-8")))
        released.append(student)
    if released:
        result = subprocess.run(
            [*nbgrader_command(), "release_feedback", lab],
            cwd=course,
            capture_output=True,
            text=True,
            check=False,
        )
        if result.returncode != 0:
            raise CourseError(f"nbgrader release_feedback failed:\n{result.stdout}{result.stderr}")
    return released, missing


# ----------------------------------------------------------------------------------------------
# The command


def add_parser(sub) -> None:
    hub = sub.add_parser(
        "hub",
        help="start a JupyterHub for a class on 127.0.0.1 (a trial on one machine)",
        description=(
            "Start JupyterHub on 127.0.0.1 for the users of ROSTER (CSV: id,name,role with role "
            "instructor or student), with nbgrader's exchange: instructors get the course tools "
            "and an nbgrader course folder ~/course, students the Assignments tab. A trial: one "
            "shared password, every server a process of this user (docs/hub.md says what to "
            "change for a real class). Ctrl-C stops the hub and every process it started. "
            "With --return-feedback, release feedback instead (run by an instructor)."
        ),
    )
    hub.add_argument("--roster", type=Path, default=None, help="CSV file: id,name,role")
    hub.add_argument(
        "--dir",
        type=Path,
        default=Path("course_output/hub"),
        help="the class's folder: config, state, exchange, homes (default: course_output/hub)",
    )
    hub.add_argument("--port", type=int, default=8000, help="port on 127.0.0.1 (default: 8000)")
    hub.add_argument(
        "--password",
        default=os.environ.get("COURSE_HUB_PASSWORD"),
        help=(
            "the class's shared password, 8 characters or more (default: $COURSE_HUB_PASSWORD, "
            "else one generated into DIR/state/password)"
        ),
    )
    hub.add_argument(
        "--return-feedback",
        type=Path,
        default=None,
        metavar="GRADES",
        help=(
            "do not start a hub: release the feedback pages of `course autograde ... --out "
            "GRADES` to the exchange (with --lab; in the nbgrader course folder, --course)"
        ),
    )
    hub.add_argument("--lab", default=None, help="with --return-feedback: the lab")
    hub.add_argument(
        "--course",
        type=Path,
        default=Path("."),
        help="with --return-feedback: the nbgrader course folder (default: the current folder)",
    )


def cmd_hub(args) -> int:
    if args.return_feedback is not None:
        from course_lib.grading.pipeline import resolve_lab

        if not args.lab:
            raise CourseError("--return-feedback needs --lab LAB")
        lab = resolve_lab(args.lab)
        released, missing = return_feedback(
            lab, args.return_feedback.resolve(), args.course.resolve()
        )
        for line in missing:
            print(f"no feedback: {line}")
        print(f"feedback on {lab} released to {len(released)} student(s): {', '.join(released)}")
        return 0 if not missing else 1
    if args.roster is None:
        raise CourseError("--roster CSV is required (id,name,role)")
    from course_lib.grading.pipeline import course_root

    members = read_roster(args.roster)
    if not any(m.role == "instructor" for m in members):
        raise CourseError(f"roster {args.roster} lists no instructor")
    if not 0 < args.port < 65536:
        raise CourseError(f"--port must be between 1 and 65535, got {args.port}")
    layout = Layout(args.dir.resolve())
    url = write_hub_config(
        layout,
        members,
        course_id(course_root()),
        roster=args.roster.resolve(),
        port=args.port,
        password=args.password,
    )
    return serve(layout, url, members)
