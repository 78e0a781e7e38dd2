"""The ground station's planner: batting point, terminal state, reference,
and the return home."""

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quadbat_drake.estimators.ball_tracker import (
    ESTIMATE_SIZE,
    ESTIMATE_STATE,
    ESTIMATE_VALID,
    PREDICTION_POSITION,
    PREDICTION_SIZE,
    PREDICTION_TIME,
    PREDICTION_VALID,
    PREDICTION_VELOCITY,
)
from quadbat_drake.planning.ball_flight import (
    PlaneCrossing,
    ShootingFailure,
    post_batting_velocity,
)
from quadbat_drake.planning.reference import (
    Reference,
    batting_reference,
    hover_reference,
    return_reference,
)
from quadbat_drake.planning.terminal_state import TerminalState, terminal_state
from quadbat_drake.scenario import Scenario

HOVER, BATTING, RETURNING = "hover", "batting", "returning"
EXTENSION = 0.1  # s, segment two runs on past T in case the bat is late
BAT_RANGE = 0.3  # m, a rising ball this close to the quadrotor was batted
MIN_SEGMENT_ONE = 0.2  # s, shortest time to reach the start of segment two
MIN_SEGMENT_TWO = 0.15  # s, shortest segment two tried when time is short
SEGMENT_TWO_STEP = 0.05  # s
REPLAN_PERIOD = 0.1  # s, at most one new plan per this interval
REPLAN_DISTANCE = 0.005  # m, batting point change that triggers a new plan
REPLAN_TIME = 0.003  # s, batting time change that triggers a new plan
REPLAN_CUTOFF = 0.3  # s, no new plan this close to segment two (late
# replans leave transients the LQR cannot settle before the bat)
_FEASIBILITY_SAMPLE = 0.01  # s


@dataclass(frozen=True)
class PlannerState:
    """The planner's abstract state: phase, current reference and events."""
    phase: str
    reference: Reference
    terminal: TerminalState | None = None
    plan_time: float | None = None  # s, when the first plan was committed
    replan_time: float | None = None  # s, when the current plan was made
    check_time: float | None = None  # s, last look at the prediction
    replans: int = 0  # plans committed after the first
    return_time: float | None = None  # s, when the return started
    failure: str | None = None  # why planning failed (the first reason)

    def __deepcopy__(self, memo):
        # Immutable (a new PlannerState replaces it at each change), so the
        # copies Drake makes of the Context can share it.
        return self


class PlanningFailure(Exception):
    """The batting task is infeasible; the message says why, in words."""


def plan_batting(scenario: Scenario, *, time: float, start,
                 crossing: PlaneCrossing) -> tuple[TerminalState, Reference]:
    """Terminal state (Eq. 32) and reference (Section 4.1) starting at
    `time` s from `start` = (position, velocity, acceleration) for the ball
    crossing the batting plane at absolute time `crossing.time`; raises
    PlanningFailure when it cannot be flown."""
    ball = scenario.ball
    controller = scenario.controller
    try:
        velocity_after = post_batting_velocity(
            crossing.position, scenario.batting.target, ball,
            flight_time=scenario.batting.flight_time,
            apex=scenario.batting.apex_height)
    except ShootingFailure as failure:
        raise PlanningFailure(f"the target cannot be reached: {failure}")
    terminal = terminal_state(crossing, velocity_after, scenario.racket,
                              ball.radius)
    failure = None
    for tau in segment_two_durations(controller.segment_two_duration):
        lead = terminal.time - tau - time
        if lead < MIN_SEGMENT_ONE:
            failure = PlanningFailure(
                f"the batting point is out of reach in the time left "
                f"({lead:.2f} s for segment one, need {MIN_SEGMENT_ONE} s)")
            continue
        reference = batting_reference(
            start_time=time, start=start, terminal=terminal,
            mass=scenario.quadrotor.mass, segment_two_duration=tau,
            variant=controller.reference, extension=EXTENSION)
        try:
            check_feasible(reference, scenario, time,
                           terminal.time + EXTENSION)
        except PlanningFailure as infeasible:
            failure = infeasible
            continue
        return terminal, reference
    raise failure


def segment_two_start(reference: Reference) -> float:
    """t1 (s) of a batting reference, whose breaks are [t0, t1, end of
    segment two, end of the hold]."""
    return reference.position.get_segment_times()[1]


def segment_two_durations(preferred: float) -> list[float]:
    """Segment-two durations to try, longest first: `preferred`, then
    shorter ones down to MIN_SEGMENT_TWO, which leave segment one more
    time when the bat is near or far away."""
    shorter = np.arange(preferred - SEGMENT_TWO_STEP, MIN_SEGMENT_TWO - 1e-9,
                        -SEGMENT_TWO_STEP)
    return [preferred, *shorter.tolist()]


def crossing_from_prediction(prediction) -> PlaneCrossing | None:
    """The PlaneCrossing of a tracker `prediction` vector, or None."""
    if prediction[PREDICTION_VALID] != 1.0:
        return None
    return PlaneCrossing(float(prediction[PREDICTION_TIME]),
                         np.array(prediction[PREDICTION_POSITION]),
                         np.array(prediction[PREDICTION_VELOCITY]))


def check_feasible(reference: Reference, scenario: Scenario, start: float,
                   end: float) -> None:
    """Raises PlanningFailure if the reference's thrust or tilt leaves the
    quadrotor's limits anywhere in [start, end] s."""
    max_thrust = 4 * scenario.quadrotor.max_rotor_thrust
    max_tilt = scenario.controller.max_tilt
    for t in np.arange(start, end, _FEASIBILITY_SAMPLE):
        thrust, *attitude = reference.feedforward(t)
        if not 0 < thrust <= max_thrust:
            raise PlanningFailure(
                f"the reference needs {thrust:.2f} N of thrust at "
                f"t = {t:.2f} s (limit {max_thrust:.2f} N)")
        tilt = np.abs(attitude).max()
        if tilt > max_tilt:
            raise PlanningFailure(
                f"the reference needs {tilt:.2f} rad of tilt at t = {t:.2f}"
                f" s (limit controller.max_tilt = {max_tilt:.2f} rad)")


class BattingPlanner(LeafSystem):
    """Plans the bat from the ball tracker's prediction, replans as the
    prediction improves, then flies home.

    .. pydrake_system::

        name: BattingPlanner
        input_ports:
        - quadrotor_state
        - ball_estimate
        - prediction
        output_ports:
        - reference
        - feedforward
        - time_to_go
        - desired_state

    Runs at the link rate. Hovering at the initial position, it plans from
    the first valid ``prediction`` (BallTracker layout) and commits the
    plan if it is feasible; otherwise it keeps hovering, records the
    reason, and tries again every REPLAN_PERIOD s. While batting, until
    REPLAN_CUTOFF s before segment two, it replans (from the current
    reference's state, so the reference stays smooth) when the predicted
    batting point moved more than REPLAN_DISTANCE or its time more than
    REPLAN_TIME, at most every REPLAN_PERIOD s. It starts the return home
    when ``ball_estimate`` shows the ball rising within BAT_RANGE of the
    quadrotor after segment two began (the bat), at the first tick past
    the batting time unless the ball is still seen coming down above the
    quadrotor, and at the latest when segment two has run out.

    The controller acts `preview` s ahead of now (the Smith predictor's
    delay estimate: its state is the one a command sent now meets), so
    ``reference`` (8: [x, x_dot, y, y_dot, z, z_dot, phi, theta]) is the
    reference at t + preview, ``feedforward`` ([U1 (N), phi, theta (rad)])
    at t + preview + feedforward_lead (which makes up for the attitude
    loop's lag), ``time_to_go`` = T - t - preview (-1 outside the batting
    phase), and ``desired_state`` is the reference at t, for logs.
    """

    def __init__(self, scenario: Scenario, *, preview: float = 0.0):
        super().__init__()
        self.scenario = scenario
        self._preview = preview
        self._lead = scenario.controller.feedforward_lead
        q = scenario.quadrotor
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", 12)
        self.ball_estimate_port = self.DeclareVectorInputPort(
            "ball_estimate", ESTIMATE_SIZE)
        self.prediction_port = self.DeclareVectorInputPort(
            "prediction", PREDICTION_SIZE)
        initial = PlannerState(
            HOVER, hover_reference(q.initial_position, 0.0, q.mass))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / scenario.link.rate, 0.0, self._update)
        prerequisites = {self.abstract_state_ticket(self._state_index),
                         self.time_ticket()}
        for name, size, calc in (
                ("reference", 8, self._calc_reference),
                ("feedforward", 3, self._calc_feedforward),
                ("time_to_go", 1, self._calc_time_to_go),
                ("desired_state", 8, self._calc_desired_state)):
            self.DeclareVectorOutputPort(name, size, calc,
                                         prerequisites_of_calc=prerequisites)

    def planner_state(self, context) -> PlannerState:
        """The PlannerState held in `context`."""
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context, state):
        current = self.planner_state(context)
        updated = self._next_state(current, context.get_time(), context)
        if updated is not current:
            state.get_mutable_abstract_state(self._state_index).set_value(
                updated)

    def _due(self, current: PlannerState, t: float) -> bool:
        last = (current.check_time if current.check_time is not None
                else current.replan_time)
        return last is None or t - last >= REPLAN_PERIOD - 1e-9

    def _next_state(self, current: PlannerState, t: float, context):
        if current.phase == HOVER:
            return self._try_first_plan(current, t, context)
        if current.phase == BATTING:
            if self._bat_over(current, t, context):
                return self._start_return(current, t, context)
            return self._try_replan(current, t, context)
        return current

    def _try_first_plan(self, current, t, context):
        if current.failure is not None and not self._due(current, t):
            return current
        if self.ball_estimate_port.Eval(context)[ESTIMATE_VALID] != 1.0:
            return current
        crossing = crossing_from_prediction(self.prediction_port.Eval(context))
        q = self.quadrotor_state_port.Eval(context)
        try:
            if crossing is None:
                raise PlanningFailure(
                    "the ball does not descend through the batting plane")
            terminal, reference = plan_batting(
                self.scenario, time=t, crossing=crossing,
                start=(q[:3], q[6:9], np.zeros(3)))
        except PlanningFailure as failure:
            # Keep the first reason: later attempts only find less time.
            return dataclasses.replace(
                current, failure=current.failure or str(failure),
                replan_time=t, check_time=t)
        return dataclasses.replace(
            current, phase=BATTING, reference=reference, terminal=terminal,
            plan_time=t, replan_time=t, check_time=t, failure=None)

    def _try_replan(self, current, t, context):
        terminal = current.terminal
        start = t + self._preview
        cutoff = segment_two_start(current.reference) - REPLAN_CUTOFF
        if start > cutoff or not self._due(current, t):
            return current
        crossing = crossing_from_prediction(self.prediction_port.Eval(context))
        checked = dataclasses.replace(current, check_time=t)
        if crossing is None or (
                abs(crossing.time - terminal.time) <= REPLAN_TIME
                and np.linalg.norm(crossing.position - terminal.ball_position)
                <= REPLAN_DISTANCE):
            return checked
        old = current.reference
        try:
            terminal, reference = plan_batting(
                self.scenario, time=start, crossing=crossing,
                start=(old.position.value(start).ravel(),
                       old.velocity.value(start).ravel(),
                       old.acceleration_at(start)))
        except PlanningFailure:
            return checked  # keep flying the plan that is feasible
        return dataclasses.replace(
            checked, reference=reference, terminal=terminal, replan_time=t,
            replans=current.replans + 1)

    def _bat_over(self, current, t, context) -> bool:
        """The bat is over when the ball rises near the quadrotor after
        segment two began, or, past the batting time, unless the ball is
        still seen coming down above it (late); at the latest after
        EXTENSION."""
        ball = self.ball_estimate_port.Eval(context)
        q = self.quadrotor_state_port.Eval(context)
        p, v = ball[ESTIMATE_STATE][:3], ball[ESTIMATE_STATE][3:]
        seen = ball[ESTIMATE_VALID] == 1.0
        rising_near = (seen and v[2] > 0
                       and np.linalg.norm(p - q[:3]) < BAT_RANGE
                       and t > segment_two_start(current.reference))
        still_coming = seen and v[2] < 0 and p[2] > q[2]
        past = t > current.terminal.time
        return (rising_near or (past and not still_coming)
                or t > current.terminal.time + EXTENSION)

    def _start_return(self, current, t, context):
        q = self.quadrotor_state_port.Eval(context)
        home = self.scenario.quadrotor
        reference = return_reference(
            start_time=t, start=(q[:3], q[6:9],
                                 current.reference.acceleration_at(t)),
            home=home.home_position,
            duration=self.scenario.controller.return_duration,
            mass=home.mass)
        return dataclasses.replace(current, phase=RETURNING,
                                   reference=reference, return_time=t)

    def _calc_reference(self, context, output):
        output.SetFromVector(self.planner_state(context).reference
                             .output_vector(context.get_time()
                                            + self._preview))

    def _calc_feedforward(self, context, output):
        output.SetFromVector(self.planner_state(context).reference.feedforward(
            context.get_time() + self._preview + self._lead))

    def _calc_time_to_go(self, context, output):
        planner = self.planner_state(context)
        if planner.phase == BATTING:
            output.SetFromVector([planner.terminal.time - context.get_time()
                                  - self._preview])
        else:
            output.SetFromVector([-1.0])

    def _calc_desired_state(self, context, output):
        output.SetFromVector(self.planner_state(context).reference
                             .output_vector(context.get_time()))
