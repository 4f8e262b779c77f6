"""Whole episodes of a policy, one per env of a batched env: the rollouts of lab 3's own loop.

:class:`EpisodeCollector` is the one piece of a REINFORCE loop that lab 3 gives: it runs a policy
on ``num_envs`` copies of an env until each has finished one episode and hands the episodes back
as plain arrays, one :class:`Episode` each. What to learn from them is the student's (the update
and the loop around it). It is a thin layer over :meth:`RolloutBuffer.collect_episodes
<course_lib.rl.buffer.RolloutBuffer.collect_episodes>` (the trainer's REINFORCE rollouts) and is
seeded like :func:`course_lib.rl.train`: one ``numpy.random.SeedSequence(seed)`` spawns the
streams of the initial weights (:meth:`EpisodeCollector.new_policy`), the action noise and the
envs' first reset, so that one seed fixes a whole run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from course_lib.rl.buffer import RolloutBuffer
from course_lib.rl.policies import ActorCritic
from course_lib.rl.vector import make_vec_env


@dataclass(frozen=True)
class Episode:
    """One finished episode of ``T`` steps.

    Attributes:
        obs: ``(T, obs_dim)`` float32, the observation at each step (before its action).
        actions: ``(T,)`` int64 (discrete policy) or ``(T, act_dim)`` float32 (Gaussian policy:
            the actions as drawn, before clipping to the action bounds).
        rewards: ``(T,)`` float32, the reward of each step.
        terminated: True if the episode ended in a terminal state, False if it was truncated
            (by the time limit or the collector's ``max_steps``).
    """

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: bool

    def __len__(self) -> int:
        return len(self.rewards)


class EpisodeCollector:
    """``num_envs`` copies of ``env_id``, run by a policy one episode each per :meth:`collect`.

    Args:
        env_id: a Gymnasium id (the course's batched numpy version is used when it has one).
        num_envs: episodes per call of :meth:`collect`.
        seed: fixes the initial weights of :meth:`new_policy`, the action noise and the envs'
            first reset (each later ``collect`` continues the envs' random streams).
        max_steps: an episode longer than this is cut (default: the env's time limit).

    Attributes:
        episodes: episodes collected so far; steps: env steps taken so far.
    """

    def __init__(self, env_id: str, num_envs: int, seed: int, max_steps: int | None = None):
        self.env_id = env_id
        self.env = make_vec_env(env_id, num_envs)
        limit = max_steps or getattr(self.env.unwrapped, "max_episode_steps", None)
        if limit is None:
            spec_limit = (
                getattr(self.env.spec, "max_episode_steps", None) if self.env.spec else None
            )
            limit = spec_limit
        if not limit:
            raise ValueError(
                f"EpisodeCollector: {env_id} has no time limit; pass max_steps (the longest "
                "episode to run)"
            )
        self.max_steps = int(limit)
        children = np.random.SeedSequence(seed).spawn(3)
        init_seed, noise_seed, env_seed = (
            int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in children
        )
        self._init_seed = init_seed
        self.generator = torch.Generator().manual_seed(noise_seed)
        self.buffer = RolloutBuffer(self.env, self.max_steps, seed=env_seed)
        self.episodes = 0
        self.steps = 0

    def new_policy(self, **kwargs) -> ActorCritic:
        """A fresh :class:`ActorCritic` for the env, its weights drawn from the collector's seed
        (``kwargs``: ``hidden``, ``log_std_init``; the global torch RNG is left as it was)."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self._init_seed)
            return ActorCritic.for_env(self.env, **kwargs)

    def collect(self, policy: ActorCritic) -> list[Episode]:
        """Reset every env and run ``policy``'s stochastic actions until each env has finished
        one episode; returns the ``num_envs`` episodes, in env order."""
        buffer = self.buffer
        self.steps += buffer.collect_episodes(policy, self.max_steps, self.generator)
        rows = buffer.rows
        valid = buffer.valid[:rows]
        done = buffer.dones[:rows]
        episodes = []
        for i in range(buffer.num_envs):
            length = int(valid[:, i].sum())  # valid until and including the env's first done
            actions = buffer.actions[:length, i]
            if policy.discrete:
                actions = actions.reshape(length, -1)[:, 0].astype(np.int64)
            episodes.append(
                Episode(
                    obs=buffer.obs[:length, i].copy(),
                    actions=actions.copy(),
                    rewards=buffer.rewards[:length, i].copy(),
                    terminated=bool(buffer.terminated[length - 1, i])
                    if done[:, i].any()
                    else False,
                )
            )
        self.episodes += len(episodes)
        return episodes

    def close(self) -> None:
        self.env.close()
