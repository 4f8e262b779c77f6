"""Learn or optimize? The same tasks solved by reinforcement learning and by trajectory optimization.

This room sits above the topics it compares (``rl``, ``oc``, ``smoothing``), so that none of them
imports another:

- :mod:`.reach_env`: the dry-friction cart-pole trajectory task as a Gymnasium env, for PPO;
- :mod:`.learn_or_optimize`: each smoothed optimizer and PPO run and measured the same way;
- :mod:`.bench`: ``course bench smoothing``, the estimators and the comparison in one run.
"""
