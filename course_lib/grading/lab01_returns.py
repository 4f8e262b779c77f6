"""Checks of lab 1: discounted returns, rewards-to-go, rollouts and a hand-written controller.

Graded functions (their names in the lab notebook):

- ``discounted_return(rewards, gamma) -> float``: ``sum_t gamma^t r_t`` of one episode.
- ``rewards_to_go(rewards, dones, gamma) -> ndarray``: ``G_t = r_t + gamma (1 - done_t) G_{t+1}``
  over a buffer of consecutive episodes, shape ``(T,)`` or ``(T, N)`` (N parallel envs, time first).
- ``rollout(env, policy, seed) -> dict``: one episode of ``policy`` in ``env`` from ``reset(seed)``.
- ``balance_policy(observation) -> action``: a hand-written cart-pole controller.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from course_lib.grading.checks import CheckFailed, Grader, assert_close, compare_with_reference
from course_lib.rl.advantages import returns_to_go as reference_rewards_to_go

ENV_ID = "course/CartPole-v1"


# ----------------------------------------------------------------------------------------------
# Reference implementations


def reference_discounted_return(rewards, gamma: float) -> float:
    """``sum_t gamma^t rewards[t]`` for a 1-D array of rewards (0 for an empty episode)."""
    rewards = np.asarray(rewards, dtype=float)
    return float(np.sum(rewards * gamma ** np.arange(len(rewards))))


def reference_rollout(env: gym.Env, policy, seed: int) -> dict:
    """Run one episode of ``policy`` in ``env`` starting from ``env.reset(seed=seed)``.

    Returns:
        dict with ``observations`` (T, obs_dim), the observations the actions were taken in;
        ``actions`` (T, ...), ``rewards`` (T,), and ``terminated`` (bool, False if truncated).
    """
    observation, _ = env.reset(seed=seed)
    observations, actions, rewards = [], [], []
    while True:
        action = policy(observation)
        observations.append(observation)
        actions.append(action)
        observation, reward, terminated, truncated, _ = env.step(action)
        rewards.append(reward)
        if terminated or truncated:
            break
    return {
        "observations": np.array(observations),
        "actions": np.array(actions),
        "rewards": np.array(rewards, dtype=float),
        "terminated": bool(terminated),
    }


def reference_balance_policy(observation) -> int:
    """Push toward the side the pole falls to, anticipating with the angular velocity."""
    _, _, angle, angular_velocity = observation
    return int(angle + 0.5 * angular_velocity > 0.0)


# ----------------------------------------------------------------------------------------------
# Random inputs


def random_episode(rng: np.random.Generator) -> tuple:
    length = int(rng.integers(1, 60))
    return rng.normal(size=length), float(rng.uniform(0.5, 0.999))


def random_buffer(rng: np.random.Generator, batched: bool) -> tuple:
    steps = int(rng.integers(5, 40))
    shape = (steps, int(rng.integers(2, 6))) if batched else (steps,)
    rewards = rng.normal(size=shape)
    dones = rng.random(shape) < 0.15
    return rewards, dones, float(rng.uniform(0.5, 0.99))


# ----------------------------------------------------------------------------------------------
# discounted_return

grade_discounted_return = Grader("discounted_return", reference=reference_discounted_return)


@grade_discounted_return.check(points=1)
def undiscounted_and_hand_computed(student):
    assert_close(student(np.array([1.0, 1.0, 1.0]), 1.0), 3.0, what="rewards [1, 1, 1], gamma 1")
    assert_close(
        student(np.array([1.0, 2.0, 3.0]), 0.5), 1 + 0.5 * 2 + 0.25 * 3, what="[1, 2, 3], gamma 0.5"
    )


@grade_discounted_return.check(points=1)
def matches_reference_on_random_episodes(student):
    compare_with_reference(student, reference_discounted_return, random_episode)


@grade_discounted_return.check(points=1, hidden=True)
def single_step_and_zero_discount(student):
    assert_close(student(np.array([4.0]), 0.9), 4.0, what="one reward of 4, gamma 0.9")
    assert_close(student(np.array([2.0, 5.0, 7.0]), 0.0), 2.0, what="[2, 5, 7], gamma 0")
    long = np.ones(400)
    assert_close(
        student(long, 0.99), reference_discounted_return(long, 0.99), what="400 rewards of 1"
    )


# ----------------------------------------------------------------------------------------------
# rewards_to_go

grade_rewards_to_go = Grader("rewards_to_go", reference=reference_rewards_to_go)


@grade_rewards_to_go.check(points=1)
def one_episode_by_hand(student):
    rewards = np.array([1.0, 1.0, 1.0])
    dones = np.array([False, False, True])
    assert_close(
        student(rewards, dones, 0.5), [1.75, 1.5, 1.0], what="rewards [1, 1, 1], gamma 0.5"
    )


@grade_rewards_to_go.check(points=1)
def resets_at_episode_ends(student):
    rewards = np.array([1.0, 2.0, 3.0, 4.0])
    dones = np.array([False, True, False, True])
    expected = [1 + 0.9 * 2, 2.0, 3 + 0.9 * 4, 4.0]
    assert_close(
        student(rewards, dones, 0.9), expected, what="two episodes [1, 2 | 3, 4], gamma 0.9"
    )


@grade_rewards_to_go.check(points=1, hidden=True)
def matches_reference_on_random_buffers(student):
    compare_with_reference(
        student, reference_rewards_to_go, lambda rng: random_buffer(rng, batched=False)
    )


@grade_rewards_to_go.check(points=1, hidden=True)
def batch_of_parallel_envs(student):
    compare_with_reference(
        student, reference_rewards_to_go, lambda rng: random_buffer(rng, batched=True), trials=10
    )


# ----------------------------------------------------------------------------------------------
# rollout


def _check_episode(episode, expected, label: str):
    if not isinstance(episode, dict):
        raise CheckFailed(f"{label}: rollout must return a dict, got {type(episode).__name__}")
    missing = {"observations", "actions", "rewards", "terminated"} - set(episode)
    if missing:
        raise CheckFailed(f"{label}: the returned dict lacks the keys {sorted(missing)}")
    for key in ("observations", "actions", "rewards"):
        assert_close(np.asarray(episode[key]), expected[key], what=f"{label}, {key}")
    if bool(episode["terminated"]) != expected["terminated"]:
        raise CheckFailed(
            f"{label}: terminated should be {expected['terminated']}, got {episode['terminated']}"
        )


grade_rollout = Grader("rollout", reference=reference_rollout)


@grade_rollout.check(points=1)
def episode_of_the_slide_policy(student):
    def policy(observation):
        return 0 if observation[0] > 0.0 else 1

    with gym.make(ENV_ID) as env:
        episode = student(env, policy, 3)
    with gym.make(ENV_ID) as env:
        expected = reference_rollout(env, policy, 3)
    _check_episode(episode, expected, "cart-pole, slide policy, seed 3")


@grade_rollout.check(points=1)
def stops_at_truncation(student):
    def policy(observation):
        return reference_balance_policy(observation)

    with gym.make(ENV_ID, max_episode_steps=25) as env:
        episode = student(env, policy, 0)
    with gym.make(ENV_ID, max_episode_steps=25) as env:
        expected = reference_rollout(env, policy, 0)
    _check_episode(episode, expected, "cart-pole truncated at 25 steps, seed 0")


@grade_rollout.check(points=1, hidden=True)
def random_seeds_and_policies(student):
    rng = np.random.default_rng()
    for _ in range(3):
        seed = int(rng.integers(1_000_000))
        weights = rng.normal(size=4)

        def policy(observation, weights=weights):
            return int(observation @ weights > 0)

        with gym.make(ENV_ID) as env:
            episode = student(env, policy, seed)
        with gym.make(ENV_ID) as env:
            expected = reference_rollout(env, policy, seed)
        _check_episode(episode, expected, f"cart-pole, random linear policy, seed {seed}")


# ----------------------------------------------------------------------------------------------
# balance_policy


def average_return(policy, seeds) -> float:
    """Mean undiscounted return of ``policy`` on course/CartPole-v1 over one episode per seed."""
    with gym.make(ENV_ID) as env:
        return float(np.mean([reference_rollout(env, policy, s)["rewards"].sum() for s in seeds]))


grade_balance_policy = Grader("balance_policy", reference=reference_balance_policy)


@grade_balance_policy.check(points=1, time_limit=30)
def beats_the_slide_controller(student):
    score = average_return(student, range(10))
    if score < 195.0:
        raise CheckFailed(f"average return over seeds 0-9 is {score:.1f}, needs at least 195")


@grade_balance_policy.check(points=1, hidden=True, time_limit=30)
def balances_on_fresh_seeds(student):
    seeds = np.random.default_rng().integers(1_000_000, size=10).tolist()
    score = average_return(student, seeds)
    if score < 475.0:
        raise CheckFailed(f"average return over 10 fresh seeds is {score:.1f}, needs at least 475")
