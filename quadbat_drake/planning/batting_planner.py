"""The ground station's planner: batting point, terminal state, reference,
and the return home."""

import dataclasses
from dataclasses import dataclass
from time import perf_counter

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from quadbat_drake.planning.ball_flight import (
    ShootingFailure,
    post_batting_velocity,
    velocities_to_reach,
    velocity_to_reach,
)
from quadbat_drake.planning.effort import (
    EffortLimits,
    describe_excess,
    effort,
    sampled_effort,
)
from quadbat_drake.planning.juggling_stroke import (
    accelerations,
    catch_state,
    drift_free_terminal,
    levels,
    normal_thrust,
    periodic_levels,
    stroke_reference,
)
from quadbat_drake.planning.reference import (
    Reference,
    batting_reference,
    boundary_samples,
    hover_reference,
    return_reference,
    segment_one_end,
    segment_two_start_state,
)
from quadbat_drake.planning.terminal_state import TerminalState, terminal_state
from quadbat_drake.plants.ball_model import (
    PlaneCrossing,
    predict_plane_crossing,
    with_drag_coefficient,
)
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import (
    GRAVITY,
    BallParams,
    RacketParams,
    Scenario,
    thrust_band,
)
from quadbat_drake.signals import (
    AIM_TARGET,
    BALL_POSITION,
    COMMAND_ATTITUDE,
    COMMAND_ATTITUDE_ACCELERATIONS,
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
EXTENSION = 0.1  # s, segment two runs on past T in case the bat is late
BAT_RANGE = 0.3  # m, a rising ball this close to the quadrotor was batted
MIN_SEGMENT_ONE = 0.2  # s, shortest time to reach the start of segment two
MIN_SEGMENT_TWO = 0.15  # s, shortest segment two the fixed planner tries
SEGMENT_TWO_STEP = 0.05  # s, between the segment-two durations tried
FLIGHT_TIME_STEP = 0.1  # s, between the batted flight times tried
START_DELAY_STEP = 0.2  # s, between the start delays tried
# Segment-two thrusts tried, relative to the one that holds the altitude.
SEGMENT_TWO_THRUSTS = np.array([0.5, 1.0, 1.5])
# Sideways velocities at t1 tried, in units of segment one's average
# velocity (0: segment two starts still across the normal).
CRUISE_FACTORS = (0.0, 0.75, 1.5, 2.25)
# Juggling strokes tried (planning/juggling_stroke.py): push and ramp
# durations (s); the fall takes the rest of the time to the bat.
PUSH_DURATIONS = (0.0, 0.05, 0.1, 0.15, 0.2)
RAMP_DURATIONS = (0.06, 0.08, 0.1, 0.12)
RETURN_STRETCH = (1.0, 1.5, 2.0, 3.0)  # return durations tried
RETURN_EFFORT = 0.6  # peak effort a return may have
# The returns a batting plan must leave one of within RETURN_EFFORT: those
# home within metrics.RETURN_LIMIT (2 s) of the bat.
RETURN_CHECK = RETURN_STRETCH[:2]
_RETURN_SAMPLES = 41
EFFORT_TOLERANCE = 0.15  # efforts this close count as equal
SENSITIVITY_TOLERANCE = 0.1  # relative; aim sensitivities this close too
_EFFORT_SAMPLES = 16  # samples of segment one for its peak effort
# Of them, those of the lower bound every candidate gets (s = 1/3, 2/3;
# s = 0 is the start, s = 1 segment two's start, whose effort is there).
_COARSE = [5, 10]
_REFINE_BATCH = 32  # candidates whose peak effort is evaluated at once
REPLAN_PERIOD = 0.1  # s, at most one new plan per this interval
REPLAN_DISTANCE = 0.005  # m, batting point change that triggers a new plan
REPLAN_TIME = 0.003  # s, batting time change that triggers a new plan
REPLAN_CUTOFF = 0.3  # s, no new plan this close to segment two (late
# replans leave transients the LQR cannot settle before the bat)
# s, juggling: a predicted crossing this soon after the last bat is the
# batted ball's old flight, coasting in the tracker
MIN_BAT_INTERVAL = 0.2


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

    def __deepcopy__(self, memo):
        # Immutable (a new PlannerState replaces it at each change), so the
        # copies Drake makes of the Context can share it.
        return self

    @property
    def segment_two_start(self) -> float:
        """t1 (s) of the current plan: the attitude is the racket's from
        then to the bat."""
        return self.terminal.time - self.choice.segment_two_duration


class PlanningFailure(Exception):
    """The batting task is infeasible; the message says why, in words."""


def flight_times(scenario: Scenario) -> list[float | None]:
    """Batted flight times to try: None (the apex decides) when
    batting.apex_height is set, batting.flight_time for the fixed
    planner, else batting.flight_time_range in FLIGHT_TIME_STEP steps."""
    if scenario.batting.apex_height is not None:
        return [None]
    if scenario.controller.planner == "fixed":
        return [scenario.batting.flight_time]
    lo, hi = scenario.batting.flight_time_range
    return np.arange(lo, hi + 1e-9, FLIGHT_TIME_STEP).tolist() or [lo]


def segment_two_durations(scenario: Scenario) -> np.ndarray:
    """Segment-two durations to try. Fixed planner: segment_two_duration,
    then shorter ones down to MIN_SEGMENT_TWO, longest first (they leave
    segment one more time when the bat is near or far away); optimal
    planner: segment_two_range in SEGMENT_TWO_STEP steps."""
    c = scenario.controller
    if c.planner == "fixed":
        shorter = np.arange(c.segment_two_duration - SEGMENT_TWO_STEP,
                            MIN_SEGMENT_TWO - 1e-9, -SEGMENT_TWO_STEP)
        return np.array([c.segment_two_duration, *shorter])
    lo, hi = c.segment_two_range
    return np.arange(lo, hi + 1e-9, SEGMENT_TWO_STEP)


def batting_terminals(scenario: Scenario, crossing: PlaneCrossing, target,
               ball: BallParams, apex: float | None, racket: RacketParams):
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


def segment_two_thrusts(scenario: Scenario, terminal: TerminalState):
    """Segment-two thrusts (N) to try: None (the variant's own: for
    "consistent", no velocity along the normal at t1), and, for the
    optimal planner and the consistent reference, SEGMENT_TWO_THRUSTS
    times the thrust that holds the altitude at the racket's tilt, within
    the thrust band."""
    c = scenario.controller
    if c.planner == "fixed" or c.reference != "consistent":
        return [None]
    low, high = thrust_band(c, scenario.quadrotor)
    hold = hover_thrust(scenario.quadrotor) / max(terminal.body_z[2], 0.1)
    return [None, *np.clip(hold * SEGMENT_TWO_THRUSTS, low, high)]


def cruise_velocity(terminal: TerminalState, start_position, begin,
                    taus, cruise):
    """The sideways velocity (m/s) at t1 for a `cruise` factor: `cruise`
    times the average velocity from `start_position` at `begin` (s) to the
    batting position at t1 = T - taus (arrays broadcast)."""
    duration = terminal.time - np.asarray(taus) - np.asarray(begin)
    travel = terminal.position - np.asarray(start_position)
    return (np.asarray(cruise) / duration)[..., None] * travel


@dataclass
class _Candidates:
    """The candidate plans of one plan_batting call, every batted flight
    time's together, a row each: which terminal (index into the call's),
    its (tau, delay, thrust, cruise) (thrust NaN: the variant's own), its
    batting time (s), segment one's start (the plan's, (5, 3)) and end
    ((n, 5, 3): segment two's start), begin and duration (s), segment
    two's effort, thrust (N), attitude (rad) and rotor thrusts (N), and
    [p, v, a] (m, m/s, m/s^2) at the bat, where the return starts; all
    flown by a vehicle of `mass` (kg) within `limits` under `disturbance`
    (m/s^2). A juggling stroke's candidate has its ramp duration (s;
    NaN for a single throw's), segment one is its fall, segment two
    from the catch ramp to the bat (_stroke_candidates: its effort)."""
    terminal: np.ndarray
    tau: np.ndarray
    delay: np.ndarray
    thrust: np.ndarray
    cruise: np.ndarray
    bat_time: np.ndarray
    start: np.ndarray
    end: np.ndarray
    begin: np.ndarray
    duration: np.ndarray
    two: np.ndarray
    two_thrust: np.ndarray
    two_attitude: np.ndarray
    two_rotors: np.ndarray
    bat: np.ndarray
    mass: float
    limits: EffortLimits
    disturbance: np.ndarray
    ramp: np.ndarray

    def segment_one(self, index, which=slice(None)):
        """sampled_effort of segment one of candidates `index` at its
        samples `which` of _EFFORT_SAMPLES."""
        return sampled_effort(boundary_samples(
            np.broadcast_to(self.start, self.end[index].shape),
            self.end[index], self.duration[index], _EFFORT_SAMPLES, which),
            self.mass, self.limits, self.disturbance)

    def lower_bounds(self) -> np.ndarray:
        """A lower bound of each candidate's peak effort: segment one at
        its _COARSE samples, and segment two."""
        return np.maximum(self.segment_one(slice(None), _COARSE)[0].max(
            axis=-1), self.two)

    def peaks(self, index) -> np.ndarray:
        """The peak effort of candidates `index`: segment one at all its
        samples, and segment two."""
        return np.maximum(self.segment_one(index)[0].max(axis=-1),
                          self.two[index])

    def explain(self, i: int, release: float) -> str:
        """Why candidate `i` is beyond the limits: the first excess of its
        reference, at its time in s from `release` (ball.release_time, as
        metrics.json counts)."""
        one, thrust, attitude, rotors = (x[0] for x in self.segment_one([i]))
        if self.two[i] >= one.max():
            return describe_excess(
                self.two_thrust[i], self.two_attitude[i], self.two_rotors[i],
                self.bat_time[i] - self.tau[i] - release, self.limits)
        k = int(np.argmax(one))
        local = self.duration[i] * np.linspace(0.0, 1.0, _EFFORT_SAMPLES)[k]
        return describe_excess(thrust[k], attitude[k], rotors[k],
                               self.begin[i] + local - release, self.limits)


def _candidates(scenario: Scenario, terminals, grids, *, time: float,
                start: np.ndarray, limits: EffortLimits,
                disturbance: np.ndarray) -> _Candidates:
    """_Candidates of `grids`, one (tau, delay, thrust, cruise) array
    tuple per TerminalState of `terminals`, flown under `disturbance`
    (m/s^2) from `start` at `time` s."""
    mass = scenario.quadrotor.mass
    rows = []
    for j, (terminal, (taus, delays, thrusts, cruises)) in enumerate(
            zip(terminals, grids)):
        begin = time + delays
        p1, v1, accel, _, (fixed_thrust, fixed_attitude) = \
            segment_two_start_state(
                terminal, taus, mass=mass,
                variant=scenario.controller.reference, thrust=thrusts,
                sideways=cruise_velocity(terminal, start[0], begin, taus,
                                         cruises),
                disturbance=disturbance)
        if fixed_thrust is None:  # the racket attitude, the constant thrust
            two_thrust = mass * np.linalg.norm(
                accel - disturbance + [0.0, 0.0, GRAVITY], axis=-1)
            two_attitude = np.array([terminal.phi, terminal.theta])
        else:
            two_thrust, two_attitude = fixed_thrust, fixed_attitude
        rows.append((
            np.full(len(taus), j), taus, delays, thrusts, cruises,
            np.full(len(taus), terminal.time),
            segment_one_end(p1, v1, accel), begin,
            terminal.time - taus - begin,
            np.broadcast_to(two_thrust, taus.shape),
            np.broadcast_to(two_attitude, taus.shape + (2,)),
            np.stack(np.broadcast_arrays(
                terminal.position, v1 + accel * taus[:, None], accel),
                axis=-2)))
    (terminal, tau, delay, thrust, cruise, bat_time, end, begin, duration,
     two_thrust, two_attitude, bat) = (np.concatenate(x) for x in zip(*rows))
    two, two_rotors = effort(two_thrust, two_attitude,
                             np.zeros_like(two_attitude), limits)
    return _Candidates(terminal, tau, delay, thrust, cruise, bat_time, start,
                       end, begin, duration, two, two_thrust, two_attitude,
                       two_rotors, bat, mass, limits, disturbance,
                       np.full(len(tau), np.nan))


def next_bat_interval(scenario: Scenario, terminal: TerminalState,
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


def stroke_shapes() -> tuple[np.ndarray, np.ndarray]:
    """(push, ramp) (s): every juggling stroke's shape the planner tries,
    each push of PUSH_DURATIONS with each ramp of RAMP_DURATIONS."""
    push, ramp = np.meshgrid(PUSH_DURATIONS, RAMP_DURATIONS, indexing="ij")
    return push.ravel(), ramp.ravel()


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


def _stroke_candidates(scenario: Scenario, terminals, periods, *,
                       time: float, start: np.ndarray, limits: EffortLimits,
                       disturbance: np.ndarray) -> _Candidates:
    """_Candidates of the juggling strokes (planning/juggling_stroke.py)
    to each of `terminals` from `start` at `time` s, one per push of
    PUSH_DURATIONS and ramp of RAMP_DURATIONS that leaves the fall at
    least MIN_SEGMENT_ONE, with the racket's drift_free_terminal velocity
    across its normal; flown under `disturbance` (m/s^2). Segment two's
    effort is the largest of the push's, the bat's and the
    follow-through's fall (towards the next bat, `periods` s after each
    terminal's: next_bat_interval)."""
    mass = scenario.quadrotor.mass
    push, ramp = stroke_shapes()
    rows = []
    for j, (terminal, period) in enumerate(zip(terminals, periods)):
        fall = terminal.time - time - push - 2 * ramp
        keep = fall >= MIN_SEGMENT_ONE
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
    return _Candidates(terminal, tau, zeros, thrust, zeros, bat_time, start,
                       end, np.full(len(tau), time), duration, two,
                       two_thrust, two_attitude, two_rotors, bat, mass,
                       limits, disturbance, ramp)


def _refine(lower, peaks, bound_of) -> np.ndarray:
    """The peak efforts (NaN: not evaluated) of candidates whose lower
    bounds are `lower` and whose peaks `peaks(index)` gives: evaluated in
    the order of their lower bounds, _REFINE_BATCH at a time, while the
    next lower bound is at most bound_of(the least peak so far within 1,
    or inf). Those left cannot be that close to the least."""
    found = np.full(len(lower), np.nan)
    order = np.argsort(lower, kind="stable")
    best, i = np.inf, 0
    while i < len(order) and lower[order[i]] <= bound_of(best):
        batch = order[i:i + _REFINE_BATCH]
        batch = batch[lower[batch] <= bound_of(best)]
        found[batch] = peaks(batch)
        feasible = found[batch][found[batch] <= 1.0]
        if len(feasible):
            best = min(best, feasible.min())
        i += len(batch)
    return found


def return_efforts(scenario: Scenario, bat, limits: EffortLimits,
                   disturbance) -> np.ndarray:
    """The least peak effort of a return home (return_reference, at
    controller.return_duration times each of RETURN_CHECK) from each bat
    state `bat` (..., 3, 3) = [p, v, a], flown under `disturbance`
    (m/s^2): a bat from which every return home in time needs more than
    RETURN_EFFORT leaves the vehicle to dive or to tumble."""
    q = scenario.quadrotor
    start = np.concatenate([bat, np.zeros(bat.shape[:-2] + (2, 3))],
                           axis=-2)
    end = np.zeros((5, 3))
    end[0] = q.home_position
    least = np.full(bat.shape[:-2], np.inf)
    for stretch in RETURN_CHECK:
        d = boundary_samples(start, np.broadcast_to(end, start.shape),
                             scenario.controller.return_duration * stretch,
                             _EFFORT_SAMPLES)
        least = np.minimum(least, sampled_effort(
            d, q.mass, limits, disturbance)[0].max(axis=-1))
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


def _with_returns(scenario: Scenario, found, bats, limits: EffortLimits,
                  disturbance) -> list:
    """`found` with, last in each, whether the candidate's bat (`bats`, by
    its index, last in each of `found`) leaves a return home within
    RETURN_EFFORT (return_efforts): checked for those _select can choose
    (within EFFORT_TOLERANCE of the least effort); juggling does not
    return after a bat."""
    if scenario.juggling.enabled:
        return [(*f, True) for f in found]
    least = min(f[0] for f in found)
    near = [i for i, f in enumerate(found)
            if f[0] <= least + EFFORT_TOLERANCE]
    returns = dict(zip(near, return_efforts(
        scenario, bats[[found[i][-1] for i in near]], limits, disturbance)
        <= RETURN_EFFORT))
    return [(*f, bool(returns.get(i, False))) for i, f in enumerate(found)]


def _select(found):
    """The chosen (peak, sensitivity, tau, ..., returnable) candidate:
    among the candidates within EFFORT_TOLERANCE of the least peak
    effort, those whose bat leaves a return (when there are any), then
    the least aim sensitivity (within SENSITIVITY_TOLERANCE of it), then
    the longest segment two (the loops settle on its constant attitude
    before the bat), then the least effort."""
    least = min(f[0] for f in found)
    near = [f for f in found if f[0] <= least + EFFORT_TOLERANCE]
    near = [f for f in near if f[-1]] or near
    calm = min(f[1] for f in near)
    near = [f for f in near if f[1] <= calm * (1 + SENSITIVITY_TOLERANCE)]
    longest = max(f[2] for f in near)
    near = [f for f in near if f[2] >= longest - 1e-9]
    return min(near, key=lambda f: f[0])


def plan_batting(scenario: Scenario, *, time: float, start,
                 crossing: PlaneCrossing, target=None,
                 ball: BallParams | None = None, apex: float | None = None,
                 restitution: float | None = None, disturbance=None):
    """Terminal state (Eq. 32), reference (Section 4.1) and PlanChoice for
    a plan starting at `time` s from `start` = [p, v, a, jerk, snap]
    (5, 3), the ball crossing the batting plane at absolute time
    `crossing.time`, batted to `target` (m; default batting.target) on a
    flight with `ball`'s drag (default scenario.ball; the planner system
    passes the drag coefficient the tracker identified) whose apex is
    `apex` m above the batting point (default batting.apex_height; unset:
    the flight time decides), off a racket whose COR is `restitution`
    (default racket.restitution), in a world that adds the constant
    acceleration `disturbance` (m/s^2, inertial; default none: the Smith
    predictor's estimate of the wind, so that the racket attitude held
    in segment two is Eq. 32's); raises PlanningFailure when it cannot be
    flown.

    Optimal planner: every batted flight time, segment-two duration,
    segment-two thrust, sideways velocity at t1 (CRUISE_FACTORS) and, from
    a reference at rest, start delay (START_DELAY_STEP apart, leaving
    segment one at least MIN_SEGMENT_ONE) is tried; of those within the
    limits, _select picks one with about the least peak effort, whose
    bat leaves a return home within RETURN_EFFORT (return_efforts) if
    one such does. Fixed planner: the first of its segment-two durations
    whose reference is within the limits."""
    controller = scenario.controller
    limits = EffortLimits.of(scenario.quadrotor, controller)
    start = np.asarray(start, dtype=float)
    disturbance = (np.zeros(3) if disturbance is None
                   else np.asarray(disturbance, dtype=float))
    at_rest = not np.any(np.abs(start[1:]) > 1e-9)
    if target is None:
        target = scenario.batting.target
    if ball is None:
        ball = scenario.ball
    if apex is None:
        apex = scenario.batting.apex_height
    racket = (scenario.racket if restitution is None
              else dataclasses.replace(scenario.racket,
                                       restitution=restitution))
    juggling = scenario.juggling.enabled
    # failures: why each batted flight time cannot be flown, or, for those
    # with candidates, the index of its (tau, delay, thrust, cruise) grid
    failures, flights, terminals, grids = [], [], [], []
    for flight_time, terminal in batting_terminals(scenario, crossing, target,
                                            ball, apex, racket):
        taus = (np.array([PUSH_DURATIONS[0] + 2 * RAMP_DURATIONS[0]])
                if juggling else segment_two_durations(scenario))
        room = terminal.time - taus - time
        if room.max() < MIN_SEGMENT_ONE:
            failures.append(PlanningFailure(
                f"the batting point is out of reach in the time left "
                f"({max(room.max(), 0.0):.2f} s for segment one, need "
                f"{MIN_SEGMENT_ONE} s)"))
            continue
        failures.append(len(grids))
        flights.append(flight_time)
        terminals.append(terminal)
        if juggling:
            continue
        delay_step = (START_DELAY_STEP if at_rest
                      and controller.planner == "optimal" else np.inf)
        thrusts = [np.nan if u is None else u
                    for u in segment_two_thrusts(scenario, terminal)]
        cruises = (CRUISE_FACTORS if controller.planner == "optimal"
                   and controller.reference == "consistent" else [0.0])
        grid = [(tau, delay, u, c) for tau, r in zip(taus, room)
                for delay in np.arange(0.0, r - MIN_SEGMENT_ONE + 1e-9,
                                       delay_step)
                for u in thrusts for c in cruises]
        grids.append(tuple(np.array(x) for x in zip(*grid)))
    if not terminals:
        raise failures[0]
    if juggling:
        periods = [next_bat_interval(scenario, terminal, ball)
                   for terminal in terminals]
        candidates = _stroke_candidates(scenario, terminals, periods,
                                        time=time, start=start,
                                        limits=limits,
                                        disturbance=disturbance)
    else:
        candidates = _candidates(scenario, terminals, grids, time=time,
                                 start=start, limits=limits,
                                 disturbance=disturbance)
    lower = candidates.lower_bounds()
    fixed = controller.planner == "fixed"
    # The peak efforts of the candidates that can be near the least
    # (fixed planner: of all within the limits, the first of which it
    # takes).
    peak = _refine(lower, candidates.peaks,
                   (lambda best: 1.0) if fixed else
                   (lambda best: min(best + EFFORT_TOLERANCE, 1.0)))
    # found: (peak effort, aim sensitivity, tau, index into candidates) of
    # each candidate within the limits
    found = []
    for j, (flight_time, terminal) in enumerate(zip(flights, terminals)):
        feasible = np.nonzero((candidates.terminal == j)
                              & (peak <= 1.0))[0][:1 if fixed else None]
        sensitivity = aim_sensitivity(terminal, racket.restitution,
                                      flight_time)
        found += [(peak[k], sensitivity, candidates.tau[k], k)
                  for k in feasible]
    if not found:  # the first flight time's reason
        if isinstance(failures[0], PlanningFailure):
            raise failures[0]
        mine = np.flatnonzero(candidates.terminal == failures[0])
        known = np.where(np.isnan(peak), lower, peak)[mine]
        raise PlanningFailure(candidates.explain(
            int(mine[np.argmin(known)]), scenario.ball.release_time))
    found = _with_returns(scenario, found, candidates.bat, limits,
                          disturbance)
    *_, k, _ = _select(found)
    terminal = terminals[candidates.terminal[k]]
    ramp = None if np.isnan(candidates.ramp[k]) else float(candidates.ramp[k])
    choice = PlanChoice(
        flights[candidates.terminal[k]], float(candidates.tau[k]),
        None if np.isnan(candidates.thrust[k])
        else float(candidates.thrust[k]),
        float(candidates.cruise[k]), float(candidates.delay[k]),
        float(peak[k]), ramp)
    if juggling:
        terminal = drift_free_terminal(
            terminal, choice.push_duration, ramp,
            periods[candidates.terminal[k]], disturbance)
        return terminal, stroke_reference(
            start_time=time, start=start, terminal=terminal,
            mass=scenario.quadrotor.mass, push=choice.push_duration,
            ramp=ramp, period=periods[candidates.terminal[k]],
            disturbance=disturbance), choice
    sideways = cruise_velocity(
        terminal, start[0], time + choice.start_delay,
        choice.segment_two_duration, choice.cruise)
    tangential = segment_two_start_state(
        terminal, choice.segment_two_duration, mass=scenario.quadrotor.mass,
        variant=controller.reference, thrust=choice.segment_two_thrust,
        sideways=sideways, disturbance=disturbance)[3]
    terminal = dataclasses.replace(terminal,
                                   tangential_velocity=np.reshape(tangential,
                                                                  3))
    reference = batting_reference(
        start_time=time, start=start, terminal=terminal,
        mass=scenario.quadrotor.mass,
        segment_two_duration=choice.segment_two_duration,
        variant=controller.reference, extension=EXTENSION,
        start_delay=choice.start_delay,
        segment_two_thrust=choice.segment_two_thrust, sideways=sideways,
        disturbance=disturbance)
    return terminal, reference, choice


def plan_return(scenario: Scenario, *, time: float, start,
                disturbance=(0.0, 0.0, 0.0)) -> Reference:
    """The return home from `start` = [p, v, a, jerk, snap] at `time` s,
    flown under `disturbance` (m/s^2):
    the first of controller.return_duration times RETURN_STRETCH whose
    peak effort is at most RETURN_EFFORT (leaving the bat fast, a short
    return would need thrust near zero, where the attitude is ill-defined),
    else the longest."""
    q = scenario.quadrotor
    limits = EffortLimits.of(q, scenario.controller)
    for stretch in RETURN_STRETCH:
        duration = scenario.controller.return_duration * stretch
        reference = return_reference(start_time=time, start=start,
                                     home=q.home_position,
                                     duration=duration, mass=q.mass,
                                     disturbance=disturbance)
        samples = reference.feedforwards(np.linspace(
            time, time + duration, _RETURN_SAMPLES))
        peak, _ = effort(Command(samples.T).U1, samples[:, COMMAND_ATTITUDE],
                         samples[:, COMMAND_ATTITUDE_ACCELERATIONS], limits)
        if peak.max() <= RETURN_EFFORT:
            break
    return reference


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
        output_ports:
        - reference
        - feedforward
        - time_to_go
        - desired_state
        - trajectory

    Runs at the link rate. Hovering at the initial position, it plans from
    the first valid ``prediction`` (Prediction layout) and commits the
    plan if it is feasible; otherwise it keeps hovering, records the
    reason, and tries again every REPLAN_PERIOD s. While batting, until
    REPLAN_CUTOFF s before segment two, it replans (from the current
    reference's state, so the reference stays smooth) when the predicted
    batting point moved more than REPLAN_DISTANCE or its time more than
    REPLAN_TIME, at most every REPLAN_PERIOD s. It starts the return home
    when ``ball_estimate`` shows the ball rising within BAT_RANGE of the
    quadrotor after segment two began (the bat), at the first tick past
    the batting time unless the ball is still seen coming down above the
    quadrotor, and at the latest when segment two has run out. The target
    (m) is a numeric parameter (set_target), so one diagram serves many
    targets. Each plan shoots the batted ball with the drag coefficient
    in ``ball_estimate`` at that tick (the tracker's identified one), or
    scenario.ball's when that is not positive and finite (no confirmed
    trajectory, or an estimate without one), and for the horizontal
    acceleration of ``disturbance`` (the Smith predictor's Disturbance:
    a wind the model does not know) at that tick: the reference then
    flies Eq. 32's racket attitude in the wind, instead of the LQR
    tilting the racket to cancel it.

    Juggling (juggling.enabled), each bat is aimed by ``aim`` (the Aim
    layout, from the JugglingLearner: target, apex height and COR) instead
    of the target parameter. When a bat is over, the next one is planned
    at once, from the reference at t + preview (the stroke's follow-through:
    planning/juggling_stroke.py), for the flight the bat was planned to
    give the ball, and replanned as the tracker
    re-acquires it (a crossing predicted more than MIN_BAT_INTERVAL s
    after the last bat); if that plan fails, the return home is flown and
    the next bat planned from it.

    Each bat is planned by `plan` (default plan_batting; the geometric
    controller's: motion_primitives.plan_primitive), which takes
    plan_batting's arguments and returns its (terminal, reference,
    choice).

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

    def __init__(self, scenario: Scenario, *, preview: float = 0.0,
                 plan=None):
        super().__init__()
        self.scenario = scenario
        # plan_batting looked up now, not when this was defined
        self._plan_bat = plan_batting if plan is None else plan
        self._preview = preview
        self._lead = scenario.controller.feedforward_lead
        self._flatness = scenario.controller.feedforward == "flatness"
        q = scenario.quadrotor
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", size(QuadrotorState))
        self.ball_estimate_port = self.DeclareVectorInputPort(
            "ball_estimate", size(BallEstimate))
        self.prediction_port = self.DeclareVectorInputPort(
            "prediction", size(Prediction))
        self._juggling = scenario.juggling.enabled
        self.aim_port = self.DeclareVectorInputPort("aim", size(Aim))
        self.disturbance_port = self.DeclareVectorInputPort(
            "disturbance", size(Disturbance))
        initial = PlannerState(
            HOVER, hover_reference(q.initial_position, 0.0, q.mass))
        self._target_index = self.DeclareNumericParameter(
            BasicVector(scenario.batting.target))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / scenario.link.rate, 0.0, self._update)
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

    def _ball(self, context) -> BallParams:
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
        return last is None or t - last >= REPLAN_PERIOD - 1e-9

    def _plan(self, context, *, time, start, crossing):
        """plan_batting with the aim of ``aim`` when juggling, else the
        target parameter, and the identified drag."""
        aim = {"target": self.target(context)}
        if self._juggling:
            given = Aim(self.aim_port.Eval(context))
            aim = {"target": np.array(given[AIM_TARGET]),
                   "apex": float(given.apex_height),
                   "restitution": float(given.restitution)}
        return self._plan_bat(self.scenario, time=time, start=start,
                              crossing=crossing, ball=self._ball(context),
                              disturbance=self._disturbance(context), **aim)

    def _disturbance(self, context) -> np.ndarray:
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
            if not self._bat_over(current, t, context):
                return self._try_replan(current, t, context)
            if self._juggling:
                planned = self._try_next_bat(current, t, context)
                if planned.terminal is not current.terminal:
                    return planned
                current = planned  # with the reason it failed, if it did
            return self._start_return(current, t, context)
        if self._juggling:
            return self._try_next_bat(current, t, context)
        return current

    def _try_next_bat(self, current, t, context):
        """Juggling: the next bat's plan, from the reference at t +
        preview or, after a bat, at the end of its release ramp if that
        is later (the fall, where the stroke's jerk and snap are zero),
        for the batted ball as the tracker predicts it (a
        crossing MIN_BAT_INTERVAL after the last bat) or, until it has
        re-acquired the ball, for the flight the last bat was planned to
        give it."""
        crossing = crossing_from_prediction(self.prediction_port.Eval(context))
        terminal = current.terminal
        if (crossing is None
                or crossing.time < terminal.time + MIN_BAT_INTERVAL):
            if current.phase != BATTING:
                return current
            crossing = predict_plane_crossing(
                terminal.ball_position, terminal.ball_velocity_after,
                self.scenario.batting.height, self._ball(context))
            if crossing is None:
                return current
            crossing = dataclasses.replace(
                crossing, time=terminal.time + crossing.time)
        start_time = t + self._preview
        if current.phase == BATTING:
            start_time = max(start_time, terminal.time
                             + current.choice.ramp_duration)
        return self._try_plan(current, t, context, start_time=start_time,
                              crossing=crossing)

    def _try_plan(self, current, t, context, *, start_time=None,
                  crossing=None):
        """A plan from the reference at `start_time` (default now; when
        given, the current reference is flown until then) for `crossing`
        (default the tracker's prediction, if the ball is seen)."""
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
        begin = perf_counter()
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
        cutoff = current.segment_two_start - REPLAN_CUTOFF
        if start > cutoff or not self._due(current, t):
            return current
        crossing = crossing_from_prediction(self.prediction_port.Eval(context))
        checked = dataclasses.replace(current, check_time=t)
        # A crossing already past is the last bat's ball (juggling: the
        # tracker still coasting its incoming flight).
        if crossing is None or crossing.time <= start or (
                abs(crossing.time - terminal.time) <= REPLAN_TIME
                and np.linalg.norm(crossing.position - terminal.ball_position)
                <= REPLAN_DISTANCE):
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
        return dataclasses.replace(
            checked, reference=reference, terminal=terminal, replan_time=t,
            replans=current.replans + 1, choice=choice,
            compute=_timed(current, begin))

    def _bat_over(self, current, t, context) -> bool:
        """The bat is over when the ball rises near the quadrotor after
        segment two began, or, past the batting time, unless the ball is
        still seen coming down above it (late); at the latest after
        EXTENSION."""
        ball = BallEstimate(self.ball_estimate_port.Eval(context))
        q = QuadrotorState(self.quadrotor_state_port.Eval(context))
        near = np.linalg.norm(ball[ESTIMATE_STATE][BALL_POSITION]
                              - q[QUADROTOR_POSITION]) < BAT_RANGE
        seen = ball.valid == 1.0
        rising_near = (seen and ball.vz > 0 and near
                       and t > current.segment_two_start)
        still_coming = seen and ball.vz < 0 and ball.z > q.z
        past = t > current.terminal.time
        return (rising_near or (past and not still_coming)
                or t > current.terminal.time + EXTENSION)

    def _start_return(self, current, t, context):
        return dataclasses.replace(
            current, phase=RETURNING, return_time=t,
            reference=plan_return(self.scenario, time=t,
                                  start=current.reference.state_at(t),
                                  disturbance=self._disturbance(context)))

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


def add_batting_planner(builder, scenario: Scenario, estimates, *,
                        preview: float, plan=None) -> BattingPlanner:
    """Adds the ground station's "planner" (BattingPlanner with `preview`
    and `plan`, default plan_batting) on the station's `estimates` (controllers.Estimates: the
    quadrotor state, the ball estimate and the prediction); returns it."""
    planner = builder.AddNamedSystem("planner", BattingPlanner(
        scenario, preview=preview, plan=plan))
    for port in ("quadrotor_state", "ball_estimate", "prediction"):
        builder.Connect(getattr(estimates, port), planner.GetInputPort(port))
    return planner
