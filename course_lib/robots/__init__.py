"""RL for robots: balancing Upkie with the slides' recipe and transferring to the PyBullet Upkie.

- :mod:`~course_lib.robots.rewards`: the slides' tip reward and a shaped variant;
- :mod:`~course_lib.robots.components`: the pieces lab 5 asks for, as plain batched functions
  (history update, low-pass step, randomization sampler);
- :mod:`~course_lib.robots.wrappers`: Gymnasium wrappers that call those functions;
- :mod:`~course_lib.robots.curriculum`: initial-state and randomization ranges that widen as the
  policy succeeds;
- :mod:`~course_lib.robots.pipeline`: :class:`BalancerConfig` (a whole run) and
  :func:`train_balancer`;
- :mod:`~course_lib.robots.transfer`: evaluation on ``course/UpkiePyBullet-v0``;
- :mod:`~course_lib.robots.jitter`: what a Gaussian policy's samples put on the motors, against
  its mean (lecture 6, section 7);
- :mod:`~course_lib.robots.sysid`: the Upkie-like model's parameters identified from PyBullet
  recordings (``course bench sysid``);
- :mod:`~course_lib.robots.demo`: the training part of ``course demo``.
"""

from course_lib.robots.pipeline import BalancerConfig, load_balancer, save_balancer, train_balancer
from course_lib.robots.transfer import TransferResult, evaluate_transfer

__all__ = [
    "BalancerConfig",
    "TransferResult",
    "evaluate_transfer",
    "load_balancer",
    "save_balancer",
    "train_balancer",
]
