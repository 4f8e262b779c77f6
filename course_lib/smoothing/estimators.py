"""Gradient (and Hessian) estimators of the Gaussian-smoothed loss ``L_sigma(u) = E[L(u + sigma eps)]``.

``eps ~ N(0, I)`` has the shape of ``u`` (any shape, e.g. ``(T, m)`` controls). Functions are
passed *batched*: ``loss_fn(U)`` maps ``N`` points ``U`` of shape ``(N, *u.shape)`` to ``(N,)``,
``grad_fn(U)`` maps them to ``(N, *u.shape)``. All noise comes from the ``rng`` argument (a
``numpy.random.Generator`` or an int seed).

- Zero order (function values only; Stein's lemma / the score-function trick):
  ``grad L_sigma(u) = E[(L(u + sigma eps) - L(u)) eps] / sigma``. Subtracting the baseline
  ``L(u)`` does not change the mean (``E[eps] = 0``) and removes the variance due to the loss's level.
  Antithetic pairs ``(eps, -eps)`` give ``E[(L(u + sigma eps) - L(u - sigma eps)) eps] / (2 sigma)``.
- First order: ``grad L_sigma(u) = E[grad L(u + sigma eps)]`` (exact gradients, averaged).
- Hessians: ``E[(L_i - L(u)) (eps eps^T - I)] / sigma^2`` and ``E[grad L_i eps^T] / sigma``.
- Blend (Suh et al., 2022): ``alpha * first order + (1 - alpha) * zero order``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Batched = Callable[[np.ndarray], np.ndarray]


def as_generator(rng) -> np.random.Generator:
    """``rng`` as a Generator (an int or None seeds a new one)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, int | np.integer):
        return np.random.default_rng(rng)
    raise TypeError(f"rng must be a numpy Generator or an int seed, got {type(rng).__name__}")


def _check(u, sigma: float, num_samples: int) -> np.ndarray:
    u = np.asarray(u, dtype=float)
    if not np.all(np.isfinite(u)):
        raise ValueError("u contains NaN or infinite values")
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be a positive number, got {sigma}")
    if int(num_samples) != num_samples or num_samples < 1:
        raise ValueError(f"num_samples must be a positive integer, got {num_samples}")
    return u


def _values(loss_fn: Batched, points: np.ndarray) -> np.ndarray:
    values = np.asarray(loss_fn(points), dtype=float)
    if values.shape != (len(points),):
        raise ValueError(
            f"loss_fn must map shape {points.shape} to ({len(points)},), got {values.shape}"
        )
    return values


def _weighted_mean(weights: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``mean_i weights_i eps_i`` for eps of shape ``(N, *shape)``."""
    return np.tensordot(weights, eps, axes=1) / len(weights)


def zero_order_gradient(
    loss_fn: Batched,
    u,
    sigma: float,
    num_samples: int,
    rng=None,
    *,
    baseline: bool = True,
    antithetic: bool = False,
) -> np.ndarray:
    """Zero-order estimate of ``grad L_sigma(u)``, same shape as ``u``.

    Args:
        loss_fn: batched loss, ``(N, *u.shape) -> (N,)``.
        sigma: noise scale (units of u).
        num_samples: number of rollouts ``N`` (with ``antithetic``, ``N // 2`` pairs; N even).
        baseline: subtract ``L(u)`` (one extra evaluation); ignored for antithetic pairs.
        antithetic: use pairs ``(eps, -eps)``.
    """
    u = _check(u, sigma, num_samples)
    rng = as_generator(rng)
    if antithetic:
        if num_samples % 2:
            raise ValueError(f"antithetic sampling needs an even num_samples, got {num_samples}")
        eps = rng.standard_normal((num_samples // 2, *u.shape))
        values = _values(loss_fn, np.concatenate([u + sigma * eps, u - sigma * eps]))
        plus, minus = np.split(values, 2)
        return _weighted_mean(plus - minus, eps) / (2 * sigma)
    eps = rng.standard_normal((num_samples, *u.shape))
    values = _values(loss_fn, u + sigma * eps)
    if baseline:
        values = values - _values(loss_fn, u[None])[0]
    return _weighted_mean(values, eps) / sigma


def first_order_gradient(grad_fn: Batched, u, sigma: float, num_samples: int, rng=None):
    """First-order estimate ``mean_i grad L(u + sigma eps_i)``, same shape as ``u``."""
    u = _check(u, sigma, num_samples)
    eps = as_generator(rng).standard_normal((num_samples, *u.shape))
    grads = np.asarray(grad_fn(u + sigma * eps), dtype=float)
    if grads.shape != eps.shape:
        raise ValueError(f"grad_fn must map shape {eps.shape} to the same shape, got {grads.shape}")
    return grads.mean(axis=0)


def blended_gradient(loss_fn, grad_fn, u, sigma, num_samples, alpha: float, rng=None):
    """``alpha * first order + (1 - alpha) * zero order`` (independent samples), shape of ``u``."""
    if not 0 <= alpha <= 1:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    rng = as_generator(rng)
    fo = first_order_gradient(grad_fn, u, sigma, num_samples, rng)
    zo = zero_order_gradient(loss_fn, u, sigma, num_samples, rng)
    return alpha * fo + (1 - alpha) * zo


def zero_order_hessian(loss_fn: Batched, u, sigma: float, num_samples: int, rng=None):
    """``mean_i (L_i - L(u)) (eps_i eps_i^T - I) / sigma^2`` for a flat ``u`` (d,) -> ``(d, d)``."""
    u = _check(u, sigma, num_samples)
    if u.ndim != 1:
        raise ValueError(f"zero_order_hessian expects a flat u of shape (d,), got {u.shape}")
    eps = as_generator(rng).standard_normal((num_samples, len(u)))
    values = _values(loss_fn, u + sigma * eps) - _values(loss_fn, u[None])[0]
    outer = np.einsum("n,ni,nj->ij", values, eps, eps) / num_samples
    return (outer - values.mean() * np.eye(len(u))) / sigma**2


def first_order_hessian(grad_fn: Batched, u, sigma: float, num_samples: int, rng=None):
    """``mean_i grad L(u + sigma eps_i) eps_i^T / sigma``, symmetrized, for a flat ``u`` -> ``(d, d)``."""
    u = _check(u, sigma, num_samples)
    if u.ndim != 1:
        raise ValueError(f"first_order_hessian expects a flat u of shape (d,), got {u.shape}")
    eps = as_generator(rng).standard_normal((num_samples, len(u)))
    grads = np.asarray(grad_fn(u + sigma * eps), dtype=float)
    h = grads.T @ eps / (num_samples * sigma)
    return 0.5 * (h + h.T)
