"""The plan of one bat: the terminal state at the batting point (Eq. 32),
the reference to it (segment one and segment two of Section 4.1) chosen
among the candidates for about the least peak effort, and the return
home after it; and the steps a juggling bat's plan shares
(juggling_bats.plan_juggling_bat): its task, the flight times it can
reach, the choice among candidates."""

import dataclasses
from dataclasses import dataclass

import numpy as np

from quadbat_drake.planning.ball_flight import (
    ShootingFailure,
    post_batting_velocity,
    velocities_to_reach,
    velocity_to_reach,
)
from quadbat_drake.planning.candidate_search import (
    EFFORT_SAMPLES,
    refine,
    segment_two_durations,
    select,
    sideways_velocity,
    throw_candidates,
)
from quadbat_drake.planning.effort import (
    EffortLimits,
    effort,
    sampled_peak,
)
from quadbat_drake.planning.reference import (
    Reference,
    batting_reference,
    boundary_samples,
    return_reference,
    segment_two_start_state,
)
from quadbat_drake.planning.clearance import Clearance
from quadbat_drake.planning.terminal_state import TerminalState, terminal_state
from quadbat_drake.planning.view import PlanningView
from quadbat_drake.plants.ball_model import PlaneCrossing
from quadbat_drake.scenario import (
    GRAVITY,
    BallParams,
    RacketParams,
)
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    COMMAND_ATTITUDE_ACCELERATIONS,
    Command,
)

_RETURN_SAMPLES = 41  # samples of a return for its peak effort


@dataclass(frozen=True)
class PlanChoice:
    """What the planner chose for one plan."""
    flight_time: float | None  # s, batting point to target (None: apex)
    # s, T - t1: the attitude is the racket's from t1 (juggling: the
    # catch ramp, the push and the ramp to the bat)
    segment_two_duration: float
    segment_two_thrust: float | None  # N (None: the variant's own)
    cruise: float  # sideways velocity at t1 / average speed of segment one
    start_delay: float  # s, hold before segment one
    effort: float  # peak effort of the reference (planning/effort.py)
    ramp_duration: float | None = None  # s, juggling: each stroke ramp

    @property
    def push_duration(self) -> float | None:
        """s, juggling: the stroke's push at constant thrust."""
        if self.ramp_duration is None:
            return None
        return self.segment_two_duration - 2 * self.ramp_duration


class PlanningFailure(Exception):
    """The batting task is infeasible; the message says why, in words."""


def flight_times(scenario: PlanningView) -> list[float | None]:
    """Batted flight times to try: None (the apex decides) when
    batting.apex_height is set, batting.flight_time for the fixed
    planner, else batting.flight_time_range in planner.flight_time_step
    steps."""
    if scenario.batting.apex_height is not None:
        return [None]
    if scenario.planner.kind == "fixed":
        return [scenario.batting.flight_time]
    lo, hi = scenario.batting.flight_time_range
    return np.arange(lo, hi + 1e-9,
                     scenario.planner.flight_time_step).tolist() or [lo]


def batting_terminals(scenario: PlanningView, crossing: PlaneCrossing, target,
                      ball: BallParams, apex: float | None,
                      racket: RacketParams):
    """[(flight time, TerminalState)] for each batted flight time that can
    reach `target` (m) flying as `ball` (on the path whose apex is `apex`
    m above the batting point, when set) off `racket`; raises
    PlanningFailure when none can."""
    times = [None] if apex is not None else flight_times(scenario)
    try:
        if times == [None]:
            velocities = [post_batting_velocity(
                crossing.position, target, ball,
                flight_time=scenario.batting.flight_time, apex=apex)]
        elif len(times) == 1:
            velocities = [velocity_to_reach(crossing.position, target,
                                            times[0], ball)]
        else:
            velocities = velocities_to_reach(crossing.position, target,
                                             times, ball)
    except ShootingFailure as failure:
        raise PlanningFailure(f"the target cannot be reached: {failure}")
    found = [(t, terminal_state(crossing, v, racket, ball.radius))
             for t, v in zip(times, velocities) if np.all(np.isfinite(v))]
    if not found:
        raise PlanningFailure(
            f"the target cannot be reached: no velocity takes the ball from "
            f"{np.round(crossing.position, 3).tolist()} to "
            f"{np.round(target, 3).tolist()} in "
            f"{times[0]:.3f} to {times[-1]:.3f} s")
    return found


def return_efforts(scenario: PlanningView, bat, limits: EffortLimits,
                   disturbance) -> np.ndarray:
    """The least peak effort of a return home (return_reference, at
    planner.return_duration times each of planner.return_checks) from
    each bat state `bat` (..., 3, 3) = [p, v, a], flown under
    `disturbance` (m/s^2): a bat from which every return home in time
    needs more than planner.return_effort leaves the vehicle to dive or
    to tumble. (Passing: the return keeps clear of the other's plan when
    it is flown, plan_return, not here, where the other's plan holds its
    next wind-up, which it does not fly if this vehicle returns: with
    that check, the run of development seed 0 came within the minimum
    separation at 14.5 s; without, it made its 50 passes.)"""
    q = scenario.quadrotor
    start = np.concatenate([bat, np.zeros(bat.shape[:-2] + (2, 3))],
                           axis=-2)
    end = np.zeros((5, 3))
    end[0] = q.home_position
    least = np.full(bat.shape[:-2], np.inf)
    for stretch in scenario.planner.return_checks:
        d = boundary_samples(start, np.broadcast_to(end, start.shape),
                             scenario.planner.return_duration * stretch,
                             EFFORT_SAMPLES)
        peak = sampled_peak(d, q.mass, limits, disturbance).max(axis=-1)
        least = np.minimum(least, peak)
    return least


def aim_sensitivity(terminal: TerminalState, restitution: float,
                    flight_time: float | None) -> float:
    """Aiming error per radian of racket attitude error (m/rad), drag-free:
    tilting the racket by delta turns the rebound by about (1 + COR) times
    the normal approach speed times delta, for the flight time (for an
    apex-defined flight, the drag-free time up and down)."""
    approach = abs(float((terminal.ball_velocity_before
                          - terminal.racket_velocity) @ terminal.normal))
    if flight_time is None:
        flight_time = 2 * max(terminal.ball_velocity_after[2], 0.0) / GRAVITY
    return (1 + restitution) * approach * flight_time


def _with_returns(scenario: PlanningView, task: "BatTask", found,
                  candidates) -> list:
    """`found` with, last in each, whether the bat of the candidate (of
    `candidates`, by its index, last in each of `found`) leaves a return
    home within planner.return_effort (return_efforts) for `task`:
    checked for those select can choose (within planner.effort_tolerance
    of the least effort; passing, where a bat without one is none, for
    all)."""
    planner = scenario.planner
    if not scenario.passing.enabled:
        least = min(f[0] for f in found)
        near = [i for i, f in enumerate(found)
                if f[0] <= least + planner.effort_tolerance]
    else:
        near = list(range(len(found)))
    index = [found[i][-1] for i in near]
    returns = dict(zip(near, return_efforts(
        scenario, candidates.bat[index], task.limits, task.disturbance)
        <= planner.return_effort))
    return [(*f, bool(returns.get(i, False))) for i, f in enumerate(found)]


@dataclass(frozen=True)
class BatTask:
    """What one plan is for, its defaults settled (plan_batting's
    arguments): the plan starts at `time` s from `start` = [p, v, a,
    jerk, snap] (5, 3); the ball crosses the batting plane as `crossing`
    predicts and is batted to `target` (m) flying as `ball`, with its apex
    `apex` m above the batting point (None: the flight time decides), off
    `racket`, in a world that adds the constant acceleration
    `disturbance` (m/s^2, inertial), keeping `clearance` (passing: from
    the other vehicle's plan; None alone)."""
    time: float
    start: np.ndarray
    crossing: PlaneCrossing
    target: np.ndarray
    ball: BallParams
    apex: float | None
    racket: RacketParams
    disturbance: np.ndarray
    limits: EffortLimits
    clearance: Clearance | None

    @classmethod
    def of(cls, scenario: PlanningView, *, time: float, start,
           crossing: PlaneCrossing, target=None,
           ball: BallParams | None = None, apex: float | None = None,
           restitution: float | None = None, disturbance=None,
           clearance: Clearance | None = None) -> "BatTask":
        """The task of plan_batting's arguments, each unset one the
        scenario's (target: batting.target, ball: scenario.ball, apex:
        batting.apex_height, restitution: racket.restitution, no
        disturbance, no clearance)."""
        return cls(
            time, np.asarray(start, dtype=float), crossing,
            scenario.batting.target if target is None else target,
            scenario.ball if ball is None else ball,
            scenario.batting.apex_height if apex is None else apex,
            scenario.racket if restitution is None else dataclasses.replace(
                scenario.racket, restitution=restitution),
            np.zeros(3) if disturbance is None
            else np.asarray(disturbance, dtype=float),
            EffortLimits.of(scenario.quadrotor, scenario.controller),
            clearance)


def check_batting_point(terminal: TerminalState,
                        clearance: Clearance | None) -> None:
    """Raises PlanningFailure when the bat of `terminal` comes within the
    `clearance` of the other vehicle's plan (passing; None: alone)."""
    if clearance is not None and clearance.violated(terminal.position,
                                                    terminal.time):
        raise PlanningFailure(clearance.breach(
            f"the batting point {np.round(terminal.position, 2).tolist()}",
            " at the bat"))


def reachable_terminals(scenario: PlanningView, task: BatTask,
                        shortest: float):
    """(flight times, TerminalStates, why the first cannot be flown or
    None) of the batted flight times (batting_terminals) that leave
    segment one planner.min_segment_one s before a segment two of
    `shortest` s; raises PlanningFailure when none does."""
    planner = scenario.planner
    flights, terminals, first_failure = [], [], None
    for i, (flight_time, terminal) in enumerate(batting_terminals(
            scenario, task.crossing, task.target, task.ball, task.apex,
            task.racket)):
        room = terminal.time - shortest - task.time
        if room < planner.min_segment_one:
            if i == 0:
                first_failure = PlanningFailure(
                    f"the batting point is out of reach in the time left "
                    f"({max(room, 0.0):.2f} s for segment one, need "
                    f"{planner.min_segment_one} s)")
            continue
        flights.append(flight_time)
        terminals.append(terminal)
    if not terminals:
        raise first_failure
    return flights, terminals, first_failure


def choose(scenario: PlanningView, task: BatTask, candidates, flights,
           terminals, first_failure, *,
           returns=None) -> tuple[PlanChoice, int]:
    """(PlanChoice, the index of the candidate chosen) among `candidates`
    (candidate_search.Candidates of `terminals`, reached with
    `flights`): about the least peak effort (select), for the fixed
    planner the first within the limits. returns(found, candidates):
    `found` with whether each bat leaves a return home (_with_returns;
    None: no return follows). Raises PlanningFailure, the first flight
    time's reason (`first_failure`, else the candidates'), when none is
    within the limits."""
    planner = scenario.planner
    lower = candidates.lower_bounds()
    fixed = planner.kind == "fixed"
    # The peak efforts of the candidates that can be near the least
    # (fixed planner: of all within the limits, the first of which it
    # takes).
    peak = refine(lower, candidates.peaks,
                  (lambda best: 1.0) if fixed else
                  (lambda best: min(best + planner.effort_tolerance, 1.0)))
    # found: (peak effort, aim sensitivity, tau, index into candidates) of
    # each candidate within the limits
    found = []
    for j, (flight_time, terminal) in enumerate(zip(flights, terminals)):
        feasible = np.nonzero((candidates.terminal == j)
                              & (peak <= 1.0))[0][:1 if fixed else None]
        sensitivity = aim_sensitivity(terminal, task.racket.restitution,
                                      flight_time)
        found += [(peak[k], sensitivity, candidates.tau[k], k)
                  for k in feasible]
    if not found:  # the first flight time's reason
        if first_failure is not None:
            raise first_failure
        mine = np.flatnonzero(candidates.terminal == 0)
        known = np.where(np.isnan(peak), lower, peak)[mine]
        raise PlanningFailure(candidates.explain(
            int(mine[np.argmin(known)]), scenario.ball.release_time))
    found = ([(*f, True) for f in found] if returns is None
             else returns(found, candidates))
    if scenario.passing.enabled:
        # a bat without a return home is none
        found = [f for f in found if f[-1]]
        if not found:
            raise PlanningFailure(
                "no bat leaves a return home within planner.return_effort")
    *_, k, _ = select(found, planner)
    ramp = None if np.isnan(candidates.ramp[k]) else float(candidates.ramp[k])
    return PlanChoice(
        flights[candidates.terminal[k]], float(candidates.tau[k]),
        None if np.isnan(candidates.thrust[k])
        else float(candidates.thrust[k]),
        float(candidates.cruise[k]), float(candidates.delay[k]),
        float(peak[k]), ramp), k


def plan_batting(scenario: PlanningView, *, time: float, start,
                 crossing: PlaneCrossing, target=None,
                 ball: BallParams | None = None, apex: float | None = None,
                 restitution: float | None = None, disturbance=None,
                 clearance: Clearance | None = None):
    """Terminal state (Eq. 32), reference (Section 4.1) and PlanChoice for
    a single throw's bat: a plan starting at `time` s from `start` = [p,
    v, a, jerk, snap] (5, 3), the ball crossing the batting plane at
    absolute time `crossing.time`, batted to `target` (m; default
    batting.target) on a flight with `ball`'s drag (default scenario.ball;
    the planner system passes the drag coefficient the tracker
    identified) whose apex is `apex` m above the batting point (default
    batting.apex_height; unset: the flight time decides), off a racket
    whose COR is `restitution` (default racket.restitution), in a world
    that adds the constant acceleration `disturbance` (m/s^2, inertial;
    default none: the Smith predictor's estimate of the wind, so that the
    racket attitude held in segment two is Eq. 32's), keeping
    `clearance` (passing: from the other vehicle's plan, through segment
    one and at the bat; default none); raises
    PlanningFailure when it cannot be flown.

    Optimal planner: every batted flight time, segment-two duration,
    segment-two thrust, sideways velocity at t1 and, from a reference at
    rest, start delay is tried (candidate_search.throw_candidates); of
    those within the limits, select picks one with about the least peak
    effort, whose bat leaves a return home within planner.return_effort
    (return_efforts) if one such does. Fixed planner: the first of its
    segment-two durations whose reference is within the limits. The
    tuning (planner.*) is the scenario's planner section. (A juggling
    bat: juggling_bats.plan_juggling_bat.)"""
    task = BatTask.of(scenario, time=time, start=start, crossing=crossing,
                      target=target, ball=ball, apex=apex,
                      restitution=restitution, disturbance=disturbance,
                      clearance=clearance)
    planner = scenario.planner
    flights, terminals, first_failure = reachable_terminals(
        scenario, task, segment_two_durations(scenario).min())
    check_batting_point(terminals[0], clearance)
    at_rest = not np.any(np.abs(task.start[1:]) > 1e-9)
    candidates = throw_candidates(
        scenario, terminals, time=time, start=task.start, at_rest=at_rest,
        limits=task.limits, disturbance=task.disturbance,
        clearance=clearance)
    choice, k = choose(
        scenario, task, candidates, flights, terminals, first_failure,
        returns=lambda found, candidates: _with_returns(
            scenario, task, found, candidates))
    terminal = terminals[candidates.terminal[k]]
    sideways = sideways_velocity(
        scenario, terminal, task.start[0], time + choice.start_delay,
        choice.segment_two_duration, choice.cruise,
        np.nan if choice.segment_two_thrust is None
        else choice.segment_two_thrust, task.disturbance)
    tangential = segment_two_start_state(
        terminal, choice.segment_two_duration, mass=scenario.quadrotor.mass,
        variant=planner.reference, thrust=choice.segment_two_thrust,
        sideways=sideways, disturbance=task.disturbance)[3]
    terminal = dataclasses.replace(terminal,
                                   tangential_velocity=np.reshape(tangential,
                                                                  3))
    reference = batting_reference(
        start_time=time, start=task.start, terminal=terminal,
        mass=scenario.quadrotor.mass,
        segment_two_duration=choice.segment_two_duration,
        variant=planner.reference, extension=planner.extension,
        start_delay=choice.start_delay,
        segment_two_thrust=choice.segment_two_thrust, sideways=sideways,
        disturbance=task.disturbance)
    return terminal, reference, choice


def return_candidates(scenario: PlanningView, *, time: float, start,
                      disturbance=(0.0, 0.0, 0.0),
                      clearance: Clearance | None = None) -> list:
    """(stretch, peak effort, Reference, gap) of the return home from
    `start` = [p, v, a, jerk, snap] at `time` s, flown under
    `disturbance` (m/s^2), in planner.return_duration times each of
    planner.return_stretches, in their order; the gap is the least
    distance (m) the return keeps from the other vehicle's plan (passing:
    `clearance`; inf alone)."""
    q = scenario.quadrotor
    limits = EffortLimits.of(q, scenario.controller)
    found = []
    for stretch in scenario.planner.return_stretches:
        duration = scenario.planner.return_duration * stretch
        reference = return_reference(start_time=time, start=start,
                                     home=q.home_position,
                                     duration=duration, mass=q.mass,
                                     disturbance=disturbance)
        times = np.linspace(time, time + duration, _RETURN_SAMPLES)
        samples = reference.feedforwards(times)
        peak, _ = effort(Command(samples.T).U1, samples[:, COMMAND_ATTITUDE],
                         samples[:, COMMAND_ATTITUDE_ACCELERATIONS], limits)
        gap = np.inf if clearance is None else float(clearance.gaps(
            reference.positions_at(times), times).min())
        found.append((stretch, float(peak.max()), reference, gap))
    return found


# m: returns whose gaps are this close keep as far from the other's plan
_GAP_TIE = 0.01


def plan_return(scenario: PlanningView, *, time: float, start,
                disturbance=(0.0, 0.0, 0.0),
                clearance: Clearance | None = None) -> Reference:
    """The return home (return_candidates) flown: the first whose peak
    effort is at most planner.return_effort (leaving the bat fast, a
    short return would need thrust near zero, where the attitude is
    ill-defined). When that one is not home in time (its stretch not one
    of planner.return_checks) but one that is lies within the vehicle's
    range (peak effort at most 1), the least effort of those: the longer
    return would fail the maneuver (metrics.RETURN_LIMIT) by
    construction. With none within return_effort, the last.

    Passing, those that come within the `clearance` of the other's plan
    count as beyond every limit, and when the last does, the least effort
    of those that keep clear flies, beyond the rotors' range or not; when
    none keeps clear (the vehicle already within it, say), the one that
    keeps the farthest from the other's plan (the least effort of those
    within _GAP_TIE of the farthest). Before, the last flew: on
    development seed 8 of the geometric controller without learning, it
    swung 1.9 m towards the other over its 3.6 s and came 0.83 m from
    its plan; the shortest kept 1.08 m."""
    planner = scenario.planner
    found = return_candidates(scenario, time=time, start=start,
                              disturbance=disturbance, clearance=clearance)
    if clearance is not None:
        farthest = max(c[3] for c in found)
        safest = min((c for c in found if c[3] >= farthest - _GAP_TIE),
                     key=lambda c: c[1])
        found = [(stretch, peak if gap >= clearance.distance else np.inf,
                  reference, gap) for stretch, peak, reference, gap in found]
    chosen = next((c for c in found if c[1] <= planner.return_effort),
                  found[-1])
    if clearance is not None and np.isinf(chosen[1]):
        clear = [c for c in found if np.isfinite(c[1])]
        chosen = min(clear, key=lambda c: c[1]) if clear else safest
    if chosen[0] not in planner.return_checks:
        in_time = [c for c in found
                   if c[0] in planner.return_checks and c[1] <= 1.0]
        if in_time:
            chosen = min(in_time, key=lambda c: c[1])
    return chosen[2]
