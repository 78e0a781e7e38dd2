"""MocapSensor: ports, sample-and-hold at the mocap rate in a Simulator,
the statistics of its noise, dropouts and stray points, and seeding: a
frame's noise depends on the seed and the frame alone."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.scenario import MocapParams
from quadbat_drake.sensors.mocap_sensor import (
    _STRAY_HEIGHT,
    NOISE_BLOCK,
    MocapSensor,
    PointFrame,
    static_markers,
)
from quadbat_drake.signals import (
    BALL_POSITION,
    POSE_VALUES,
    QUADROTOR_POSE,
    QuadrotorPose,
    size,
)

PARAMS = MocapParams()
# Noise only: every frame sees the quadrotor and the ball, nothing else.
CLEAN = dataclasses.replace(PARAMS, dropout_probability=0.0,
                            static_markers=0, reflections_per_frame=0.0)
FRAMES = 2000  # frames per statistics test
QUADROTOR_STATE = np.array([0.2, -0.1, 0.8, 0.05, -0.03, 1.2,
                            0.5, 0.0, -0.2, 0.1, 0.0, 0.3])
BALL_STATE = np.array([0.3, -0.2, 1.0, 1.0, 2.0, 3.0])


def _sensor(params=PARAMS, seed=7):
    return MocapSensor(params, seed)


def _frames(sensor, frames=FRAMES, quadrotor=QUADROTOR_STATE,
            ball=BALL_STATE):
    """(poses (frames, 8), [PointFrame]) of frames 0..frames-1 of a fixed
    true state."""
    period = 1.0 / sensor.params.rate
    captured = [sensor.capture(k * period, quadrotor, ball)
                for k in range(frames)]
    return (np.array([pose for pose, _ in captured]),
            [points for _, points in captured])


def _ball_index(frame, ball=BALL_STATE, radius=0.005):
    """Index of the frame's points within `radius` of the true ball (10
    position_noise sigmas, while strays are uniform over metres), or None.
    """
    distances = np.linalg.norm(frame.points - ball[BALL_POSITION], axis=1)
    close = np.nonzero(distances < radius)[0]
    assert len(close) <= 1
    return int(close[0]) if len(close) else None


# --- structure --------------------------------------------------------------

def test_ports():
    sensor = _sensor()
    assert sensor.num_input_ports() == 2
    assert sensor.GetInputPort("quadrotor_state").size() == 12
    assert sensor.GetInputPort("ball_state").size() == 6
    assert sensor.num_output_ports() == 2
    assert sensor.GetOutputPort("quadrotor_pose").size() \
        == size(QuadrotorPose) == 8
    context = sensor.CreateDefaultContext()
    default = sensor.GetOutputPort("points").Eval(context)
    assert isinstance(default, PointFrame)
    assert default.points.shape == (0, 3)
    assert context.num_discrete_state_groups() == 1
    assert context.num_abstract_states() == 1
    # Before the first capture the pose is an invalid frame (zeros), not
    # BasicVector's default NaNs.
    pose = sensor.GetOutputPort("quadrotor_pose").Eval(context)
    np.testing.assert_array_equal(pose, np.zeros(size(QuadrotorPose)))


# --- sampling in a Simulator -------------------------------------------------

def _true_states(duration=0.2):
    """A quadrotor and a ball moving linearly in every coordinate, so that
    a value held from the wrong instant is visibly off."""
    times = [0.0, duration]
    quadrotor = np.stack([QUADROTOR_STATE,
                          QUADROTOR_STATE + np.linspace(0.3, 1.4, 12)], 1)
    ball = np.stack([BALL_STATE, BALL_STATE + [1.0, -2.0, 3.0, 0, 0, 0]], 1)
    return (PiecewisePolynomial.FirstOrderHold(times, quadrotor),
            PiecewisePolynomial.FirstOrderHold(times, ball))


def test_samples_and_holds_at_the_mocap_rate():
    """With noise off, the pose and the ball point between frames k and k+1
    are exactly the true state at k / rate, stamped k / rate; the state
    at the current time differs by (velocity x elapsed), so a sensor that
    passed the input through (or sampled late) would fail."""
    params = dataclasses.replace(CLEAN, position_noise=0.0,
                                 attitude_noise=0.0)
    quadrotor, ball = _true_states()
    builder = DiagramBuilder()
    sensor = builder.AddSystem(MocapSensor(params, 0))
    quadrotor_source = builder.AddSystem(TrajectorySource(quadrotor))
    ball_source = builder.AddSystem(TrajectorySource(ball))
    builder.Connect(quadrotor_source.get_output_port(),
                    sensor.GetInputPort("quadrotor_state"))
    builder.Connect(ball_source.get_output_port(),
                    sensor.GetInputPort("ball_state"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    period = 1.0 / params.rate
    held = []
    for k in range(12):
        frame = []
        for fraction in (0.1, 0.5, 0.9):
            t = (k + fraction) * period
            simulator.AdvanceTo(t)
            context = sensor.GetMyContextFromRoot(simulator.get_context())
            pose = sensor.GetOutputPort("quadrotor_pose").Eval(context)
            points = sensor.GetOutputPort("points").Eval(context)
            # Float times: Drake's k * period may differ from k / rate in
            # the last bit.
            frame_pose = QuadrotorPose(pose)
            assert frame_pose.time == pytest.approx(k / params.rate,
                                                    abs=1e-12)
            assert points.capture_time == frame_pose.time
            assert frame_pose.valid == 1.0
            np.testing.assert_allclose(
                pose[POSE_VALUES],
                quadrotor.value(k * period).ravel()[QUADROTOR_POSE],
                atol=1e-12)
            np.testing.assert_allclose(
                points.points,
                [ball.value(k * period).ravel()[BALL_POSITION]], atol=1e-12)
            frame.append(pose.copy())
        assert all(np.array_equal(frame[0], f) for f in frame)
        held.append(frame[0])
    # The true state moved between frames, and so did the held pose.
    assert np.all(np.diff(QuadrotorPose(np.array(held).T).x) > 0)


# --- noise ----------------------------------------------------------------

def test_pose_and_ball_noise_statistics():
    """Over 2000 frames the sample mean of N(0, s^2) has sd s / sqrt(2000)
    = 0.022 s (bound 4 sd: 0.09 s) and the sample sd has relative sd
    1 / sqrt(2 * 2000) = 1.6 % (bound 5 %, about 3 sd, per axis)."""
    poses, frames = _frames(_sensor(CLEAN))
    assert np.all(QuadrotorPose(poses.T).valid == 1.0)
    errors = poses[:, POSE_VALUES] - QUADROTOR_STATE[QUADROTOR_POSE]
    ball = np.array([f.points[0] for f in frames]) - BALL_STATE[BALL_POSITION]
    assert all(len(f.points) == 1 for f in frames)
    sigmas = np.array([PARAMS.position_noise] * 3
                      + [PARAMS.attitude_noise] * 3)
    for measured, sigma in ((errors, sigmas),
                            (ball, sigmas[:3])):
        mean_bound = 4 * sigma / np.sqrt(FRAMES)
        assert np.all(np.abs(measured.mean(axis=0)) < mean_bound)
        np.testing.assert_allclose(measured.std(axis=0), sigma, rtol=0.05)
    # The streams are independent: sample correlations have sd
    # 1 / sqrt(2000) = 0.022 (bound 4 sd).
    correlation = np.corrcoef(np.hstack([errors, ball]).T)
    off_diagonal = correlation[~np.eye(9, dtype=bool)]
    assert np.all(np.abs(off_diagonal) < 4 / np.sqrt(FRAMES))


def test_the_ball_has_its_own_noise_when_set():
    """mocap.ball_position_noise sets the ball's noise alone (here 4 times
    the pose's position noise: the sample sd within 5 %), and the pose's
    noise is the same draw as without it; unset, the ball takes
    position_noise."""
    assert CLEAN.ball_noise() == CLEAN.position_noise
    own = dataclasses.replace(CLEAN, ball_position_noise=0.002)
    poses, frames = _frames(_sensor(own))
    ball = np.array([f.points[0] for f in frames]) - BALL_STATE[BALL_POSITION]
    np.testing.assert_allclose(ball.std(axis=0), 0.002, rtol=0.05)
    plain, _ = _frames(_sensor(CLEAN))
    np.testing.assert_array_equal(poses, plain)


def test_same_seed_same_frames_different_seed_different_noise():
    poses, frames = _frames(_sensor(seed=3), frames=50)
    again, frames_again = _frames(_sensor(seed=3), frames=50)
    np.testing.assert_array_equal(poses, again)
    for a, b in zip(frames, frames_again):
        assert a.capture_time == b.capture_time
        np.testing.assert_array_equal(a.points, b.points)
    other, _ = _frames(_sensor(seed=4), frames=50)
    valid = (QuadrotorPose(poses.T).valid == 1) \
        & (QuadrotorPose(other.T).valid == 1)
    assert valid.sum() > 40
    assert np.all(poses[valid][:, POSE_VALUES]
                  != other[valid][:, POSE_VALUES])
    assert not np.array_equal(static_markers(PARAMS, 3),
                              static_markers(PARAMS, 4))


def test_a_frame_depends_on_its_time_not_on_the_call_order():
    """The Context alone fixes a frame: capturing frame 5 before or after
    other frames gives the same result (the noise is tabled by frame)."""
    sensor = _sensor()
    t = 5 / PARAMS.rate
    first, first_points = sensor.capture(t, QUADROTOR_STATE, BALL_STATE)
    _frames(sensor, frames=20)
    second, second_points = sensor.capture(t, QUADROTOR_STATE, BALL_STATE)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first_points.points, second_points.points)


# --- dropout ----------------------------------------------------------------

def test_dropout_fraction():
    """Binomial(2000, 0.2): the fraction has sd sqrt(0.2 * 0.8 / 2000) =
    0.009 (bound 4 sd: 0.036); the quadrotor and the ball drop out
    independently, both together with fraction 0.04, sd 0.0044 (bound
    0.018)."""
    p = 0.2
    params = dataclasses.replace(CLEAN, dropout_probability=p)
    poses, frames = _frames(_sensor(params))
    pose_lost = QuadrotorPose(poses.T).valid == 0.0
    ball_lost = np.array([_ball_index(f) is None for f in frames])
    assert set(np.unique(QuadrotorPose(poses.T).valid)) == {0.0, 1.0}
    bound = 4 * np.sqrt(p * (1 - p) / FRAMES)
    assert abs(pose_lost.mean() - p) < bound
    assert abs(ball_lost.mean() - p) < bound
    assert abs((pose_lost & ball_lost).mean() - p * p) < 0.018
    # A dropped pose carries no measurement but still its capture time.
    assert np.all(poses[pose_lost][:, POSE_VALUES] == 0.0)
    np.testing.assert_allclose(QuadrotorPose(poses.T).time,
                               np.arange(FRAMES) / PARAMS.rate)


def test_no_dropout_with_probability_zero():
    poses, frames = _frames(_sensor(CLEAN))
    assert np.all(QuadrotorPose(poses.T).valid == 1.0)
    assert all(_ball_index(f) is not None for f in frames)


# --- stray points ------------------------------------------------------------

def _inside_spread_box(points, params):
    spread = params.stray_spread
    return (np.all(np.abs(points[:, :2]) <= spread)
            and np.all(points[:, 2] >= _STRAY_HEIGHT[0])
            and np.all(points[:, 2] <= _STRAY_HEIGHT[1]))


def test_static_markers_are_the_same_in_every_frame():
    params = dataclasses.replace(PARAMS, dropout_probability=0.0,
                                 static_markers=5,
                                 reflections_per_frame=0.0)
    sensor = _sensor(params)
    markers = static_markers(params, sensor.default_seed)
    assert markers.shape == (5, 3)
    assert _inside_spread_box(markers, params)
    _, frames = _frames(sensor, frames=200)
    for frame in frames:
        ball = _ball_index(frame)
        strays = np.delete(frame.points, ball, axis=0)
        # The same rows in some order.
        np.testing.assert_array_equal(
            strays[np.lexsort(strays.T)], markers[np.lexsort(markers.T)])


def test_reflections_vary_per_frame_with_poisson_counts():
    """Poisson(2) counts over 2000 frames: the sample mean has sd
    sqrt(2 / 2000) = 0.032 (bound 4 sd: 0.13) and the sample variance
    has sd sqrt((lambda + 2 lambda^2) / 2000) = 0.07 (bound 0.3)."""
    rate = 2.0
    params = dataclasses.replace(PARAMS, dropout_probability=0.0,
                                 static_markers=2,
                                 reflections_per_frame=rate)
    sensor = _sensor(params)
    _, frames = _frames(sensor)
    counts, reflections = [], []
    for frame in frames:
        points = np.delete(frame.points, _ball_index(frame), axis=0)
        is_static = (points[:, None, :]
                     == static_markers(params, sensor.default_seed)[None]
                     ).all(-1).any(-1)
        assert is_static.sum() == 2
        counts.append(int((~is_static).sum()))
        reflections.append(points[~is_static])
    counts = np.array(counts)
    assert abs(counts.mean() - rate) < 0.13
    assert abs(counts.var() - rate) < 0.3
    everything = np.concatenate(reflections)
    assert _inside_spread_box(everything, params)
    # Fresh every frame: no reflection ever repeats.
    assert len(np.unique(everything, axis=0)) == len(everything)


def test_ball_point_is_at_the_ball_and_the_order_is_shuffled():
    """With 3 static markers and no reflections each frame has 4 points;
    shuffled, the ball is at each index in a quarter of the frames (sd
    sqrt(0.25 * 0.75 / 2000) = 0.01, bound 0.04)."""
    params = dataclasses.replace(PARAMS, dropout_probability=0.0,
                                 static_markers=3,
                                 reflections_per_frame=0.0)
    _, frames = _frames(_sensor(params))
    indices = np.array([_ball_index(f) for f in frames])
    assert all(len(f.points) == 4 for f in frames)
    ball = np.array([f.points[i] for f, i in zip(frames, indices)])
    # Within 5 sd of position_noise per axis.
    assert np.all(np.abs(ball - BALL_STATE[BALL_POSITION])
                  < 5 * PARAMS.position_noise)
    fractions = np.bincount(indices, minlength=4) / FRAMES
    np.testing.assert_allclose(fractions, 0.25, atol=0.04)


# --- duration ----------------------------------------------------------------

def test_the_noise_does_not_depend_on_how_long_the_sensor_runs():
    """Frames are drawn in blocks keyed by (seed, block), so a frame far
    past any duration is drawn too, equal to itself whatever came before,
    and a frame before the start is an error."""
    t = 3 * NOISE_BLOCK / PARAMS.rate + 7 / PARAMS.rate
    first = _sensor().capture(t, QUADROTOR_STATE, BALL_STATE)
    sensor = _sensor()
    _frames(sensor, frames=NOISE_BLOCK + 5)
    again = sensor.capture(t, QUADROTOR_STATE, BALL_STATE)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1].points, again[1].points)
    with pytest.raises(ValueError, match="before the start"):
        sensor.capture(-1 / PARAMS.rate, QUADROTOR_STATE, BALL_STATE)


def test_the_seed_is_a_parameter_of_the_context():
    """set_seed on a Context changes the draw as a new sensor would."""
    sensor = _sensor(seed=7)
    context = sensor.CreateDefaultContext()
    assert sensor.seed(context) == 7
    sensor.set_seed(context, 4)
    assert sensor.seed(context) == 4
    np.testing.assert_array_equal(
        sensor.capture(0.1, QUADROTOR_STATE, BALL_STATE, seed=4)[0],
        _sensor(seed=4).capture(0.1, QUADROTOR_STATE, BALL_STATE)[0])


# Two vehicles (passing) ----------------------------------------------

TWO = ("quadrotor_a", "quadrotor_b")
OTHER_STATE = QUADROTOR_STATE + np.r_[2.0, np.zeros(11)]


def test_two_vehicles_have_ports_of_their_own():
    sensor = MocapSensor(PARAMS, 7, vehicles=TWO)
    assert [sensor.get_input_port(i).get_name()
            for i in range(sensor.num_input_ports())] == [
        "quadrotor_a_state", "quadrotor_b_state", "ball_state"]
    assert [sensor.get_output_port(i).get_name()
            for i in range(sensor.num_output_ports())] == [
        "quadrotor_a_pose", "quadrotor_b_pose", "points"]


def test_the_first_vehicle_is_seen_as_alone_and_the_second_apart():
    """The first vehicle's poses and the points are a one-vehicle
    sensor's, bit for bit; the second vehicle's noise has the same
    spread, drawn apart (uncorrelated with the first's), and its own
    dropouts."""
    one = _sensor(PARAMS)
    two = MocapSensor(PARAMS, 7, vehicles=TWO)
    period = 1.0 / PARAMS.rate
    frames = [(one.capture(k * period, QUADROTOR_STATE, BALL_STATE),
               two.capture_all(k * period, [QUADROTOR_STATE, OTHER_STATE],
                               BALL_STATE)) for k in range(FRAMES)]
    for (pose, points), ((a, b), both) in frames:
        np.testing.assert_array_equal(pose, a)
        np.testing.assert_array_equal(points.points, both.points)
    a = np.array([a for _, ((a, _), _) in frames])
    b = np.array([b for _, ((_, b), _) in frames])
    seen = (a[:, 0] == 1) & (b[:, 0] == 1)
    errors_a = a[seen][:, POSE_VALUES] - QUADROTOR_STATE[QUADROTOR_POSE]
    errors_b = b[seen][:, POSE_VALUES] - OTHER_STATE[QUADROTOR_POSE]
    np.testing.assert_allclose(errors_b[:, 0].std(), PARAMS.position_noise,
                               rtol=0.1)
    assert abs(np.corrcoef(errors_a[:, 0], errors_b[:, 0])[0, 1]) < 0.1
    assert not np.array_equal(a[:, 0], b[:, 0])  # dropouts apart
