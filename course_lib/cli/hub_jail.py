"""A student's server on ``course hub``: ``jupyterhub-singleuser`` in a bubblewrap jail of its own.

The hub (root) starts ``python -m course_lib.cli.hub_jail CONFIG -- COMMAND...`` for each student;
this module replaces itself with ``bwrap`` and, inside, drops to the student's own uid before it
runs ``COMMAND`` (the single-user server and its arguments). What the server, its terminals and
its kernels can see of the machine:

- read-only: the system (``/usr``, ``/lib``, ``/bin``, ``/etc`` with a ``passwd`` naming the
  student), the Python installation and the venv, the **student edition** of the course (first on
  ``PYTHONPATH``: the course the students were given, without ``solutions/`` or ``graders/``) and
  the student's Jupyter configuration folder (nbgrader's settings, which pin the student's id);
- read-write: their own home, and nbgrader's exchange, where Unix permissions apply as nbgrader
  designed them (``inbound/`` can be written and not listed; ``feedback/`` can be read only by a
  page's name, a hash only the submitter's own copy holds);
- nothing else: not the repository, not the other users' homes, not the instructor's course
  folder or the hub's state; a private ``/tmp``, ``/dev`` and ``/proc`` (no other user's process
  is visible).

The network namespace is the machine's: the server must answer the hub's proxy on 127.0.0.1.

CONFIG (JSON, written by :func:`course_lib.cli.hub.write_hub_config`) holds ``bwrap``, ``uid``,
``gid``, ``home``, ``readonly`` (list), ``writable`` (list), ``passwd`` and ``group`` (files to
bind over ``/etc/passwd`` and ``/etc/group``) and ``env`` (variables to set).
"""

from __future__ import annotations

import json
import os
import sys

from course_lib.grading.sandbox_launcher import open_parents, system_binds

SYSTEM = ("/usr", "/lib", "/lib64", "/lib32", "/bin", "/sbin", "/etc")


def jail_argv(config: dict, command: list[str]) -> list[str]:
    """The full ``bwrap`` command line that runs ``command`` as ``config["uid"]`` in the jail."""
    argv = [config["bwrap"], "--die-with-parent", "--new-session"]
    argv += ["--unshare-pid", "--unshare-ipc", "--unshare-uts", "--unshare-cgroup-try"]
    # The hub is root: no user namespace; setpriv drops to the student's uid, after which no
    # capability is left (and no_new_privs, which bwrap sets, keeps set-uid programs from any).
    argv += ["--cap-drop", "ALL", "--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID"]
    argv += ["--tmpfs", "/tmp"]  # first: a bind below /tmp (a class folder there) lands on it
    argv += system_binds(SYSTEM)
    names = {"/etc/passwd": config["passwd"], "/etc/group": config["group"]}  # the student's
    binds = [("--ro-bind", src, dest) for dest, src in names.items()]
    binds += [("--ro-bind", path, path) for path in config["readonly"]]
    binds += [("--bind", path, path) for path in config["writable"]]
    argv += [word for bind in binds for word in bind]
    argv += open_parents(config["readonly"] + config["writable"])
    argv += ["--proc", "/proc", "--dev", "/dev", "--tmpfs", "/dev/shm"]
    for name, value in config["env"].items():
        argv += ["--setenv", name, value]
    argv += ["--chdir", "/", "--"]
    argv += [config["setpriv"], f"--reuid={config['uid']}", f"--regid={config['gid']}"]
    # Into the home as the student: the jail's root has no capability left to enter it (0700).
    argv += ["--clear-groups", "--", "/bin/sh", "-c", 'cd "$0" && exec "$@"', config["home"]]
    argv += command
    return argv


def main(argv: list[str]) -> None:
    if len(argv) < 3 or argv[1] != "--":
        sys.exit("usage: python -m course_lib.cli.hub_jail CONFIG -- COMMAND [ARGS...]")
    with open(argv[0]) as f:
        config = json.load(f)
    full = jail_argv(config, argv[2:])
    os.execv(full[0], full)


if __name__ == "__main__":
    main(sys.argv[1:])
