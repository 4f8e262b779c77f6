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

from course_lib.rl.advantages import gae, normalize_advantages, returns_to_go
from course_lib.rl.checkpoint import load_policy, save_policy
from course_lib.rl.config import TrainConfig
from course_lib.rl.evaluation import evaluate
from course_lib.rl.losses import clipped_surrogate_loss, reinforce_loss, value_loss
from course_lib.rl.monitoring import NonFiniteLossError, TrainingLog
from course_lib.rl.policies import ActorCritic
from course_lib.rl.trainer import TrainResult, train
from course_lib.rl.vector import make_vec_env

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
