"""The wrappers of the slides, for single envs and batched ``VectorEnv`` alike.

Each wrapper is written once, on batches (first dimension = env), as a :class:`BatchedWrapper`;
``W(env, ...)`` is an instance of ``W`` and of ``gymnasium.Wrapper`` around a single env (seen as
a batch of one), or of ``gymnasium.vector.VectorWrapper`` around a batched env. Its parameters and
memory are its own attributes (``LowPassAction(env, 0.05).y``, ``ActionDelay(env, 2).delays``).
With Gymnasium's NEXT_STEP autoreset, the step after an episode ends restarts that env, so the
wrappers reset their per-env memory (filter state, history, integrated velocity, delay line,
random parameters) for those envs at that step.

- :class:`ActionNoise`, :class:`ObservationNoise`: additive Gaussian noise (seeded).
- :class:`LowPassAction`: first-order low-pass filter on the action (time constant in s).
- :class:`ObservationHistory`: the last ``k`` (observation, action) pairs, concatenated.
- :class:`AccelerationAction`: the action is a ground acceleration, integrated into a bounded
  velocity command (Upkie's PPO balancer: |a| <= 10 m/s^2, |v| <= 2 m/s).
- :class:`RescaleAction`: the agent acts in ``[-1, 1]``.
- :class:`ActionDelay`: the env receives the action of ``n`` steps ago (its memory a
  :class:`DelayLine`, the course's one delay).
- :class:`DomainRandomization`: model parameters (masses, lengths, friction, actuator time
  constant, ...) scaled by uniform random factors at each reset (the course's one randomization
  wrapper; ``course_lib.robots.wrappers.Randomization`` extends it).

Why not Gymnasium's: ``RescaleAction`` differs from Gymnasium's in the last bit of the command
(measured, see the class), and the labs' trained policies depend on these numbers; Gymnasium has
no low-pass, history, acceleration, delay or randomization wrapper, and its vector wrappers are a
second copy of the single ones, where these hold per-env memory written once on batches.

Random streams. Each stochastic wrapper class has its own stream number ``k`` (:attr:`BatchedWrapper.stream`):
``reset(seed=s)`` reseeds an instance's generator from ``[s, k]``. Several instances of one class
in a stack each draw their own stream: the innermost keeps ``[s, k]`` (so a single wrapper draws
exactly what it always drew), the one above it ``[s, k, 1]``, then ``[s, k, 2]``... (the
instance's depth among the stochastic wrappers of its class below it, fixed when it is built). An
integer ``seed=`` given to the constructor of a wrapper at depth ``d > 0`` likewise becomes
``[seed, k, d]``.
"""

from __future__ import annotations

import numpy as np
from gymnasium import Wrapper, spaces
from gymnasium.vector import VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space


class BatchedWrapper:
    """Base of the wrappers written once on batches (first dimension = env).

    ``W(env, ...)`` is an instance of ``W`` and of ``gymnasium.Wrapper`` around a single env (seen
    as a batch of one), or of ``gymnasium.vector.VectorWrapper`` around a ``VectorEnv``: ``__new__``
    picks one of two concrete classes of ``W``, ``(W, _SingleAdapter)`` or ``(W, _VectorAdapter)``,
    made once per class. Gymnasium writes its single and vector wrappers twice
    (``gymnasium.wrappers`` and ``gymnasium.wrappers.vector``); here the per-env memory (filter
    state, history, delay line) is the batched logic, and writing it twice would be two copies to
    keep in step.

    A wrapper's ``__init__(self, env, *args)`` checks and stores its arguments, then calls
    ``super().__init__(env)``, which wraps ``env`` and calls :meth:`bind`. It overrides the hooks
    below, all on batches; their names are chosen not to collide with Gymnasium's (``reset``,
    ``step``, ``np_random``, ``spec``...).

    A stochastic wrapper sets :attr:`stream` (its class's stream number, module docstring), keeps
    its constructor ``seed`` in ``self._seed`` and draws from ``self.rng``; :meth:`seed_words`
    gives the words to seed it from.
    """

    #: Stream number of a stochastic wrapper class (None: the wrapper draws nothing).
    stream: int | None = None

    @property
    def stochastic(self) -> bool:
        """Whether this instance draws random numbers (it has a stream of its own)."""
        return self.stream is not None

    def __new__(cls, env=None, *args, **kwargs):
        if issubclass(cls, _Adapter):  # a concrete class already (copy, pickle)
            return object.__new__(cls)
        return object.__new__(_concrete(cls, isinstance(env, VectorEnv)))

    def __init__(self, env):
        super().__init__(env)  # the adapter's: wraps env, then binds

    def bind(self, n: int, obs_space, act_space):
        """Called once, with the batch size and the wrapped env's single spaces (``self.env`` is
        set); returns this wrapper's single spaces."""
        self.n = n
        self.inner_obs_space, self.inner_act_space = obs_space, act_space
        self.stream_depth = self._stream_depth()
        seed = getattr(self, "_seed", None)
        if self.stream_depth and isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            self.rng = np.random.default_rng(self.seed_words(int(seed)))
        return obs_space, act_space

    def _stream_depth(self) -> int:
        """How many stochastic wrappers of this one's stream lie below it in the stack."""
        if not self.stochastic:
            return 0
        depth, env = 0, self.env
        while env is not None:
            if isinstance(env, BatchedWrapper) and env.stochastic and env.stream == self.stream:
                depth += 1
            env = getattr(env, "env", None)
        return depth

    def seed_words(self, seed: int) -> list[int]:
        """``[seed, stream]`` for the innermost instance of a stream, else ``[seed, stream,
        depth]``: the words this wrapper's generator is seeded from (module docstring)."""
        depth = getattr(self, "stream_depth", 0)
        return [seed, self.stream] if depth == 0 else [seed, self.stream, depth]

    def reseed(self, seed: int):
        """Reseed the wrapper's generator (called on ``reset(seed=...)``)."""

    def reset_options(self, options: dict | None) -> dict | None:
        """The options handed to the wrapped env's ``reset`` (default: unchanged)."""
        return options

    def on_reset(self, obs, mask):
        """Observation after (auto)reset of the envs in ``mask`` (n,) bool; return new obs."""
        return obs

    def act(self, action, fresh):
        """Action given to the env; ``fresh`` (n,) marks envs being autoreset at this step."""
        return action

    def observe(self, obs, action, fresh):
        """Observation returned to the agent after a step."""
        return obs


class _Adapter:
    """Runs a :class:`BatchedWrapper`'s hooks from Gymnasium's ``reset`` and ``step``."""


class _SingleAdapter(_Adapter, Wrapper):
    def __init__(self, env):
        Wrapper.__init__(self, env)
        self.observation_space, self.action_space = self.bind(
            1, env.observation_space, env.action_space
        )
        self._none = np.zeros(1, dtype=bool)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.reseed(_first_seed(seed))
        obs, info = self.env.reset(seed=seed, options=self.reset_options(options))
        return self.on_reset(np.asarray(obs)[None], ~self._none)[0], info

    def step(self, action):
        a = self.act(np.asarray(action)[None], self._none)[0]
        obs, reward, terminated, truncated, info = self.env.step(a)
        obs = self.observe(np.asarray(obs)[None], np.asarray(a)[None], self._none)[0]
        return obs, reward, terminated, truncated, info


class _VectorAdapter(_Adapter, VectorWrapper):
    def __init__(self, env):
        VectorWrapper.__init__(self, env)
        self.single_observation_space, self.single_action_space = self.bind(
            env.num_envs, env.single_observation_space, env.single_action_space
        )
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)
        self.action_space = batch_space(self.single_action_space, env.num_envs)
        self._prev_done = np.zeros(env.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.reseed(_first_seed(seed))
        obs, info = self.env.reset(seed=seed, options=self.reset_options(options))
        self._prev_done = np.zeros(self.num_envs, dtype=bool)
        return self.on_reset(obs, np.ones(self.num_envs, dtype=bool)), info

    def step(self, actions):
        fresh = self._prev_done
        a = self.act(np.asarray(actions), fresh)
        raw, reward, terminated, truncated, info = self.env.step(a)
        # Envs autoreset at this step return a first observation: on_reset handles their rows,
        # observe the others; both see the raw observation (their outputs may differ in shape).
        reset_obs = self.on_reset(raw, fresh) if fresh.any() else None
        obs = np.array(self.observe(raw, np.asarray(a), fresh))
        if reset_obs is not None:
            obs[fresh] = np.asarray(reset_obs)[fresh]
        self._prev_done = np.asarray(terminated) | np.asarray(truncated)
        return obs, reward, terminated, truncated, info


def _concrete(cls: type, vector: bool) -> type:
    """The class ``(cls, _VectorAdapter)`` or ``(cls, _SingleAdapter)``, made once per ``cls``.

    It keeps ``cls``'s name (Gymnasium's ``repr`` and ``class_name()`` show it) and is reachable
    as ``cls._vector_wrapper`` / ``cls._single_wrapper`` (so that pickle finds it by name)."""
    attr = "_vector_wrapper" if vector else "_single_wrapper"
    made = cls.__dict__.get(attr)  # cls's own: a subclass gets its own concrete classes
    if made is None:
        adapter = _VectorAdapter if vector else _SingleAdapter
        made = type(
            cls.__name__,
            (cls, adapter),
            {"__module__": cls.__module__, "__qualname__": f"{cls.__qualname__}.{attr}"},
        )
        setattr(cls, attr, made)
    return made


def _first_seed(seed) -> int:
    """A wrapper's own seed from ``reset(seed=...)``: the int, or the first of per-env seeds."""
    return int(seed) if np.isscalar(seed) else int(np.atleast_1d(seed)[0])


def control_period(env) -> float:
    """The control period ``dt`` in s of the model behind ``env`` (single or batched), as the
    environment contract exposes it (``env.unwrapped.model.dt`` or ``env.unwrapped.dt``)."""
    base = env.unwrapped
    if hasattr(base, "envs"):  # SyncVectorEnv / AsyncVectorEnv of single envs
        base = base.envs[0].unwrapped
    for owner in (getattr(base, "model", None), base):
        dt = getattr(owner, "dt", None)
        if dt is not None:
            return float(dt)
    raise ValueError(
        f"{type(base).__name__} exposes no control period dt (env.unwrapped.model.dt or "
        "env.unwrapped.dt): pass dt= explicitly"
    )


def add_param_sampler(options: dict | None, sampler) -> dict:
    """``options`` with ``sampler`` added as ``"param_sampler"``; an existing sampler (from a
    wrapper further out) is kept and composed: both draw, this one's names win."""
    options = dict(options or {})
    outer = options.get("param_sampler")
    if outer is None:
        options["param_sampler"] = sampler
    else:
        options["param_sampler"] = lambda n: {**outer(n), **sampler(n)}
    return options


def _box_check(space, name):
    if not isinstance(space, spaces.Box):
        raise TypeError(f"{name}: needs a Box space, got {space}")


class ActionNoise(BatchedWrapper):
    """Add ``N(0, std^2)`` noise to each action, clipped to the action space.

    Args: ``env``, ``std`` (action units, scalar or per dimension), ``seed``.
    """

    stream = 1

    def __init__(self, env, std: float, seed: int | None = None):
        if np.any(np.asarray(std) < 0):
            raise ValueError(f"ActionNoise: std must be >= 0, got {std}")
        self.std = np.asarray(std, dtype=np.float64)
        self.rng, self._seed = np.random.default_rng(seed), seed
        super().__init__(env)

    def bind(self, n, obs_space, act_space):
        _box_check(act_space, "ActionNoise")
        return super().bind(n, obs_space, act_space)

    def reseed(self, seed):
        self.rng = np.random.default_rng(self.seed_words(seed))

    def act(self, action, fresh):
        a = np.asarray(action, dtype=np.float64)
        if np.isnan(a).any():
            raise ValueError(f"ActionNoise: action contains NaN: {action!r}")
        noisy = a + self.std * self.rng.standard_normal(a.shape)
        space = self.inner_act_space
        return np.clip(noisy, space.low, space.high).astype(space.dtype)


class ObservationNoise(BatchedWrapper):
    """Add ``N(0, std^2)`` noise to each observation. Args: ``env``, ``std``, ``seed``."""

    stream = 2

    def __init__(self, env, std: float, seed: int | None = None):
        if np.any(np.asarray(std) < 0):
            raise ValueError(f"ObservationNoise: std must be >= 0, got {std}")
        self.std = np.asarray(std, dtype=np.float64)
        self.rng, self._seed = np.random.default_rng(seed), seed
        super().__init__(env)

    def reseed(self, seed):
        self.rng = np.random.default_rng(self.seed_words(seed))

    def _noisy(self, obs):
        return (obs + self.std * self.rng.standard_normal(obs.shape)).astype(np.float32)

    def on_reset(self, obs, mask):
        out = np.array(obs, dtype=np.float32)
        out[mask] = self._noisy(obs[mask])
        return out

    def observe(self, obs, action, fresh):
        out = np.array(obs, dtype=np.float32)
        out[~fresh] = self._noisy(obs[~fresh])  # fresh ones were noised in on_reset
        return out


class ObservationOffset(BatchedWrapper):
    """Add a constant ``offset`` (obs_dim,) to every observation: a miscalibrated sensor, such as
    an IMU mounted a few degrees off (``offset = [0.05, 0, 0, 0]`` rad on Upkie's pitch)."""

    def __init__(self, env, offset):
        offset = np.asarray(offset, dtype=np.float32)
        if not np.isfinite(offset).all():
            raise ValueError(f"ObservationOffset: offset must be finite, got {offset}")
        self.offset = offset
        super().__init__(env)

    def bind(self, n, obs_space, act_space):
        if self.offset.shape != obs_space.shape:
            raise ValueError(
                f"ObservationOffset: offset of shape {self.offset.shape} for observations of "
                f"shape {obs_space.shape}"
            )
        return super().bind(n, obs_space, act_space)

    def on_reset(self, obs, mask):
        return (np.asarray(obs) + self.offset).astype(np.float32)

    def observe(self, obs, action, fresh):
        return (np.asarray(obs) + self.offset).astype(np.float32)


class LowPassAction(BatchedWrapper):
    """First-order low-pass filter: ``y <- y + (dt / (T + dt)) (a - y)``, ``y = 0`` at reset.

    Args: ``env``, ``time_constant`` T in s (0 = no filter), ``dt`` control period in s (default:
    the model's ``dt``, :func:`control_period`). The filtered action stays in the env's action
    space (a convex combination of actions in it); the env checks it.
    """

    def __init__(self, env, time_constant: float, dt: float | None = None):
        if time_constant < 0:
            raise ValueError(f"LowPassAction: time_constant must be >= 0, got {time_constant}")
        self.time_constant, self.dt = float(time_constant), dt
        super().__init__(env)

    def bind(self, n, obs_space, act_space):
        _box_check(act_space, "LowPassAction")
        if self.dt is None:
            self.dt = control_period(self.env)
        if not self.dt > 0:
            raise ValueError(f"LowPassAction: dt must be positive, got {self.dt}")
        self.alpha = self.dt / (self.time_constant + self.dt)
        self.y = np.zeros((n, *act_space.shape))
        return super().bind(n, obs_space, act_space)

    def on_reset(self, obs, mask):
        self.y[mask] = 0.0
        return obs

    def act(self, action, fresh):
        self.y[fresh] = 0.0
        self.y = self.y + self.alpha * (np.asarray(action, dtype=np.float64) - self.y)
        return self.y.astype(self.inner_act_space.dtype)


class ObservationHistory(BatchedWrapper):
    """Observation = the last ``k`` (observation, action) pairs, oldest first, flattened.

    At reset the history is filled with the first observation and zero actions.
    """

    def __init__(self, env, k: int):
        if int(k) < 1:
            raise ValueError(f"ObservationHistory: k must be >= 1, got {k}")
        self.k = int(k)
        super().__init__(env)

    def bind(self, n, obs_space, act_space):
        _box_check(obs_space, "ObservationHistory")
        if isinstance(act_space, spaces.Discrete):
            self.act_dim = 1
        else:
            _box_check(act_space, "ObservationHistory")
            self.act_dim = int(np.prod(act_space.shape))
        self.obs_dim = int(np.prod(obs_space.shape))
        self.pair = self.obs_dim + self.act_dim
        act_low = act_space.low if isinstance(act_space, spaces.Box) else np.zeros(1)
        act_high = act_space.high if isinstance(act_space, spaces.Box) else [act_space.n - 1]
        low = np.tile(np.concatenate([obs_space.low.ravel(), np.ravel(act_low)]), self.k)
        high = np.tile(np.concatenate([obs_space.high.ravel(), np.ravel(act_high)]), self.k)
        self.hist = np.zeros((n, self.k * self.pair), dtype=np.float32)
        super().bind(n, obs_space, act_space)
        return spaces.Box(low.astype(np.float32), high.astype(np.float32)), act_space

    def on_reset(self, obs, mask):
        first = np.concatenate(
            [obs[mask].reshape(-1, self.obs_dim), np.zeros((int(mask.sum()), self.act_dim))], 1
        )
        self.hist[mask] = np.tile(first, self.k)
        return self.hist.copy()

    def observe(self, obs, action, fresh):
        keep = ~fresh
        pair = np.concatenate(
            [obs.reshape(self.n, self.obs_dim), np.reshape(action, (self.n, self.act_dim))], 1
        )
        self.hist[keep] = np.concatenate([self.hist[keep, self.pair :], pair[keep]], 1)
        return self.hist.copy()


class AccelerationAction(BatchedWrapper):
    """The action is an acceleration ``a`` in ``[-max_accel, max_accel]`` (m/s^2), integrated
    into the velocity command ``v <- clip(v + a dt, -max_velocity, max_velocity)`` (m/s) given to
    the env; ``v = 0`` at reset. For envs whose action is a velocity (the Upkie balancers).
    ``dt``: the control period in s (default: the model's ``dt``, :func:`control_period`).
    An acceleration outside ``[-max_accel, max_accel]`` raises ``ValueError``.
    """

    def __init__(self, env, max_accel: float = 10.0, max_velocity: float = 2.0, dt=None):
        if max_accel <= 0 or max_velocity <= 0:
            raise ValueError("AccelerationAction: max_accel and max_velocity must be > 0")
        self.max_accel, self.max_velocity, self.dt = float(max_accel), float(max_velocity), dt
        super().__init__(env)

    def bind(self, n, obs_space, act_space):
        _box_check(act_space, "AccelerationAction")
        if self.dt is None:
            self.dt = control_period(self.env)
        if not self.dt > 0:
            raise ValueError(f"AccelerationAction: dt must be positive, got {self.dt}")
        bound = np.minimum(self.max_velocity, act_space.high)
        self.bound = bound
        self.v = np.zeros((n, *act_space.shape))
        super().bind(n, obs_space, act_space)
        new = spaces.Box(-self.max_accel, self.max_accel, act_space.shape, dtype=np.float32)
        return obs_space, new

    def on_reset(self, obs, mask):
        self.v[mask] = 0.0
        return obs

    def act(self, action, fresh):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.v.shape or np.isnan(a).any() or (np.abs(a) > self.max_accel).any():
            raise ValueError(
                f"AccelerationAction: action must have shape {self.v.shape[1:]} per env, no NaN, "
                f"|a| <= {self.max_accel} m/s^2; got {action!r}"
            )
        self.v[fresh] = 0.0
        self.v = np.clip(self.v + a * self.dt, -self.bound, self.bound)
        return self.v.astype(self.inner_act_space.dtype)


class RescaleAction(BatchedWrapper):
    """The agent acts in ``[-1, 1]``; the env receives ``low + (a + 1) (high - low) / 2``.

    An action outside ``[-1, 1]`` maps outside the env's space, and the env raises ``ValueError``.

    Not Gymnasium's ``RescaleAction``: measured on ``course/UpkieLike-v0`` (``[-3, 3]`` m/s,
    float32 actions uniform in ``[-1, 1]``), Gymnasium's computes ``(a - intercept) / gradient``
    with a float32 gradient of 1/3, which differs from this float64 formula in the last bit
    (2.4e-7 m/s) on a third of the actions, and returns float64 for a float64 action; the
    labs' trained policies and recorded runs depend on these commands.
    """

    def bind(self, n, obs_space, act_space):
        _box_check(act_space, "RescaleAction")
        super().bind(n, obs_space, act_space)
        return obs_space, spaces.Box(-1.0, 1.0, act_space.shape, dtype=np.float32)

    def act(self, action, fresh):
        s = self.inner_act_space
        a = np.asarray(action, dtype=np.float64)
        return (s.low + (a + 1.0) * 0.5 * (s.high - s.low)).astype(s.dtype)


class ActionDelay(BatchedWrapper):
    """The env receives the action given ``delay`` steps earlier (zeros, i.e. the neutral action of
    a Box space centred on 0, during the first steps of an episode).

    With ``randomize=True`` each env draws its delay uniformly in ``{0, ..., delay}`` at every
    (auto)reset: domain randomization of the control delay (seeded by ``seed`` / ``reset(seed)``).
    """

    stream = 4

    @property
    def stochastic(self) -> bool:
        return self.randomize  # a fixed delay draws nothing

    def __init__(self, env, delay: int, randomize: bool = False, seed: int | None = None):
        if int(delay) < 0:
            raise ValueError(f"ActionDelay: delay must be >= 0, got {delay}")
        self.delay, self.randomize = int(delay), bool(randomize)
        self.rng, self._seed = np.random.default_rng(seed), seed
        super().__init__(env)

    def bind(self, n, obs_space, act_space):
        _box_check(act_space, "ActionDelay")
        self.line = DelayLine(self.delay, n, act_space)
        self.delays = np.full(n, self.delay)
        return super().bind(n, obs_space, act_space)

    def reseed(self, seed):
        self.rng = np.random.default_rng(self.seed_words(seed))

    def _restart(self, mask):
        self.line.clear(mask)
        if self.randomize:
            self.delays[mask] = self.rng.integers(0, self.delay + 1, size=int(mask.sum()))

    def on_reset(self, obs, mask):
        if not isinstance(self.env, VectorEnv) or mask.all():
            self._restart(mask)
        return obs

    def act(self, action, fresh):
        if fresh.any():
            self._restart(fresh)
        return self.line.push(action, self.delays)


class DelayLine:
    """The per-env memory of a control delay (not a wrapper): the last ``max_delay + 1`` actions
    of ``n`` envs, the oldest first. :class:`ActionDelay` and the robots' ``Randomization``
    both hold their delays in one.

    ``push(action (n, ...), delays (n,) int)`` appends the newest actions and returns, for each
    env ``i``, the action given ``delays[i]`` steps earlier (zeros before the episode's first);
    ``clear(mask)`` empties the line of the envs in ``mask`` (all by default).
    """

    def __init__(self, max_delay: int, n: int, act_space):
        self.line = np.zeros((max_delay + 1, n, *act_space.shape), dtype=act_space.dtype)

    @property
    def max_delay(self) -> int:
        return len(self.line) - 1

    def clear(self, mask=slice(None)):
        self.line[:, mask] = 0

    def push(self, action, delays) -> np.ndarray:
        self.line = np.roll(self.line, -1, axis=0)
        self.line[-1] = action
        return self.line[self.max_delay - delays, np.arange(self.line.shape[1])]


class DomainRandomization(BatchedWrapper):
    """Scale model parameters by factors uniform in ``[1 - s, 1 + s]``, drawn at each (auto)reset.

    Args:
        env: a course numpy env (single or batched) whose model has ``params``
            (``CartPoleParams``: ``masscart``, ``masspole``, ``length``, ``friction``, ...;
            ``UpkieParams``: ``body_mass``, ``leg_length``, ``wheel_radius``,
            ``actuator_time_constant``, ``ground_damping``, ...).
        scales: ``{name: s}`` relative half-widths, ``0 <= s < 1``.
        seed: seed of the wrapper's generator.

    The values go in through ``reset(options={"param_sampler": ...})`` (the environment
    contract): the wrapper never writes into the model, the factors apply to the nominal values,
    and nothing outlives the env. Batched envs get one value per env.

    The course's one randomization wrapper: the robots room's ``Randomization`` is this one with
    factor ranges, a pluggable sampler, a curriculum level, a randomized control delay (a
    :class:`DelayLine`) and a pitch bias; a subclass overrides :meth:`parameter_names` and
    :meth:`draw`.
    """

    stream = 3

    def __init__(self, env, scales: dict[str, float], seed: int | None = None):
        for name, s in scales.items():
            if not 0.0 <= s < 1.0:
                raise ValueError(f"DomainRandomization: scale of {name!r} must be in [0, 1)")
        self.scales = dict(scales)
        self.rng, self._seed = np.random.default_rng(seed), seed
        super().__init__(env)

    def parameter_names(self) -> list[str]:
        """The model parameters this wrapper randomizes."""
        return list(self.scales)

    def bind(self, n, obs_space, act_space):
        self.nominal = nominal_values(self.env, self.parameter_names(), type(self).__name__)
        return super().bind(n, obs_space, act_space)

    def reseed(self, seed):
        self.rng = np.random.default_rng(self.seed_words(seed))

    def draw(self, n: int) -> dict[str, np.ndarray]:
        """``{name: (n,)}`` parameter values for ``n`` envs starting an episode (the env calls
        it, at each reset and autoreset)."""
        return {
            name: self.nominal[name] * self.rng.uniform(1.0 - s, 1.0 + s, size=n)
            for name, s in self.scales.items()
        }

    def reset_options(self, options):
        return add_param_sampler(options, self.draw)


def nominal_values(env, names, where: str) -> dict[str, float]:
    """Nominal values of the parameters ``names`` of the model behind ``env`` (read only)."""
    params = getattr(env.unwrapped, "nominal_params", None)
    if params is None:
        raise TypeError(f"{where}: env.unwrapped.nominal_params not found (a course numpy env?)")
    out = {}
    for name in names:
        if not hasattr(params, name):
            raise ValueError(f"{where}: {type(params).__name__} has no parameter {name!r}")
        value = getattr(params, name)
        if value is None:
            value = getattr(params, "nominal_" + name)()
        out[name] = float(np.mean(value))
    return out
