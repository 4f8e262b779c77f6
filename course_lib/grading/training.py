"""Outcome checks shared by the labs whose last part is a training run."""

from __future__ import annotations

import numpy as np

from course_lib.grading.checks import CheckFailed
from course_lib.rl import evaluate


def check_cartpole_run(
    result,
    *,
    algorithm: str,
    function: str,
    seed: int,
    eval_seed: int,
    env_id: str,
    solved: float,
    min_score: float = 450.0,
) -> None:
    """Fail unless ``result`` (of ``course_lib.rl.train``) solved the task and still does.

    The trainer's own evaluation must have reached ``solved``, and the final policy must average
    at least ``min_score`` on 20 fresh deterministic episodes seeded from ``eval_seed``.
    """
    if not hasattr(result, "policy") or not hasattr(result, "timesteps"):
        raise CheckFailed(
            f"{function} must return the result of train(), got {type(result).__name__}"
        )
    if not result.solved:
        last = [round(e[2]) for e in result.evaluations[-3:]]
        raise CheckFailed(
            f"{algorithm} (seed {seed}) did not reach a deterministic mean return of {solved:g} "
            f"within {result.timesteps} steps ({result.episodes} episodes); last evaluations {last}"
        )
    score = float(np.mean(evaluate(result.policy, env_id, n_episodes=20, seed=eval_seed)))
    if score < min_score:
        raise CheckFailed(
            f"the trained policy averages {score:.0f} on 20 fresh episodes (need {min_score:g})"
        )
