"""Graded checks of every lab, and the nbgrader pipeline behind ``course release/autograde/validate``.

Each lab has a module ``course_lib/grading/labNN_name.py`` that defines one :class:`Grader` per
graded function (see :mod:`course_lib.grading.checks`).
"""

from course_lib.grading.checks import (
    Check,
    CheckFailed,
    CheckResult,
    Grader,
    assert_close,
    compare_with_reference,
    fresh_rng,
    short,
)

__all__ = [
    "Check",
    "CheckFailed",
    "CheckResult",
    "Grader",
    "assert_close",
    "compare_with_reference",
    "fresh_rng",
    "short",
]
