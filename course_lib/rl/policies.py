"""Actor-critic policies as small torch MLPs, for discrete and continuous actions.

- Discrete (``gymnasium.spaces.Discrete``): a categorical distribution over the MLP's logits.
- Continuous (``gymnasium.spaces.Box``): a diagonal Gaussian whose mean is the MLP's output and
  whose log standard deviation is a learned vector independent of the state. Sampled actions are
  stored as drawn (their log-probability is exact) and clipped to the action bounds for the env.

The observation normalizer lives inside the module (as buffers), so saving the weights saves the
normalization statistics with them.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


class RunningNormalizer(nn.Module):
    """Running mean and variance of observations; ``forward`` standardizes and clips to +-10.

    Disabled normalizers are the identity. Statistics are updated only by :meth:`update`,
    which takes a batch of raw observations ``(B, obs_dim)`` (Chan et al.'s parallel update).
    """

    def __init__(self, obs_dim: int, enabled: bool = True, clip: float = 10.0):
        super().__init__()
        self.enabled = enabled
        self.clip = clip
        self.register_buffer("mean", torch.zeros(obs_dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(obs_dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))
        self._refresh()

    def _refresh(self) -> None:
        self._shift = self.mean.float()
        self._scale = 1.0 / torch.sqrt(self.var.float() + 1e-8)

    def update(self, batch: np.ndarray) -> None:
        if not self.enabled or len(batch) == 0:
            return
        batch = torch.as_tensor(np.asarray(batch, dtype=np.float64))
        b_mean, b_var, b_count = batch.mean(0), batch.var(0, unbiased=False), batch.shape[0]
        delta = b_mean - self.mean
        total = self.count + b_count
        new_mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total
        self.mean.copy_(new_mean)
        self.var.copy_(m2 / total)
        self.count.fill_(float(total))
        self._refresh()

    def _load_from_state_dict(self, *args, **kwargs):
        super()._load_from_state_dict(*args, **kwargs)
        self._refresh()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return obs
        return torch.clamp((obs - self._shift) * self._scale, -self.clip, self.clip)


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, out_gain: float) -> nn.Sequential:
    """Tanh MLP with orthogonal initialization (gain sqrt(2) inside, ``out_gain`` at the output)."""
    layers: list[nn.Module] = []
    sizes = (in_dim, *hidden)
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.Tanh()]
    layers.append(nn.Linear(sizes[-1], out_dim))
    for layer in layers:
        if isinstance(layer, nn.Linear):
            last = layer is layers[-1]
            nn.init.orthogonal_(layer.weight, gain=out_gain if last else math.sqrt(2.0))
            nn.init.zeros_(layer.bias)
    net = nn.Sequential(*layers)
    net.linears = tuple(layer for layer in layers if isinstance(layer, nn.Linear))
    return net


def forward(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``net(x)`` for an :func:`mlp`, without ``nn.Module.__call__``'s per-layer overhead."""
    *hidden, last = net.linears
    for layer in hidden:
        x = torch.tanh(F.linear(x, layer.weight, layer.bias))
    return F.linear(x, last.weight, last.bias)


def space_spec(space: gym.Space) -> dict:
    """A plain-dict description of an action space (saved with the policy)."""
    if isinstance(space, gym.spaces.Discrete):
        return {"kind": "discrete", "n": int(space.n)}
    if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        return {"kind": "box", "low": space.low.tolist(), "high": space.high.tolist()}
    raise TypeError(
        f"action space {space} is not supported: use Discrete or a 1-D Box (flatten it first)"
    )


def _categorical_entropy(logp_all: torch.Tensor) -> torch.Tensor:
    """``-sum_a p_a log p_a`` from log-probabilities ``(B, K)`` -> ``(B,)``."""
    return -(logp_all.exp() * logp_all).sum(-1)


def _gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """Entropy of a diagonal Gaussian from its log standard deviations ``(B, d)`` -> ``(B,)``."""
    return (log_std + 0.5 * (1.0 + math.log(2 * math.pi))).sum(-1)


class ActorCritic(nn.Module):
    """A policy network and a value network over (normalized) observations.

    Args:
        obs_dim: length of the flat observation vector.
        action: :func:`space_spec` of the single-env action space.
        hidden: hidden layer sizes of both networks (default 64 x 64, tanh).
        log_std_init: initial log standard deviation of a Gaussian policy.
        normalize_obs: keep running observation statistics and standardize inputs.
    """

    def __init__(
        self,
        obs_dim: int,
        action: dict,
        hidden: tuple[int, ...] = (64, 64),
        log_std_init: float = 0.0,
        normalize_obs: bool = False,
    ):
        super().__init__()
        self.spec = {
            "obs_dim": int(obs_dim),
            "action": dict(action),
            "hidden": [int(h) for h in hidden],
            "log_std_init": float(log_std_init),
            "normalize_obs": bool(normalize_obs),
        }
        self.discrete = action["kind"] == "discrete"
        self.normalizer = RunningNormalizer(obs_dim, enabled=normalize_obs)
        out = action["n"] if self.discrete else len(action["low"])
        self.pi = mlp(obs_dim, tuple(hidden), out, out_gain=0.01)
        self.vf = mlp(obs_dim, tuple(hidden), 1, out_gain=1.0)
        if not self.discrete:
            self.log_std = nn.Parameter(torch.full((out,), float(log_std_init)))
            self.register_buffer("low", torch.tensor(action["low"], dtype=torch.float32))
            self.register_buffer("high", torch.tensor(action["high"], dtype=torch.float32))

    @classmethod
    def for_env(cls, env, **kwargs) -> ActorCritic:
        """Build a policy for a Gymnasium env or vector env (uses its single-env spaces)."""
        obs_space = getattr(env, "single_observation_space", env.observation_space)
        act_space = getattr(env, "single_action_space", env.action_space)
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise TypeError(f"observation space {obs_space} is not a 1-D Box: flatten it first")
        return cls(obs_space.shape[0], space_spec(act_space), **kwargs)

    # -- distributions --------------------------------------------------------------------------

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """``(B, obs_dim)`` raw observations -> ``(B,)`` values."""
        return forward(self.vf, self.normalizer(obs)).squeeze(-1)

    def head(self, obs: torch.Tensor) -> torch.Tensor:
        """The policy network's output at raw ``obs``: logits or Gaussian means ``(B, out)``."""
        return forward(self.pi, self.normalizer(obs))

    def entropy(self, out: torch.Tensor) -> torch.Tensor:
        """Entropies ``(B,)`` of the action distributions of :meth:`head`'s output ``out``."""
        if self.discrete:
            return _categorical_entropy(torch.log_softmax(out, dim=-1))
        return _gaussian_entropy(self.log_std.expand_as(out))

    def log_prob_entropy(self, obs: torch.Tensor, actions: torch.Tensor):
        """Log-probabilities ``(B,)`` of ``actions`` and entropies ``(B,)`` at ``obs``."""
        out = self.head(obs)
        if self.discrete:
            logp_all = torch.log_softmax(out, dim=-1)
            logp = logp_all.gather(1, actions.long().unsqueeze(1)).squeeze(1)
            return logp, _categorical_entropy(logp_all)
        log_std = self.log_std.expand_as(out)
        z = (actions - out) * torch.exp(-log_std)
        logp = (-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        return logp, _gaussian_entropy(log_std)

    def draw_noise(self, shape: tuple[int, ...], generator: torch.Generator | None = None):
        """Noise for :meth:`sample`, drawn at once for a whole rollout: ``(*shape, out)``.

        Gumbel noise (discrete: ``argmax(logits + g)`` is a categorical draw) or standard normal
        noise (continuous). Drawing it in one call saves a few tensor operations per env step.
        """
        out = self.pi.linears[-1].out_features
        if self.discrete:
            u = torch.rand((*shape, out), generator=generator)
            return -torch.log(-torch.log(u.clamp_min(1e-20)))
        return torch.randn((*shape, out), generator=generator)

    def sample(self, obs: torch.Tensor, noise: torch.Tensor):
        """Actions at ``obs`` ``(B, obs_dim)`` from noise ``(B, out)`` of :meth:`draw_noise`.

        Returns ``(stored actions, env actions)``: discrete, both ``(B,)`` int64; continuous,
        ``(B, act_dim)`` Gaussian draws and their copy clipped to the action bounds.
        Use under ``torch.inference_mode()`` during rollouts.
        """
        out = self.head(obs)
        if self.discrete:
            action = torch.argmax(out + noise, dim=-1)
            return action, action
        action = out + torch.exp(self.log_std) * noise
        return action, torch.maximum(torch.minimum(action, self.high), self.low)

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """The most likely action (discrete) or the clipped mean (continuous)."""
        out = self.head(obs)
        if self.discrete:
            return torch.argmax(out, dim=-1)
        return torch.maximum(torch.minimum(out, self.high), self.low)

    def predict(self, obs, deterministic: bool = True, generator=None) -> np.ndarray:
        """Numpy in, numpy out: actions for raw observations ``(B, obs_dim)`` (or one ``(obs_dim,)``)."""
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        single = obs_t.ndim == 1
        if single:
            obs_t = obs_t.unsqueeze(0)
        with torch.inference_mode():
            if deterministic:
                action = self.deterministic(obs_t)
            else:
                action = self.sample(obs_t, self.draw_noise(obs_t.shape[:1], generator))[1]
        action = action.numpy()
        return action[0] if single else action
