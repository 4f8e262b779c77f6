"""The losses: values, and gradients that match the policy-gradient estimators they stand for."""

import torch

from course_lib.rl import clipped_surrogate_loss, reinforce_loss, value_loss


def test_clipped_surrogate_equals_vanilla_gradient_at_ratio_one():
    gen = torch.Generator().manual_seed(0)
    logp = torch.randn(32, generator=gen, requires_grad=True)
    adv = torch.randn(32, generator=gen)
    (g_ppo,) = torch.autograd.grad(clipped_surrogate_loss(logp, logp.detach(), adv, 0.2), logp)
    (g_pg,) = torch.autograd.grad(reinforce_loss(logp, adv), logp)
    torch.testing.assert_close(g_ppo, g_pg)


def test_clipped_surrogate_by_hand_and_zero_gradient_when_clipped():
    old = torch.zeros(4)
    ratio = torch.tensor([1.5, 0.5, 1.5, 0.5])
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    logp = torch.log(ratio).requires_grad_(True)
    loss = clipped_surrogate_loss(logp, old, adv, 0.2)
    # min(1.5, 1.2) = 1.2; min(0.5, 0.8) = 0.5; min(-1.5, -1.2) = -1.5; min(-0.5, -0.8) = -0.8
    torch.testing.assert_close(loss, -torch.tensor([1.2, 0.5, -1.5, -0.8]).mean())
    (grad,) = torch.autograd.grad(loss, logp)
    assert grad[0] == 0 and grad[3] == 0  # clipped terms do not push further
    assert grad[1] != 0 and grad[2] != 0  # the pessimistic (unclipped) terms still do


def test_value_loss_is_mean_squared_error():
    v = torch.tensor([1.0, 2.0, 3.0], requires_grad=True)
    r = torch.tensor([0.0, 2.0, 5.0])
    loss = value_loss(v, r)
    torch.testing.assert_close(loss, torch.tensor(5.0 / 3.0))
    (grad,) = torch.autograd.grad(loss, v)
    torch.testing.assert_close(grad, 2 * (v.detach() - r) / 3)
