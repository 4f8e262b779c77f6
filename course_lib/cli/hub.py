"""``course hub``: a real JupyterHub on 127.0.0.1 for one class, for a trial on one machine.

What it starts, and why each piece (``docs/hub.md`` says what to change for a real class):

- **JupyterHub** (PyPI) behind **configurable-http-proxy** (npm, installed by ``make hub`` under
  ``.venv/hub-node/``), every port on 127.0.0.1.
- **Users from a roster** (CSV: ``id,name,role``, role ``instructor`` or ``student``): they are
  the hub's allowed users, and the two nbgrader course groups (``formgrade-COURSE`` for the
  instructors, ``nbgrader-COURSE`` for the students, nbgrader's naming for a shared hub).
- **A shared-password authenticator** (JupyterHub's ``SharedPasswordAuthenticator``): any roster
  id with the class password. Trial only: anyone who has the password can log in as anyone.
- **JupyterHub's SimpleLocalProcessSpawner**, each user's server a process with a home of its
  own in the class's folder; no system account is created, and nothing on the machine outside
  that folder changes. An instructor's server runs as the hub's user. **A student's server runs
  jailed** (``--isolation jail``, the default when the hub runs as root; :mod:`course_lib.cli.hub_jail`):
  in bubblewrap, as a uid of the student's own (kept in ``state/uids.json``), seeing the system,
  the Python installation, the **student edition** of the course (built into ``DIR/edition/`` at
  each start, first on its ``PYTHONPATH``), its own home and nbgrader's exchange, where nbgrader's
  Unix permissions then hold between students. Not the repository (``solutions/``, ``graders/``,
  ``.git``), not another user's home, not the instructor's course folder or the hub's state, not
  another user's processes. ``--isolation none`` (the only choice when the hub is not root) runs
  every server as the hub's user: the hub's HTTP routes and each server's file API still keep
  users apart, but a student's kernel can read anything the hub's user can.
  nbgrader normally takes a student's id from the Unix account; here every student's own
  nbgrader config pins it (``CourseDirectory.student_id``), in a folder the student cannot write.
  For a real class: system accounts (LocalProcessSpawner, SystemdSpawner) or containers
  (DockerSpawner, KubeSpawner), see docs/hub.md.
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
    edition/               the student edition the students' servers run (rebuilt at each start)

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
ISOLATIONS = ("jail", "none")
# Jailed students' uids: no account on the machine has them (checked); the jail's own passwd
# names them. Far above the grading sandbox's uids (course_lib.grading.sandbox.UID_BASE).
STUDENT_UID_BASE = 1_900_000_000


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


def write_user_config(
    layout: Layout, member: Member, course: str, bin_dir: Path, uids_file: Path | None = None
) -> None:
    """The user's ``JUPYTER_CONFIG_DIR``: which nbgrader tools their server has, and nbgrader's
    settings (exchange and course; a student's id); formgrader's course folder for an instructor.

    ``uids_file`` (jailed students): an instructor's ``nbgrader collect`` then takes a student's
    submissions only from files their own uid made (:mod:`course_lib.cli.hub_exchange`).
    """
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
        # No server runs as an account of the student's name (a jail's uid has none on the
        # machine): nbgrader would take another name. The hub's login name is pinned instead.
        lines.append(f"c.CourseDirectory.student_id = {member.id!r}")
    elif uids_file is not None:
        lines.append(
            'c.ExchangeFactory.collect = "course_lib.cli.hub_exchange.OwnerCheckedCollect"'
        )
        lines.append(f"c.OwnerCheckedCollect.uids_file = {str(uids_file)!r}")
    (config / "nbgrader_config.py").write_text("\n".join(lines) + "\n")
    # jupyter_core's one-time migration of IPython-era files writes this marker on first use;
    # a jailed student's config folder is read-only, so it is there from the start.
    (config / "migrated").touch()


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


def jail_reason() -> str | None:
    """None if students' servers can be jailed here (root, bwrap, setpriv), else why not."""
    if os.geteuid() != 0:
        return "the hub is not running as root (a jail runs each student as a uid of their own)"
    for tool, hint in (("bwrap", "apt-get install bubblewrap"), ("setpriv", "util-linux")):
        if shutil.which(tool) is None:
            return f"{tool} not found ({hint})"
    return None


def student_uids(layout: Layout, students: list[str]) -> dict[str, int]:
    """Each student's uid, kept in ``state/uids.json`` across restarts (their files stay theirs).

    Raises :class:`CourseError` if an account of the machine already has one of them.
    """
    import pwd

    path = layout.state / "uids.json"
    uids: dict[str, int] = json.loads(path.read_text()) if path.is_file() else {}
    for student in students:
        if student not in uids:
            uids[student] = max(uids.values(), default=STUDENT_UID_BASE - 1) + 1
    for student in students:
        try:
            taken = pwd.getpwuid(uids[student]).pw_name
        except KeyError:
            continue
        raise CourseError(f"uid {uids[student]} of {student} ({path}) is {taken}'s on this machine")
    path.write_text(json.dumps(uids, indent=2) + "\n")
    return {student: uids[student] for student in students}


def _own(tree: Path, uid: int) -> None:
    """``chown -R uid:uid tree`` (a jailed student's home: theirs alone, mode 0700)."""
    os.chown(tree, uid, uid)
    tree.chmod(0o700)
    for folder, dirs, files in os.walk(tree):
        for name in dirs + files:
            os.lchown(os.path.join(folder, name), uid, uid)


def write_jail(layout: Layout, member: Member, uid: int, edition: Path) -> list[str]:
    """Write the jail of a student's server (:mod:`course_lib.cli.hub_jail`); return the command
    that starts a server in it (the single-user server's own command follows)."""
    jail = layout.state / "jail" / member.id
    jail.mkdir(parents=True, exist_ok=True)
    home = layout.home(member.id)
    _own(home, uid)
    (jail / "passwd").write_text(
        f"root:x:0:0:root:/root:/bin/false\n{member.id}:x:{uid}:{uid}:{member.name}:{home}:"
        "/bin/bash\n"
    )
    (jail / "group").write_text(f"root:x:0:\n{member.id}:x:{uid}:\n")
    python_home = [
        Path(sys.prefix),
        Path(sys.base_prefix),
        Path(sys.executable).resolve().parents[1],
    ]
    readonly = []
    for path in [*python_home, edition, layout.user_config(member.id)]:
        path = str(path.resolve())
        if path not in readonly:
            readonly.append(path)
    config = {
        "bwrap": shutil.which("bwrap"),
        "setpriv": shutil.which("setpriv"),
        "uid": uid,
        "gid": uid,
        "home": str(home),
        "readonly": readonly,
        "writable": [str(home), str(layout.exchange)],
        "passwd": str(jail / "passwd"),
        "group": str(jail / "group"),
        "env": {"PYTHONPATH": str(edition)},
    }
    (jail / "jail.json").write_text(json.dumps(config, indent=2) + "\n")
    return [sys.executable, "-m", "course_lib.cli.hub_jail", str(jail / "jail.json"), "--"]


def write_edition(layout: Layout, root: Path) -> Path:
    """The student edition the students' servers run, rebuilt into ``DIR/edition/``."""
    from course_lib.grading.edition import build_student_edition

    edition = layout.root / "edition"
    if edition.exists():
        shutil.rmtree(edition)
    build_student_edition(edition, root, inside_ok=True)
    for folder, _dirs, _files in os.walk(edition):
        os.chmod(folder, 0o755)
    return edition


HUB_CONFIG = '''\
"""JupyterHub configuration of a class, generated by `course hub` from {roster}.

Rewritten at each start of `course hub`: change the roster or the command's options, not this
file. A trial on one machine: shared password, SimpleLocalProcessSpawner, students' servers
{isolation_note} (see docs/hub.md for a real deployment).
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

# Servers: processes of the hub's user (students': jailed, see JAILS), each with its own home
# and Jupyter config folder.
c.JupyterHub.spawner_class = "simple"
c.SimpleLocalProcessSpawner.home_dir_template = {home_template!r}
c.Spawner.cmd = [{singleuser!r}]
c.Spawner.args = {args!r}
c.Spawner.default_url = "/lab"
c.Spawner.start_timeout = 120
c.Spawner.http_timeout = 90
c.Spawner.environment = {{"COURSE_PROGRESS": "0", "MPLBACKEND": "Agg"}}
CONFIG_TEMPLATE = {config_template!r}
HOME_TEMPLATE = {home_template!r}
SINGLEUSER = {singleuser!r}
# Students' servers start in a jail of their own (course_lib/cli/hub_jail.py); empty: none.
JAILS = {jails!r}


def per_user(spawner):
    """Each server reads its own JUPYTER_CONFIG_DIR (its role's nbgrader tools and settings, not
    writable by a jailed student): JupyterLab's own settings go to the user's home."""
    name = spawner.user.name
    lab = HOME_TEMPLATE.format(username=name) + "/.jupyter/lab"
    spawner.environment = dict(
        spawner.environment,
        JUPYTER_CONFIG_DIR=CONFIG_TEMPLATE.format(username=name),
        JUPYTERLAB_SETTINGS_DIR=lab + "/user-settings",
        JUPYTERLAB_WORKSPACES_DIR=lab + "/workspaces",
    )
    if name in JAILS:
        spawner.cmd = JAILS[name] + [SINGLEUSER]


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
    isolation: str = "none",
) -> str:
    """Write the class's folder and its ``jupyterhub_config.py``; return the hub's URL.

    ``isolation``: ``"jail"`` (each student's server in a jail of its own, as a uid of its own;
    the hub must be root) or ``"none"`` (every server a process of the hub's user).
    """
    from course_lib.grading.pipeline import course_root

    root = course_root()
    bin_dir = Path(sys.executable).parent
    singleuser = bin_dir / "jupyterhub-singleuser"
    if not singleuser.is_file():
        raise CourseError(f"{singleuser} not found: install jupyterhub (make hub)")
    proxy = proxy_command()
    if isolation not in ISOLATIONS:
        raise CourseError(f"--isolation must be one of {', '.join(ISOLATIONS)}, got {isolation!r}")
    if isolation == "jail" and (reason := jail_reason()) is not None:
        raise CourseError(f"--isolation jail: {reason}")
    for folder in (layout.state, layout.exchange):
        folder.mkdir(parents=True, exist_ok=True)
    layout.state.chmod(0o700)
    # nbgrader wants the exchange's root writable by all (0777); the sticky bit keeps anybody
    # from removing what another made there.
    layout.exchange.chmod(0o1777)
    password_file = layout.state / "password"
    if password is not None:
        if len(password) < 8:
            raise CourseError("--password must have at least 8 characters")
        password_file.write_text(password + "\n")
    elif not password_file.is_file():
        password_file.write_text(secrets.token_urlsafe(12) + "\n")
    password_file.chmod(0o600)
    instructors = sorted(m.id for m in members if m.role == "instructor")
    students = sorted(m.id for m in members if m.role == "student")
    uids = student_uids(layout, students) if isolation == "jail" else {}
    uids_file = layout.state / "uids.json" if uids else None
    for member in members:
        layout.home(member.id).mkdir(parents=True, exist_ok=True)
        write_user_config(layout, member, course, bin_dir, uids_file)
        if member.role == "instructor":
            write_course_folder(layout, member.id, root)
            layout.home(member.id).parent.chmod(0o700)  # the course folder: grades, sources
    jails: dict[str, list[str]] = {}
    if uids:
        edition = write_edition(layout, root)
        for member in members:
            if member.role == "student":
                jails[member.id] = write_jail(layout, member, uids[member.id], edition)
    url = f"http://127.0.0.1:{port}/"
    text = HUB_CONFIG.format(
        isolation_note="jailed" if jails else "as the hub's user (no jail)",
        jails=jails,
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
    layout.config.chmod(0o600)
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
            "and an nbgrader course folder ~/course, students the Assignments tab, each in a jail "
            "of their own (--isolation). A trial: one shared password (docs/hub.md says what to "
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
    hub.add_argument(
        "--isolation",
        choices=ISOLATIONS,
        default=None,
        help=(
            "jail: each student's server in bubblewrap, as a uid of its own, seeing only the "
            "student edition, its home and the exchange (needs root); none: every server a "
            "process of this user (default: jail when run as root, else none)"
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
    isolation = args.isolation or ("jail" if os.geteuid() == 0 else "none")
    if isolation == "none":
        print(
            "course hub: --isolation none: every server runs as this user; a student's kernel "
            "can read whatever this user can (a trial only)",
            flush=True,
        )
    url = write_hub_config(
        layout,
        members,
        course_id(course_root()),
        roster=args.roster.resolve(),
        port=args.port,
        password=args.password,
        isolation=isolation,
    )
    return serve(layout, url, members)
