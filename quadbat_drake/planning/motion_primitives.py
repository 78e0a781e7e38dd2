"""The geometric controller's reference to the bat: a minimum-jerk motion
primitive in the manner of Mueller, Hehn and D'Andrea (2015, "A
computationally efficient motion primitive for quadrocopter trajectory
generation").

Each axis is the polynomial of least cost (geometric.primitive: "jerk",
int |jerk|^2 dt, a quintic from the reference's position, velocity and
acceleration now; "snap", int |snap|^2 dt, a degree-7 polynomial from its
jerk too) to the racket's state at the bat (Eq. 32): its position, its
velocity, an acceleration along the racket normal n (its body z axis),
a_T = u n - g e_z + d (the thrust points along the normal; d the
disturbance the Smith predictor estimates), and for "snap" no jerk (the
racket has stopped turning). The cost is quadratic in the free specific
thrust u (m/s^2), so its minimiser is closed-form; it is clipped to the
rotors' band. Of the batted flight times (batting.flight_time_range),
the planner takes the primitive of least cost whose peak effort
(planning/effort.py: the rotors' band and the tilt limit, sampled
along it) is at most 1. Past the bat the racket runs on at the
terminal acceleration for planner.extension s, from which the return
home starts. Passing, the primitives keep clear of the other vehicle's
plan, and a bat must leave a return home (plan_primitive).
"""

import dataclasses

import numpy as np

from quadbat_drake.planning.batting_plan import (
    PlanChoice,
    PlanningFailure,
    batting_terminals,
    check_batting_point,
    return_efforts,
)
from quadbat_drake.planning.clearance import Clearance
from quadbat_drake.planning.effort import EffortLimits, sampled_peak
from quadbat_drake.planning.reference import (
    Segment,
    assemble,
    boundary_coefficients,
    boundary_samples,
)
from quadbat_drake.planning.view import PlanningView
from quadbat_drake.scenario import GRAVITY

SAMPLES = 16  # samples along a primitive for its peak effort


def cost(coefficients, duration, order: int) -> np.ndarray:
    """int_0^T |d^order p / dt^order|^2 dt of polynomials with
    `coefficients` (..., K, 3), lowest order first, over `duration` T (s,
    (...)): the jerk's (order 3, m^2/s^5) or the snap's (4), by
    Gauss-Legendre quadrature, exact for these degrees."""
    c = np.asarray(coefficients, dtype=float)
    K = c.shape[-2]
    for _ in range(order):
        c = c[..., 1:, :] * np.arange(1, c.shape[-2])[:, None]
    nodes, weights = np.polynomial.legendre.leggauss(K)
    T = np.asarray(duration, dtype=float)[..., None]
    t = (nodes + 1) / 2 * T  # (..., nodes)
    powers = t[..., None] ** np.arange(c.shape[-2])  # (..., nodes, k)
    values = powers @ c  # (..., nodes, 3)
    return (weights * (values**2).sum(axis=-1)).sum(axis=-1) * T[..., 0] / 2


def primitive_ends(start, position, velocity, normal, duration,
                   disturbance, thrust_range, order: int,
                   specific=None) -> np.ndarray:
    """(..., order, 3): the terminal [p, v, a, 0 ...] of least cost
    (the jerk's, order 3, or the snap's, 4: the terminal jerk then zero)
    from `start` [p, v, a, ...] (order, 3) in `duration` s to `position`,
    `velocity` and an acceleration u `normal` - g e_z + `disturbance`
    (m/s^2), u within `thrust_range` (m/s^2); arrays (..., 3) and (...).
    Given `specific` (m/s^2, (...)), u is that instead."""
    start = np.asarray(start, dtype=float)
    gravity = np.asarray(disturbance, dtype=float) - [0.0, 0.0, GRAVITY]
    normal = np.asarray(normal, dtype=float)

    def end(u):
        u = np.asarray(u, dtype=float)[..., None]
        rows = list(np.broadcast_arrays(position, velocity,
                                        u * normal + gravity))
        rows += [np.zeros_like(rows[0])] * (order - 3)
        return np.stack(rows, axis=-2)

    def cost_of(u):
        ends = end(np.broadcast_to(u, np.shape(duration)))
        return cost(boundary_coefficients(np.broadcast_to(start, ends.shape),
                                          ends, duration), duration, order)

    if specific is not None:
        return end(specific)
    # cost(u) = a u^2 + b u + c exactly: three values give it.
    j0, j1, j2 = cost_of(0.0), cost_of(1.0), cost_of(2.0)
    a = (j2 - 2 * j1 + j0) / 2
    b = j1 - j0 - a
    u = np.clip(-b / (2 * np.maximum(a, 1e-12)), *thrust_range)
    return end(u)


# the primitive (controller.primitive) -> its derivative order
ORDERS = {"jerk": 3, "snap": 4}


def _with_held_thrusts(scenario: PlanningView, ends, terminals, flights,
                       first, duration, disturbance, band, order):
    """Passing: (ends, terminals, flights) of the least-cost primitives
    `ends` and, to each terminal, those of planner.segment_two_thrusts
    times the thrust that holds the altitude at the racket's tilt (within
    the rotors' `band`, m/s^2): the least-cost terminal thrust can leave
    the bat accelerating towards the other vehicle with no return home
    within planner.return_effort."""
    relative = np.asarray(scenario.planner.segment_two_thrusts)
    normal = np.array([t.body_z for t in terminals])
    hold = (GRAVITY - disturbance[2]) / np.maximum(normal[:, 2], 0.1)
    specific = np.clip(hold[:, None] * relative, *band)  # (terminal, u)
    repeat = len(relative)

    def each(x):
        return np.repeat(np.asarray(x), repeat, axis=0)
    held = primitive_ends(
        first, each([t.position for t in terminals]),
        each([t.racket_velocity for t in terminals]), each(normal),
        np.full(len(terminals) * repeat, duration), disturbance, band,
        order, specific=specific.ravel())
    return (np.concatenate([ends, held]),
            terminals + [t for t in terminals for _ in range(repeat)],
            flights + [f for f in flights for _ in range(repeat)])


def plan_primitive(scenario: PlanningView, *, time: float, start, crossing,
                   target=None, ball=None, apex=None, restitution=None,
                   disturbance=None, clearance: Clearance | None = None,
                   primitive: str = "snap"):
    """(TerminalState, Reference, PlanChoice) of the primitive to the bat
    (the module's docstring) from `start` = [p, v, a, jerk, snap] (5, 3)
    at `time` s, for the ball crossing the batting plane as `crossing`
    predicts; the arguments as plan_batting's (planning/batting_plan.py),
    which batting_terminals reads; `primitive` the cost, "jerk" or
    "snap" (ORDERS). Passing, as plan_batting's bats: the bat and the
    primitive keep `clearance` from the other vehicle's plan, and the bat
    leaves a return home within planner.return_effort (return_efforts).
    Raises PlanningFailure when no batted flight time leaves a primitive
    within the limits."""
    q, planner = scenario.quadrotor, scenario.planner
    order = ORDERS[primitive]
    limits = EffortLimits.of(q, scenario.controller)
    disturbance = (np.zeros(3) if disturbance is None
                   else np.asarray(disturbance, dtype=float))
    racket = (scenario.racket if restitution is None else
              dataclasses.replace(scenario.racket, restitution=restitution))
    found = batting_terminals(
        scenario, crossing, scenario.batting.target if target is None
        else target, scenario.ball if ball is None else ball,
        scenario.batting.apex_height if apex is None else apex, racket)
    flights = [flight for flight, _ in found]
    terminals = [terminal for _, terminal in found]
    duration = terminals[0].time - time
    if duration < planner.min_segment_one:
        raise PlanningFailure(
            f"the batting point is out of reach in the time left "
            f"({max(duration, 0.0):.2f} s, need {planner.min_segment_one} s)")
    check_batting_point(terminals[0], clearance)
    first = np.asarray(start, dtype=float)[:order]
    durations = np.full(len(terminals), duration)
    band = (4 * limits.low / q.mass, 4 * limits.high / q.mass)  # m/s^2
    ends = primitive_ends(
        first, np.array([t.position for t in terminals]),
        np.array([t.racket_velocity for t in terminals]),
        np.array([t.body_z for t in terminals]), durations, disturbance,
        band, order)
    if scenario.passing.enabled:
        ends, terminals, flights = _with_held_thrusts(
            scenario, ends, terminals, flights, first, duration,
            disturbance, band, order)
        durations = np.full(len(terminals), duration)
    starts = np.broadcast_to(first, ends.shape)
    costs = cost(boundary_coefficients(starts, ends, durations), durations,
                 order)
    d = boundary_samples(starts, ends, durations, SAMPLES)
    peaks = sampled_peak(d, q.mass, limits, disturbance).max(axis=-1)
    feasible = peaks <= 1.0
    if clearance is not None:  # the primitive and its extension
        feasible &= ~clearance.violated(
            d[..., 0, :], time + durations[:, None]
            * np.linspace(0.0, 1.0, SAMPLES)).any(axis=-1)
        feasible &= ~clearance.arc_violated(ends[:, :3], time + duration,
                                            planner.extension, 4)
    if scenario.passing.enabled:  # a bat without a return home is none
        feasible &= return_efforts(scenario, ends[:, :3], limits,
                                   disturbance) <= planner.return_effort
    if not feasible.any():
        raise PlanningFailure(
            f"no motion primitive to the bat within the limits (least "
            f"peak effort {np.nanmin(peaks):.2f} over "
            f"{len(terminals)} batted flight times)" if not np.any(
                peaks <= 1.0) else
            f"no motion primitive within the limits keeps "
            f"{clearance.distance:.2f} m from the other vehicle's plan "
            f"and leaves a return home within planner.return_effort"
            if clearance is not None else
            "no motion primitive within the limits leaves a return home "
            "within planner.return_effort")
    index = np.flatnonzero(feasible)
    k = int(index[np.argmin(costs[index])])
    end = ends[k]
    reference = assemble([
        Segment(time, duration, boundary_coefficients(first, end, duration)),
        Segment(time + duration, planner.extension,
                np.array([end[0], end[1], 0.5 * end[2]]))],
        q.mass, disturbance)
    choice = PlanChoice(flights[k], 0.0, None, 0.0, 0.0, float(peaks[k]))
    return terminals[k], reference, choice
