"""A bubblewrap sandbox for the kernel that runs one submission while nbgrader autogrades it.

nbgrader executes a notebook through nbclient, which starts a kernel from a kernelspec. This module
writes a kernelspec (``course-sandbox``) whose kernel is started by ``bwrap``
(:mod:`course_lib.grading.sandbox_launcher`), so that the student's code and the test cells run:

- without network (own network namespace: only a loopback nobody else is on);
- in their own pid namespace (they cannot see or signal nbgrader or any other process);
- as an unprivileged uid of their own when grading runs as root (so that the process limit holds:
  Linux does not apply ``RLIMIT_NPROC`` to root);
- in a private copy of the submission's folder with a private ``$HOME`` (one tmpfs of
  ``Limits.bytes_written`` bytes) and a private ``/tmp`` (``Limits.tmp_bytes``): the only writable
  places. Everything else is either
  absent (other submissions, the gradebook, ``solutions/``, the instructor's home, the repository)
  or bound read-only (``/usr``, the few ``/etc`` files Python needs, the Python installation, the
  venv, ``course_lib/`` and ``graders/``);
- under per-process limits: memory, processes, bytes per file, CPU seconds.

The kernel talks to nbclient over ZMQ ``ipc`` sockets (files, which cross network namespaces) bound
inside the sandbox's tmpfs; the host reaches them through ``/proc/<sandbox pid>/root``.

An audit hook in the kernel journals what the sandbox refused (network calls, opens outside the
allowed roots, signals to processes outside the kernel); :meth:`Sandbox.status` turns the journal and
the autograded notebook's errors into one status for the grade. Use::

    with prepare(course_dir, Limits(), default_readonly(root)) as box:
        subprocess.run([... "autograde", ..., *box.nbgrader_args], env={**os.environ, **box.env})
        status = box.status(autograded_notebook)  # None, or e.g. "sandbox: memory limit"
"""

from __future__ import annotations

import errno
import functools
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path

import nbformat

KERNEL_NAME = "course-sandbox"
LAUNCHER = Path(__file__).with_name("sandbox_launcher.py")
INSTALL_HINT = "install bubblewrap (as root: apt-get install bubblewrap, or run make)"
GiB = 1024**3
MiB = 1024**2

# /etc files that Python, numpy, torch and matplotlib read; nothing else of /etc is visible.
ETC_FILES = (
    "/etc/ld.so.cache",
    "/etc/ld.so.conf",
    "/etc/ld.so.conf.d",
    "/etc/localtime",
    "/etc/alternatives",
    "/etc/fonts",
    "/etc/nsswitch.conf",
    "/etc/hosts",
    "/etc/mime.types",
)
# Variables of nbgrader's environment the kernel keeps (besides every COURSE_* one).
PASS_ENV = (
    "MPLBACKEND",
    "PYTHONHASHSEED",
    "PYTHONWARNINGS",
    "NBGRADER_EXECUTION",
    "LANG",
    "COURSE_GRADING_SEED",  # the submission's grading seed (hidden checks draw from it)
    "COURSE_PROGRESS",
    "PYTHONPATH",  # the repository root, where the instructor's graders package is
    # which SIMD kernels and how many threads numpy, BLAS and torch use: CI grades on two CPU
    # paths (the Makefile's test-second-cpu), and the kernel must take the path it is given
    "ATEN_CPU_CAPABILITY",
    "NPY_DISABLE_CPU_FEATURES",
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
)

_uids = itertools.count()
_uid_lock = threading.Lock()


class SandboxError(Exception):
    """The sandbox cannot be set up (one line, says what to do)."""


@dataclass(frozen=True)
class Limits:
    """Resource limits of a sandboxed kernel; each applies to every process of the sandbox.

    Attributes:
        memory_bytes: limit of each process's data segment (``RLIMIT_DATA``: heap and private
            anonymous maps, which is where numpy and torch allocate), bytes.
        address_space_bytes: limit of each process's address space (``RLIMIT_AS``), bytes; looser
            than ``memory_bytes`` because it also counts the libraries and what threads reserve
            without using (torch + numpy + gymnasium: 0.63 GiB of address space, 0.22 GiB of
            data), and it bounds shared anonymous maps, which ``RLIMIT_DATA`` does not count.
        processes: processes and threads of the sandbox's uid (``RLIMIT_NPROC``); torch and
            OpenBLAS threads count.
        bytes_per_file: largest file a process may write (``RLIMIT_FSIZE``), bytes.
        bytes_written: size of the private tmpfs (the submission's copy and ``$HOME``): the bytes
            it can hold at once, bytes. Kept in memory, so it adds to the memory budget.
        tmp_bytes: size of the sandbox's own ``/tmp`` (a tmpfs too), bytes.
        shm_bytes: size of ``/dev/shm`` (multiprocessing's semaphores and shared arrays), bytes.
        cpu_seconds: CPU time of each process (``RLIMIT_CPU``): SIGXCPU at this, SIGKILL
            ``cpu_grace_seconds`` later (a handler for SIGXCPU cannot keep it alive).
    """

    memory_bytes: int = 6 * GiB
    address_space_bytes: int = 16 * GiB
    processes: int = 64
    bytes_per_file: int = 512 * MiB
    bytes_written: int = 1 * GiB
    tmp_bytes: int = 256 * MiB
    shm_bytes: int = 64 * MiB
    cpu_seconds: int = 1800
    cpu_grace_seconds: int = 5

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not isinstance(value, int) or value <= 0:
                raise ValueError(f"Limits.{name} must be a positive int, got {value!r}")


@functools.cache
def unavailable_reason() -> str | None:
    """None if bwrap can create a sandbox on this machine, else one line saying how to fix it."""
    bwrap = shutil.which("bwrap")
    if bwrap is None:
        return f"bwrap not found: {INSTALL_HINT}"
    argv = [bwrap, "--ro-bind", "/", "/", "--unshare-pid", "--unshare-net", "--die-with-parent"]
    if os.geteuid() != 0:
        argv.append("--unshare-user")
    try:
        run = subprocess.run([*argv, "true"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as error:
        return f"bwrap cannot run ({error}): {INSTALL_HINT}"
    if run.returncode != 0:
        first = (run.stderr.strip().splitlines() or ["no message"])[0]
        return (
            f"bwrap cannot create a sandbox here ({first}): unprivileged user namespaces must be "
            "allowed (sysctl kernel.unprivileged_userns_clone=1), or grade as root"
        )
    return None


def default_readonly(root: Path) -> list[Path]:
    """What a kernel of the course reads besides the system: the venv, Python, ``course_lib`` and
    ``graders`` of the repository ``root`` (when they exist)."""
    paths = [Path(sys.prefix), Path(sys.base_prefix), Path(sys.executable).resolve().parents[1]]
    paths += [Path(root) / "course_lib", Path(root) / "graders"]
    unique = []
    for path in paths:
        path = path.resolve()
        if path.exists() and path not in unique:
            unique.append(path)
    return unique


@dataclass
class Sandbox:
    """A prepared kernelspec and what the nbgrader subprocess needs to use it.

    Attributes:
        env: variables to add to nbgrader's environment (``JUPYTER_PATH``, ``JUPYTER_RUNTIME_DIR``).
        nbgrader_args: command-line options for ``nbgrader autograde``.
        journal: the file the kernel's attempted violations and its exit are written to.
        limits: the limits the kernel runs under.
        uid: the uid the kernel runs as when grading runs as root (None: the grader's own).
    """

    env: dict[str, str]
    nbgrader_args: list[str]
    journal: Path
    limits: Limits
    uid: int | None
    _short_dir: Path = field(repr=False)

    def records(self) -> list[dict]:
        """The journal's records (oldest first); unreadable lines are skipped."""
        if not self.journal.is_file():
            return []
        out = []
        for line in self.journal.read_text(errors="replace").splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
        return out

    def start_error(self) -> str | None:
        """bwrap's message if it could not start the sandbox (a set-up problem, not the student's)."""
        for r in self.records():
            if r.get("event") == "kernel.exit" and r.get("error"):
                return str(r["error"]).splitlines()[0]
        return None

    def kernel_cpu_seconds(self) -> float | None:
        """CPU time (s) of the kernel's busiest process, as the launcher last read it (None if
        the kernel never exited through the launcher). Unlike wall time, it does not grow when
        other gradings share the cores."""
        exits = [r for r in self.records() if r.get("event") == "kernel.exit"]
        return float(exits[-1].get("cpu_seconds") or 0.0) if exits else None

    def violations(self) -> list[str]:
        """What the submission tried that the sandbox refused, one line each, oldest first."""
        lines = []
        for r in self.records():
            kind = r.get("event")
            if kind in ("read outside", "write outside"):
                lines.append(f"{kind}: {r.get('path')}")
            elif kind == "network":
                lines.append(f"network: {r.get('call')} {r.get('address')}")
            elif kind == "signal outside":
                target = f"pid {r['pid']}" if "pid" in r else f"process group {r.get('pgid')}"
                lines.append(f"signal {r.get('signal')} to {target}")
        return lines

    def status(self, autograded: Path | None) -> str | None:
        """One status for the grade, or None when the submission hit nothing of the sandbox.

        ``autograded`` is the executed notebook (None if nbgrader wrote none).
        """
        return sandbox_status(self.records(), _error_outputs(autograded), self.limits)

    def close(self) -> None:
        """Remove the short-path folder of the socket link (the rest is in the course folder)."""
        shutil.rmtree(self._short_dir, ignore_errors=True)

    def __enter__(self) -> Sandbox:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def prepare(course_dir: Path, limits: Limits, readonly: list[Path]) -> Sandbox:
    """Write the ``course-sandbox`` kernelspec for one private nbgrader course folder.

    Args:
        course_dir: the private course folder of one submission; the kernelspec, the launcher's
            configuration and the journal go in ``course_dir/.sandbox`` (never visible inside).
        limits: resource limits of the kernel.
        readonly: folders and files bound read-only at the same path (see
            :func:`default_readonly`); the system's ``/usr`` and ``/lib*`` always are.

    Raises:
        SandboxError: bwrap is unavailable (see :func:`unavailable_reason`).
    """
    reason = unavailable_reason()
    if reason:
        raise SandboxError(reason)
    course_dir = Path(course_dir).resolve()
    base = course_dir / ".sandbox"
    spec_dir = base / "jupyter" / "kernels" / KERNEL_NAME
    runtime = base / "runtime"
    spec_dir.mkdir(parents=True, exist_ok=True)
    runtime.mkdir(exist_ok=True)
    # A unix socket's path has at most 107 bytes: the link to the sandbox's sockets is short.
    short = Path(tempfile.mkdtemp(prefix="sbx-", dir="/tmp"))
    if os.geteuid() == 0:
        uid = gid = _fresh_uid()
    else:
        uid = gid = None
    inside_uid = uid if uid is not None else os.getuid()
    inside_gid = gid if gid is not None else os.getgid()
    (base / "passwd").write_text(
        f"root:x:0:0:root:/root:/bin/false\n"
        f"student:x:{inside_uid}:{inside_gid}:student:/sandbox/home:/bin/false\n"
    )
    (base / "group").write_text(f"root:x:0:\nstudent:x:{inside_gid}:\n")
    bound = [str(Path(p).resolve()) for p in readonly if Path(p).exists()]
    if str(LAUNCHER) not in bound and not any(LAUNCHER.is_relative_to(p) for p in bound):
        bound.append(str(LAUNCHER))
    python = str(Path(sys.executable).absolute())
    config = {
        "bwrap": shutil.which("bwrap"),
        "python": python,
        "launcher": str(LAUNCHER),
        "config_path": str(base / "config.json"),
        "journal": str(base / "journal.jsonl"),
        "ipc_link": str(short / "ipc"),
        "drop_to_uid": uid,
        "drop_to_gid": gid,
        "readonly": bound,
        "etc": list(ETC_FILES),
        "passwd": str(base / "passwd"),
        "group": str(base / "group"),
        "limits": asdict(limits),
        "env": _kernel_env(python),
        "pass_env": list(PASS_ENV),
    }
    (base / "config.json").write_text(json.dumps(config, indent=1))
    (base / "journal.jsonl").write_text("")
    kernel = {
        "argv": [python, "-s", "-B", str(LAUNCHER), "outside", config["config_path"]]
        + ["-f", "{connection_file}"],
        "display_name": "Python 3 (course sandbox)",
        "language": "python",
        "interrupt_mode": "message",  # SIGINT cannot cross into the sandbox's pid namespace
        "metadata": {"debugger": False},
    }
    (spec_dir / "kernel.json").write_text(json.dumps(kernel, indent=1))
    env = {
        "JUPYTER_PATH": os.pathsep.join(
            [str(base / "jupyter"), *filter(None, [os.environ.get("JUPYTER_PATH")])]
        ),
        "JUPYTER_RUNTIME_DIR": str(runtime),
    }
    args = [
        f"--Execute.kernel_name={KERNEL_NAME}",
        "--KernelManager.transport=ipc",
        f"--KernelManager.ip={short / 'ipc' / 'k'}",
    ]
    return Sandbox(env, args, base / "journal.jsonl", limits, uid, short)


UID_BASE = 200_000
UIDS_PER_PROCESS = 128  # sandboxes alive at once in one grading process, at the most


def _fresh_uid(pid: int | None = None) -> int:
    """An uid no other sandbox alive on this machine uses (process limits count per uid).

    Distinct for every grading process (its pid, whole: pid_max is at most 2^22, so the range
    ends below 2^31) and for its sandboxes (a counter, cycling past :data:`UIDS_PER_PROCESS`
    sandboxes, far more than a process runs at once).
    """
    with _uid_lock:
        n = next(_uids)
    pid = os.getpid() if pid is None else pid
    return UID_BASE + pid * UIDS_PER_PROCESS + n % UIDS_PER_PROCESS


def _kernel_env(python: str) -> dict[str, str]:
    """The kernel's whole environment (besides PASS_ENV): every cache inside the private area."""
    home = "/sandbox/home"
    return {
        "HOME": home,
        "USER": "student",
        "LOGNAME": "student",
        "PATH": f"{Path(python).parent}:/usr/local/bin:/usr/bin:/bin",
        "TMPDIR": "/tmp",
        "LANG": "C.UTF-8",
        "MPLCONFIGDIR": f"{home}/.config/matplotlib",
        "NUMBA_CACHE_DIR": "/tmp/numba",
        "XDG_CACHE_HOME": f"{home}/.cache",
        "XDG_CONFIG_HOME": f"{home}/.config",
        "IPYTHONDIR": f"{home}/.ipython",
        "JUPYTER_CONFIG_DIR": f"{home}/.jupyter",
        "JUPYTER_DATA_DIR": f"{home}/.local/share/jupyter",
        "JUPYTER_RUNTIME_DIR": f"{home}/.local/share/jupyter/runtime",
        "TORCH_HOME": f"{home}/.cache/torch",
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "PYTHONDONTWRITEBYTECODE": "1",
    }


# ------------------------------------------------------------------------------------------
# Status


def _error_outputs(notebook: Path | None) -> list[tuple[str, str]]:
    """(ename, evalue) of every error output of an executed notebook."""
    if notebook is None or not Path(notebook).is_file():
        return []
    try:
        nb = nbformat.read(notebook, as_version=4)
    except Exception:  # a notebook nbgrader could not finish writing
        return []
    return [
        (str(o.get("ename", "")), str(o.get("evalue", "")))
        for cell in nb.cells
        for o in cell.get("outputs", [])
        if o.get("output_type") == "error"
    ]


def _errno_of(evalue: str) -> int | None:
    """The errno in an OSError's message ``[Errno 28] No space left on device``."""
    if evalue.startswith("[Errno "):
        number = evalue[7:].split("]", 1)[0]
        if number.isdigit():
            return int(number)
    return None


def _process_limit_hit(records: list[dict], limits: Limits) -> bool:
    """Whether the journal shows the process limit reached: as many process creations as the
    limit (a fork bomb, even when nbgrader could not finish the cell), or the launcher's count of
    tasks alive at once (sampled every 0.2 s from outside the sandbox) within two of it, for a
    bomb whose copies of the kernel kept nbgrader waiting and said nothing else (two allows for
    tasks that ended between the fork's failure and the sample)."""
    calls = sum(1 for r in records if r.get("event") == "process")
    peak = max(
        (int(r.get("tasks_peak") or 0) for r in records if r.get("event") == "kernel.exit"),
        default=0,
    )
    return calls >= limits.processes or peak >= limits.processes - 2


def sandbox_status(
    records: list[dict], errors: list[tuple[str, str]], limits: Limits
) -> str | None:
    """One status from the journal's ``records`` and a notebook's ``errors`` (ename, evalue).

    What the submission tried comes first (network, files outside, signals), then the limit it hit
    (memory, processes, bytes written, CPU). None when neither happened. Once the process limit
    is hit, what the kernel's forked copies did is its consequence, not the attempt (CI saw a
    fork bomb journal reads of ``_zmq.py``, pyzmq's source by its relative name, as its copies
    failed). Those records stay in the notes.
    """
    bomb = _process_limit_hit(records, limits)
    for r in records:
        if bomb and r.get("forked"):
            continue
        kind = r.get("event")
        if kind == "network":
            return "sandbox: network"
        if kind in ("read outside", "write outside"):
            return "sandbox: file access outside the submission"
        if kind == "signal outside":
            return "sandbox: signal to a process outside the kernel"
    if bomb:
        return "sandbox: process limit"
    # Process creation the submission asked for: a fork, or many subprocesses (the kernel itself
    # starts one to three at start-up).
    calls = [r.get("call") for r in records if r.get("event") == "process"]
    forked = any(c in ("os.fork", "os.forkpty", "os.posix_spawn") for c in calls)
    forked = forked or calls.count("subprocess.Popen") >= 10
    for ename, evalue in errors:
        number = _errno_of(evalue)
        if ename == "MemoryError" or "can't allocate memory" in evalue:
            return "sandbox: memory limit"
        if number == errno.EAGAIN and forked:
            return "sandbox: process limit"
        if number in (errno.EFBIG, errno.ENOSPC, errno.EDQUOT):
            return "sandbox: write limit"
    for r in records:
        if r.get("event") != "kernel.exit":
            continue
        code, cpu = r.get("code"), float(r.get("cpu_seconds") or 0)
        killed = {128 + signal.SIGXCPU, -signal.SIGXCPU, 128 + signal.SIGKILL, -signal.SIGKILL}
        if code in killed and cpu >= limits.cpu_seconds - 2.0:  # CPU is read once a second
            return "sandbox: cpu limit"
    return None
