"""Progress bars that never write to stderr.

nbgrader gives 0 points to a graded cell that writes anything to stderr, and tqdm writes to
stderr by default. These bars write to stdout, and are switched off while nbgrader executes a
notebook (it sets ``NBGRADER_EXECUTION``) or when ``COURSE_PROGRESS=0``.
"""

import os
import sys

from tqdm.auto import tqdm


def progress_enabled() -> bool:
    """Whether progress bars should be shown in this process."""
    if os.environ.get("NBGRADER_EXECUTION"):
        return False
    return os.environ.get("COURSE_PROGRESS", "1") != "0"


def progress(iterable=None, *, total=None, desc=None, disable=None, **kwargs):
    """A tqdm progress bar on stdout, disabled while grading.

    Args:
        iterable: what to iterate over (or None with ``total`` for manual ``update``).
        total: number of expected iterations.
        desc: label shown before the bar.
        disable: force the bar off (True) or on (False); default: :func:`progress_enabled`.
    """
    if disable is None:
        disable = not progress_enabled()
    return tqdm(
        iterable,
        total=total,
        desc=desc,
        disable=disable,
        file=sys.stdout,
        dynamic_ncols=True,
        **kwargs,
    )
