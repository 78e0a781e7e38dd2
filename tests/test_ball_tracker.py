"""BallTracker (Algorithm 1 with an EKF on Eq. 31 and the drag
coefficient) on synthetic mocap frames, PerfectBallTracker, and the
uncertainty of crossing_prediction. Identifying a drag coefficient other
than the model's: tests/test_drag_identification.py.

Throws are integrated with plants/ball_model.propagate (drag), sampled
at the mocap rate, with seeded Gaussian noise of mocap.position_noise.
The frames are fed to BallTracker.process_frame directly (fast); one test
runs the same frames through a Drake Simulator."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from quadbat_drake.estimators.ball_tracker import (
    DRAG_COEFFICIENT,
    BallTracker,
    TrackerState,
    crossing_prediction,
)
from quadbat_drake.estimators.perfect_ball_tracker import PerfectBallTracker
from quadbat_drake.planning.ball_flight import velocity_to_reach
from quadbat_drake.plants.ball_model import (
    predict_plane_crossing,
    propagate,
    with_drag_coefficient,
)
from quadbat_drake.scenario import GRAVITY, Scenario
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    ESTIMATE_STATE,
    ESTIMATE_STD,
    PREDICTION_POSITION,
    PREDICTION_VELOCITY,
    BallEstimate,
    Prediction,
    size,
)

SCENARIO = Scenario()
BALL = SCENARIO.ball
HEIGHT = SCENARIO.batting.height


def _tracker(scenario):
    return BallTracker(scenario.ball, scenario.batting.height,
                       scenario.mocap, scenario.estimator)
DT = 1.0 / SCENARIO.mocap.rate  # s, 5 ms between frames
NOISE = SCENARIO.mocap.position_noise  # m, 0.5 mm
PARAMS = SCENARIO.estimator
FRAMES = 121  # 0.6 s of flight, well before the crossing at about 1.2 s
# Static markers as MocapSensor places them (|x|, |y| <= 1.5, 0 <= z <= 2.5),
# all more than 0.2 m from the default throw's first 0.6 s.
STRAYS = np.array([[1.2, -1.0, 0.3], [-1.4, 1.3, 2.2], [0.9, 1.1, 1.6],
                   [-0.3, -1.2, 0.1], [1.4, 0.2, 2.4]])


def _flight(position=BALL.initial_position, velocity=BALL.initial_velocity,
            frames=FRAMES):
    """True [p, v] at the capture times k DT (Eq. 31 with drag)."""
    p, v = np.array(position, float), np.array(velocity, float)
    states = []
    for _ in range(frames):
        states.append(np.concatenate([p, v]))
        p, v = propagate(p, v, DT, BALL)
    return np.array(states)


def _noisy(states, seed):
    rng = np.random.default_rng(seed)
    return states[:, BALL_POSITION] + rng.normal(0.0, NOISE, (len(states), 3))


def _run(tracker, frames):
    """TrackerState after each frame; frames[k] holds frame k's points."""
    state = TrackerState(-1.0, np.zeros((0, 3)), ())
    history = []
    for k, points in enumerate(frames):
        state = tracker.process_frame(
            state, PointFrame(k * DT, np.asarray(points).reshape(-1, 3)))
        history.append(state)
    return history


def _true_crossing(state, t):
    """(absolute time, position) of the true state's plane crossing."""
    crossing = predict_plane_crossing(state[BALL_POSITION],
                                      state[BALL_VELOCITY], HEIGHT, BALL)
    return t + crossing.time, crossing.position


def _errors(track, state, t):
    """(horizontal error, time error, position std, time std) of a
    trajectory's crossing prediction against the truth at time t."""
    prediction = Prediction(crossing_prediction(
        track.mean, track.covariance, track.time, HEIGHT, BALL))
    assert prediction.valid == 1.0
    time, position = _true_crossing(state, t)
    return (np.linalg.norm(prediction[PREDICTION_POSITION][:2]
                           - position[:2]),
            prediction.time - time, prediction.position_std,
            prediction.time_std)


def _labels(history):
    """Every label that ever appeared, with its first and last frame and
    its largest sample count."""
    seen = {}
    for k, state in enumerate(history):
        for track in state.trajectories:
            first, _, samples = seen.get(track.label, (k, k, 0))
            seen[track.label] = (first, k, max(samples, track.samples))
    return seen


def _same_tracks(a: TrackerState, b: TrackerState) -> bool:
    return len(a.trajectories) == len(b.trajectories) and all(
        x.label == y.label and x.samples == y.samples
        and x.missing == y.missing and np.array_equal(x.mean, y.mean)
        and np.array_equal(x.covariance, y.covariance)
        for x, y in zip(a.trajectories, b.trajectories))


def test_structure():
    """Ports by name and size and one abstract state (the update's timing,
    every 1/mocap.rate s from 0, is checked through a Simulator below)."""
    tracker = _tracker(SCENARIO)
    assert tracker.num_input_ports() == 1
    assert tracker.GetInputPort("points") is not None
    assert tracker.GetOutputPort("ball_estimate").size() \
        == size(BallEstimate)
    assert tracker.GetOutputPort("prediction").size() == size(Prediction)
    context = tracker.CreateDefaultContext()
    assert context.num_abstract_states() == 1
    assert context.num_continuous_states() == 0
    assert context.num_discrete_state_groups() == 0


def test_converges_on_noisy_throws():
    """Ten seeded noisy throws. From 0.3 s on the chosen trajectory's
    crossing is within 3 reported standard deviations and within 5 cm /
    5 ms of the truth (the racket is 6.5 cm in radius). 3 sigma: the
    filter is conservative here (the truth has no process noise; over 30
    seeds the RMS error was about 0.6 sigma), so 3 sigma fails only for a
    biased or overconfident filter. The estimated state is within 4 sigma
    of the truth at every check, and so is the drag coefficient (the
    model's, the ball's here). The reported prediction std falls
    strictly with time (shorter horizon), the velocity std far below its
    value at the start (0.15 m/s from one pair of points), and the RMS
    error over the seeds at 0.5 s is below the one at 0.05 s."""
    tracker = _tracker(SCENARIO)
    truth = _flight()
    checks = (10, 20, 40, 60, 100)  # frames: 0.05 to 0.5 s
    table = np.zeros((10, len(checks), 4))
    velocity_std = np.zeros((10, len(checks)))
    for seed in range(10):
        history = _run(tracker, [p[None] for p in _noisy(truth, seed)])
        for j, k in enumerate(checks):
            track = tracker.chosen(history[k])
            assert track.label == 0 and len(history[k].trajectories) == 1
            table[seed, j] = _errors(track, truth[k], k * DT)
            std = np.sqrt(np.diag(track.covariance))
            np.testing.assert_array_less(
                np.abs(track.mean - np.r_[truth[k], BALL.drag_coefficient]),
                4 * std)
            velocity_std[seed, j] = std[BALL_VELOCITY].max()
    rms_position = np.sqrt(np.mean(table[:, :, 0]**2, axis=0))
    rms_time = np.sqrt(np.mean(table[:, :, 1]**2, axis=0))
    print("\nt (s)  RMS pos (mm)  pos std (mm)  RMS time (ms)  time std (ms)"
          "  vel std (m/s)")
    for j, k in enumerate(checks):
        print(f"{k * DT:5.2f} {1e3 * rms_position[j]:11.2f} "
              f"{1e3 * table[0, j, 2]:12.2f} {1e3 * rms_time[j]:13.3f} "
              f"{1e3 * table[0, j, 3]:13.3f} {velocity_std[0, j]:13.4f}")
    late = table[:, 3:]  # 0.3 s and 0.5 s
    assert np.all(late[..., 0] < 3 * late[..., 2])
    assert np.all(np.abs(late[..., 1]) < 3 * late[..., 3])
    assert np.all(late[..., 0] < 0.05)
    assert np.all(np.abs(late[..., 1]) < 0.005)
    assert np.all(np.diff(table[:, :, 2], axis=1) < 0)
    assert np.all(np.diff(table[:, :, 3], axis=1) < 0)
    assert np.all(velocity_std < 0.2 * 0.15)
    assert rms_position[-1] < rms_position[0]
    assert rms_time[-1] < rms_time[0]


def test_ignores_static_markers():
    """Five fixed points (exact, as MocapSensor makes its static markers)
    never move between frames, so they are never in the annulus of one
    another: no trajectory but the ball's is ever created, and the ball's
    trajectory is bit-identical to the run without them. Without a ball
    nothing is ever tracked."""
    tracker = _tracker(SCENARIO)
    truth = _flight()
    balls = _noisy(truth, 0)
    rng = np.random.default_rng(1)
    frames = [rng.permutation(np.vstack([STRAYS, ball[None]]))
              for ball in balls]
    history = _run(tracker, frames)
    clean = _run(tracker, [ball[None] for ball in balls])
    assert set(_labels(history)) == {0}
    for with_strays, alone in zip(history, clean):
        assert _same_tracks(with_strays, alone)
    assert tracker.chosen(history[-1]).label == 0
    assert all(not state.trajectories
               for state in _run(tracker, [STRAYS] * 40))


def test_neighbouring_static_markers_start_no_trajectory():
    """Two static markers 5 cm apart lie in each other's annulus (0.5 to
    15 m/s times 5 ms: 2.5 to 75 mm); each stayed where it was, so neither
    starts a trajectory, in any frame."""
    markers = np.array([[0.5, 0.5, 1.0], [0.55, 0.5, 1.0]])
    gap = np.linalg.norm(markers[1] - markers[0])
    params = SCENARIO.estimator
    assert params.min_ball_speed * DT < gap < params.max_ball_speed * DT
    assert all(not state.trajectories
               for state in _run(_tracker(SCENARIO), [markers] * 40))


def test_jittering_static_markers_do_not_displace_the_ball():
    """Real static markers jitter by the mocap noise; their gap between
    two frames then exceeds the annulus' inner radius (min_ball_speed DT
    = 2.5 mm, about 3.5 noise sigmas of the gap) now and then, and such a
    pair starts a trajectory. Such trajectories can live long enough to be
    confirmed (a limitation; the numbers are printed), but they never
    claim the ball's point nor outrank the ball's older trajectory,
    so the chosen trajectory and its prediction are exactly those of the
    run without markers."""
    tracker = _tracker(SCENARIO)
    balls = _noisy(_flight(), 0)
    rng = np.random.default_rng(7)
    jitter = rng.normal(0.0, NOISE, (FRAMES, len(STRAYS), 3))
    frames = [rng.permutation(np.vstack([STRAYS + jitter[k], balls[k][None]]))
              for k in range(FRAMES)]
    history = _run(tracker, frames)
    clean = _run(tracker, [ball[None] for ball in balls])
    labels = _labels(history)
    confirmed = sum(n >= PARAMS.confirm_samples for _, _, n in labels.values())
    print(f"\n{len(labels) - 1} stray trajectories started, "
          f"{confirmed - 1} confirmed")
    for k in range(10, FRAMES):
        chosen = tracker.chosen(history[k])
        reference = clean[k].trajectories[0]
        assert chosen.label == reference.label
        np.testing.assert_array_equal(chosen.mean, reference.mean)


@pytest.mark.parametrize("dropped", [4, 5])
def test_survives_dropout_bursts(dropped):
    """The ball missing from `dropped` <= max_missed_frames (5) frames in
    a row: the same trajectory (label 0) coasts, counting the misses, and
    takes the ball again when it reappears; no second trajectory is
    started. On its return, 10 frames later and at 0.6 s its crossing is
    within 3 sigma (as in the convergence test) of the truth."""
    assert dropped <= PARAMS.max_missed_frames
    tracker = _tracker(SCENARIO)
    truth = _flight()
    balls = _noisy(truth, 2)
    gap = range(40, 40 + dropped)
    history = _run(tracker, [np.zeros((0, 3)) if k in gap else ball[None]
                             for k, ball in enumerate(balls)])
    assert set(_labels(history)) == {0}
    assert history[gap[-1]].trajectories[0].missing == dropped
    back = gap[-1] + 1
    track = history[back].trajectories[0]
    assert track.missing == 0 and track.samples == back + 1 - dropped
    for k in (back, back + 10, FRAMES - 1):
        track = tracker.chosen(history[k])
        position_error, time_error, position_std, time_std = _errors(
            track, truth[k], k * DT)
        assert position_error < 3 * position_std
        assert abs(time_error) < 3 * time_std


@pytest.mark.parametrize("dropped", [6, 7])
def test_long_dropout_restarts_the_trajectory(dropped):
    """Missing more than max_missed_frames (5) frames in a row removes the
    trajectory on the 6th miss (Algorithm 1, lines 13-15); nothing is
    predicted until a new one is confirmed. The ball's first frame back
    has no partner in the previous frame (the ball was not in it), so the
    new trajectory (label 1) starts on the second frame back with 2
    samples and is chosen confirm_samples - 2 = 8 frames later, with a
    good prediction again."""
    assert dropped > PARAMS.max_missed_frames
    tracker = _tracker(SCENARIO)
    truth = _flight()
    balls = _noisy(truth, 3)
    start = 40
    gap = range(start, start + dropped)
    history = _run(tracker, [np.zeros((0, 3)) if k in gap else ball[None]
                             for k, ball in enumerate(balls)])
    removed = start + PARAMS.max_missed_frames
    assert history[removed - 1].trajectories[0].label == 0
    assert history[removed].trajectories == ()
    back = start + dropped
    assert history[back].trajectories == ()
    (track,) = history[back + 1].trajectories
    assert track.label == 1 and track.samples == 2
    confirmed = back + 1 + PARAMS.confirm_samples - 2
    for k in range(removed, confirmed):
        assert tracker.chosen(history[k]) is None
    assert tracker.chosen(history[confirmed]).label == 1
    labels = _labels(history)
    assert set(labels) == {0, 1} and labels[0][1] == removed - 1
    for k in (confirmed, FRAMES - 1):
        position_error, time_error, position_std, time_std = _errors(
            tracker.chosen(history[k]), truth[k], k * DT)
        assert position_error < 3 * position_std
        assert abs(time_error) < 3 * time_std


def test_keeps_two_thrown_balls_apart():
    """Two simultaneous throws from 2.5 m apart whose paths cross: ball B
    is aimed to pass 2 cm above ball A at t = 0.35 s (their horizontal
    paths cross there), some 7 gate radii (5 sigma of a 0.53 mm
    innovation) apart. Both get a confirmed trajectory, each label
    follows one ball from its start to the end (no swap at the close
    pass), no third trajectory appears, and each prediction is within 3
    sigma of its own ball's crossing."""
    tracker = _tracker(SCENARIO)
    a = _flight()
    meet = 70  # frame of the close pass
    start_b = np.array([1.0, -1.5, 1.0])
    b = _flight(start_b, velocity_to_reach(
        start_b, a[meet, :3] + [0.0, 0.0, 0.02], meet * DT, BALL))
    distance = np.linalg.norm(a[:, :3] - b[:, :3], axis=1)
    assert distance.min() == pytest.approx(0.02, abs=1e-4)
    points_a, points_b = _noisy(a, 4), _noisy(b, 5)
    rng = np.random.default_rng(6)
    history = _run(tracker, [rng.permutation(np.stack(pair))
                             for pair in zip(points_a, points_b)])
    labels = _labels(history)
    assert set(labels) == {0, 1}
    assert all(first == 1 and last == FRAMES - 1
               for first, last, _ in labels.values())
    owner = {}
    for k in range(1, FRAMES):
        for track in history[k].trajectories:
            p = track.mean[BALL_POSITION]
            d_a = np.linalg.norm(p - a[k, BALL_POSITION])
            d_b = np.linalg.norm(p - b[k, BALL_POSITION])
            assert min(d_a, d_b) < 0.003  # on one ball, within the gate
            ball = "a" if d_a < d_b else "b"
            assert owner.setdefault(track.label, ball) == ball
    assert sorted(owner.values()) == ["a", "b"]
    for k in (60, meet + 1, FRAMES - 1):
        for track in history[k].trajectories:
            assert track.samples >= PARAMS.confirm_samples
            truth = a if owner[track.label] == "a" else b
            position_error, time_error, position_std, time_std = _errors(
                track, truth[k], k * DT)
            assert position_error < 3 * position_std
            assert abs(time_error) < 3 * time_std


def test_rejects_non_finite_points():
    """NaN and inf rows among the points, in varying number and order, are
    dropped before anything else: every TrackerState is bit-identical to
    the clean run and previous_points stays finite. A frame with only
    non-finite points counts as a missed frame, and tracking resumes."""
    tracker = _tracker(SCENARIO)
    balls = _noisy(_flight(), 0)
    bad = np.array([[np.nan, 0.0, 1.0], [np.inf, 0.0, 0.0],
                    [0.0, -np.inf, 1.0], [np.nan, np.nan, np.nan]])
    clean = _run(tracker, [ball[None] for ball in balls])
    dirty = _run(tracker, [np.vstack([bad[:1 + k % 4], ball[None],
                                      bad[k % 2:]])
                           for k, ball in enumerate(balls)])
    for a, b in zip(clean, dirty):
        assert _same_tracks(a, b)
        assert np.isfinite(b.previous_points).all()
    blind = _run(tracker, [bad if k == 50 else ball[None]
                           for k, ball in enumerate(balls)])
    assert blind[50].trajectories[0].missing == 1
    assert blind[50].previous_points.shape == (0, 3)
    assert blind[51].trajectories[0].missing == 0
    assert set(_labels(blind)) == {0}


@pytest.mark.parametrize("jump", [[0.3, 0.0, 0.0], [0.0, 0.0, -0.3]])
def test_single_outlier_jump_is_ignored(jump):
    """The ball's point displaced by 0.3 m in one frame lies far outside
    the gate (a few mm) and outside the annulus of every point of the
    previous frame (at most max_ball_speed DT = 7.5 cm): the trajectory
    counts one missed frame, no trajectory starts, and from one frame
    later on the prediction differs from the run without the outlier by
    less than a quarter of its std (one sample is missing, nothing else)."""
    tracker = _tracker(SCENARIO)
    balls = _noisy(_flight(), 0)
    clean = _run(tracker, [ball[None] for ball in balls])
    history = _run(tracker, [(ball + (jump if k == 50 else 0.0))[None]
                             for k, ball in enumerate(balls)])
    assert set(_labels(history)) == {0}
    assert history[50].trajectories[0].missing == 1
    for k in (51, 60, FRAMES - 1):
        with_jump = crossing_prediction(
            history[k].trajectories[0].mean,
            history[k].trajectories[0].covariance, k * DT, HEIGHT, BALL)
        reference = crossing_prediction(
            clean[k].trajectories[0].mean,
            clean[k].trajectories[0].covariance, k * DT, HEIGHT, BALL)
        assert np.linalg.norm(with_jump[PREDICTION_POSITION]
                              - reference[PREDICTION_POSITION]) \
            < 0.25 * Prediction(reference).position_std


def test_small_outlier_jump_starts_a_short_lived_trajectory():
    """A 4 cm jump is outside the gate but inside the annulus of the
    ball's previous point: it starts a trajectory (2 samples) whose next
    prediction is 4 cm off the ball, so it never takes another point and
    is removed after max_missed_frames misses, unconfirmed. The ball's
    trajectory stays the chosen one throughout."""
    tracker = _tracker(SCENARIO)
    balls = _noisy(_flight(), 0)
    history = _run(tracker, [(ball + ([0.04, 0.0, 0.0] if k == 50
                                      else 0.0))[None]
                             for k, ball in enumerate(balls)])
    labels = _labels(history)
    assert labels[1] == (50, 50 + PARAMS.max_missed_frames, 2)
    assert set(labels) == {0, 1}
    assert all(tracker.chosen(state).label == 0
               for state in history[PARAMS.confirm_samples:])


@pytest.mark.parametrize("speed, starts", [
    (0.4, False), (0.6, True),  # min_ball_speed 0.5 m/s: gap 2.5 mm
    (14.0, True), (16.0, False),  # max_ball_speed 15 m/s: gap 75 mm
])
def test_annulus_rule(speed, starts):
    """A noise-free point in straight-line motion at `speed` starts a
    trajectory only if its gap between frames is in the annulus
    [min_ball_speed, max_ball_speed] DT. When it does, the start is the
    pair's velocity moved from the midpoint to the new frame (+ a DT/2,
    a = -g) with the two-point covariance, and the drag coefficient's
    prior: the model's, std drag_coefficient_std times it, uncorrelated."""
    tracker = _tracker(SCENARIO)
    direction = np.array([2.0, -1.0, 2.0]) / 3.0
    velocity = speed * direction
    start = np.array([0.1, 0.2, 1.0])
    history = _run(tracker, [start + k * DT * velocity for k in range(20)])
    if not starts:
        assert all(not state.trajectories for state in history)
        return
    track = history[1].trajectories[0]
    assert track.samples == 2 and track.label == 0
    np.testing.assert_allclose(track.mean[BALL_POSITION],
                               start + DT * velocity, atol=1e-12)
    np.testing.assert_allclose(
        track.mean[BALL_VELOCITY], velocity + [0.0, 0.0, -0.5 * GRAVITY * DT],
        atol=1e-9)
    # Two-point covariance: var(p) = s^2, cov(p, v) = s^2 / DT,
    # var(v) = 2 s^2 / DT^2 plus (g DT)^2 for the model's own error.
    variance = NOISE**2
    expected = np.kron([[variance, variance / DT],
                        [variance / DT, 2 * variance / DT**2
                         + (GRAVITY * DT)**2]], np.eye(3))
    np.testing.assert_allclose(track.covariance[:6, :6], expected,
                               rtol=1e-12)
    assert track.mean[DRAG_COEFFICIENT] == BALL.drag_coefficient
    assert track.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT] == \
        pytest.approx((PARAMS.drag_coefficient_std
                       * BALL.drag_coefficient)**2, rel=1e-12)
    assert not track.covariance[DRAG_COEFFICIENT, :6].any()
    assert not track.covariance[:6, DRAG_COEFFICIENT].any()


def test_each_point_feeds_one_trajectory_most_samples_first():
    """Two trajectories on the same ball (the second a younger duplicate,
    same state) and one point inside both gates: the one with more
    samples takes it, the other counts a missed frame and, with no point
    left, is removed after max_missed_frames (it never shares a point)."""
    tracker = _tracker(SCENARIO)
    truth = _flight()
    balls = _noisy(truth, 0)
    history = _run(tracker, [ball[None] for ball in balls[:30]])
    (old,) = history[-1].trajectories
    young = dataclasses.replace(old, label=7, samples=12)
    state = dataclasses.replace(history[-1], trajectories=(young, old))
    for k in range(30, 30 + PARAMS.max_missed_frames + 1):
        state = tracker.process_frame(state, PointFrame(k * DT,
                                                        balls[k][None]))
        by_label = {track.label: track for track in state.trajectories}
        assert by_label[0].missing == 0 and by_label[0].samples == k + 1
        if k < 30 + PARAMS.max_missed_frames:
            assert by_label[7].missing == k - 29
            assert by_label[7].samples == 12
    assert set(by_label) == {0}


class _FrameSource(LeafSystem):
    """Emits PointFrame k of a list at time k DT (sample-and-hold)."""

    def __init__(self, frames):
        super().__init__()
        self._frames = frames
        self.DeclareAbstractOutputPort(
            "points", lambda: AbstractValue.Make(
                PointFrame(0.0, np.zeros((0, 3)))), self._calc)

    def _calc(self, context, output):
        k = min(int(np.floor(context.get_time() / DT + 1e-9)),
                len(self._frames) - 1)
        output.set_value(PointFrame(k * DT, self._frames[k]))


def test_outputs_through_a_drake_context():
    """The same frames through a Drake Simulator: the abstract state equals
    process_frame's; both outputs are zero before confirmation (9 samples
    at 0.04 s) and valid after; the estimate is the chosen trajectory
    moved to the context time (also between frames) with the std of its
    propagated covariance, within 4 sigma of the truth there, its drag
    coefficient and that one's std too, and the prediction is
    crossing_prediction of that state (with its drag coefficient)."""
    truth = _flight()
    frames = [p[None] for p in _noisy(truth, 0)]
    builder = DiagramBuilder()
    source = builder.AddSystem(_FrameSource(frames))
    tracker = builder.AddSystem(_tracker(SCENARIO))
    builder.Connect(source.get_output_port(), tracker.GetInputPort("points"))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    context = tracker.GetMyContextFromRoot(root)
    estimate_port = tracker.GetOutputPort("ball_estimate")
    prediction_port = tracker.GetOutputPort("prediction")
    history = _run(_tracker(SCENARIO), frames)

    simulator.AdvanceTo(0.0425)  # frames 0 to 8 (k DT, k = 0..8) processed
    assert _same_tracks(tracker.tracker_state(context), history[8])
    assert tracker.tracker_state(context).trajectories[0].samples == 9
    np.testing.assert_array_equal(estimate_port.Eval(context),
                                  np.zeros(size(BallEstimate)))
    np.testing.assert_array_equal(prediction_port.Eval(context),
                                  np.zeros(size(Prediction)))

    for t in (0.0475, 0.3, 0.3025):
        simulator.AdvanceTo(t)
        # Last frame processed: AdvanceTo(t) leaves the update at t itself
        # for the next step.
        k = int(np.ceil(t / DT - 1e-9)) - 1
        state = tracker.tracker_state(context)
        assert state.time == pytest.approx(k * DT)
        assert _same_tracks(state, history[k])
        estimate = BallEstimate(estimate_port.Eval(context))
        assert estimate.valid == 1.0
        track = state.trajectories[0]
        mean, cov = tracker._predict(track.mean, track.covariance,
                                     t - track.time)
        np.testing.assert_allclose(estimate[ESTIMATE_STATE], mean[:6],
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(estimate[ESTIMATE_STD],
                                   np.sqrt(np.diag(cov))[:6], rtol=1e-12)
        assert estimate.drag_coefficient == mean[DRAG_COEFFICIENT]
        assert estimate.drag_coefficient_std == pytest.approx(
            np.sqrt(cov[DRAG_COEFFICIENT, DRAG_COEFFICIENT]), rel=1e-12)
        assert 0 < estimate.drag_coefficient_std \
            < PARAMS.drag_coefficient_std * BALL.drag_coefficient
        assert abs(estimate.drag_coefficient - BALL.drag_coefficient) \
            < 4 * estimate.drag_coefficient_std
        p, v = propagate(truth[k, BALL_POSITION], truth[k, BALL_VELOCITY],
                         t - k * DT, BALL)
        np.testing.assert_array_less(
            np.abs(estimate[ESTIMATE_STATE] - np.concatenate([p, v])),
            4 * estimate[ESTIMATE_STD])
        np.testing.assert_allclose(
            prediction_port.Eval(context),
            crossing_prediction(mean, cov, t, HEIGHT, BALL), rtol=0,
            atol=1e-12)


def test_perfect_ball_tracker():
    """PerfectBallTracker: the estimate is the true state and the ball's
    drag coefficient, valid, with zero std; the prediction is
    crossing_prediction of the true state with zero covariance: the true
    crossing (at context time + crossing time) with zero std. A ball
    below the plane and falling has a valid estimate but no prediction."""
    tracker = PerfectBallTracker(BALL, HEIGHT)
    assert tracker.GetInputPort("ball_state").size() == 6
    context = tracker.CreateDefaultContext()
    state = _flight()[60]
    context.SetTime(0.3)
    tracker.GetInputPort("ball_state").FixValue(context, state)
    estimate = BallEstimate(
        tracker.GetOutputPort("ball_estimate").Eval(context))
    prediction = Prediction(tracker.GetOutputPort("prediction").Eval(context))
    assert estimate.valid == 1.0
    np.testing.assert_array_equal(estimate[ESTIMATE_STATE], state)
    np.testing.assert_array_equal(estimate[ESTIMATE_STD], np.zeros(6))
    assert estimate.drag_coefficient == BALL.drag_coefficient
    assert estimate.drag_coefficient_std == 0.0
    draggy = PerfectBallTracker(
        dataclasses.replace(BALL, drag_coefficient=0.6), HEIGHT)
    draggy_context = draggy.CreateDefaultContext()
    draggy.GetInputPort("ball_state").FixValue(draggy_context, state)
    assert BallEstimate(draggy.GetOutputPort("ball_estimate").Eval(
        draggy_context)).drag_coefficient == 0.6
    np.testing.assert_array_equal(
        prediction[:], crossing_prediction(state, np.zeros((6, 6)), 0.3,
                                           HEIGHT, BALL))
    crossing = predict_plane_crossing(state[BALL_POSITION],
                                      state[BALL_VELOCITY], HEIGHT, BALL)
    assert prediction.valid == 1.0
    assert prediction.time == pytest.approx(0.3 + crossing.time, abs=1e-12)
    np.testing.assert_allclose(prediction[PREDICTION_POSITION],
                               crossing.position, atol=1e-12)
    np.testing.assert_allclose(prediction[PREDICTION_VELOCITY],
                               crossing.velocity, atol=1e-12)
    assert prediction.position_std == 0.0
    assert prediction.time_std == 0.0

    tracker.GetInputPort("ball_state").FixValue(
        context, [0.0, 0.0, HEIGHT - 0.1, 1.0, 0.0, -2.0])
    assert BallEstimate(tracker.GetOutputPort("ball_estimate").Eval(
        context)).valid == 1.0
    np.testing.assert_array_equal(
        tracker.GetOutputPort("prediction").Eval(context),
        np.zeros(size(Prediction)))


def test_perfect_ball_tracker_ignores_the_held_ball():
    """The ball held at rest before its release (ball.release_time), even
    above the batting plane where a fall would cross it: no estimate and
    no prediction (zeros, invalid); the same ball moving at 1 mm/s is
    seen and predicted."""
    tracker = PerfectBallTracker(BALL, HEIGHT)
    context = tracker.CreateDefaultContext()
    context.SetTime(1.0)
    held = [-1.0, -1.0, HEIGHT + 0.4, 0.0, 0.0, 0.0]
    tracker.GetInputPort("ball_state").FixValue(context, held)
    np.testing.assert_array_equal(
        tracker.GetOutputPort("ball_estimate").Eval(context),
        np.zeros(size(BallEstimate)))
    np.testing.assert_array_equal(
        tracker.GetOutputPort("prediction").Eval(context),
        np.zeros(size(Prediction)))
    tracker.GetInputPort("ball_state").FixValue(
        context, [*held[:5], -0.001])
    assert BallEstimate(tracker.GetOutputPort("ball_estimate").Eval(
        context)).valid == 1.0
    assert Prediction(tracker.GetOutputPort("prediction").Eval(
        context)).valid == 1.0


def _crossing(x, ball):
    """[x_c, y_c, t_c] of predict_plane_crossing for a state [p, v] flown
    with `ball`'s drag, or [p, v, C_d] flown with C_d."""
    if len(x) > DRAG_COEFFICIENT:
        ball = with_drag_coefficient(ball, x[DRAG_COEFFICIENT])
    c = predict_plane_crossing(x[BALL_POSITION], x[BALL_VELOCITY], HEIGHT,
                               ball)
    return np.r_[c.position[:2], c.time]


def _crossing_jacobian(mean, ball, step=1e-5):
    """d[x_c, y_c, t_c]/d(mean) of predict_plane_crossing by central
    differences (mean: [p, v] or [p, v, C_d])."""
    J = np.zeros((3, len(mean)))
    for i in range(len(mean)):
        e = np.zeros(len(mean))
        e[i] = step
        J[:, i] = (_crossing(mean + e, ball)
                   - _crossing(mean - e, ball)) / (2 * step)
    return J


def _tracked(seed=0, frame=60):
    tracker = _tracker(SCENARIO)
    history = _run(tracker, [p[None] for p in _noisy(_flight(), seed)])
    return history[frame].trajectories[0]


def test_crossing_uncertainty_matches_monte_carlo():
    """crossing_prediction's stds (drag-free linearisation in [p, v],
    Simpson's rule for the drag coefficient) against 400 samples of the
    tracker's 7-state covariance at 0.3 s, each propagated by
    predict_plane_crossing with its own drag coefficient. Within 20%: the
    sample std of 400 draws is good to about 4% (1/sqrt(2N)), and the
    drag-free Jacobian overstates the sensitivities by a few % (drag
    slows the ball over the remaining 0.9 s; 3% with the default ball);
    the deterministic finite-difference Jacobian agrees within 10% for the
    same reason. The drag coefficient matters here: its std (6% of it at
    0.3 s) makes about half of the crossing's variance, and without its
    column the position std would be 25% short of the Monte Carlo one."""
    track = _tracked()
    prediction = Prediction(crossing_prediction(
        track.mean, track.covariance, track.time, HEIGHT, BALL))
    rng = np.random.default_rng(3)
    samples = rng.multivariate_normal(track.mean, track.covariance, 400)
    crossings = np.array([_crossing(s, BALL) for s in samples])
    mc_position = np.sqrt(crossings[:, 0].var(ddof=1)
                          + crossings[:, 1].var(ddof=1))
    mc_time = crossings[:, 2].std(ddof=1)
    J = _crossing_jacobian(track.mean, BALL)
    sigma = J @ track.covariance @ J.T
    fd_position, fd_time = np.sqrt(sigma[0, 0] + sigma[1, 1]), \
        np.sqrt(sigma[2, 2])
    # The same crossing with C_d taken as known (its 6x6 part).
    known = Prediction(crossing_prediction(
        track.mean[:6], track.covariance[:6, :6], track.time, HEIGHT,
        with_drag_coefficient(BALL, track.mean[DRAG_COEFFICIENT])))
    print(f"\nposition std: linearised "
          f"{1e3 * prediction.position_std:.2f} mm "
          f"({1e3 * known.position_std:.2f} mm without C_d's), "
          f"Monte Carlo {1e3 * mc_position:.2f} mm, "
          f"finite differences {1e3 * fd_position:.2f} mm; "
          f"time std: {1e3 * prediction.time_std:.3f}, "
          f"{1e3 * mc_time:.3f}, {1e3 * fd_time:.3f} ms")
    assert prediction.position_std == pytest.approx(mc_position, rel=0.2)
    assert prediction.time_std == pytest.approx(mc_time, rel=0.2)
    assert prediction.position_std == pytest.approx(fd_position, rel=0.1)
    assert prediction.time_std == pytest.approx(fd_time, rel=0.1)
    assert known.position_std < 0.8 * mc_position


def test_crossing_uncertainty_is_exact_without_drag():
    """With no drag the linearisation is the ballistic Jacobian itself:
    its stds equal those of the finite-difference Jacobian of
    predict_plane_crossing to 1e-5 (finite-difference error), for a full,
    correlated covariance."""
    scenario = dataclasses.replace(
        SCENARIO, ball=dataclasses.replace(BALL, drag_coefficient=0.0))
    track = _tracked()
    mean = track.mean[:6]  # [p, v]: flown with scenario.ball's drag
    rng = np.random.default_rng(8)
    root = rng.normal(size=(6, 6)) * np.r_[[0.01] * 3, [0.05] * 3]
    covariance = root @ root.T + track.covariance[:6, :6]
    prediction = Prediction(crossing_prediction(
        mean, covariance, 0.0, scenario.batting.height, scenario.ball))
    J = _crossing_jacobian(mean, scenario.ball)
    sigma = J @ covariance @ J.T
    assert prediction.position_std == pytest.approx(
        np.sqrt(sigma[0, 0] + sigma[1, 1]), rel=1e-5)
    assert prediction.time_std == pytest.approx(np.sqrt(sigma[2, 2]),
                                                rel=1e-5)


def test_a_ball_keeps_its_trajectory_through_its_apex():
    """A ball thrown straight up (3 m/s, apex 0.46 m above its start) is
    slower than min_ball_speed for about 0.1 s around its apex; having
    flown more than FLOWN_DISTANCE from where it started, its trajectory
    stays chosen there (one label, no frame without a chosen trajectory
    once it is confirmed), and the estimate tracks the truth through
    it. Jittering static markers beside it are never chosen."""
    tracker = _tracker(SCENARIO)
    truth = _flight([0.0, 0.0, 0.6], [0.0, 0.0, 3.0], frames=120)
    slow = np.linalg.norm(truth[:, BALL_VELOCITY], axis=1) \
        < PARAMS.min_ball_speed
    assert slow.sum() >= 15  # 75 ms or more below the gate's speed
    balls = _noisy(truth, 3)
    rng = np.random.default_rng(4)
    frames = [np.vstack([STRAYS + rng.normal(0.0, NOISE, STRAYS.shape),
                         ball[None]]) for ball in balls]
    history = _run(tracker, frames)
    chosen = [tracker.chosen(state) for state in history]
    first = next(k for k, c in enumerate(chosen) if c is not None)
    assert first < 10
    assert all(c is not None for c in chosen[first:])
    assert {c.label for c in chosen[first:]} == {chosen[first].label}
    for k in np.nonzero(slow)[0]:
        np.testing.assert_allclose(chosen[k].mean[BALL_POSITION],
                                   truth[k, BALL_POSITION], atol=3e-3)
