"""Lab 5's design check at several training seeds: the reference design and the nominal run.

    python -m benchmarks.lab05_designs 0 1 2     # training seeds; about 3 min a seed on one core

Lab 5's check trains a design at seed 0 only (:data:`~course_lib.grading.lab05_balancing_upkie.
DESIGN_SEED`: training is deterministic for a seed on a machine, so every grading of a design
agrees) with the lab's budget, and runs it as here: 10 PyBullet episodes from the public states,
10 from the hidden ones. This script measures the same two checks at other training seeds, for
the reference design and for lecture 6's nominal run (the mutant ``design_the_nominal_run``),
and writes ``benchmarks/results/lab05_designs.json``. Each episode is run to its end (the check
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
    """The designs measured: the reference (instructor edition) and the nominal run."""
    from graders.lab05_balancing_upkie import reference_design

    return {"reference design": reference_design, "nominal run": plain_config}


def measure(name: str, config, seed: int) -> dict:
    """Train ``design()`` as the check does (the lab's budget), at ``seed``; the success from
    the public and the hidden states."""
    from course_lib.grading.lab05_balancing_upkie import (
        EPISODES,
        SHARE,
        STATE_SEEDS,
        design_config,
    )

    config = design_config(config).replace(seed=seed)
    start = time.perf_counter()
    result = train_balancer(config, show_progress=False)
    row = {"design": name, "seed": seed, "training_s": round(time.perf_counter() - start, 1)}
    for check, states in zip(("public", "hidden"), STATE_SEEDS):
        transfer = evaluate_transfer(result.policy, config, EPISODES, seed=states)
        s = transfer.summary()
        row[check] = {
            "states_seed": states,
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
    parser.add_argument("--only", choices=["reference design", "nominal run"])
    parser.add_argument("--out", type=Path, default=OUT, help="JSON file (rows are merged)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = args.out
    rows = json.loads(out.read_text())["rows"] if out.exists() else []
    for name, config in designs().items():
        if args.only and name != args.only:
            continue
        for seed in args.seeds:
            rows = [r for r in rows if (r["design"], r["seed"]) != (name, seed)]
            rows.append(measure(name, config, seed))
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    out.write_text(json.dumps({"date": date, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
