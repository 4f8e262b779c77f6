"""Randomized smoothing: gradient estimators, the Gibbs/KL Gaussian and noise schedules.

- :mod:`.estimators`: zero-order (baseline, antithetic) and first-order gradient estimators,
  their Hessian counterparts and the alpha-blend;
- :mod:`.closed_form`: test functions with known smoothed gradients (quadratic, ReLU, step, plateau);
- :mod:`.analysis`: bias and variance of the estimators near and away from a jump;
- :mod:`.schedules`: fixed noise schedules; :mod:`.gaussian`: the learned-sigma (KL) variant;
- :mod:`.optimize`: the smoothed optimization loop;
- :mod:`.cube`: cube lifting in PyBullet as a black-box problem for zero-order smoothing;

The comparison with PPO (learn or optimize?) and the benchmark live in :mod:`course_lib.compare`.
"""
