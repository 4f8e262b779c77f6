"""Claims as checks: a sentence of a lecture that reports a measured outcome, checked where it stands.

A lecture's markdown tags each sentence that reports a measurement with ``[claim: ID]``; a code
cell next to the output it reads calls :func:`claim` (or :func:`claim_over_seeds`) with the same
ID. The reader sees a one-line verdict,

    CLAIM ok [ppo-faster]: PPO needs fewer steps than REINFORCE — measured: 22k vs 61k steps

and when the outcome no longer holds the call raises :class:`ClaimFailed`, so that executing the
lecture (CI, ``tests/test_notebooks.py``) fails at that cell, naming the claim, its statement and
what was measured. ``tests/test_claims_static.py`` checks that every tagged sentence has its call
(issue 24).

A claim about a stochastic run rests on at least :data:`MIN_SEEDS` seeds and says how many of
them hold (:func:`claim_over_seeds`): "k of n seeds", with the median and the range of the
measured values.

This module sits at the bottom of ``course_lib``: it imports nothing of the package, so that any
room (and any lecture) can use it.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping

import numpy as np

__all__ = ["MIN_SEEDS", "ClaimFailed", "claim", "claim_over_seeds", "CLAIM_ID"]

#: What a claim ID looks like: lower-case words joined by hyphens (``ppo-faster``, ``l02-gamma``).
CLAIM_ID = re.compile(r"[a-z0-9]+(?:-[a-z0-9]+)*")

#: The fewest seeds a stochastic claim may rest on (issue 24, "Outcomes over seeds").
MIN_SEEDS = 3


class ClaimFailed(AssertionError):
    """A lecture's claim does not hold: the message names the ID, the statement and the measurement."""

    def __init__(self, claim_id: str, statement: str, measured: str):
        self.claim_id, self.statement, self.measured = claim_id, statement, measured
        super().__init__(
            f"claim [{claim_id}] does not hold: {statement} — measured: {measured}. "
            "Fix the text to what is measured, or the code, not the threshold to one run."
        )


def _check_id(claim_id: object) -> str:
    if not isinstance(claim_id, str) or not CLAIM_ID.fullmatch(claim_id):
        raise ValueError(
            f"claim id {claim_id!r}: expected lower-case words joined by hyphens, e.g. 'ppo-faster'"
        )
    return claim_id


def _check_text(name: str, value: object, claim_id: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise TypeError(f"claim [{claim_id}]: {name} must be a non-empty str, got {value!r}")
    return value


def _as_bool(value: object, what: str) -> bool:
    """``bool`` or numpy's ``bool_`` (also a 0-d boolean array); anything else is refused.

    An int, a float, a string or an array of several truths is an error: ``claim(..., 1)`` or
    ``claim(..., x > 0)`` with a vector ``x`` would otherwise pass for a checked outcome.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.ndarray) and value.dtype == np.bool_ and value.shape == ():
        return bool(value)
    raise TypeError(
        f"{what} must be a bool (or numpy bool), got {type(value).__name__} {value!r}; "
        "compare explicitly (e.g. x > 0), and reduce arrays with .all() or .any()"
    )


def claim(claim_id: str, statement: str, holds: bool, measured: str) -> None:
    """Print the verdict of one claim; raise :class:`ClaimFailed` if it does not hold.

    Args:
        claim_id: the ID of the ``[claim: ID]`` tag in the lecture's text.
        statement: the claim in words, as the text makes it.
        holds: whether the measured outcome supports it (``bool`` or numpy ``bool_``).
        measured: what was measured, with numbers and units, e.g. ``"22k vs 61k steps"``.
    """
    claim_id = _check_id(claim_id)
    statement = _check_text("statement", statement, claim_id)
    measured = _check_text("measured", measured, claim_id)
    ok = _as_bool(holds, f"claim [{claim_id}]: holds")
    print(f"CLAIM {'ok' if ok else 'FAILED'} [{claim_id}]: {statement} — measured: {measured}")
    if not ok:
        raise ClaimFailed(claim_id, statement, measured)


def claim_over_seeds(
    claim_id: str,
    statement: str,
    values: Mapping[object, float],
    predicate: Callable[[float], bool],
    at_least: int,
    *,
    fmt: str = ".3g",
    unit: str = "",
) -> int:
    """A claim about a stochastic outcome, judged seed by seed; return how many seeds hold.

    Args:
        claim_id, statement: as for :func:`claim`.
        values: the measured value of each seed, ``{seed: value}`` (at least :data:`MIN_SEEDS`).
        predicate: ``value -> bool``, whether one seed supports the claim.
        at_least: how many seeds must hold (``1 <= at_least <= len(values)``).
        fmt, unit: how the median and the range are printed.

    The verdict reads "k of n seeds (...)" with each seed's value, the median and the range; the
    claim fails (:class:`ClaimFailed`) when fewer than ``at_least`` seeds hold.
    """
    claim_id = _check_id(claim_id)
    if len(values) < MIN_SEEDS:
        raise ValueError(
            f"claim [{claim_id}]: {len(values)} seeds; a stochastic claim rests on at least "
            f"{MIN_SEEDS}"
        )
    if isinstance(at_least, bool) or not isinstance(at_least, (int, np.integer)):
        raise TypeError(f"claim [{claim_id}]: at_least must be an int, got {at_least!r}")
    if not 1 <= at_least <= len(values):
        raise ValueError(f"claim [{claim_id}]: at_least={at_least} for {len(values)} seeds")
    numbers = np.array([float(v) for v in values.values()])
    verdicts = [
        _as_bool(predicate(v), f"claim [{claim_id}]: predicate of seed {s!r}")
        for s, v in values.items()
    ]
    k, n = sum(verdicts), len(values)
    u = f" {unit}" if unit else ""
    per_seed = ", ".join(
        f"{s}: {float(v):{fmt}}{'' if ok else ' (no)'}"
        for (s, v), ok in zip(values.items(), verdicts)
    )
    measured = (
        f"{k} of {n} seeds (at least {at_least} needed); median {np.median(numbers):{fmt}}, "
        f"range {numbers.min():{fmt}} to {numbers.max():{fmt}}{u} [{per_seed}]"
    )
    claim(claim_id, statement, k >= at_least, measured)
    return k
