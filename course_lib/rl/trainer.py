"""One training loop for REINFORCE, vanilla policy gradient (VPG) and PPO.

Each iteration: collect a batch with the current policy, turn rewards into returns and
advantages, take minibatch Adam steps on the loss, log, and sometimes evaluate. The pieces that a
lab asks students to write are arguments of :func:`train` (defaults: this package's versions):

- ``returns_fn(rewards, dones, gamma) -> (T, N)`` (REINFORCE),
- ``advantage_fn(rewards, values, next_values, terminated, dones, gamma, lam) -> (T, N)``
  (VPG and PPO),
- ``normalize_fn(advantages) -> advantages``,
- ``policy_loss_fn``: ``(log_probs, weights)`` for REINFORCE and VPG,
  ``(log_probs, old_log_probs, advantages, clip_range)`` for PPO,
- ``value_loss_fn(values, returns)``,
- ``log_prob_fn``: the log-probability of the actions taken under the policy's distribution,
  ``(logits (B, K), actions (B,) int64) -> (B,)`` for a discrete policy,
  ``(mean (B, d), log_std (d,), actions (B, d)) -> (B,)`` for a Gaussian one (default: the
  policy's own, :meth:`ActorCritic.log_prob_entropy`; when given, the gradient of the policy
  loss flows through it, and it computes the old log-probabilities of PPO too).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from course_lib.rl.advantages import gae, normalize_advantages, returns_to_go
from course_lib.rl.buffer import RolloutBuffer
from course_lib.rl.config import TrainConfig
from course_lib.rl.evaluation import evaluate
from course_lib.rl.losses import clipped_surrogate_loss, reinforce_loss, value_loss
from course_lib.rl.monitoring import TrainingLog, check_finite, explained_variance
from course_lib.rl.policies import ActorCritic
from course_lib.rl.vector import as_vector_env, make_vec_env
from course_lib.viz.progress import progress

#: Adam's epsilon (SB3's and CleanRL's for PPO; torch's default is 1e-8).
ADAM_EPS = 1e-5


@dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        policy: the trained :class:`ActorCritic`; config: the run's :class:`TrainConfig`.
        log: the :class:`TrainingLog` of every metric.
        timesteps, episodes, wall_time: env steps, finished episodes and seconds used.
        solved_timesteps, solved_episodes, solved_time: when the evaluation first reached
            ``config.solved_threshold`` (None if it never did).
        evaluations: ``(env steps, seconds, mean return)`` of each evaluation.
        best_timesteps: with ``config.keep_best``, the env steps of the evaluation whose policy
            ``policy`` is (None: the last policy); ``final_policy`` is then the last one.
    """

    policy: ActorCritic
    config: TrainConfig
    log: TrainingLog
    timesteps: int = 0
    episodes: int = 0
    wall_time: float = 0.0
    solved_timesteps: int | None = None
    solved_episodes: int | None = None
    solved_time: float | None = None
    evaluations: list[tuple[int, float, float]] = field(default_factory=list)
    best_timesteps: int | None = None
    final_policy: ActorCritic | None = None

    @property
    def solved(self) -> bool:
        return self.solved_timesteps is not None


@dataclass
class Batch:
    """The valid samples of one rollout, flat: ``(M, ...)`` tensors."""

    obs: torch.Tensor
    actions: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    old_log_probs: torch.Tensor | None
    values: np.ndarray


def _schedule(start: float, kind: str, progress_done: float) -> float:
    return start * (1.0 - progress_done) if kind == "linear" else start


def _log_prob_entropy(policy, obs, actions, fns):
    """``policy.log_prob_entropy(obs, actions)``, or with ``fns["log_prob_fn"]`` when given."""
    log_prob_fn = fns.get("log_prob_fn")
    if log_prob_fn is None:
        return policy.log_prob_entropy(obs, actions)
    out = policy.head(obs)
    if policy.discrete:
        logp = log_prob_fn(out, actions)
    else:
        logp = log_prob_fn(out, policy.log_std, actions)
    if not isinstance(logp, torch.Tensor) or tuple(logp.shape) != (obs.shape[0],):
        raise ValueError(
            f"log_prob_fn returned {type(logp).__name__} of shape "
            f"{tuple(getattr(logp, 'shape', ()))}, expected a torch tensor of shape "
            f"({obs.shape[0]},): one log-probability per sample"
        )
    return logp, policy.entropy(out)


def _prepare(buffer, rows, policy, config, fns) -> Batch:
    """Returns, advantages and flat valid samples of the ``rows`` first rows of ``buffer``."""
    n = buffer.num_envs
    obs_dim = buffer.obs.shape[-1]
    valid = buffer.valid[:rows]
    invalid = ~valid
    rewards = np.where(valid, buffer.rewards[:rows] * config.reward_scale, 0.0)
    dones = buffer.dones[:rows] | invalid  # an autoreset step is a one-step episode of its own
    with torch.no_grad():
        obs_all = torch.from_numpy(buffer.obs[: rows + 1].reshape(-1, obs_dim))
        values_all = policy.value(obs_all).numpy().astype(np.float64).reshape(rows + 1, n)
    values = values_all[:rows]
    if config.algo == "reinforce":
        returns = np.asarray(fns["returns_fn"](rewards, dones, config.gamma), dtype=np.float64)
        advantages = returns - values if config.baseline else returns
    else:
        terminated = buffer.terminated[:rows] | invalid
        advantages = fns["advantage_fn"](
            rewards, values, values_all[1:], terminated, dones, config.gamma, config.gae_lambda
        )
        advantages = np.asarray(advantages, dtype=np.float64)
        returns = advantages + values
    if advantages.shape != rewards.shape:
        raise ValueError(
            f"the returns/advantage function returned shape {advantages.shape}, "
            f"expected {rewards.shape} (time-major, like the rewards)"
        )
    flat = valid.reshape(-1)
    adv = advantages.reshape(-1)[flat]
    if config.normalize_advantage and adv.size > 1:
        adv = np.asarray(fns["normalize_fn"](adv), dtype=np.float64)
    obs = torch.from_numpy(buffer.obs[:rows].reshape(-1, obs_dim)[flat])
    actions = torch.from_numpy(buffer.actions[:rows].reshape(rows * n, -1)[flat])
    if policy.discrete:
        actions = actions[:, 0].long()
    old = None
    if config.algo == "ppo":
        with torch.no_grad():
            old = _log_prob_entropy(policy, obs, actions, fns)[0]
    return Batch(
        obs,
        actions,
        torch.as_tensor(adv, dtype=torch.float32),
        torch.as_tensor(returns.reshape(-1)[flat], dtype=torch.float32),
        old,
        values.reshape(-1)[flat],
    )


def _name_non_finite(losses: dict[str, torch.Tensor], where: str) -> None:
    for name, value in losses.items():
        check_finite(name, float(value.detach()), where)
    check_finite("train/loss", math.nan, where)


def _update(policy, optimizer, batch: Batch, config, fns, lr, clip, rng) -> dict[str, float]:
    """Minibatch epochs of Adam on the batch; returns the SB3-named training metrics."""
    for group in optimizer.param_groups:
        group["lr"] = lr
    params = [p for g in optimizer.param_groups for p in g["params"]]
    m = batch.obs.shape[0]
    size = m if config.batch_size <= 0 else min(config.batch_size, m)
    use_value = config.algo != "reinforce" or config.baseline
    sums = {"pg": [], "vf": [], "ent": [], "kl": [], "clip": [], "loss": []}
    where = "(during the policy update)"
    stop = False
    for _ in range(config.n_epochs):
        perm = torch.from_numpy(rng.permutation(m))
        for start in range(0, m, size):
            idx = perm[start : start + size]
            obs, actions, adv = batch.obs[idx], batch.actions[idx], batch.advantages[idx]
            logp, entropy = _log_prob_entropy(policy, obs, actions, fns)
            if config.algo == "ppo":
                pg = fns["policy_loss_fn"](logp, batch.old_log_probs[idx], adv, clip)
            else:
                pg = fns["policy_loss_fn"](logp, adv)
            ent = -entropy.mean()
            loss = pg + config.ent_coef * ent
            vf = torch.zeros(())
            if use_value:
                vf = fns["value_loss_fn"](policy.value(obs), batch.returns[idx])
                loss = loss + config.vf_coef * vf
            if not math.isfinite(loss.item()):
                _name_non_finite(
                    {
                        "train/policy_gradient_loss": pg,
                        "train/value_loss": vf,
                        "train/entropy_loss": ent,
                    },
                    where,
                )
            with torch.no_grad():
                if batch.old_log_probs is not None:
                    log_ratio = logp - batch.old_log_probs[idx]
                    kl = ((torch.exp(log_ratio) - 1.0) - log_ratio).mean()
                    sums["kl"].append(kl)
                    sums["clip"].append(((torch.exp(log_ratio) - 1.0).abs() > clip).float().mean())
                for key, value in (("pg", pg), ("vf", vf), ("ent", ent), ("loss", loss)):
                    sums[key].append(value.detach())
            # SB3's order: a minibatch whose KL to the rollout's policy is already past
            # 1.5 target_kl stops the epochs before its step (its metrics are still logged).
            if config.target_kl is not None and sums["kl"]:
                if sums["kl"][-1].item() > 1.5 * config.target_kl:
                    stop = True
                    break
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if config.max_grad_norm:
                torch.nn.utils.clip_grad_norm_(params, config.max_grad_norm)
            optimizer.step()
        if stop:
            break
    for _ in range(config.value_steps if use_value else 0):
        vf = fns["value_loss_fn"](policy.value(batch.obs), batch.returns)
        check_finite("train/value_loss", vf.item(), "(during the value-function steps)")
        optimizer.zero_grad(set_to_none=True)
        (config.vf_coef * vf).backward()
        if config.max_grad_norm:
            torch.nn.utils.clip_grad_norm_(params, config.max_grad_norm)
        optimizer.step()
    mean = {k: (torch.stack(v).mean().item() if v else math.nan) for k, v in sums.items()}
    metrics = {
        "train/policy_gradient_loss": mean["pg"],
        "train/entropy_loss": mean["ent"],
        "train/loss": mean["loss"],
        "train/learning_rate": lr,
    }
    if use_value:
        metrics["train/value_loss"] = mean["vf"]
        metrics["train/explained_variance"] = explained_variance(
            batch.values, batch.returns.numpy()
        )
    if config.algo == "ppo":
        metrics.update(
            {
                "train/approx_kl": mean["kl"],
                "train/clip_fraction": mean["clip"],
                "train/clip_range": clip,
            }
        )
    for name in ("train/policy_gradient_loss", "train/value_loss", "train/entropy_loss"):
        if name in metrics:
            check_finite(name, metrics[name], where)
    return metrics


def train(
    config: TrainConfig,
    env=None,
    *,
    returns_fn: Callable = returns_to_go,
    advantage_fn: Callable = gae,
    normalize_fn: Callable = normalize_advantages,
    policy_loss_fn: Callable | None = None,
    value_loss_fn: Callable = value_loss,
    log_prob_fn: Callable | None = None,
    show_progress: bool | None = None,
    num_threads: int | None = 1,
    eval_env=None,
) -> TrainResult:
    """Train a policy with ``config.algo`` on ``env`` (default: ``config.env_id``, batched).

    Args:
        config: the run's :class:`TrainConfig` (seeded by ``config.seed``: one
            ``numpy.random.SeedSequence(seed)`` spawns independent streams for the initial
            weights, the action noise, the minibatches and the env's first reset).
        env: a Gymnasium ``VectorEnv`` (NEXT_STEP autoreset) or a single ``Env`` (wrapped);
            default ``make_vec_env(config.env_id, config.num_envs)``.
        eval_env: where evaluations run (only when ``config`` asks for them): a ``VectorEnv`` of
            ``config.eval_episodes`` envs, or a factory ``eval_env(num_envs) -> VectorEnv``
            building the same wrapper stack as ``env``. Default: ``config.env_id`` (with
            ``config.env_kwargs``) when ``env`` is None; a given ``env`` needs one (ValueError
            otherwise: an unwrapped evaluation env would not match the policy's spaces).
        returns_fn, advantage_fn, normalize_fn, policy_loss_fn, value_loss_fn, log_prob_fn: the
            pluggable pieces (see the module docstring); ``policy_loss_fn`` defaults to
            :func:`reinforce_loss` (REINFORCE, VPG) or :func:`clipped_surrogate_loss` (PPO),
            ``log_prob_fn`` to the policy's own log-probabilities.
        show_progress: tqdm bar on stdout (default: on, except under nbgrader).
        num_threads: torch threads during training (1 is fastest for small MLPs); restored after.

    Raises:
        NonFiniteLossError: a loss became NaN or infinite (the message names the metric).
    """
    start_time = time.perf_counter()
    if policy_loss_fn is None:
        policy_loss_fn = clipped_surrogate_loss if config.algo == "ppo" else reinforce_loss
    fns = {
        "returns_fn": returns_fn,
        "advantage_fn": advantage_fn,
        "normalize_fn": normalize_fn,
        "policy_loss_fn": policy_loss_fn,
        "value_loss_fn": value_loss_fn,
        "log_prob_fn": log_prob_fn,
    }
    previous_threads = torch.get_num_threads()
    if num_threads:
        torch.set_num_threads(num_threads)
    vec = (
        make_vec_env(config.env_id, config.num_envs, **config.env_kwargs)
        if env is None
        else as_vector_env(env)
    )
    init_seed, noise_seed, batch_seed, env_seed = _spawn_seeds(config.seed, 4)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(init_seed)
        policy = ActorCritic.for_env(
            vec,
            hidden=config.hidden,
            log_std_init=config.log_std_init,
            normalize_obs=config.normalize_obs,
        )
    generator = torch.Generator().manual_seed(noise_seed)
    rng = np.random.default_rng(batch_seed)
    optimizer = torch.optim.Adam(
        policy.parameters(), lr=config.learning_rate, eps=ADAM_EPS, foreach=True
    )
    buffer = RolloutBuffer(vec, config.n_steps, seed=env_seed)
    log = TrainingLog(config.log_dir)
    result = TrainResult(policy, config, log)
    evaluates = _evaluates(config)
    if evaluates and env is not None and eval_env is None:
        raise ValueError(
            "train: an env was given and the config evaluates (eval_every, solved_threshold or "
            "solved_length): pass eval_env, a VectorEnv or factory with the same wrappers"
        )
    eval_factory = eval_env if callable(eval_env) and not hasattr(eval_env, "step") else None
    own_eval_env = eval_env is None or eval_factory is not None
    eval_vec = None if own_eval_env else eval_env
    last_eval = -math.inf
    checkpoints = []  # (score, env steps, state dict) of every evaluation, with keep_best
    bar = progress(total=config.total_timesteps, desc=config.algo, disable=_disabled(show_progress))
    try:
        while result.timesteps < config.total_timesteps:
            done_fraction = result.timesteps / config.total_timesteps
            lr = _schedule(config.learning_rate, config.lr_schedule, done_fraction)
            clip = _schedule(config.clip_range, config.clip_schedule, done_fraction)
            if config.algo == "reinforce":
                steps = buffer.collect_episodes(policy, config.n_steps, generator)
                rows = buffer.rows
            else:
                steps = buffer.collect(policy, generator)
                rows = config.n_steps
            result.timesteps += steps
            result.episodes = buffer.episodes
            batch = _prepare(buffer, rows, policy, config, fns)
            metrics = _update(policy, optimizer, batch, config, fns, lr, clip, rng)
            policy.normalizer.update(batch.obs.numpy())
            elapsed = time.perf_counter() - start_time
            if buffer.episode_returns:
                metrics["rollout/ep_rew_mean"] = float(np.mean(buffer.episode_returns))
                metrics["rollout/ep_len_mean"] = float(np.mean(buffer.episode_lengths))
            metrics["time/fps"] = result.timesteps / elapsed
            metrics["time/total_timesteps"] = result.timesteps
            metrics["time/episodes"] = result.episodes
            recent = list(buffer.episode_returns)[-config.trigger_episodes :]
            recent_mean = float(np.mean(recent)) if recent else -math.inf
            if _should_evaluate(config, result.timesteps, last_eval, recent_mean):
                last_eval = result.timesteps
                if eval_vec is None:
                    eval_vec = (
                        eval_factory(config.eval_episodes)
                        if eval_factory is not None
                        else make_vec_env(config.env_id, config.eval_episodes, **config.env_kwargs)
                    )
                returns, lengths = evaluate(
                    policy, eval_vec, config.eval_episodes, config.eval_seed, return_lengths=True
                )
                score = float(np.mean(returns))
                metrics["eval/mean_reward"] = score
                metrics["eval/mean_ep_length"] = float(np.mean(lengths))
                now = time.perf_counter() - start_time
                if config.keep_best:
                    checkpoints.append(
                        (score, result.timesteps, copy.deepcopy(policy.state_dict()))
                    )
                result.evaluations.append((result.timesteps, now, score))
                if _is_solved(config, score, int(lengths.min())):
                    result.solved_timesteps, result.solved_time = result.timesteps, now
                    result.solved_episodes = result.episodes
            log.record(result.timesteps, metrics)
            bar.update(steps)
            if "rollout/ep_rew_mean" in metrics:
                bar.set_postfix(ep_rew_mean=f"{metrics['rollout/ep_rew_mean']:.1f}", refresh=False)
            if result.solved or (
                config.total_episodes is not None and result.episodes >= config.total_episodes
            ):
                break
    finally:
        _finish_bar(bar, result, evaluates)
        log.close()
        if own_eval_env and eval_vec is not None:
            eval_vec.close()
        if env is None:
            vec.close()
        torch.set_num_threads(previous_threads)
    best = _kept_checkpoint(checkpoints, config.keep_best_within)
    if best is not None:
        result.final_policy = policy
        result.policy = copy.deepcopy(policy)
        result.policy.load_state_dict(best[2])
        result.best_timesteps = best[1]
    result.wall_time = time.perf_counter() - start_time
    return result


def _kept_checkpoint(checkpoints: list, within: float):
    """The checkpoint ``keep_best`` returns: the latest whose score is at least the best score
    minus ``within`` times its magnitude (``within = 0``: the first with the best score)."""
    if not checkpoints:
        return None
    top = max(score for score, _, _ in checkpoints)
    if within == 0.0:
        return next(c for c in checkpoints if c[0] == top)
    floor = top - within * abs(top)
    return [c for c in checkpoints if c[0] >= floor][-1]


def _spawn_seeds(seed: int, k: int) -> list[int]:
    """``k`` independent integer seeds (each < 2**63) from ``SeedSequence(seed).spawn(k)``."""
    children = np.random.SeedSequence(seed).spawn(k)
    return [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in children]


def _finish_bar(bar, result: TrainResult, evaluates: bool) -> None:
    """Close the progress bar: full (green in notebooks) when the run solved its task, red
    with "(not solved)" when it had a target and missed it, as it stands otherwise."""
    if result.solved:
        bar.total = bar.n
        bar.refresh()
    elif evaluates and (result.config.solved_threshold is not None or result.config.solved_length):
        bar.colour = "red"
        bar.set_description(f"{result.config.algo} (not solved)", refresh=True)
    bar.close()


def _evaluates(config: TrainConfig) -> bool:
    """Whether the run's config asks for evaluations at all."""
    return bool(
        config.solved_threshold is not None or config.solved_length is not None or config.eval_every
    )


def _disabled(show_progress: bool | None) -> bool | None:
    return None if show_progress is None else not show_progress


def _is_solved(config: TrainConfig, mean_return: float, shortest: int) -> bool:
    if config.solved_threshold is None and config.solved_length is None:
        return False
    ok_return = config.solved_threshold is None or mean_return >= config.solved_threshold
    ok_length = config.solved_length is None or shortest >= config.solved_length
    return ok_return and ok_length


def _should_evaluate(config: TrainConfig, steps: int, last_eval: float, recent: float) -> bool:
    """Evaluate every ``eval_every`` steps once the recent training return reaches the trigger."""
    if not _evaluates(config):
        return False
    if steps - last_eval < config.eval_every and steps < config.total_timesteps:
        return False
    if config.eval_trigger is None:
        return True
    return recent >= config.eval_trigger
