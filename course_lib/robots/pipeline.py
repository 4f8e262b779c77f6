"""The balancer's training pipeline: one :class:`BalancerConfig` holds a whole run.

Wrappers, from the simulator outward (``train`` = training only, ``deploy`` = also on the robot):

1. ``RewardFunction`` (train): the reward, on the true state;
2. ``Randomization`` (train): model parameters and control delay drawn at each reset;
3. ``LowPass`` (deploy): low-pass filter on the wheel-velocity command;
4. ``AccelerationAction`` (deploy): the policy commands a ground acceleration;
5. ``RescaleAction`` (deploy): the policy acts in ``[-1, 1]``;
6. ``ActionNoise``, ``ObservationNoise`` (train);
7. ``History`` (deploy): the last ``k`` (observation, action) pairs;
8. ``Curriculum`` (train): initial-state and randomization ranges widen with success.

Observation normalization is the policy's own (``TrainConfig.normalize_obs``), so it travels with
the saved policy. The pluggable pieces (reward, history update, filter step, randomization
sampler) are arguments of :func:`make_training_env` and :func:`train_balancer`.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym

from course_lib.envs.wrappers import (
    AccelerationAction,
    ActionDelay,
    ActionNoise,
    ObservationNoise,
    RescaleAction,
)
from course_lib.rl.checkpoint import load_policy, save_policy
from course_lib.rl.config import TrainConfig
from course_lib.rl.presets import upkie_like_ppo
from course_lib.rl.trainer import train
from course_lib.robots.components import low_pass_step, push_history, sample_randomization
from course_lib.robots.curriculum import Curriculum, CurriculumConfig
from course_lib.robots.rewards import REWARDS
from course_lib.robots.wrappers import History, LowPass, Randomization, RewardFunction

#: Domain randomization of the slides' recipe: factors on the nominal parameters, delay in steps.
DEFAULT_RANDOMIZATION = {
    "body_mass": (0.8, 1.2),
    "leg_length": (0.55, 1.15),
    "wheel_radius": (0.9, 1.1),
    "actuator_time_constant": (0.5, 2.0),
    "ground_damping": (0.5, 3.0),
    "delay": (0.0, 3.0),
}


def _ppo_defaults() -> dict:
    return dict(
        num_envs=32,
        n_steps=64,
        batch_size=1024,
        n_epochs=5,
        gamma=0.99,
        gae_lambda=0.95,
        learning_rate=1e-3,
        lr_schedule="linear",
        clip_range=0.2,
        normalize_obs=True,
        log_std_init=-1.0,
        reward_scale=0.05,  # returns of order 1: the value loss does not swamp the clipped gradient
        hidden=(32, 32),
        total_timesteps=600_000,
    )


@dataclass
class BalancerConfig:
    """Everything that defines a balancer training run (saved as JSON beside the policy).

    Attributes:
        name: label in tables and plots.
        reward: key of :data:`course_lib.robots.rewards.REWARDS` (``"tip"``, ``"shaped"``, ...).
        history: observation history length ``k`` (1 = the last pair only; 0 = no history).
        low_pass: time constant of the command filter in s (0 = none).
        acceleration: the policy commands an acceleration (|a| <= max_accel m/s^2, |v| <=
            max_velocity m/s) instead of a velocity.
        action_noise: std of the noise on the ``[-1, 1]`` action; observation_noise: std per
            observation entry (rad, m, rad/s, m/s).
        randomization: ``{parameter: (low, high)}`` factors, and ``"delay"`` in steps ({} = none).
        curriculum: :class:`CurriculumConfig` as a dict, or None (ranges fixed at level 1).
        episode_steps: training episode length (steps of 5 ms).
        ppo: :class:`~course_lib.rl.config.TrainConfig` fields overriding
            :func:`~course_lib.rl.presets.upkie_like_ppo` (env, seed and evaluation are set here).
        seed: seed of the whole run (training, noise, randomization).
    """

    name: str = "balancer"
    reward: str = "tip"
    history: int = 2
    low_pass: float = 0.01
    acceleration: bool = False
    max_accel: float = 10.0
    max_velocity: float = 2.0
    action_noise: float = 0.05
    observation_noise: tuple = (0.005, 0.001, 0.05, 0.01)
    randomization: dict = field(default_factory=lambda: dict(DEFAULT_RANDOMIZATION))
    curriculum: dict | None = field(default_factory=lambda: dataclasses.asdict(CurriculumConfig()))
    episode_steps: int = 1000
    ppo: dict = field(default_factory=_ppo_defaults)
    seed: int = 0

    def __post_init__(self):
        if self.reward not in REWARDS:
            raise ValueError(
                f"BalancerConfig: reward must be one of {sorted(REWARDS)}, got {self.reward!r}"
            )
        if self.history < 0 or self.low_pass < 0 or self.episode_steps < 1:
            raise ValueError("BalancerConfig: history, low_pass must be >= 0, episode_steps >= 1")
        self.observation_noise = tuple(float(x) for x in self.observation_noise)
        self.randomization = {k: tuple(float(x) for x in v) for k, v in self.randomization.items()}
        self.ppo = dict(self.ppo)
        if "hidden" in self.ppo:  # JSON turns tuples into lists
            self.ppo["hidden"] = tuple(int(h) for h in self.ppo["hidden"])

    def train_config(self) -> TrainConfig:
        """The PPO :class:`TrainConfig` of this run (no evaluation inside the trainer)."""
        ppo = dict(self.ppo)
        ppo.setdefault("hidden", (32, 32))
        return upkie_like_ppo(
            seed=self.seed,
            solved_length=None,
            solved_threshold=None,
            eval_every=0,
            **ppo,
        )

    def replace(self, **changes) -> BalancerConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> BalancerConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"BalancerConfig: unknown fields {sorted(unknown)}")
        return cls(**data)


#: The two runs of the sim-to-real comparison.
def robust_config(**changes) -> BalancerConfig:
    """The slides' recipe: noise, randomization, history, curriculum."""
    return BalancerConfig(**{"name": "randomized + history", **changes})


def plain_config(**changes) -> BalancerConfig:
    """The same PPO and curriculum on the nominal model: no noise, randomization or history."""
    values = dict(
        name="nominal, no history",
        history=0,
        action_noise=0.0,
        observation_noise=(0.0, 0.0, 0.0, 0.0),
        randomization={},
    )
    values.update(changes)
    return BalancerConfig(**values)


def add_deploy_wrappers(env, config: BalancerConfig, *, step_fn=low_pass_step):
    """Wrap the policy's side of ``env`` (filter, acceleration, rescale; history comes last)."""
    if config.low_pass > 0:
        env = LowPass(env, config.low_pass, dt=0.005, step_fn=step_fn)
    if config.acceleration:
        env = AccelerationAction(env, config.max_accel, config.max_velocity, dt=0.005)
    env = RescaleAction(env)
    return env


def _add_history(env, config, push_fn=None):
    if config.history == 0:
        return env
    return History(env, config.history, push_fn=push_fn or push_history)


def make_training_env(
    config: BalancerConfig,
    num_envs: int | None = None,
    *,
    reward_fn=None,
    push_fn=push_history,
    step_fn=low_pass_step,
    sampler=sample_randomization,
):
    """The batched ``course/UpkieLike-v0`` with every training wrapper of ``config``.

    Returns ``(env, curriculum)``; ``curriculum`` is the :class:`Curriculum` wrapper or None.
    """
    n = num_envs or config.train_config().num_envs
    env = gym.make_vec(
        "course/UpkieLike-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=config.episode_steps,
    )
    env = RewardFunction(env, reward_fn or REWARDS[config.reward])
    randomization = None
    if config.randomization:
        env = Randomization(env, config.randomization, sampler=sampler, seed=config.seed)
        randomization = env.logic
    env = add_deploy_wrappers(env, config, step_fn=step_fn)
    if config.action_noise > 0:
        env = ActionNoise(env, config.action_noise, seed=config.seed)
    if any(s > 0 for s in config.observation_noise):
        env = ObservationNoise(env, list(config.observation_noise), seed=config.seed)
    env = _add_history(env, config, push_fn)
    curriculum = None
    if config.curriculum is not None:
        curriculum = env = Curriculum(env, CurriculumConfig(**config.curriculum), randomization)
    return env, curriculum


def make_robot_env(
    config: BalancerConfig, env_id: str = "course/UpkiePyBullet-v0", delay: int = 0, **kwargs
):
    """A single env (default: the PyBullet Upkie) behind the policy's deployed wrappers;
    ``delay > 0`` holds every command back that many control steps (a laggy robot)."""
    env = gym.make(env_id, **kwargs)
    if delay > 0:
        env = ActionDelay(env, delay)
    env = add_deploy_wrappers(env, config)
    return _add_history(env, config, push_history)


def train_balancer(
    config: BalancerConfig,
    *,
    reward_fn=None,
    push_fn=push_history,
    step_fn=low_pass_step,
    sampler=sample_randomization,
    show_progress: bool | None = None,
):
    """Train a balancer with PPO; returns the trainer's ``TrainResult`` (``.policy``, ``.log``,
    ``.wall_time``), with ``result.curriculum_levels`` the ``(steps, level)`` changes."""
    tc = config.train_config()
    env, curriculum = make_training_env(
        config, tc.num_envs, reward_fn=reward_fn, push_fn=push_fn, step_fn=step_fn, sampler=sampler
    )
    try:
        result = train(tc, env, show_progress=show_progress)
    finally:
        env.close()
    result.curriculum_levels = curriculum.levels if curriculum is not None else []
    return result


@dataclass
class TrainedBalancer:
    """A trained policy with the configuration it needs on the robot (its deployed wrappers).

    Calling it maps one wrapped observation ``(obs_dim,)`` to the policy's deterministic action.
    """

    policy: object
    config: BalancerConfig

    def __call__(self, obs):
        return self.policy.predict(obs, deterministic=True)


def save_balancer(directory, policy, config: BalancerConfig) -> Path:
    """Write ``policy.pt`` and ``balancer.json`` (the whole :class:`BalancerConfig`) in ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    save_policy(directory / "policy.pt", policy, config.train_config())
    (directory / "balancer.json").write_text(json.dumps(config.to_dict(), indent=2))
    return directory


def load_balancer(directory):
    """Read what :func:`save_balancer` wrote: ``(policy, BalancerConfig)``."""
    directory = Path(directory)
    policy, _ = load_policy(directory / "policy.pt")
    config = BalancerConfig.from_dict(json.loads((directory / "balancer.json").read_text()))
    return policy, config
