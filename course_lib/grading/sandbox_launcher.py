"""The program a sandboxed kernel's kernelspec runs; see :mod:`course_lib.grading.sandbox`.

It runs twice, as a standalone script (it imports nothing from ``course_lib``, so that nothing of
the course is imported before the student's code and the sandbox need not bind the repository):

``outside CONFIG -f CONNECTION_FILE [ARGS...]``
    started by jupyter_client in the notebook's folder. Starts ``bwrap`` with the mounts and
    namespaces of CONFIG, forwards the kernel's journal (a pipe) into the journal file, links the
    sandbox's socket folder where the client expects the ZMQ ``ipc`` sockets, and exits with the
    kernel's status (recorded in the journal too).
``inside JOURNAL_FD CONFIG CONNECTION_FILE [ARGS...]``
    run by bwrap inside the sandbox (no network, own pid namespace; as root only until it drops
    to the sandbox's uid, when grading runs as root). Copies the submission folder into the
    sandbox's private tmpfs, sets the resource limits, drops to the sandbox's unprivileged uid,
    installs an audit hook that writes attempted violations to the journal, and runs
    ``ipykernel_launcher`` in the same process (so that the hook stays installed).

Why the sockets go through ``/proc/PID/root``: the kernel binds its ``ipc`` sockets inside its
private tmpfs (so that no folder of the host is writable from inside); the host reaches them
through the sandbox's root as seen from the host, ``/proc/<pid of the sandbox's init>/root``.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time

SANDBOX = "/sandbox"  # the private tmpfs inside the sandbox
SOURCE = SANDBOX + "/.submission"  # the submission folder, bound read-only, copied to WORK
WORK = SANDBOX + "/work"
HOME = SANDBOX + "/home"
IPC = SANDBOX + "/ipc"
CONNECTION = SANDBOX + "/connection.json"
MAX_JOURNAL_BYTES = 256 * 1024
MAX_EVENTS_PER_KIND = 20


def _load(config_path: str) -> dict:
    with open(config_path) as f:
        return json.load(f)


# ------------------------------------------------------------------------------------------
# Outside


def _bwrap_argv(config: dict, submission: str) -> list[str]:
    """The bwrap command line: namespaces, mounts, environment (no command)."""
    limits = config["limits"]
    argv = [config["bwrap"], "--die-with-parent", "--new-session", "--clearenv"]
    argv += ["--unshare-pid", "--unshare-net", "--unshare-ipc", "--unshare-uts"]
    argv += ["--unshare-cgroup-try", "--hostname", "sandbox"]
    if config["drop_to_uid"] is None:  # not root: a user namespace is how bwrap works at all
        argv += ["--unshare-user", "--disable-userns"]
    else:  # root: no user namespace, the launcher drops to an unprivileged uid itself
        argv += ["--cap-drop", "ALL"]
        argv += [a for cap in ("SETUID", "SETGID", "CHOWN") for a in ("--cap-add", f"CAP_{cap}")]
    # /tmp first: a read-only bind below /tmp (a repository in /tmp) then lands on this tmpfs.
    argv += ["--size", str(limits["tmp_bytes"]), "--tmpfs", "/tmp"]
    argv += system_binds(("/usr", "/lib", "/lib64", "/lib32", "/bin", "/sbin"))
    for path in config["etc"]:
        argv += ["--ro-bind-try", path, path]
    argv += [
        "--ro-bind",
        config["passwd"],
        "/etc/passwd",
        "--ro-bind",
        config["group"],
        "/etc/group",
    ]
    for path in config["readonly"]:
        argv += ["--ro-bind", path, path]
    argv += open_parents(config["readonly"] + config["etc"] + ["/usr", "/etc/passwd"])
    argv += ["--proc", "/proc", "--dev", "/dev"]
    argv += ["--size", str(limits["shm_bytes"]), "--tmpfs", "/dev/shm"]
    argv += ["--size", str(limits["bytes_written"]), "--tmpfs", SANDBOX]
    argv += ["--ro-bind", submission, SOURCE]
    argv += ["--ro-bind", config["config_path"], SANDBOX + "/.config.json"]
    for name, value in config["env"].items():
        argv += ["--setenv", name, value]
    for name in config["pass_env"]:
        if name in os.environ:
            argv += ["--setenv", name, os.environ[name]]
    for name, value in os.environ.items():
        if name.startswith("COURSE_"):
            argv += ["--setenv", name, value]
    return argv


def system_binds(paths) -> list[str]:
    """bwrap arguments that show each system folder of ``paths`` read-only (a symbolic link, as
    ``/lib`` on a merged-/usr system, as the same link); absent ones are left out."""
    argv = []
    for path in paths:
        if os.path.islink(path):
            argv += ["--symlink", os.readlink(path), path]
        elif os.path.isdir(path):
            argv += ["--ro-bind", path, path]
    return argv


def open_parents(bound: list[str]) -> list[str]:
    """``--chmod 0755`` for the folders bwrap creates above each bind (it makes them 0700)."""
    parents = set()
    for path in bound:
        parent = os.path.dirname(path)
        while parent not in ("/", "") and not any(
            parent == b or parent.startswith(b.rstrip("/") + "/") for b in bound
        ):
            parents.add(parent)
            parent = os.path.dirname(parent)
    return [a for parent in sorted(parents) for a in ("--chmod", "0755", parent)]


def _set_pdeathsig() -> None:
    """Die (SIGKILL) when the parent (nbgrader's kernel manager) dies, so nothing is orphaned."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _outside(config_path: str, args: list[str]) -> int:
    config = _load(config_path)
    if len(args) < 2 or args[0] != "-f":
        sys.exit("usage: sandbox_launcher.py outside CONFIG -f CONNECTION_FILE [ARGS...]")
    connection, extra = args[1], args[2:]
    _set_pdeathsig()
    journal_path = config["journal"]
    read_end, write_end = os.pipe()
    info_read, info_write = os.pipe()
    argv = _bwrap_argv(config, os.getcwd())
    argv += ["--ro-bind", connection, SANDBOX + "/.connection.json"]
    argv += ["--info-fd", str(info_write)]
    # bwrap passes open fds through: the journal's write end has the same number inside.
    argv += ["--", config["python"], "-s", "-B", config["launcher"], "inside", str(write_end)]
    argv += [SANDBOX + "/.config.json", SANDBOX + "/.connection.json", *extra]
    process = subprocess.Popen(
        argv, pass_fds=(write_end, info_write), stdin=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    stderr_head = bytearray()  # bwrap's own error, if it could not start the sandbox
    relay_stderr = threading.Thread(target=_tee, args=(process.stderr, stderr_head), daemon=True)
    relay_stderr.start()
    os.close(write_end)
    os.close(info_write)
    forward = threading.Thread(target=_copy_journal, args=(read_end, journal_path), daemon=True)
    forward.start()
    with os.fdopen(info_read) as info:
        text = info.read()
    child = None
    try:
        child = int(json.loads(text)["child-pid"])
        link = config["ipc_link"]
        if os.path.lexists(link):
            os.unlink(link)
        os.symlink(f"/proc/{child}/root{IPC}", link)
    except (ValueError, KeyError):
        pass  # bwrap failed before starting the sandbox: its message is on stderr

    def relay(signum, _frame):
        process.send_signal(signum)

    for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(signum, relay)
    cpu = [0.0]  # the most CPU seconds seen used by one process of the sandbox
    tasks = [0]  # the most tasks seen alive in the sandbox at once
    if child is not None:
        watch = threading.Thread(
            target=_watch_usage, args=(child, process, cpu, tasks), daemon=True
        )
        watch.start()
    code = process.wait()
    forward.join(timeout=5)
    relay_stderr.join(timeout=5)
    record = {
        "event": "kernel.exit",
        "code": code,
        "cpu_seconds": round(cpu[0], 2),
        "tasks_peak": tasks[0],
    }
    head = stderr_head.decode(errors="replace").strip()
    if head.startswith("bwrap:"):  # bwrap could not set the sandbox up
        record["error"] = head
    _append(journal_path, record)
    return code if code >= 0 else 128 - code


def _descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (host pids), read from /proc."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{parent}/task")
        except OSError:
            continue
        for task in tasks:
            try:
                with open(f"/proc/{parent}/task/{task}/children") as f:
                    kids = [int(k) for k in f.read().split()]
            except OSError:
                continue
            found += kids
            todo += kids
    return found


# A fork bomb can fill the process limit, fail, and be shut down by nbgrader within a second: a
# one-second sample missed its peak under load (CI: 45 of 64 tasks seen).
USAGE_PERIOD_S = 0.2


def _watch_usage(init: int, process: subprocess.Popen, cpu: list[float], tasks: list[int]) -> None:
    """Keep in ``cpu[0]`` the largest CPU time (s) of a sandbox process, and in ``tasks[0]`` the
    most tasks (processes and threads) alive in the sandbox at once, every 0.2 s until exit.

    The kernel's rusage does not reach this process (bwrap does not wait for the sandbox's init),
    so CPU time is read from /proc while the sandbox runs: it tells a kill by ``RLIMIT_CPU``
    (SIGKILL at the hard limit) from another SIGKILL. The task count tells a fork bomb that hit
    ``RLIMIT_NPROC`` even when the kernel's own journal and notebook never say so (its forked
    copies can leave nbgrader waiting until the cell's timeout).
    """
    tick = os.sysconf("SC_CLK_TCK")
    while process.poll() is None:
        alive = 0
        for pid in _descendants(init):
            try:
                alive += len(os.listdir(f"/proc/{pid}/task"))
                with open(f"/proc/{pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                cpu[0] = max(cpu[0], (int(fields[11]) + int(fields[12])) / tick)
            except (OSError, IndexError, ValueError):
                continue
        tasks[0] = max(tasks[0], alive)
        time.sleep(USAGE_PERIOD_S)


def _tee(pipe, head: bytearray, keep: int = 4096) -> None:
    """Copy ``pipe`` to this process's stderr, keeping its first ``keep`` bytes in ``head``."""
    for chunk in iter(lambda: pipe.read1(65536), b""):
        if len(head) < keep:
            head += chunk[: keep - len(head)]
        try:
            sys.stderr.buffer.write(chunk)
            sys.stderr.buffer.flush()
        except (OSError, ValueError):
            pass


def _copy_journal(fd: int, path: str) -> None:
    """Copy the kernel's journal pipe to ``path``, at most MAX_JOURNAL_BYTES of it."""
    written = 0
    with os.fdopen(fd, "rb") as pipe, open(path, "ab") as out:
        for line in pipe:
            if written + len(line) > MAX_JOURNAL_BYTES:
                continue  # keep draining so that the kernel never blocks on a full pipe
            out.write(line)
            out.flush()
            written += len(line)


def _append(path: str, record: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")


# ------------------------------------------------------------------------------------------
# Inside


def _set_limits(limits: dict) -> None:
    """The per-process resource limits of the kernel and of everything it starts."""
    resource.setrlimit(resource.RLIMIT_DATA, (limits["memory_bytes"], limits["memory_bytes"]))
    space = limits["address_space_bytes"]
    resource.setrlimit(resource.RLIMIT_AS, (space, space))
    resource.setrlimit(resource.RLIMIT_NPROC, (limits["processes"], limits["processes"]))
    resource.setrlimit(resource.RLIMIT_FSIZE, (limits["bytes_per_file"], limits["bytes_per_file"]))
    cpu = limits["cpu_seconds"]
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + limits["cpu_grace_seconds"]))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_NOFILE, (1024, 1024))


def _prepare_private_area(uid: int | None, gid: int | None, connection: str) -> None:
    """Copy the submission into WORK, make HOME and IPC, and the connection file for the kernel."""
    shutil.copytree(SOURCE, WORK, symlinks=True)
    for path in (HOME, IPC):
        os.makedirs(path, exist_ok=True)
    with open(connection) as f:
        info = json.load(f)
    info["ip"] = IPC + "/k"  # the host reaches the same sockets through /proc/PID/root
    with open(CONNECTION, "w") as f:
        json.dump(info, f)
    for shared in ("/tmp", "/dev/shm"):  # bwrap 0.8 ignores --perms for a tmpfs
        os.chmod(shared, 0o1777)
    if uid is not None:
        for top, dirs, files in os.walk(SANDBOX):
            for name in [top, *(os.path.join(top, n) for n in dirs + files)]:
                if not name.startswith(SANDBOX + "/."):  # the read-only binds
                    os.lchown(name, uid, gid)


def _drop_privileges(uid: int, gid: int) -> None:
    os.setgroups([])
    os.setresgid(gid, gid, gid)
    os.setresuid(uid, uid, uid)  # with every uid non-zero the kernel clears all capabilities
    if os.getuid() != uid or os.geteuid() != uid:
        raise SystemExit(f"sandbox: could not drop to uid {uid}")


def _install_audit_hook(journal: int, allowed_read: list[str], allowed_write: list[str]) -> None:
    """Journal attempted violations (an audit hook cannot be removed from Python code).

    The sandbox, not this hook, enforces the rules: the hook only says what was tried, so that the
    grade's status can name it. It writes with ``os.write`` (not audited) to the journal pipe.
    """
    counts: dict[str, int] = {}
    own = os.getpid()
    busy = threading.local()
    write_flags = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
    read_roots = tuple(r.rstrip("/") + "/" for r in allowed_read)
    write_roots = tuple(r.rstrip("/") + "/" for r in allowed_write)

    def record(kind: str, **fields) -> None:
        key = f"{os.getpid()}:{kind}"
        counts[key] = counts.get(key, 0) + 1
        if counts[key] > MAX_EVENTS_PER_KIND:
            return
        fields = {"event": kind, "pid": os.getpid(), **fields}
        if os.getpid() != own:  # a forked copy of the kernel (a fork bomb's, or the student's)
            fields["forked"] = True
        line = json.dumps(fields, default=repr)
        try:
            os.write(journal, (line[:1000] + "\n").encode())
        except OSError:
            pass

    def hook(event: str, args: tuple) -> None:
        if getattr(busy, "on", False):
            return
        busy.on = True
        try:
            if event == "open":
                path, mode, flags = args
                if isinstance(path, int) or path is None:
                    return
                path = os.path.abspath(os.fsdecode(path))
                writing = any(c in (mode or "") for c in "wax+") or bool((flags or 0) & write_flags)
                if writing and not (path + "/").startswith(write_roots):
                    record("write outside", path=path)
                elif not writing and not (path + "/").startswith(read_roots):
                    record("read outside", path=path)
            elif event in ("socket.connect", "socket.bind", "socket.sendto", "socket.sendmsg"):
                record("network", call=event, address=args[1] if len(args) > 1 else None)
            elif event == "os.kill":
                pid, sig = args
                if pid != os.getpid() and (pid <= 1 or pid == os.getppid()):
                    record("signal outside", pid=pid, signal=sig)
            elif event == "os.killpg":
                if args[0] != os.getpgid(0):
                    record("signal outside", pgid=args[0], signal=args[1])
            elif event in ("os.fork", "os.forkpty", "os.posix_spawn", "subprocess.Popen"):
                if os.getpid() == own:  # a fork bomb's children would flood the journal
                    record("process", call=event)
        finally:
            busy.on = False

    sys.addaudithook(hook)


def _inside(journal: int, config_path: str, connection: str, extra: list[str]) -> None:
    config = _load(config_path)
    uid, gid = config["drop_to_uid"], config["drop_to_gid"]
    _prepare_private_area(uid, gid, connection)
    _set_limits(config["limits"])
    if uid is not None:
        _drop_privileges(uid, gid)
    os.chdir(WORK)
    sys.dont_write_bytecode = True
    if sys.path and os.path.abspath(sys.path[0]) == os.path.dirname(os.path.abspath(__file__)):
        sys.path.pop(0)  # the launcher's folder is not the student's business
    read_roots = [SANDBOX, "/tmp", "/usr", "/lib", "/lib64", "/etc", "/proc", "/sys", "/dev"]
    _install_audit_hook(journal, read_roots + config["readonly"], [SANDBOX, "/tmp", "/dev"])
    import runpy

    sys.argv = ["ipykernel_launcher", "-f", CONNECTION, *extra]
    runpy.run_module("ipykernel_launcher", run_name="__main__", alter_sys=True)


def main(argv: list[str]) -> int:
    if len(argv) >= 2 and argv[0] == "outside":
        return _outside(argv[1], argv[2:])
    if len(argv) >= 4 and argv[0] == "inside":
        _inside(int(argv[1]), argv[2], argv[3], argv[4:])
        return 0
    sys.exit("usage: sandbox_launcher.py outside|inside CONFIG ...")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
