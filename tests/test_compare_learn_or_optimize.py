"""The PPO formulation of the dry-friction task, and the learn-or-optimize comparison."""

import numpy as np
import pytest

from course_lib.compare import learn_or_optimize as compare
from course_lib.compare.reach_env import DryFrictionReachVectorEnv
from course_lib.oc.tasks import dry_friction_cartpole


def test_episode_return_is_minus_the_trajectory_loss_and_autoreset_is_next_step():
    task = dry_friction_cartpole()
    env = DryFrictionReachVectorEnv(4)
    obs, _ = env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1.5, 1.5, size=(task.horizon, 4))
    returns = np.zeros(4)
    for t, a in enumerate(actions):
        obs, reward, terminated, truncated, _ = env.step(a[:, None])
        returns += reward
        assert terminated.all() == (t == task.horizon - 1) and not truncated.any()
    expected = [-task.loss(10 * np.clip(actions[:, [i]], -1, 1)) for i in range(4)]
    np.testing.assert_allclose(returns, expected, rtol=1e-12)
    obs, reward, terminated, _, _ = env.step(np.zeros((4, 1)))  # the autoreset step
    assert np.all(reward == 0) and not terminated.any()
    np.testing.assert_array_equal(obs, env.reset()[0])
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((4, 1), np.nan))


@pytest.mark.slow
def test_ppo_learns_the_task_but_needs_many_more_steps_than_first_order_smoothing():
    optimizer = compare.run_smoothing("first_order", seed=0)
    ppo, _ = compare.run_ppo(seed=0, total_timesteps=48_000, stop_at_target=True)
    assert optimizer["reached"] and ppo["reached"]
    assert ppo["steps_to_target"] > 5 * optimizer["steps_to_target"]  # 11x measured
