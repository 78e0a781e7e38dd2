"""The SmithPredictor's disturbance observer (control/smith_predictor.py,
Section 4.3): a wrong mass and a constant horizontal acceleration
estimated, nothing changed when its time constants are 0, and its
estimate held through a measurement gap (and against a transient
mismatch) and while the reference moves."""

import numpy as np
import pytest

from helpers.smith_predictor import (
    DELAY,
    GAINS,
    H,
    HOVER,
    MASS,
    OBSERVER,
    PERIOD,
    RATE,
    TAU,
    TICKS,
    X0,
    _commands,
    _eq2_stabilised,
    _initial,
    _plant_rk4,
    _predictor,
)
from quadbat_drake.control.smith_predictor import (
    MAX_INTEGRATED_MISMATCH,
    MAX_MEASUREMENT_AGE,
    SETTLE_TIME,
    SUBSTEPS,
    SmithPredictor,
    SmithState,
)
from quadbat_drake.signals import QUADROTOR_VELOCITY, Disturbance


NO_OBSERVER = (0.0, 0.0, 0.0)


def _observe(predictor, derivatives, commands, ticks):
    """_fly over `ticks` link ticks against the plant `derivatives`
    (_plant_rk4): the disturbance estimate (Disturbance layout) and
    predicted(t_k) - plant(t_k + delay) at each tick k = 0..ticks."""
    plant = _plant_rk4(derivatives, commands,
                       steps=SUBSTEPS * (ticks + 2))
    state = _initial(predictor)
    ahead = round(predictor.delay / H)
    disturbances, errors = [], []
    for k in range(ticks + 1):
        state = predictor.step(state, k * PERIOD, plant[SUBSTEPS * k],
                               HOVER if k == 0 else commands[k - 1])
        disturbances.append(state.disturbance)
        errors.append(state.predicted - plant[SUBSTEPS * k + ahead])
    return np.array(disturbances), np.array(errors)


def _with_acceleration(ax, ay, *, mass=MASS):
    """_eq2_stabilised (of `mass`) plus a constant horizontal acceleration
    (m/s^2)."""
    def derivatives(x, u):
        dx = _eq2_stabilised(x, u, mass=mass)
        dx[QUADROTOR_VELOCITY] += [ax, ay, 0.0]
        return dx
    return derivatives


def test_observer_estimates_a_wrong_mass_as_thrust_error():
    """The plant is 10 % heavier than the predictor's model (the random
    commands of _commands, thrust +-1 N and set-points +-0.15 rad about
    hover): its specific thrust is m_model / m_world times the model's, so
    the thrust_error estimate converges to m_model / m_world - 1 = -1/11
    = -0.0909 with the shipped time constant along the thrust (0.3 s):
    within 3 % after three time constants (measured 1.8 %), within 1e-4
    after 2 s (measured 8e-6: the commands' ripple); the horizontal
    estimates stay below 3e-3 m/s^2 throughout (measured 7.5e-4, in the
    transient) against the plant's 0.9 m/s^2 shortfall. The prediction
    then carries no steady velocity error (measured 1e-5 m/s over the
    last 10 ticks), where without the observer the lag of the
    proportional feedback leaves one over 0.05 m/s (about the shortfall
    times DELAY + PERIOD (1 - b) / b)."""
    ticks = 100  # 2 s
    commands = _commands(3, ticks + 4)
    heavier = 1.1 * MASS

    def plant(x, u):
        return _eq2_stabilised(x, u, mass=heavier)
    expected = MASS / heavier - 1.0
    assert expected == pytest.approx(-0.0909, abs=1e-4)
    tau = OBSERVER[2]
    d, errors = _observe(_predictor(disturbance=OBSERVER), plant, commands,
                         ticks)
    estimate = Disturbance(d.T)
    three_tau = round(3 * tau / PERIOD)
    assert estimate.thrust_error[three_tau] == pytest.approx(expected,
                                                             rel=0.03)
    assert estimate.thrust_error[-1] == pytest.approx(expected, abs=1e-4)
    assert np.abs(d[:, :2]).max() < 3e-3
    _, open_loop = _observe(_predictor(disturbance=NO_OBSERVER), plant,
                            commands, ticks)
    velocity = np.abs(errors[-10:, QUADROTOR_VELOCITY]).max()
    without = np.abs(open_loop[-10:, QUADROTOR_VELOCITY]).max()
    print(f"\nthrust_error {estimate.thrust_error[three_tau]:.5f} at 3 tau,"
          f" {estimate.thrust_error[-1]:.6f} at 2 s; velocity error "
          f"{velocity:.1e} m/s, without the observer {without:.3f} m/s")
    assert velocity < 1e-3
    assert without > 0.05


def test_observer_estimates_a_constant_horizontal_acceleration():
    """The plant has a constant horizontal acceleration (0.2, -0.15)
    m/s^2 (wind) the model lacks, under random commands. With the shipped
    1 s time constants in x and y the estimate follows the slow pole of
    s^2 + c s + c / tau (c = blend / PERIOD = 19.7 /s: 1.05 /s, about
    1 / tau): after one time constant about 1 - 1/e = 63 % of the truth
    (measured 65 %; band 55 to 72 %), after five within 1.5 % (measured
    0.5 %), while thrust_error stays below 3e-3 (the random tilts put a
    little of the wind along the thrust)."""
    ax, ay = 0.2, -0.15
    tau = OBSERVER[0]
    assert OBSERVER[1] == tau
    ticks = round(5 * tau / PERIOD)  # 5 s
    d, _ = _observe(_predictor(disturbance=OBSERVER),
                    _with_acceleration(ax, ay), _commands(5, ticks + 4),
                    ticks)
    one_tau = round(tau / PERIOD)
    share = d[one_tau, :2] / [ax, ay]
    print(f"\nafter one time constant {share}, after five "
          f"{d[-1, :2] / [ax, ay]}")
    assert np.all((0.55 < share) & (share < 0.72))
    np.testing.assert_allclose(d[-1, :2], [ax, ay], rtol=0.015)
    assert np.abs(Disturbance(d.T).thrust_error).max() < 3e-3


def test_observer_off_changes_nothing():
    """With every time constant 0 (the constructor's default) the
    disturbance stays exactly zero against a plant with a wrong mass and
    wind, and every tick's state (prediction, model, history, mismatch)
    is bit for bit that of the default predictor: the predictor of before
    the observer, which the tests above pin down. One time constant 0
    switches its axis alone off: (0, 0, 0.3) leaves ax and ay exactly 0
    and still moves thrust_error; and a running observer does change the
    prediction (so the comparison can fail)."""
    commands = _commands(6)
    trajectory = _plant_rk4(_with_acceleration(0.2, -0.15, mass=1.1 * MASS),
                            commands)

    def run(predictor):
        states = [_initial(predictor)]
        for k in range(TICKS + 1):
            states.append(predictor.step(
                states[-1], k * PERIOD, trajectory[SUBSTEPS * k],
                HOVER if k == 0 else commands[k - 1]))
        return states
    default = run(_predictor())
    off = run(_predictor(disturbance=NO_OBSERVER))
    for a, b in zip(default, off):
        assert a.time == b.time
        np.testing.assert_array_equal(a.disturbance, np.zeros(3))
        np.testing.assert_array_equal(b.disturbance, np.zeros(3))
        np.testing.assert_array_equal(a.predicted, b.predicted)
        np.testing.assert_array_equal(a.nominal, b.nominal)
        np.testing.assert_array_equal(a.mismatch, b.mismatch)
        assert len(a.history) == len(b.history)
        for (ta, xa), (tb, xb) in zip(a.history, b.history):
            assert ta == tb
            np.testing.assert_array_equal(xa, xb)
    thrust_only = run(_predictor(disturbance=(0.0, 0.0, OBSERVER[2])))
    assert all(not s.disturbance[:2].any() for s in thrust_only)
    assert thrust_only[-1].disturbance[2] < -0.05
    on = run(_predictor(disturbance=OBSERVER))
    assert np.abs(on[-1].predicted - off[-1].predicted).max() > 1e-3


def test_observer_holds_through_a_measurement_gap():
    """While the measurement is older than MAX_MEASUREMENT_AGE (a mocap
    blackout: the estimate is dead-reckoned) and for SETTLE_TIME after it
    is fresh again, the disturbance estimate holds; with fresh
    measurements it integrates. A mismatch larger than
    MAX_INTEGRATED_MISMATCH (a transient) is not integrated either."""
    predictor = _predictor(disturbance=OBSERVER)
    state = predictor.step(SmithState(-1.0, X0, (), np.zeros(12),
                                      np.zeros(3)), 0.0, X0, HOVER, 0.0)
    rising = X0.copy()
    rising[8] = 0.05  # m/s up: the model's thrust is too weak
    t = 0.0
    for _ in range(5):
        t += PERIOD
        state = predictor.step(state, t, rising, HOVER, t)
    assert Disturbance(state.disturbance).thrust_error > 0
    gap_start, held = t, None
    for _ in range(8):  # blind: the last frame at gap_start
        t += PERIOD
        state = predictor.step(state, t, rising, HOVER, gap_start)
        if t - gap_start <= MAX_MEASUREMENT_AGE:
            continue  # a frame or two late: still fresh
        if held is None:
            held = state.disturbance.copy()
        np.testing.assert_array_equal(state.disturbance, held)
    assert held is not None
    resumed = t
    while t - resumed < SETTLE_TIME - 1e-9:
        np.testing.assert_array_equal(state.disturbance, held)
        t += PERIOD
        state = predictor.step(state, t, rising, HOVER, t)
    t += PERIOD
    state = predictor.step(state, t, rising, HOVER, t)
    assert not np.array_equal(state.disturbance, held)
    jump = X0.copy()
    jump[8] = 2 * MAX_INTEGRATED_MISMATCH + 1.0  # far beyond any bias
    before = state.disturbance.copy()
    state = predictor.step(state, t + PERIOD, jump, HOVER, t + PERIOD)
    np.testing.assert_array_equal(state.disturbance, before)


def test_observer_holds_while_the_reference_moves():
    """Held on x and y (hold_while_maneuvering), the estimate of a wind
    stops where it is while `maneuvering` (the planner's reference moves:
    ticks 50 to 99 here) and goes on converging once the reference is at
    rest again; not held, maneuvering changes nothing."""
    ax, ay = 0.2, -0.15
    ticks = 3 * TICKS
    commands = _commands(7, ticks + 4)
    plant = _plant_rk4(_with_acceleration(ax, ay), commands,
                       steps=SUBSTEPS * (ticks + 2))
    estimates = {}
    for hold in (True, False):
        predictor = SmithPredictor(
            GAINS, mass=MASS, delay=DELAY, filter_time_constant=TAU,
            rate=RATE, initial_state=X0, disturbance_time_constant=OBSERVER,
            hold_while_maneuvering=(hold, hold, False))
        state, history = _initial(predictor), []
        for k in range(ticks + 1):
            state = predictor.step(
                state, k * PERIOD, plant[SUBSTEPS * k],
                HOVER if k == 0 else commands[k - 1],
                maneuvering=TICKS <= k < 2 * TICKS)
            history.append(state.disturbance)
        estimates[hold] = np.array(history)
    held = estimates[True]
    assert np.abs(held[TICKS - 1, :2]).min() > 0.05
    np.testing.assert_array_equal(held[TICKS:2 * TICKS, :2],
                                  np.tile(held[TICKS - 1, :2], (TICKS, 1)))
    assert (np.abs(held[-1, :2] - [ax, ay]).max()
            < 0.5 * np.abs(held[TICKS - 1, :2] - [ax, ay]).max())
    free = estimates[False]
    assert np.abs(free[2 * TICKS - 1] - free[TICKS - 1]).max() > 0.01
