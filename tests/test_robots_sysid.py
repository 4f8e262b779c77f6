"""System identification of the Upkie-like model (course_lib/robots/sysid.py).

The numpy tests fit data that the model itself generated with known parameters: noise-free, the
fit must give them back to 1e-6 (measured: 2e-10 relative); with measurement noise on every
recorded state, within the stated tolerances. The windows, the fall-time gap and the bound flag
are checked on hand-made episodes against answers worked out by hand. The PyBullet tests record
a few episodes on the robot (one fixture for the module) and check what the benchmark reports at
a larger scale: the fit lowers the prediction error on held-out episodes and the fall-time gap.
"""

import dataclasses

import numpy as np
import pytest

from course_lib.robots import sysid


def _true_model():
    nominal = sysid.nominal_model()
    params = dataclasses.replace(
        nominal.params,
        leg_length=0.8 * nominal.params.leg_length,
        ground_damping=60.0,
        actuator_time_constant=2.0 * nominal.value("actuator_time_constant"),
    )
    return sysid.IdentifiedModel(params, pitch_offset=0.02)


def _falls(model, n, seed, steps=400, pitch=0.1, pitch_rate=0.3):
    """Open-loop experiments: ``(states (n, 4), commands (n, steps))``, random command levels."""
    rng = np.random.default_rng(seed)
    states = np.zeros((n, 4))
    states[:, 0] = rng.uniform(-pitch, pitch, n)
    states[:, 2] = rng.uniform(-pitch_rate, pitch_rate, n)
    commands = sysid.perturbation(n, steps, rng, step_amplitude=0.6, hold=20, chirp_amplitude=0.0)
    return states, commands


def _balancer(obs):
    """A stabilizing feedback of the Upkie-like model (m/s), to record closed-loop episodes."""
    return np.clip(obs @ np.array([9.5, 0.85, 1.1, 1.76])[:, None], -3.0, 3.0)


def test_recovers_known_parameters_from_noise_free_model_data():
    true = _true_model()
    falls = sysid.simulate(true, *_falls(true, 8, seed=0))
    rng = np.random.default_rng(1)
    starts = np.zeros((2, 4))
    starts[:, 0] = rng.uniform(-0.1, 0.1, 2)
    balanced = sysid.simulate(true, starts, sysid.perturbation(2, 300, rng), _balancer)
    assert falls.fell.all() and not balanced.fell.any()  # both kinds of data, as on the robot

    result = sysid.identify([falls, balanced])
    assert result.cost_nominal > 0.1  # the nominal model is far off: there is something to fit
    for name in ("leg_length", "ground_damping", "actuator_time_constant"):
        assert result.values[name] == pytest.approx(true.value(name), rel=1e-6), name
    assert result.values[sysid.PITCH_OFFSET] == pytest.approx(0.02, abs=1e-7)
    assert result.cost < 1e-12
    assert not result.at_bound


def test_recovers_known_parameters_within_tolerance_under_measurement_noise():
    """Noise of 2 mrad, 1 mm, 0.02 rad/s and 0.01 m/s on every recorded state. Tolerances:
    leg length 2%, damping and time constant 5%, offset 1 mrad (measured: 0.58%, 0.83%, 0.91%,
    0.10 mrad). The noise on each window's initial state biases the output-error fit, which the
    asymptotic std does not see (for the leg it is 0.025%, 23 times below the error: a lower
    bound, as the module docstring says)."""
    true = _true_model()
    clean = sysid.simulate(true, *_falls(true, 10, seed=0))
    noise = np.array([0.002, 0.001, 0.02, 0.01])
    rng = np.random.default_rng(2)
    noisy = sysid.Trajectories(
        clean.states + noise * rng.standard_normal(clean.states.shape),
        clean.commands,
        clean.lengths,
        clean.fell,
        clean.dt,
        "noisy model",
    )
    result = sysid.identify(noisy)
    assert result.values["leg_length"] == pytest.approx(true.value("leg_length"), rel=0.02)
    assert result.values["ground_damping"] == pytest.approx(60.0, rel=0.05)
    tau = true.value("actuator_time_constant")
    assert result.values["actuator_time_constant"] == pytest.approx(tau, rel=0.05)
    assert result.values[sysid.PITCH_OFFSET] == pytest.approx(0.02, abs=0.001)
    # and the nominal model is outside those tolerances: the test could fail
    assert abs(sysid.nominal_model().value("leg_length") / true.value("leg_length") - 1) > 0.2


def test_simulate_is_batched_and_records_falls():
    """Episodes run side by side end where they fall, and equal one-at-a-time runs."""
    true = _true_model()
    states, commands = _falls(true, 5, seed=3)
    together = sysid.simulate(true, states, commands)
    for i in range(5):
        alone = sysid.simulate(true, states[i : i + 1], commands[i : i + 1])
        assert alone.lengths[0] == together.lengths[i]
        np.testing.assert_allclose(alone.states[0], together.states[i], rtol=0, atol=1e-12)
    t = sysid.fall_times(together)
    assert together.fell.all() and np.all(
        np.abs(together.states[np.arange(5), together.lengths, 0]) > 1.0
    )
    np.testing.assert_allclose(t, together.lengths * together.dt)
    slower = sysid.simulate(sysid.nominal_model(), states, commands)
    assert sysid.fall_time_gap(slower, together)["mean_abs_s"] > 0.01


def _hand_made(lengths, fell, steps=10, dt=0.01):
    """Episodes whose state at step t is ``[t, episode, 0, 0]`` (to read windows off)."""
    n = len(lengths)
    states = np.zeros((n, steps + 1, 4))
    states[:, :, 0] = np.arange(steps + 1)
    states[:, :, 1] = np.arange(n)[:, None]
    return sysid.Trajectories(states, np.ones((n, steps)), lengths, fell, dt)


def test_fall_time_gap_counts_an_episode_that_did_not_fall_at_the_recording_length():
    """By hand: fall times 0.03 s and 0.08 s against 0.05 s and none (recorded 0.10 s)."""
    model = _hand_made([3, 8], [True, True])
    robot = _hand_made([5, 10], [True, False])
    np.testing.assert_allclose(sysid.fall_times(robot), [0.05, np.inf])
    gap = sysid.fall_time_gap(model, robot)
    assert gap["mean_abs_s"] == pytest.approx((0.02 + 0.02) / 2)
    assert gap["not_fallen_robot"] == 1 and gap["not_fallen_model"] == 0
    with pytest.raises(ValueError, match="1 model episodes against 2"):
        sysid.fall_time_gap(model.subset(slice(0, 1)), robot)


def test_windows_stay_inside_each_episode():
    """Episodes of 9 and 4 steps, horizon 3, stride 2: starts 0, 2, 4, 6 in the first (the last
    window ends on the last recorded step, 6 + 3 = 9), only 0 in the second (2 + 3 > 4); from
    step 2 on (skip), none in the second."""
    traj = _hand_made([9, 4], [True, True])
    x, u = sysid.windows(traj, horizon=3, stride=2)
    assert x.shape == (5, 4, 4) and u.shape == (5, 3)
    np.testing.assert_array_equal(x[:, 0, :2], [[0, 0], [2, 0], [4, 0], [6, 0], [0, 1]])
    np.testing.assert_array_equal(x[:, :, 0] - x[:, :1, 0], np.tile(np.arange(4), (5, 1)))
    x, _ = sysid.windows(traj, horizon=3, stride=2, skip=2)
    np.testing.assert_array_equal(x[:, 0, :2], [[2, 0], [4, 0], [6, 0]])


def test_a_fit_stopped_by_its_bound_says_so():
    """The true leg is x 0.8 of the nominal; with bounds x [0.9, 1.1] the fit ends at x 0.9 and
    reports it, and with the default bounds it does not."""
    true = _true_model()
    data = sysid.simulate(true, *_falls(true, 4, seed=0))
    tight = sysid.identify(data, names=("leg_length",), factor_bounds=(0.9, 1.1))
    assert tight.at_bound == ["leg_length"]
    assert tight.factors()["leg_length"] == pytest.approx(0.9, rel=1e-3)
    free = sysid.identify(data, names=("leg_length", sysid.PITCH_OFFSET))
    assert free.at_bound == []


def test_offset_controller_regulates_to_the_offset():
    seen = []

    def controller(obs):
        seen.append(obs.copy())
        return np.zeros((len(obs), 1))

    sysid.OffsetController(controller, 0.03)(np.array([[0.05, 0.1, 0.2, 0.3]]))
    np.testing.assert_allclose(seen[0], [[0.02, 0.1, 0.2, 0.3]])
    with pytest.raises(ValueError, match="finite offset"):
        sysid.OffsetController(controller, float("nan"))


# --- bad input ---------------------------------------------------------------------------------


def test_nan_in_trajectories_raises_one_clear_error():
    good = sysid.simulate(_true_model(), *_falls(_true_model(), 2, seed=0, steps=50))
    states = good.states.copy()
    states[1, 3, 2] = np.nan
    with pytest.raises(ValueError, match=r"non-finite rows .*episode 1, step 3"):
        sysid.Trajectories(states, good.commands, good.lengths, good.fell, good.dt)
    commands = good.commands.copy()
    commands[0, 0] = np.inf
    with pytest.raises(ValueError, match="commands hold 1 non-finite"):
        sysid.Trajectories(good.states, commands, good.lengths, good.fell, good.dt)
    with pytest.raises(ValueError, match="must be finite"):
        sysid.simulate(_true_model(), np.full((1, 4), np.nan), np.zeros((1, 10)))


def test_too_little_data_raises():
    data = sysid.simulate(_true_model(), *_falls(_true_model(), 1, seed=0, steps=150))
    with pytest.raises(ValueError, match="too little data"):
        sysid.identify(data)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"names": ("leg_length", "wings")}, "names must be distinct"),
        ({"names": ("leg_length", "leg_length")}, "names must be distinct"),
        ({"factor_bounds": (2.0, 3.0)}, "0 < low < 1 < high"),
        ({"horizon": 0}, "horizon >= 1"),
    ],
)
def test_bad_identify_arguments_raise(kwargs, match):
    data = sysid.simulate(_true_model(), *_falls(_true_model(), 4, seed=0))
    with pytest.raises(ValueError, match=match):
        sysid.identify(data, **kwargs)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"shape \(n, T \+ 1, 4\)"):
        sysid.Trajectories(np.zeros((2, 5, 3)), np.zeros((2, 4)), [4, 4], [False, False], 0.005)
    with pytest.raises(ValueError, match="commands must have shape"):
        sysid.Trajectories(np.zeros((2, 5, 4)), np.zeros((2, 5)), [4, 4], [False, False], 0.005)
    with pytest.raises(ValueError, match="lengths must be in"):
        sysid.Trajectories(np.zeros((1, 5, 4)), np.zeros((1, 4)), [9], [False], 0.005)
    with pytest.raises(ValueError, match="perturbation must have shape"):
        sysid.simulate(_true_model(), np.zeros((2, 4)), np.zeros((3, 10)))
    with pytest.raises(ValueError, match="control periods differ"):
        a = sysid.Trajectories(np.zeros((1, 3, 4)), np.zeros((1, 2)), [2], [False], 0.005)
        b = sysid.Trajectories(np.zeros((1, 3, 4)), np.zeros((1, 2)), [2], [False], 0.01)
        sysid.concatenate([a, b])


def test_perturbation_is_seeded_and_bounded():
    a = sysid.perturbation(3, 200, 7)
    b = sysid.perturbation(3, 200, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (3, 200) and np.abs(a).max() <= 0.4 + 0.2
    assert not np.allclose(a[0], a[1])  # each episode its own draw
    with pytest.raises(ValueError, match="hold >= 1"):
        sysid.perturbation(3, 200, 7, hold=0)


# --- on the PyBullet Upkie ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def pybullet_data():
    """Open-loop falls on the PyBullet Upkie from near upright (as the benchmark's): 12 to fit, 6
    held out (another seed); 6 fall tests from rest under zero command (about 4500 PyBullet
    steps in all)."""
    import course_lib  # noqa: F401

    record = sysid.record_pybullet
    train = record(*_falls(None, 12, seed=20, pitch=0.05, pitch_rate=0.1))
    held = record(*_falls(None, 6, seed=21, pitch=0.05, pitch_rate=0.1))
    starts = np.zeros((6, 4))
    starts[:, 0] = [-0.12, -0.06, -0.02, 0.04, 0.08, 0.14]
    tests = record(starts, np.zeros((6, 400)))
    return train, held, starts, tests, sysid.identify(train)


@pytest.mark.slow
def test_fit_lowers_the_held_out_prediction_error_on_pybullet(pybullet_data):
    train, held, _, _, result = pybullet_data
    assert train.source == sysid.PYBULLET and train.fell.all()
    before = sysid.prediction_error(result.nominal, held)
    after = sysid.prediction_error(result.model, held)
    assert after < 0.8 * before, (before, after)  # measured: 6.20 -> 3.68
    assert result.cost < result.cost_nominal


@pytest.mark.slow
def test_fit_shrinks_the_fall_time_gap_on_pybullet(pybullet_data):
    _, _, starts, tests, result = pybullet_data
    commands = np.zeros((len(starts), 400))
    before = sysid.fall_time_gap(sysid.simulate(result.nominal, starts, commands), tests)
    after = sysid.fall_time_gap(sysid.simulate(result.model, starts, commands), tests)
    assert tests.fell.all()
    # measured: 0.134 s -> 0.025 s (the nominal model falls 0.13-0.3 s late from small leans)
    assert after["mean_abs_s"] < 0.5 * before["mean_abs_s"], (before, after)
