"""Make lab 4's PPO-doctor runs and write ``course_lib/rl/doctor_runs.json`` (instructor edition).

    python benchmarks/lab04_doctor_runs.py          # about 1 min on one core

Each broken run is the lab's configuration (:func:`course_lib.rl.presets.cartpole_ppo`, the one
part 5 trains) with *one* setting changed, trained to its budget on ``course/CartPole-v1``; the
healthy run is that configuration itself. The patient is another working configuration
(:data:`PATIENT_BASE`: 8 envs x 128 steps, 10 epochs, lr 2.5e-3) with one setting broken; its
configuration is published with its metrics, the broken runs' are not.

This file is the plain answer key: it is not shipped in the student edition and not readable in
the grading sandbox (which mounts only ``course_lib`` and ``graders``). The graders hold the key
as digests (:func:`digest`); ``tests/test_lab04_doctor.py`` checks that they agree with
:data:`BROKEN` and :data:`PATIENT_BROKEN`. After changing either, run this script, paste the
printed digests into ``graders/lab04_ppo.py`` and run ``course release lab04_ppo``.

Signatures (medians over the first 10 updates / the last half of each run, seeds 11-13 of a
sweep, the runs' own seeds below are others):

- learning rate x100 (0.5): approx_kl 0.8-4 in the first updates, then the policy is
  deterministic (entropy 0, KL 0) and the return stays near 9;
- learning rate /1000 (5e-6): approx_kl ~3e-8, clip_fraction 0, entropy at ln 2, and the critic
  does not learn either (explained variance ~0, value loss flat at 15);
- clip range 1e-3: clip_fraction ~0.8 while approx_kl is ~1e-6, entropy stays at ln 2, the
  critic learns (explained variance ~0.75);
- entropy coefficient 10: entropy pinned at ln 2, clip_fraction 0, approx_kl ~5e-5, the critic
  learns (explained variance ~0.77): what separates it from the tiny learning rate;
- value coefficient 0: explained variance ~0 and value loss flat at ~18, while the policy still
  improves somewhat (return 90-160: normalized advantages of an untrained critic are
  returns-to-go in disguise);
- gamma 0.1: value loss ~2e-4 from the start (targets ~1.1, easy to fit), the return stays low.

The patient (vf_coef 0 on :data:`PATIENT_BASE`) measured at seeds 0, 1, 2: not solved within its
1e5 steps, fresh 20-episode means 148, 393, 208, explained variance ~0 throughout. Repaired
(vf_coef 0.5, the reference fix) it solves at every seed 0-59 in 13-29k env steps, 1.2-3.4 s of
CPU each, fresh 20-episode means (eval seed 5000 + seed) 478-500 but one of 433 (seed 17: the
fix check's fresh bar is therefore 250, not part 5's 450); vf_coef 0.1, 0.25, 1 and 2
each solve at the checks' seeds 0, 1 and 2 (fresh means 499-500). Two changes *elsewhere* also
make it train at seed 0 (learning rate 5e-3; gae_lambda 1), which is why the hidden checks
require the broken setting itself (``tests/mutants/lab04_ppo.py``).
"""

from __future__ import annotations

import hashlib
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "course/CartPole-v1"

#: run -> (the broken setting, its value, the run's seed)
BROKEN = {
    "A": ("learning_rate", 0.5, 48_213_977),
    "B": ("clip_range", 1e-3, 71_005_342),
    "C": ("vf_coef", 0.0, 23_874_106),
    "D": ("gamma", 0.1, 90_517_263),
    "E": ("ent_coef", 10.0, 36_620_481),
    "F": ("learning_rate", 5e-6, 57_398_814),
}
HEALTHY_SEED = 64_152_730
#: the patient: its base (a working config, not the lab's), the broken setting, its seed
PATIENT_BASE = dict(
    num_envs=8,
    n_steps=128,
    batch_size=256,
    n_epochs=10,
    gamma=0.99,
    gae_lambda=0.95,
    learning_rate=2.5e-3,
    lr_schedule="linear",
    clip_range=0.2,
    ent_coef=0.0,
    vf_coef=0.5,
    total_timesteps=100_000,
)
PATIENT_BROKEN = ("vf_coef", 0.0)
PATIENT_SEED = 82_746_019


def digest(run: str, setting: str) -> str:
    """What the graders store for "``setting`` is broken in ``run``"."""
    return hashlib.sha256(f"lab04_ppo doctor:{run}:{setting}".encode()).hexdigest()[:16]


def patient_base_config(seed: int = PATIENT_SEED):
    """The patient's configuration before it was broken (the fix the graders accept)."""
    from course_lib.rl import TrainConfig, presets

    return TrainConfig(
        algo="ppo", env_id=ENV_ID, seed=seed, **PATIENT_BASE, **presets.CARTPOLE_EVAL
    )


def make_runs(out: Path) -> None:
    import torch

    import course_lib  # noqa: F401  (registers the course environments)
    from course_lib.rl import doctor, presets, train

    torch.set_num_threads(1)
    runs = {}
    specs = {"healthy": presets.cartpole_ppo(ENV_ID, seed=HEALTHY_SEED)}
    for run, (setting, value, seed) in BROKEN.items():
        specs[run] = presets.cartpole_ppo(ENV_ID, seed=seed, **{setting: value})
    for name, config in specs.items():
        start = time.process_time()
        result = train(config, show_progress=False)
        runs[name] = doctor.metrics_of(result)
        print(f"{name:8s} solved {result.solved!s:5s} {time.process_time() - start:5.1f} s CPU")
    setting, value = PATIENT_BROKEN
    config = patient_base_config().replace(**{setting: value})
    result = train(config, show_progress=False)
    print(f"patient  solved {result.solved}")
    doctor.write_runs(out, runs, config, doctor.metrics_of(result))
    print(f"wrote {out}")
    print("DIAGNOSIS_DIGESTS = {")
    for run, (setting, _, _) in BROKEN.items():
        print(f'    "{run}": "{digest(run, setting)}",')
    print("}")
    print(f'PATIENT_DIGEST = "{digest("patient", PATIENT_BROKEN[0])}"')


if __name__ == "__main__":
    warnings.filterwarnings("ignore")
    sys.path.insert(0, str(ROOT))
    make_runs(ROOT / "course_lib" / "rl" / "doctor_runs.json")
