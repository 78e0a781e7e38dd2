"""Shared by the tests of the ball trackers (test_ball_tracker*.py,
test_perfect_ball_tracker.py): the default scenario's ball, batting
height and mocap, throws integrated with plants/ball_model.propagate and
sampled at the mocap rate with seeded noise, frames run through a
tracker, and the crossing prediction's errors."""

import numpy as np

from quadbat_drake.estimators.ball_tracker import (
    BallTracker,
    TrackerState,
    crossing_prediction,
)
from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.scenario import Scenario
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    PREDICTION_POSITION,
    Prediction,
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


def _same_tracks(a: TrackerState, b: TrackerState) -> bool:
    return len(a.trajectories) == len(b.trajectories) and all(
        x.label == y.label and x.samples == y.samples
        and x.missing == y.missing and np.array_equal(x.mean, y.mean)
        and np.array_equal(x.covariance, y.covariance)
        for x, y in zip(a.trajectories, b.trajectories))
