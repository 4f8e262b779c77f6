"""The PPO doctor: logged metrics of deliberately broken PPO runs on CartPole, to diagnose.

Lab 4's last parts hand out the training logs of several PPO runs, each made with a configuration
that differs from a working one in *one* setting, and ask which setting that is (runs ``A`` to
``F``), then to repair one more run, the *patient*, whose configuration is given.

What this module holds is numbers, not answers: :data:`RUNS_FILE` stores, for each run, the series
of the metrics of :data:`METRICS` (env steps, values), and for the patient its configuration too.
Which setting is broken in which run is written nowhere in ``course_lib``; the instructor's
script ``benchmarks/lab04_doctor_runs.py`` (instructor edition) makes the runs and writes the
file, and the instructor's graders hold the answers, hashed. The runs' seeds are not stored, so a
run cannot be matched bit for bit by trying configurations: a student who wants to test a
hypothesis trains the suspected configuration and compares the *signatures*, which is the skill
the part is about.

- :func:`load_runs` -> ``{"healthy": metrics, "A": metrics, ...}``; ``metrics[key] = (steps, values)``;
- :func:`patient` -> the patient's :class:`Patient` (its config and its metrics);
- :func:`summary` -> text tables of each metric at the start, early and late in each run;
- :func:`plot_runs` -> one row of small plots per run (matplotlib).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from course_lib.rl.config import TrainConfig

RUNS_FILE = Path(__file__).resolve().parent / "doctor_runs.json"

#: The settings a broken run may have wrong (``TrainConfig`` field names).
SETTINGS = ("learning_rate", "clip_range", "ent_coef", "vf_coef", "gamma")
#: The runs to diagnose (the file also holds a ``"healthy"`` run, with the lab's configuration).
BROKEN_RUNS = ("A", "B", "C", "D", "E", "F")
#: The metrics stored for each run, under the trainer's (Stable-Baselines3's) names.
METRICS = (
    "rollout/ep_rew_mean",
    "train/approx_kl",
    "train/clip_fraction",
    "train/explained_variance",
    "train/entropy_loss",
    "train/value_loss",
)


def metrics_of(result) -> dict[str, tuple[list[int], list[float]]]:
    """The :data:`METRICS` series of a ``TrainResult``, as lists (4 significant digits)."""
    out = {}
    for key in METRICS:
        steps, values = result.log.series(key)
        out[key] = ([int(s) for s in steps], [float(f"{v:.4g}") for v in values])
    return out


def write_runs(path: Path, runs: dict, patient_config: TrainConfig, patient_metrics: dict) -> None:
    """Write :data:`RUNS_FILE`'s format: ``runs`` (name -> :func:`metrics_of`) and the patient."""
    data = {
        "about": (
            "Lab 4's PPO doctor: metrics of PPO runs on course/CartPole-v1, each broken in one "
            "setting (made by benchmarks/lab04_doctor_runs.py, instructor edition)"
        ),
        "runs": runs,
        "patient": {"config": patient_config.to_dict(), "metrics": patient_metrics},
    }
    Path(path).write_text(json.dumps(data, separators=(",", ":")) + "\n")


def _read(path: Path | None = None) -> dict:
    path = Path(path or RUNS_FILE)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: the PPO doctor's runs are missing (reinstall course_lib)")
    return json.loads(path.read_text())


def _as_arrays(metrics: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {k: (np.asarray(s, dtype=np.int64), np.asarray(v, dtype=float)) for k, (s, v) in metrics.items()}  # fmt: skip


def load_runs(path: Path | None = None) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """``{"healthy": metrics, "A": metrics, ..., "F": metrics}``, ``metrics[key] = (steps, values)``."""
    return {name: _as_arrays(m) for name, m in _read(path)["runs"].items()}


@dataclass(frozen=True)
class Patient:
    """The run to repair: its configuration (``seed`` included) and its logged metrics."""

    config: TrainConfig
    metrics: dict


def patient(path: Path | None = None) -> Patient:
    """The patient run of :data:`RUNS_FILE`."""
    data = _read(path)["patient"]
    config = dict(data["config"])
    config["hidden"] = tuple(config["hidden"])
    return Patient(TrainConfig.from_dict(config), _as_arrays(data["metrics"]))


def patient_config(path: Path | None = None) -> TrainConfig:
    """The patient's configuration."""
    return patient(path).config


def summary(runs: dict) -> str:
    """One small table per metric: for each run, its value at the first update, its median over
    updates 2 to 10, and its median over the second half of the run."""
    blocks = []
    for key in METRICS:
        lines = [key, f"  {'run':>8} {'first':>10} {'2-10':>10} {'late':>10}"]
        for name, metrics in runs.items():
            values = metrics[key][1]
            if values.size == 0:
                lines.append(f"  {name:>8} {'-':>10}")
                continue
            early = np.median(values[1:10]) if values.size > 1 else math.nan
            late = np.median(values[values.size // 2 :])
            lines.append(f"  {name:>8} {values[0]:>10.3g} {early:>10.3g} {late:>10.3g}")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


#: y-axis limits shared by every run's plot of a metric (None: the data's)
Y_LIMITS = {
    "rollout/ep_rew_mean": (0.0, 510.0),
    "train/clip_fraction": (0.0, 1.0),
    "train/explained_variance": (-1.0, 1.05),
    "train/entropy_loss": (-0.72, 0.02),
}


def plot_runs(runs: dict, log_scale=("train/approx_kl", "train/value_loss")):
    """One row of plots per run, one column per metric, each column on one scale (log for
    ``log_scale``; explained variance cut at -1); returns the matplotlib figure."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(runs),
        len(METRICS),
        figsize=(2.6 * len(METRICS), 1.6 * len(runs)),
        squeeze=False,
        sharex=True,
        sharey="col",
    )
    for row, (name, metrics) in zip(axes, runs.items()):
        for ax, key in zip(row, METRICS):
            steps, values = metrics[key]
            if key in log_scale:
                values = np.maximum(values, 1e-9)
                ax.set_yscale("log")
            ax.plot(steps, values, lw=1)
            ax.tick_params(labelsize=7)
            if key in Y_LIMITS:
                ax.set_ylim(*Y_LIMITS[key])
            if ax is row[0]:
                ax.set_ylabel(f"run {name}" if len(name) == 1 else name)
    for ax, key in zip(axes[0], METRICS):
        ax.set_title(key, fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("env steps", fontsize=7)
    fig.tight_layout()
    return fig
