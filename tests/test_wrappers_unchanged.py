"""The wrapper clean-up of issue 27 (item 6) changes no number the labs and lectures depend on.

Each fingerprint is a SHA-256 of every observation, reward, termination flag and action the env
received (wrapper stacks), or of the training metrics and final parameters (PPO), in a seeded run.
The hashes below were RECORDED FROM THE CODE BEFORE THE CHANGE (main at 033c201 with the
uncommitted items 1-5, 2026-12-23) and are hard-coded on purpose: the change is proved
bit-identical by this test passing on the new code. Do not re-record them unless a change is
meant to alter these numbers, and then say so in its commit.

The last bits of ``sin``, ``exp``, ``tanh`` and matmuls depend on the CPU path (CONTRIBUTING.md,
gate j), so the hashes hold on the path they were recorded on: :func:`_cpu_path_canary` hashes a
few such kernels, and on another path the test skips rather than fails.
"""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest
import torch

import course_lib  # noqa: F401
from course_lib.envs.wrappers import (
    AccelerationAction,
    ActionDelay,
    ActionNoise,
    DomainRandomization,
    LowPassAction,
    ObservationHistory,
    ObservationNoise,
    ObservationOffset,
    RescaleAction,
)
from course_lib.rl import presets
from course_lib.rl.trainer import train
from course_lib.robots.pipeline import (
    make_robot_env,
    make_training_env,
    make_validation_env,
    plain_config,
    robust_config,
)
from course_lib.robots.wrappers import Randomization

UPKIE = "course/UpkieLike-v0"
STEPS = 200


class _Hash:
    def __init__(self):
        self.h = hashlib.sha256()

    def add(self, *values):
        for v in values:
            a = np.ascontiguousarray(np.asarray(v))
            if a.dtype == bool or a.dtype.kind in "iu":
                a = a.astype(np.int64)
            self.h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())

    def hexdigest(self) -> str:
        return self.h.hexdigest()[:16]


def _cpu_path_canary() -> str:
    x = np.linspace(-3.0, 3.0, 1001)
    h = _Hash()
    h.add(np.sin(x), np.cos(x), np.exp(x), np.tanh(x), np.sin(x.astype(np.float32)))
    g = torch.Generator().manual_seed(0)
    a = torch.randn(64, 64, generator=g)
    h.add((torch.tanh(a @ a) @ a).numpy(), torch.exp(a).numpy())
    return h.hexdigest()


def _rollout(env, steps: int = STEPS, seed: int = 3) -> str:
    """Hash of a seeded rollout with random actions (from a generator of its own)."""
    rng = np.random.default_rng(1234)
    space = env.action_space
    h = _Hash()
    obs, info = env.reset(seed=seed)
    h.add(obs, info.get("state", np.zeros(0)))
    for _ in range(steps):
        if isinstance(space, gym.spaces.Box):
            action = rng.uniform(space.low, space.high).astype(space.dtype)
        else:  # Discrete, or MultiDiscrete of a batch
            action = rng.integers(0, getattr(space, "nvec", getattr(space, "n", 2)))
        obs, reward, terminated, truncated, info = env.step(action)
        h.add(action, obs, reward, terminated, truncated, info.get("state", np.zeros(0)))
    env.close()
    return h.hexdigest()


def _ppo(**changes) -> str:
    """Hash of the metrics and final parameters after 2 PPO updates on course/CartPole-v1."""
    config = presets.cartpole_ppo(
        "course/CartPole-v1",
        seed=11,
        total_timesteps=2 * 16 * 64,
        solved_threshold=None,
        **changes,
    )
    result = train(config, show_progress=False)
    h = _Hash()
    for key in sorted(result.log.history):
        steps, values = zip(*result.log.history[key], strict=True)
        if not key.startswith("time/"):
            h.add(np.array(steps, dtype=np.int64), np.array(values, dtype=np.float64))
    for _name, p in sorted(result.policy.state_dict().items()):
        h.add(p.detach().numpy())
    return h.hexdigest()


def _envs():
    yield (
        "robot robust (UpkieLike, delay 2, pitch bias)",
        lambda: make_robot_env(robust_config(), UPKIE, delay=2, pitch_bias=0.05),
    )
    yield "robot plain (UpkieLike)", lambda: make_robot_env(plain_config(), UPKIE)
    yield (
        "robot robust (PyBullet, delay 1, pitch bias)",
        lambda: make_robot_env(robust_config(), delay=1, pitch_bias=-0.03),
    )
    yield "robot plain (PyBullet)", lambda: make_robot_env(plain_config())
    yield "training robust", lambda: make_training_env(robust_config(), 4)[0]
    yield "training plain", lambda: make_training_env(plain_config(), 4)[0]
    yield "validation robust", lambda: make_validation_env(robust_config(), 3)
    yield (
        "cartpole randomized",
        lambda: DomainRandomization(
            gym.make("course/CartPole-v1"), {"masspole": 0.5, "length": 0.3}, seed=2
        ),
    )
    yield (
        "cartpole randomized x2 (vector)",
        lambda: DomainRandomization(
            DomainRandomization(
                gym.make_vec("course/CartPole-v1", num_envs=4), {"masspole": 0.5}, seed=2
            ),
            {"length": 0.3},
        ),
    )
    yield (
        "cartpole noise history (vector)",
        lambda: ObservationHistory(
            ObservationNoise(
                ObservationOffset(
                    gym.make_vec("course/CartPole-v1", num_envs=3), [0.01, 0.0, -0.02, 0.0]
                ),
                0.01,
            ),
            3,
        ),
    )
    yield (
        "cartpole offset (single)",
        lambda: ObservationOffset(gym.make("course/CartPole-v1"), [0.01, 0.0, -0.02, 0.0]),
    )
    yield (
        "upkie action stack (vector)",
        lambda: RescaleAction(
            ActionNoise(
                AccelerationAction(
                    LowPassAction(
                        ActionDelay(
                            gym.make_vec(UPKIE, num_envs=5, max_episode_steps=40), 3, randomize=True
                        ),
                        0.02,
                    )
                ),
                0.3,
            )
        ),
    )
    yield "upkie delay rescale (single)", lambda: RescaleAction(ActionDelay(gym.make(UPKIE), 2))
    yield (
        "upkie randomization delay bias (vector)",
        lambda: RescaleAction(
            Randomization(
                gym.make_vec(UPKIE, num_envs=4, max_episode_steps=30),
                {"leg_length": (0.8, 1.2), "delay": (0.0, 3.0), "pitch_bias": (-0.05, 0.05)},
                seed=4,
                level=0.7,
            )
        ),
    )
    yield (
        "upkie randomization (single)",
        lambda: Randomization(
            gym.make(UPKIE, max_episode_steps=50),
            {"body_mass": (0.8, 1.2), "delay": (0.0, 2.0)},
            seed=1,
        ),
    )


#: Recorded from the code BEFORE the change (see the module docstring); do not re-record.
CANARY = "1f8af75bf7f7e028"
RECORDED = {
    "robot robust (UpkieLike, delay 2, pitch bias)": "f0af1593666d08c4",
    "robot plain (UpkieLike)": "298ae7bdc1722979",
    "robot robust (PyBullet, delay 1, pitch bias)": "2ffc66ba89ba81bd",
    "robot plain (PyBullet)": "8957fe4658492c09",
    "training robust": "d265bb8840698312",
    "training plain": "563bf4c7b6f4d2ac",
    "validation robust": "5118a9fd36f3bc45",
    "cartpole randomized": "6a7915b5fbf9767a",
    "cartpole randomized x2 (vector)": "a8d36c7eb6e6b61d",
    "cartpole noise history (vector)": "2aa26f902b725b87",
    "cartpole offset (single)": "daf1f43c9613facc",
    "upkie action stack (vector)": "374514252330bc97",
    "upkie delay rescale (single)": "21764755e0c47e5d",
    "upkie randomization delay bias (vector)": "5934715ee5e9d2b1",
    "upkie randomization (single)": "f5a7adc49d06ce2d",
}
#: PPO on course/CartPole-v1 (2 updates, seed 11; the public ``clip_grad_norm_`` replaced the
#: private ``torch._foreach_*`` calls): recorded from the code BEFORE the change.
RECORDED_PPO = {
    "without target_kl": "c54d3fbeb8297e1c",
    "target_kl never reached": "c54d3fbeb8297e1c",
}
#: With ``target_kl=0.002`` the epochs stop, and the change MEANT to alter this run: the old code
#: stepped on the stopping minibatch (fingerprint "a6d1ade922bf074e"), the new one stops before
#: its step as SB3 does. No preset, lab, lecture run or grader sets target_kl (grepped: lecture 5
#: and lab 4 only mention it in text), so no course number changes. Recorded from the new code.
RECORDED_PPO_TARGET_KL = "7af0bc118bb7ad3d"


def fingerprints() -> dict:
    out = {name: _rollout(make()) for name, make in _envs()}
    return out


@pytest.fixture(scope="module")
def same_cpu_path():
    if _cpu_path_canary() != CANARY:
        pytest.skip("fingerprints recorded on another CPU path (numpy/torch kernels differ)")


@pytest.mark.parametrize("name", [name for name, _ in _envs()])
def test_wrapper_stacks_are_bit_identical_to_the_old_code(name, same_cpu_path):
    make = dict(_envs())[name]
    assert _rollout(make()) == RECORDED[name]


@pytest.mark.parametrize("name", sorted(RECORDED_PPO))
def test_ppo_updates_are_bit_identical_to_the_old_code(name, same_cpu_path):
    changes = {"without target_kl": {}, "target_kl never reached": {"target_kl": 1e9}}[name]
    assert _ppo(**changes) == RECORDED_PPO[name]


def test_ppo_with_a_reached_target_kl_is_the_new_order(same_cpu_path):
    assert _ppo(target_kl=0.002) == RECORDED_PPO_TARGET_KL


def test_the_target_kl_stop_comes_before_the_step():
    """The minibatch whose KL passes 1.5 target_kl takes no optimizer step (SB3's order): the
    parameters after the update are those its loss was evaluated at. (The old code stepped on it
    first: one step more than the minibatches before it, and parameters moved past it.)"""
    import course_lib.rl.trainer as trainer

    config = presets.cartpole_ppo(
        "course/CartPole-v1", seed=11, total_timesteps=16 * 64, solved_threshold=None
    ).replace(target_kl=0.002)
    steps, evaluated = [], []  # per optimizer step; parameters at each minibatch's evaluation
    real_step, real_log_prob = torch.optim.Adam.step, trainer._log_prob_entropy

    def recording_step(self, *args, **kwargs):
        steps.append(1)
        return real_step(self, *args, **kwargs)

    def recording_log_prob(policy, obs, actions, fns):
        if torch.is_grad_enabled():  # a minibatch of the update (not the old log-probs)
            evaluated.append([p.detach().clone() for p in policy.parameters()])
        return real_log_prob(policy, obs, actions, fns)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(torch.optim.Adam, "step", recording_step)
        mp.setattr(trainer, "_log_prob_entropy", recording_log_prob)
        result = train(config, show_progress=False)
    minibatches = config.n_epochs * (16 * 64 // config.batch_size)
    assert 1 < len(evaluated) < minibatches  # the epochs stopped early
    assert len(steps) == len(evaluated) - 1  # every minibatch stepped but the stopping one
    final = [p.detach() for p in result.policy.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(final, evaluated[-1], strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(final, evaluated[-2], strict=True))
    # without target_kl every minibatch steps
    steps.clear()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(torch.optim.Adam, "step", recording_step)
        train(config.replace(target_kl=None), show_progress=False)
    assert len(steps) == minibatches


def test_every_course_id_has_gymnasiums_docstring_sections():
    from course_lib.envs.registration import _ENVS

    for env_id, spec in _ENVS.items():
        module, name = spec["entry_point"].split(":")
        doc = getattr(__import__(module, fromlist=[name]), name).__doc__
        for section in (
            "Action Space",
            "Observation Space",
            "Rewards",
            "Starting State",
            "Episode End",
            "Arguments",
            "Version History",
        ):
            assert f"## {section}" in doc, (env_id, section)


if __name__ == "__main__":  # print the fingerprints of the code on the path (to record them)
    print("CANARY =", repr(_cpu_path_canary()))
    print("RECORDED =", fingerprints())
    print(
        "RECORDED_PPO =",
        {
            "without target_kl": _ppo(),
            "target_kl never reached": _ppo(target_kl=1e9),
            "target_kl 0.002 (old: stop after the step)": _ppo(target_kl=0.002),
        },
    )
