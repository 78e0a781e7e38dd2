"""QuadrotorStateEstimator: ports and state, the estimate before any
frame, tracking of a known trajectory from noisy poses, the prediction to
the current time that makes up for the mocap latency, faults (non-finite
values, dropped frames, outliers, one let in after a gap and rolled
back, a relocation) and the yaw wrap; and the estimator behind the
MocapSensor in a Simulator."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.estimators.quadrotor_state_estimator import (
    _MEAN,
    _REINITIALISE_AFTER,
    _TIME,
    QuadrotorStateEstimator,
)
from quadbat_drake.scenario import (
    EstimatorParams,
    MocapParams,
    QuadrotorParams,
)
from quadbat_drake.sensors.mocap_sensor import MocapSensor
from quadbat_drake.signals import (
    POSE_VALUES,
    QUADROTOR_POSE,
    QUADROTOR_POSITION,
    QUADROTOR_RATES,
    QUADROTOR_VELOCITY,
    QuadrotorPose,
    QuadrotorState,
    size,
    zeros,
)

QUAD = QuadrotorParams()
MOCAP = MocapParams()  # 200 Hz, 0.5 mm, 2 mrad
ESTIMATOR = EstimatorParams()
PERIOD = 1.0 / MOCAP.rate
SIGMAS = np.array([MOCAP.position_noise] * 3 + [MOCAP.attitude_noise] * 3)
SETTLE = 0.2  # s, start-up transient left out of the error statistics
FRAMES = 400  # 2 s at 200 Hz


def _estimator(quadrotor=QUAD):
    return QuadrotorStateEstimator(quadrotor, MOCAP, ESTIMATOR)


def _initial_state(estimator):
    return estimator.CreateDefaultContext().get_discrete_state(0) \
        .CopyToVector()


def _truth(t, yaw=0.0, yaw_rate=0.5):
    """(pose, rates) of a smooth known motion: every axis moves, with
    accelerations up to 1.2 m/s^2 and 1.8 rad/s^2."""
    pose = np.array([0.3 * np.sin(2 * t), 0.1 * t, 0.4 + 0.2 * t * t,
                     0.2 * np.sin(3 * t), -0.1 * np.cos(2 * t),
                     yaw + yaw_rate * t])
    rates = np.array([0.6 * np.cos(2 * t), 0.1, 0.4 * t,
                      0.6 * np.cos(3 * t), 0.2 * np.sin(2 * t), yaw_rate])
    return pose, rates


def _pose(t, values, valid=1.0):
    pose = zeros(QuadrotorPose)
    pose.valid, pose.time, pose[POSE_VALUES] = valid, t, values
    return pose[:]


def _track(estimator, frames=FRAMES, seed=1, corrupt=None, wrap_yaw=False,
           **truth):
    """Feeds the noisy poses of _truth at 200 Hz through filter_step.
    `corrupt(k, pose)` may change frame k. Returns per frame (time, state
    after it, estimate at its capture time, true pose, true rates)."""
    rng = np.random.default_rng(seed)
    x = _initial_state(estimator)
    result = []
    for k in range(frames):
        t = k * PERIOD
        pose, rates = _truth(t, **truth)
        measured = pose + rng.normal(0.0, SIGMAS)
        if wrap_yaw:  # as a mocap reporting yaw in [-pi, pi) would
            measured[5] = (measured[5] + np.pi) % (2 * np.pi) - np.pi
        frame = _pose(t, measured)
        if corrupt is not None:
            frame = corrupt(k, frame)
        x = estimator.filter_step(x, frame)
        result.append((t, x, estimator.estimate(x, t), pose, rates))
    return result


def _errors(result):
    """(times, pose errors (N, 6), rate errors (N, 6))."""
    times = np.array([r[0] for r in result])
    estimates = np.array([r[2] for r in result])
    poses = np.array([r[3] for r in result])
    rates = np.array([r[4] for r in result])
    return (times, estimates[:, QUADROTOR_POSE] - poses,
            estimates[:, QUADROTOR_RATES] - rates)


def _rms(errors):
    return np.sqrt(np.mean(errors**2, axis=0))


# --- structure --------------------------------------------------------------

def test_ports_and_state():
    estimator = _estimator()
    assert estimator.num_input_ports() == 1
    assert estimator.GetInputPort("quadrotor_pose").size() \
        == size(QuadrotorPose)
    assert estimator.num_output_ports() == 2
    assert estimator.GetOutputPort("estimated_state").size() == 12
    assert estimator.GetOutputPort("measurement_time").size() == 1
    context = estimator.CreateDefaultContext()
    assert estimator.GetOutputPort("measurement_time").Eval(context)[0] \
        == -1.0
    assert context.num_discrete_state_groups() == 1
    assert context.num_abstract_states() == 0
    # Time; per axis [value, rate, acceleration] and a 3x3 covariance,
    # twice (the estimate and the one without the last frame taken), the
    # last frame's fit and a rejection count.
    assert context.get_discrete_state(0).size() \
        == 1 + 6 * (2 * (3 + 9) + 1 + 1)
    event = estimator.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == PERIOD and event.offset_sec() == 0.0


def test_before_any_frame_the_estimate_is_the_initial_position_at_rest():
    """Also in a Simulator fed only invalid (dropped) frames."""
    quadrotor = dataclasses.replace(QUAD, initial_position=[0.5, -1.0, 0.7])
    estimator = _estimator(quadrotor)
    expected = np.array([0.5, -1.0, 0.7] + [0.0] * 9)
    context = estimator.CreateDefaultContext()
    port = estimator.GetOutputPort("estimated_state")
    np.testing.assert_array_equal(port.Eval(context), expected)
    context.SetTime(0.3)  # no extrapolation without a frame
    np.testing.assert_array_equal(port.Eval(context), expected)
    simulator = Simulator(estimator)
    context = simulator.get_mutable_context()
    estimator.GetInputPort("quadrotor_pose").FixValue(
        context, _pose(0.0, np.ones(6), valid=0.0))
    simulator.AdvanceTo(0.1)
    np.testing.assert_array_equal(port.Eval(context), expected)


# --- tracking ----------------------------------------------------------------

def test_tracks_a_known_trajectory_from_noisy_poses():
    """After 0.2 s of settling (measured, seed 1: position 0.30-0.33 mm,
    velocity 1.9-2.1 cm/s, angles 1.6-1.8 mrad, angular rates 0.22-0.23
    rad/s RMS). Bounds: the position RMS must beat the 0.5 mm measurement
    noise and the angles the 2 mrad (a filter no better than the raw frame
    is useless); the velocity bound 4 cm/s is under a third of the 14 cm/s
    of a raw finite difference (sqrt(2) 0.5 mm / 5 ms) and leaves 1.9x
    margin; the angular-rate bound 0.35 rad/s likewise against 0.57 rad/s.
    """
    times, pose_errors, rate_errors = _errors(_track(_estimator()))
    settled = times >= SETTLE
    pose_rms = _rms(pose_errors[settled])
    rate_rms = _rms(rate_errors[settled])
    assert np.all(pose_rms[:3] < MOCAP.position_noise)
    assert np.all(pose_rms[3:] < MOCAP.attitude_noise)
    assert np.all(rate_rms[:3] < 0.04)
    assert np.all(rate_rms[3:] < 0.35)


def test_extrapolation_follows_the_singer_model_from_the_capture_time():
    """Hand-set state, predicted dt from the last frame's capture time by
    the Singer model (acceleration decaying with time constant tau):
    value + rate dt + a tau^2 (e^(-dt/tau) - 1 + dt/tau), rate + a tau
    (1 - e^(-dt/tau)); angles wrapped; never backwards. Over 5 ms with
    the default tau it is within 0.1 % of constant acceleration."""
    estimator = _estimator()
    tau = estimator._tau
    x = _initial_state(estimator)
    mean = np.array([[0.1, 2.0, 4.0]] * 6) * np.arange(1, 7)[:, None] / 6
    x[_MEAN] = mean.ravel()
    x[_TIME] = 0.5
    dt = 0.005
    decay = np.exp(-dt / tau)
    estimate = estimator.estimate(x, 0.5 + dt)
    np.testing.assert_allclose(
        estimate[QUADROTOR_POSE], mean[:, 0] + mean[:, 1] * dt
        + mean[:, 2] * tau**2 * (decay - 1 + dt / tau), rtol=1e-12)
    np.testing.assert_allclose(
        estimate[QUADROTOR_RATES], mean[:, 1] + mean[:, 2] * tau * (1 - decay),
        rtol=1e-12)
    constant = mean[:, 0] + mean[:, 1] * dt + 0.5 * mean[:, 2] * dt**2
    np.testing.assert_allclose(estimate[QUADROTOR_POSE], constant, rtol=1e-3)
    # A long gap: the acceleration's contribution to the rate saturates at
    # a tau instead of growing as a dt.
    late = estimator.estimate(x, 0.5 + 1.0)
    np.testing.assert_allclose(late[QUADROTOR_RATES], mean[:, 1]
                               + mean[:, 2] * tau * (1 - np.exp(-1.0 / tau)),
                               rtol=1e-12)
    np.testing.assert_allclose(estimator.estimate(x, 0.4),
                               np.concatenate([mean[:, 0], mean[:, 1]]),
                               rtol=0, atol=1e-15)


def test_prediction_to_capture_plus_latency_makes_up_for_it():
    """estimate(x, capture + 5 ms) against the truth at capture + 5 ms.
    Measured (seed 1): 0.39-0.42 mm RMS, against 2.2-2.5 mm in x and z for
    the estimate at the capture time (|v| 5 ms). Bound 0.75 mm: the
    filtered error (0.33 mm) plus 5 ms of a 2 cm/s rate error, with
    margin, and well under the uncompensated lag."""
    estimator = _estimator()
    latency = 0.005
    predicted, stale, rate_errors = [], [], []
    for t, x, estimate, _, _ in _track(estimator):
        if t < SETTLE:
            continue
        pose, rates = _truth(t + latency)
        ahead = estimator.estimate(x, t + latency)
        predicted.append(ahead[QUADROTOR_POSITION] - pose[:3])
        stale.append(estimate[QUADROTOR_POSITION] - pose[:3])
        rate_errors.append(ahead[QUADROTOR_VELOCITY] - rates[:3])
    assert np.all(_rms(np.array(predicted)) < 0.00075)
    # The test can tell: x and z move fast enough to lag visibly.
    assert np.all(_rms(np.array(stale))[[0, 2]] > 0.002)
    assert np.all(_rms(np.array(rate_errors)) < 0.04)


# --- faults ------------------------------------------------------------------

def _step_after(estimator, frames=200, seed=1):
    """The state after `frames` frames of the noisy trajectory, and the
    next frame."""
    result = _track(estimator, frames=frames + 1, seed=seed)
    return result[frames - 1][1], result[frames][1], frames * PERIOD


def test_non_finite_values_are_ignored_for_their_axes():
    """x = NaN and psi = inf: those axes are predicted through (their
    [value, rate] is estimate() of the previous state at the frame time),
    the others are updated; all stays finite."""
    estimator = _estimator()
    before, _, t = _step_after(estimator)
    pose, _ = _truth(t)
    values = pose.copy()
    values[0], values[5] = np.nan, np.inf
    after = estimator.filter_step(before, _pose(t, values))
    assert np.all(np.isfinite(after))
    assert after[_TIME] == t
    predicted = estimator.estimate(before, t)
    estimate = estimator.estimate(after, t)
    for axis in (0, 5):
        assert estimate[axis] == pytest.approx(predicted[axis], abs=1e-12)
        assert estimate[6 + axis] == pytest.approx(predicted[6 + axis],
                                                   abs=1e-12)
    # The usable axes moved to the (exact) measurement.
    assert np.all(np.abs(estimate[1:5] - pose[1:5])
                  < np.abs(predicted[1:5] - pose[1:5]))
    # And through a run with such frames (every 7th) the error stays at
    # its normal size: measured (seed 1) RMS 0.36 mm in x, 2.0 mrad in
    # psi (0.33 mm, 1.8 mrad undisturbed), worst 1.6 mm. Bounds: RMS
    # within 10 % of the raw measurement noise, worst under 6 of its sd.

    def corrupt(k, frame):
        if k % 7 == 0 and k > 0:
            frame[POSE_VALUES][[0, 5]] = [np.nan, -np.inf]
        return frame

    times, pose_errors, _ = _errors(_track(estimator, corrupt=corrupt))
    assert np.all(np.isfinite(pose_errors))
    settled = pose_errors[times >= SETTLE]
    assert np.all(_rms(settled) < SIGMAS * 1.1)
    assert np.all(np.abs(settled) < 6 * SIGMAS)


def test_a_long_run_of_non_finite_values_is_predicted_through():
    """x = NaN in 30 frames in a row (150 ms): those are not rejections,
    so the axis is never restarted at a non-measurement; it is predicted
    through (measured worst error 2.3 cm: 150 ms of a ~3 m/s^2
    acceleration uncertainty; bound 10 cm) and the first finite frame
    after is taken (back within 6 sd 10 frames later)."""
    estimator = _estimator()

    def blind_in_x(k, frame):
        if 200 <= k < 230:
            QuadrotorPose(frame).x = np.nan
        return frame

    _, pose_errors, _ = _errors(_track(estimator, corrupt=blind_in_x))
    assert np.all(np.isfinite(pose_errors))
    assert np.all(np.abs(pose_errors[200:230, 0]) < 0.1)
    assert np.all(np.abs(pose_errors[240:, 0]) < 6 * MOCAP.position_noise)
    np.testing.assert_array_equal(
        pose_errors[:, 1:], _errors(_track(estimator))[1][:, 1:])


def test_first_frame_with_a_non_finite_axis_does_not_pin_that_axis():
    """An axis not measured by the first frame keeps a wide prior, so the
    next frames are taken: the estimate is at the true x = 0.3 m (away
    from the initial 0) within 3 sd from the second frame on, and its
    velocity stays bounded. (With the unmeasured axis declared known to
    position_noise, the frames were gated out until the gate grew, then
    taken with a 10 m/s velocity kick, and the axis was only recovered by
    the reinitialisation 0.13 s later.)"""
    estimator = _estimator()
    truth = np.array([0.3, 0.0, 0.4, 0.0, 0.0, 1.0])
    rng = np.random.default_rng(0)
    x = _initial_state(estimator)
    for k in range(40):
        values = truth + rng.normal(0.0, SIGMAS)
        if k == 0:
            values[[0, 5]] = np.nan
        x = estimator.filter_step(x, _pose(k * PERIOD, values))
        estimate = QuadrotorState(estimator.estimate(x, k * PERIOD))
        if k == 0:
            continue
        assert abs(estimate.x - truth[0]) < 3 * MOCAP.position_noise
        assert abs(estimate.psi - truth[5]) < 3 * MOCAP.attitude_noise
        # The start-up transient of a rate that begins at 0 with sd 2.
        assert abs(estimate.x_dot) < 1.0 and abs(estimate.psi_dot) < 1.0


def test_invalid_stale_and_unstamped_frames_are_ignored():
    """A dropped frame (valid 0, whatever it holds), a repeat of the last
    frame, and a frame with a NaN flag or time leave the state as it is."""
    estimator = _estimator()
    before, after, t = _step_after(estimator)
    wild = np.full(6, 10.0)
    assert after[_TIME] == t
    for frame, state in ((_pose(t, wild, valid=0.0), before),
                         (_pose(t, wild), after),  # not newer than t
                         (_pose(t - PERIOD, wild), after),
                         (_pose(t + PERIOD, wild, valid=np.nan), after),
                         (_pose(np.nan, wild), after)):
        np.testing.assert_array_equal(estimator.filter_step(state, frame),
                                      state)


def test_rides_through_a_burst_of_ten_dropped_frames():
    """Frames 200-209 dropped (50 ms): estimate() keeps predicting from
    the last frame. Measured (seed 1) worst errors within 0.1 s of the
    burst: 4.4 mm and 0.12 m/s, from the ~3 m/s^2 acceleration
    uncertainty over 50 ms (a t^2 / 2 = 3.8 mm). Bounds 1 cm and 0.25 m/s;
    the filter does not restart (rate errors would be ~0.6 m/s, the true
    speed) and is back to normal errors 10 frames after the burst."""
    estimator = _estimator()

    def drop(k, frame):
        if 200 <= k < 210:
            QuadrotorPose(frame).valid = 0.0
        return frame

    result = _track(estimator, corrupt=drop)
    worst_position, worst_rate = 0.0, 0.0
    for k in range(199, 230):
        t, x = result[k][0], result[k][1]
        pose, rates = _truth(t)
        estimate = estimator.estimate(x, t)  # as at a frame time in a run
        worst_position = max(
            worst_position,
            np.abs(estimate[QUADROTOR_POSITION] - pose[:3]).max())
        worst_rate = max(
            worst_rate, np.abs(estimate[QUADROTOR_VELOCITY] - rates[:3]).max())
        if 200 <= k < 210:
            assert x[_TIME] == 199 * PERIOD
    assert worst_position < 0.01
    assert worst_rate < 0.25
    _, pose_errors, _ = _errors(result[220:])
    assert np.all(np.abs(pose_errors[:, :3]) < 3 * MOCAP.position_noise)


@pytest.mark.parametrize("axis, jump", [(0, 0.5), (5, 0.5)])
def test_a_single_outlier_is_rejected(axis, jump):
    """A 0.5 m (0.5 rad) jump in frame 200 alone: the estimate stays
    within 3 sd of the truth through it (measured 0.6 mm in x)."""
    estimator = _estimator()

    def outlier(k, frame):
        if k == 200:
            frame[POSE_VALUES][axis] += jump
        return frame

    _, pose_errors, _ = _errors(_track(estimator, corrupt=outlier))
    assert np.all(np.abs(pose_errors[195:230, axis]) < 3 * SIGMAS[axis])


def test_an_outlier_let_in_after_a_gap_is_rolled_back():
    """Frames 200-204 dropped (25 ms, which widens the yaw gate), then
    frame 205 with yaw 0.06 rad off: it is taken. Frame 206 is rejected
    but fits the estimate without frame 205, so frame 205 is rolled back:
    from 206 on the yaw estimate is that of a run with frame 205 dropped
    (measured within 6 urad and 2.2 mrad/s) and within 3 sd of the truth.
    (Without the roll-back the 3 rad/s rate kick of frame 205 had the
    gate reject the true frames until it had grown: 0.23 rad off.)"""
    estimator = _estimator()

    def faults(jump, dropped):
        def corrupt(k, frame):
            if 200 <= k < 205 or (dropped and k == 205):
                QuadrotorPose(frame).valid = 0.0
            if k == 205:
                frame[POSE_VALUES][5] += jump
            return frame
        return corrupt

    _, pose_errors, rate_errors = _errors(
        _track(estimator, corrupt=faults(0.06, dropped=False)))
    _, without, rates_without = _errors(
        _track(estimator, corrupt=faults(0.0, dropped=True)))
    assert pose_errors[205, 5] > 0.05  # taken
    after = slice(206, None)
    np.testing.assert_allclose(pose_errors[after, 5], without[after, 5],
                               atol=1e-4)
    np.testing.assert_allclose(rate_errors[after, 5],
                               rates_without[after, 5], atol=0.01)
    assert np.all(np.abs(pose_errors[after, 5]) < 3 * MOCAP.attitude_noise)


def test_a_persistent_jump_is_taken_after_the_reinitialisation_count():
    """x measured 0.5 m off from frame 200 on (a relocation): frames
    200-218 are rejected (the estimate follows the old track, within 2 cm
    after 95 ms of prediction: measured 11 mm); the 20th rejected frame
    (219) restarts x at the measurement, with rate 0; 0.1 s later the
    velocity is back to normal (RMS < 4 cm/s over the next second). The
    other axes are untouched."""
    assert _REINITIALISE_AFTER == 20
    estimator = _estimator()
    offset = np.array([0.5, 0, 0, 0, 0, 0])

    def relocate(k, frame):
        if k >= 200:
            frame[POSE_VALUES] += offset
        return frame

    result = _track(estimator, corrupt=relocate)
    times, pose_errors, rate_errors = _errors(result)
    first_taken = 200 + _REINITIALISE_AFTER - 1
    old_track = pose_errors[200:first_taken, 0]
    assert np.all(np.abs(old_track) < 0.02)
    new_track = pose_errors[first_taken:, 0] - offset[0]
    assert np.all(np.abs(new_track) < 3 * MOCAP.position_noise)
    # Restarted at rest: the rate error is then the true speed.
    _, rates = _truth(times[first_taken])
    assert result[first_taken][1][_MEAN].reshape(6, 3)[0, 1] == 0.0
    assert abs(rate_errors[first_taken, 0] + rates[0]) < 1e-12
    later = slice(first_taken + 20, None)
    assert _rms(rate_errors[later, :3]).max() < 0.04
    _, undisturbed, _ = _errors(_track(estimator))
    np.testing.assert_allclose(pose_errors[:, 1:], undisturbed[:, 1:],
                               atol=1e-15)


def test_yaw_through_plus_minus_pi():
    """Yaw from pi - 0.9 at 3 rad/s, reported wrapped to [-pi, pi): it
    crosses the wrap at 0.3 s. The innovation and the estimate are
    wrapped, so the estimate equals the truth modulo 2 pi within 3 sd
    (measured 4.7 mrad worst over 1.8 s; bound 6 mrad) and the yaw rate
    stays at its normal error (RMS 0.23 rad/s; bound 0.35). Were the
    -2 pi innovation gated out, the axis would restart at rest after 20
    frames: a 3 rad/s rate error."""
    estimator = _estimator()
    result = _track(estimator, wrap_yaw=True, yaw=np.pi - 0.9, yaw_rate=3.0)
    times, pose_errors, rate_errors = _errors(result)
    settled = times >= SETTLE
    wrapped = (pose_errors[:, 5] + np.pi) % (2 * np.pi) - np.pi
    assert np.all(np.abs(wrapped[settled]) < 3 * MOCAP.attitude_noise)
    assert np.all(np.abs(rate_errors[settled, 5]) < 1.0)
    assert _rms(rate_errors[settled, 5]) < 0.35
    yaw = np.array([r[2][5] for r in result])
    assert yaw.max() < np.pi and yaw.min() >= -np.pi  # kept wrapped
    step = (np.diff(yaw) + np.pi) % (2 * np.pi) - np.pi
    assert np.all(np.abs(step) < 0.1)  # moving smoothly, modulo 2 pi


# --- in a Simulator ----------------------------------------------------------

def test_behind_the_mocap_sensor_and_its_latency_in_a_simulator():
    """MocapSensor -> 1-frame DiscreteTimeDelay -> estimator, as
    simulation.py wires them, on the known trajectory (seed 3, default
    dropout and noise). Between frames the output is the truth at the
    current time: the prediction covers the 10-15 ms from capture to now
    (the estimator's update at kT reads the delay's output from before
    its update, i.e. the frame of (k - 2) T). Measured: 0.6 mm and 2.9
    cm/s RMS (worst axis); bounds 1 mm and 5 cm/s."""
    duration = 0.8
    grid = np.arange(0.0, duration + 0.01, 0.001)
    states = np.array([np.concatenate(_truth(t)) for t in grid]).T
    builder = DiagramBuilder()
    truth = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.CubicShapePreserving(grid, states)))
    ball = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial(np.zeros(6))))
    mocap = builder.AddSystem(MocapSensor(MOCAP, 3))
    latency = builder.AddSystem(DiscreteTimeDelay(PERIOD, 1,
                                                  size(QuadrotorPose)))
    estimator = builder.AddSystem(_estimator())
    builder.Connect(truth.get_output_port(),
                    mocap.GetInputPort("quadrotor_state"))
    builder.Connect(ball.get_output_port(), mocap.GetInputPort("ball_state"))
    builder.Connect(mocap.GetOutputPort("quadrotor_pose"),
                    latency.get_input_port())
    builder.Connect(latency.get_output_port(),
                    estimator.GetInputPort("quadrotor_pose"))
    simulator = Simulator(builder.Build())
    position_errors, velocity_errors = [], []
    for k in range(int(SETTLE / PERIOD), int(duration / PERIOD) - 1):
        for fraction in (0.25, 0.75):
            t = (k + fraction) * PERIOD
            simulator.AdvanceTo(t)
            estimate = estimator.GetOutputPort("estimated_state").Eval(
                estimator.GetMyContextFromRoot(simulator.get_context()))
            pose, rates = _truth(t)
            position_errors.append(estimate[QUADROTOR_POSITION] - pose[:3])
            velocity_errors.append(estimate[QUADROTOR_VELOCITY] - rates[:3])
    assert np.all(_rms(np.array(position_errors)) < 0.001)
    assert np.all(_rms(np.array(velocity_errors)) < 0.05)
