"""One batched model, two Gymnasium faces: a single ``gym.Env`` and a batched ``VectorEnv``.

A :class:`BatchedModel` holds the physics of one system as functions of a batch of states
``(n, state_dim)`` and actions ``(n, ...)``. :class:`ModelEnv` is the single environment (a batch of
one, stepped by the same function) and :class:`ModelVectorEnv` the batched one, with Gymnasium 1.x
``NEXT_STEP`` autoreset (as Gymnasium's own ``CartPoleVectorEnv``): the step after an episode ends
returns the first observation of the next episode, with reward 0 and both flags False.

The environment contract (``docs/DESIGN.md``): a model exposes its control period ``dt``, its
parameters ``params`` (a dataclass, nominal values) and its initial-state sampler
``sample_initial``. Everything that changes per episode goes in through ``reset(options=...)``:

- ``"state"``: initial state(s), ``(state_dim,)`` (every env) or ``(num_envs, state_dim)``, in the
  model's documented state layout;
- ``"params"``: ``{name: value}`` parameter values for the episodes this reset starts (a float,
  or ``(num_envs,)`` for one value per env);
- ``"param_sampler"``: ``param_sampler(n) -> {name: (n,) values}``, called for the envs that
  start an episode, at this reset and at every autoreset after it (domain randomization);
- ``"state_sampler"``: ``state_sampler(rng, n) -> (n, state_dim)`` in place of the model's own
  ``sample_initial``, at this reset and every autoreset after it (a curriculum).

A reset without these options returns to the nominal parameters and the model's sampler. The
env owns a private copy of its model: nothing outside it writes into it. ``info["state"]`` is the
true state after each reset and step (``(state_dim,)``, batched ``(num_envs, state_dim)``).
``reset(seed=[s_0, ..., s_{n-1}])`` on the batched env draws env ``i``'s initial state from its own
seed ``s_i`` (so it does not depend on ``num_envs``).

Out-of-range actions (the same policy for every ``course/`` env): an action outside the action
space, of the wrong shape, or with a NaN raises ``ValueError`` naming the env; nothing is
clipped silently. Wrappers that change the action space (``RescaleAction``...) check their own.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space


class BatchedModel:
    """Physics of one system over a batch of states (subclass and fill in).

    Attributes:
        state_dim: length of a state vector.
        observation_space: single observation space (float32 Box).
        action_space: single action space.
        dt: control period in seconds.
        max_episode_steps: truncation length used at registration.
    """

    state_dim: int
    observation_space: spaces.Space
    action_space: spaces.Space
    dt: float
    max_episode_steps: int
    name: str = "model"
    #: Gymnasium's CartPole behaviour after termination on the single env: a step after the
    #: terminating one returns reward 0 and the first such step warns (the batched env autoresets).
    zero_reward_after_termination: bool = False

    def sample_initial(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Initial states, shape ``(n, state_dim)`` float64."""
        raise NotImplementedError

    def step(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Next states ``(n, state_dim)`` from states ``(n, state_dim)`` and checked actions."""
        raise NotImplementedError

    def terminated(self, state: np.ndarray) -> np.ndarray:
        """Termination flags ``(n,)`` bool."""
        raise NotImplementedError

    def reward(self, state, action, next_state, terminated) -> np.ndarray:
        """Rewards ``(n,)`` float."""
        raise NotImplementedError

    # Single-env versions: one state ``(state_dim,)`` and one checked action. The defaults run the
    # batched functions on a batch of one; models may override them with a scalar path through
    # the same dynamics function (much faster for one env).
    def step_one(self, state: np.ndarray, action) -> np.ndarray:
        """Next state ``(state_dim,)``."""
        return self.step(state[None], np.asarray(action)[None])[0]

    def terminated_one(self, state: np.ndarray) -> bool:
        """Termination flag of one state."""
        return bool(self.terminated(state[None])[0])

    def reward_one(self, state, action, next_state, terminated) -> float:
        """Reward of one transition."""
        r = self.reward(state[None], np.asarray(action)[None], next_state[None], None)
        return float(r[0])

    def observe(self, state: np.ndarray) -> np.ndarray:
        """Observations ``(n, obs_dim)`` or ``(obs_dim,)`` float32 (default: the state itself)."""
        return state.astype(np.float32)

    def render_state(self, state: np.ndarray) -> np.ndarray:
        """An RGB frame ``(H, W, 3)`` uint8 of one state ``(state_dim,)``."""
        raise NotImplementedError

    # ----- input checking -------------------------------------------------------------------
    def check_action(self, action: Any, n: int | None, where: str) -> np.ndarray:
        """Return ``action`` as an array of shape ``(n, *action_shape)``, or raise ValueError.

        Args:
            action: the action given by the user (one action if ``n is None``, else a batch).
            n: batch size, or None for a single env.
            where: name of the env, for the error message.
        """
        space = self.action_space
        batched = n is not None
        if not batched and isinstance(action, int | np.integer) and not isinstance(action, bool):
            if isinstance(space, spaces.Discrete):  # fast path for the common single action
                if not space.start <= action < space.start + space.n:
                    raise ValueError(f"{where}: action out of the action space {space}: {action!r}")
                return int(action)
        if isinstance(space, spaces.Discrete):
            expected = (n,) if batched else ()
            a = np.asarray(action)
            if a.shape != expected:
                raise ValueError(_shape_msg(where, a.shape, expected, batched))
            if not (np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_):
                if np.issubdtype(a.dtype, np.floating) and np.isnan(a).any():
                    raise ValueError(f"{where}: action contains NaN: {action!r}")
                raise ValueError(
                    f"{where}: action must be an integer in {{0, ..., {space.n - 1}}}, got dtype "
                    f"{a.dtype} ({action!r})"
                )
            if a.size and (a.min() < space.start or a.max() >= space.start + space.n):
                raise ValueError(f"{where}: action out of the action space {space}: {action!r}")
            if a.dtype == np.bool_:
                a = a.astype(np.int64)
            return a if batched else int(a)
        expected = (n, *space.shape) if batched else space.shape
        a = np.asarray(action, dtype=np.float64)
        if a.shape != expected:
            raise ValueError(_shape_msg(where, a.shape, expected, batched))
        if np.isnan(a).any():
            raise ValueError(f"{where}: action contains NaN: {action!r}")
        if ((a < space.low) | (a > space.high)).any():
            raise ValueError(
                f"{where}: action out of the action space [{space.low}, {space.high}]: {action!r}"
            )
        return a

    def check_state(self, state: Any, n: int, where: str) -> np.ndarray:
        """Return a user-given state as ``(n, state_dim)`` float64, or raise ValueError."""
        s = np.asarray(state, dtype=np.float64)
        if s.shape == (self.state_dim,):
            s = np.broadcast_to(s, (n, self.state_dim))
        if s.shape != (n, self.state_dim):
            raise ValueError(
                f"{where}: options['state'] must have shape ({self.state_dim},) or "
                f"({n}, {self.state_dim}), got {s.shape}"
            )
        if not np.isfinite(s).all():
            raise ValueError(f"{where}: options['state'] must be finite, got {state!r}")
        return np.array(s, dtype=np.float64)


def check_params(params, where: str, positive=(), nonnegative=()) -> None:
    """Raise one ``ValueError`` naming the first field of ``params`` (a dataclass) that is NaN,
    not positive (fields in ``positive``) or negative (fields in ``nonnegative``)."""
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if value is None or isinstance(value, bool):
            continue
        arr = np.asarray(value, dtype=np.float64)
        if np.isnan(arr).any():
            raise ValueError(f"{where}: parameter {f.name} is NaN")
        if f.name in positive and not (arr > 0).all():
            raise ValueError(f"{where}: parameter {f.name} must be positive, got {value}")
        if f.name in nonnegative and not (arr >= 0).all():
            raise ValueError(f"{where}: parameter {f.name} must be >= 0, got {value}")


def single_episode_params(nominal, options: dict, where: str, refuse=None):
    """The parameters of one episode of a single (not batched) env: ``nominal`` (a frozen
    dataclass), then one draw of ``options["param_sampler"]``, then ``options["params"]``.

    Every name must be a field of ``nominal`` and every value one number; ``refuse(name)`` may
    return a reason that ``name`` cannot be set on this env. Raises one ``ValueError`` starting
    with ``where``; the dataclass validates the values it is given.
    """
    values = {}
    sampler = options.get("param_sampler")
    if sampler is not None:
        values.update({k: np.asarray(v).reshape(-1)[0] for k, v in sampler(1).items()})
    values.update(options.get("params") or {})
    settable = [f.name for f in dataclasses.fields(nominal)]
    for name, value in values.items():
        reason = refuse(name) if refuse is not None else None
        if reason:
            raise ValueError(f"{where}: parameter {name!r} {reason}; settable: {settable}")
        if name not in settable:
            raise ValueError(
                f"{where}: {type(nominal).__name__} has no parameter {name!r}; settable: {settable}"
            )
        if np.size(value) != 1:
            raise ValueError(f"{where}: parameter {name!r} must be one number, got {value!r}")
        values[name] = float(np.asarray(value).reshape(-1)[0])
    if not values:
        return nominal
    try:
        return dataclasses.replace(nominal, **values)  # validated by the dataclass
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


_OPTIONS = ("state", "params", "param_sampler", "state_sampler")


def _check_options(options: dict | None, where: str) -> dict:
    options = dict(options or {})
    unknown = set(options) - set(_OPTIONS)
    if unknown:
        raise ValueError(f"{where}: unknown reset options {sorted(unknown)}; known: {_OPTIONS}")
    for name in ("param_sampler", "state_sampler"):
        if options.get(name) is not None and not callable(options[name]):
            raise TypeError(f"{where}: options[{name!r}] must be callable")
    return options


class _EpisodeParams:
    """Per-env parameter values of a model, on top of its nominal ``params`` (never modified)."""

    def __init__(self, model: BatchedModel, n: int, where: str):
        self.nominal = getattr(model, "params", None)
        self.n, self.where = n, where
        self.values: dict[str, np.ndarray] = {}

    def set(self, values: dict, mask: np.ndarray) -> None:
        if values and self.nominal is None:
            raise ValueError(f"{self.where}: this model has no parameters to set")
        for name, value in values.items():
            if not hasattr(self.nominal, name):
                raise ValueError(
                    f"{self.where}: {type(self.nominal).__name__} has no parameter {name!r}"
                )
            if name not in self.values:
                nominal = getattr(self.nominal, name)
                if nominal is None:
                    nominal = self._derived(name)
                self.values[name] = np.broadcast_to(np.asarray(nominal, float), self.n).copy()
            v = np.broadcast_to(np.asarray(value, dtype=np.float64), (int(mask.sum()),))
            self.values[name][mask] = v

    def _derived(self, name):
        getter = getattr(self.nominal, "nominal_" + name, None)
        if getter is None:
            raise ValueError(f"{self.where}: parameter {name!r} has no nominal value")
        return getter()

    def params(self):
        """The model parameters with the per-env values (checked), or the nominal ones."""
        if not self.values:
            return self.nominal
        values = {k: (float(v[0]) if self.n == 1 else v.copy()) for k, v in self.values.items()}
        params = dataclasses.replace(self.nominal, **values)
        validate = getattr(params, "validate", None)
        if validate is not None:
            validate(self.where)
        return params


def _shape_msg(where, got, expected, batched) -> str:
    kind = "batched action" if batched else "action"
    hint = " (wrong batch size?)" if batched and len(got) >= 1 and got[1:] == expected[1:] else ""
    return f"{where}: {kind} must have shape {expected}, got {got}{hint}"


class ModelEnv(gym.Env):
    """A single Gymnasium env stepping a batch of one state of a :class:`BatchedModel`.

    Truncation is left to the ``TimeLimit`` wrapper that ``gym.make`` adds (as Gymnasium does).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, model: BatchedModel, render_mode: str | None = None):
        self.model = copy.copy(model)  # ours alone: per-episode parameters go on this copy
        self._episode = _EpisodeParams(model, 1, type(self).__name__)
        self._param_sampler = self._state_sampler = None
        self.observation_space = model.observation_space
        self.action_space = model.action_space
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / model.dt))}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"{type(self).__name__}: unsupported render_mode {render_mode!r}")
        self.render_mode = render_mode
        self._state: np.ndarray | None = None  # (state_dim,)
        self._steps_beyond_terminated: int | None = None

    @property
    def nominal_params(self):
        """The model's nominal parameters (per-episode values live on the env's own copy)."""
        return self._episode.nominal

    @property
    def state(self) -> np.ndarray:
        """Current state ``(state_dim,)`` float64 (a copy)."""
        if self._state is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() first")
        return self._state.copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        where = type(self).__name__
        options = _check_options(options, where)
        if seed is not None and not np.isscalar(seed):
            seed = int(np.atleast_1d(seed)[0])
        super().reset(seed=seed)
        self._param_sampler = options.get("param_sampler")
        self._state_sampler = options.get("state_sampler")
        all_envs = np.ones(1, dtype=bool)
        self._episode.values = {}
        if self._param_sampler is not None:
            self._episode.set(self._param_sampler(1), all_envs)
        if options.get("params"):
            self._episode.set(options["params"], all_envs)
        self.model.params = self._episode.params()
        if "state" in options:
            state = self.model.check_state(options["state"], 1, where)
        else:
            state = _sample(self.model, self._state_sampler, self.np_random, 1, where)
        self._state = np.array(state[0], dtype=np.float64)
        self._steps_beyond_terminated = None
        return self.model.observe(self._state), {"state": self._state.copy()}

    def step(self, action):
        if self._state is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() before step()")
        model = self.model
        a = model.check_action(action, None, type(self).__name__)
        nxt = model.step_one(self._state, a)
        terminated = model.terminated_one(nxt)
        reward = model.reward_one(self._state, a, nxt, terminated)
        if terminated and model.zero_reward_after_termination:
            reward = self._after_termination(reward)
        self._state = nxt
        return model.observe(nxt), reward, terminated, False, {"state": nxt.copy()}

    def _after_termination(self, reward: float) -> float:
        """Gymnasium's CartPole-v1: the terminating step keeps its reward; every later step
        (until reset) returns 0, and the first of them warns through Gymnasium's logger."""
        if self._steps_beyond_terminated is None:
            self._steps_beyond_terminated = 0
            return reward
        if self._steps_beyond_terminated == 0:
            gym.logger.warn(
                "You are calling 'step()' even though this environment has already returned "
                "terminated = True. You should always call 'reset()' once you receive "
                "'terminated = True' -- any further steps are undefined behavior."
            )
        self._steps_beyond_terminated += 1
        return 0.0

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.model.render_state(self.state)


class ModelVectorEnv(VectorEnv):
    """A batched Gymnasium ``VectorEnv`` of a :class:`BatchedModel` (no loop over envs)."""

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        model: BatchedModel,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ):
        if int(num_envs) < 1:
            raise ValueError(f"{type(self).__name__}: num_envs must be >= 1, got {num_envs}")
        self.model = copy.copy(model)  # ours alone: per-episode parameters go on this copy
        self.num_envs = int(num_envs)
        self._episode = _EpisodeParams(model, self.num_envs, type(self).__name__)
        self._param_sampler = self._state_sampler = None
        self.max_episode_steps = (
            model.max_episode_steps if max_episode_steps is None else int(max_episode_steps)
        )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / model.dt))}
        self.single_observation_space = model.observation_space
        self.single_action_space = model.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._state: np.ndarray | None = None  # (num_envs, state_dim)
        self.steps = np.zeros(self.num_envs, dtype=np.int32)
        self.prev_done = np.zeros(self.num_envs, dtype=np.bool_)

    @property
    def nominal_params(self):
        """The model's nominal parameters (per-episode values live on the env's own copy)."""
        return self._episode.nominal

    @property
    def state(self) -> np.ndarray:
        """Current states ``(num_envs, state_dim)`` float64 (a copy)."""
        if self._state is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() first")
        return self._state.copy()

    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every env; ``seed``: an int, or one seed per env (see the module docstring)."""
        where = type(self).__name__
        options = _check_options(options, where)
        seeds = None
        if seed is not None and not np.isscalar(seed):
            seeds = [int(x) for x in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{where}: got {len(seeds)} seeds for {self.num_envs} envs")
            seed = seeds[0]
        super().reset(seed=seed)
        self._param_sampler = options.get("param_sampler")
        self._state_sampler = options.get("state_sampler")
        every = np.ones(self.num_envs, dtype=bool)
        self._episode.values = {}
        if self._param_sampler is not None:
            self._episode.set(self._param_sampler(self.num_envs), every)
        if options.get("params"):
            self._episode.set(options["params"], every)
        self.model.params = self._episode.params()
        if "state" in options:
            self._state = self.model.check_state(options["state"], self.num_envs, where)
        elif seeds is not None:
            rows = [
                _sample(self.model, self._state_sampler, np.random.default_rng(s), 1, where)
                for s in seeds
            ]
            self._state = np.concatenate(rows).astype(np.float64)
        else:
            self._state = _sample(
                self.model, self._state_sampler, self.np_random, self.num_envs, where
            )
        self.steps = np.zeros(self.num_envs, dtype=np.int32)
        self.prev_done = np.zeros(self.num_envs, dtype=np.bool_)
        return self.model.observe(self._state), {"state": self._state.copy()}

    def step(self, action):
        if self._state is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() before step()")
        a = self.model.check_action(action, self.num_envs, type(self).__name__)
        nxt = self.model.step(self._state, a)
        terminated = self.model.terminated(nxt)
        reward = np.asarray(self.model.reward(self._state, a, nxt, terminated), dtype=np.float32)
        self.steps += 1
        truncated = self.steps >= self.max_episode_steps
        done = self.prev_done
        if done.any():  # NEXT_STEP autoreset of the envs that ended at the previous step
            k = int(done.sum())
            where = type(self).__name__
            nxt[done] = _sample(self.model, self._state_sampler, self.np_random, k, where)
            if self._param_sampler is not None:
                self._episode.set(self._param_sampler(k), done)
                self.model.params = self._episode.params()
            self.steps[done] = 0
            reward[done] = 0.0
            terminated[done] = False
            truncated[done] = False
        self.prev_done = terminated | truncated
        self._state = nxt
        return self.model.observe(nxt), reward, terminated, truncated, {"state": nxt.copy()}

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return [self.model.render_state(s) for s in self._state]


def _sample(model: BatchedModel, sampler, rng, n: int, where: str) -> np.ndarray:
    """``n`` initial states from ``sampler(rng, n)`` (or the model's own), checked."""
    states = (sampler or model.sample_initial)(rng, n)
    states = np.asarray(states, dtype=np.float64)
    if states.shape != (n, model.state_dim) or not np.isfinite(states).all():
        raise ValueError(
            f"{where}: the initial-state sampler must return {n} finite states of shape "
            f"({n}, {model.state_dim}), got shape {states.shape}"
        )
    return states
