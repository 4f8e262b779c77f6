"""The configuration of a training run, saved with the policy it produced."""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from dataclasses import dataclass, field

import numpy as np

ALGORITHMS = ("reinforce", "vpg", "ppo")
SCHEDULES = ("constant", "linear")

# The type of every field (checked before the ranges): integers are integers (a bool is not one),
# numbers are real numbers; "?" marks a field that may also be None.
_INTS = (
    "seed",
    "num_envs",
    "n_steps",
    "total_timesteps",
    "n_epochs",
    "batch_size",
    "value_steps",
    "eval_every",
    "eval_episodes",
    "trigger_episodes",
    "eval_seed",
)
_OPTIONAL_INTS = ("total_episodes", "solved_length")
_FLOATS = (
    "gamma",
    "gae_lambda",
    "learning_rate",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "reward_scale",
    "log_std_init",
    "keep_best_within",
)
_OPTIONAL_FLOATS = ("target_kl", "eval_trigger", "solved_threshold")
_BOOLS = ("normalize_advantage", "normalize_obs", "baseline", "keep_best")
_STRINGS = ("algo", "env_id", "lr_schedule", "clip_schedule")


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_bool(value) -> bool:
    return isinstance(value, bool | np.bool_)


@dataclass
class TrainConfig:
    """Every knob of :func:`course_lib.rl.trainer.train`.

    Algorithms share one loop: collect a batch, compute returns/advantages, run ``n_epochs``
    passes of minibatch Adam steps on ``policy loss + vf_coef * value loss - ent_coef * entropy``.

    - ``"reinforce"``: batches of complete episodes (one per env), Monte-Carlo returns-to-go,
      optionally minus a learned baseline; loss ``-mean(log pi * weight)``.
    - ``"vpg"``: fixed-length rollouts, GAE advantages from a learned value function, the same
      loss as REINFORCE.
    - ``"ppo"``: as VPG with the clipped surrogate and several epochs over the batch.

    Attributes (units: env steps, unless said otherwise):
        env_id: Gymnasium id (used to build the training and evaluation envs).
        num_envs: envs stepped together; n_steps: steps per env and rollout (``"reinforce"``: the
            longest episode allowed).
        total_timesteps: budget of env steps (all envs, autoreset steps included).
        total_episodes: also stop after this many finished episodes (None: no limit).
        batch_size: minibatch size in samples (0: the whole batch).
        learning_rate, lr_schedule: Adam's step size and its decay (``"linear"`` to 0).
        clip_range, clip_schedule: PPO's epsilon and its decay.
        value_steps: extra full-batch Adam steps on the value loss alone after each update.
        normalize_advantage: standardize advantages over the batch.
        normalize_obs: running observation normalization (saved with the policy).
        baseline: REINFORCE with a learned value baseline.
        eval_every: evaluate at most this often; eval_trigger: only once the training mean
            return of the last ``trigger_episodes`` episodes reaches it (None: always).
        solved_threshold: stop when the deterministic evaluation mean reaches it (None: never).
        solved_length: stop when every evaluation episode lasts this many steps (None: never;
            with both set, both must hold).
        keep_best: return the policy of the best evaluation (highest mean return) rather than
            the last one (checkpoint selection by validation; needs evaluations).
        keep_best_within: with ``keep_best``, return the *latest* evaluated policy whose mean
            return is within this fraction of the best one (0: the first evaluation with the
            best score). Scores closer than the evaluation's own noise do not rank policies;
            among them the one trained longest is kept.
        log_dir: TensorBoard event files directory (None: in memory only).
    """

    algo: str = "ppo"
    env_id: str = "CartPole-v1"
    env_kwargs: dict = field(default_factory=dict)
    seed: int = 0
    num_envs: int = 8
    n_steps: int = 32
    total_timesteps: int = 100_000
    total_episodes: int | None = None
    gamma: float = 0.99
    gae_lambda: float = 0.95
    n_epochs: int = 10
    batch_size: int = 256
    learning_rate: float = 3e-4
    lr_schedule: str = "constant"
    clip_range: float = 0.2
    clip_schedule: str = "constant"
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    value_steps: int = 0
    target_kl: float | None = None
    normalize_advantage: bool = True
    normalize_obs: bool = False
    reward_scale: float = 1.0
    baseline: bool = True
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = 0.0
    eval_every: int = 10_000
    eval_episodes: int = 20
    eval_trigger: float | None = None
    trigger_episodes: int = 10
    eval_seed: int = 10_000
    solved_threshold: float | None = None
    solved_length: int | None = None
    keep_best: bool = False
    keep_best_within: float = 0.0
    log_dir: str | None = None

    def __post_init__(self):
        self._check_types()
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and math.isnan(value):
                raise ValueError(f"TrainConfig: {f.name} is NaN")
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo must be one of {ALGORITHMS}, got {self.algo!r}")
        for name in ("lr_schedule", "clip_schedule"):
            if getattr(self, name) not in SCHEDULES:
                raise ValueError(f"{name} must be one of {SCHEDULES}, got {getattr(self, name)!r}")
        for name in ("num_envs", "n_steps", "total_timesteps", "n_epochs", "eval_episodes"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("learning_rate", "clip_range", "reward_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TrainConfig: {name} must be positive, got {getattr(self, name)}")
        for name in ("batch_size", "ent_coef", "vf_coef", "max_grad_norm", "value_steps"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"TrainConfig: {name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.keep_best_within < 1.0:
            raise ValueError(
                f"TrainConfig: keep_best_within must be in [0, 1), got {self.keep_best_within}"
            )
        for name in ("eval_every", "seed", "eval_seed"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"TrainConfig: {name} must be >= 0, got {getattr(self, name)}")
        if int(self.trigger_episodes) < 1:
            raise ValueError(
                f"TrainConfig: trigger_episodes must be at least 1, got {self.trigger_episodes}"
            )
        if self.total_episodes is not None and int(self.total_episodes) < 1:
            raise ValueError(
                f"TrainConfig: total_episodes must be at least 1 or None, got {self.total_episodes}"
            )
        if self.target_kl is not None and not self.target_kl > 0:
            raise ValueError(
                f"TrainConfig: target_kl must be positive or None, got {self.target_kl}"
            )
        if self.solved_length is not None and int(self.solved_length) < 1:
            raise ValueError(f"TrainConfig: solved_length must be >= 1, got {self.solved_length}")
        if not math.isfinite(self.log_std_init):
            raise ValueError(f"TrainConfig: log_std_init must be finite, got {self.log_std_init}")
        if any(h < 1 for h in self.hidden):
            raise ValueError(f"TrainConfig: hidden sizes must be at least 1, got {self.hidden}")

    def _check_types(self) -> None:
        """Raise one ``ValueError`` naming the first field of the wrong type; integers become
        Python ints (``numpy.int64(8)`` is accepted, ``2.5``, ``2.0`` and ``True`` are not)."""

        def bad(name, expected):
            value = getattr(self, name)
            return ValueError(
                f"TrainConfig: {name} must be {expected}, got {value!r} ({type(value).__name__})"
            )

        for name in _INTS + _OPTIONAL_INTS:
            value = getattr(self, name)
            if value is None and name in _OPTIONAL_INTS:
                continue
            if not _is_int(value):
                raise bad(name, "an integer" + (" or None" if name in _OPTIONAL_INTS else ""))
            setattr(self, name, int(value))
        for name in _FLOATS + _OPTIONAL_FLOATS:
            value = getattr(self, name)
            if value is None and name in _OPTIONAL_FLOATS:
                continue
            if not _is_real(value):
                raise bad(name, "a real number" + (" or None" if name in _OPTIONAL_FLOATS else ""))
        for name in _BOOLS:
            if not _is_bool(getattr(self, name)):
                raise bad(name, "True or False")
        for name in _STRINGS:
            if not isinstance(getattr(self, name), str):
                raise bad(name, "a string")
        if not isinstance(self.env_kwargs, dict):
            raise bad("env_kwargs", "a dict")
        if self.log_dir is not None and not isinstance(self.log_dir, str | os.PathLike):
            raise bad("log_dir", "a path or None")
        if isinstance(self.hidden, str | bytes) or not hasattr(self.hidden, "__iter__"):
            raise bad("hidden", "a sequence of integers")
        if not all(_is_int(h) for h in self.hidden):
            raise bad("hidden", "a sequence of integers")
        self.hidden = tuple(int(h) for h in self.hidden)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown TrainConfig fields: {sorted(unknown)}")
        return cls(**data)

    def replace(self, **changes) -> TrainConfig:
        return dataclasses.replace(self, **changes)
