"""Claims as checks (course_lib.claims, issue 24): a verdict the reader sees, a failure CI sees."""

from __future__ import annotations

import numpy as np
import pytest

from course_lib.claims import ClaimFailed, claim, claim_over_seeds


def test_a_claim_that_holds_prints_its_verdict(capsys):
    claim("ppo-faster", "PPO needs fewer steps than REINFORCE", 22_000 < 61_000, "22k vs 61k steps")
    line = capsys.readouterr().out.strip()
    assert line == (
        "CLAIM ok [ppo-faster]: PPO needs fewer steps than REINFORCE — measured: 22k vs 61k steps"
    )


def test_a_broken_claim_raises_with_its_id_statement_and_numbers(capsys):
    with pytest.raises(ClaimFailed) as info:
        claim("ppo-faster", "PPO needs fewer steps than REINFORCE", 70_000 < 61_000, "70k vs 61k")
    message = str(info.value)
    assert "[ppo-faster]" in message
    assert "PPO needs fewer steps than REINFORCE" in message and "70k vs 61k" in message
    assert isinstance(info.value, AssertionError)  # a failed check, wherever it runs
    assert "CLAIM FAILED [ppo-faster]" in capsys.readouterr().out  # the reader sees it too


def test_numpy_bools_are_accepted():
    x = np.array([1.0, 2.0])
    claim("numpy-bool", "all positive", (x > 0).all(), "1, 2")
    claim("zero-d-array", "a 0-d boolean array", np.array(True), "True")
    with pytest.raises(ClaimFailed):
        claim("numpy-false", "all negative", (x < 0).all(), "1, 2")


@pytest.mark.parametrize("holds", [1, 0, 1.0, "yes", None, np.array([True, True]), np.int64(1)])
def test_a_holds_that_is_not_a_bool_is_refused(holds):
    with pytest.raises(TypeError, match="must be a bool"):
        claim("not-a-bool", "anything", holds, "something")


@pytest.mark.parametrize("claim_id", ["", "Upper", "two words", "trailing-", 3])
def test_a_malformed_id_is_refused(claim_id):
    with pytest.raises(ValueError, match="claim id"):
        claim(claim_id, "anything", True, "something")


def test_an_empty_measurement_is_refused():
    with pytest.raises(TypeError, match="measured"):
        claim("no-number", "anything", True, "")


def test_over_seeds_reports_k_of_n_the_median_and_the_range(capsys):
    k = claim_over_seeds(
        "reaches", "reaches the target", {0: 3.0, 1: 5.0, 2: 9.0}, lambda v: v < 6, at_least=2
    )
    line = capsys.readouterr().out
    assert k == 2
    assert "CLAIM ok [reaches]" in line and "2 of 3 seeds" in line
    assert "median 5" in line and "range 3 to 9" in line and "2: 9 (no)" in line


def test_over_seeds_fails_below_at_least():
    with pytest.raises(ClaimFailed, match=r"1 of 3 seeds.*median 5"):
        claim_over_seeds("reaches", "reaches", {0: 3.0, 1: 7.0, 2: 5.0}, lambda v: v < 4, 2)


def test_over_seeds_needs_three_seeds_and_a_sensible_at_least():
    with pytest.raises(ValueError, match="at least 3"):
        claim_over_seeds("few", "few seeds", {0: 1.0, 1: 2.0}, lambda v: v > 0, 2)
    with pytest.raises(ValueError, match="at_least"):
        claim_over_seeds("many", "more than n", {0: 1.0, 1: 2.0, 2: 3.0}, lambda v: v > 0, 4)
    with pytest.raises(TypeError, match="predicate"):
        claim_over_seeds("pred", "not a bool", {0: 1.0, 1: 2.0, 2: 3.0}, lambda v: v, 3)
