"""``course hub``'s class folder without starting a hub: the jails it writes for the students, their
uids, the student edition they run, and who can read what (tests/test_hub.py drives the hub)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from course_lib.cli import hub
from course_lib.cli.main import CourseError

ROOT = Path(__file__).resolve().parents[1]
ROSTER = "id,name,role\nteach,Ada Teacher,instructor\nalice,Alice,student\nbob,Bob,student\n"

needs_jail = pytest.mark.skipif(hub.jail_reason() is not None, reason=str(hub.jail_reason()))


def members(tmp_path: Path, text: str = ROSTER) -> list[hub.Member]:
    roster = tmp_path / "roster.csv"
    roster.write_text(text)
    return hub.read_roster(roster)


def test_student_uids_are_kept_across_restarts_and_new_students_get_new_ones(tmp_path):
    layout = hub.Layout(tmp_path)
    layout.state.mkdir()
    first = hub.student_uids(layout, ["alice", "bob"])
    assert len(set(first.values())) == 2 and min(first.values()) >= hub.STUDENT_UID_BASE
    again = hub.student_uids(layout, ["carol", "bob", "alice"])
    assert {k: again[k] for k in first} == first
    assert again["carol"] not in first.values()


def test_a_uid_that_an_account_of_the_machine_has_is_refused(tmp_path, monkeypatch):
    import pwd

    layout = hub.Layout(tmp_path)
    layout.state.mkdir()
    (layout.state / "uids.json").write_text(json.dumps({"alice": os.getuid()}))
    with pytest.raises(
        CourseError, match=f"uid {os.getuid()} of alice .* is {pwd.getpwuid(os.getuid()).pw_name}'s"
    ):
        hub.student_uids(layout, ["alice"])


@needs_jail
def test_a_students_jail_binds_the_edition_and_their_home_and_nothing_of_the_repository(tmp_path):
    layout = hub.Layout(tmp_path / "hub")
    hub.write_hub_config(
        layout,
        members(tmp_path),
        "learn-or-optimize",
        roster=tmp_path / "roster.csv",
        port=8123,
        password="a-password-for-tests",
        isolation="jail",
    )
    edition = layout.root / "edition"
    assert (edition / "course_lib").is_dir() and (edition / "labs").is_dir()
    assert not (edition / "solutions").exists() and not (edition / "graders").exists()
    uids = json.loads((layout.state / "uids.json").read_text())
    for student in ("alice", "bob"):
        jail = json.loads((layout.state / "jail" / student / "jail.json").read_text())
        bound = [Path(p) for p in jail["readonly"] + jail["writable"]]
        assert Path(ROOT) not in bound
        assert not any(
            p.is_relative_to(ROOT) and not p.is_relative_to(ROOT / ".venv")
            for p in bound
            if p != edition
        ), bound
        assert jail["writable"] == [str(layout.home(student)), str(layout.exchange)]
        assert str(edition) in jail["readonly"] and jail["uid"] == uids[student] > 0
        home = layout.home(student).stat()
        assert home.st_uid == uids[student] and home.st_mode & 0o777 == 0o700
        assert (
            f"{student}:x:{uids[student]}:"
            in (layout.state / "jail" / student / "passwd").read_text()
        )
    # What only the hub (and the instructors, as the hub's user) reads.
    assert layout.state.stat().st_mode & 0o777 == 0o700
    assert layout.config.stat().st_mode & 0o777 == 0o600
    assert (layout.root / "users" / "teach").stat().st_mode & 0o777 == 0o700
    assert layout.exchange.stat().st_mode & 0o7777 == 0o1777
    teach = (layout.user_config("teach") / "nbgrader_config.py").read_text()
    assert "hub_exchange.OwnerCheckedCollect" in teach and str(layout.state / "uids.json") in teach
    assert (
        "student_id = 'alice'" in (layout.user_config("alice") / "nbgrader_config.py").read_text()
    )
    config = layout.config.read_text()
    assert (
        "JAILS = {'alice': [" in config
        and "'teach'" not in config.split("JAILS = ")[1].split("\n")[0]
    )


def test_jail_argv_drops_to_the_students_uid_and_binds_only_what_it_is_given():
    from course_lib.cli.hub_jail import jail_argv

    config = {
        "bwrap": "/usr/bin/bwrap",
        "setpriv": "/usr/bin/setpriv",
        "uid": 1_900_000_007,
        "gid": 1_900_000_007,
        "home": "/srv/class/users/alice/home",
        "readonly": ["/srv/venv", "/srv/class/edition"],
        "writable": ["/srv/class/users/alice/home", "/srv/class/exchange"],
        "passwd": "/srv/class/state/jail/alice/passwd",
        "group": "/srv/class/state/jail/alice/group",
        "env": {"PYTHONPATH": "/srv/class/edition"},
    }
    argv = jail_argv(config, ["jupyterhub-singleuser", "--port=1234"])
    binds = [(argv[i + 1], argv[i + 2]) for i, a in enumerate(argv) if a in ("--bind", "--ro-bind")]
    sources = {src for src, _ in binds}
    assert {"/srv/venv", "/srv/class/edition"} <= sources and "/srv/class" not in sources
    assert ("/srv/class/users/alice/home", "/srv/class/users/alice/home") in binds
    assert argv[argv.index("--bind") + 1] == "/srv/class/users/alice/home"
    assert "--unshare-pid" in argv and "--die-with-parent" in argv and "--unshare-net" not in argv
    tail = argv[argv.index("/usr/bin/setpriv") :]
    assert tail[1:3] == ["--reuid=1900000007", "--regid=1900000007"]
    assert tail[-2:] == ["jupyterhub-singleuser", "--port=1234"]
    assert argv.index("--tmpfs") < argv.index("--bind")  # /tmp first, binds below it after


def test_isolation_jail_says_why_it_cannot_run(tmp_path, monkeypatch):
    monkeypatch.setattr(hub, "jail_reason", lambda: "the hub is not running as root (...)")
    with pytest.raises(CourseError, match="--isolation jail: the hub is not running as root"):
        hub.write_hub_config(
            hub.Layout(tmp_path / "hub"),
            members(tmp_path),
            "learn-or-optimize",
            roster=tmp_path / "roster.csv",
            port=8123,
            password=None,
            isolation="jail",
        )
