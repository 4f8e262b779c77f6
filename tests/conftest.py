"""Test settings: headless plotting, no progress bars, single-threaded torch."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("COURSE_PROGRESS", "0")
os.environ.setdefault("PYTHONWARNINGS", "ignore::DeprecationWarning")
