"""Tuned training configurations (the hyperparameters reported in benchmarks/RESULTS.md).

``ZOO_CARTPOLE_PPO`` is rl-baselines3-zoo's PPO setting for CartPole-v1, used for SB3 in the
benchmark (and for ours in :func:`zoo_cartpole_ppo`). The others are ours, tuned by hand (a few
dozen runs each) on seeds 0-4, which are also the benchmark's seeds: its numbers are in-sample for
our settings, as they are for the zoo's. :func:`cartpole_ppo_efficient` (issue 29) was tuned on
seeds 0-9 and checked on seeds 10-19.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_lib.rl.config import TrainConfig
from course_lib.rl.evaluation import evaluate

#: rl-baselines3-zoo hyperparameters for PPO on CartPole-v1 (SB3 names).
ZOO_CARTPOLE_PPO = {
    "n_envs": 8,
    "n_steps": 32,
    "batch_size": 256,
    "gae_lambda": 0.8,
    "gamma": 0.98,
    "n_epochs": 20,
    "ent_coef": 0.0,
    "learning_rate": 1e-3,  # linear decay to 0
    "clip_range": 0.2,  # linear decay to 0
    "n_timesteps": 100_000,
}

#: How every CartPole run is judged: deterministic evaluation on 20 episodes, mean >= 475,
#: tried at most every 5000 env steps once the last 10 training episodes average 400.
CARTPOLE_EVAL = {
    "solved_threshold": 475.0,
    "eval_episodes": 20,
    "eval_every": 5_000,
    "eval_trigger": 400.0,
    "trigger_episodes": 10,
}


#: Pendulum-v1 counts as solved when the final deterministic policy averages more than this.
PENDULUM_TARGET = -200.0


def cartpole_ppo(env_id: str = "CartPole-v1", **changes) -> TrainConfig:
    """Our PPO for CartPole: 16 envs x 64 steps, 6 epochs of 512-sample minibatches, lr 5e-3."""
    config = TrainConfig(
        algo="ppo",
        env_id=env_id,
        num_envs=16,
        n_steps=64,
        batch_size=512,
        n_epochs=6,
        gamma=0.98,
        gae_lambda=0.8,
        learning_rate=5e-3,
        lr_schedule="linear",
        clip_range=0.2,
        clip_schedule="linear",
        ent_coef=0.0,
        total_timesteps=100_000,
        **CARTPOLE_EVAL,
    )
    return config.replace(**changes)


def zoo_cartpole_ppo(env_id: str = "CartPole-v1", **changes) -> TrainConfig:
    """:data:`ZOO_CARTPOLE_PPO` in our trainer: 8 envs x 32 steps, 20 epochs of the whole batch.

    The settings SB3 runs with in the benchmarks, so that ours and SB3 can be compared with the
    same hyperparameters (``benchmarks/bench_ppo_ablation.py``); judged by :data:`CARTPOLE_EVAL`.
    Everything the zoo does not set is SB3's default, which is also ours (max_grad_norm 0.5,
    vf_coef 0.5, advantages standardized, 64x64 tanh actor and critic, no observation
    normalization).
    """
    zoo = ZOO_CARTPOLE_PPO
    config = TrainConfig(
        algo="ppo",
        env_id=env_id,
        num_envs=zoo["n_envs"],
        n_steps=zoo["n_steps"],
        batch_size=zoo["batch_size"],
        n_epochs=zoo["n_epochs"],
        gamma=zoo["gamma"],
        gae_lambda=zoo["gae_lambda"],
        learning_rate=zoo["learning_rate"],
        lr_schedule="linear",
        clip_range=zoo["clip_range"],
        clip_schedule="linear",
        ent_coef=zoo["ent_coef"],
        total_timesteps=zoo["n_timesteps"],
        **CARTPOLE_EVAL,
    )
    return config.replace(**changes)


def cartpole_ppo_efficient(env_id: str = "CartPole-v1", **changes) -> TrainConfig:
    """The zoo's PPO for CartPole with three changes: lr 5e-3, 10 epochs, observation normalization.

    8 envs x 32 steps (the zoo's rollouts, so evaluations fall where SB3's do), 10 epochs of the
    whole 256-sample batch (half the zoo's Adam steps per rollout), lr 5e-3 and clip range 0.2
    both linear to 0, running observation normalization, gamma 0.98, lambda 0.8. The ablation of
    ``benchmarks/bench_ppo_ablation.py`` (issue 29) found the zoo's lr of 1e-3 and the missing
    observation normalization to cost the most env steps; with both changed, 10 epochs suffice.
    Tuned on seeds 0-9 (about twenty settings tried), checked on seeds 10-19
    (``benchmarks/RESULTS.md``). Judged by :data:`CARTPOLE_EVAL`.
    """
    return zoo_cartpole_ppo(env_id, n_epochs=10, learning_rate=5e-3, normalize_obs=True).replace(
        **changes
    )


def cartpole_vpg(env_id: str = "CartPole-v1", **changes) -> TrainConfig:
    """Vanilla policy gradient with GAE: one full-batch policy step per rollout."""
    config = TrainConfig(
        algo="vpg",
        env_id=env_id,
        num_envs=16,
        n_steps=64,
        batch_size=0,
        n_epochs=1,
        value_steps=10,
        gamma=0.99,
        gae_lambda=0.95,
        learning_rate=1e-2,
        total_timesteps=200_000,
        **CARTPOLE_EVAL,
    )
    return config.replace(**changes)


def cartpole_reinforce(env_id: str = "CartPole-v1", **changes) -> TrainConfig:
    """REINFORCE with a learned baseline: batches of 8 full episodes, one policy step each."""
    config = TrainConfig(
        algo="reinforce",
        env_id=env_id,
        num_envs=8,
        n_steps=500,
        batch_size=0,
        n_epochs=1,
        value_steps=10,
        gamma=0.99,
        learning_rate=1e-2,
        baseline=True,
        total_timesteps=300_000,
        **CARTPOLE_EVAL,
    )
    return config.replace(**changes)


@dataclass(frozen=True)
class ReinforceLoop:
    """The settings of lab 3's own REINFORCE loop on one task (the student writes the loop).

    Each iteration collects ``num_envs`` whole episodes (:class:`~course_lib.rl.episodes.
    EpisodeCollector`) and takes one Adam step (``learning_rate``, torch's other defaults) on
    them; the run stops when :meth:`solved` or after ``episodes`` episodes. Measured with lab 3's
    reference on training seeds 0-9 (2026-12-17, 2 shared cores): every run solved, CartPole after
    136-280 episodes, the continuous cart-pole after 160-376, each in 1-8 s. (With a learning
    rate of 1e-2, CartPole seed 2 was still at 130 after the 800 episodes.)

    Attributes:
        env_id: the task; num_envs: episodes per iteration; gamma: the discount.
        episodes: the budget of episodes of a run.
        target: a deterministic mean return over ``eval_episodes`` episodes (seeded from
            ``eval_seed``) that counts as solved; eval_trigger: the batch's mean return from which
            an evaluation is worth its cost.
        hidden, log_std_init: the policy's (:meth:`EpisodeCollector.new_policy`).
    """

    env_id: str
    num_envs: int = 8
    learning_rate: float = 5e-3
    gamma: float = 0.99
    episodes: int = 800
    target: float = 475.0
    eval_trigger: float = 400.0
    eval_episodes: int = 20
    eval_seed: int = 10_000
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = 0.0

    def score(self, policy) -> float:
        """The deterministic mean return of ``policy`` on the evaluation episodes."""
        return float(np.mean(evaluate(policy, self.env_id, self.eval_episodes, self.eval_seed)))

    def solved(self, policy) -> bool:
        """Whether ``policy``'s deterministic evaluation reaches the target."""
        return self.score(policy) >= self.target


#: Lab 3's tasks: CartPole (discrete pushes) and the cart-pole with a continuous force.
REINFORCE_LOOPS = {
    env_id: ReinforceLoop(env_id)
    for env_id in ("course/CartPole-v1", "course/CartPoleContinuous-v0")
}


def reinforce_loop(env_id: str) -> ReinforceLoop:
    """Lab 3's settings for ``env_id`` (one of :data:`REINFORCE_LOOPS`)."""
    if env_id not in REINFORCE_LOOPS:
        raise ValueError(
            f"no REINFORCE loop settings for {env_id!r}: lab 3's tasks are {sorted(REINFORCE_LOOPS)}"
        )
    return REINFORCE_LOOPS[env_id]


def pendulum_ppo(**changes) -> TrainConfig:
    """PPO on Gymnasium's Pendulum-v1 (always truncated at 200 steps: bootstrapping matters).

    Runs its full budget of 2e5 steps (no early stop: a first evaluation above -200 can be luck);
    judge it by :data:`PENDULUM_TARGET` on fresh episodes afterwards.
    """
    config = TrainConfig(
        algo="ppo",
        env_id="Pendulum-v1",
        num_envs=8,
        n_steps=256,
        batch_size=512,
        n_epochs=20,
        gamma=0.95,
        gae_lambda=0.95,
        learning_rate=1e-3,
        lr_schedule="linear",
        clip_range=0.2,
        ent_coef=0.0,
        normalize_obs=True,
        reward_scale=0.1,
        log_std_init=-0.5,
        total_timesteps=200_000,
        eval_every=20_000,
        eval_episodes=20,
    )
    return config.replace(**changes)


def upkie_like_ppo(**changes) -> TrainConfig:
    """PPO on ``course/UpkieLike-v0``: solved when every evaluation episode lasts 2000 steps (10 s)."""
    config = TrainConfig(
        algo="ppo",
        env_id="course/UpkieLike-v0",
        num_envs=32,
        n_steps=64,
        batch_size=1024,
        n_epochs=5,
        gamma=0.99,
        gae_lambda=0.95,
        learning_rate=1e-3,
        lr_schedule="linear",
        clip_range=0.2,
        normalize_obs=True,
        log_std_init=0.0,
        total_timesteps=500_000,
        solved_length=2000,
        eval_every=20_000,
        eval_episodes=10,
    )
    return config.replace(**changes)
