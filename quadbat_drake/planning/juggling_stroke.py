"""The racket's stroke from one juggling bat to the next.

A bat sends the ball up at about the speed it came down at, so the racket
must meet it moving up (at 0.8 m/s for a COR of 0.7 and a 1 m apex) and
be back at the same height, moving up as fast, one flight later. The
stroke does that with the rotors' asymmetric band in mind (they push up
three times harder than they can let the vehicle fall): vertically, it
falls at a constant acceleration f, ramps up to a push at A for `push` s,
and ramps down to zero vertical acceleration at the bat, the top of the
racket's speed (a late or early ball meets the same racket speed, to the
fourth order in the timing); after the bat it ramps back to the fall.
Each ramp is the quintic smoothstep of the acceleration over `ramp` s,
whose jerk and snap are zero at both ends, so the reference's snap is
continuous everywhere. From the catch ramp on, through the bat and into
the next fall, the thrust is along the racket normal the bat needs
(the attitude is held, as in the single throw's segment two); the
lateral correction to the next batting point is laid on the fall, the
degree-9 piece from the plan's start (planning/reference.py's segment
one). A and f are the two the bat's height and speed fix once the planner
has chosen the shape: how long to push, how long each ramp (the fall
takes the rest of the time).
"""

import numpy as np

from quadbat_drake.planning.reference import (
    Reference,
    Segment,
    assemble,
    boundary_coefficients,
)
from quadbat_drake.planning.terminal_state import TerminalState
from quadbat_drake.scenario import GRAVITY

FOLLOW_THROUGH = 0.3  # s of fall after the release ramp, until the next plan
_SEVENTH = 1.0 / 7.0  # the smoothstep's position integral, over h^2 dv


def _ramp_end(p, v, a0, a1, h):
    """(p, v) after `h` s of a ramp from `a0` to `a1` (m/s^2) started at
    (p, v) (arrays broadcast)."""
    return (p + v * h + a0 * h**2 / 2 + (a1 - a0) * h**2 * _SEVENTH,
            v + (a0 + a1) * h / 2)


def _ramp_start(p, v, a0, a1, h):
    """(p, v) `h` s before a ramp from `a0` to `a1` ends at (p, v)."""
    v0 = v - (a0 + a1) * h / 2
    return p - v0 * h - a0 * h**2 / 2 - (a1 - a0) * h**2 * _SEVENTH, v0


def ramp_segment(start_time: float, duration: float, state,
                 to_acceleration) -> Segment:
    """The segment from `state` = [p, v, a] (3, 3) whose acceleration
    goes to `to_acceleration` (m/s^2) along the quintic smoothstep in
    `duration` s."""
    p, v, a = np.asarray(state, dtype=float)
    jump = np.asarray(to_acceleration, dtype=float) - a
    h = duration
    zero = np.zeros(3)
    return Segment(start_time, duration, np.array([
        p, v, a / 2, zero, zero, jump / (2 * h**3), -jump / (2 * h**4),
        jump / (7 * h**5)]))


def accelerations(terminal: TerminalState, vertical, disturbance):
    """(..., 3): the acceleration (m/s^2) whose vertical part is
    `vertical` (...) with the thrust along the racket normal at the bat,
    under `disturbance` (m/s^2)."""
    b3 = terminal.body_z
    vertical = np.asarray(vertical, dtype=float)[..., None]
    lateral = (vertical + GRAVITY) * b3 / b3[2]
    return (np.where(np.arange(3) == 2, vertical, lateral)
            + np.asarray(disturbance, dtype=float) * [1.0, 1.0, 0.0])


def normal_thrust(terminal: TerminalState, vertical, mass: float):
    """The thrust (N) along the racket normal that gives the vertical
    acceleration `vertical` (m/s^2; the disturbance is horizontal)."""
    return mass * (np.asarray(vertical) + GRAVITY) / terminal.body_z[2]


def _solve(bat, goal, fall):
    """(A, f) for which bat(A, f) = goal (..., 2), bat being linear in
    them; NaN where `fall` (s) is not positive."""
    base = bat(0.0, 0.0)
    matrix = np.stack([bat(1.0, 0.0) - base, bat(0.0, 1.0) - base],
                      axis=-1)
    with np.errstate(all="ignore"):
        solved = np.linalg.solve(np.where(
            (fall > 0)[..., None, None], matrix, np.eye(2)),
            (goal - base)[..., None])[..., 0]
    solved[fall <= 0] = np.nan
    return solved[..., 0], solved[..., 1]


def _vertical_bat(z, v, a, A, f, fall, push, ramp):
    """The vertical (z, v) (..., 2) at the bat of a stroke from (z, v, a)
    whose fall is a ramp from `a` to `f` over `fall` s (the degree-9
    piece is one when the start's jerk and snap are zero)."""
    z, v = _ramp_end(z, v, a, f, fall)
    z, v = _ramp_end(z, v, f, A, ramp)
    z, v = z + v * push + A * push**2 / 2, v + A * push
    return np.stack(_ramp_end(z, v, A, 0.0, ramp), axis=-1)


def levels(start, begin: float, terminal: TerminalState, push, ramp,
           lag: float = 0.0):
    """(A, f) (m/s^2, arrays like `push` and `ramp`): the push and fall
    accelerations that take the racket from `start` = [p, v, a, ...] at
    `begin` s to the bat's height and vertical speed at terminal.time,
    flown by rotors that lag the thrust by `lag` s (bat_velocity);
    NaN where no fall is left."""
    start = np.asarray(start, dtype=float)
    push, ramp = np.broadcast_arrays(np.asarray(push, dtype=float),
                                     np.asarray(ramp, dtype=float))
    fall = terminal.time - begin - push - 2 * ramp
    return _solve(
        lambda A, f: _vertical_bat(start[0, 2], start[1, 2], start[2, 2],
                                   A, f, fall, push, ramp)
        + [0.0, 1.0] * (lag * np.asarray(A))[..., None],
        [terminal.position[2], terminal.racket_velocity[2]], fall)


def periodic_fall(terminal: TerminalState, period, push, ramp,
                  lag: float = 0.0):
    """The fall acceleration f (m/s^2) of the stroke that, released
    after the bat of `terminal`, meets the racket's height and vertical
    speed again `period` s later (the next bat, if it is like this one):
    the follow-through's, from which the next plan starts."""
    push, ramp, period = np.broadcast_arrays(*(
        np.asarray(x, dtype=float) for x in (push, ramp, period)))
    z, u = terminal.position[2], terminal.racket_velocity[2]
    fall = period - push - 3 * ramp
    return _solve(
        lambda A, f: _vertical_bat(*_ramp_end(z, u - lag * A, 0.0, f, ramp),
                                   f, A, f, fall, push, ramp)
        + [0.0, 1.0] * (lag * np.asarray(A))[..., None],
        [z, u], fall)[1]


def bat_velocity(terminal: TerminalState, a_push, a_bat, lag: float):
    """The reference's velocity (m/s) at the bat: the racket's, less what
    rotors lagging the thrust by `lag` s add to it as the acceleration
    falls from `a_push` to `a_bat` (m/s^2) just before (the vehicle
    flies the reference's acceleration `lag` s late)."""
    return terminal.racket_velocity - lag * (a_push - a_bat)


def catch_state(terminal: TerminalState, push, ramp, A, f, disturbance,
                lag: float = 0.0) -> np.ndarray:
    """(..., 5, 3): [p, v, a, jerk, snap] where the catch ramp begins,
    push + 2 ramp s before the bat, found back from the bat: what the
    fall must end at."""
    push, ramp = (np.asarray(x, dtype=float)[..., None] for x in (push, ramp))
    a_push = accelerations(terminal, A, disturbance)
    a_fall = accelerations(terminal, f, disturbance)
    a_bat = accelerations(terminal, 0.0, disturbance)
    p, v = _ramp_start(terminal.position,
                       bat_velocity(terminal, a_push, a_bat, lag), a_push,
                       a_bat, ramp)
    v = v - a_push * push
    p = p - v * push - a_push * push**2 / 2
    p, v = _ramp_start(p, v, a_fall, a_push, ramp)
    zeros = np.zeros_like(p)
    return np.stack([p, v, a_fall, zeros, zeros], axis=-2)


def stroke_reference(*, start_time: float, start, terminal: TerminalState,
                     mass: float, push: float, ramp: float, period: float,
                     lag: float = 0.0,
                     disturbance=(0.0, 0.0, 0.0)) -> Reference:
    """The stroke from `start` = [p, v, a, jerk, snap] (5, 3) at
    `start_time` s to the bat of `terminal` and on through the release
    ramp and FOLLOW_THROUGH s of the periodic_fall for the next bat
    `period` s later, with a push of `push` s and ramps of `ramp` s,
    flown under `disturbance` (m/s^2)."""
    A, f = (float(x) for x in levels(start, start_time, terminal, push,
                                     ramp, lag))
    catch = catch_state(terminal, push, ramp, A, f, disturbance, lag)
    a_push, a_bat, a_next = (accelerations(terminal, x, disturbance) for x in
                             (A, 0.0, periodic_fall(
                                 terminal, period, push, ramp, lag)))
    t = terminal.time - push - 2 * ramp
    segments = [Segment(start_time, t - start_time, boundary_coefficients(
        start, catch, t - start_time))]
    state = catch[:3]
    for duration, to in ((ramp, a_push), (push, None), (ramp, a_bat),
                         (ramp, a_next), (FOLLOW_THROUGH, None)):
        if to is None:  # constant acceleration
            segment = Segment(t, duration, np.array(
                [state[0], state[1], state[2] / 2]))
        else:
            segment = ramp_segment(t, duration, state, to)
        if duration > 0:
            segments.append(segment)
        t += duration
        state = segment.at_time(duration)[:3]
    return assemble(segments, mass, disturbance)
