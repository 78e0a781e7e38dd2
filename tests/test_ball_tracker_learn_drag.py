"""The ball tracker's learn_drag (estimators/ball_tracker.py) for juggling:
a new trajectory starts from the last one's drag coefficient, and without
learn_drag each flight starts from the model's. The frames are two
flights of a ball with 30% more drag than the model's
(plants/ball_model.propagate at the mocap rate, seeded noise of
mocap.position_noise), the second starting where the first ends (a
bounce on the batting plane)."""

import dataclasses

import numpy as np
import pytest

from helpers.juggling import HEIGHT, SCENARIO
from quadbat_drake.estimators.ball_tracker import (
    DRAG_COEFFICIENT,
    DRAG_DRIFT,
    BallTracker,
    TrackerState,
)
from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.sensors.mocap_sensor import PointFrame


TRACKER_MODEL = SCENARIO.ball
DT = 1.0 / SCENARIO.mocap.rate  # s
TRACKER_SEED = 0


@pytest.fixture(scope="module")
def bounce_frames():
    """Two flights of a ball with 1.3 times the model's C_d: the
    juggling throw down to its last frame above the batting plane, then,
    from that very point, a bounce (vz reversed at 0.85, the horizontal
    velocity at 0.3 and reversed) flown 0.6 s. (points (N, 3), index of
    the first flight's last frame, the world's ball)."""
    world = dataclasses.replace(
        TRACKER_MODEL, drag_coefficient=1.3 * TRACKER_MODEL.drag_coefficient)
    crossing = predict_plane_crossing(world.initial_position,
                                      world.initial_velocity, HEIGHT, world)
    last = int(np.floor(crossing.time / DT))
    p = np.array(world.initial_position, dtype=float)
    v = np.array(world.initial_velocity, dtype=float)
    truth = []
    for _ in range(last + 1):
        truth.append(p)
        p, v = propagate(p, v, DT, world)
    _, v = propagate(world.initial_position, world.initial_velocity,
                     last * DT, world)
    p, v = truth[-1], v * [-0.3, -0.3, -0.85]
    for _ in range(120):
        p, v = propagate(p, v, DT, world)
        truth.append(p)
    rng = np.random.default_rng(TRACKER_SEED)
    points = np.array(truth) + rng.normal(
        0.0, SCENARIO.mocap.position_noise, (len(truth), 3))
    return points, last, world


def _track(points, learn_drag):
    """The tracker (model ball) on the frames: its TrackerState after
    each frame."""
    tracker = BallTracker(TRACKER_MODEL, HEIGHT, SCENARIO.mocap,
                          SCENARIO.estimator, learn_drag=learn_drag)
    state = TrackerState(-1.0, np.zeros((0, 3)), ())
    states = []
    for k, point in enumerate(points):
        state = tracker.process_frame(state, PointFrame(k * DT, point[None]))
        states.append(state)
    return tracker, states


def _second(states, last):
    """(frame, Trajectory) of the second flight's trajectory where it
    first appears (label 1 after the bounce)."""
    for k in range(last + 1, len(states)):
        found = [tr for tr in states[k].trajectories if tr.label == 1]
        if found:
            return k, found[0]
    raise AssertionError("the second flight was never tracked")


def _gap(tracker, states, start):
    """The frames from `start` on with no trajectory chosen, up to the
    first with one (the old trajectory lost, the new not yet
    confirmed)."""
    chosen = [tracker.chosen(state) is not None for state in states]
    begin = chosen.index(False, start)
    return list(range(begin, chosen.index(True, begin)))


def test_learn_drag_carries_the_drag_coefficient(bounce_frames):
    """learn_drag: the second flight's trajectory (started the frame after
    the bounce) has the first trajectory's C_d as identified at its last
    frame (measured: 0.617 against the truth 0.611; the prior is 0.47),
    exactly, and its variance plus (DRAG_DRIFT * model C_d)^2;
    drag_prior holds that (mean, variance) from the first trajectory's
    last frame on, and through the frames with no trajectory chosen (6
    to 8 after the bounce). At the second trajectory's confirmation its
    C_d is within 2% of the truth (measured: 0.9%; the prior is 23%
    off)."""
    points, last, world = bounce_frames
    tracker, states = _track(points, learn_drag=True)
    first = tracker.chosen(states[last])
    assert first.label == 0
    assert abs(first.mean[DRAG_COEFFICIENT] - world.drag_coefficient) \
        < 0.05 * world.drag_coefficient
    drift = (DRAG_DRIFT * TRACKER_MODEL.drag_coefficient)**2
    carried = (first.mean[DRAG_COEFFICIENT],
               first.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT] + drift)
    k, second = _second(states, last)
    print(f"\nfirst C_d {carried[0]:.4f} (truth {world.drag_coefficient:.4f},"
          f" prior {TRACKER_MODEL.drag_coefficient}), second starts at "
          f"frame {k - last} after the bounce")
    assert k == last + 1
    assert second.samples == 2
    assert second.mean[DRAG_COEFFICIENT] == carried[0]
    assert second.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT] == \
        pytest.approx(carried[1], rel=1e-12)
    assert states[last].drag_prior[0] == carried[0]
    assert states[last].drag_prior[1] == pytest.approx(carried[1],
                                                       rel=1e-12)
    gap = _gap(tracker, states, k)
    for j in gap:
        assert states[j].drag_prior[0] == carried[0]
        assert states[j].drag_prior[1] == pytest.approx(carried[1],
                                                        rel=1e-12)
    confirmed = tracker.chosen(states[gap[-1] + 1])
    assert confirmed.label == 1
    assert abs(confirmed.mean[DRAG_COEFFICIENT] - world.drag_coefficient) \
        < 0.02 * world.drag_coefficient


def test_without_learn_drag_each_flight_starts_from_the_prior(bounce_frames):
    """learn_drag False: the second flight's trajectory starts from the
    model's C_d (0.47) with the prior's variance ((0.3 * 0.47)^2), and
    drag_prior stays None; at its confirmation its C_d is still over 10%
    below the truth (measured: 0.464 against 0.611)."""
    points, last, world = bounce_frames
    tracker, states = _track(points, learn_drag=False)
    _, second = _second(states, last)
    assert second.mean[DRAG_COEFFICIENT] == TRACKER_MODEL.drag_coefficient
    assert second.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT] == \
        pytest.approx((SCENARIO.estimator.drag_coefficient_std
                       * TRACKER_MODEL.drag_coefficient)**2, rel=1e-12)
    assert all(state.drag_prior is None for state in states)
    gap = _gap(tracker, states, last + 1)
    confirmed = tracker.chosen(states[gap[-1] + 1])
    assert confirmed.label == 1
    assert confirmed.mean[DRAG_COEFFICIENT] < 0.9 * world.drag_coefficient
