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
import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym

from course_lib.envs.wrappers import (
    AccelerationAction,
    ActionDelay,
    ActionNoise,
    ObservationNoise,
    ObservationOffset,
    RescaleAction,
)
from course_lib.rl.checkpoint import load_policy, save_policy
from course_lib.rl.config import TrainConfig
from course_lib.rl.presets import upkie_like_ppo
from course_lib.rl.trainer import train
from course_lib.robots.components import low_pass_step, push_history, sample_randomization
from course_lib.robots.curriculum import Curriculum, CurriculumConfig
from course_lib.robots.rewards import REWARDS, within_bound_reward
from course_lib.robots.wrappers import (
    History,
    LowPass,
    Randomization,
    ResetOptions,
    RewardFunction,
)

#: Domain randomization of the slides' recipe: factors on the nominal parameters, delay in steps.
DEFAULT_RANDOMIZATION = {
    "body_mass": (0.8, 1.2),
    "leg_length": (0.55, 1.15),
    "wheel_radius": (0.9, 1.1),
    "actuator_time_constant": (0.5, 2.0),
    "ground_damping": (0.5, 3.0),
    "delay": (0.0, 3.0),
}


def _recipe_ppo() -> dict:
    return dict(
        num_envs=32,
        n_steps=64,
        batch_size=1024,
        n_epochs=5,
        gamma=0.995,  # a 1 s horizon: coming back to the start pays within it (Upkie's: 0.999)
        gae_lambda=0.95,
        learning_rate=1e-3,
        lr_schedule="linear",
        clip_range=0.2,
        normalize_obs=True,
        log_std_init=-1.0,
        reward_scale=0.05,  # returns of order 1: the value loss does not swamp the clipped gradient
        hidden=(32, 32),
        total_timesteps=1_000_000,
    )


def _nominal_ppo() -> dict:
    """The recipe's PPO with lecture 6's gamma 0.99 and 600 k steps."""
    return {**_recipe_ppo(), "gamma": 0.99, "total_timesteps": 600_000}


@dataclass
class BalancerConfig:
    """Everything that defines a balancer training run (saved as JSON beside the policy).

    The defaults are lecture 6's nominal run (:func:`plain_config`): no noise, randomization,
    history or validation; :func:`robust_config` is the course's recipe.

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
        reward_sigma: width in m of the tip reward's kernel ``exp(-(p_tip / sigma)^2)``.
        episode_steps: training episode length (steps of 5 ms).
        validation_every: env steps between validations (0: none): the deterministic policy on
            ``validation_episodes`` randomized Upkie-like models (full ranges, no noise), 10 s
            from the transfer's initial-state law, scored by the time spent up within 0.5 m of
            the start; a validated policy is the one returned, chosen by the validations alone
            (never the robot's measurements: PyBullet stays the unseen "real robot").
        validation_tolerance: scores within this fraction of the best validation do not rank
            policies (32 episodes cannot tell 1890 from 1880 steps): the latest of them is kept.
        ppo: :class:`~course_lib.rl.config.TrainConfig` fields overriding
            :func:`~course_lib.rl.presets.upkie_like_ppo` (env, seed and evaluation are set here).
        seed: seed of the whole run (training, noise, randomization).
    """

    name: str = "balancer"
    reward: str = "tip"
    history: int = 0
    low_pass: float = 0.01
    acceleration: bool = False
    max_accel: float = 10.0
    max_velocity: float = 2.0
    action_noise: float = 0.0
    observation_noise: tuple = (0.0, 0.0, 0.0, 0.0)
    randomization: dict = field(default_factory=dict)
    curriculum: dict | None = field(default_factory=lambda: dataclasses.asdict(CurriculumConfig()))
    reward_sigma: float = 0.05
    episode_steps: int = 1000
    validation_every: int = 0
    validation_episodes: int = 32
    validation_tolerance: float = 0.0
    ppo: dict = field(default_factory=_nominal_ppo)
    seed: int = 0

    def __post_init__(self):
        if self.reward not in REWARDS:
            raise ValueError(
                f"BalancerConfig: reward must be one of {sorted(REWARDS)}, got {self.reward!r}"
            )
        if not 0.0 <= self.validation_tolerance < 1.0:
            raise ValueError(
                "BalancerConfig: validation_tolerance must be in [0, 1), got "
                f"{self.validation_tolerance}"
            )
        for name in ("history", "low_pass", "action_noise", "validation_every"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"BalancerConfig: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("episode_steps", "validation_episodes", "reward_sigma", "max_accel"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"BalancerConfig: {name} must be positive, got {getattr(self, name)}"
                )
        if not self.max_velocity > 0:
            raise ValueError(
                f"BalancerConfig: max_velocity must be positive, got {self.max_velocity}"
            )
        if any(not x >= 0 for x in self.observation_noise):
            raise ValueError(
                f"BalancerConfig: observation_noise must be >= 0, got {self.observation_noise}"
            )
        self.observation_noise = tuple(float(x) for x in self.observation_noise)
        self.randomization = {k: tuple(float(x) for x in v) for k, v in self.randomization.items()}
        self.ppo = dict(self.ppo)
        if "hidden" in self.ppo:  # JSON turns tuples into lists
            self.ppo["hidden"] = tuple(int(h) for h in self.ppo["hidden"])

    def train_config(self) -> TrainConfig:
        """The PPO :class:`TrainConfig` of this run (its evaluations are the validations)."""
        ppo = dict(self.ppo)
        ppo.setdefault("hidden", (32, 32))
        return upkie_like_ppo(
            seed=self.seed,
            solved_length=None,
            solved_threshold=None,
            eval_every=self.validation_every,
            eval_episodes=self.validation_episodes,
            eval_trigger=None,
            keep_best=self.validation_every > 0,
            keep_best_within=self.validation_tolerance,
            **ppo,
        )

    def reward_fn(self):
        """The reward function of this run (``reward`` with the kernel width ``reward_sigma``)."""
        return functools.partial(REWARDS[self.reward], sigma=self.reward_sigma)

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


#: The curriculum's initial states at full level in the recipe: pitch rates up to 0.4 rad/s,
#: beyond the robot's starts (up to 0.3 rad/s), so that no start on the robot is new.
ROBUST_CURRICULUM = {**dataclasses.asdict(CurriculumConfig()), "init_pitch_rate": 0.4}


#: The two runs of the sim-to-real comparison.
def robust_config(**changes) -> BalancerConfig:
    """The course's balancer recipe (measured in ``benchmarks/RESULTS.md``, "Balancing Upkie"):
    the slides' noise, randomization and curriculum (its initial states wide enough to hold every
    start of the robot), with Upkie's PPO balancer's acceleration action and 10-pair history, a
    0.3 m tip kernel, gamma 0.995, and the latest policy whose validation on randomized
    Upkie-like models is within 1% of the best."""
    values = dict(
        name="randomized + history",
        history=10,
        acceleration=True,
        action_noise=0.05,
        observation_noise=(0.005, 0.001, 0.05, 0.01),
        randomization=dict(DEFAULT_RANDOMIZATION),
        curriculum=dict(ROBUST_CURRICULUM),
        reward_sigma=0.3,
        validation_every=50_000,
        validation_tolerance=0.01,
        ppo=_recipe_ppo(),
    )
    values.update(changes)
    return BalancerConfig(**values)


def plain_config(**changes) -> BalancerConfig:
    """The slides' starting point: the same PPO and curriculum on the nominal model, with the
    velocity action, the slides' 5 cm tip kernel and gamma 0.99; no noise, randomization,
    history or validation (lecture 6 builds on it one ingredient at a time)."""
    values = dict(name="nominal, no history")  # the defaults are this run
    values.update(changes)
    return BalancerConfig(**values)


def add_deploy_wrappers(env, config: BalancerConfig, *, step_fn=low_pass_step):
    """Wrap the policy's side of ``env`` (filter, acceleration, rescale; history comes last)."""
    if config.low_pass > 0:
        env = LowPass(env, config.low_pass, step_fn=step_fn)  # dt: the model's control period
    if config.acceleration:
        env = AccelerationAction(env, config.max_accel, config.max_velocity)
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
    env = RewardFunction(env, reward_fn or config.reward_fn())
    randomization = None
    if config.randomization:
        randomization = env = Randomization(
            env, config.randomization, sampler=sampler, seed=config.seed
        )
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


def make_validation_env(
    config: BalancerConfig, num_envs: int, *, push_fn=push_history, step_fn=low_pass_step
):
    """The batched Upkie-like validation env: randomized models and delays at full range, no
    noise, 10 s episodes from the transfer's initial-state law, reward 1 per step within 0.5 m
    of the start (so an episode's return is its time up and near the start, in steps)."""
    from course_lib.robots.transfer import initial_state_sampler_like_transfer

    env = gym.make_vec(
        "course/UpkieLike-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        max_episode_steps=2000,
    )
    env = ResetOptions(env, {"state_sampler": initial_state_sampler_like_transfer()})
    env = RewardFunction(env, within_bound_reward)
    if config.randomization:
        env = Randomization(env, config.randomization, seed=config.seed + 1)
    env = add_deploy_wrappers(env, config, step_fn=step_fn)
    return _add_history(env, config, push_fn)


def add_robot_wrappers(env, config: BalancerConfig, *, delay: int = 0, pitch_bias: float = 0.0):
    """A robot env (single or batched) as the policy meets it: the robot's own faults, then the
    policy's deployed wrappers and history. ``delay > 0`` holds every command back that many
    control steps (a laggy robot); ``pitch_bias`` (rad) is added to the observed pitch (an IMU
    mounted that far off)."""
    if delay > 0:
        env = ActionDelay(env, delay)
    if pitch_bias:
        env = ObservationOffset(env, [pitch_bias, 0.0, 0.0, 0.0])
    env = add_deploy_wrappers(env, config)
    return _add_history(env, config, push_history)


def make_robot_env(
    config: BalancerConfig,
    env_id: str = "course/UpkiePyBullet-v0",
    delay: int = 0,
    pitch_bias: float = 0.0,
    **kwargs,
):
    """A single env (default: the PyBullet Upkie) behind :func:`add_robot_wrappers`."""
    return add_robot_wrappers(
        gym.make(env_id, **kwargs), config, delay=delay, pitch_bias=pitch_bias
    )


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
    ``.wall_time``), with ``result.curriculum_levels`` the ``(steps, level)`` changes. With
    ``config.validation_every``, ``.policy`` is the latest validated one within
    ``config.validation_tolerance`` of the best (:func:`make_validation_env`,
    built with the same pieces) and ``.evaluations`` the validation scores."""
    tc = config.train_config()
    env, curriculum = make_training_env(
        config, tc.num_envs, reward_fn=reward_fn, push_fn=push_fn, step_fn=step_fn, sampler=sampler
    )

    def validation_env(n):
        return make_validation_env(config, n, push_fn=push_fn, step_fn=step_fn)

    try:
        result = train(tc, env, show_progress=show_progress, eval_env=validation_env)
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
