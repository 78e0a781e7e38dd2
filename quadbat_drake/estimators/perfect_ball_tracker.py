"""The ball tracker's outputs from the true ball state (perfect sensing)."""

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from quadbat_drake.estimators.ball_tracker import crossing_prediction
from quadbat_drake.scenario import BallParams
from quadbat_drake.signals import (
    BALL_VELOCITY,
    ESTIMATE_STATE,
    BallEstimate,
    BallState,
    Prediction,
    size,
    zeros,
)


class PerfectBallTracker(LeafSystem):
    """Stands in for BallTracker when the true state is fed back.

    .. pydrake_system::

        name: PerfectBallTracker
        input_ports:
        - ball_state
        output_ports:
        - ball_estimate
        - prediction

    ``ball_estimate`` is the true [p, v] and the drag coefficient of
    ``ball``, all with zero uncertainty, and
    ``prediction`` its crossing of the batting plane z = batting_height (m)
    (BallTracker's BallEstimate and Prediction layouts, signals.py); both
    are invalid (zeros) while the ball is held at rest before its release.
    Numeric parameter: the drag coefficient and mass of the world's ball,
    ``ball``'s by default (set_world).
    """

    def __init__(self, ball: BallParams, batting_height: float):
        super().__init__()
        self._ball = ball
        self._height = batting_height
        self._world_index = self.DeclareNumericParameter(
            BasicVector([ball.drag_coefficient, ball.mass]))
        self.ball_state_port = self.DeclareVectorInputPort(
            "ball_state", size(BallState))
        self.ball_estimate_port = self.DeclareVectorOutputPort(
            "ball_estimate", size(BallEstimate), self._calc_estimate)
        self.prediction_port = self.DeclareVectorOutputPort(
            "prediction", size(Prediction), self._calc_prediction)

    def set_world(self, context, ball: BallParams) -> None:
        """The drag coefficient and mass of the world's `ball`."""
        context.get_mutable_numeric_parameter(self._world_index) \
            .SetFromVector([ball.drag_coefficient, ball.mass])

    def _world_ball(self, context) -> BallParams:
        drag_coefficient, mass = context.get_numeric_parameter(
            self._world_index).value().tolist()
        return dataclasses.replace(self._ball,
                                   drag_coefficient=drag_coefficient,
                                   mass=mass)

    def _calc_estimate(self, context, output):
        estimate = zeros(BallEstimate)
        state = self.ball_state_port.Eval(context)
        if _in_flight(state):
            estimate.valid = 1.0
            estimate[ESTIMATE_STATE] = state
            estimate.drag_coefficient = context.get_numeric_parameter(
                self._world_index)[0]
        output.SetFromVector(estimate[:])

    def _calc_prediction(self, context, output):
        state = self.ball_state_port.Eval(context)
        if not _in_flight(state):
            output.SetFromVector(zeros(Prediction)[:])
            return
        output.SetFromVector(crossing_prediction(
            state, np.zeros((6, 6)), context.get_time(), self._height,
            self._world_ball(context)))


def _in_flight(ball_state) -> bool:
    """A ball that moves: not the one held at rest before the release."""
    return bool(np.any(np.asarray(ball_state)[BALL_VELOCITY] != 0.0))
