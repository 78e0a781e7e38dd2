"""The BattingPlanner's bats, from one bat to the next (its strategies:
SingleThrow, JugglingBats, PassingBats): what each bat is aimed at, when
the next bat is planned and for which crossing, how long the ball's
flight between bats lasts, and the strokes (planning/juggling_stroke.py)
the planner tries for a juggling bat. A single throw's bat has none of
these."""

import dataclasses

import numpy as np

from quadbat_drake.planning.ball_flight import (
    ShootingFailure,
    post_batting_velocity,
)
from quadbat_drake.planning.batting_plan import (
    BatTask,
    choose,
    plan_batting,
    plan_return,
    reachable_terminals,
)
from quadbat_drake.planning.candidate_search import Candidates
from quadbat_drake.planning.clearance import (
    Clearance,
    TrackedPlan,
    own_batting_point,
)
from quadbat_drake.planning.effort import EffortLimits, effort
from quadbat_drake.planning.juggling_stroke import (
    accelerations,
    catch_state,
    drift_free_terminal,
    levels,
    normal_thrust,
    periodic_levels,
    stroke_reference,
)
from quadbat_drake.planning.terminal_state import TerminalState
from quadbat_drake.planning.view import PlanningView
from quadbat_drake.plants.ball_model import (
    PlaneCrossing,
    predict_plane_crossing,
)
from quadbat_drake.scenario import (
    GRAVITY,
    BallParams,
    PlannerParams,
)
from quadbat_drake.signals import (
    AIM_TARGET,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    Aim,
    QuadrotorState,
)

# Instants over passing.guard_horizon at which the separation guard
# compares the two vehicles' tracked plans
_GUARD_SAMPLES = 9


def next_bat_interval(scenario: PlanningView, terminal: TerminalState,
                      ball: BallParams) -> float:
    """s from the bat of `terminal` until the ball, flying as `ball`,
    comes back down through the batting plane (drag-free if it does not:
    twice its rise)."""
    crossing = predict_plane_crossing(
        terminal.ball_position, terminal.ball_velocity_after,
        scenario.batting.height, ball)
    if crossing is None:
        return 2 * max(terminal.ball_velocity_after[2], 0.0) / GRAVITY
    return crossing.time


def stroke_shapes(planner: PlannerParams) -> tuple[np.ndarray, np.ndarray]:
    """(push, ramp) (s): every juggling stroke's shape the planner tries,
    each of planner.push_durations with each of planner.ramp_durations."""
    push, ramp = np.meshgrid(planner.push_durations, planner.ramp_durations,
                             indexing="ij")
    return push.ravel(), ramp.ravel()


def shortest_stroke(planner: PlannerParams) -> float:
    """s, the shortest stroke's push and its two ramps (the first of
    planner.push_durations and of planner.ramp_durations, ascending): the
    least time from the catch ramp to the bat."""
    return planner.push_durations[0] + 2 * planner.ramp_durations[0]


def level_efforts(terminal: TerminalState, levels, mass: float,
                  limits: EffortLimits) -> tuple[np.ndarray, np.ndarray,
                                                 np.ndarray]:
    """(effort, thrust (N), rotor thrusts (N)), shapes (...), (...) and
    (..., 4), of a stroke's constant vertical accelerations `levels`
    (..., m/s^2) flown by a vehicle of `mass` (kg) with the thrust along
    `terminal`'s racket normal, its attitude held (no angular
    acceleration)."""
    thrust = normal_thrust(terminal, levels, mass)
    attitude = np.broadcast_to([terminal.phi, terminal.theta],
                               thrust.shape + (2,))
    peak, rotors = effort(thrust, attitude, np.zeros_like(attitude), limits)
    return peak, thrust, rotors


def stroke_candidates(scenario: PlanningView, terminals, ball: BallParams, *,
                      time: float, start: np.ndarray, limits: EffortLimits,
                      disturbance: np.ndarray) -> Candidates:
    """Candidates of the juggling strokes (planning/juggling_stroke.py)
    to each of `terminals` from `start` at `time` s, one per stroke
    shape (stroke_shapes) that leaves the fall at least
    planner.min_segment_one, with the racket's drift_free_terminal
    velocity across its normal; flown under `disturbance` (m/s^2).
    Segment two's effort is the largest of the push's, the bat's and the
    follow-through's fall (towards the next bat, next_bat_interval after
    each terminal's for the ball flying as `ball`)."""
    mass = scenario.quadrotor.mass
    push, ramp = stroke_shapes(scenario.planner)
    rows = []
    for j, terminal in enumerate(terminals):
        period = next_bat_interval(scenario, terminal, ball)
        fall = terminal.time - time - push - 2 * ramp
        keep = fall >= scenario.planner.min_segment_one
        p, h, fall = push[keep], ramp[keep], fall[keep]
        shaped = drift_free_terminal(terminal, p, h, period, disturbance)
        A, f = levels(start, time, shaped, p, h)
        follow = periodic_levels(shaped, period, p, h)[1]
        level_effort, level_thrusts, level_rotors = level_efforts(
            terminal, np.stack([A, np.zeros_like(A), follow], -1), mass,
            limits)
        attitude = np.array([terminal.phi, terminal.theta])
        worst = np.argmax(np.nan_to_num(level_effort, nan=np.inf), axis=-1)
        pick = np.arange(len(p))
        rows.append((
            np.full(len(p), j), p + 2 * h, level_thrusts[:, 0], h,
            np.full(len(p), terminal.time),
            catch_state(shaped, p, h, A, f, disturbance), fall,
            level_effort[pick, worst], level_thrusts[pick, worst],
            np.broadcast_to(attitude, (len(p), 2)),
            level_rotors[pick, worst],
            np.stack(np.broadcast_arrays(
                terminal.position, shaped.racket_velocity,
                accelerations(terminal, 0.0, disturbance)), axis=-2)))
    (terminal, tau, thrust, ramp, bat_time, end, duration, two, two_thrust,
     two_attitude, two_rotors, bat) = (np.concatenate(x) for x in zip(*rows))
    zeros = np.zeros(len(tau))
    return Candidates(terminal, tau, zeros, thrust, zeros, bat_time, start,
                      end, np.full(len(tau), time), duration, two,
                      two_thrust, two_attitude, two_rotors, bat, mass,
                      limits, disturbance, ramp)


def stroke_plan(scenario: PlanningView, terminal: TerminalState, *,
                push: float, ramp: float, time: float, start,
                ball: BallParams, disturbance):
    """(terminal, reference) of the stroke with a push of `push` s and
    ramps of `ramp` s from `start` = [p, v, a, jerk, snap] at `time` s to
    the bat of `terminal` (with its drift_free_terminal velocity across
    the normal) and into the fall for the next bat, for the ball flying
    as `ball`, under `disturbance` (m/s^2)."""
    period = next_bat_interval(scenario, terminal, ball)
    terminal = drift_free_terminal(terminal, push, ramp, period, disturbance)
    return terminal, stroke_reference(
        start_time=time, start=start, terminal=terminal,
        mass=scenario.quadrotor.mass, push=push, ramp=ramp, period=period,
        disturbance=disturbance)


def plan_juggling_bat(scenario: PlanningView, *, time: float, start,
                      crossing: PlaneCrossing, target=None,
                      ball: BallParams | None = None,
                      apex: float | None = None,
                      restitution: float | None = None, disturbance=None):
    """(terminal, reference, PlanChoice) of a juggling bat, its arguments
    plan_batting's (planning/batting_plan.py): the strokes of
    stroke_candidates, chosen as plan_batting chooses, and no return
    after the bat; raises PlanningFailure when none can be flown."""
    task = BatTask.of(scenario, time=time, start=start, crossing=crossing,
                      target=target, ball=ball, apex=apex,
                      restitution=restitution, disturbance=disturbance)
    flights, terminals, first_failure = reachable_terminals(
        scenario, task, shortest_stroke(scenario.planner))
    candidates = stroke_candidates(
        scenario, terminals, task.ball, time=time, start=task.start,
        limits=task.limits, disturbance=task.disturbance)
    choice, k = choose(scenario, task, candidates, flights, terminals,
                       first_failure)
    return (*stroke_plan(
        scenario, terminals[candidates.terminal[k]],
        push=choice.push_duration, ramp=choice.ramp_duration, time=time,
        start=task.start, ball=task.ball, disturbance=task.disturbance),
        choice)


class Bats:
    """The strategy of the BattingPlanner's bats, its defaults a single
    vehicle's: every crossing is its bat, and it keeps clear of and evades
    nothing."""

    def takes(self, crossing: PlaneCrossing) -> bool:
        """Whether the ball's `crossing` is one of this vehicle's bats:
        every crossing, one vehicle alone."""
        return True

    def clearance(self, planner, context) -> None:
        """None: one vehicle keeps clear of nothing."""
        return None

    def evasion(self, planner, context, current, t) -> None:
        """None: one vehicle has nothing to evade."""
        return None


class SingleThrow(Bats):
    """The bat of a single throw, for the BattingPlanner: aimed at the
    planner's target parameter; no bat follows it. Its replans pass the
    planner's effort gate (planner.replan_effort)."""

    gates_replans = True

    def __init__(self):
        self.plan = plan_batting  # looked up now: a test may record it

    def aim(self, planner, context) -> dict:
        """plan_batting's aim: the `planner`'s target in `context`."""
        return {"target": planner.target(context)}

    def next_bat(self, planner, context, *, last, after_bat: bool,
                 now: float) -> None:
        """None: nothing follows the bat."""
        return None


class JugglingBats(Bats):
    """The bats of a juggling run (juggling.enabled), for the
    BattingPlanner: each is aimed by the planner's ``aim`` input (the Aim
    layout, from the JugglingLearner: target, apex height and COR), and
    when one is over the next is planned at once (next_bat). Its replans
    do not pass the effort gate (planner.replan_effort): they follow the
    batted ball as the tracker re-acquires it, and with the gate a 20-bat
    development run (juggle.py --bats 20, seed 0) landed 0.040 m off at
    the 90th percentile against 0.017 m without."""

    gates_replans = False
    plan = staticmethod(plan_juggling_bat)  # each bat's plan

    def __init__(self, scenario: PlanningView):
        self._height = scenario.batting.height
        self._min_interval = scenario.planner.min_bat_interval

    def aim(self, planner, context) -> dict:
        """plan_batting's aim (target, apex, restitution) of the
        `planner`'s ``aim`` input in `context`."""
        given = Aim(planner.aim_port.Eval(context))
        return {"target": np.array(given[AIM_TARGET]),
                "apex": float(given.apex_height),
                "restitution": float(given.restitution)}

    def next_bat(self, planner, context, *, last, after_bat: bool,
                 now: float) -> tuple[float, PlaneCrossing] | None:
        """(start time (s), crossing) of the plan of the bat after the
        `last` one (the planner's PlannerState), or None: for the batted
        ball as the `planner`'s tracker predicts it (a crossing at least
        planner.min_bat_interval s after the last bat) or, right `after_bat`,
        until the tracker has re-acquired it, for the flight the last bat
        was planned to give it; from `now` (s) or, after a bat, the end of
        its release ramp if that is later (the fall, where the stroke's
        jerk and snap are zero)."""
        crossing = planner.predicted_crossing(context)
        terminal = last.terminal
        if (crossing is None
                or crossing.time < terminal.time + self._min_interval):
            if not after_bat:
                return None
            crossing = predict_plane_crossing(
                terminal.ball_position, terminal.ball_velocity_after,
                self._height, planner.ball(context))
            if crossing is None:
                return None
            crossing = dataclasses.replace(
                crossing, time=terminal.time + crossing.time)
        if after_bat:
            now = max(now, terminal.time + last.choice.ramp_duration)
        return now, crossing


class PassingBats(JugglingBats):
    """The bats of one of two vehicles passing a ball (passing.enabled),
    for the BattingPlanner: each aimed by ``aim`` (the JugglingLearner's)
    at the other vehicle's batting point and planned as a single throw's
    bat (plan_batting: segment one, the racket's attitude held through
    segment two, the return home checked; its replans through the effort
    gate), clear of the other vehicle's plan (the planner's
    ``other_trajectory``: planning/clearance.py). It takes only a ball
    coming to this vehicle: crossing within passing.separation / 2 of its
    home, horizontally (nearer it than the other's), flying towards it
    from the other's batting point (the tracker's first predictions of a
    ball this vehicle has just batted can fall short of the other's
    reach, but not fly back). Right after a bat it plans the next one, for
    the pass the other is to send back (expected_return), and replans
    when the tracker sees the ball coming: a vehicle that waited for the
    ball at home would have about a second to bat it, too little for the
    wind-up that keeps its racket's tilt from carrying it towards the
    other."""

    gates_replans = True
    plan = staticmethod(plan_batting)

    def __init__(self, scenario: PlanningView):
        super().__init__(scenario)
        self._scenario = scenario
        self._home = np.asarray(scenario.quadrotor.home_position)[:2]
        self._reach = scenario.passing.separation / 2
        # horizontal, from the other vehicle's batting point to this home
        self._towards = self._home - np.asarray(
            scenario.juggling.batting_point)
        self._point = own_batting_point(scenario)

    def takes(self, crossing: PlaneCrossing) -> bool:
        return bool(np.linalg.norm(crossing.position[:2] - self._home)
                    < self._reach
                    and crossing.velocity[:2] @ self._towards > 0)

    def clearance(self, planner, context) -> Clearance | None:
        """The clearance from the other vehicle's plan (the `planner`'s
        ``other_trajectory`` in `context`), None when it is not
        connected."""
        port = planner.other_trajectory_port
        if not port.HasValue(context):
            return None
        return Clearance.of(self._scenario, port.Eval(context))

    def evasion(self, planner, context, current, t: float):
        """The return home that flies instead of the `current` plan (a
        PlannerState) at `t` s when the separation guard trips
        (passing.guard), else None. It trips when this plan and the
        other's plan as it will be met (tracked_other) come within
        passing.min_separation + passing.guard_margin of each other within
        passing.guard_horizon s; the return (plan_return, clear of the
        other's tracked plan) flies if it keeps them farther apart over
        that horizon (a vehicle whose own plan runs away from the other
        keeps it)."""
        passing = self._scenario.passing
        tracked = self.tracked_other(planner, context, current.reference, t)
        if tracked is None:
            return None
        times = t + np.linspace(0.0, passing.guard_horizon, _GUARD_SAMPLES)
        guard = Clearance(tracked,
                          passing.min_separation + passing.guard_margin)
        gap = guard.gaps(current.reference.positions_at(times), times).min()
        if gap >= guard.distance:
            return None
        back = plan_return(self._scenario, time=t,
                           start=current.reference.state_at(t),
                           disturbance=planner.disturbance(context),
                           clearance=Clearance.of(self._scenario, tracked))
        if guard.gaps(back.positions_at(times), times).min() <= gap:
            return None
        return back

    def tracked_other(self, planner, context, own, t: float):
        """The other vehicle's plan (``other_trajectory``) as this
        vehicle's plan `own` (a Reference) meets it from `t` s on: shifted
        by both measured tracking errors (``quadrotor_state`` from `own`,
        ``other_state`` from the other's plan) and their rates, for
        passing.guard_horizon s (TrackedPlan); None when the guard is off
        or either input is not connected."""
        passing = self._scenario.passing
        if not (passing.guard and planner.other_state_port.HasValue(context)
                and planner.other_trajectory_port.HasValue(context)):
            return None
        other = planner.other_trajectory_port.Eval(context)

        def error(port, reference):
            state = QuadrotorState(port.Eval(context))
            p, v = reference.state_at(t)[:2]
            return (np.asarray(state[QUADROTOR_POSITION]) - p,
                    np.asarray(state[QUADROTOR_VELOCITY]) - v)
        mine, mine_rate = error(planner.quadrotor_state_port, own)
        theirs, theirs_rate = error(planner.other_state_port, other)
        return TrackedPlan(other, t, theirs - mine, theirs_rate - mine_rate,
                           passing.guard_horizon)

    def aim(self, planner, context) -> dict:
        """JugglingBats.aim, and the clearance from the other's plan."""
        return {**super().aim(planner, context),
                "clearance": self.clearance(planner, context)}

    def expected_return(self, terminal: TerminalState,
                        ball: BallParams) -> PlaneCrossing | None:
        """The crossing (absolute time) of the ball batted as `terminal`
        plans, flying as `ball`, once the other vehicle has batted it
        back as planned: from where it comes down through the other's
        batting plane to this vehicle's batting point, with its apex
        juggling.apex_height above it; None when a flight does not come
        down or cannot be shot."""
        scenario = self._scenario
        there = predict_plane_crossing(
            terminal.ball_position, terminal.ball_velocity_after,
            self._height, ball)
        if there is None:
            return None
        try:
            velocity = post_batting_velocity(
                there.position, self._point, ball,
                flight_time=scenario.batting.flight_time,
                apex=scenario.juggling.apex_height)
        except ShootingFailure:
            return None
        back = predict_plane_crossing(there.position, velocity,
                                      self._height, ball)
        if back is None:
            return None
        return dataclasses.replace(
            back, time=terminal.time + there.time + back.time)

    def next_bat(self, planner, context, *, last, after_bat: bool,
                 now: float) -> tuple[float, PlaneCrossing] | None:
        """(now, crossing) of the next bat's plan: the `planner`'s
        tracker's prediction of the ball coming down to this vehicle at
        least planner.min_bat_interval s after the `last` bat or, right
        `after_bat`, the expected_return of its ball; else None."""
        crossing = planner.predicted_crossing(context)
        if (crossing is None
                or crossing.time < last.terminal.time + self._min_interval):
            if not after_bat:
                return None
            crossing = self.expected_return(last.terminal,
                                            planner.ball(context))
            if crossing is None:
                return None
        return now, crossing
