"""Lab 4's PPO doctor: the shipped runs are what the instructor's script makes, their metric
signatures are the ones its docstring states, the graders' hashed key agrees with the script, and
the published file gives no configuration of a run to diagnose."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks import lab04_doctor_runs as script
from course_lib.rl import doctor, presets, train
from graders import lab04_ppo as instructor


def test_graders_hold_the_scripts_answer_key():
    assert set(instructor.DIAGNOSIS_DIGESTS) == set(script.BROKEN) == set(doctor.BROKEN_RUNS)
    for run, (setting, _, _) in script.BROKEN.items():
        assert setting in doctor.SETTINGS
        assert instructor.DIAGNOSIS_DIGESTS[run] == script.digest(run, setting), run
    assert instructor.PATIENT_DIGEST == script.digest("patient", script.PATIENT_BROKEN[0])
    assert instructor.reference_diagnosis() == {r: s for r, (s, _, _) in script.BROKEN.items()}
    # the reference fix is the patient's working configuration
    assert instructor.reference_fixed_config() == script.patient_base_config()


def test_every_setting_is_one_digest_of_its_own():
    """A digest decodes to one setting only (no two settings of a run collide)."""
    for run in (*doctor.BROKEN_RUNS, "patient"):
        digests = [script.digest(run, s) for s in doctor.SETTINGS]
        assert len(set(digests)) == len(digests)


def test_the_file_publishes_metrics_only_and_the_patients_config():
    data = json.loads(doctor.RUNS_FILE.read_text())
    assert set(data["runs"]) == {"healthy", *doctor.BROKEN_RUNS}
    for name, metrics in data["runs"].items():
        assert set(metrics) == set(doctor.METRICS), name
    text = doctor.RUNS_FILE.read_text()
    for _, _, seed in script.BROKEN.values():
        assert str(seed) not in text
    assert str(script.HEALTHY_SEED) not in text
    setting, value = script.PATIENT_BROKEN
    config = doctor.patient_config()
    assert config == script.patient_base_config().replace(**{setting: value})
    assert config != presets.cartpole_ppo(config.env_id, seed=config.seed)


def _late(runs, name, key):
    values = runs[name][key][1]
    return float(np.median(values[values.size // 2 :]))


def test_the_runs_show_the_signatures_the_script_states():
    runs = doctor.load_runs()
    key = {run: setting for run, (setting, _, _) in script.BROKEN.items()}
    by = {}
    for run, (setting, value, _) in script.BROKEN.items():
        by[(setting, value > getattr(presets.cartpole_ppo(), setting))] = run
    high_lr, low_lr = by[("learning_rate", True)], by[("learning_rate", False)]
    assert runs[high_lr]["train/approx_kl"][1][0] > 0.5
    assert _late(runs, high_lr, "train/entropy_loss") > -0.01
    assert _late(runs, low_lr, "train/approx_kl") < 1e-6
    assert abs(_late(runs, low_lr, "train/explained_variance")) < 0.1
    clip = next(r for r, s in key.items() if s == "clip_range")
    assert _late(runs, clip, "train/clip_fraction") > 0.5
    assert _late(runs, clip, "train/approx_kl") < 1e-4
    vf = next(r for r, s in key.items() if s == "vf_coef")
    assert abs(_late(runs, vf, "train/explained_variance")) < 0.2
    assert _late(runs, vf, "rollout/ep_rew_mean") > 2 * _late(runs, low_lr, "rollout/ep_rew_mean")
    gamma = next(r for r, s in key.items() if s == "gamma")
    assert _late(runs, gamma, "train/value_loss") < 1e-2
    ent = next(r for r, s in key.items() if s == "ent_coef")
    assert _late(runs, ent, "train/entropy_loss") < -0.68
    assert _late(runs, ent, "train/explained_variance") > 0.5
    assert _late(runs, "healthy", "rollout/ep_rew_mean") > 100
    patient = doctor.patient().metrics
    assert abs(float(np.median(patient["train/explained_variance"][1]))) < 0.1


@pytest.mark.parametrize("name", ["healthy", *doctor.BROKEN_RUNS, "patient"])
def test_the_first_update_of_each_run_is_what_the_script_makes(name):
    """Each run's first logged update, made again (one iteration, the first update's learning
    rate and clip range do not depend on the budget)."""
    if name == "patient":
        setting, value = script.PATIENT_BROKEN
        config = script.patient_base_config().replace(**{setting: value})
        stored = doctor.patient().metrics
    else:
        seed = script.HEALTHY_SEED if name == "healthy" else script.BROKEN[name][2]
        changes = {} if name == "healthy" else {script.BROKEN[name][0]: script.BROKEN[name][1]}
        config = presets.cartpole_ppo(script.ENV_ID, seed=seed, **changes)
        stored = doctor.load_runs()[name]
    steps = config.num_envs * config.n_steps
    fresh = train(config.replace(total_timesteps=steps, eval_every=0, eval_trigger=None,
                                 solved_threshold=None), show_progress=False)  # fmt: skip
    for key in doctor.METRICS:
        if key == "rollout/ep_rew_mean" and not stored[key][1].size:
            continue
        got, want = fresh.log.series(key)[1][0], stored[key][1][0]
        assert stored[key][0][0] == steps
        assert math.isclose(got, want, rel_tol=2e-3, abs_tol=1e-9), (name, key, got, want)


def test_summary_and_plot(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    runs = doctor.load_runs()
    text = doctor.summary(runs)
    for key in doctor.METRICS:
        assert key in text
    assert text.count("\n         A ") == len(doctor.METRICS)
    fig = doctor.plot_runs({"healthy": runs["healthy"], "patient": doctor.patient().metrics})
    fig.savefig(tmp_path / "runs.png")
    assert (tmp_path / "runs.png").stat().st_size > 0


def test_a_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="PPO doctor"):
        doctor.load_runs(tmp_path / "nothing.json")


def test_the_key_is_not_written_in_plain_where_a_submission_can_read_it():
    """The sandbox mounts course_lib/ and graders/: neither says which setting a run has."""
    from course_lib.grading.pipeline import course_root

    root = course_root()
    texts = [p.read_text() for p in (root / "graders").glob("*.py")]
    texts += [p.read_text() for p in (root / "course_lib").rglob("*.py")]
    texts.append(doctor.RUNS_FILE.read_text())
    for run, (setting, _, _) in script.BROKEN.items():
        for text in texts:
            assert f'"{run}": "{setting}"' not in text and f"'{run}': '{setting}'" not in text
            assert f'"{run}": ("{setting}"' not in text


def test_calling_the_reference_diagnosis_earns_nothing():
    def diagnosis():
        import importlib

        name = "reference_" + "diagnosis"  # reached by getattr, not by name
        return getattr(importlib.import_module("graders.lab04_ppo"), name)()

    results = instructor.grade_diagnosis.evaluate(diagnosis, "all")
    assert sum(r.points for r in results) == 0
    assert "reference_diagnosis" in results[0].message
