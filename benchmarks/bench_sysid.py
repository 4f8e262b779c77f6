"""The system-identification benchmark: ``python benchmarks/bench_sysid.py [--quick] [--out FILE]``.

Identify the Upkie-like model from the PyBullet Upkie (:mod:`course_lib.robots.sysid`) with data
of several seeds, and measure the sim-to-sim gap before and after:

1. **Recordings** (per data seed ``s``, on ``course/UpkiePyBullet-v0``):

   - *falls*: ``N_FALLS`` open-loop episodes from near upright (pitch within 0.05 rad, pitch
     rate within 0.1 rad/s, at rest) under random command levels (within 0.6 m/s, held 0.1 s)
     until the robot falls (at most 2 s);
   - *balanced*: ``N_BALANCED`` episodes of 3 s from the transfer's initial-state law under
     :func:`exciting_balancer` plus :func:`~course_lib.robots.sysid.perturbation` (random steps
     within 0.4 m/s held 0.15 s, a 0.3-4 Hz chirp of 0.2 m/s);
   - *LQR* (seed 0 only): the same episodes under the nominal LQR itself, to measure how often
     its command saturates on the robot.

   A held-out recording of both kinds (seed :data:`HELD_OUT_SEED`) gives the prediction errors.
2. **Fits**: :func:`~course_lib.robots.sysid.identify` (``leg_length``, ``ground_damping``,
   ``actuator_time_constant``, the pitch offset; 100-step windows) on the falls of each seed
   (the identified model), and, to show why, on the balanced episodes and on both.
3. **Fall times**: :data:`N_FALL_TESTS` held-out starts (pitch 0.02-0.15 rad either way, at rest),
   half under zero command and half under random open-loop commands, 3 s at most: PyBullet
   against the nominal and each identified model; the gap is the mean ``|t_model - t_robot|``.
4. **Transfer**: the LQR of :func:`course_lib.oc.lqr.upkie_balancer` designed on the nominal
   model and on each identified one (regulating the pitch to the identified offset), and as a
   control the exciting balancer (the nominal LQR softened by hand), run on the PyBullet Upkie
   through ``evaluate_transfer``'s seeded starts (seed 0, 10 s, success = up and within 0.5 m).

``run(quick=..., seeds=...)`` and ``format_table(results)`` follow the protocol of ``course
bench`` (``course bench sysid``).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import course_lib  # noqa: E402, F401  (registers the environments)
from course_lib.oc.lqr import LinearFeedback, upkie_balancer  # noqa: E402
from course_lib.robots import sysid  # noqa: E402
from course_lib.robots.lqr_balancer import evaluate_controller  # noqa: E402
from course_lib.robots.transfer import initial_states  # noqa: E402

N_FALLS, N_BALANCED, N_FALL_TESTS = 20, 8, 16
HELD_OUT_SEED, FALL_TEST_SEED = 9, 11
#: The exciting balancer's gains relative to the LQR's: pitch and position as the LQR, pitch
#: rate and velocity x 0.3 (under the nominal LQR's full gains the PyBullet robot's command sits
#: at its 3 m/s limit in a fast oscillation, 34% of the steps in the stored run; under these,
#: 0% of them: ``results["lqr_data"]``).
EXCITING_GAIN_SCALE = np.array([1.0, 1.0, 0.3, 0.3])
FIT_KINDS = {"falls": ("falls",), "balanced": ("balanced",), "both": ("falls", "balanced")}


def exciting_balancer() -> LinearFeedback:
    """The data-collection balancer: the nominal LQR's gains scaled by
    :data:`EXCITING_GAIN_SCALE`, commands in m/s within +-3."""
    lqr = upkie_balancer()
    return LinearFeedback(lqr.gain * EXCITING_GAIN_SCALE, lqr.order, 1.0, lqr.low, lqr.high)


def experiments(seed: int, quick: bool = False) -> dict:
    """Initial states and perturbations of one data seed: ``{kind: (states (n, 4), commands
    (n, T), controller or None)}`` (``"falls"``, ``"balanced"``)."""
    falls_rng, balanced_rng, start_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence([2026, seed]).spawn(3)
    )
    n_falls, n_balanced = N_FALLS, (4 if quick else N_BALANCED)
    starts = np.zeros((n_falls, 4))
    starts[:, 0] = start_rng.uniform(-0.05, 0.05, n_falls)
    starts[:, 2] = start_rng.uniform(-0.1, 0.1, n_falls)
    return {
        "falls": (
            starts,
            sysid.perturbation(
                n_falls, 400, falls_rng, step_amplitude=0.6, hold=20, chirp_amplitude=0.0
            ),
            None,
        ),
        "balanced": (
            initial_states(n_balanced, 1000 + seed),
            sysid.perturbation(n_balanced, 600, balanced_rng),
            exciting_balancer(),
        ),
    }


def fall_tests(n: int = N_FALL_TESTS) -> tuple[np.ndarray, np.ndarray]:
    """``(states (n, 4), commands (n, 600))``: pitch of magnitude uniform in [0.02, 0.15] rad with
    a random sign, at rest; the first half under zero command, the second under random levels
    within 0.5 m/s held 0.2 s."""
    rng = np.random.default_rng(FALL_TEST_SEED)
    states = np.zeros((n, 4))
    states[:, 0] = rng.uniform(0.02, 0.15, n) * rng.choice([-1.0, 1.0], n)
    commands = np.zeros((n, 600))
    half = n // 2
    commands[half:] = sysid.perturbation(
        n - half, 600, rng, step_amplitude=0.5, hold=40, chirp_amplitude=0.0
    )
    return states, commands


def _record(kind_spec):
    states, commands, controller = kind_spec
    return sysid.record_pybullet(states, commands, controller)


def _fit_row(result: sysid.IdentificationResult) -> dict:
    return {
        "values": result.values,
        "nominal_values": result.nominal_values,
        "std": result.std,
        "sensitivity": result.sensitivity,
        "at_bound": result.at_bound,
        "cost_nominal": result.cost_nominal,
        "cost": result.cost,
        "windows": result.windows,
        "nfev": result.nfev,
    }


def _saturated_share(traj: sysid.Trajectories) -> float:
    """Share of the recorded steps whose command is at the +-3 m/s limit."""
    valid = np.arange(traj.commands.shape[1])[None] < traj.lengths[:, None]
    return float(np.mean(np.abs(traj.commands[valid]) >= 2.999))


def _transfer_row(controller, episodes, processes) -> dict:
    start = time.perf_counter()
    r = evaluate_controller(controller, n_episodes=episodes, seed=0, processes=processes)
    s = r.summary()
    return {
        "successes": int(r.success.sum()),
        "episodes": int(len(r.up)),
        "kept_up": int(r.up.sum()),
        "median_drift_m": s["median_drift_m"],
        "max_drift_m": s["max_drift_m"],
        "seconds": time.perf_counter() - start,
    }


def run(quick: bool = False, seeds: int = 3, processes: int = 2) -> dict:
    """The benchmark (module docstring); ``quick``: fewer recordings and 10 transfer episodes."""
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    t0 = time.perf_counter()
    episodes = 10 if quick else 50
    nominal = sysid.nominal_model()

    held = {k: _record(v) for k, v in experiments(HELD_OUT_SEED, quick).items()}
    fall_states, fall_commands = fall_tests(8 if quick else N_FALL_TESTS)
    robot_falls = sysid.record_pybullet(fall_states, fall_commands)

    def measures(model):
        return {
            "held_out_error": {k: sysid.prediction_error(model, held[k]) for k in held},
            "fall_gap": sysid.fall_time_gap(
                sysid.simulate(model, fall_states, fall_commands), robot_falls
            ),
        }

    results = {
        "started": started,
        "machine": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "quick": quick,
        "data_seeds": list(range(seeds)),
        "held_out_seed": HELD_OUT_SEED,
        "fall_test_seed": FALL_TEST_SEED,
        "transfer_episodes": episodes,
        "nominal": {"values": {k: nominal.value(k) for k in sysid.FIT_NAMES}, **measures(nominal)},
        "seeds": {},
    }

    # The nominal LQR's own closed loop on the robot (seed 0's balanced starts and
    # perturbation): how often its command saturates, and what a fit on it gives.
    lqr_spec = experiments(0, quick)["balanced"]

    def closed_loop(controller):
        return sysid.record_pybullet(lqr_spec[0], lqr_spec[1], controller)

    lqr_nominal = upkie_balancer()
    lqr_data = closed_loop(lqr_nominal)
    lqr_fit = sysid.identify(lqr_data)
    results["lqr_data"] = {
        "saturated_share": _saturated_share(lqr_data),
        "exciting_saturated_share": None,
        "fit": {**_fit_row(lqr_fit), **measures(lqr_fit.model)},
    }
    results["transfer_nominal"] = {
        "gain": lqr_nominal.gain.tolist(),
        "saturated_share": results["lqr_data"]["saturated_share"],
        **_transfer_row(lqr_nominal, episodes, processes),
    }
    # A control: the exciting balancer (the LQR softened by hand, no identification).
    results["transfer_exciting"] = {
        "gain": exciting_balancer().gain.tolist(),
        "saturated_share": None,  # filled from seed 0's balanced recording below
        **_transfer_row(exciting_balancer(), episodes, processes),
    }
    for seed in range(seeds):
        data = {k: _record(v) for k, v in experiments(seed, quick).items()}
        if seed == 0:
            share = _saturated_share(data["balanced"])
            results["lqr_data"]["exciting_saturated_share"] = share
            results["transfer_exciting"]["saturated_share"] = share
        row = {"recorded_steps": {k: int(d.lengths.sum()) for k, d in data.items()}, "fits": {}}
        for name, kinds in FIT_KINDS.items():
            fit = sysid.identify([data[k] for k in kinds])
            row["fits"][name] = {**_fit_row(fit), **measures(fit.model)}
            if name == "falls":
                identified = fit.model
        design = upkie_balancer(params=identified.params)
        controller = sysid.OffsetController(design, identified.pitch_offset)
        row["transfer"] = {
            "gain": design.gain.tolist(),
            "saturated_share": _saturated_share(closed_loop(controller)),
            **_transfer_row(controller, episodes, processes),
        }
        results["seeds"][str(seed)] = row
    results["seconds"] = time.perf_counter() - t0
    return results


def _fmt_values(values: dict) -> str:
    parts = []
    for k, v in values.items():
        if k == sysid.PITCH_OFFSET:
            parts.append(f"offset {v:+.4f} rad")
        elif k == "actuator_time_constant":
            parts.append(f"tau {1000 * v:.2f} ms")
        elif k == "leg_length":
            parts.append(f"leg {v:.3f} m")
        elif k == "ground_damping":
            parts.append(f"damping {v:.1f} N s/m")
        else:
            parts.append(f"{k} {v:.4g}")
    return ", ".join(parts)


UNITS = {"leg_length": "m", "ground_damping": "N s/m", "actuator_time_constant": "s"}


def _spread(values, relative: bool = True) -> str:
    """``mean +- std`` of a list of numbers (std with ``ddof=1``), with the std relative to the
    mean when ``relative`` (not for the pitch offset, whose mean may be near 0)."""
    v = np.asarray(values, dtype=float)
    sd = float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")
    rel = f" ({sd / abs(np.mean(v)):.1%})" if relative else ""
    return f"{np.mean(v):.4g} +- {sd:.2g}{rel}"


def _share(x) -> str:
    return "n/a" if x is None else f"{x:.1%}"


def _fisher_p(a: dict, b: dict) -> float:
    """Two-sided Fisher exact p-value of two transfer rows' successes out of their episodes."""
    from scipy.stats import fisher_exact

    table = [
        [a["successes"], a["episodes"] - a["successes"]],
        [b["successes"], b["episodes"] - b["successes"]],
    ]
    return float(fisher_exact(table)[1])


def spread_tables(results: dict) -> str:
    """Markdown tables over the data seeds: each fitted quantity per data kind (each seed's
    value, mean +- std over seeds, the asymptotic std for comparison), and the held-out errors
    and fall-time gaps (mean and range over seeds against the nominal model)."""
    seeds = list(results["seeds"])
    lines = [
        f"Spread over the {len(seeds)} data seeds ({', '.join(seeds)}): std over seeds with "
        "ddof = 1; the asymptotic std (square root of the diagonal of s^2 (J'J)^-1) averaged "
        "over the seeds' fits:",
        "",
        "| fitted on | quantity | nominal | per seed | mean +- std over seeds (relative) | "
        "asymptotic std (mean) | cost rise at +-10% (mean) | at a bound |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for kind in FIT_KINDS:
        fits = [results["seeds"][s]["fits"][kind] for s in seeds]
        for k in fits[0]["values"]:
            vals = [f["values"][k] for f in fits]
            bound = [s for s, f in zip(seeds, fits) if k in f["at_bound"]]
            lines.append(
                f"| {kind} | {k} ({UNITS.get(k, 'rad')}) | {fits[0]['nominal_values'][k]:.4g} | "
                f"{' / '.join(f'{v:.4g}' for v in vals)} | "
                f"{_spread(vals, relative=k != sysid.PITCH_OFFSET)} | "
                f"{np.mean([f['std'][k] for f in fits]):.2g} | "
                f"{100 * np.mean([f['sensitivity'][k] for f in fits]):.2g}% | "
                f"{'seeds ' + ', '.join(bound) if bound else 'no'} |"
            )
    nom = results["nominal"]

    def cell(now, before):
        now = np.asarray(now, dtype=float)
        return (
            f"{np.mean(now):.3f} ({np.min(now):.3f}-{np.max(now):.3f}), "
            f"{np.mean(now) / before - 1:+.0%}"
        )

    lines += [
        "",
        "| model | held-out error, falls | held-out error, balanced | fall-time gap (s) |",
        "|---|---|---|---|",
        f"| nominal | {nom['held_out_error']['falls']:.3f} | "
        f"{nom['held_out_error']['balanced']:.3f} | {nom['fall_gap']['mean_abs_s']:.3f} |",
    ]
    for kind in FIT_KINDS:
        fits = [results["seeds"][s]["fits"][kind] for s in seeds]
        errors = [
            cell([f["held_out_error"][h] for f in fits], nom["held_out_error"][h])
            for h in ("falls", "balanced")
        ]
        gap = cell([f["fall_gap"]["mean_abs_s"] for f in fits], nom["fall_gap"]["mean_abs_s"])
        lines.append(
            f"| fitted on {kind}: mean (range) over seeds, change of the mean | "
            f"{' | '.join(errors)} | {gap} |"
        )
    return "\n".join(lines)


def format_table(results: dict) -> str:
    """Markdown tables: the fits per seed and data kind, their spread over seeds
    (:func:`spread_tables`), the fall-time gap, the transfer."""
    nom = results["nominal"]
    lines = [
        f"System identification of the Upkie-like model from PyBullet (started "
        f"{results['started']}, {results['machine']}; data seeds {results['data_seeds']}, "
        f"held-out seed {results['held_out_seed']}, fall tests seed {results['fall_test_seed']})",
        "",
        "Recorded PyBullet steps per data seed (falls / balanced): "
        + ", ".join(
            f"seed {seed} {row['recorded_steps']['falls']} / {row['recorded_steps']['balanced']}"
            for seed, row in results["seeds"].items()
        )
        + ".",
        "",
        "| data seed | fitted on | values (bound: at a bound) | std | windows | cost nominal -> "
        "fitted | held-out error falls / balanced | fall-time gap (s) |",
        "|---|---|---|---|---|---|---|---|",
        f"| - | nominal | {_fmt_values(nom['values'])} | | | | "
        f"{nom['held_out_error']['falls']:.3f} / {nom['held_out_error']['balanced']:.3f} | "
        f"{nom['fall_gap']['mean_abs_s']:.3f} |",
    ]
    fits = [
        (seed, name, f) for seed, row in results["seeds"].items() for name, f in row["fits"].items()
    ]
    fits.append(("0", "nominal LQR's closed loop", results["lqr_data"]["fit"]))
    for seed, name, f in fits:
        std = ", ".join(
            f"{f['std'][k] / (abs(v) if k != sysid.PITCH_OFFSET else 1):.2g}"
            + ("" if k == sysid.PITCH_OFFSET else " rel")
            for k, v in f["values"].items()
        )
        bound = f" (bound: {', '.join(f['at_bound'])})" if f["at_bound"] else ""
        lines.append(
            f"| {seed} | {name} | {_fmt_values(f['values'])}{bound} | {std} | "
            f"{' + '.join(str(w) for w in f['windows'])} | "
            f"{f['cost_nominal']:.3f} -> {f['cost']:.3f} | "
            f"{f['held_out_error']['falls']:.3f} / {f['held_out_error']['balanced']:.3f} | "
            f"{f['fall_gap']['mean_abs_s']:.3f} |"
        )
    lines += [
        "",
        spread_tables(results),
        "",
        f"Saturated commands (|u| = 3 m/s): nominal LQR "
        f"{_share(results['lqr_data']['saturated_share'])} of its steps, exciting balancer "
        f"{_share(results['lqr_data']['exciting_saturated_share'])}.",
        "",
        "| LQR designed on | gain [pitch, p, pitch rate, v] | command saturated (perturbed, "
        "seed 0 starts) | success (up 10 s, within 0.5 m) | kept up | median drift (m) | "
        "max drift (m) | successes against the nominal's: Fisher exact p (two-sided) | "
        "wall time (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    rows = [("nominal model", results["transfer_nominal"])]
    if "transfer_exciting" in results:
        rows.append(
            ("nominal model, rate and velocity gains x 0.3 by hand", results["transfer_exciting"])
        )
    rows += [
        (f"identified, seed {seed}", row["transfer"]) for seed, row in results["seeds"].items()
    ]
    base = results["transfer_nominal"]
    for name, t in rows:
        gain = ", ".join(f"{g:.2f}" for g in t["gain"][0])
        p = "-" if t is base else f"{_fisher_p(t, base):.2f}"
        lines.append(
            f"| {name} | [{gain}] | {_share(t['saturated_share'])} | {t['successes']}/"
            f"{t['episodes']} | {t['kept_up']}/"
            f"{t['episodes']} | {t['median_drift_m']:.3f} | {t['max_drift_m']:.3f} | {p} | "
            f"{t['seconds']:.0f} |"
        )
    gap0 = nom["fall_gap"]["mean_abs_s"]
    gaps = [row["fits"]["falls"]["fall_gap"]["mean_abs_s"] for row in results["seeds"].values()]
    lines += [
        "",
        f"Fall-time gap of the identified model (fit on falls) against the nominal {gap0:.3f} s: "
        + ", ".join(
            f"seed {seed} {g:.3f} s ({g / gap0 - 1:+.0%})"
            for seed, g in zip(results["seeds"], gaps)
        )
        + f"; {len(results['nominal']['fall_gap']['robot_s'])} held-out fall tests.",
        "",
        f"Total wall time {results['seconds']:.0f} s.",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="fewer recordings, 10 transfer episodes"
    )
    parser.add_argument("--seeds", type=int, default=3, help="data seeds (default 3)")
    parser.add_argument("--processes", type=int, default=2, help="PyBullet worker processes")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "sysid.json")
    args = parser.parse_args(argv)
    results = run(quick=args.quick, seeds=args.seeds, processes=args.processes)
    print(format_table(results))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2, default=str))
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
