"""Policy optimization: REINFORCE, vanilla policy gradient with GAE, and PPO.

Small and readable, one idea per module:

- :mod:`~course_lib.rl.advantages` returns-to-go, GAE(lambda), advantage normalization (numpy)
- :mod:`~course_lib.rl.losses` REINFORCE, clipped-surrogate and value losses (torch)
- :mod:`~course_lib.rl.policies` categorical and diagonal-Gaussian actor-critic MLPs
- :mod:`~course_lib.rl.buffer` rollouts in a batched env with NEXT_STEP autoreset
- :mod:`~course_lib.rl.episodes` whole episodes, one per env (lab 3's own loop collects with it)
- :mod:`~course_lib.rl.trainer` the training loop shared by the three algorithms
- :mod:`~course_lib.rl.monitoring` SB3-named metrics, TensorBoard, NaN checks
- :mod:`~course_lib.rl.evaluation` seeded batched evaluation
- :mod:`~course_lib.rl.checkpoint` save and load a policy with its normalization and config
- :mod:`~course_lib.rl.presets` tuned configurations; :mod:`~course_lib.rl.bench` the benchmark
"""

import importlib

# The public names and their modules, imported on first use (PEP 562): ``import
# course_lib.rl.advantages`` (numpy only, as lab 1's checks do) does not import torch.
_EXPORTS = {
    "gae": "advantages",
    "normalize_advantages": "advantages",
    "returns_to_go": "advantages",
    "load_policy": "checkpoint",
    "save_policy": "checkpoint",
    "TrainConfig": "config",
    "evaluate": "evaluation",
    "clipped_surrogate_loss": "losses",
    "reinforce_loss": "losses",
    "value_loss": "losses",
    "NonFiniteLossError": "monitoring",
    "TrainingLog": "monitoring",
    "ActorCritic": "policies",
    "TrainResult": "trainer",
    "train": "trainer",
    "make_vec_env": "vector",
}


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'course_lib.rl' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"course_lib.rl.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [
    "ActorCritic",
    "NonFiniteLossError",
    "TrainConfig",
    "TrainResult",
    "TrainingLog",
    "clipped_surrogate_loss",
    "evaluate",
    "gae",
    "load_policy",
    "make_vec_env",
    "normalize_advantages",
    "reinforce_loss",
    "returns_to_go",
    "save_policy",
    "train",
    "value_loss",
]
