"""The candidate plans of one bat and the search among them: every
segment-two duration, segment-two thrust, sideways velocity at t1 and
start delay the planner tries (a juggling stroke's: planning/
juggling_bats.py), their peak efforts evaluated in the order of a cheap
lower bound, and the choice among those of about the least effort."""

from dataclasses import dataclass

import numpy as np

from quadbat_drake.planning.effort import (
    EffortLimits,
    describe_excess,
    effort,
    sampled_effort,
    sampled_peak,
)
from quadbat_drake.planning.reference import (
    boundary_samples,
    segment_one_end,
    segment_two_start_state,
)
from quadbat_drake.planning.clearance import Clearance, towards_other
from quadbat_drake.planning.terminal_state import TerminalState
from quadbat_drake.planning.view import PlanningView
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import (
    GRAVITY,
    PlannerParams,
    thrust_band,
)

# The resolution of the search (the tuning is the scenario's planner
# section): samples of segment one for its peak effort, ...
EFFORT_SAMPLES = 16
# ... of them, those of the lower bound every candidate gets (s = 1/3,
# 2/3; s = 0 is the start, s = 1 segment two's start, whose effort is
# there), and how many candidates' peak efforts are evaluated at once
# (the search's speed, not its result).
_COARSE = [5, 10]
_REFINE_BATCH = 32
# Passing: samples of segment two, and its extension past the bat, kept
# clear of the other vehicle's plan (segment one's are its EFFORT_SAMPLES)
_TWO_SAMPLES = 6


def segment_two_durations(scenario: PlanningView) -> np.ndarray:
    """Segment-two durations to try. Fixed planner: segment_two_duration,
    then shorter ones down to planner.min_segment_two, longest first (they
    leave segment one more time when the bat is near or far away);
    optimal planner: segment_two_range in planner.segment_two_step
    steps."""
    planner = scenario.planner
    step = planner.segment_two_step
    if planner.kind == "fixed":
        shorter = np.arange(planner.segment_two_duration - step,
                            planner.min_segment_two - 1e-9, -step)
        return np.array([planner.segment_two_duration, *shorter])
    lo, hi = planner.segment_two_range
    return np.arange(lo, hi + 1e-9, step)


def segment_two_thrusts(scenario: PlanningView, terminal: TerminalState):
    """Segment-two thrusts (N) to try: None (the variant's own: for
    "consistent", no velocity along the normal at t1), and, for the
    optimal planner and the consistent reference,
    planner.segment_two_thrusts times the thrust that holds the altitude
    at the racket's tilt, within the thrust band."""
    planner = scenario.planner
    if planner.kind == "fixed" or planner.reference != "consistent":
        return [None]
    low, high = thrust_band(scenario.controller, scenario.quadrotor)
    hold = hover_thrust(scenario.quadrotor) / max(terminal.body_z[2], 0.1)
    relative = np.asarray(scenario.planner.segment_two_thrusts)
    return [None, *np.clip(hold * relative, low, high)]


def sideways_velocity(scenario: PlanningView, terminal: TerminalState,
                      start_position, begin, taus, cruises, thrusts,
                      disturbance) -> np.ndarray:
    """The sideways velocity (m/s) at t1 of candidates (arrays broadcast):
    cruise_velocity's for a cruise factor, and for a NaN one (passing's)
    the drift-free one, across the normal, with which the racket has no
    horizontal velocity towards the other vehicle at T (segment two's
    tilted thrust, `thrusts` N (NaN: the variant's own), pulls it that
    way): a vehicle that bats without drifting towards the other."""
    cruises = np.asarray(cruises, dtype=float)
    free = np.isnan(cruises)
    if not free.any():
        return cruise_velocity(terminal, start_position, begin, taus,
                               cruises)
    out = cruise_velocity(terminal, start_position, begin, taus,
                          np.nan_to_num(cruises))
    free = np.broadcast_to(free, out.shape[:-1])
    towards = towards_other(scenario)
    b3 = terminal.body_z
    across = towards - (towards @ b3) * b3  # the tangent towards the other
    across /= np.linalg.norm(across)
    tau = np.asarray(taus, dtype=float)
    _, v1, accel, _, _ = segment_two_start_state(
        terminal, tau, mass=scenario.quadrotor.mass,
        variant=scenario.planner.reference, thrust=thrusts,
        disturbance=disturbance)
    drift = -((v1 + accel * tau[..., None]) @ towards) / (across @ towards)
    return np.where(free[..., None], drift[..., None] * across, out)


def cruise_velocity(terminal: TerminalState, start_position, begin,
                    taus, cruise):
    """The sideways velocity (m/s) at t1 for a `cruise` factor: `cruise`
    times the average velocity from `start_position` at `begin` (s) to the
    batting position at t1 = T - taus (arrays broadcast)."""
    duration = terminal.time - np.asarray(taus) - np.asarray(begin)
    travel = terminal.position - np.asarray(start_position)
    return (np.asarray(cruise) / duration)[..., None] * travel


@dataclass
class Candidates:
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
    from the catch ramp to the bat (juggling_bats.stroke_candidates: its
    effort)."""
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
    clearance: Clearance | None = None

    def segment_one(self, index, which=slice(None)) -> np.ndarray:
        """The effort of segment one of candidates `index` at its samples
        `which` of EFFORT_SAMPLES (sampled_peak); passing, infinite where
        it comes within the clearance of the other's plan."""
        d, near = self._samples(index, which)
        found = sampled_peak(d, self.mass, self.limits, self.disturbance)
        if near is not None:
            found[near] = np.inf
        return found

    def _samples(self, index, which):
        """Segment one of candidates `index` at its samples `which`: the
        derivatives (boundary_samples) and, passing, where they come
        within the clearance of the other's plan (None alone)."""
        d = boundary_samples(
            np.broadcast_to(self.start, self.end[index].shape),
            self.end[index], self.duration[index], EFFORT_SAMPLES, which)
        if self.clearance is None:
            return d, None
        s = np.linspace(0.0, 1.0, EFFORT_SAMPLES)[which]
        return d, self.clearance.violated(
            d[..., 0, :], self.begin[index][:, None]
            + self.duration[index][:, None] * s)

    def lower_bounds(self) -> np.ndarray:
        """A lower bound of each candidate's peak effort: segment one at
        its _COARSE samples, and segment two."""
        return np.maximum(self.segment_one(slice(None), _COARSE).max(
            axis=-1), self.two)

    def peaks(self, index) -> np.ndarray:
        """The peak effort of candidates `index`: segment one at all its
        samples, and segment two."""
        return np.maximum(self.segment_one(index).max(axis=-1),
                          self.two[index])

    def explain(self, i: int, release: float) -> str:
        """Why candidate `i` is beyond the limits: the first excess of its
        reference, at its time in s from `release` (ball.release_time, as
        metrics.json counts)."""
        d, near = self._samples([i], slice(None))
        one, thrust, attitude, rotors = (x[0] for x in sampled_effort(
            d, self.mass, self.limits, self.disturbance))
        if near is not None:
            one[near[0]] = np.inf
        if np.isinf(self.two[i]):
            return self.clearance.breach("segment two")
        if self.two[i] >= one.max():
            return describe_excess(
                self.two_thrust[i], self.two_attitude[i], self.two_rotors[i],
                self.bat_time[i] - self.tau[i] - release, self.limits)
        k = int(np.argmax(one))
        local = self.duration[i] * np.linspace(0.0, 1.0, EFFORT_SAMPLES)[k]
        if np.isinf(one[k]):
            return self.clearance.breach(
                "the reference",
                f" at t = {self.begin[i] + local - release:.2f} s")
        return describe_excess(thrust[k], attitude[k], rotors[k],
                               self.begin[i] + local - release, self.limits)


def _throw_grid(scenario: PlanningView, terminals, *, time: float,
                at_rest: bool):
    """The (terminal, tau, delay, thrust, cruise) arrays a single throw's
    plans from `time` s to each of `terminals` try, row-major over them:
    segment_two_durations, start delays (from a reference at rest,
    optimal planner: planner.start_delay_step apart, leaving segment one
    at least planner.min_segment_one), segment_two_thrusts (NaN: the
    variant's own) and planner.cruise_factors (optimal planner, the
    consistent reference)."""
    planner = scenario.planner
    taus = segment_two_durations(scenario)
    thrusts = np.array([[np.nan if u is None else u
                         for u in segment_two_thrusts(scenario, terminal)]
                        for terminal in terminals])
    cruises = (planner.cruise_factors if planner.kind == "optimal"
               and planner.reference == "consistent" else [0.0])
    if scenario.passing.enabled:  # and the drift-free
        cruises = [*cruises, np.nan]
    # Each (terminal, tau)'s delays, np.arange's from 0 to the room left
    # (its count and its values i * step, so the same numbers).
    stop = (np.array([t.time for t in terminals])[:, None] - taus - time
            - planner.min_segment_one + 1e-9).ravel()
    if at_rest and planner.kind == "optimal":
        step = planner.start_delay_step
        counts = np.maximum(np.ceil(stop / step), 0).astype(int)
    else:  # no hold: the one delay 0, where segment one has the room
        step, counts = 0.0, (stop > 0).astype(int)
    cell = np.repeat(np.arange(len(stop)), counts)
    first = np.cumsum(counts) - counts
    delays = (np.arange(len(cell)) - first[cell]) * step
    # Row-major over (terminal, tau, delay, thrust, cruise), by repeats.
    per_delay = thrusts.shape[1] * len(cruises)
    which = cell // len(taus)
    return (np.repeat(which, per_delay),
            np.repeat(taus[cell % len(taus)], per_delay),
            np.repeat(delays, per_delay),
            np.repeat(thrusts, len(cruises), axis=1)[which].ravel(),
            np.tile(cruises, len(cell) * thrusts.shape[1]))


def throw_candidates(scenario: PlanningView, terminals, *, time: float,
                     start: np.ndarray, at_rest: bool, limits: EffortLimits,
                     disturbance: np.ndarray,
                     clearance: Clearance | None = None) -> Candidates:
    """Candidates of a single throw's plans (_throw_grid; `at_rest`: the
    reference is at rest at `time`) to each TerminalState of `terminals`,
    flown under `disturbance` (m/s^2) from `start` at `time` s, keeping
    `clearance` (passing) on segment one (Candidates.segment_one) and on
    segment two (an infinite effort where it comes near)."""
    mass = scenario.quadrotor.mass
    which, tau, delay, thrust, cruise = _throw_grid(
        scenario, terminals, time=time, at_rest=at_rest)
    begin = time + delay
    p1, v1, accel = (np.empty((len(tau), 3)) for _ in range(3))
    two_thrust, two_attitude = np.empty(len(tau)), np.empty((len(tau), 2))
    # Segment two's start, a terminal at a time (its racket normal's dot
    # products are BLAS's, whose rounding a batch of normals would not
    # have).
    bounds = np.searchsorted(which, np.arange(len(terminals) + 1))
    for j, terminal in enumerate(terminals):
        rows = slice(bounds[j], bounds[j + 1])
        p1[rows], v1[rows], accel[rows], _, fixed = segment_two_start_state(
            terminal, tau[rows], mass=mass,
            variant=scenario.planner.reference, thrust=thrust[rows],
            sideways=sideways_velocity(
                scenario, terminal, start[0], begin[rows], tau[rows],
                cruise[rows], thrust[rows], disturbance),
            disturbance=disturbance)
        two_attitude[rows] = [terminal.phi, terminal.theta]
        if fixed[0] is not None:
            two_thrust[rows] = fixed[0]
    if scenario.planner.reference == "consistent":  # the constant thrust
        two_thrust = mass * np.linalg.norm(
            accel - disturbance + [0.0, 0.0, GRAVITY], axis=-1)
    bat_time = np.array([t.time for t in terminals])[which]
    two, two_rotors = effort(two_thrust, two_attitude,
                             np.zeros_like(two_attitude), limits)
    end = segment_one_end(p1, v1, accel)
    if clearance is not None:  # segment two, flown on past the bat
        two[clearance.arc_violated(
            end[:, :3], bat_time - tau, tau + scenario.planner.extension,
            _TWO_SAMPLES)] = np.inf
    bat = np.stack([np.array([t.position for t in terminals])[which],
                    v1 + accel * tau[:, None], accel], axis=-2)
    return Candidates(which, tau, delay, thrust, cruise, bat_time, start,
                      end, begin, bat_time - tau - begin, two, two_thrust,
                      two_attitude, two_rotors, bat, mass, limits,
                      disturbance, np.full(len(tau), np.nan), clearance)


def refine(lower, peaks, bound_of) -> np.ndarray:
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


def select(found, planner: PlannerParams):
    """The chosen (peak, sensitivity, tau, ..., returnable) candidate of
    `found`: among the candidates within planner.effort_tolerance of the
    least peak effort, those whose bat leaves a return (when there are
    any), then the least aim sensitivity (within
    planner.sensitivity_tolerance of it), then the longest segment two
    (the loops settle on its constant attitude before the bat), then the
    least effort."""
    least = min(f[0] for f in found)
    near = [f for f in found if f[0] <= least + planner.effort_tolerance]
    near = [f for f in near if f[-1]] or near
    calm = min(f[1] for f in near)
    near = [f for f in near
            if f[1] <= calm * (1 + planner.sensitivity_tolerance)]
    longest = max(f[2] for f in near)
    near = [f for f in near if f[2] >= longest - 1e-9]
    return min(near, key=lambda f: f[0])
