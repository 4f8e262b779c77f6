"""Lab 7's tolerances: the largest numerical error of a correct answer on the checks' inputs.

``python -m benchmarks.lab07_calibration [N]`` (instructor edition, from the repository root):
over ``N`` random problems of the public checks' distribution (half with ``beta = 0``), the
reference gradient and Jacobian against central differences (as a fraction of ``max |fd| + 1``,
what the checks measure), the loss and residuals against a plain rollout, and the LM step's
stationarity on the checks' least-squares systems. The module docstring of
``course_lib/grading/lab07_trajectory_optimization.py`` quotes a run of it.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from course_lib.grading import lab07_trajectory_optimization as public
from graders import lab07_trajectory_optimization as instructor


def relative_to_scale(actual, differences) -> float:
    return float(np.max(np.abs(actual - differences)) / (np.max(np.abs(differences)) + 1.0))


def worst_errors(n: int, seed: int = 12345) -> dict:
    rng = np.random.default_rng(seed)
    worst = dict.fromkeys(("gradient", "jacobian", "loss", "residuals", "stationarity"), 0.0)
    for i in range(n):
        system = public.random_system(rng)
        problem = public.random_problem(rng, system)
        if i % 2:
            problem["beta"] = 0.0
        T, m = problem["controls"].shape
        loss_of = public.of_controls(public.rollout_loss, system, problem)
        residuals_of = public.of_controls(public.rollout_residuals, system, problem)
        loss, grad = public.call(instructor.reference_trajectory_gradient, system, problem)
        fd = public.central_differences(loss_of, problem["controls"])
        worst["gradient"] = max(worst["gradient"], relative_to_scale(grad, fd))
        worst["loss"] = max(worst["loss"], abs(loss - loss_of(problem["controls"])) / abs(loss))
        r, J = public.call(instructor.reference_trajectory_residuals, system, problem)
        fd_J = public.central_differences(residuals_of, problem["controls"]).reshape(T * m, -1).T
        worst["jacobian"] = max(worst["jacobian"], relative_to_scale(J, fd_J))
        worst["residuals"] = max(
            worst["residuals"], relative_to_scale(r, residuals_of(problem["controls"]))
        )
        for rows, cols in ((30, 5), (4, 60), (12, 12)):
            r_ls, J_ls, mu = public.random_least_squares(rng, rows, cols)
            delta = instructor.reference_lm_step(r_ls, J_ls, mu)
            gradient = J_ls.T @ (r_ls + J_ls @ delta) + mu * delta
            ratio = np.linalg.norm(gradient) / np.linalg.norm(J_ls.T @ r_ls)
            worst["stationarity"] = max(worst["stationarity"], float(ratio))
    return worst


if __name__ == "__main__":
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    start = time.perf_counter()
    worst = worst_errors(count)
    seconds = round(time.perf_counter() - start)
    print(
        json.dumps(
            {"problems": count, "seconds": seconds, **{k: f"{v:.2g}" for k, v in worst.items()}}
        )
    )
