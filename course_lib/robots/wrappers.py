"""Wrappers of the balancer pipeline whose core is a pluggable function.

They extend the :class:`~course_lib.envs.wrappers.BatchedWrapper`s of :mod:`course_lib.envs.wrappers`
(written once on batches, a ``gymnasium.Wrapper`` on a single env and a
``gymnasium.vector.VectorWrapper`` on a batched one, NEXT_STEP autoreset handled): ``History`` is
an ``ObservationHistory``, ``LowPass`` a ``LowPassAction``, ``Randomization`` a
``DomainRandomization``; they call the functions of :mod:`course_lib.robots.components`, or a
student's versions of them:

- :class:`History`: the last ``k`` (observation, action) pairs, updated by ``push_fn``;
- :class:`LowPass`: a low-pass filter on the command, stepped by ``step_fn``;
- :class:`Randomization`: model parameters and control delay drawn by ``sampler`` at each reset;
- :class:`RewardFunction`: the env's reward replaced by ``reward_fn(obs, action, prev_action)``.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper

from course_lib.envs.wrappers import (
    DelayLine,
    DomainRandomization,
    LowPassAction,
    ObservationHistory,
)
from course_lib.robots.components import low_pass_step, push_history, sample_randomization

#: The randomized quantities that are not factors on a model parameter: the control delay (in
#: steps) and the pitch sensor's bias (in rad, added to the observed pitch). At randomization
#: level 0 both are 0; the factors are 1.
DELAY = "delay"
PITCH_BIAS = "pitch_bias"
_ADDITIVE = (DELAY, PITCH_BIAS)


class History(ObservationHistory):
    """Observation = the last ``k`` (observation, action) pairs, oldest first, flattened.

    Args: ``env``, ``k``, ``push_fn(history (n, k, d), pair (n, d)) -> (n, k, d)``. At reset the
    history holds ``k`` copies of (first observation, zero action).
    """

    def __init__(self, env, k: int, push_fn=push_history):
        self.push_fn = push_fn
        super().__init__(env, k)

    def observe(self, obs, action, fresh):
        if np.shape(obs) != (self.n, self.obs_dim):
            raise ValueError(
                f"History: expected observations of shape ({self.n}, {self.obs_dim}) from the "
                f"wrapped env, got {np.shape(obs)}"
            )
        keep = ~fresh
        pair = np.concatenate(
            [obs.reshape(self.n, self.obs_dim), np.reshape(action, (self.n, self.act_dim))], 1
        )
        if keep.any():
            hist = self.hist[keep].reshape(-1, self.k, self.pair)
            new = np.asarray(self.push_fn(hist, pair[keep]), dtype=np.float32)
            if new.shape != hist.shape:
                raise ValueError(
                    f"History: push_fn returned shape {new.shape}, expected {hist.shape}"
                )
            self.hist[keep] = new.reshape(-1, self.k * self.pair)
        return self.hist.copy()


class LowPass(LowPassAction):
    """First-order low-pass filter on the action, stepped by ``step_fn(y, a, dt, T) -> y``.

    Args: ``env``, ``time_constant`` T in s, ``dt`` (default: the model's control period ``dt``),
    ``step_fn`` (default :func:`~course_lib.robots.components.low_pass_step`).
    """

    def __init__(self, env, time_constant: float, dt: float | None = None, step_fn=low_pass_step):
        self.step_fn = step_fn
        super().__init__(env, time_constant, dt)

    def act(self, action, fresh):
        self.y[fresh] = 0.0
        y = np.asarray(self.step_fn(self.y, action, self.dt, self.time_constant), dtype=np.float64)
        if y.shape != self.y.shape:
            raise ValueError(f"LowPass: step_fn returned shape {y.shape}, expected {self.y.shape}")
        self.y = y
        return self.y.astype(self.inner_act_space.dtype)


class Randomization(DomainRandomization):
    """Domain randomization of an Upkie-like model: parameters, control delay and pitch bias, per env.

    Args:
        env: a ``course/UpkieLike-v0`` env, single or batched.
        ranges: ``{parameter: (low, high)}`` factors on the nominal ``UpkieParams`` values
            (``body_mass``, ``leg_length``, ``wheel_radius``, ``actuator_time_constant``, ...),
            optionally ``"delay": (low, high)`` in control steps (rounded down), and
            ``"pitch_bias": (low, high)`` in rad, a constant added to the observed pitch for the
            whole episode (a miscalibrated IMU; the reward still sees the true state).
        sampler: ``sampler(ranges, n, rng) -> {name: (n,)}``
            (default :func:`~course_lib.robots.components.sample_randomization`).
        seed: seed of the generator (``reset(seed=s)`` reseeds it from ``s``).
        level: in ``[0, 1]``, shrinks every range toward its nominal point (factor 1, delay 0);
            a curriculum raises it.

    It is :class:`~course_lib.envs.wrappers.DomainRandomization` (the parameters go to the env
    through ``reset(options={"param_sampler": ...})``, the environment contract; the env calls
    :meth:`draw` for each env that starts an episode) with ranges, a sampler and a level in
    place of its half-widths; the delay (a :class:`~course_lib.envs.wrappers.DelayLine`, as in
    ``ActionDelay``) and the bias are this wrapper's own memory.

    Random stream 6 (:mod:`course_lib.envs.wrappers`: a second ``Randomization`` in a stack draws
    its own numbers).
    """

    stream = 6

    def __init__(
        self, env, ranges: dict, sampler=sample_randomization, seed=None, level: float = 1.0
    ):
        for name, (low, high) in ranges.items():
            if not low <= high:
                raise ValueError(f"Randomization: range of {name!r} has low > high")
            if name not in _ADDITIVE and low <= 0:
                raise ValueError(f"Randomization: factors of {name!r} must be positive")
            if name == DELAY and low < 0:
                raise ValueError("Randomization: the delay must be >= 0 steps")
        self.ranges = {k: (float(a), float(b)) for k, (a, b) in ranges.items()}
        self.sampler = sampler
        self.level = float(level)
        super().__init__(env, {}, seed)

    def parameter_names(self) -> list[str]:
        return [k for k in self.ranges if k not in _ADDITIVE]

    def bind(self, n, obs_space, act_space):
        max_delay = int(self.ranges.get(DELAY, (0, 0))[1])
        self.delays = np.zeros(n, dtype=np.int64)
        self.biases = np.zeros(n, dtype=np.float32)
        self.line = DelayLine(max_delay, n, act_space)
        self._starting = np.ones(n, dtype=bool)  # envs whose episode the next draw is for
        return super().bind(n, obs_space, act_space)

    def current_ranges(self) -> dict:
        """The ranges at the current level (each shrunk toward its nominal point)."""
        out = {}
        for name, (low, high) in self.ranges.items():
            base = 0.0 if name in _ADDITIVE else 1.0
            out[name] = (base + self.level * (low - base), base + self.level * (high - base))
        return out

    def draw(self, k: int) -> dict[str, np.ndarray]:
        """Parameter values ``{name: (k,)}`` for the ``k`` envs starting an episode (the env
        calls it); their delays and biases are kept here."""
        if k != int(self._starting.sum()):
            raise RuntimeError(
                f"Randomization: the env restarted {k} envs, the wrapper expected "
                f"{int(self._starting.sum())} (another wrapper resets envs on its own?)"
            )
        draws = self.sampler(self.current_ranges(), k, self.rng)
        values = {}
        for name in self.ranges:
            v = np.asarray(draws[name], dtype=np.float64).reshape(k)
            if name == DELAY:
                self.delays[self._starting] = np.floor(v).astype(np.int64)
            elif name == PITCH_BIAS:
                self.biases[self._starting] = v
            else:
                values[name] = self.nominal[name] * v
        return values

    def reset_options(self, options):
        self._starting = np.ones(self.n, dtype=bool)
        self.line.clear()
        return super().reset_options(options)

    def _biased(self, obs):
        if PITCH_BIAS not in self.ranges:
            return obs
        out = np.array(obs, dtype=np.float32)
        out[:, 0] += self.biases
        return out

    def on_reset(self, obs, mask):
        return self._biased(obs)  # the env drew the new episodes' biases during its reset

    def observe(self, obs, action, fresh):
        return self._biased(obs)

    def act(self, action, fresh):
        if fresh.any():
            self._starting = fresh.copy()  # the env draws for these during this step
            self.line.clear(fresh)
        return self.line.push(action, np.minimum(self.delays, self.line.max_delay))


class ResetOptions(VectorWrapper):
    """Add fixed ``options`` to every ``reset`` of a batched env (those given to ``reset`` win),
    e.g. ``{"state_sampler": f}`` for an initial-state law of one's own."""

    def __init__(self, env: VectorEnv, options: dict):
        super().__init__(env)
        self.options = dict(options)

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed, options={**self.options, **(options or {})})


class RewardFunction(VectorWrapper):
    """Replace a batched env's reward by ``reward_fn(obs, action, prev_action) -> (n,)``.

    ``obs`` is the ``(n, obs_dim)`` observation returned by the wrapped env, ``action`` the
    ``(n, act_dim)`` action it received and ``prev_action`` the one before (zeros after a reset).
    Place it directly on the simulator, so that it sees the true state and command.
    """

    def __init__(self, env: VectorEnv, reward_fn):
        super().__init__(env)
        self.reward_fn = reward_fn
        shape = (env.num_envs, int(np.prod(env.single_action_space.shape)))
        self.prev = np.zeros(shape)
        self._prev_done = np.zeros(env.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        self.prev[:] = 0.0
        self._prev_done[:] = False
        return self.env.reset(seed=seed, options=options)

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64).reshape(self.prev.shape)
        self.prev[self._prev_done] = 0.0
        obs, _, terminated, truncated, info = self.env.step(actions)
        reward = np.asarray(self.reward_fn(obs, a, self.prev), dtype=np.float64)
        if reward.shape != (self.num_envs,) or not np.isfinite(reward).all():
            raise ValueError(
                f"RewardFunction: reward_fn must return {self.num_envs} finite numbers, got "
                f"shape {reward.shape}"
            )
        self.prev = a.copy()
        self._prev_done = np.asarray(terminated) | np.asarray(truncated)
        return obs, reward, terminated, truncated, info
