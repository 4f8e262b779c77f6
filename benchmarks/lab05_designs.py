"""Lab 5's design check at several training seeds: the reference design, lecture 7's recipe, the
nominal run, and two narrower pitch-bias ranges.

    python -m benchmarks.lab05_designs 0 1 2     # training seeds; about 2 min a design and seed
    python -m benchmarks.lab05_designs 0 1 2 --only "bias 0 to 0.08"

Lab 5's check trains a design at seed 0, and at seed 1 if that run misses (:data:`~course_lib.
grading.lab05_balancing_upkie.DESIGN_SEEDS`: training is deterministic for a seed on a machine,
but another CPU path is another run), with the lab's budget, and runs it as here: 10 PyBullet episodes from the public states
on the Upkie whose pitch reads +0.06 rad off, 10 from the hidden ones with -0.06 rad. This
script measures the same two checks at other training seeds, for the reference design, for
lecture 7's recipe written out (the mutant ``design_lecture_7_recipe``) and for lecture 6's
nominal run (the mutant ``design_the_nominal_run``), and the reference with the bias randomized
over +-0.03 rad only or over 0 to 0.08 rad only, and writes
``benchmarks/results/lab05_designs.json`` (rows merged by design and seed). Each episode is run to its end (the check
itself stops once it is lost), so the table shows how many of the 10 succeed, not only whether
8 did.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

import course_lib  # noqa: F401  (registers the environments)
from course_lib.robots.pipeline import plain_config, train_balancer
from course_lib.robots.transfer import evaluate_transfer

OUT = Path(__file__).resolve().parent / "results" / "lab05_designs.json"


def designs() -> dict:
    """The designs measured: the reference (instructor edition), lecture 7's recipe, the nominal
    run, and the reference with narrower or one-sided pitch-bias ranges (which robot they miss)."""
    from graders.lab05_balancing_upkie import reference_design
    from tests.mutants.lab05_balancing_upkie import design_lecture_7_recipe

    def with_bias(low, high):
        def design():
            config = reference_design()
            return config.replace(randomization={**config.randomization, "pitch_bias": (low, high)})

        return design

    return {
        "reference design": reference_design,
        "lecture 7's recipe": design_lecture_7_recipe,
        "nominal run": plain_config,
        "bias -0.03 to 0.03": with_bias(-0.03, 0.03),
        "bias 0 to 0.08": with_bias(0.0, 0.08),
    }


def measure(name: str, config, seed: int) -> dict:
    """Train ``design()`` as the check does (the lab's budget), at ``seed``; the success from
    the public and the hidden states."""
    from course_lib.grading.lab05_balancing_upkie import (
        CHECK_ROBOTS,
        EPISODES,
        SHARE,
        design_config,
    )

    config = design_config(config).replace(seed=seed)
    start = time.perf_counter()
    result = train_balancer(config, show_progress=False)
    row = {"design": name, "seed": seed, "training_s": round(time.perf_counter() - start, 1)}
    for check, (states, bias) in zip(("public", "hidden"), CHECK_ROBOTS):
        transfer = evaluate_transfer(
            result.policy, config, EPISODES, seed=states, pitch_bias=bias, show_progress=False
        )
        s = transfer.summary()
        row[check] = {
            "states_seed": states,
            "pitch_bias_rad": bias,
            "success": int(round(s["success_rate"] * EPISODES)),
            "up": int(round(s["up_rate"] * EPISODES)),
            "median_drift_m": round(s["median_drift_m"], 3),
            "passes": s["success_rate"] >= SHARE,
        }
    print(json.dumps(row), flush=True)
    return row


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seeds", type=int, nargs="+")
    parser.add_argument("--only", choices=list(designs()), nargs="+")
    parser.add_argument("--out", type=Path, default=OUT, help="JSON file (rows are merged)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = args.out
    rows = json.loads(out.read_text())["rows"] if out.exists() else []
    for name, config in designs().items():
        if args.only and name not in args.only:
            continue
        for seed in args.seeds:
            rows = [r for r in rows if (r["design"], r["seed"]) != (name, seed)]
            rows.append(measure(name, config, seed))
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    out.write_text(json.dumps({"date": date, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
