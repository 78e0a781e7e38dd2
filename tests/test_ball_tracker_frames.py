"""BallTracker (estimators/ball_tracker.py) on frames that are hard to
associate: static markers (ignored, neighbouring, jittering), dropout
bursts and a long dropout, two thrown balls, non-finite points, outlier
jumps, the annulus rule, each point feeding one trajectory at most, and
a ball keeping its trajectory through strays.

Throws are integrated with plants/ball_model.propagate (drag), sampled
at the mocap rate, with seeded Gaussian noise of mocap.position_noise,
and fed to BallTracker.process_frame directly."""

import dataclasses

import numpy as np
import pytest

from helpers.ball_tracker import (
    BALL,
    DT,
    FRAMES,
    HEIGHT,
    NOISE,
    PARAMS,
    SCENARIO,
    _errors,
    _flight,
    _noisy,
    _run,
    _same_tracks,
    _tracker,
)
from quadbat_drake.estimators.ball_tracker import (
    DRAG_COEFFICIENT,
    crossing_prediction,
)
from quadbat_drake.planning.ball_flight import velocity_to_reach
from quadbat_drake.scenario import GRAVITY
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    PREDICTION_POSITION,
    Prediction,
)


# Static markers as MocapSensor places them (|x|, |y| <= 1.5, 0 <= z <= 2.5),
# all more than 0.2 m from the default throw's first 0.6 s.
STRAYS = np.array([[1.2, -1.0, 0.3], [-1.4, 1.3, 2.2], [0.9, 1.1, 1.6],
                   [-0.3, -1.2, 0.1], [1.4, 0.2, 2.4]])


def _labels(history):
    """Every label that ever appeared, with its first and last frame and
    its largest sample count."""
    seen = {}
    for k, state in enumerate(history):
        for track in state.trajectories:
            first, _, samples = seen.get(track.label, (k, k, 0))
            seen[track.label] = (first, k, max(samples, track.samples))
    return seen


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
