"""Fixed noise schedules ``sigma_k`` for iteration ``k = 0, 1, ...`` (the learned one is in gaussian.py)."""

from __future__ import annotations

from collections.abc import Callable

Schedule = Callable[[int], float]


def _positive(name: str, value: float):
    if not value > 0:
        raise ValueError(f"{name} must be positive, got {value}")


def constant(sigma0: float) -> Schedule:
    """``sigma_k = sigma0``."""
    _positive("sigma0", sigma0)
    return lambda k: float(sigma0)


def geometric(sigma0: float, decay: float = 0.99, sigma_min: float = 1e-3) -> Schedule:
    """``sigma_k = max(sigma_min, sigma0 * decay^k)``; decay in (0, 1]."""
    _positive("sigma0", sigma0)
    _positive("sigma_min", sigma_min)
    if not 0 < decay <= 1:
        raise ValueError(f"decay must be in (0, 1], got {decay}")
    return lambda k: float(max(sigma_min, sigma0 * decay**k))


def power(sigma0: float, exponent: float = 0.8) -> Schedule:
    """``sigma_k = sigma0 / (k + 1)^exponent`` (Pang et al., 2023, use 0.8)."""
    _positive("sigma0", sigma0)
    return lambda k: float(sigma0 / (k + 1) ** exponent)
