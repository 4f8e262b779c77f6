"""``course collect --from-zip``: an LMS's zip of submissions into ``DIR/<student>/<LAB>.ipynb``.

An LMS names each file after its student, its own way; the roster (``id,name,role``, as for
``course hub``) maps those names to the course's student ids:

- **Moodle**: ``Full Name_12345_assignsubmission_file_ORIGINAL`` (or a folder
  ``Full Name_12345_assignsubmission_file_/ORIGINAL``): the full name, matched with the roster's
  names (case, accents as written, spacing ignored).
- **Canvas**: ``lastfirst_12345_67890_ORIGINAL`` (``lastfirst_LATE_...`` when late, and
  ``ORIGINAL-1.ipynb`` for a resubmission): the sortable name lowercased with everything but
  letters and digits removed, matched with each roster name as "last first" and "first last".
- **Blackboard**: ``ASSIGNMENT_username_attempt_YYYY-MM-DD-HH-MM-SS_ORIGINAL``: the user name,
  matched with the roster's ids; of several attempts the latest is placed, the others reported.

Every file that is not placed gets one line saying why (no roster match, two matches, not a
notebook, an older attempt, two notebooks for one student, already there). Nothing is written
through a name taken from the archive: the destination is always ``DIR/<roster id>/<LAB>.ipynb``,
and entries with an absolute path, a ``..`` component or a symbolic link are rejected. An
existing notebook is never replaced unless ``--force`` is given, and a replaced one is reported.
"""

from __future__ import annotations

import re
import stat
import unicodedata
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from course_lib.cli.main import CourseError

MAX_BYTES = 50 * 1024**2  # a notebook larger than this is not placed (a zip bomb, or not a lab)
JUNK = ("__MACOSX/", ".DS_Store", "Thumbs.db")  # what zip tools add: skipped without a word

MOODLE = re.compile(
    r"(?P<who>.+?)_(?P<num>\d+)_assignsubmission_(?:file|onlinetext)_/?(?P<file>.*)"
)
CANVAS = re.compile(r"(?P<who>[^\W_]+)(?:_late)?_(?P<uid>\d+)_(?P<sid>\d+)_(?P<file>.+)", re.I)
# Blackboard's "..._attempt_TIME.txt" (no file name) holds the attempt's comments.
BLACKBOARD = re.compile(
    r"(?P<assignment>.+?)_(?P<who>[^_/]+)_attempt_"
    r"(?P<when>\d{4}-\d{2}-\d{2}-\d{2}-\d{2}-\d{2})(?:_(?P<file>.+)|\.\w+)?"
)
# What an LMS or a browser appends to a file submitted again: "-1", " (2)", "_1".
RESUBMIT_SUFFIX = re.compile(r"(?:-\d+| \(\d+\)|_\d+)$")


@dataclass
class Entry:
    """A file of the archive and what was made of it."""

    name: str  # as in the archive
    lms: str | None = None
    who: str | None = None  # the name the LMS gave the student
    file: str | None = None  # the file's original name
    when: str = ""  # Blackboard's attempt time (sorts as text)
    student: str | None = None
    reason: str | None = None  # why it was not placed


@dataclass
class Report:
    placed: dict[str, str] = field(default_factory=dict)  # student -> archive entry
    not_placed: list[tuple[str, str]] = field(default_factory=list)  # (entry, reason)
    replaced: list[str] = field(default_factory=list)

    def lines(self, lab: str) -> list[str]:
        out = [
            f"placed {student}/{lab}.ipynb <- {entry}"
            + (" (replaced the one there)" if student in self.replaced else "")
            for student, entry in sorted(self.placed.items())
        ]
        out += [f"not placed: {entry}: {reason}" for entry, reason in self.not_placed]
        return out


def _normal(text: str) -> str:
    """A name for matching: NFKC, case-folded, whitespace and underscores collapsed."""
    text = unicodedata.normalize("NFKC", text).casefold().replace("_", " ")
    return " ".join(text.split())


def _squashed(text: str) -> str:
    """Canvas's form: letters and digits only."""
    return "".join(ch for ch in _normal(text) if ch.isalnum())


class Names:
    """The roster's students under every name an LMS may give them."""

    def __init__(self, members):
        self.by_id: dict[str, set[str]] = {}
        self.by_name: dict[str, set[str]] = {}
        self.by_squashed: dict[str, set[str]] = {}
        for m in members:
            if m.role != "student":
                continue
            self.by_id.setdefault(m.id.casefold(), set()).add(m.id)
            self.by_name.setdefault(_normal(m.name), set()).add(m.id)
            words = _normal(m.name).split()
            forms = {_squashed(m.name), _squashed(m.id)}
            if len(words) > 1:
                forms.add(_squashed(words[-1] + " " + " ".join(words[:-1])))  # last, first
            for form in forms:
                self.by_squashed.setdefault(form, set()).add(m.id)

    def match(self, lms: str, who: str) -> tuple[str | None, str | None]:
        """(student id, None) or (None, why not)."""
        if lms == "moodle":
            found = self.by_name.get(_normal(who), set()) or self.by_id.get(who.casefold(), set())
        elif lms == "canvas":
            found = self.by_squashed.get(_squashed(who), set())
        else:
            found = self.by_id.get(who.casefold(), set())
        if len(found) == 1:
            return next(iter(found)), None
        if not found:
            return None, f"no student of the roster is called {who!r} ({lms})"
        return None, f"{who!r} ({lms}) matches several students: {', '.join(sorted(found))}"


def unsafe(info: zipfile.ZipInfo) -> str | None:
    """Why an archive entry must not be touched, or None."""
    name = info.filename.replace("\\", "/")
    if name.startswith("/") or re.match(r"[A-Za-z]:", name):
        return "absolute path in the archive: rejected"
    if ".." in PurePosixPath(name).parts:
        return "'..' in the archive path: rejected"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "symbolic link in the archive: rejected"
    return None


def parse(name: str) -> Entry:
    """Which LMS named this entry, whose it is and its original file name."""
    entry = Entry(name)
    base = name.replace("\\", "/")
    for lms, pattern in (("moodle", MOODLE), ("blackboard", BLACKBOARD), ("canvas", CANVAS)):
        match = pattern.fullmatch(base) or pattern.fullmatch(PurePosixPath(base).name)
        if match:
            entry.lms, entry.who = lms, match.group("who")
            entry.file = PurePosixPath(match.group("file") or "").name
            entry.when = match.groupdict().get("when") or ""
            return entry
    entry.reason = "not named the way Moodle, Canvas or Blackboard name submissions"
    return entry


def _is_lab(file: str, lab: str) -> bool:
    stem = Path(file).stem
    return stem == lab or RESUBMIT_SUFFIX.sub("", stem) == lab


def collect_zip(archive: Path, members, lab: str, out: Path, force: bool = False) -> Report:
    """Place the notebooks of ``archive`` as ``out/<student>/<lab>.ipynb`` (see the module doc)."""
    names = Names(members)
    report = Report()
    try:
        zf = zipfile.ZipFile(archive)
    except (OSError, zipfile.BadZipFile) as error:
        raise CourseError(f"cannot read {archive} as a zip file: {error}") from None
    with zf:
        by_student: dict[str, list[tuple[Entry, zipfile.ZipInfo]]] = {}
        for info in zf.infolist():
            if info.is_dir() or any(junk in info.filename for junk in JUNK):
                continue
            reason = unsafe(info)
            if reason:
                report.not_placed.append((info.filename, reason))
                continue
            entry = parse(info.filename)
            if entry.reason is None and not (entry.file or "").endswith(".ipynb"):
                entry.reason = "not a notebook (.ipynb)"
            if entry.reason is None:
                entry.student, entry.reason = names.match(entry.lms, entry.who)
            if entry.reason is None and info.file_size > MAX_BYTES:
                entry.reason = f"larger than {MAX_BYTES // 1024**2} MB"
            if entry.reason is not None:
                report.not_placed.append((info.filename, entry.reason))
                continue
            by_student.setdefault(entry.student, []).append((entry, info))

        for student, found in sorted(by_student.items()):
            chosen = _choose(found, lab, report)
            if chosen is None:
                continue
            entry, info = chosen
            dest = out / student / f"{lab}.ipynb"
            data = zf.read(info)
            if dest.exists():
                if dest.read_bytes() == data:
                    report.placed[student] = entry.name + " (already there, same content)"
                    continue
                if not force:
                    report.not_placed.append(
                        (entry.name, f"{dest} exists with other content (--force replaces it)")
                    )
                    continue
                report.replaced.append(student)
            dest.parent.mkdir(parents=True, exist_ok=True)
            tmp = dest.with_suffix(".ipynb.part")
            tmp.write_bytes(data)
            tmp.replace(dest)
            report.placed[student] = entry.name
    return report


def _choose(found, lab: str, report: Report):
    """One student's file to place, reporting the others; None when it cannot be decided."""
    attempts = sorted({e.when for e, _ in found if e.when})
    if len(attempts) > 1:  # Blackboard: the latest attempt counts
        latest = attempts[-1]
        for e, _ in found:
            if e.when != latest:
                report.not_placed.append((e.name, f"an older attempt than {latest}"))
        found = [(e, i) for e, i in found if e.when == latest]
    if len(found) > 1:
        named = [(e, i) for e, i in found if _is_lab(e.file, lab)]
        if len(named) == 1:
            for e, _ in found:
                if e is not named[0][0]:
                    report.not_placed.append(
                        (e.name, f"{e.student} also submitted {named[0][0].file}")
                    )
            return named[0]
        for e, _ in found:
            report.not_placed.append(
                (e.name, f"{len(found)} notebooks for {e.student}: none placed, choose by hand")
            )
        return None
    return found[0]


def add_parser(sub) -> None:
    collect = sub.add_parser(
        "collect",
        help="turn an LMS's zip of submissions into DIR/<student>/<LAB>.ipynb",
        description=(
            "Place the notebooks of a zip downloaded from Moodle, Canvas or Blackboard as "
            "OUT/<student>/<LAB>.ipynb, the layout course autograde grades, mapping the LMS's "
            "names through the roster (id,name,role). Prints one line per file placed and per "
            "file not placed (with the reason); exits with status 1 if any file was not placed. "
            "An existing notebook is never replaced without --force."
        ),
    )
    collect.add_argument("--from-zip", type=Path, required=True, metavar="FILE")
    collect.add_argument("--roster", type=Path, required=True, metavar="CSV")
    collect.add_argument("--lab", required=True, metavar="LAB")
    collect.add_argument("--out", type=Path, required=True, metavar="DIR")
    collect.add_argument("--force", action="store_true", help="replace notebooks already there")


def cmd_collect(args) -> int:
    from course_lib.cli.hub import read_roster
    from course_lib.grading.pipeline import course_root, resolve_lab

    if not args.from_zip.is_file():
        raise CourseError(f"{args.from_zip} does not exist")
    lab = resolve_lab(args.lab, course_root(instructor=False))
    members = read_roster(args.roster)
    report = collect_zip(args.from_zip, members, lab, args.out, force=args.force)
    for line in report.lines(lab):
        print(line)
    print(
        f"{len(report.placed)} placed in {args.out}, {len(report.not_placed)} not placed",
        flush=True,
    )
    return 1 if report.not_placed else 0
