"""Lab 8's premise: the grader's re-runs are deterministic (its checks compare costs to 1e-6).

The same configuration run twice, in this process with the re-run cache cleared and in a fresh
process with two torch threads, gives bit-identical measured entries.
"""

from __future__ import annotations

import json
import subprocess
import sys

from course_lib.grading import lab08_learn_or_optimize as lab08

SMOOTHING = {"seed": 7, "iterations": 30, "sigma0": 8.0, "decay": 0.97, "lr": 0.5}
PPO = {"seed": 7, "total_timesteps": 2400}
MEASURED = list(lab08.MEASURED)

SCRIPT = f"""
import json, torch
torch.set_num_threads(2)
from course_lib.grading import lab08_learn_or_optimize as lab08
out = [lab08.rerun_smoothing({SMOOTHING!r}), lab08.rerun_ppo({PPO!r})]
print(json.dumps([{{k: r[k] for k in {MEASURED!r}}} for r in out]))
"""


def _measured(row: dict) -> dict:
    return {k: row[k] for k in MEASURED}


def test_reruns_are_bit_identical_in_one_process_and_across_processes():
    first = [_measured(lab08.rerun_smoothing(SMOOTHING)), _measured(lab08.rerun_ppo(PPO))]
    lab08._measure_smoothing.cache_clear()
    lab08._measure_ppo.cache_clear()
    again = [_measured(lab08.rerun_smoothing(SMOOTHING)), _measured(lab08.rerun_ppo(PPO))]
    assert again == first
    run = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=300, check=True
    )
    assert json.loads(run.stdout.strip().splitlines()[-1]) == first


def test_the_lectures_settings_do_not_escape_the_stiction_at_mu_0_5():
    """Part 0's premise: sigma0 = 3 N (lecture 10) never reaches the target on seeds 0-2."""
    for seed in lab08.SEEDS:
        row = {"seed": seed, "iterations": 120, "sigma0": 3.0, "decay": 0.98, "lr": 0.3}
        assert lab08.rerun_smoothing(row)["steps_to_target"] is None, seed
