"""Rollouts of a policy in a batched env, stored time-major, with Gymnasium's NEXT_STEP autoreset.

In NEXT_STEP mode the step that ends an episode returns the *final* observation; the following
call to ``step`` ignores the action of that env and returns the first observation of a new episode
with reward 0. That extra transition (final -> reset) is not part of any episode: it is marked
invalid (``valid = False``) and never learned from. It is also why bootstrapping on truncation is
simple here: the stored observation after a truncated step *is* the final observation.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

from course_lib.rl.policies import ActorCritic


class RolloutBuffer:
    """Collects ``n_steps`` steps of all ``N`` envs per call; keeps episode statistics.

    Arrays after :meth:`collect` (T = n_steps):
        obs ``(T + 1, N, obs_dim)`` raw observations (the last row is the next rollout's start),
        actions ``(T, N)`` or ``(T, N, act_dim)``, rewards ``(T, N)``, terminated/truncated
        ``(T, N)`` bool, valid ``(T, N)`` bool (False on autoreset steps).
    Finished episodes: ``episode_returns`` and ``episode_lengths`` (the last ``stats_window``),
    ``episodes`` (count).
    """

    def __init__(self, env, n_steps: int, seed: int | None = None, stats_window: int = 100):
        if n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, got {n_steps}")
        self.env = env
        self.n_steps = n_steps
        self.num_envs = env.num_envs
        obs_dim = env.single_observation_space.shape[0]
        act_shape = env.single_action_space.shape
        self.obs = np.zeros((n_steps + 1, self.num_envs, obs_dim), dtype=np.float32)
        self.actions = np.zeros((n_steps, self.num_envs, *act_shape), dtype=np.float32)
        self.rewards = np.zeros((n_steps, self.num_envs), dtype=np.float32)
        self.terminated = np.zeros((n_steps, self.num_envs), dtype=bool)
        self.truncated = np.zeros((n_steps, self.num_envs), dtype=bool)
        self.valid = np.ones((n_steps, self.num_envs), dtype=bool)
        self.rows = n_steps
        self._seed = seed
        self._started = False
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._ep_return = np.zeros(self.num_envs)
        self._ep_length = np.zeros(self.num_envs, dtype=np.int64)
        self.episode_returns: deque[float] = deque(maxlen=stats_window)
        self.episode_lengths: deque[int] = deque(maxlen=stats_window)
        self.episodes = 0

    @property
    def dones(self) -> np.ndarray:
        """``(T, N)`` True where an episode ended (terminated or truncated)."""
        return self.terminated | self.truncated

    def _step(self, t: int, env_action: np.ndarray) -> np.ndarray:
        """One env step into row ``t``; returns the ``(N,)`` done flags."""
        obs, reward, term, trunc, _ = self.env.step(env_action)
        self.valid[t] = ~self._autoreset
        self.rewards[t] = reward
        self.terminated[t] = term
        self.truncated[t] = trunc
        self.obs[t + 1] = obs
        self._autoreset = term | trunc
        return self._autoreset

    def _record_episodes(self) -> None:
        """Update the episode statistics from the ``rows`` rows just collected (vectorized)."""
        rows = self.rows
        valid = self.valid[:rows]
        returns = np.where(valid, self.rewards[:rows], 0.0).cumsum(0) + self._ep_return
        lengths = valid.cumsum(0) + self._ep_length
        ends = self.dones[:rows] & valid
        env_idx, t_idx = np.nonzero(ends.T)  # grouped by env, in time order within an env
        if env_idx.size:
            at_end_r, at_end_l = returns[t_idx, env_idx], lengths[t_idx, env_idx]
            first = np.r_[True, env_idx[1:] != env_idx[:-1]]
            prev_r = np.where(first, 0.0, np.r_[0.0, at_end_r[:-1]])
            prev_l = np.where(first, 0, np.r_[0, at_end_l[:-1]])
            order = np.argsort(t_idx, kind="stable")
            self.episode_returns.extend((at_end_r - prev_r)[order].tolist())
            self.episode_lengths.extend((at_end_l - prev_l)[order].tolist())
            self.episodes += int(env_idx.size)
            last = np.r_[env_idx[1:] != env_idx[:-1], True]
            base_r, base_l = np.zeros(self.num_envs), np.zeros(self.num_envs, dtype=np.int64)
            base_r[env_idx[last]] = at_end_r[last]
            base_l[env_idx[last]] = at_end_l[last]
        else:
            base_r, base_l = 0.0, 0
        self._ep_return = returns[-1] - base_r
        self._ep_length = lengths[-1] - base_l

    def collect(self, policy: ActorCritic, generator: torch.Generator | None = None) -> int:
        """Run ``n_steps`` steps of every env with ``policy``'s stochastic actions.

        Returns the number of env steps taken (``n_steps * N``, autoreset steps included).
        """
        if not self._started:
            self.obs[-1], _ = self.env.reset(seed=self._seed)
            self._started = True
        self.obs[0] = self.obs[-1]
        self.rows = self.n_steps
        obs_t = torch.from_numpy(self.obs)
        actions = self.actions.reshape(self.n_steps, self.num_envs, -1)
        with torch.inference_mode():
            noise = policy.draw_noise((self.n_steps, self.num_envs), generator)
            for t in range(self.n_steps):
                stored, env_action = policy.sample(obs_t[t], noise[t])
                actions[t] = stored.numpy().reshape(self.num_envs, -1)
                self._step(t, env_action.numpy())
        self._record_episodes()
        return self.n_steps * self.num_envs

    def collect_episodes(
        self, policy: ActorCritic, max_steps: int, generator: torch.Generator | None = None
    ) -> int:
        """Reset every env and run until each has finished one episode (at most ``max_steps``).

        The arrays then hold ``rows <= max_steps`` rows; ``valid`` is False after each env's
        first ``done``. Returns the number of env steps taken (``rows * N``).
        """
        if max_steps > self.n_steps:
            raise ValueError(f"max_steps={max_steps} exceeds the buffer's n_steps={self.n_steps}")
        self.obs[0], _ = self.env.reset(seed=None if self._started else self._seed)
        self._started = True
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        finished = np.zeros(self.num_envs, dtype=bool)
        obs_t = torch.from_numpy(self.obs)
        actions = self.actions.reshape(self.n_steps, self.num_envs, -1)
        t = 0
        with torch.inference_mode():
            noise = policy.draw_noise((max_steps, self.num_envs), generator)
            while t < max_steps and not finished.all():
                stored, env_action = policy.sample(obs_t[t], noise[t])
                actions[t] = stored.numpy().reshape(self.num_envs, -1)
                self._autoreset = finished.copy()  # steps after an env's first episode: masked
                finished |= self._step(t, env_action.numpy())
                t += 1
        self.rows = t
        self._record_episodes()
        self._autoreset[:] = False
        return t * self.num_envs
