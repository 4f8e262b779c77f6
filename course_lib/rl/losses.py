"""The loss functions of REINFORCE, vanilla policy gradient and PPO (torch, differentiable).

All inputs are 1-D tensors of the same length ``B`` (one entry per sample of a minibatch) and every
loss is a scalar to *minimize*.
"""

from __future__ import annotations

import torch


def reinforce_loss(log_probs: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``-mean(log pi(a|s) * w)``: its gradient is the policy-gradient estimate.

    Args:
        log_probs: ``(B,)`` log-probabilities of the actions taken, with gradient.
        weights: ``(B,)`` returns-to-go (REINFORCE) or advantages (with a baseline), no gradient.
    """
    return -(log_probs * weights.detach()).mean()


def clipped_surrogate_loss(
    log_probs: torch.Tensor,
    old_log_probs: torch.Tensor,
    advantages: torch.Tensor,
    clip_range: float,
) -> torch.Tensor:
    """PPO's clipped surrogate, negated: ``-mean(min(rho A, clip(rho, 1-eps, 1+eps) A))``.

    Args:
        log_probs: ``(B,)`` log-probabilities under the policy being optimized (with gradient).
        old_log_probs: ``(B,)`` log-probabilities under the policy that collected the data.
        advantages: ``(B,)`` advantage estimates.
        clip_range: ``eps`` > 0, how far the probability ratio ``rho`` may move from 1.
    """
    ratio = torch.exp(log_probs - old_log_probs.detach())
    advantages = advantages.detach()
    unclipped = ratio * advantages
    clipped = torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range) * advantages
    return -torch.min(unclipped, clipped).mean()


def value_loss(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """Mean squared error ``mean((V(s) - R)^2)`` between predicted values and targets.

    Args:
        values: ``(B,)`` predictions (with gradient); returns: ``(B,)`` targets (no gradient).
    """
    return ((values - returns.detach()) ** 2).mean()
