"""System identification: fit the Upkie-like model's parameters to recordings of the PyBullet Upkie.

Lecture 7 measures the sim-to-sim gap and lets domain randomization cover it; this module tries
to close it instead. Three steps:

1. **Record** (:func:`record_pybullet`): episodes on ``course/UpkiePyBullet-v0`` under exciting
   commands, ``clip(controller(state) + perturbation, -3, 3)`` m/s, where the perturbation
   (:func:`perturbation`) is random steps plus a chirp and the controller is a balancer (closed
   loop) or ``None`` (open loop: the robot falls, which is what the fall time measures).
   :func:`simulate` records the same experiments on the numpy model, batched over episodes.
2. **Fit** (:func:`identify`): ``scipy.optimize.least_squares`` on the model's multi-step
   prediction error. Every ``stride`` steps of every recording, a window of ``horizon`` steps:
   the model starts from the recorded state, runs under the recorded commands, and its states are
   compared with the recorded ones, each variable divided by :data:`SCALES`. Each recording set
   counts equally (the mean over its windows), so a few short falls are not drowned by long
   closed-loop episodes. Parameters are fitted as log-factors on their nominal values, within
   ``factor_bounds``.
3. **Report**: the fitted values with their asymptotic standard deviation
   (``s^2 (J'J)^-1`` at the solution) and their sensitivity (how much the cost rises when one
   parameter alone moves by 10%), the prediction error before and after on held-out recordings
   (:func:`prediction_error`), and the fall-time gap (:func:`fall_times`, :func:`fall_time_gap`).

What is fitted. The :class:`~course_lib.envs.upkie_like.UpkieParams` named in ``names`` (by
default ``leg_length``, ``ground_damping``, ``actuator_time_constant``, the three the
recipe randomizes widest) and :data:`PITCH_OFFSET`, the pitch (rad) at which the model's body
stands upright: the base pitch that the PyBullet robot reads when its centre of mass is above the
wheels (its legs are not straight). The model has no command delay, so none is fitted. The
identified model is an :class:`IdentifiedModel`: the parameters and the offset; a controller
designed on it regulates the pitch to the offset (:class:`OffsetController`).

Which data. The PyBullet robot is not the model: its hips and knees are position servos that
flex when the wheels jerk (the base, where the pitch is read, swings against the legs), and its
centre of mass is not above the wheels at zero base pitch. So the best-fitting parameters depend
on the experiment, and the benchmark (``benchmarks/RESULTS.md``, section "System identification
(issue 26)") measures three kinds of data. *Open-loop falls* from near upright pin down the
instability and the balance point: the fit shortens the leg to 0.39-0.44 m (x 0.68-0.75), finds
an offset of 0.012-0.029 rad and shrinks the fall-time gap; they do not determine the actuator
time constant, which goes to its lower bound (the cost rises by about 0.001% when it moves by 10%).
*Windows cut from balanced episodes* do not: the commands that kept the robot up do not keep a
mismatched model up, and the model that diverges slowest (the longest leg, up to the bound)
predicts them best, the known bias of an output-error fit of an unstable plant recorded in
closed loop. (Under the nominal LQR the robot's command also sits at its 3 m/s limit a third of
the time, a fast oscillation the model cannot produce; the exciting balancer of the benchmark
uses softer gains.) This is also why the two earlier exploratory grid fits disagreed (RESULTS,
section "Balancing Upkie": the bullet "Identifying the model from PyBullet" and, under "Earlier
measurements", the bullet "The gap"): the one on 40-step open-loop predictions of closed-loop
recordings went to its longest leg (x 1.5, the grid's edge), the one that simulated the
controller in the loop to a short one (x 0.6), near what the falls give here (x 0.68-0.75).

Why ``scipy.optimize.least_squares`` and not a hand-written Gauss-Newton: the course has its own
(:mod:`course_lib.oc.gauss_newton`) for teaching; here the solver is a tool, and SciPy's
trust-region reflective method handles the bounds.

The uncertainty is a lower bound: the errors inside one window are correlated (one wrong step
carries on), the windows overlap, and noise on a window's initial state biases the fit (errors
in the variables), none of which the ``s^2 (J'J)^-1`` formula sees. The spread of
the fits over recordings of different seeds is the honest measure, and the benchmark
(``course bench sysid``) reports it.

Shapes: ``n`` episodes of ``T`` steps, states ``(n, T + 1, 4)`` ``[pitch, ground position, pitch
rate, ground velocity]`` (rad, m, rad/s, m/s), commands ``(n, T)`` m/s, at the control period
``dt`` (s) of the env or model that recorded them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from course_lib.envs.upkie_like import (
    FALL_PITCH,
    MAX_GROUND_VELOCITY,
    UpkieParams,
    upkie_substeps,
)
from course_lib.robots.transfer import PYBULLET

#: Error scales of the four state variables (rad, m, rad/s, m/s): a prediction this far off
#: counts 1 (the exploratory fit of benchmarks/RESULTS.md used the same).
SCALES = np.array([0.05, 0.05, 0.5, 0.2])
PITCH_OFFSET = "pitch_offset"
FIT_NAMES = ("leg_length", "ground_damping", "actuator_time_constant", PITCH_OFFSET)
_OFFSET_UNIT = 0.1  # rad per unit of the offset's optimization variable
_FITTABLE = (
    "body_mass",
    "wheel_mass",
    "wheel_inertia",
    "wheel_radius",
    "leg_length",
    "max_torque",
    "actuator_time_constant",
    "ground_damping",
    "gravity",
)

Controller = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class IdentifiedModel:
    """The Upkie-like model with the parameters ``params`` and a pitch offset (rad): the model's
    state is the measured one minus ``[pitch_offset, 0, 0, 0]``."""

    params: UpkieParams
    pitch_offset: float = 0.0

    def value(self, name: str) -> float:
        """A fitted quantity by name (``actuator_time_constant`` in s even when the params
        leave it to ``k_d``)."""
        if name == PITCH_OFFSET:
            return float(self.pitch_offset)
        if name == "actuator_time_constant":
            return float(self.params.nominal_actuator_time_constant())
        return float(getattr(self.params, name))

    @property
    def shift(self) -> np.ndarray:
        """``(4,)`` measured state minus model state."""
        return np.array([self.pitch_offset, 0.0, 0.0, 0.0])


def nominal_model(params: UpkieParams | None = None) -> IdentifiedModel:
    """The nominal model (the URDF's parameters, no offset), with the actuator time constant
    made explicit so that it can be fitted."""
    p = params or UpkieParams.from_urdf()
    p = dataclasses.replace(p, actuator_time_constant=p.nominal_actuator_time_constant())
    return IdentifiedModel(p, 0.0)


@dataclass
class Trajectories:
    """Recorded episodes (see the module docstring for shapes and units).

    Attributes:
        states: ``(n, T + 1, 4)``; after an episode's end its last state is repeated.
        commands: ``(n, T)`` m/s, the commands the robot received; zeros after the end.
        lengths: ``(n,)`` steps recorded per episode (``states[i, : lengths[i] + 1]`` is valid).
        fell: ``(n,)`` bool, the episode ended because ``|pitch| > 1`` rad.
        dt: control period in s.
        source: what recorded them (an env id or ``"model"``).
    """

    states: np.ndarray
    commands: np.ndarray
    lengths: np.ndarray
    fell: np.ndarray
    dt: float
    source: str = ""

    def __post_init__(self):
        where = f"Trajectories({self.source or 'unnamed'})"
        self.states = np.asarray(self.states, dtype=float)
        self.commands = np.asarray(self.commands, dtype=float)
        self.lengths = np.asarray(self.lengths, dtype=np.int64)
        self.fell = np.asarray(self.fell, dtype=bool)
        if self.states.ndim != 3 or self.states.shape[2] != 4:
            raise ValueError(
                f"{where}: states must have shape (n, T + 1, 4), got {self.states.shape}"
            )
        n, t1, _ = self.states.shape
        if n < 1 or t1 < 2:
            raise ValueError(
                f"{where}: need at least one episode of one step, got {self.states.shape}"
            )
        if self.commands.shape != (n, t1 - 1):
            raise ValueError(
                f"{where}: commands must have shape (n, T) = {(n, t1 - 1)}, got {self.commands.shape}"
            )
        if self.lengths.shape != (n,) or self.fell.shape != (n,):
            raise ValueError(f"{where}: lengths and fell must have shape ({n},)")
        if (self.lengths < 1).any() or (self.lengths > t1 - 1).any():
            raise ValueError(f"{where}: lengths must be in [1, {t1 - 1}], got {self.lengths}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"{where}: dt must be a positive number of seconds, got {self.dt}")
        steps = np.arange(t1)
        valid = steps[None, :] <= self.lengths[:, None]
        bad = ~np.isfinite(self.states).all(axis=2) & valid
        if bad.any():
            i, t = np.argwhere(bad)[0]
            raise ValueError(
                f"{where}: states hold {int(bad.sum())} non-finite rows within the recorded "
                f"episodes (first: episode {i}, step {t}); drop the episode or record it again"
            )
        bad_u = ~np.isfinite(self.commands) & valid[:, 1:]
        if bad_u.any():
            i, t = np.argwhere(bad_u)[0]
            raise ValueError(
                f"{where}: commands hold {int(bad_u.sum())} non-finite values (first: episode "
                f"{i}, step {t})"
            )

    @property
    def n(self) -> int:
        """Number of episodes."""
        return len(self.lengths)

    def subset(self, index) -> Trajectories:
        """The episodes ``index`` (an index array or slice)."""
        return Trajectories(
            self.states[index],
            self.commands[index],
            self.lengths[index],
            self.fell[index],
            self.dt,
            self.source,
        )


def concatenate(parts: Sequence[Trajectories]) -> Trajectories:
    """One :class:`Trajectories` from several with the same ``dt`` (padded to the longest)."""
    if not parts:
        raise ValueError("concatenate: no trajectories given")
    if len({p.dt for p in parts}) != 1:
        raise ValueError(f"concatenate: control periods differ: {[p.dt for p in parts]}")
    T = max(p.commands.shape[1] for p in parts)
    states, commands = [], []
    for p in parts:
        pad = T - p.commands.shape[1]
        states.append(np.concatenate([p.states, np.repeat(p.states[:, -1:], pad, axis=1)], 1))
        commands.append(np.pad(p.commands, ((0, 0), (0, pad))))
    return Trajectories(
        np.concatenate(states),
        np.concatenate(commands),
        np.concatenate([p.lengths for p in parts]),
        np.concatenate([p.fell for p in parts]),
        parts[0].dt,
        "+".join(dict.fromkeys(p.source for p in parts)),
    )


# --- excitation ------------------------------------------------------------------------------


def perturbation(
    n: int,
    steps: int,
    rng: np.random.Generator | int,
    step_amplitude: float = 0.4,
    hold: int = 30,
    chirp_amplitude: float = 0.2,
    band: tuple[float, float] = (0.3, 4.0),
    dt: float = 0.005,
) -> np.ndarray:
    """``(n, steps)`` exciting commands in m/s: random levels uniform in ``[-step_amplitude,
    step_amplitude]`` held ``hold`` steps, plus a linear chirp of amplitude ``chirp_amplitude``
    sweeping ``band`` (Hz) over the episode from a random phase. Each episode has its own
    levels and phase, all drawn from ``rng`` (a generator or a seed)."""
    if n < 1 or steps < 1 or hold < 1 or not dt > 0:
        raise ValueError(
            f"perturbation: need n, steps, hold >= 1 and dt > 0, got {n}, {steps}, {hold}, {dt}"
        )
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    levels = rng.uniform(-step_amplitude, step_amplitude, size=(n, -(-steps // hold)))
    steps_part = np.repeat(levels, hold, axis=1)[:, :steps]
    t = dt * np.arange(steps)
    duration = max(t[-1], dt)
    f0, f1 = band
    phase = rng.uniform(0.0, 2 * np.pi, size=(n, 1))
    chirp = np.sin(2 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t**2 / duration) + phase)
    return steps_part + chirp_amplitude * chirp


def _check_experiment(states, perturbation_, where):
    states = np.asarray(states, dtype=float)
    perturbation_ = np.asarray(perturbation_, dtype=float)
    if states.ndim != 2 or states.shape[1] != 4:
        raise ValueError(f"{where}: initial states must have shape (n, 4), got {states.shape}")
    if perturbation_.ndim != 2 or perturbation_.shape[0] != len(states):
        raise ValueError(
            f"{where}: perturbation must have shape (n, T) with n = {len(states)}, got "
            f"{perturbation_.shape}"
        )
    if not (np.isfinite(states).all() and np.isfinite(perturbation_).all()):
        raise ValueError(f"{where}: initial states and perturbation must be finite (no NaN)")
    return states, perturbation_


def _command(controller, state, extra):
    """``(B,)`` commands in m/s: ``clip(controller(state) + extra, -3, 3)``."""
    u = np.asarray(extra, dtype=float).copy()
    if controller is not None:
        out = np.asarray(controller(state), dtype=float)
        if out.shape != (len(state), 1):
            raise ValueError(f"the controller must return (B, 1) commands, got {out.shape}")
        u += out[:, 0]
    return np.clip(u, -MAX_GROUND_VELOCITY, MAX_GROUND_VELOCITY)


# --- recording -------------------------------------------------------------------------------


def simulate(
    model: IdentifiedModel | UpkieParams,
    states,
    perturbation_,
    controller: Controller | None = None,
    fall_pitch: float = FALL_PITCH,
) -> Trajectories:
    """The experiments of :func:`record_pybullet` on the numpy model, all episodes at once.

    Args:
        model: an :class:`IdentifiedModel` or plain parameters (no offset).
        states: ``(n, 4)`` measured initial states.
        perturbation_: ``(n, T)`` m/s, added to the controller's command (the whole command
            when ``controller`` is None).
        controller: ``obs (n, 4) -> (n, 1)`` m/s on the measured state, or None.

    Returns:
        :class:`Trajectories` of the measured states (model state plus the offset); an episode
        ends when ``|pitch| > fall_pitch``.
    """
    model = model if isinstance(model, IdentifiedModel) else IdentifiedModel(model)
    states, extra = _check_experiment(states, perturbation_, "simulate")
    n, T = extra.shape
    p, shift = model.params, model.shift
    out = np.empty((n, T + 1, 4))
    out[:, 0] = states
    commands = np.zeros((n, T))
    lengths = np.full(n, T, dtype=np.int64)
    fell = np.zeros(n, dtype=bool)
    running = np.ones(n, dtype=bool)
    x = states - shift
    for t in range(T):
        u = _command(controller, x + shift, extra[:, t])
        x = np.stack(upkie_substeps(x[:, 0], x[:, 1], x[:, 2], x[:, 3], u, p), axis=1)
        x = np.where(running[:, None], x, 0.0)  # ended episodes: frozen below, kept finite
        commands[:, t] = np.where(running, u, 0.0)
        out[:, t + 1] = np.where(running[:, None], x + shift, out[:, t])
        ended = running & (np.abs(x[:, 0] + shift[0]) > fall_pitch)
        lengths[ended] = t + 1
        fell |= ended
        running &= ~ended
        if not running.any():
            out[:, t + 2 :] = out[:, t + 1 : t + 2]
            break
    return Trajectories(out, commands, lengths, fell, float(p.dt), "model")


def _record_chunk(args):
    """Record episodes on one env (runs in this process or a worker); episode ``i`` of the
    whole experiment is reset with ``seed=i`` whatever the chunk it falls in."""
    import gymnasium as gym

    import course_lib  # noqa: F401  (registers the environments in a worker)

    env_id, index, states, extra, controller = args
    env = gym.make(env_id)
    n, T = extra.shape
    out = np.empty((n, T + 1, 4))
    commands = np.zeros((n, T))
    lengths = np.full(n, T, dtype=np.int64)
    fell = np.zeros(n, dtype=bool)
    try:
        dt = float(env.unwrapped.dt)
        for i in range(n):
            _, info = env.reset(seed=int(index[i]), options={"state": states[i]})
            out[i, 0] = info["state"]
            for t in range(T):
                u = np.float32(_command(controller, out[i, t][None], extra[i, t : t + 1])[0])
                _, _, terminated, truncated, info = env.step(np.array([u]))
                commands[i, t] = float(u)
                out[i, t + 1] = info["state"]
                if terminated or truncated:
                    lengths[i], fell[i] = t + 1, bool(terminated)
                    out[i, t + 2 :] = out[i, t + 1]
                    break
    finally:
        env.close()
    return out, commands, lengths, fell, dt


def record_pybullet(
    states,
    perturbation_,
    controller: Controller | None = None,
    env_id: str = PYBULLET,
    processes: int = 1,
) -> Trajectories:
    """Record episodes on the PyBullet Upkie: from each initial state ``(n, 4)`` (ground position
    0), ``T`` steps of ``clip(controller(state) + perturbation, -3, 3)`` m/s (``perturbation``
    ``(n, T)``; open loop when ``controller`` is None), until the robot falls.

    PyBullet steps one robot at a time; ``processes > 1`` splits the episodes over worker
    processes (the controller must then be picklable). The result does not depend on it:
    episode ``i`` is reset with ``seed=i`` in whichever process runs it.
    """
    states, extra = _check_experiment(states, perturbation_, "record_pybullet")
    if processes < 1:
        raise ValueError(f"record_pybullet: processes must be >= 1, got {processes}")
    chunks = [c for c in np.array_split(np.arange(len(states)), processes) if len(c)]
    jobs = [(env_id, c, states[c], extra[c], controller) for c in chunks]
    if len(jobs) == 1:
        parts = [_record_chunk(jobs[0])]
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(len(jobs)) as pool:
            parts = pool.map(_record_chunk, jobs)
    return Trajectories(
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
        np.concatenate([p[3] for p in parts]),
        parts[0][4],
        env_id,
    )


# --- prediction ------------------------------------------------------------------------------


def windows(
    traj: Trajectories, horizon: int, stride: int = 5, skip: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Windows of ``horizon`` steps starting every ``stride`` steps from step ``skip``, inside
    each episode (``skip = 20`` leaves out the first 0.1 s, in which the PyBullet robot settles
    on its legs after a reset: a transient the model does not have).

    Returns:
        ``(states (W, horizon + 1, 4), commands (W, horizon))``.
    """
    if horizon < 1 or stride < 1 or skip < 0:
        raise ValueError(
            f"windows: need horizon >= 1, stride >= 1, skip >= 0; got {horizon}, {stride}, {skip}"
        )
    starts = np.arange(skip, traj.commands.shape[1] - horizon + 1, stride)
    episode, start = np.meshgrid(np.arange(traj.n), starts, indexing="ij")
    keep = start + horizon <= traj.lengths[:, None]
    episode, start = episode[keep], start[keep]
    steps = start[:, None] + np.arange(horizon + 1)
    return traj.states[episode[:, None], steps], traj.commands[episode[:, None], steps[:, :-1]]


def predict(model: IdentifiedModel, states0: np.ndarray, commands: np.ndarray) -> np.ndarray:
    """Open-loop predictions ``(W, H + 1, 4)`` (measured coordinates) from states ``(W, 4)``
    under commands ``(W, H)`` m/s, batched over windows."""
    shift = model.shift
    x = states0 - shift
    columns = [x[:, 0], x[:, 1], x[:, 2], x[:, 3]]
    out = np.empty((len(states0), commands.shape[1] + 1, 4))
    out[:, 0] = states0
    for k in range(commands.shape[1]):
        columns = upkie_substeps(*columns, commands[:, k], model.params)
        out[:, k + 1] = np.stack(columns, axis=1) + shift
    return out


def _as_sets(data) -> list[Trajectories]:
    sets = [data] if isinstance(data, Trajectories) else list(data)
    if not sets or not all(isinstance(s, Trajectories) for s in sets):
        raise ValueError("expected a Trajectories or a non-empty list of them")
    return sets


def _window_sets(data, horizon, stride, skip):
    out = []
    for s in _as_sets(data):
        x, u = windows(s, horizon, stride, skip)
        if len(x):
            out.append((x, u))
    return out


def _residuals(model, window_sets) -> np.ndarray:
    """Normalized errors, each set divided by the square root of its size (so that the sum of
    squares is the sum over sets of each set's mean squared error)."""
    parts = []
    for x, u in window_sets:
        r = (predict(model, x[:, 0], u)[:, 1:] - x[:, 1:]) / SCALES
        r = np.clip(np.nan_to_num(r, nan=1e3, posinf=1e3, neginf=-1e3), -1e3, 1e3)
        parts.append(r.ravel() / np.sqrt(r.size))
    return np.concatenate(parts)


def prediction_error(
    model: IdentifiedModel, data, horizon: int = 100, stride: int = 5, skip: int = 20
) -> float:
    """Mean squared normalized ``horizon``-step prediction error (each state variable divided
    by :data:`SCALES`), averaged over the recording sets in ``data`` (one
    :class:`Trajectories` or a list)."""
    window_sets = _window_sets(data, horizon, stride, skip)
    if not window_sets:
        raise ValueError(
            f"prediction_error: no window of {horizon} steps after step {skip} in the data"
        )
    return float(np.sum(_residuals(model, window_sets) ** 2) / len(window_sets))


# --- identification ---------------------------------------------------------------------------


@dataclass
class IdentificationResult:
    """What :func:`identify` found.

    Attributes:
        model, nominal: the identified and the starting :class:`IdentifiedModel`.
        names: the fitted quantities.
        values, nominal_values: ``{name: value}`` (SI units; the offset in rad).
        std: ``{name: asymptotic standard deviation}``, in the value's unit (a lower bound, see
            the module docstring).
        correlation: ``(k, k)`` correlation of the estimates.
        sensitivity: ``{name: relative rise of the cost}`` when that value alone moves by 10%
            (the offset by 0.01 rad), mean of both directions.
        cost_nominal, cost: the fitting objective (mean squared normalized error per set,
            summed over sets) at the nominal and the fitted values.
        windows: windows per set; at_bound: names whose value ends at a bound.
    """

    model: IdentifiedModel
    nominal: IdentifiedModel
    names: tuple[str, ...]
    values: dict
    nominal_values: dict
    std: dict
    correlation: np.ndarray
    sensitivity: dict
    cost_nominal: float
    cost: float
    windows: list
    nfev: int
    message: str
    at_bound: list = field(default_factory=list)

    def factors(self) -> dict:
        """``{name: fitted / nominal}`` for the parameters (the offset is absolute)."""
        return {
            k: (self.values[k] / self.nominal_values[k] if k != PITCH_OFFSET else None)
            for k in self.names
        }

    def table(self) -> str:
        """Markdown table of the fitted values."""
        lines = [
            "| quantity | nominal | fitted | factor | std (asymptotic) | cost rise at +-10% |",
            "|---|---|---|---|---|---|",
        ]
        for k in self.names:
            f = self.factors()[k]
            lines.append(
                f"| {k} | {self.nominal_values[k]:.4g} | {self.values[k]:.4g} | "
                f"{'' if f is None else f'x{f:.3g}'}{' (bound)' if k in self.at_bound else ''} | "
                f"{self.std[k]:.2g} | {self.sensitivity[k]:.1%} |"
            )
        return "\n".join(lines)


def _model_from(z, names, nominal: IdentifiedModel) -> IdentifiedModel:
    changes, offset = {}, nominal.pitch_offset
    for name, v in zip(names, z):
        if name == PITCH_OFFSET:
            offset = nominal.pitch_offset + _OFFSET_UNIT * v
        else:
            changes[name] = nominal.value(name) * float(np.exp(v))
    return IdentifiedModel(dataclasses.replace(nominal.params, **changes), float(offset))


def identify(
    data,
    names: Sequence[str] = FIT_NAMES,
    nominal: IdentifiedModel | None = None,
    horizon: int = 100,
    stride: int = 5,
    skip: int = 20,
    factor_bounds: tuple[float, float] = (0.05, 20.0),
    offset_bound: float = 0.2,
    min_windows_per_parameter: int = 20,
    tol: float = 1e-5,
    max_nfev: int = 200,
) -> IdentificationResult:
    """Least-squares fit of the model's ``names`` to recordings (module docstring).

    Args:
        data: a :class:`Trajectories` or a list of them (each set counts equally).
        names: parameters of :class:`UpkieParams` (``leg_length``, ``ground_damping``,
            ``actuator_time_constant``, ``body_mass``, ``gravity``...) and/or
            :data:`PITCH_OFFSET`.
        nominal: the starting model (default :func:`nominal_model`).
        horizon: prediction horizon in steps (100 = 0.5 s at 200 Hz, about half a fall from
            rest); ``stride``, ``skip``: see :func:`windows`.
        factor_bounds: bounds on fitted / nominal; offset_bound: on ``|offset - nominal
            offset|`` in rad.
        min_windows_per_parameter: less data than this many windows per fitted quantity raises.
        tol: ``least_squares``' ``ftol`` and ``xtol`` (a relative change of the cost or of the
            log-factors below this stops; the time constant's direction is often flat);
            max_nfev: the budget of model evaluations.

    Raises:
        ValueError: unknown or repeated names, too little data, or data with NaN (caught when
            the :class:`Trajectories` is built).
    """
    from scipy.optimize import least_squares

    names = tuple(names)
    unknown = [k for k in names if k not in _FITTABLE and k != PITCH_OFFSET]
    if unknown or not names or len(set(names)) != len(names):
        raise ValueError(
            f"identify: names must be distinct, among {_FITTABLE + (PITCH_OFFSET,)}; got {names}"
        )
    low, high = factor_bounds
    if not (0 < low < 1 < high) or not offset_bound > 0:
        raise ValueError(
            f"identify: need 0 < low < 1 < high and offset_bound > 0, got {factor_bounds}, "
            f"{offset_bound}"
        )
    nominal = nominal or nominal_model()
    window_sets = _window_sets(data, horizon, stride, skip)
    counts = [len(x) for x, _ in window_sets]
    if sum(counts) < min_windows_per_parameter * len(names):
        raise ValueError(
            f"identify: too little data: {sum(counts)} windows of {horizon} steps after step "
            f"{skip} for {len(names)} quantities (need {min_windows_per_parameter} per "
            "quantity); record longer or more episodes, or shorten the horizon"
        )
    bounds = np.array(
        [
            (-offset_bound / _OFFSET_UNIT, offset_bound / _OFFSET_UNIT)
            if k == PITCH_OFFSET
            else (np.log(low), np.log(high))
            for k in names
        ]
    ).T

    def residuals(z):
        return _residuals(_model_from(z, names, nominal), window_sets)

    z0 = np.zeros(len(names))
    r0 = residuals(z0)
    sol = least_squares(
        residuals,
        z0,
        bounds=(bounds[0], bounds[1]),
        x_scale="jac",  # the directions differ in steepness by orders of magnitude
        ftol=tol,
        xtol=tol,
        max_nfev=max_nfev,
    )
    model = _model_from(sol.x, names, nominal)
    r = sol.fun
    J = sol.jac
    dof = max(r.size - len(names), 1)
    sigma2 = float(r @ r) / dof
    cov_z = sigma2 * np.linalg.pinv(J.T @ J)
    sd_z = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_z / np.outer(sd_z, sd_z)
    values = {k: model.value(k) for k in names}
    std = {
        k: float(_OFFSET_UNIT * s if k == PITCH_OFFSET else values[k] * s)
        for k, s in zip(names, sd_z)
    }
    cost = float(r @ r)
    sensitivity = {}
    for i, k in enumerate(names):
        rises = []
        for sign in (1.0, -1.0):
            z = sol.x.copy()
            z[i] += sign * (0.01 / _OFFSET_UNIT if k == PITCH_OFFSET else np.log(1.1))
            rises.append(float(np.sum(residuals(z) ** 2)) / cost - 1.0)
        sensitivity[k] = float(np.mean(rises))
    at_bound = [k for k, v, lo, hi in zip(names, sol.x, *bounds) if min(v - lo, hi - v) < 1e-3]
    return IdentificationResult(
        model=model,
        nominal=nominal,
        names=names,
        values=values,
        nominal_values={k: nominal.value(k) for k in names},
        std=std,
        correlation=corr,
        sensitivity=sensitivity,
        cost_nominal=float(r0 @ r0),
        cost=cost,
        windows=counts,
        nfev=int(sol.nfev),
        message=str(sol.message),
        at_bound=at_bound,
    )


# --- fall times and the deployed controller ----------------------------------------------------


def fall_times(traj: Trajectories) -> np.ndarray:
    """``(n,)`` time in s at which each episode fell (``|pitch| > 1`` rad), ``inf`` if it did not
    within its recording."""
    return np.where(traj.fell, traj.lengths * traj.dt, np.inf)


def fall_time_gap(model: Trajectories, robot: Trajectories) -> dict:
    """Fall times of the same experiments on a model and on the robot: ``mean_abs_s`` the mean
    of ``|t_model - t_robot|`` over the episodes (an episode that does not fall counts at its
    recorded duration), ``per_episode_s`` both times (lists, s)."""
    if model.n != robot.n:
        raise ValueError(f"fall_time_gap: {model.n} model episodes against {robot.n} on the robot")
    horizon_model = model.commands.shape[1] * model.dt
    horizon_robot = robot.commands.shape[1] * robot.dt
    t_model = np.minimum(fall_times(model), horizon_model)
    t_robot = np.minimum(fall_times(robot), horizon_robot)
    return {
        "mean_abs_s": float(np.mean(np.abs(t_model - t_robot))),
        "model_s": t_model.tolist(),
        "robot_s": t_robot.tolist(),
        "not_fallen_model": int((~model.fell).sum()),
        "not_fallen_robot": int((~robot.fell).sum()),
    }


class OffsetController:
    """A controller designed on an :class:`IdentifiedModel`, deployed on measured states:
    ``controller(obs - [pitch_offset, 0, 0, 0])`` (``(B, 4) -> (B, 1)`` m/s). Picklable when
    ``controller`` is (for worker processes)."""

    def __init__(self, controller: Controller, pitch_offset: float = 0.0):
        if not callable(controller) or not np.isfinite(pitch_offset):
            raise ValueError(
                f"OffsetController: need a callable and a finite offset, got {controller!r}, "
                f"{pitch_offset!r}"
            )
        self.controller = controller
        self.pitch_offset = float(pitch_offset)

    def __call__(self, obs) -> np.ndarray:
        obs = np.asarray(obs, dtype=float)
        return self.controller(obs - np.array([self.pitch_offset, 0.0, 0.0, 0.0]))
