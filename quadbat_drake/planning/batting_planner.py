"""The ground station's planner system: plans each bat (planning/
batting_plan.py) from the ball tracker's prediction, replans as the
prediction improves, flies the return home, and, juggling, plans the next
bat (planning/juggling_bats.py)."""

import dataclasses
from dataclasses import dataclass
from time import perf_counter

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from quadbat_drake.planning.batting_plan import (
    PlanChoice,
    PlanningFailure,
    plan_return,
)
from quadbat_drake.planning.juggling_bats import (
    JugglingBats,
    PassingBats,
    SingleThrow,
)
from quadbat_drake.planning.reference import Reference, hover_reference
from quadbat_drake.planning.terminal_state import TerminalState
from quadbat_drake.planning.view import PlanningView
from quadbat_drake.plants.ball_model import (
    PlaneCrossing,
    with_drag_coefficient,
)
from quadbat_drake.scenario import BallParams
from quadbat_drake.signals import (
    BALL_POSITION,
    COMMAND_DERIVATIVES,
    ESTIMATE_STATE,
    PREDICTION_POSITION,
    PREDICTION_VELOCITY,
    QUADROTOR_POSITION,
    Aim,
    BallEstimate,
    Command,
    Disturbance,
    Prediction,
    QuadrotorState,
    ReferenceState,
    size,
)

HOVER, BATTING, RETURNING = "hover", "batting", "returning"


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
    choice: PlanChoice | None = None  # of the current plan
    # s, wall time of each plan_batting call (plans, replans, refusals):
    # what the planner would cost a ground station's tick
    compute: tuple[float, ...] = ()
    # s, when the separation guard turned a bat into the return (passing)
    evasions: tuple[float, ...] = ()

    def __deepcopy__(self, memo):
        # Immutable (a new PlannerState replaces it at each change), so the
        # copies Drake makes of the Context can share it.
        return self

    @property
    def segment_two_start(self) -> float:
        """t1 (s) of the current plan: the attitude is the racket's from
        then to the bat."""
        return self.terminal.time - self.choice.segment_two_duration


def _timed(current: PlannerState, begin: float,
           planned: bool = True) -> tuple[float, ...]:
    """current.compute with the wall time (s) since perf_counter() was
    `begin`, if a plan was `planned`."""
    if not planned:
        return current.compute
    return current.compute + (perf_counter() - begin,)


def crossing_from_prediction(prediction) -> PlaneCrossing | None:
    """The PlaneCrossing of a tracker `prediction` vector (Prediction
    layout), or None."""
    prediction = Prediction(prediction)
    if prediction.valid != 1.0:
        return None
    return PlaneCrossing(float(prediction.time),
                         np.array(prediction[PREDICTION_POSITION]),
                         np.array(prediction[PREDICTION_VELOCITY]))


class BattingPlanner(LeafSystem):
    """Plans the bat from the ball tracker's prediction, replans as the
    prediction improves, then flies home.

    .. pydrake_system::

        name: BattingPlanner
        input_ports:
        - quadrotor_state
        - ball_estimate
        - prediction
        - aim (optional)
        - disturbance (optional)
        - other_trajectory (passing)
        - other_state (passing)
        output_ports:
        - reference
        - feedforward
        - time_to_go
        - desired_state
        - trajectory

    Runs at the link rate. Hovering at the initial position, it plans from
    the first valid ``prediction`` (Prediction layout) and commits the
    plan if it is feasible; otherwise it keeps hovering, records the
    reason, and tries again every replan_period s (this and the other
    values named here are the scenario's planner section's). While
    batting, until replan_cutoff s before segment two, it replans (from
    the current reference's state, so the reference stays smooth) when
    the predicted batting point moved more than replan_distance or its
    time more than replan_time, at most every replan_period s. It starts
    the return home when ``ball_estimate`` shows the ball rising within
    bat_range of the quadrotor after segment two began (the bat), at the
    first tick past the batting time unless the ball is still seen coming
    down above the quadrotor, and at the latest when segment two has run
    out (extension s past the batting time). The target (m) is a numeric
    parameter (set_target), so one diagram serves many
    targets. Each plan shoots the batted ball with the drag coefficient
    in ``ball_estimate`` at that tick (the tracker's identified one), or
    scenario.ball's when that is not positive and finite (no confirmed
    trajectory, or an estimate without one), and for the horizontal
    acceleration of ``disturbance`` (the Smith predictor's Disturbance:
    a wind the model does not know) at that tick: the reference then
    flies Eq. 32's racket attitude in the wind, instead of the LQR
    tilting the racket to cancel it.

    What each bat is aimed at and what follows it is the bats' strategy,
    chosen at construction: SingleThrow (the target parameter; the return
    home follows the bat) or, juggling (juggling.enabled),
    juggling_bats.JugglingBats (each bat aimed by ``aim``, the Aim layout
    from the JugglingLearner: target, apex height and COR). When a
    juggling bat is over, the next one is planned at once, from the
    reference at t + preview (the stroke's follow-through:
    planning/juggling_stroke.py), for the flight the bat was planned to
    give the ball, and replanned as the tracker re-acquires it (a
    crossing predicted more than min_bat_interval s after the last bat);
    if that plan fails, the return home is flown and the next bat planned
    from it. Passing (passing.enabled), juggling_bats.PassingBats: only
    the crossings near this vehicle's home are its bats (the others are
    as no prediction); after each bat the next is planned at once, for
    the pass the other vehicle is to send back, and replanned when the
    tracker sees it coming; every plan and return keeps clear of the
    other vehicle's plan, its ``trajectory`` coming in as
    ``other_trajectory`` (planning/clearance.py); and while batting, the
    separation guard (passing.guard) turns the bat into the return home
    when the two vehicles, tracked from ``quadrotor_state`` and
    ``other_state`` (the other's estimated QuadrotorState), are to come
    too close (PassingBats.evasion). The updates run planner.tick_offset
    s after each link tick.

    Each bat is planned by `plan` (default plan_batting, juggling
    juggling_bats.plan_juggling_bat; the geometric controller's:
    motion_primitives.plan_primitive), which takes plan_batting's
    arguments and returns its (terminal, reference, choice).

    The controller acts `preview` s ahead of now (the Smith predictor's
    delay estimate: its state is the one a command sent now meets), so
    ``reference`` (ReferenceState: [x, x_dot, y, y_dot, z, z_dot, phi,
    theta]) is the reference at t + preview, ``feedforward`` (Command:
    [U1 (N), phi, theta (rad)], their rates and accelerations; with
    controller.feedforward "lead" the rates and accelerations are zero)
    at t + preview + feedforward_lead (which makes up for the attitude
    loop's lag), ``time_to_go`` = T - t - preview (-1 outside the batting
    phase), ``desired_state`` is the reference at t, for logs, and
    ``trajectory`` the Reference itself (for the LQR's reference
    model).
    """

    def __init__(self, scenario: PlanningView, *, preview: float = 0.0,
                 plan=None):
        super().__init__()
        self.scenario = scenario
        # what each bat is aimed at, how it is planned, what follows it
        self._bats = (PassingBats(scenario) if scenario.passing.enabled
                      else JugglingBats(scenario) if scenario.juggling.enabled
                      else SingleThrow())
        self._plan_bat = self._bats.plan if plan is None else plan
        self._preview = preview
        self._params = scenario.planner
        self._lead = scenario.controller.feedforward_lead
        self._flatness = scenario.controller.feedforward == "flatness"
        q = scenario.quadrotor
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", size(QuadrotorState))
        self.ball_estimate_port = self.DeclareVectorInputPort(
            "ball_estimate", size(BallEstimate))
        self.prediction_port = self.DeclareVectorInputPort(
            "prediction", size(Prediction))
        self.aim_port = self.DeclareVectorInputPort("aim", size(Aim))
        self.disturbance_port = self.DeclareVectorInputPort(
            "disturbance", size(Disturbance))
        initial = PlannerState(
            HOVER, hover_reference(q.initial_position, 0.0, q.mass))
        if scenario.passing.enabled:  # the other vehicle's plan and state
            self.other_trajectory_port = self.DeclareAbstractInputPort(
                "other_trajectory", AbstractValue.Make(initial.reference))
            self.other_state_port = self.DeclareVectorInputPort(
                "other_state", size(QuadrotorState))
        self._target_index = self.DeclareNumericParameter(
            BasicVector(scenario.batting.target))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / scenario.link.rate, self._params.tick_offset, self._update)
        prerequisites = {self.abstract_state_ticket(self._state_index),
                         self.time_ticket()}
        for name, length, calc in (
                ("reference", size(ReferenceState), self._calc_reference),
                ("feedforward", size(Command), self._calc_feedforward),
                ("time_to_go", 1, self._calc_time_to_go),
                ("desired_state", size(ReferenceState),
                 self._calc_desired_state),
                ("trajectory", None, self._calc_trajectory)):
            if length is None:
                self.DeclareAbstractOutputPort(
                    name, lambda: AbstractValue.Make(initial.reference),
                    calc, prerequisites_of_calc=prerequisites)
                continue
            self.DeclareVectorOutputPort(name, length, calc,
                                         prerequisites_of_calc=prerequisites)

    def set_target(self, context, target) -> None:
        """Sets the point (m) the ball is to be batted to."""
        context.get_mutable_numeric_parameter(self._target_index) \
            .SetFromVector(target)

    def target(self, context) -> np.ndarray:
        """The target (m) held in `context`."""
        return context.get_numeric_parameter(
            self._target_index).CopyToVector()

    def planner_state(self, context) -> PlannerState:
        """The PlannerState held in `context`."""
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context, state):
        current = self.planner_state(context)
        updated = self._next_state(current, context.get_time(), context)
        if updated is not current:
            state.get_mutable_abstract_state(self._state_index).set_value(
                updated)

    def predicted_crossing(self, context) -> PlaneCrossing | None:
        """The crossing of ``prediction`` in `context` if it is one of
        this planner's bats (the bats' strategy takes it), else None."""
        crossing = crossing_from_prediction(self.prediction_port.Eval(context))
        if crossing is None or not self._bats.takes(crossing):
            return None
        return crossing

    def ball(self, context) -> BallParams:
        """scenario.ball with the drag coefficient of ``ball_estimate``,
        if that is valid, positive and finite."""
        estimate = BallEstimate(self.ball_estimate_port.Eval(context))
        drag = float(estimate.drag_coefficient)
        if estimate.valid != 1.0 or not 0.0 < drag < np.inf:
            return self.scenario.ball
        return with_drag_coefficient(self.scenario.ball, drag)

    def _due(self, current: PlannerState, t: float) -> bool:
        last = (current.check_time if current.check_time is not None
                else current.replan_time)
        return last is None or t - last >= self._params.replan_period - 1e-9

    def _plan(self, context, *, time, start, crossing):
        """The bat's plan (`plan`, default plan_batting) with the aim of
        the bats' strategy, the identified drag and the disturbance."""
        return self._plan_bat(self.scenario, time=time, start=start,
                              crossing=crossing, ball=self.ball(context),
                              disturbance=self.disturbance(context),
                              **self._bats.aim(self, context))

    def disturbance(self, context) -> np.ndarray:
        """The horizontal acceleration (m/s^2, inertial) of
        ``disturbance``, zeros when it is not connected."""
        if not self.disturbance_port.HasValue(context):
            return np.zeros(3)
        d = Disturbance(self.disturbance_port.Eval(context))
        return np.array([d.ax, d.ay, 0.0])

    def _next_state(self, current: PlannerState, t: float, context):
        if current.phase == HOVER:
            return self._try_plan(current, t, context)
        if current.phase == BATTING:
            evasion = self._bats.evasion(self, context, current, t)
            if evasion is not None:
                return dataclasses.replace(
                    current, phase=RETURNING, return_time=t,
                    reference=evasion, evasions=current.evasions + (t,))
        if current.phase == BATTING and not self._bat_over(current, t,
                                                           context):
            return self._try_replan(current, t, context)
        planned = self._try_next_bat(current, t, context)
        if current.phase == BATTING and planned.terminal is current.terminal:
            # No next bat: the return (with the reason it failed, if it did)
            return self._start_return(planned, t, context)
        return planned

    def _try_next_bat(self, current, t, context):
        """The plan of the bat after the last, when the bats' strategy
        has one (next_bat, whose wall time counts in the plan's), else
        `current`."""
        begin = perf_counter()
        bat = self._bats.next_bat(self, context, last=current,
                                  after_bat=current.phase == BATTING,
                                  now=t + self._preview)
        if bat is None:
            return current
        start_time, crossing = bat
        return self._try_plan(current, t, context, start_time=start_time,
                              crossing=crossing, begin=begin)

    def _try_plan(self, current, t, context, *, start_time=None,
                  crossing=None, begin=None):
        """A plan from the reference at `start_time` (default now; when
        given, the current reference is flown until then) for `crossing`
        (default the tracker's prediction, if the ball is seen), its wall
        time counted from `begin` (perf_counter; default now)."""
        if current.failure is not None and not self._due(current, t):
            return current
        later = start_time is not None
        if not later:
            start_time = t
        if crossing is None:
            if BallEstimate(
                    self.ball_estimate_port.Eval(context)).valid != 1.0:
                return current
            crossing = crossing_from_prediction(
                self.prediction_port.Eval(context))
            if crossing is not None and not self._bats.takes(crossing):
                return current  # the other vehicle's ball (passing)
        begin = perf_counter() if begin is None else begin
        try:
            if crossing is None:
                raise PlanningFailure(
                    "the ball does not descend through the batting plane")
            terminal, reference, choice = self._plan(
                context, time=start_time, crossing=crossing,
                start=current.reference.state_at(start_time))
        except PlanningFailure as failure:
            # Keep the first reason: later attempts only find less time.
            return dataclasses.replace(
                current, failure=current.failure or str(failure),
                replan_time=t, check_time=t,
                compute=_timed(current, begin, crossing is not None))
        if later:
            reference = current.reference.followed_by(reference)
        return dataclasses.replace(
            current, phase=BATTING, reference=reference, terminal=terminal,
            plan_time=current.plan_time if current.plan_time is not None
            else t, replan_time=t, check_time=t, failure=None,
            choice=choice, compute=_timed(current, begin))

    def _try_replan(self, current, t, context):
        terminal = current.terminal
        start = t + self._preview
        cutoff = current.segment_two_start - self._params.replan_cutoff
        if start > cutoff or not self._due(current, t):
            return current
        crossing = self.predicted_crossing(context)
        checked = dataclasses.replace(current, check_time=t)
        # A crossing already past is the last bat's ball (juggling: the
        # tracker still coasting its incoming flight).
        if crossing is None or crossing.time <= start or (
                abs(crossing.time - terminal.time) <= self._params.replan_time
                and np.linalg.norm(crossing.position - terminal.ball_position)
                <= self._params.replan_distance):
            return checked
        begin = perf_counter()
        try:
            terminal, reference, choice = self._plan(
                context, time=start, crossing=crossing,
                start=current.reference.state_at(start))
        except PlanningFailure:
            # keep flying the plan that is feasible
            return dataclasses.replace(checked,
                                       compute=_timed(current, begin))
        if self._too_hard(current, choice, crossing):
            return dataclasses.replace(checked,
                                       compute=_timed(current, begin))
        return dataclasses.replace(
            checked, reference=reference, terminal=terminal, replan_time=t,
            replans=current.replans + 1, choice=choice,
            compute=_timed(current, begin))

    def _too_hard(self, current, choice, crossing) -> bool:
        """Whether a replan to `choice` for `crossing` is dropped: its
        peak effort is above planner.replan_effort and the current plan's,
        and the batting point moved at most
        planner.forced_replan_distance (single throws: a juggling bat's
        replans follow the batted ball as the tracker re-acquires it)."""
        params = self._params
        if not self._bats.gates_replans:
            return False
        moved = np.linalg.norm(crossing.position
                               - current.terminal.ball_position)
        return (choice.effort > max(params.replan_effort,
                                    current.choice.effort)
                and moved <= params.forced_replan_distance)

    def _bat_over(self, current, t, context) -> bool:
        """The bat is over when the ball rises near the quadrotor after
        segment two began, or, past the batting time, unless the ball is
        still seen coming down above it (late); at the latest after
        planner.extension."""
        ball = BallEstimate(self.ball_estimate_port.Eval(context))
        q = QuadrotorState(self.quadrotor_state_port.Eval(context))
        near = np.linalg.norm(ball[ESTIMATE_STATE][BALL_POSITION]
                              - q[QUADROTOR_POSITION]) < self._params.bat_range
        seen = ball.valid == 1.0
        rising_near = (seen and ball.vz > 0 and near
                       and t > current.segment_two_start)
        still_coming = seen and ball.vz < 0 and ball.z > q.z
        past = t > current.terminal.time
        return (rising_near or (past and not still_coming)
                or t > current.terminal.time + self._params.extension)

    def _start_return(self, current, t, context):
        return dataclasses.replace(
            current, phase=RETURNING, return_time=t,
            reference=plan_return(self.scenario, time=t,
                                  start=current.reference.state_at(t),
                                  disturbance=self.disturbance(context),
                                  clearance=self._bats.clearance(self,
                                                                 context)))

    def _calc_reference(self, context, output):
        output.SetFromVector(self.planner_state(context).reference
                             .output_vector(context.get_time()
                                            + self._preview))

    def _calc_feedforward(self, context, output):
        feedforward = self.planner_state(context).reference.feedforward(
            context.get_time() + self._preview + self._lead)
        if not self._flatness:
            feedforward[COMMAND_DERIVATIVES] = 0.0
        output.SetFromVector(feedforward)

    def _calc_time_to_go(self, context, output):
        planner = self.planner_state(context)
        if planner.phase == BATTING:
            output.SetFromVector([planner.terminal.time - context.get_time()
                                  - self._preview])
        else:
            output.SetFromVector([-1.0])

    def _calc_trajectory(self, context, output):
        output.set_value(self.planner_state(context).reference)

    def _calc_desired_state(self, context, output):
        output.SetFromVector(self.planner_state(context).reference
                             .output_vector(context.get_time()))


def add_batting_planner(builder, scenario: PlanningView, estimates, *,
                        preview: float, plan=None) -> BattingPlanner:
    """Adds the ground station's "planner" (BattingPlanner with `preview`
    and `plan`, default plan_batting) on the station's `estimates`
    (controllers.Estimates: the quadrotor state, the ball estimate and the
    prediction); returns it."""
    planner = builder.AddNamedSystem("planner", BattingPlanner(
        scenario, preview=preview, plan=plan))
    for port in ("quadrotor_state", "ball_estimate", "prediction"):
        builder.Connect(getattr(estimates, port), planner.GetInputPort(port))
    return planner
