"""nbgrader's collect on ``course hub``: a student's submissions are only the files their own uid made.

nbgrader's exchange takes a submission's student from its file name (``inbound/ID+LAB+TIME+...``),
and any student can write ``inbound/``: ``nbgrader submit --student alice`` in bob's terminal
makes a submission named alice's, later than hers, which ``nbgrader collect`` would take as her
last one (its ``check_owner`` only warns, after choosing it). On a hub whose students are jailed
(each a uid of their own, :mod:`course_lib.cli.hub_jail`), the uid that made a submission is a
fact the student cannot forge: this collect keeps, for each student, only the submissions made
by that student's uid, and says which it left out.

``course hub`` sets it in each instructor's nbgrader config, with the class's ``uids_file``.
"""

from __future__ import annotations

import glob
import json
import os

from nbgrader.exchange.default.collect import ExchangeCollect
from traitlets import Unicode


class OwnerCheckedCollect(ExchangeCollect):
    """``nbgrader collect`` that ignores every submission not made by its student's own uid."""

    uids_file = Unicode(
        "", help="JSON file {student id: uid} of the class's jailed students (state/uids.json)"
    ).tag(config=True)

    def _owner_uids(self) -> dict[str, int]:
        if not self.uids_file:
            self.fail("OwnerCheckedCollect.uids_file is not set (course hub writes it)")
        with open(self.uids_file) as f:
            return {str(k): int(v) for k, v in json.load(f).items()}

    def init_src(self):
        super().init_src()  # course and inbound paths, due date; its own choice is replaced
        uids = self._owner_uids()
        student = self.coursedir.student_id or "*"
        pattern = os.path.join(self.inbound_path, f"{student}+{self.coursedir.assignment_id}+*")
        by_student: dict[str, list[dict]] = {}
        for path in glob.glob(pattern):
            record = self._path_to_record(path)
            owner = os.stat(path).st_uid
            if uids.get(record["username"]) != owner:
                self.log.warning(
                    "left out %s: it claims to be %s's, but uid %d made it (%s's uid is %s)",
                    record["filename"],
                    record["username"],
                    owner,
                    record["username"],
                    uids.get(record["username"], "unknown"),
                )
                continue
            by_student.setdefault(record["username"], []).append(record)
        self.src_records = [self._counted(records) for records in by_student.values()]

    def _counted(self, records: list[dict]) -> dict:
        """The submission that counts: the latest, or with ``before_duedate`` the latest on time
        (the latest of all if none was on time), as nbgrader's collect chooses."""
        latest = self._sort_by_timestamp(records)
        if self.duedate is not None and self.before_duedate:
            on_time = [r for r in latest if r["timestamp"] <= self.duedate]
            if on_time:
                return on_time[0]
        return latest[0]
