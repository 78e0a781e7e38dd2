"""RestitutionEstimator: the COR of a bat from the tracked ball and the
estimated racket motion.

The synthetic bat is flown by BallPlant itself (its witness impact on a
racket tilted 0.3 rad, translating at (0.2, 0.1, 1.0) m/s and rotating),
so the truth is the plant's impact record. Its ball estimates imitate the
ball tracker's around a bat: the descending ball, then its trajectory
coasting through the racket for max_missed_frames, nothing while the
batted ball is re-acquired, then the rising ball with a velocity
uncertainty that shrinks as it is tracked; every estimate carries seeded
Gaussian noise of the standard deviations it reports. The quadrotor
estimates are the true state with seeded noise of the state estimator's
size. The last test replays a full simulated run's logs."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.estimators.impact_reconstruction import (
    BallSample,
    closest_approach_time,
    smoothed_quadrotor_state,
)
from quadbat_drake.estimators.restitution_estimator import (
    RestitutionEstimator,
    RestitutionState,
)
from quadbat_drake.plants.ball_model import flight_step
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.racket import Racket
from quadbat_drake.scenario import (
    BallParams,
    MocapParams,
    RacketParams,
    RestitutionEstimatorParams,
    Scenario,
    believed,
    load_scenario,
)
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    ESTIMATE_STATE,
    ESTIMATE_STD,
    QUADROTOR_VELOCITY,
    BallEstimate,
    Impact,
    QuadrotorState,
    RestitutionEstimate,
    size,
)

# Thrown at t = 0 (no hold before the release): the bat is flown from
# the first frame.
BALL = BallParams(release_time=0.0)
MOCAP = MocapParams()
DT = 1.0 / MOCAP.rate  # s, one frame
# The racket's COR is uniform, so the truth is 0.7 wherever it is hit.
UNIFORM = RacketParams(restitution=0.7, rim_restitution=0.7)
T_BAT = 0.4013  # s, the bat (between frames)
DURATION = 0.8  # s, frames k DT from 0
V_IN = np.array([0.5, -0.3, -4.0])  # m/s, the ball arriving
CONTACT = np.array([0.015, -0.01, 0.0])  # m, racket frame, 1.8 cm off
# The quadrotor at the bat: rolled 0.3 rad, translating and rotating at
# constant rates.
Q_BAT = np.array([0.1, -0.2, 0.5, 0.3, -0.05, 0.2,
                  0.2, 0.1, 1.0, 0.5, -0.3, 0.2])
# The tracker's behaviour around a bat (ball_tracker.py): the lost
# trajectory coasts for max_missed_frames frames, the batted ball is
# confirmed after confirm_samples frames; the velocity std then falls to
# the process-noise floor (as in the paper_experiment runs).
COAST = 0.025  # s
REACQUIRE = 0.06  # s
POSITION_STD = 0.0005  # m
VELOCITY_STD_FLOOR = 0.003  # m/s
VELOCITY_STD_CONFIRMED = 0.01  # m/s, when the ball is confirmed
DRAG_STD = 0.02
# The state estimator's noise: position (m), attitude (rad), velocity
# (m/s), Euler rates (rad/s), per axis.
QUADROTOR_NOISE = np.repeat([0.0003, 0.002, 0.03, 0.4], 3)
PRIOR = [0.0, 0.7, 0.1, -1.0, 0.0, 0.7, 0.1]  # RestitutionEstimate


def _estimator(racket=UNIFORM, **params):
    return RestitutionEstimator(racket, BALL, MOCAP,
                                RestitutionEstimatorParams(**params))


def _quadrotor_at(t):
    """The true quadrotor state at t: Q_BAT moved at its constant rates."""
    q = Q_BAT.copy()
    q[:6] += (t - T_BAT) * Q_BAT[6:]
    return q


def _fly(p, v, duration):
    """Eq. 31 flight of `duration` s (either sign), 5 ms RK4 steps."""
    steps = max(1, int(np.ceil(abs(duration) / 0.005)))
    for _ in range(steps):
        p, v = flight_step(p, v, duration / steps, BALL)
    return p, v


@pytest.fixture(scope="module")
def bat():
    """The bat flown by BallPlant on the moving racket: (true ball states
    at the frames (N, 6), impact record). The ball is started on the
    flight that touches the racket at CONTACT at T_BAT."""
    racket = Racket(UNIFORM)
    centre, R = racket.frame(Q_BAT)
    at_bat = centre + R @ CONTACT + BALL.radius * R[:, 2]
    start = _fly(at_bat, V_IN, -T_BAT)
    motion = PiecewisePolynomial.FirstOrderHold(
        [0.0, DURATION], np.column_stack([_quadrotor_at(0.0),
                                          _quadrotor_at(DURATION)]))
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("racket_motion", TrajectorySource(motion))
    # Drake's Simulator asks for the active witnesses again only after an
    # event, and this diagram has none: the plant's gate (5 max_step of
    # flight) must take in the whole approach from t = 0, as Drake's
    # default 0.1 s does (the integrator's own steps are 1 ms).
    plant = builder.AddNamedSystem("ball", BallPlant(BALL, UNIFORM))
    builder.Connect(source.get_output_port(),
                    plant.GetInputPort("quadrotor_state"))
    logger = LogVectorOutput(plant.GetOutputPort("state"), builder, DT)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context),
                            *start)
    context.SetAccuracy(1e-8)
    simulator.get_mutable_integrator().set_maximum_step_size(0.001)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(DURATION + 0.5 * DT)
    impact = Impact(plant.impact_port.Eval(
        plant.GetMyContextFromRoot(context)).copy())
    states = logger.FindLog(context).data().T.copy()
    return states, impact


def _frames(states, impact, seed, ball_faults=(), quadrotor_faults=()):
    """(times, ball estimates, quadrotor estimates) as the tracker and the
    state estimator would give them; the frames in ball_faults and
    quadrotor_faults are NaN."""
    rng = np.random.default_rng(seed)
    times = np.arange(len(states)) * DT
    last = np.nonzero(times < impact.time)[0][-1]
    estimates = np.zeros((len(times), size(BallEstimate)))
    for k, t in enumerate(times):
        since = t - impact.time
        if since < 0:
            truth, velocity_std = states[k], VELOCITY_STD_FLOOR
        elif since < COAST:  # the lost trajectory coasting on
            truth = np.concatenate(_fly(states[last, BALL_POSITION],
                                        states[last, BALL_VELOCITY],
                                        t - times[last]))
            velocity_std = VELOCITY_STD_FLOOR
        elif since < REACQUIRE:
            continue  # no confirmed trajectory: invalid
        else:
            truth = states[k]
            velocity_std = max(VELOCITY_STD_FLOOR, VELOCITY_STD_CONFIRMED
                               * (REACQUIRE / since)**3)
        std = np.repeat([POSITION_STD, velocity_std], 3)
        e = BallEstimate(estimates[k])
        e.valid = 1.0
        e[ESTIMATE_STATE] = truth + rng.normal(0.0, std)
        e[ESTIMATE_STD] = std
        e.drag_coefficient = BALL.drag_coefficient + rng.normal(0, DRAG_STD)
        e.drag_coefficient_std = DRAG_STD
    quadrotor = np.array([_quadrotor_at(t) for t in times])
    quadrotor += rng.normal(0.0, QUADROTOR_NOISE, quadrotor.shape)
    estimates[list(ball_faults)] = np.nan
    quadrotor[list(quadrotor_faults)] = np.nan
    return times, estimates, quadrotor


def _replay(estimator, times, estimates, quadrotor):
    """The RestitutionState after stepping through the frames, and the
    output after each."""
    state = RestitutionState()
    outputs = []
    for t, b, q in zip(times, estimates, quadrotor):
        state = estimator.step(state, t, b, q)
        outputs.append(estimator.output(state))
    return state, np.array(outputs)


def _sample(t, position, velocity, velocity_std=0.003):
    return BallSample(t, np.asarray(position, float),
                      np.asarray(velocity, float),
                      np.full(3, velocity_std), BALL.drag_coefficient, 0.0)


# Structure ---------------------------------------------------------------


def test_structure():
    """Ports by name and size, one abstract state, and the output layout
    (the prior before any bat: the model's COR, prior_std, time -1)."""
    estimator = _estimator(RacketParams())
    assert estimator.num_input_ports() == 2
    assert estimator.GetInputPort("ball_estimate").size() \
        == size(BallEstimate)
    assert estimator.GetInputPort("quadrotor_state").size() \
        == size(QuadrotorState)
    assert estimator.num_output_ports() == 1
    assert estimator.GetOutputPort("restitution").size() \
        == size(RestitutionEstimate) == 7
    context = estimator.CreateDefaultContext()
    assert context.num_abstract_states() == 1
    assert context.num_discrete_state_groups() == 0
    assert context.num_continuous_states() == 0
    np.testing.assert_allclose(
        estimator.restitution_port.Eval(context), PRIOR, rtol=0, atol=1e-15)


def test_the_diagram_estimator_takes_the_scenario_section():
    """The batting diagram's COR estimator is built from the scenario's
    restitution_estimator section: a prior_std set in the YAML is the
    standard deviation it gives before the first bat."""
    from quadbat_drake.diagram import make_batting_diagram, subsystem
    scenario = load_scenario(overrides=(
        "restitution_estimator.prior_std=0.2",))
    diagram = make_batting_diagram(scenario)
    estimator = subsystem(diagram, "ground_station::restitution_estimator")
    context = estimator.GetMyContextFromRoot(diagram.CreateDefaultContext())
    cor = believed(scenario).racket.restitution
    np.testing.assert_allclose(estimator.restitution_port.Eval(context),
                               [0.0, cor, 0.2, -1.0, 0.0, cor, 0.2],
                               rtol=0, atol=1e-15)


# The pieces --------------------------------------------------------------


def test_closest_approach_recovers_the_impact_time():
    """Two Eq. 31 flights through one point at t_i = 0.5 s with a 7 m/s
    velocity jump, sampled 40 ms before and 150 ms after: the closest
    approach is at t_i, where both pass through the point (the drag-free
    closed form alone is off by the drag: checked to be refined)."""
    t_i, point = 0.5, np.array([0.2, -0.1, 0.7])
    v_in, v_out = np.array([1.0, 2.0, -5.0]), np.array([0.8, 1.5, 2.5])
    before = _fly(point, v_in, -0.04)
    after = _fly(point, v_out, 0.15)
    incoming = _sample(t_i - 0.04, *before)
    outgoing = _sample(t_i + 0.15, *after)
    t, (p_in, w_in), (p_out, w_out) = closest_approach_time(
        incoming, outgoing, BALL)
    assert t == pytest.approx(t_i, abs=1e-9)
    np.testing.assert_allclose(p_in, point, atol=1e-9)
    np.testing.assert_allclose(p_out, point, atol=1e-9)
    np.testing.assert_allclose(w_in, v_in, atol=1e-9)
    np.testing.assert_allclose(w_out, v_out, atol=1e-9)
    # The same flight, or one parallel to it, has no impact.
    later = _sample(t_i + 0.15, *_fly(*before, 0.19))
    assert closest_approach_time(incoming, later, BALL) is None
    aside = dataclasses.replace(later, position=later.position + [0.05, 0, 0])
    assert closest_approach_time(incoming, aside, BALL) is None


def test_smoother_is_exact_on_cubic_motion():
    """A pose cubic in time (angles through +-pi) is returned exactly with
    its rates; a window with samples on one side only gives None."""
    times = np.arange(-30, 31) * DT + 1.0
    tau = times - 1.0
    coefficients = np.array([[0.1, 0.2, -0.3, 4.0],  # per pose axis:
                             [-0.5, 1.0, 0.5, -2.0],  # c0 + c1 t + ...
                             [0.6, -1.5, 2.0, 1.0],
                             [np.pi - 0.01, 0.9, -0.4, 3.0],
                             [0.2, -0.3, 0.1, 0.0],
                             [-1.0, 0.4, 0.0, -1.0]])
    pose = np.vander(tau, 4, increasing=True) @ coefficients.T
    states = np.zeros((len(times), size(QuadrotorState)))
    states[:, :6] = pose
    states[:, 3:6] = (states[:, 3:6] + np.pi) % (2 * np.pi) - np.pi
    q = smoothed_quadrotor_state(times, states, 1.0, 0.12, 3)
    np.testing.assert_allclose(q[:6], coefficients[:, 0], atol=1e-9)
    np.testing.assert_allclose(q[6:], coefficients[:, 1], atol=1e-7)
    assert smoothed_quadrotor_state(times, states, times[-1] + 0.01,
                                    0.12, 3) is None


def test_measure_inverts_the_impact_law():
    """A noise-free bat made with the impact law (racket point velocity
    with its rotation, 1.8 cm off centre): measure() returns the COR to
    1e-6 and the bat's time and radial distance; an approach along the
    normal slower than min_approach_speed is not measured, and neither
    is a rising ball whose flight misses the descending one."""
    estimator = _estimator()
    racket = Racket(UNIFORM)
    times = np.arange(0, 161) * DT
    quadrotor = np.array([_quadrotor_at(t) for t in times])
    centre, R = racket.frame(Q_BAT)
    n = R[:, 2]
    contact = centre + R @ CONTACT
    point = contact + BALL.radius * n
    v_racket = racket.point_velocity(Q_BAT, contact)

    def state(v_in, e=0.7, miss=0.0):
        u = v_in - v_racket
        v_out = v_in - (1.0 + e) * (u @ n) * n
        incoming = _sample(T_BAT - 0.02, *_fly(point, v_in, -0.02))
        p_out, v_out = _fly(point + [miss, 0.0, 0.0], v_out, 0.15)
        return RestitutionState(
            incoming=incoming, outgoing=_sample(T_BAT + 0.15, p_out, v_out),
            quadrotor_times=times, quadrotor_states=quadrotor)

    bat = estimator.measure(state(V_IN))
    assert bat.restitution == pytest.approx(0.7, abs=1e-6)
    assert bat.time == pytest.approx(T_BAT, abs=1e-8)
    assert bat.radial_distance == pytest.approx(np.hypot(*CONTACT[:2]),
                                                abs=1e-6)
    np.testing.assert_allclose(bat.normal, n, atol=1e-9)
    assert bat.approach_speed == pytest.approx(-(V_IN - v_racket) @ n)
    # Ignoring the racket's rotation would bias the COR: it is in there.
    assert np.linalg.norm(v_racket - Q_BAT[QUADROTOR_VELOCITY]) > 0.005
    slow = v_racket - 0.3 * n + 0.5 * R[:, 0]  # 0.3 m/s along the normal
    assert estimator.measure(state(slow)) is None
    assert estimator.measure(state(V_IN, miss=0.05)) is None


# The synthetic bat -------------------------------------------------------


def test_plant_bat_is_the_designed_one(bat):
    """The plant's impact happens at T_BAT, at CONTACT, with COR 0.7."""
    _, impact = bat
    assert impact.count == 1
    assert impact.time == pytest.approx(T_BAT, abs=1e-5)
    np.testing.assert_allclose([impact.point_x, impact.point_y],
                               CONTACT[:2], atol=1e-4)
    assert impact.restitution == pytest.approx(0.7, abs=1e-12)


def test_cor_of_noisy_bats_within_their_std(bat):
    """Twenty noise draws: each measured COR within 3 std of the plant's
    0.7, the normalised errors' RMS between 0.3 and 1.2 (the std is
    honest or conservative, not inflated), the mean error under 3 std /
    sqrt(20) (no bias); the impact time within 0.5 ms and the contact's
    radial distance within 2 mm. Measured: COR error RMS 0.0011, std
    0.0023 (the quadrotor noise here is white, which the smoother
    averages better than the state estimator's correlated errors), time
    error RMS 0.1 ms, radial distance 0.4 mm; the std is twenty times
    smaller than the 0.7 -> 0.5 spread of Fig. 6."""
    states, impact = bat
    estimator = _estimator()
    errors, stds = [], []
    for seed in range(20):
        state, _ = _replay(estimator, *_frames(states, impact, seed))
        assert state.count == 1
        (measured,) = state.bats
        errors.append(measured.restitution - impact.restitution)
        stds.append(measured.restitution_std)
        assert abs(errors[-1]) <= 3 * stds[-1]
        assert measured.time == pytest.approx(impact.time, abs=5e-4)
        assert measured.radial_distance == pytest.approx(
            np.hypot(impact.point_x, impact.point_y), abs=0.002)
    errors, stds = np.array(errors), np.array(stds)
    assert 0.001 < stds.mean() < 0.004
    assert 0.3 <= np.sqrt(np.mean((errors / stds)**2)) <= 1.2
    assert abs(errors.mean()) < 3 * stds.mean() / np.sqrt(len(errors))


def test_output_holds_the_prior_until_the_bat_is_measured(bat):
    """The output is the prior until the rising ball is known well enough
    and the racket's history reaches smoothing_window past the bat, then
    the bat's: count 1, its COR, std and time; the mean of one bat is
    that bat."""
    states, impact = bat
    estimator = _estimator()
    times, estimates, quadrotor = _frames(states, impact, seed=0)
    state, outputs = _replay(estimator, times, estimates, quadrotor)
    measured_at = times[np.argmax(outputs[:, 0] == 1)]
    assert impact.time + 0.12 <= measured_at <= impact.time + 0.2
    np.testing.assert_array_equal(outputs[times < measured_at],
                                  np.tile(PRIOR, (np.sum(times < measured_at),
                                                  1)))
    out = RestitutionEstimate(outputs[-1])
    (measured,) = state.bats
    assert out.count == 1
    assert out.restitution == measured.restitution
    assert out.restitution_std == measured.restitution_std
    assert out.time == measured.time
    assert out.radial_distance == measured.radial_distance
    assert out.mean_restitution == pytest.approx(measured.restitution)
    assert out.mean_restitution_std == pytest.approx(
        measured.restitution_std)


def test_ball_normal_agrees(bat):
    """With the normal taken from the ball's velocity change (Eq. 32's
    n) the COR is the same to within the std."""
    states, impact = bat
    frames = _frames(states, impact, seed=3)
    racket, _ = _replay(_estimator(), *frames)
    ball, _ = _replay(_estimator(normal="ball"), *frames)
    assert ball.bats[0].restitution == pytest.approx(
        racket.bats[0].restitution, abs=racket.bats[0].restitution_std)
    assert ball.bats[0].restitution == pytest.approx(
        0.7, abs=3 * ball.bats[0].restitution_std)


def test_simulator_matches_the_step_function(bat):
    """The LeafSystem in a Simulator, its inputs fixed frame by frame,
    gives the same bat as the pure step function (its update samples
    every 1/mocap.rate s from 0), and its abstract state is the one
    step() returns."""
    states, impact = bat
    estimator = _estimator()
    times, estimates, quadrotor = _frames(states, impact, seed=1)
    expected, _ = _replay(estimator, times, estimates, quadrotor)
    simulator = Simulator(estimator)
    context = simulator.get_mutable_context()
    for t, b, q in zip(times, estimates, quadrotor):
        estimator.ball_estimate_port.FixValue(context, b)
        estimator.quadrotor_state_port.FixValue(context, q)
        simulator.AdvanceTo(t + 0.5 * DT)  # the update at t
    state = estimator.restitution_state(context)
    assert state.count == expected.count == 1
    assert state.bats[0].restitution == expected.bats[0].restitution
    assert state.bats[0].time == expected.bats[0].time
    np.testing.assert_array_equal(estimator.restitution_port.Eval(context),
                                  estimator.output(expected))


# What is not a bat, and garbage -------------------------------------------


def test_no_bat_keeps_the_prior(bat):
    """The descending ball alone (lost at the racket, never re-acquired)
    and the rising throw before any descent are not bats: count 0 and the
    prior throughout."""
    states, impact = bat
    estimator = _estimator(RacketParams())
    times, estimates, quadrotor = _frames(states, impact, seed=2)
    falling = estimates.copy()
    falling[times > impact.time + COAST] = 0.0  # never re-acquired
    state, outputs = _replay(estimator, times, falling, quadrotor)
    assert state.count == 0
    np.testing.assert_array_equal(outputs, np.tile(PRIOR, (len(times), 1)))
    rising = estimates.copy()
    rising[times < impact.time + REACQUIRE] = 0.0  # only the rising ball
    state, outputs = _replay(estimator, times, rising, quadrotor)
    assert state.count == 0
    np.testing.assert_array_equal(outputs, np.tile(PRIOR, (len(times), 1)))


def test_rising_ball_away_from_the_racket_is_not_a_bat(bat):
    """The rising ball shown 1 m from the racket (beyond capture_distance),
    or near it but on a flight that never met the descending one (another
    ball), is not measured."""
    states, impact = bat
    estimator = _estimator()
    times, estimates, quadrotor = _frames(states, impact, seed=4)
    after = times >= impact.time + REACQUIRE
    far = estimates.copy()
    far[after, 1] += 1.0
    assert _replay(estimator, times, far, quadrotor)[0].count == 0
    other = estimates.copy()
    other[after, 1] += 0.1  # 10 cm aside, inside capture_distance
    assert _replay(estimator, times, other, quadrotor)[0].count == 0


def test_non_finite_inputs_are_skipped(bat):
    """NaN in every 7th ball estimate and every 5th quadrotor state (and
    an infinite time std) neither crash the estimator nor spoil the bat:
    the COR is still within 3 std of 0.7."""
    states, impact = bat
    estimator = _estimator()
    n = len(states)
    times, estimates, quadrotor = _frames(
        states, impact, seed=5, ball_faults=range(0, n, 7),
        quadrotor_faults=range(0, n, 5))
    estimates[3, ESTIMATE_STD] = np.inf
    state, outputs = _replay(estimator, times, estimates, quadrotor)
    assert np.isfinite(outputs).all()
    assert state.count == 1
    assert state.bats[0].restitution == pytest.approx(
        0.7, abs=3 * state.bats[0].restitution_std)


def test_history_and_bats_are_bounded(bat):
    """The quadrotor history spans history_duration, and a run of bats
    keeps the latest max_bats; the count and the mean cover them all."""
    states, impact = bat
    estimator = _estimator(max_bats=2)
    frames = _frames(states, impact, seed=6)
    state, _ = _replay(estimator, *frames)
    times = state.quadrotor_times
    assert times[-1] - times[0] <= 0.5 + 1e-9
    assert len(times) == len(state.quadrotor_states)
    for k in range(3):  # three more bats, the same one replayed later
        shifted = (frames[0] + (k + 1) * DURATION, *frames[1:])
        state = _replay_from(estimator, state, *shifted)
    assert state.count == 4
    assert len(state.bats) == 2
    out = RestitutionEstimate(estimator.output(state))
    assert out.mean_restitution_std < out.restitution_std


def _replay_from(estimator, state, times, estimates, quadrotor):
    for t, b, q in zip(times, estimates, quadrotor):
        state = estimator.step(state, t, b, q)
    return state


# The full simulation -------------------------------------------------------


def test_replay_of_a_simulated_run():
    """simulate() of the default scenario (the world's COR drawn around
    0.7 from the seed, the ball tracked from mocap), its logs at 100 Hz
    replayed through step(): every impact in the run is measured, the
    first (the bat) with a COR within 3 std and 0.006 of the plant's,
    its time within 1 ms and its radial distance within 2 mm. (Measured
    on seeds 20-31 at 100 Hz: 18 impacts, RMS error 0.0018, mean std
    0.0018.)"""
    from quadbat_drake.simulation import simulate
    scenario = Scenario()
    result = simulate(scenario=scenario)
    logs = result.logs
    estimator = RestitutionEstimator(scenario.racket, scenario.ball,
                                     scenario.mocap,
                                     scenario.restitution_estimator)
    state = _replay_from(estimator, RestitutionState(), logs["time"],
                         logs["ball_estimate"], logs["estimated_state"])
    impact = Impact(result.impact)
    assert state.count == Impact(logs["impact"][-1]).count >= 1
    first = state.bats[0]
    assert abs(first.restitution - impact.restitution) \
        <= min(3 * first.restitution_std, 0.006)
    assert first.time == pytest.approx(impact.time, abs=1e-3)
    assert first.radial_distance == pytest.approx(
        np.hypot(impact.point_x, impact.point_y), abs=0.002)
