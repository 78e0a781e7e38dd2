"""Learning from bat to bat while juggling: where and how high the planner
aims the next bat, and the racket's COR it assumes."""

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quadbat_drake.planning.view import PlanningView
from quadbat_drake.scenario import GRAVITY
from quadbat_drake.signals import (
    PREDICTION_POSITION,
    Aim,
    BallEstimate,
    Prediction,
    RestitutionEstimate,
    size,
    zeros,
)

# m, the most of one bat's error a correction step takes: a bat off the
# rim or mistimed is an outlier, not the systematic error being learnt
MAX_ERROR_STEP = 0.1


@dataclass(frozen=True)
class LearnerState:
    """What the learner carries from one tick to the next."""
    correction: np.ndarray  # m, [x, y, apex] added to the nominal aim
    descending: bool = False  # the ball was last seen coming down
    rising: bool = False  # ... going up after coming down: batted
    bats: int = 0  # batted balls observed at their apex
    landing_error: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(2))  # m, of the latest one
    apex_error: float = 0.0  # m, of the latest one

    def __deepcopy__(self, memo):
        return self  # immutable: the Context's copies can share it


def observed_apex(estimate: BallEstimate) -> float:
    """The apex height (m) of a ball estimated just past it: its height
    plus vz^2 / (2 g), the fall since the apex (drag is negligible that
    slow)."""
    return float(estimate.z + estimate.vz**2 / (2 * GRAVITY))


class JugglingLearner(LeafSystem):
    """The aim of the next bat, corrected by the errors of the bats so far
    (iterative learning, as ETH's juggling quadrotors do).

    .. pydrake_system::

        name: JugglingLearner
        input_ports:
        - ball_estimate
        - prediction
        - restitution
        output_ports:
        - aim

    Runs at the link rate. A ball the tracker sees going up after it was
    seen coming down has been batted; at the first tick it is seen coming
    down again, it is observed: its apex (observed_apex) above the batting
    plane against juggling.apex_height, and the tracker's predicted
    crossing of the batting plane against juggling.batting_point. With
    juggling.learning, each observation takes juggling.aim_gain times its
    errors (each clipped to MAX_ERROR_STEP) off the correction (an
    integrator on the bat's output error, clipped to
    juggling.max_aim_correction), and ``aim`` (the Aim layout)
    carries the COR measured so far (the ``restitution`` input's mean, once
    a bat is measured). The correction takes effect from the next bat
    planned: the bat after the observed ball's (each bat is planned before
    the ball batted before it has reached its apex), so the loop of gain g
    has the poles z^2 - z + g = 0, stable for g < 1. Without learning the
    aim stays the nominal one, with the model's COR. Passing
    (passing.enabled), a ball seen past its apex flying back towards this
    vehicle was batted by the other: it is not observed.
    """

    def __init__(self, scenario: PlanningView):
        super().__init__()
        juggling = scenario.juggling
        self._learning = juggling.learning
        self._gain = juggling.aim_gain
        self._limit = juggling.max_aim_correction
        self._height = scenario.batting.height
        self._nominal = np.array([*juggling.batting_point,
                                  scenario.batting.height,
                                  juggling.apex_height])
        self._restitution = scenario.racket.restitution
        # passing: horizontal, from this vehicle's home to where it aims
        # (a ball flying the other way was batted by the other vehicle)
        self._towards = (np.asarray(juggling.batting_point)
                         - np.asarray(scenario.quadrotor.home_position)[:2]
                         if scenario.passing.enabled else None)
        self.ball_estimate_port = self.DeclareVectorInputPort(
            "ball_estimate", size(BallEstimate))
        self.prediction_port = self.DeclareVectorInputPort(
            "prediction", size(Prediction))
        self.restitution_port = self.DeclareVectorInputPort(
            "restitution", size(RestitutionEstimate))
        self._index = self.DeclareAbstractState(
            AbstractValue.Make(LearnerState(np.zeros(3))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / scenario.link.rate, 0.0, self._update)
        self.aim_port = self.DeclareVectorOutputPort(
            "aim", size(Aim), self._calc_aim,
            prerequisites_of_calc={
                self.abstract_state_ticket(self._index),
                self.restitution_port.ticket()})

    def learner_state(self, context) -> LearnerState:
        """The LearnerState held in `context`."""
        return context.get_abstract_state(self._index).get_value()

    @staticmethod
    def passes_apex(state: LearnerState, estimate: BallEstimate) -> bool:
        """Whether this tick's estimate shows a batted ball coming down:
        the tick it is observed."""
        return estimate.valid == 1.0 and estimate.vz <= 0 and state.rising

    def observe(self, state: LearnerState, estimate: BallEstimate,
                prediction: Prediction | None) -> LearnerState:
        """The state after one tick's ball estimate and prediction (read
        only when the tick passes_apex; None will do otherwise)."""
        if self.passes_apex(state, estimate):
            if (self._towards is not None and np.dot(
                    [estimate.vx, estimate.vy], self._towards) <= 0):
                # passing: the other vehicle's bat, not this one's to learn
                return dataclasses.replace(state, descending=True,
                                           rising=False)
            return self._observed(state, estimate, prediction)
        if estimate.valid != 1.0:
            return state
        if estimate.vz > 0:
            if state.descending:
                return dataclasses.replace(state, descending=False,
                                           rising=True)
            return state
        return (state if state.descending
                else dataclasses.replace(state, descending=True))

    def _observed(self, state: LearnerState, estimate: BallEstimate,
                  prediction: Prediction) -> LearnerState:
        """A batted ball past its apex observed, and the correction
        learnt from it."""
        apex_error = (observed_apex(estimate) - self._height
                      - self._nominal[3])
        landing_error = (np.array(prediction[PREDICTION_POSITION][:2])
                         - self._nominal[:2]
                         if prediction.valid == 1.0 else np.zeros(2))
        correction = state.correction
        if self._learning:
            step = self._gain * np.clip(np.append(
                landing_error, apex_error), -MAX_ERROR_STEP, MAX_ERROR_STEP)
            correction = correction - step
            horizontal = np.linalg.norm(correction[:2])
            if horizontal > self._limit:
                correction[:2] *= self._limit / horizontal
            correction[2] = np.clip(correction[2], -self._limit,
                                    self._limit)
        return LearnerState(correction, descending=True, rising=False,
                            bats=state.bats + 1,
                            landing_error=landing_error,
                            apex_error=float(apex_error))

    def _update(self, context, state):
        current = self.learner_state(context)
        estimate = BallEstimate(self.ball_estimate_port.Eval(context))
        # The prediction flies the ball to the batting plane (about 1 ms):
        # only at the tick it is read.
        prediction = (Prediction(self.prediction_port.Eval(context))
                      if self.passes_apex(current, estimate) else None)
        updated = self.observe(current, estimate, prediction)
        if updated is not current:
            state.get_mutable_abstract_state(self._index).set_value(updated)

    def _calc_aim(self, context, output):
        state = self.learner_state(context)
        aim = zeros(Aim)
        aim.x, aim.y, aim.z, aim.apex_height = self._nominal + np.insert(
            state.correction, 2, 0.0)
        aim.restitution = self._restitution
        cor = RestitutionEstimate(self.restitution_port.Eval(context))
        if self._learning and cor.count >= 1:
            aim.restitution = cor.mean_restitution
        aim.bats = state.bats
        aim.landing_error_x, aim.landing_error_y = state.landing_error
        aim.apex_error = state.apex_error
        output.SetFromVector(aim[:])


def add_juggling_learner(builder, scenario: PlanningView, estimates,
                         planner):
    """Adds the ground station's "learner" (JugglingLearner) on the
    station's `estimates` (controllers.Estimates: the ball estimate, its
    prediction and the COR estimate), aiming `planner`'s bats (juggling,
    with either controller); returns its ``aim`` output port."""
    learner = builder.AddNamedSystem("learner", JugglingLearner(scenario))
    builder.Connect(estimates.ball_estimate,
                    learner.GetInputPort("ball_estimate"))
    builder.Connect(estimates.prediction, learner.GetInputPort("prediction"))
    builder.Connect(estimates.restitution,
                    learner.GetInputPort("restitution"))
    builder.Connect(learner.GetOutputPort("aim"),
                    planner.GetInputPort("aim"))
    return learner.GetOutputPort("aim")
