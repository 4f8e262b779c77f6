"""Learn or Optimize: reinforcement learning and optimal control for agile robots.

Importing ``course_lib`` registers the course's Gymnasium environments under the ``course/``
namespace (``gym.make("course/CartPole-v1")``). Everything else lives in topic packages:

- :mod:`course_lib.envs` environments, batched versions and the wrappers of the slides
- :mod:`course_lib.dp` finite MDPs, discretization, value and policy iteration
- :mod:`course_lib.rl` policies, returns and advantages, REINFORCE, VPG, PPO
- :mod:`course_lib.oc` Pinocchio models and a differentiable simulator
- :mod:`course_lib.smoothing` randomized-smoothing gradient estimators and noise schedules
- :mod:`course_lib.viz` plots, animations and progress bars
- :mod:`course_lib.grading` graded checks of the labs and the nbgrader pipeline
"""

__version__ = "0.1.0"

from course_lib.envs.registration import register_envs

register_envs()
