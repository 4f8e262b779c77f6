"""Gymnasium environments of the course, their batched versions and the wrappers of the slides.

- :mod:`course_lib.envs.batched` one batched model behind a single env and a ``VectorEnv``
- :mod:`course_lib.envs.cartpole` ``course/CartPole-v1``, ``CartPoleContinuous-v0``,
  ``CartPoleDryFriction-v0``
- :mod:`course_lib.envs.upkie_like` ``course/UpkieLike-v0`` (Upkie's constants, numpy)
- :mod:`course_lib.envs.upkie_pybullet` ``course/UpkiePyBullet-v0`` (upkie's PyBullet backend)
- :mod:`course_lib.envs.cube_lift` ``course/CubeLift-v0`` and its open-loop black box
- :mod:`course_lib.envs.wrappers` noise, filter, history, acceleration, rescaling, delay,
  domain randomization
- :mod:`course_lib.envs.registration` the ``course/`` ids (registered on ``import course_lib``)
- :mod:`course_lib.envs.bench` steps per second (``course bench envs``)
"""
