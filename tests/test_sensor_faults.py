"""Sensor faults: NaN and infinite values, dropped frames and bursts of
them, jumps (outliers) of the ball point, stray points on and around the
ball's path. The estimators reject them or ride through them, and no NaN
ever reaches a command.

Three whole runs inject MocapFaults and stray points (MocapParams) and
check every logged signal, the commands against their limits, and what
the run achieved. Property tests (hypothesis) feed generated faulty
streams to QuadrotorStateEstimator.filter_step and BallTracker.
process_frame directly. The estimators' single-fault cases (one NaN axis,
one outlier, a ten-frame burst) are unit-tested in
tests/test_quadrotor_state_estimator.py and tests/test_ball_tracker.py,
the fault-free commands in tests/test_simulation_real.py.
"""

import numpy as np
import pytest
from hypothesis import example, given, seed, settings
from hypothesis import strategies as st

from quadbat_drake.estimators.ball_tracker import (
    BallTracker,
    TrackerState,
    crossing_prediction,
)
from quadbat_drake.estimators.quadrotor_state_estimator import (
    QuadrotorStateEstimator,
)
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.scenario import Scenario, scenario_from_yaml, thrust_band
from quadbat_drake.sensors.mocap_sensor import MocapSensor, PointFrame
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    COMMAND_ATTITUDE,
    ESTIMATE_STATE,
    POSE_VALUES,
    PREDICTION_POSITION,
    QUADROTOR_POSE,
    QUADROTOR_POSITION,
    QUADROTOR_RATES,
    BallEstimate,
    Command,
    Impact,
    Prediction,
    QuadrotorPose,
    zeros,
)
from quadbat_drake.simulation import simulate

# s of flight from the release (each run first hovers for the default
# ball.release_time; blackouts, in simulated time from the run's start,
# are set from it): the throw, the bat at about 1.18 s and the batted
# flight to the
# target (the planner chooses up to batting.flight_time_range's 1.1 s; a
# run that ends before the ball gets there would measure the aiming error
# on a flight cut short).
DURATION = 2.4
# s, for the run that never bats: the ball's flight down to well below
# the batting plane (a tracker confirming the ball later still, metres
# below the floor, would report no crossing instead).
UNBATTED_DURATION = 2.0
RELEASE = Scenario().ball.release_time  # s, the default hover

# --- whole runs -------------------------------------------------------------

RUNS = {
    # A tenth of the frames corrupted: NaN or inf in one pose value and in
    # the ball point, or the ball point 0.3 m off.
    "corrupted_frames": (
        "mocap:\n  faults: {nan_probability: 0.05, inf_probability: 0.05,"
        " outlier_probability: 0.05}\n"),
    # 10 % of the frames dropped, all of them for 0.1 s in mid-flight, 20
    # static markers and 5 reflections a frame (mean) scattered over the
    # whole 4 m x 4 m area the ball crosses.
    "dropped_frames_and_strays": (
        "mocap:\n  dropout_probability: 0.1\n  static_markers: 20\n"
        "  reflections_per_frame: 5.0\n  stray_spread: 2.0\n"
        f"  faults: {{blackout_start: {RELEASE + 0.5},"
        " blackout_duration: 0.1}\n"),
    # Everything at once, far beyond a real Vicon: 60 % of the frames
    # corrupted, 30 % outliers 1 m off, 30 % dropped, 0.3 s blind (0.4 s
    # after the release).
    "everything_at_once": (
        "mocap:\n  dropout_probability: 0.3\n  static_markers: 20\n"
        "  reflections_per_frame: 5.0\n  stray_spread: 2.0\n"
        "  faults: {nan_probability: 0.3, inf_probability: 0.3,"
        " outlier_probability: 0.3, outlier_distance: 1.0,"
        f" blackout_start: {RELEASE + 0.4}, blackout_duration: 0.3}}\n"),
}
DURATIONS = {"corrupted_frames": DURATION,
             "dropped_frames_and_strays": DURATION,
             "everything_at_once": UNBATTED_DURATION}


@pytest.fixture(scope="module")
def runs():
    """Each RUNS scenario flown once (about 1 s each), with metrics."""
    flown = {}
    for name, text in RUNS.items():
        scenario = scenario_from_yaml(f"duration: {DURATIONS[name]}\n{text}")
        result = simulate(scenario=scenario)
        flown[name] = (scenario, result, compute_metrics(result))
    return flown


def _fault_counts(scenario):
    """(frames with a NaN, with an inf, with an outlier) that the run's
    MocapSensor injects in the flight (the `duration` s from the
    release): a sensor with the run's seed and faults but no
    noise, dropouts or strays draws the same faults (each kind of random
    number has its own stream), so each frame's faults show plainly."""
    mocap = scenario.mocap
    plain = type(mocap)(position_noise=0.0, attitude_noise=0.0,
                        dropout_probability=0.0, static_markers=0,
                        reflections_per_frame=0.0, faults=mocap.faults)
    sensor = MocapSensor(plain, scenario.seed)
    quadrotor = np.zeros(12)
    ball = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    nan = inf = outlier = 0
    first = round(scenario.ball.release_time * mocap.rate)
    for k in range(first, first + int(scenario.duration * mocap.rate)):
        _, frame = sensor.capture(k / mocap.rate, quadrotor, ball)
        if len(frame.points) == 0:
            continue  # the blackout
        point = frame.points[0]
        nan += bool(np.isnan(point).any())
        inf += bool(np.isinf(point).any())
        outlier += bool(np.isfinite(point).all()
                        and np.linalg.norm(point - ball[BALL_POSITION])
                        > 0.1)
    return nan, inf, outlier


@pytest.mark.parametrize("name", RUNS)
def test_no_fault_reaches_a_command(runs, name):
    """Every logged signal is finite: the estimates, the Smith predictor's
    state and the planner's reference and feed-forward (the LQR's inputs,
    so its hold-the-last-command guard is never what saves the run), the
    commands, the stabiliser's control and the rotor thrusts. The command
    thrust is within the LQR's band (controller.thrust_margin of each
    rotor's range kept free at each end), |phi_d|, |theta_d| <= max_tilt
    (derived from the band), the stabiliser's thrust in [0, 4
    max_rotor_thrust], each rotor thrust in [0, max_rotor_thrust] times
    its drawn thrust gain."""
    _, result, _ = runs[name]
    scenario = result.scenario  # settled: max_tilt derived
    logs = result.logs
    for signal in ("estimated_state", "predicted_state", "ball_estimate",
                   "prediction", "reference", "feedforward", "command",
                   "control", "rotor_thrusts", "quadrotor_state",
                   "ball_state"):
        assert np.isfinite(logs[signal]).all(), signal
    max_rotor = scenario.quadrotor.max_rotor_thrust
    max_tilt = scenario.controller.max_tilt
    command, control = logs["command"], logs["control"]
    low, high = thrust_band(scenario.controller, scenario.quadrotor)
    assert 0 < low < high < 4 * max_rotor
    thrust = Command(command.T).U1
    assert ((low <= thrust) & (thrust <= high)).all()
    assert ((0 <= control[:, 0]) & (control[:, 0] <= 4 * max_rotor)).all()
    assert 0 < max_tilt < np.pi / 2
    assert (np.abs(command[:, COMMAND_ATTITUDE]) <= max_tilt).all()
    rotors = logs["rotor_thrusts"]  # what each drawn rotor gives
    gains = np.asarray(result.world["quadrotor"]["rotor_thrust_gains"])
    assert ((0 <= rotors) & (rotors <= max_rotor * gains)).all()


def test_faults_were_injected(runs):
    """The runs really were corrupted: counts of the frames whose ball
    point was NaN, inf or an outlier in the flight (from the release), out
    of 480 (corrupted_frames, 2.4 s) and 400 (everything_at_once, 2 s;
    blackout frames excluded).
    Measured: 20, 25 and 20; 108, 74 and 59."""
    counts = {name: _fault_counts(runs[name][0]) for name in runs}
    assert counts["dropped_frames_and_strays"] == (0, 0, 0)
    nan, inf, outlier = counts["corrupted_frames"]
    assert 10 <= nan <= 35 and 10 <= inf <= 35 and 10 <= outlier <= 35
    nan, inf, outlier = counts["everything_at_once"]
    assert nan >= 60 and inf >= 30 and outlier >= 40


def _tracking_errors(result):
    """Largest error (m) of the ball estimate against the true ball before
    the impact, and of the quadrotor position estimate, over the run."""
    logs = result.logs
    impacts = Impact(logs["impact"].T)
    hit = impacts.count >= 1
    # The first impact: the batted ball may fall back onto the racket.
    end = impacts.time[np.argmax(hit)] if hit.any() else np.inf
    times = logs["time"]
    valid = (BallEstimate(logs["ball_estimate"].T).valid == 1.0) \
        & (times < end)
    ball = np.linalg.norm(
        logs["ball_estimate"][valid][:, ESTIMATE_STATE][:, BALL_POSITION]
        - logs["ball_state"][valid][:, BALL_POSITION], axis=1)
    quadrotor = np.linalg.norm(
        logs["estimated_state"][:, QUADROTOR_POSITION]
        - logs["quadrotor_state"][:, QUADROTOR_POSITION], axis=1)
    return ball.max(initial=0.0), quadrotor.max()


@pytest.mark.parametrize("name", ["corrupted_frames",
                                  "dropped_frames_and_strays"])
def test_faulty_runs_still_bat(runs, name):
    """With faults at these rates the estimators reject the corrupted
    points and ride through the gaps: the ball estimate stays within 1 cm
    of the ball until the impact, the quadrotor estimate within 3 cm, and
    the ball is batted to within 15 cm of the target. Measured: ball
    estimate 0.65 / 0.79 mm, quadrotor estimate 3.2 / 10.7 mm (the 0.1 s
    blind flight), aiming error 0.8 / 6.3 cm."""
    _, result, metrics = runs[name]
    ball, quadrotor = _tracking_errors(result)
    assert ball < 0.01
    assert quadrotor < 0.03
    assert metrics["hit"] is True
    assert "failure" not in metrics
    assert metrics["aiming_error"]["norm"] < 0.15


def test_overwhelming_faults_are_a_result(runs):
    """When too few frames hold a usable ball point the ball is confirmed
    too late to bat, or never (which of the two depends on the draw): the
    run ends with that failure recorded and no plan. The quadrotor
    estimate is within 1 cm of the truth outside the 0.3 s blind flight
    and the 0.1 s after it. Through the blind flight it dead-reckons: over
    seeds 0 to 9 the estimate drifts 1.7 to 12.8 cm and the quadrotor,
    flying on it, strays up to 18.7 cm from its start (this seed: 10.2 cm
    and 18.7 cm), except that seeds 2 and 6 confirm the ball in time to
    plan, fly the plan and miss (87 and 89 cm); asserted: 15 cm and
    25 cm."""
    scenario, result, metrics = runs["everything_at_once"]
    assert metrics["hit"] is False
    assert metrics["failure"] in (
        "the ball was never tracked",
        "the ball does not descend through the batting plane")
    assert metrics["planning_latency"] is None
    logs = result.logs
    error = np.linalg.norm(logs["estimated_state"][:, QUADROTOR_POSITION]
                           - logs["quadrotor_state"][:, QUADROTOR_POSITION],
                           axis=1)
    faults = scenario.mocap.faults
    start = faults.blackout_start
    blind = (logs["time"] >= start) & (
        logs["time"] < start + faults.blackout_duration + 0.1)
    assert error[~blind].max() < 0.01
    assert error[blind].max() < 0.15
    home = np.asarray(scenario.quadrotor.initial_position)
    offset = logs["quadrotor_state"][:, QUADROTOR_POSITION] - home
    assert np.linalg.norm(offset, axis=1).max() < 0.25


def test_faults_are_reproducible():
    """The injected faults are a function of the seed: the same seed gives
    the same frames, NaN and inf included, bit for bit; another seed puts
    the faults elsewhere."""
    faults = scenario_from_yaml(
        "mocap:\n  faults: {nan_probability: 0.2, inf_probability: 0.2,"
        " outlier_probability: 0.2}\n").mocap
    quadrotor = np.zeros(12)
    ball = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

    def frames(seed):
        sensor = MocapSensor(faults, seed)
        return [sensor.capture(k / faults.rate, quadrotor, ball)
                for k in range(100)]
    first, again, other = frames(7), frames(7), frames(8)
    for (pose_a, points_a), (pose_b, points_b) in zip(first, again):
        np.testing.assert_array_equal(pose_a, pose_b)
        np.testing.assert_array_equal(points_a.points, points_b.points)

    def corrupted(run):
        return [k for k, (pose, _) in enumerate(run)
                if not np.isfinite(pose).all()]
    assert corrupted(first) and corrupted(first) != corrupted(other)


# --- properties: the quadrotor state estimator -------------------------------

SCENARIO = Scenario()
ESTIMATOR = QuadrotorStateEstimator(SCENARIO.quadrotor, SCENARIO.mocap,
                                    SCENARIO.estimator)
PERIOD = 1.0 / SCENARIO.mocap.rate
SIGMAS = np.array([SCENARIO.mocap.position_noise] * 3
                  + [SCENARIO.mocap.attitude_noise] * 3)
SETTLE, FAULTY, CLEAN = 40, 140, 60  # frames: converge, faults, recovery


def _pose_truth(t):
    """(pose, rates) of a gentle manoeuvre around the hover point."""
    pose = np.array([0.1 * np.sin(2 * t), 0.05 * t, 0.4 + 0.1 * t * t,
                     0.1 * np.sin(3 * t), -0.05 * np.cos(2 * t), 0.2 * t])
    rates = np.array([0.2 * np.cos(2 * t), 0.05, 0.2 * t,
                      0.3 * np.cos(3 * t), 0.1 * np.sin(2 * t), 0.2])
    return pose, rates


def _fly_estimator(seed, drop, nan, inf, outlier, distance, burst_start,
                   burst_length, *, settle=SETTLE, isolated=True):
    """Feeds settle clean frames, FAULTY faulty ones and CLEAN clean ones
    to filter_step; returns per frame (faulty?, pose error (6), rate error
    (6)) of the estimate at the capture time, after checking that the
    state and the estimates (at the capture time, after the latency and
    50 ms later) are finite."""
    rng = np.random.default_rng(seed)
    x = ESTIMATOR.CreateDefaultContext().get_discrete_state(0) \
        .CopyToVector()
    last_outlier = -10
    errors = []
    for k in range(settle + FAULTY + CLEAN):
        t = k * PERIOD
        pose, rates = _pose_truth(t)
        frame = zeros(QuadrotorPose)
        frame.valid, frame.time = 1.0, t
        frame[POSE_VALUES] = pose + rng.normal(0.0, SIGMAS)
        u, axis, sign = rng.random(4), rng.integers(6), rng.choice([-1, 1])
        faulty = settle <= k < settle + FAULTY
        if faulty:
            j = k - settle
            if u[0] < drop or burst_start <= j < burst_start + burst_length:
                frame.valid = 0.0
            if u[1] < nan:
                frame[POSE_VALUES][axis] = np.nan
            elif u[2] < inf:
                frame[POSE_VALUES][axis] = sign * np.inf
            if u[3] < outlier and (not isolated or k - last_outlier > 2):
                frame[POSE_VALUES][rng.integers(6)] += sign * distance
                last_outlier = k
        x = ESTIMATOR.filter_step(x, frame[:])
        assert np.isfinite(x).all(), k
        for ahead in (0.0, SCENARIO.mocap.latency, 0.05):
            assert np.isfinite(ESTIMATOR.estimate(x, t + ahead)).all(), k
        estimate = ESTIMATOR.estimate(x, t)
        pose_error = estimate[QUADROTOR_POSE] - pose
        pose_error[3:] = (pose_error[3:] + np.pi) % (2 * np.pi) - np.pi
        errors.append((faulty, np.abs(pose_error),
                       np.abs(estimate[QUADROTOR_RATES] - rates)))
    return errors


FAULT_RATES = {
    "seed": st.integers(0, 2**16),
    "drop": st.floats(0.0, 0.5), "nan": st.floats(0.0, 0.3),
    "inf": st.floats(0.0, 0.3), "burst_start": st.integers(0, FAULTY),
    "burst_length": st.integers(0, 40)}


def _worst(errors, faulty=True):
    """Largest errors over the (faulty or clean) frames: position (m),
    attitude (rad), velocity (m/s), attitude rate (rad/s)."""
    rows = [(e[1][:3].max(), e[1][3:].max(), e[2][:3].max(), e[2][3:].max())
            for e in errors if e[0] == faulty]
    return np.max(rows, axis=0)


def _assert_recovered(errors):
    """60 clean frames after the faults the position and velocity
    estimates are as good as without faults (which give at most 1.3 mm and
    0.08 m/s here; and 6.6 mrad and 0.82 rad/s for the attitude, the rate
    noise from the attitude filters' tuning, 1e5 (rad/s^3)^2 s)."""
    _, pose_error, rate_error = errors[-1]
    assert pose_error[:3].max() < 0.005
    assert rate_error[:3].max() < 0.2


@seed(0)
@settings(max_examples=40, deadline=None, database=None)
@given(**FAULT_RATES)
def test_state_estimator_rides_through_dropped_and_non_finite_poses(
        seed, drop, nan, inf, burst_start, burst_length):
    """The MocapSensor's pose faults, after convergence: up to half the
    frames dropped, a burst of up to 0.2 s of them, up to 30 % NaN and
    30 % inf in one value. Finite throughout; the position within 10 cm
    and the velocity within 1 m/s of the truth (measured worst over 4,000
    draws, seeds 0 to 19, 200 each: 4.3 cm, 0.34 m/s, attitude 0.92 rad,
    during the longest bursts); recovered 60 frames later, attitude
    included (within 0.02 rad). The attitude during a burst is another
    matter: see test_attitude_dead_reckoning_through_a_burst."""
    errors = _fly_estimator(seed, drop, nan, inf, 0.0, 0.0, burst_start,
                            burst_length)
    position, attitude, velocity, _ = _worst(errors)
    assert position < 0.10
    assert velocity < 1.0
    assert attitude < 1.5
    _assert_recovered(errors)
    assert errors[-1][1][3:].max() < 0.02


@seed(0)
@settings(max_examples=40, deadline=None, database=None)
@given(seed=st.integers(0, 2**16), drop=st.floats(0.0, 0.3),
       nan=st.floats(0.0, 0.3), inf=st.floats(0.0, 0.3),
       outlier=st.floats(0.0, 0.1), distance=st.floats(0.01, 1.0))
# A yaw jump let in after four frames without yaw: 1.49 rad before the
# roll-back, 0.095 rad with it.
@example(seed=22290, drop=0.137, nan=0.229, inf=0.175, outlier=0.04,
         distance=0.098)
def test_state_estimator_gates_out_isolated_jumps(seed, drop, nan, inf,
                                                  outlier, distance):
    """Isolated jumps of 1 cm to 1 m in one pose value among dropped and
    non-finite frames (no long bursts): the gate rejects them, or rolls
    back one it let in after a gap at the next frame, so the position
    estimate stays within 1 cm of the truth whatever their size, and is
    recovered 60 frames later. Measured worst over 4,000 draws (seeds 0
    to 19, 200 each): 3.9 mm; attitude 0.12 rad. (Before the roll-back
    an angle jump let in after a gap kicked the rate, the gate then shut
    out the true frames, and 3 of those draws broke the bound, the worst
    0.60 rad; 1.49 rad in a uniform draw.)"""
    errors = _fly_estimator(seed, drop, nan, inf, outlier, distance, 0, 0)
    position, attitude, _, _ = _worst(errors)
    assert position < 0.01
    assert attitude < 0.3
    _assert_recovered(errors)
    assert errors[-1][1][3:].max() < 0.02


@seed(0)
@settings(max_examples=40, deadline=None, database=None)
@given(**FAULT_RATES, outlier=st.floats(0.0, 0.3),
       distance=st.floats(0.01, 1.0))
def test_state_estimator_stays_finite_under_any_fault_pattern(
        seed, drop, nan, inf, outlier, distance, burst_start, burst_length):
    """Faults from the first frame on (which the filter cannot gate: it
    starts from it), outliers in runs and after bursts: the state and
    the estimates stay finite throughout, and 60 clean frames later the
    pose and velocity are recovered (the roll-back of an outlier let in,
    the reinitialisation after 20 rejected frames). In between the errors
    reach a metre, which is why the whole runs above inject outliers in
    the ball point only, as MocapSensor does. Measured worst over 4,000
    draws (seeds 0 to 19, 200 each): 1.0 m, 10 m/s, 1.15 rad, and 5.9
    mrad at the end; before the roll-back, 4.6 m, 18 m/s, and attitudes
    still off by up to pi at the end."""
    errors = _fly_estimator(seed, drop, nan, inf, outlier, distance,
                            burst_start, burst_length, settle=0,
                            isolated=False)
    _assert_recovered(errors)
    assert errors[-1][1][3:].max() < 0.02


def _frames_through_a_burst(yaw_jump):
    """Settled estimator; then 32 frames (0.16 s) dropped, then one frame
    with yaw off by `yaw_jump` rad, then 100 clean frames. Returns the
    estimator's (pose, rate) errors per frame from the burst on."""
    x = ESTIMATOR.CreateDefaultContext().get_discrete_state(0) \
        .CopyToVector()
    rng = np.random.default_rng(96)
    errors = []
    for k in range(SETTLE + 32 + 1 + 100):
        t = k * PERIOD
        pose, rates = _pose_truth(t)
        frame = zeros(QuadrotorPose)
        frame.valid = 0.0 if SETTLE <= k < SETTLE + 32 else 1.0
        frame.time = t
        frame[POSE_VALUES] = pose + rng.normal(0.0, SIGMAS)
        if k == SETTLE + 32:
            frame.psi += yaw_jump
        x = ESTIMATOR.filter_step(x, frame[:])
        estimate = ESTIMATOR.estimate(x, t)
        if k >= SETTLE:
            pose_error = estimate[QUADROTOR_POSE] - pose
            pose_error[3:] = (pose_error[3:] + np.pi) % (2 * np.pi) - np.pi
            errors.append((np.abs(pose_error),
                           np.abs(estimate[QUADROTOR_RATES] - rates)))
    return errors


@pytest.mark.xfail(strict=True, reason=(
    "known limitation of the 1e5 (rad/s^3)^2 s attitude jerk density: 0.16 s "
    "blind, phi is off by 0.215 rad (bound 0.1): its acceleration estimate "
    "at the last frame is 16.3 rad/s^2 off (the filter's own sd: 36), "
    "extrapolated by the Singer model (0.2 s) about 0.16 rad, its rate "
    "0.32 rad/s off, 0.05 rad; the filter's own predicted sd is 0.40 rad. "
    "Passing needs a density of 1e3 (0.031 rad; 1e4 gives 0.107), a "
    "retuning that changes the measurements across the suite (the "
    "estimator's own tests still pass, the default flight aims within "
    "5.89 cm instead of 5.88), or the commanded attitude as an input, "
    "which the estimator does not have"))
def test_attitude_dead_reckoning_through_a_burst():
    """Wanted: through 0.16 s without frames, on a gentle manoeuvre whose
    attitude moves by under 0.02 rad in that time, the attitude estimate
    stays within 0.1 rad."""
    errors = _frames_through_a_burst(0.0)[:32]
    assert max(pose[3:].max() for pose, _ in errors) < 0.1


def test_attitude_after_an_outlier_that_follows_a_burst():
    """A 0.63 rad yaw jump in the first frame after a 0.16 s burst (the
    gate is wide then, so it is accepted) is rolled back at the next
    frame: from then on yaw within 0.02 rad, yaw rate within 2 rad/s
    (measured 3.5 mrad, 0.66 rad/s). (Before the estimate's angles were
    wrapped and its acceleration modelled as decaying, the yaw filter
    spun: 1.16 rad and 347 rad/s off; before the roll-back it took the
    100 clean frames to forget the jump.)"""
    errors = _frames_through_a_burst(0.63)
    assert errors[32][0][5] > 0.5  # taken
    for pose_error, rate_error in errors[33:]:
        assert pose_error[5] < 0.02 and rate_error[5] < 2.0


# --- properties: the ball tracker --------------------------------------------

BALL = SCENARIO.ball
HEIGHT = SCENARIO.batting.height
TRACKER = BallTracker(BALL, HEIGHT, SCENARIO.mocap, SCENARIO.estimator)
BALL_FRAMES, BALL_CLEAN = 100, 30  # 0.5 s of flight, the last 0.15 s clean


def _ball_truth():
    """True [p, v] of the default throw at each frame, and the true plane
    crossing (absolute time, position) seen from each frame."""
    p = np.array(BALL.initial_position, float)
    v = np.array(BALL.initial_velocity, float)
    states = []
    for _ in range(BALL_FRAMES):
        states.append(np.concatenate([p, v]))
        p, v = propagate(p, v, PERIOD, BALL)
    crossing = predict_plane_crossing(states[0][BALL_POSITION],
                                      states[0][BALL_VELOCITY], HEIGHT, BALL)
    return np.array(states), crossing.time, crossing.position


BALL_STATES, CROSSING_TIME, CROSSING_POSITION = _ball_truth()


@seed(0)
@settings(max_examples=25, deadline=None, database=None)
@given(seed=st.integers(0, 2**16), drop=st.floats(0.0, 0.3),
       nan=st.floats(0.0, 0.2), inf=st.floats(0.0, 0.2),
       outlier=st.floats(0.0, 0.2), distance=st.floats(0.02, 1.0),
       burst_start=st.integers(0, BALL_FRAMES - BALL_CLEAN),
       burst_length=st.integers(0, 15), on_path=st.integers(0, 6),
       reflections=st.floats(0.0, 3.0))
def test_ball_tracker_rides_through_faulty_frames(
        seed, drop, nan, inf, outlier, distance, burst_start, burst_length,
        on_path, reflections):
    """The default throw's frames with the ball point dropped (also in a
    burst of up to 15 frames, longer than max_missed_frames), NaN or inf
    in one coordinate, or jumped 2 cm to 1 m; up to 6 static markers lying
    on the ball's path (within 2 mm of it, so the ball passes through
    them) and up to 3 reflections a frame anywhere. Every trajectory's
    mean and covariance stay finite; the chosen one is always the ball,
    within 1 cm of it; its crossing prediction is finite and, when valid,
    within 5 cm and 10 ms of the truth and within 4 of its own standard
    deviations (+ 2 mm, 0.5 ms); after 30 clean frames a trajectory is
    chosen and predicts. Measured worst over 80 random draws: 3.0 cm and
    4.2 ms (a trajectory restarted after a long burst), 2.2 and 2.7
    standard deviations.
    """
    rng = np.random.default_rng(seed)
    on = rng.integers(0, BALL_FRAMES, on_path)
    markers = BALL_STATES[on][:, BALL_POSITION] \
        + rng.normal(0.0, 0.002, (on_path, 3))
    state = TrackerState(-1.0, np.zeros((0, 3)), ())
    chosen = None
    for k in range(BALL_FRAMES):
        faulty = k < BALL_FRAMES - BALL_CLEAN
        ball = BALL_STATES[k, BALL_POSITION] + rng.normal(0.0, SIGMAS[0], 3)
        u = rng.random(4)
        if faulty and u[3] < outlier:
            direction = rng.normal(size=3)
            ball = ball + distance * direction / np.linalg.norm(direction)
        if faulty and u[1] < nan:
            ball[rng.integers(3)] = np.nan
        elif faulty and u[2] < inf:
            ball[rng.integers(3)] = rng.choice([-1, 1]) * np.inf
        points = [markers, rng.uniform([-2.0, -2.0, 0.0], [2.0, 2.0, 2.5],
                                       (rng.poisson(reflections), 3))]
        dropped = u[0] < drop or burst_start <= k < burst_start + burst_length
        if not (faulty and dropped):
            points.append(ball[None])
        points = np.concatenate(points)
        observed = PointFrame(k * PERIOD, points[rng.permutation(len(points))])
        state = TRACKER.process_frame(state, observed)
        for track in state.trajectories:
            assert np.isfinite(track.mean).all()
            assert np.isfinite(track.covariance).all()
        chosen = TRACKER.chosen(state)
        if chosen is None:
            continue
        frame = round(chosen.time / PERIOD)
        assert np.linalg.norm(chosen.mean[BALL_POSITION]
                              - BALL_STATES[frame, BALL_POSITION]) < 0.01
        if k % 10 == 0 or k == BALL_FRAMES - 1:  # the prediction is slow
            prediction = Prediction(crossing_prediction(
                chosen.mean, chosen.covariance, chosen.time, HEIGHT, BALL))
            assert np.isfinite(prediction[:]).all()
            if prediction.valid == 1.0:
                position = np.linalg.norm(prediction[PREDICTION_POSITION]
                                          - CROSSING_POSITION)
                timing = abs(prediction.time - CROSSING_TIME)
                assert position < 0.05 and timing < 0.01
                assert position < 4 * prediction.position_std + 0.002
                assert timing < 4 * prediction.time_std + 5e-4
    assert chosen is not None
    assert prediction.valid == 1.0
