"""The ground station's planner: batting point, terminal state, reference,
and the return home."""

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quadbat_drake.planning.ball_flight import (
    PlaneCrossing,
    post_batting_velocity,
    predict_plane_crossing,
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
_FEASIBILITY_SAMPLE = 0.01  # s


@dataclass(frozen=True)
class PlannerState:
    """The planner's abstract state: phase, current reference and events."""
    phase: str
    reference: Reference
    terminal: TerminalState | None = None
    plan_time: float | None = None  # s, when the batting plan was committed
    return_time: float | None = None  # s, when the return started
    failure: str | None = None  # why no batting plan could be made

    def __deepcopy__(self, memo):
        # Immutable (a new PlannerState replaces it at each change), so the
        # copies Drake makes of the Context can share it.
        return self


class PlanningFailure(Exception):
    """The batting task is infeasible; the message says why, in words."""


def plan_batting(scenario: Scenario, *, time: float, quadrotor_state,
                 ball_state) -> tuple[TerminalState, Reference]:
    """Terminal state (Eq. 32) and reference (Section 4.1) from the ball's
    state at `time` s; raises PlanningFailure when it cannot be flown."""
    ball = scenario.ball
    controller = scenario.controller
    crossing = predict_plane_crossing(ball_state[:3], ball_state[3:],
                                      scenario.batting.height, ball)
    if crossing is None:
        raise PlanningFailure(
            "the ball does not descend through the batting plane")
    crossing = PlaneCrossing(time + crossing.time, crossing.position,
                             crossing.velocity)
    velocity_after = post_batting_velocity(
        crossing.position, scenario.batting.target, ball,
        flight_time=scenario.batting.flight_time,
        apex=scenario.batting.apex_height)
    terminal = terminal_state(crossing, velocity_after, scenario.racket,
                              ball.radius)
    lead = terminal.time - controller.segment_two_duration - time
    if lead < MIN_SEGMENT_ONE:
        raise PlanningFailure(
            f"the batting point is out of reach in the time left "
            f"({lead:.2f} s for segment one, need {MIN_SEGMENT_ONE} s)")
    q = np.asarray(quadrotor_state)
    reference = batting_reference(
        start_time=time, start_position=q[:3], start_velocity=q[6:9],
        terminal=terminal, mass=scenario.quadrotor.mass,
        segment_two_duration=controller.segment_two_duration,
        variant=controller.reference, extension=EXTENSION)
    check_feasible(reference, scenario, time, terminal.time + EXTENSION)
    return terminal, reference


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
    """Plans the bat from the ball's state, then the return home.

    .. pydrake_system::

        name: BattingPlanner
        input_ports:
        - quadrotor_state
        - ball_state
        output_ports:
        - reference
        - feedforward
        - time_to_go

    Runs at the link rate. Hovering at the initial position, it plans as
    soon as it is ticked (``ball_state`` is [p (m), v (m/s)], inertial) and
    commits the plan if it is feasible; otherwise it keeps hovering and
    records the reason. While batting, it starts the return to home as
    soon as the ball rises within BAT_RANGE of it near the batting time
    (the bat), or when
    segment two has run out (a miss). Outputs: ``reference`` (8: [x,
    x_dot, y, y_dot, z, z_dot, phi, theta] at the current time),
    ``feedforward`` ([U1 (N), phi, theta (rad)] of the reference
    feedforward_lead s ahead, which makes up for the attitude loop's lag),
    and ``time_to_go`` (s to the batting time; -1 outside the batting
    phase).
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        self.scenario = scenario
        self._lead = scenario.controller.feedforward_lead
        q = scenario.quadrotor
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", 12)
        self.ball_state_port = self.DeclareVectorInputPort("ball_state", 6)
        initial = PlannerState(
            HOVER, hover_reference(q.initial_position, 0.0, q.mass))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / scenario.link.rate, 0.0, self._update)
        prerequisites = {self.abstract_state_ticket(self._state_index),
                         self.time_ticket()}
        self.reference_port = self.DeclareVectorOutputPort(
            "reference", 8, self._calc_reference,
            prerequisites_of_calc=prerequisites)
        self.feedforward_port = self.DeclareVectorOutputPort(
            "feedforward", 3, self._calc_feedforward,
            prerequisites_of_calc=prerequisites)
        self.time_to_go_port = self.DeclareVectorOutputPort(
            "time_to_go", 1, self._calc_time_to_go,
            prerequisites_of_calc=prerequisites)

    def planner_state(self, context) -> PlannerState:
        """The PlannerState held in `context`."""
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context, state):
        current = self.planner_state(context)
        t = context.get_time()
        updated = self._next_state(current, t, context)
        if updated is not current:
            state.get_mutable_abstract_state(self._state_index).set_value(
                updated)

    def _next_state(self, current: PlannerState, t: float, context):
        q = self.quadrotor_state_port.Eval(context)
        if current.phase == HOVER and current.failure is None:
            try:
                terminal, reference = plan_batting(
                    self.scenario, time=t, quadrotor_state=q,
                    ball_state=self.ball_state_port.Eval(context))
            except PlanningFailure as failure:
                return dataclasses.replace(current, failure=str(failure))
            return dataclasses.replace(
                current, phase=BATTING, reference=reference,
                terminal=terminal, plan_time=t)
        if current.phase == BATTING:
            ball = self.ball_state_port.Eval(context)
            batted = (ball[5] > 0
                      and np.linalg.norm(ball[:3] - q[:3]) < BAT_RANGE
                      and t > current.terminal.time
                      - self.scenario.controller.segment_two_duration)
            if batted or t > current.terminal.time + EXTENSION:
                home = self.scenario.quadrotor
                reference = return_reference(
                    start_time=t, start_position=q[:3],
                    start_velocity=q[6:9],
                    start_acceleration=current.reference.acceleration_at(t),
                    home=home.home_position,
                    duration=self.scenario.controller.return_duration,
                    mass=home.mass)
                return dataclasses.replace(
                    current, phase=RETURNING, reference=reference,
                    return_time=t)
        return current

    def _calc_reference(self, context, output):
        output.SetFromVector(
            self.planner_state(context).reference.output_vector(
                context.get_time()))

    def _calc_feedforward(self, context, output):
        output.SetFromVector(self.planner_state(context).reference
                             .feedforward(context.get_time() + self._lead))

    def _calc_time_to_go(self, context, output):
        planner = self.planner_state(context)
        if planner.phase == BATTING:
            output.SetFromVector([planner.terminal.time - context.get_time()])
        else:
            output.SetFromVector([-1.0])
