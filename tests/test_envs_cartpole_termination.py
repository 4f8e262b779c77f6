"""After termination the course's cart-pole does what Gymnasium's CartPole-v1 does (issue 27):
reward 0 for every further step and one warning; the batched env's autoreset is unchanged."""

import warnings

import gymnasium as gym
import numpy as np

import course_lib  # noqa: F401


def _run_past_termination(env_id, steps=30):
    env = gym.make(env_id)
    env.reset(seed=0)
    rewards, terminations, messages = [], [], []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(steps):  # always push right: the pole falls within ~10 steps
            _, reward, terminated, _, _ = env.step(1)
            rewards.append(reward)
            terminations.append(terminated)
    messages = [(w.category, str(w.message)) for w in caught]
    env.close()
    return rewards, terminations, messages


def test_cartpole_after_termination_matches_gymnasium_side_by_side():
    ours = _run_past_termination("course/CartPole-v1")
    theirs = _run_past_termination("CartPole-v1")
    assert ours[1] == theirs[1] and any(ours[1])  # the same terminations...
    assert ours[0] == theirs[0]  # ...the same rewards: 1 up to the terminating step, then 0
    first = ours[1].index(True)
    assert ours[0][first] == 1.0 and set(ours[0][first + 1 :]) == {0.0}
    ours_after = [m for m in ours[2] if "already returned terminated" in m[1]]
    theirs_after = [m for m in theirs[2] if "already returned terminated" in m[1]]
    assert len(theirs_after) == 1 and ours_after == theirs_after  # one warning, the same text


def test_a_reset_clears_the_terminated_state():
    env = gym.make("course/CartPole-v1")
    runs = []
    for _ in range(2):
        env.reset(seed=0)
        rewards = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(12):
                rewards.append(env.step(1)[1])
        runs.append(rewards)
    assert runs[0] == runs[1] == [1.0] * 8 + [0.0] * 4  # the second episode scores again


def test_the_batched_cartpole_still_autoresets_with_reward_one():
    venv = gym.make_vec("course/CartPole-v1", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    rewards = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning from the batched env
        for _ in range(30):
            _, reward, terminated, _, _ = venv.step(np.ones(2, dtype=np.int64))
            rewards.append(reward.copy())
    rewards = np.array(rewards)
    assert set(np.unique(rewards)) == {0.0, 1.0}
    assert (rewards == 1.0).sum() > 25 * 2  # 0 only at the autoreset steps
