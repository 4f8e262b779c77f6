"""Training metrics under Stable-Baselines3's names: kept in memory, optionally on TensorBoard.

Names used by the trainer: ``rollout/ep_rew_mean``, ``rollout/ep_len_mean``, ``train/approx_kl``,
``train/clip_fraction``, ``train/clip_range``, ``train/entropy_loss``,
``train/policy_gradient_loss``, ``train/value_loss``, ``train/explained_variance``,
``train/learning_rate``, ``train/loss``, ``time/fps``, ``time/total_timesteps`` and
``eval/mean_reward`` (when an evaluation ran).
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np


class NonFiniteLossError(FloatingPointError):
    """Training produced a NaN or infinite loss (the message names the metric)."""


def check_finite(name: str, value: float, where: str = "") -> float:
    """Return ``value``, or raise :class:`NonFiniteLossError` naming ``name`` if it is not finite."""
    if not math.isfinite(value):
        raise NonFiniteLossError(
            f"{name} is {value} {where}: training stopped instead of learning from garbage "
            "(check the loss functions, the learning rate and the inputs)"
        )
    return value


class TrainingLog:
    """Scalars per env step. ``log.series("rollout/ep_rew_mean") -> (steps, values)``.

    Args:
        log_dir: if given, also write TensorBoard event files there (``SummaryWriter``).
    """

    def __init__(self, log_dir: str | None = None):
        self.history: dict[str, list[tuple[int, float]]] = defaultdict(list)
        self.log_dir = log_dir
        self._writer = None
        if log_dir is not None:
            from torch.utils.tensorboard import SummaryWriter  # imported only when used (slow)

            self._writer = SummaryWriter(log_dir=str(log_dir))

    def record(self, step: int, metrics: dict[str, float]) -> None:
        """Append ``metrics`` (name -> number) at env step ``step``."""
        for key, value in metrics.items():
            value = float(value)
            self.history[key].append((int(step), value))
            if self._writer is not None:
                self._writer.add_scalar(key, value, int(step))

    def series(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """``(steps, values)`` of one metric (empty arrays if it was never recorded)."""
        if key not in self.history:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        steps, values = zip(*self.history[key])
        return np.array(steps), np.array(values)

    def last(self, key: str, default: float = math.nan) -> float:
        """The latest value of ``key``."""
        rows = self.history.get(key)
        return rows[-1][1] if rows else default

    def keys(self) -> list[str]:
        return sorted(self.history)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.flush()
            self._writer.close()
            self._writer = None


def explained_variance(predictions: np.ndarray, targets: np.ndarray) -> float:
    """``1 - Var[target - prediction] / Var[target]`` (nan when the targets are constant)."""
    var = np.var(targets)
    return math.nan if var == 0 else float(1.0 - np.var(targets - predictions) / var)
