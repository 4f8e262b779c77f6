"""PPO ablation (issue 29): ours and Stable-Baselines3 with the same hyperparameters and the same
evaluation, then one implementation difference at a time in our trainer.

``python benchmarks/bench_ppo_ablation.py [--quick] [--seeds N] [--out FILE]`` is
``course bench ppo-ablation`` (JSON: ``benchmarks/results/ppo-ablation.json``); the script also
takes ``--first-seed K`` (held-out seeds), ``--rows NAME...``, ``--journal FILE`` (resume) and
``--upkie`` (:func:`run_upkie`: ours and SB3 with ``presets.upkie_like_ppo`` on the Upkie-like
balancer, through :func:`run_sb3_like`; JSON ``ppo-ablation-upkie.json``).

Why. ``course bench rl`` compares our PPO with *our* hyperparameters (16 envs x 64 steps, 6 epochs,
lr 5e-3) against SB3 with rl-baselines3-zoo's (8 x 32, 20 epochs, lr 1e-3): it cannot say whether
the extra env steps ours needs come from the settings or from the implementation. Here both run
:data:`~course_lib.rl.presets.ZOO_CARTPOLE_PPO` (ours through
:func:`~course_lib.rl.presets.zoo_cartpole_ppo`), then each row changes one thing.

Same evaluation, same points. Both are judged by :data:`~course_lib.rl.presets.CARTPOLE_EVAL`
(deterministic policy, 20 episodes from seed 10000 with :func:`~course_lib.rl.evaluation.evaluate`,
at most every 5000 env steps once the last 10 training episodes average 400, solved at a mean of
475) after an update, before the next rollout. Both count ``n_envs`` env steps per vector step
(SB3's ``num_timesteps``, our ``TrainResult.timesteps``), so with 8 x 32 rollouts both evaluate at
multiples of 256 steps and the rule picks the same rollouts given the same training returns. One
difference in what a step buys: our envs autoreset in NEXT_STEP mode, so the step after an
episode's end is a reset that is counted but not learned from (SB3's ``DummyVecEnv`` resets
inside the terminal step). The table reports its share (``reset share``: finished episodes per env
step, which bounds it).

Statistics. Steps-to-threshold of an unsolved seed counts as infinite; medians are over all seeds,
with a 95% percentile bootstrap interval (10,000 resamples of the seeds, ``numpy`` generator
seeded 0) and the same interval for the difference of medians against ``sb3_zoo`` (seeds resampled
independently: the two libraries draw different random numbers from the same seed, so seeds are
not paired). Wall time runs from the start of the run to the end of the successful evaluation
(evaluations included), or to the end of the budget. Runs are interleaved seed by seed, every row
for seed 0, then seed 1, ..., so that the machine's load falls on every row alike.

Settings. Before the runs, :func:`settings_check` reads the settings that could differ off the
live objects (SB3's ``PPO`` model and our :class:`~course_lib.rl.policies.ActorCritic`,
:class:`~course_lib.rl.config.TrainConfig` and trainer), including the singular values of every
initial weight matrix (an orthogonal matrix times ``gain`` has all of them equal to ``gain``) and
the learning rate each library applies in its first update.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from course_lib.rl import presets  # noqa: E402
from course_lib.rl.advantages import gae  # noqa: E402
from course_lib.rl.bench import cartpole_id, run_ours, run_sb3  # noqa: E402

BOOTSTRAP_RESAMPLES = 10_000
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "ppo-ablation.json"


# -- the plug-ins that switch a difference without touching the trainer -----------------------


def normalize_unbiased(advantages) -> np.ndarray:
    """SB3's advantage standardization: ``torch.std`` divides by ``n - 1`` (ours by ``n``).

    SB3 standardizes each minibatch; with the zoo's sizes (batch 256 = the whole rollout, one
    minibatch per epoch) that is the whole batch, and this is then exactly SB3's normalization.
    """
    advantages = np.asarray(advantages, dtype=np.float64)
    return (advantages - advantages.mean()) / (advantages.std(ddof=1) + 1e-8)


def gae_no_truncation_bootstrap(rewards, values, next_values, terminated, dones, gamma, lam):
    """GAE that treats a truncation as a termination (no ``gamma V(final obs)`` bootstrap)."""
    return gae(rewards, values, next_values, dones, dones, gamma, lam)


# -- the rows ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Row:
    """One line of the ablation: a library, its settings and what it changes.

    Attributes:
        name: the row's name; what: what it changes against ``ours_zoo`` (an ``ours`` row) or
            ``sb3_zoo`` (an ``sb3`` row).
        lib: ``"ours"`` or ``"sb3"``.
        changes: :class:`TrainConfig` changes to :func:`presets.zoo_cartpole_ppo` (ours) or
            ``PPO`` keyword arguments replacing the zoo's (sb3).
        fns: plug-ins of :func:`~course_lib.rl.trainer.train` (ours).
        rule: changes to :data:`presets.CARTPOLE_EVAL`, for both libraries alike.
        preset: build ours from this preset function instead of the zoo's.
    """

    name: str
    what: str
    lib: str = "ours"
    changes: dict = field(default_factory=dict)
    fns: dict = field(default_factory=dict)
    rule: dict = field(default_factory=dict)
    preset: str | None = None


#: The rule evaluates at most every 5000 env steps (every 20th rollout of 8 x 32); with this
#: change, after every rollout once the trigger holds (the finest schedule both can share).
EACH_ROLLOUT = {
    "eval_every": presets.ZOO_CARTPOLE_PPO["n_envs"] * presets.ZOO_CARTPOLE_PPO["n_steps"]
}

ROWS = (
    Row("sb3_zoo", "SB3 2.x PPO, rl-zoo hyperparameters", lib="sb3"),
    Row("ours_zoo", "our trainer, the same hyperparameters"),
    # the implementation details that differ, switched to SB3's in ours
    Row(
        "ours_zoo_std_n-1",
        "advantages standardized with std over n - 1 as SB3 (per minibatch = per batch here)",
        fns={"normalize_fn": normalize_unbiased},
    ),
    Row(
        "ours_zoo_lr_x0.9974",
        "lr x (1 - 256/1e5), SB3's first-update lr: bounds its schedule offset; a noise floor",
        changes={"learning_rate": presets.ZOO_CARTPOLE_PPO["learning_rate"] * (1 - 256 / 1e5)},
    ),
    # details that are the same in both (see the settings), switched off or on in ours
    Row(
        "ours_zoo_no_trunc_bootstrap",
        "truncation treated as termination (both bootstrap gamma V(final obs))",
        fns={"advantage_fn": gae_no_truncation_bootstrap},
    ),
    Row("ours_zoo_no_grad_clip", "max_grad_norm off (both: 0.5)", changes={"max_grad_norm": 0.0}),
    Row("ours_zoo_target_kl", "target_kl 0.01 (both: none)", changes={"target_kl": 0.01}),
    Row(
        "ours_zoo_constant_schedules",
        "constant lr and clip range (both: linear to 0)",
        changes={"lr_schedule": "constant", "clip_schedule": "constant"},
    ),
    # the evaluation schedule, for both
    Row(
        "sb3_zoo_eval_each_rollout",
        "evaluation after every rollout once triggered",
        lib="sb3",
        rule=EACH_ROLLOUT,
    ),
    Row(
        "ours_zoo_eval_each_rollout",
        "evaluation after every rollout once triggered",
        rule=EACH_ROLLOUT,
    ),
    # observation normalization, for both
    Row(
        "sb3_zoo_obs_norm",
        "VecNormalize(norm_obs=True, norm_reward=False)",
        lib="sb3",
        changes={"normalize_obs": True},
    ),
    Row("ours_zoo_obs_norm", "running observation normalization", changes={"normalize_obs": True}),
    # from the zoo's hyperparameters to our preset's, one at a time
    Row(
        "ours_zoo_16x64",
        "rollouts of 16 envs x 64 steps (batch 256: 4 minibatches)",
        changes={"num_envs": 16, "n_steps": 64},
    ),
    Row("ours_zoo_6_epochs", "6 epochs", changes={"n_epochs": 6}),
    Row("ours_zoo_lr_5e-3", "learning rate 5e-3", changes={"learning_rate": 5e-3}),
    Row("ours_preset", "presets.cartpole_ppo (the issue's comparison)", preset="cartpole_ppo"),
    # from the zoo's hyperparameters to presets.cartpole_ppo_efficient's, and SB3 with them
    Row("ours_zoo_10_epochs", "10 epochs", changes={"n_epochs": 10}),
    Row(
        "ours_zoo_lr_5e-3_obs_norm",
        "learning rate 5e-3 and observation normalization (20 epochs)",
        changes={"learning_rate": 5e-3, "normalize_obs": True},
    ),
    Row(
        "ours_efficient",
        "presets.cartpole_ppo_efficient: lr 5e-3, 10 epochs, observation normalization",
        preset="cartpole_ppo_efficient",
    ),
    Row(
        "sb3_efficient",
        "SB3 with the same three changes (VecNormalize for the observations)",
        lib="sb3",
        changes={
            "n_epochs": 10,
            "learning_rate": lambda remaining: remaining * 5e-3,
            "normalize_obs": True,
        },
    ),
)

QUICK_ROWS = ("sb3_zoo", "ours_zoo", "ours_preset", "ours_efficient")
ROW_NAMES = tuple(r.name for r in ROWS)


def run_row(row: Row, env_id: str, seed: int) -> dict:
    """Train ``row`` at ``seed``; a result row of :mod:`course_lib.rl.bench` plus the reset share."""
    rule = {**presets.CARTPOLE_EVAL, **row.rule}
    if row.lib == "sb3":
        out = run_sb3(env_id, seed, rule=rule, name=row.name, **row.changes)
        out["reset_share"] = 0.0
        return out
    build = getattr(presets, row.preset) if row.preset else presets.zoo_cartpole_ppo
    config = build(env_id, seed=seed, **rule, **row.changes)
    from course_lib.rl.trainer import train

    result = train(config, show_progress=False, **row.fns)
    seconds = result.solved_time if result.solved else result.wall_time
    score = result.evaluations[-1][2] if result.evaluations else math.nan
    steps = result.solved_timesteps if result.solved else result.timesteps
    episodes = result.solved_episodes if result.solved else result.episodes
    return {
        "algo": row.name,
        "seed": seed,
        "solved": result.solved,
        "steps_to_threshold": result.solved_timesteps,
        "wall_time_s": round(seconds, 3),
        "timesteps": result.timesteps,
        "episodes_to_threshold": result.solved_episodes,
        "final_eval": score,
        "reset_share": round(episodes / steps, 5),
    }


# -- statistics ----------------------------------------------------------------------------------


def _steps(rows: list[dict]) -> np.ndarray:
    return np.array([r["steps_to_threshold"] if r["solved"] else math.inf for r in rows], float)


def _medians(values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    idx = rng.integers(0, len(values), (BOOTSTRAP_RESAMPLES, len(values)))
    return np.median(values[idx], axis=1)


def _interval(samples: np.ndarray) -> list[float] | None:
    if not np.all(np.isfinite(samples)):
        return None
    lo, hi = np.quantile(samples, [0.025, 0.975], method="inverted_cdf")
    return [float(lo), float(hi)]


def summarize(rows: list[dict], reference: str = "sb3_zoo") -> dict:
    """Per row: solved share, median steps (unsolved = inf) with its 95% bootstrap interval, the
    difference of medians against ``reference`` with its interval, median wall time."""
    rng = np.random.default_rng(0)
    names = list(dict.fromkeys(r["algo"] for r in rows))
    by_name = {n: [r for r in rows if r["algo"] == n] for n in names}
    ref_steps = _steps(by_name[reference]) if reference in by_name else None
    ref_boot = _medians(ref_steps, rng) if ref_steps is not None else None
    ref_wall = (
        statistics.median(r["wall_time_s"] for r in by_name[reference])
        if reference in by_name
        else None
    )
    out = {}
    for name in names:
        mine = by_name[name]
        steps = _steps(mine)
        boot = _medians(steps, rng)
        median = float(np.median(steps))
        wall = statistics.median(r["wall_time_s"] for r in mine)
        entry = {
            "seeds": len(mine),
            "solved": int(np.isfinite(steps).sum()),
            "median_steps": median if math.isfinite(median) else None,
            "median_steps_ci95": _interval(boot),
            "median_wall_time_s": round(wall, 3),
            "median_reset_share": float(statistics.median(r["reset_share"] for r in mine)),
        }
        if ref_steps is not None and name != reference:
            diff = float(np.median(steps) - np.median(ref_steps))
            entry["minus_reference_steps"] = diff if math.isfinite(diff) else None
            entry["minus_reference_ci95"] = _interval(boot - ref_boot)
            entry["reference_over_wall_time"] = round(ref_wall / wall, 2) if wall > 0 else None
        out[name] = entry
    return out


# -- the settings, read off the objects -----------------------------------------------------------


def _singular_values(weight: torch.Tensor) -> str:
    s = torch.linalg.svdvals(weight.detach().double())
    return f"{s.min().item():.4f}-{s.max().item():.4f}"


def _describe(linears, activations) -> str:
    dims = [linears[0].in_features] + [lin.out_features for lin in linears]
    acts = sorted({type(a).__name__ for a in activations})
    return "-".join(str(d) for d in dims) + f" ({', '.join(acts)})"


def settings_check(env_id: str) -> list[dict]:
    """``[{"setting", "sb3", "ours", "same"}]``: what both libraries use with the zoo's settings.

    Read off the objects: both networks (layers, activations, parameters outside them), the
    singular values of every initial weight matrix (before any update), the optimizer, the
    coefficients, and the learning rate each applies in its first update (one rollout of each).
    The last rows describe mechanisms read in the code (``same`` then says whether the
    arithmetic is the same).
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize
    from torch import nn

    from course_lib.rl import trainer
    from course_lib.rl.policies import ActorCritic
    from course_lib.rl.vector import make_vec_env

    zoo = presets.ZOO_CARTPOLE_PPO
    config = presets.zoo_cartpole_ppo(env_id)
    env = sb3_make_vec_env(env_id, n_envs=zoo["n_envs"], seed=0)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=zoo["n_steps"],
        batch_size=zoo["batch_size"],
        gae_lambda=zoo["gae_lambda"],
        gamma=zoo["gamma"],
        n_epochs=zoo["n_epochs"],
        ent_coef=zoo["ent_coef"],
        learning_rate=lambda remaining: remaining * zoo["learning_rate"],
        clip_range=lambda remaining: remaining * zoo["clip_range"],
        seed=0,
        device="cpu",
    )
    sp = model.policy
    vec = make_vec_env(env_id, 1)
    ours = ActorCritic.for_env(vec, hidden=config.hidden, normalize_obs=config.normalize_obs)
    vec.close()

    def linears(module):
        return [m for m in module.modules() if isinstance(m, nn.Linear)]

    def activations(module):
        return [m for m in module.modules() if isinstance(m, nn.Tanh | nn.ReLU | nn.ELU)]

    sb3_pi = linears(sp.mlp_extractor.policy_net) + [sp.action_net]
    sb3_vf = linears(sp.mlp_extractor.value_net) + [sp.value_net]
    ours_pi, ours_vf = list(ours.pi.linears), list(ours.vf.linears)
    in_nets = {id(p) for m in sb3_pi + sb3_vf for p in m.parameters()}
    rows = [
        (
            "policy net",
            _describe(sb3_pi, activations(sp.mlp_extractor.policy_net)),
            _describe(ours_pi, activations(ours.pi)),
        ),
        (
            "value net",
            _describe(sb3_vf, activations(sp.mlp_extractor.value_net)),
            _describe(ours_vf, activations(ours.vf)),
        ),
        (
            "parameters outside the two nets (shared)",
            sum(p.numel() for p in sp.parameters() if id(p) not in in_nets),
            sum(p.numel() for p in ours.parameters())
            - sum(p.numel() for m in ours_pi + ours_vf for p in m.parameters()),
        ),
    ]
    for net, theirs, mine in (("policy", sb3_pi, ours_pi), ("value", sb3_vf, ours_vf)):
        for i, (a, b) in enumerate(zip(theirs, mine)):
            rows.append(
                (
                    f"init: {net} layer {i} singular values (min-max)",
                    _singular_values(a.weight),
                    _singular_values(b.weight),
                )
            )
    rows.append(
        (
            "init: largest absolute bias",
            max(float(m.bias.detach().abs().max()) for m in sb3_pi + sb3_vf),
            max(float(m.bias.detach().abs().max()) for m in ours_pi + ours_vf),
        )
    )

    class FirstUpdate(BaseCallback):
        """Records the learning rate of the first update, then stops at the next step."""

        lr = None

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps > 0 and self.lr is None:
                self.lr = self.model.policy.optimizer.param_groups[0]["lr"]

        def _on_step(self) -> bool:
            return self.lr is None

    first = FirstUpdate()
    model.learn(total_timesteps=zoo["n_timesteps"], callback=first)
    env.close()
    ours_first = trainer.train(
        config.replace(total_episodes=1, solved_threshold=None, eval_every=0, eval_trigger=None),
        show_progress=False,
    )
    adam = sp.optimizer
    rows += [
        ("optimizer", type(adam).__name__, "Adam"),
        ("Adam eps", adam.defaults["eps"], trainer.ADAM_EPS),
        (
            "Adam betas",
            tuple(adam.defaults["betas"]),
            tuple(torch.optim.Adam([torch.zeros(1)]).defaults["betas"]),
        ),
        ("max_grad_norm (one norm over all parameters)", model.max_grad_norm, config.max_grad_norm),
        ("vf_coef", model.vf_coef, config.vf_coef),
        ("ent_coef", model.ent_coef, config.ent_coef),
        (
            "value-loss clipping (clip_range_vf)",
            model.clip_range_vf,
            "not implemented",
            model.clip_range_vf is None,
        ),
        ("target_kl", model.target_kl, config.target_kl),
        ("normalize_advantage", model.normalize_advantage, config.normalize_advantage),
        ("observation normalization", isinstance(model.env, VecNormalize), config.normalize_obs),
        ("gamma, gae_lambda", (model.gamma, model.gae_lambda), (config.gamma, config.gae_lambda)),
        (
            "n_epochs, batch_size",
            (model.n_epochs, model.batch_size),
            (config.n_epochs, config.batch_size),
        ),
        (
            "lr of the first update (linear schedule)",
            first.lr,
            float(ours_first.log.series("train/learning_rate")[1][0]),
        ),
        # mechanisms, read in the code: (name, sb3, ours, same arithmetic?)
        (
            "advantages standardized over",
            f"each minibatch ({model.batch_size} of {model.n_steps * model.n_envs}), std / (n-1)",
            "the rollout's valid samples, std / n",
            False,
        ),
        ("schedule progress", "after the rollout's steps", "before the rollout", False),
        (
            "truncation (TimeLimit)",
            "reward += gamma V(terminal obs)",
            "GAE bootstraps gamma V(final obs)",
            True,
        ),
        (
            "autoreset",
            "inside the terminal step (DummyVecEnv)",
            "NEXT_STEP: one counted reset step",
            False,
        ),
        ("old log-probabilities", "during the rollout", "after it, same weights", True),
    ]
    out = []
    for name, theirs, mine, *same in rows:
        theirs, mine = _plain(theirs), _plain(mine)
        out.append(
            {
                "setting": name,
                "sb3": theirs,
                "ours": mine,
                "same": same[0] if same else theirs == mine,
            }
        )
    return out


def _plain(value):
    if isinstance(value, float):
        return float(f"{value:.6g}")
    if isinstance(value, tuple):
        return str(tuple(_plain(v) for v in value))
    return value


# -- the benchmark ----------------------------------------------------------------------------------


def run(
    quick: bool = False,
    seeds: int = 10,
    first_seed: int = 0,
    rows: tuple[str, ...] | None = None,
    journal: Path | None = None,
) -> dict:
    """The ``rows`` named (default: all; ``quick``: :data:`QUICK_ROWS` at 2 seeds) at seeds
    ``first_seed .. first_seed + seeds - 1``, interleaved seed by seed.

    ``journal``: a JSON-lines file that gets every result as it is made; results already in it
    (same row and seed) are taken from it instead of run again, so that an interrupted run
    resumes where it stopped (their wall times are then from the earlier process).
    """
    if seeds < 1:
        raise ValueError(f"seeds must be at least 1, got {seeds}")
    unknown = sorted(set(rows or ()) - set(ROW_NAMES))
    if unknown:
        raise ValueError(f"unknown rows {unknown}: the rows are {list(ROW_NAMES)}")
    if quick:
        seeds = min(seeds, 2)
    names = set(rows or (QUICK_ROWS if quick else ROW_NAMES)) | {"sb3_zoo"}
    torch.set_num_threads(1)
    env_id = cartpole_id()
    rows = [r for r in ROWS if r.name in names]
    settings = settings_check(env_id)
    # warm-up (imports, first-call allocations) so that neither library pays it in a timed run
    run_ours(
        presets.zoo_cartpole_ppo(env_id, total_timesteps=2048, solved_threshold=None), "warmup"
    )
    run_sb3(env_id, seed=0, total_timesteps=512)
    done = {}
    if journal is not None and Path(journal).exists():
        for line in Path(journal).read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[(r["algo"], r["seed"])] = r
    results = []
    started = time.time()
    for seed in range(first_seed, first_seed + seeds):
        for row in rows:
            result = done.get((row.name, seed))
            if result is None:
                result = run_row(row, env_id, seed)
                if journal is not None:
                    with open(journal, "a") as f:
                        f.write(json.dumps(result) + "\n")
            results.append(result)
    return {
        "env_id": env_id,
        "seeds": seeds,
        "first_seed": first_seed,
        "quick": quick,
        "date": time.strftime("%Y-%m-%d %H:%M", time.localtime(started)),
        "machine": _machine(),
        "rule": presets.CARTPOLE_EVAL,
        "row_changes": {r.name: r.what for r in rows},
        "settings": settings,
        "rows": results,
        "summary": summarize(results),
        "bench_seconds": round(time.time() - started, 1),
    }


def run_sb3_like(config, name: str) -> dict:
    """SB3 PPO with the settings and the evaluation rule of one of our ``TrainConfig``s.

    Every PPO setting of ``config`` is passed on (``n_envs`` single envs in a ``DummyVecEnv``,
    ``VecNormalize(norm_obs=True, norm_reward=False)`` for ``normalize_obs``, ``log_std_init``
    and ``hidden`` through ``policy_kwargs``); the evaluation follows the config's rule
    (``eval_every``, ``eval_episodes``, ``eval_seed``, ``eval_trigger``, ``solved_threshold``,
    ``solved_length``) at the start of each rollout, where our trainer evaluates after its update.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from course_lib.rl.bench import VecNormalizedPolicy
    from course_lib.rl.evaluation import evaluate
    from course_lib.rl.trainer import _is_solved  # the trainer's own rule
    from course_lib.rl.vector import make_vec_env

    if config.algo != "ppo" or config.value_steps or config.reward_scale != 1.0:
        raise ValueError("run_sb3_like: PPO configs without value_steps or reward_scale only")
    start = time.perf_counter()

    def schedule(value, kind):
        return (lambda remaining: remaining * value) if kind == "linear" else value

    class Rule(BaseCallback):
        def __init__(self):
            super().__init__()
            self.last_eval, self.solved_steps, self.solved_time = -math.inf, None, 0.0
            self.score, self.eval_env = math.nan, None

        def _on_rollout_start(self) -> None:
            steps = self.model.num_timesteps
            if steps == 0 or steps - self.last_eval < config.eval_every:
                return
            if config.eval_trigger is not None:
                recent = [
                    i["r"] for i in list(self.model.ep_info_buffer)[-config.trigger_episodes :]
                ]
                if not recent or np.mean(recent) < config.eval_trigger:
                    return
            self.last_eval = steps
            if self.eval_env is None:
                self.eval_env = make_vec_env(config.env_id, config.eval_episodes)
            policy = VecNormalizedPolicy(self.model, env) if config.normalize_obs else self.model
            returns, lengths = evaluate(
                policy, self.eval_env, config.eval_episodes, config.eval_seed, return_lengths=True
            )
            self.score = float(np.mean(returns))
            if _is_solved(config, self.score, int(lengths.min())):
                self.solved_steps, self.solved_time = steps, time.perf_counter() - start

        def _on_step(self) -> bool:
            return self.solved_steps is None

    env = sb3_make_vec_env(config.env_id, n_envs=config.num_envs, seed=config.seed)
    if config.normalize_obs:
        env = VecNormalize(env, norm_obs=True, norm_reward=False)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=config.n_steps,
        batch_size=config.batch_size or config.num_envs * config.n_steps,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        learning_rate=schedule(config.learning_rate, config.lr_schedule),
        clip_range=schedule(config.clip_range, config.clip_schedule),
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm or math.inf,
        target_kl=config.target_kl,
        normalize_advantage=config.normalize_advantage,
        policy_kwargs={
            "log_std_init": config.log_std_init,
            "net_arch": {"pi": list(config.hidden), "vf": list(config.hidden)},
        },
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    rule = Rule()
    model.learn(total_timesteps=config.total_timesteps, callback=rule)
    seconds = rule.solved_time if rule.solved_steps is not None else time.perf_counter() - start
    env.close()
    if rule.eval_env is not None:
        rule.eval_env.close()
    return {
        "algo": name,
        "seed": config.seed,
        "solved": rule.solved_steps is not None,
        "steps_to_threshold": rule.solved_steps,
        "wall_time_s": round(seconds, 3),
        "timesteps": model.num_timesteps,
        "episodes_to_threshold": None,
        "final_eval": rule.score,
        "reset_share": 0.0,
    }


def run_upkie(seeds: int = 5, first_seed: int = 0) -> dict:
    """Ours and SB3 with :func:`presets.upkie_like_ppo` on ``course/UpkieLike-v0``: the same
    settings, budget (5e5 steps) and rule (every 20000 steps, solved when all 10 evaluation
    episodes last 2000 steps), interleaved seed by seed."""
    import gymnasium as gym

    import course_lib  # noqa: F401  (registers the course envs)
    from course_lib.rl.trainer import train

    torch.set_num_threads(1)
    env_id = "course/UpkieLike-v0"
    if env_id not in gym.registry:
        raise ValueError(f"{env_id} is not registered")
    warm = presets.upkie_like_ppo(total_timesteps=4096, solved_length=None, eval_every=0)
    train(warm, show_progress=False)
    run_sb3_like(warm.replace(total_timesteps=2048), "warmup")
    rows = []
    started = time.time()
    for seed in range(first_seed, first_seed + seeds):
        config = presets.upkie_like_ppo(seed=seed)
        result = train(config, show_progress=False)
        rows.append(
            {
                "algo": "ours_upkie_like",
                "seed": seed,
                "solved": result.solved,
                "steps_to_threshold": result.solved_timesteps,
                "wall_time_s": round(result.solved_time if result.solved else result.wall_time, 3),
                "timesteps": result.timesteps,
                "episodes_to_threshold": result.solved_episodes,
                "final_eval": result.evaluations[-1][2] if result.evaluations else math.nan,
                "reset_share": round(
                    (result.solved_episodes if result.solved else result.episodes)
                    / (result.solved_timesteps if result.solved else result.timesteps),
                    5,
                ),
            }
        )
        rows.append(run_sb3_like(config, "sb3_upkie_like"))
    return {
        "env_id": env_id,
        "seeds": seeds,
        "first_seed": first_seed,
        "date": time.strftime("%Y-%m-%d %H:%M", time.localtime(started)),
        "rows": rows,
        "machine": _machine(),
        "reference": "sb3_upkie_like",
        "summary": summarize(rows, reference="sb3_upkie_like"),
        "row_changes": {
            "sb3_upkie_like": "SB3 with presets.upkie_like_ppo's settings",
            "ours_upkie_like": "presets.upkie_like_ppo",
        },
    }


def _machine() -> dict:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": _cpus(),
        "torch": torch.__version__,
        "sb3": _sb3_version(),
        "threads": 1,
    }


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def _sb3_version() -> str:
    import stable_baselines3

    return stable_baselines3.__version__


def format_table(results: dict) -> str:
    """The settings, the summary with intervals, then steps and wall time of every seed."""
    machine = results.get("machine") or _machine()
    reference = results.get("reference", "sb3_zoo")
    lines = [
        f"env {results['env_id']}, {results['seeds']} seeds, {results['date']}, "
        f"{machine['platform']}, {machine['cpus']} cpus, torch "
        f"{machine['torch']}, SB3 {machine['sb3']}, 1 thread",
    ]
    if results.get("settings"):
        lines += ["", "| setting | SB3 | ours | same |", "|---|---|---|---|"]
    for s in results.get("settings", ()):
        lines.append(
            f"| {s['setting']} | {s['sb3']} | {s['ours']} | {'yes' if s['same'] else 'no'} |"
        )
    lines += [
        "",
        f"| run | changes | solved | median steps [95% CI] | minus {reference} [95% CI] "
        f"| median wall (s) | {reference} wall / wall | reset share |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, s in results["summary"].items():
        lines.append(
            f"| {name} | {results['row_changes'][name]} | {s['solved']}/{s['seeds']} "
            f"| {_fmt(s['median_steps'], '.0f')} {_ci(s['median_steps_ci95'])} "
            f"| {_fmt(s.get('minus_reference_steps'), '+.0f')} {_ci(s.get('minus_reference_ci95'), '+.0f')} "
            f"| {s['median_wall_time_s']:.2f} | {_fmt(s.get('reference_over_wall_time'), '.2f')} "
            f"| {100 * s['median_reset_share']:.2f}% |"
        )
    seeds = sorted({r["seed"] for r in results["rows"]})
    for title, cell in (
        (
            "steps to threshold (- : not solved within the budget)",
            lambda r: _fmt(r["steps_to_threshold"], "d"),
        ),
        ("wall time (s)", lambda r: f"{r['wall_time_s']:.2f}"),
    ):
        lines += ["", f"{title}:", "", "| run | " + " | ".join(f"seed {s}" for s in seeds) + " |"]
        lines.append("|---|" + "---|" * len(seeds))
        for name in results["summary"]:
            by_seed = {r["seed"]: r for r in results["rows"] if r["algo"] == name}
            lines.append(f"| {name} | " + " | ".join(cell(by_seed[s]) for s in seeds) + " |")
    return "\n".join(lines)


def _ci(interval, spec: str = ".0f") -> str:
    return "[-]" if interval is None else f"[{interval[0]:{spec}}, {interval[1]:{spec}}]"


def _fmt(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, spec)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4 rows, 2 seeds")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=0, help="e.g. 10: held-out seeds")
    parser.add_argument("--rows", nargs="+", choices=ROW_NAMES, default=None, metavar="ROW")
    parser.add_argument(
        "--journal", type=Path, default=None, help="JSON lines of results so far (resumes a run)"
    )
    parser.add_argument(
        "--upkie", action="store_true", help="ours and SB3 with presets.upkie_like_ppo instead"
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    if args.upkie:
        results = run_upkie(seeds=args.seeds, first_seed=args.first_seed)
        out = args.out.with_name("ppo-ablation-upkie.json") if args.out == DEFAULT_OUT else args.out
        print(format_table(results))
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=2, default=str))
        print(f"results written to {out}")
        return 0
    results = run(
        quick=args.quick,
        seeds=args.seeds,
        first_seed=args.first_seed,
        rows=args.rows,
        journal=args.journal,
    )
    print(format_table(results))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2, default=str))
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
