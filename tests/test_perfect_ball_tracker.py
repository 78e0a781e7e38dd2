"""PerfectBallTracker (estimators/perfect_ball_tracker.py): the true ball
state as its estimate and crossing_prediction of it with zero covariance
as its prediction (none for a ball below the plane and falling), and no
estimate or prediction of the ball held at rest before its release."""

import dataclasses

import numpy as np
import pytest

from helpers.ball_tracker import BALL, HEIGHT, _flight
from quadbat_drake.estimators.ball_tracker import crossing_prediction
from quadbat_drake.estimators.perfect_ball_tracker import PerfectBallTracker
from quadbat_drake.plants.ball_model import predict_plane_crossing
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
