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

A slanted racket (the first bat, of a thrown ball) leaves the vehicle
tilted, accelerating sideways, when the next plan starts. The impact does
not see the racket's velocity across its normal, so the stroke chooses it
(`drift_free_terminal`): the sideways velocity at the end of the
release ramp that lets the next fall level the vehicle with the least
snap (`drift_free_ratio`), instead of chasing its own drift.
"""

import dataclasses
from functools import cache

import numpy as np

from quadbat_drake.planning.reference import (
    Reference,
    Segment,
    assemble,
    boundary_coefficients,
    boundary_samples,
)
from quadbat_drake.planning.terminal_state import TerminalState
from quadbat_drake.scenario import GRAVITY

FOLLOW_THROUGH = 0.3  # s of fall after the release ramp, until the next plan
_SEVENTH = 1.0 / 7.0  # the smoothstep's position integral, over h^2 dv
_DRIFT_SAMPLES = 401


@cache
def drift_free_ratio() -> float:
    """k for which the degree-9 piece from [0, v, a, 0, 0] to rest at the
    start's position over D s has the least mean square snap when
    v = -k a D (about 0.21; its peak snap is then a fifth of v = 0's)."""
    def snap(v, a):
        start = np.zeros((5, 1))
        start[1:3, 0] = v, a
        return boundary_samples(start, np.zeros((5, 1)), 1.0,
                                _DRIFT_SAMPLES)[:, 4, 0]
    by_velocity, by_acceleration = snap(1.0, 0.0), snap(0.0, 1.0)
    return float(by_velocity @ by_acceleration
                 / (by_velocity @ by_velocity))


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


def levels(start, begin: float, terminal: TerminalState, push, ramp):
    """(A, f) (m/s^2, arrays like `push` and `ramp`): the push and fall
    accelerations that take the racket from `start` = [p, v, a, ...] at
    `begin` s to the bat's height and vertical speed at terminal.time;
    NaN where no fall is left."""
    start = np.asarray(start, dtype=float)
    push, ramp = np.broadcast_arrays(np.asarray(push, dtype=float),
                                     np.asarray(ramp, dtype=float))
    fall = terminal.time - begin - push - 2 * ramp
    return _solve(
        lambda A, f: _vertical_bat(start[0, 2], start[1, 2], start[2, 2],
                                   A, f, fall, push, ramp),
        np.stack(np.broadcast_arrays(terminal.position[2],
                                     terminal.racket_velocity[..., 2]),
                 axis=-1), fall)


def periodic_levels(terminal: TerminalState, period, push, ramp):
    """(A, f) (m/s^2): the push and fall accelerations of the stroke
    that, released after the bat of `terminal`, meets the racket's height
    and vertical speed again `period` s later (the next bat, if it is
    like this one): f is the follow-through's, from which the next plan
    starts."""
    push, ramp, period = np.broadcast_arrays(*(
        np.asarray(x, dtype=float) for x in (push, ramp, period)))
    z, u = terminal.position[2], terminal.racket_velocity[..., 2]
    fall = period - push - 3 * ramp
    return _solve(
        lambda A, f: _vertical_bat(*_ramp_end(z, u, 0.0, f, ramp),
                                   f, A, f, fall, push, ramp),
        np.stack(np.broadcast_arrays(z, u), axis=-1), fall)


def drift_free_terminal(terminal: TerminalState, push, ramp, period,
                        disturbance) -> TerminalState:
    """`terminal` with the racket's velocity across its normal at the bat
    (m/s; (..., 3) for arrays of shapes `push`, `ramp`, s) for which, at
    the end of the release ramp into the fall for the next bat `period` s
    later (where the next plan starts), the sideways velocity is
    -drift_free_ratio() times the sideways acceleration times the next
    fall's duration (the same stroke again), under `disturbance`
    (m/s^2). It is found from the fall of the bat without it, which it
    changes by a fraction of a percent."""
    normal_only = dataclasses.replace(terminal,
                                      tangential_velocity=np.zeros(3))
    push, ramp = np.broadcast_arrays(np.asarray(push, dtype=float),
                                     np.asarray(ramp, dtype=float))
    a_bat, a_next = (accelerations(normal_only, x, disturbance) for x in
                     (np.zeros_like(push), periodic_levels(
                         normal_only, period, push, ramp)[1]))
    released = (normal_only.racket_velocity
                + (a_bat + a_next) * ramp[..., None] / 2)
    fall = (np.asarray(period) - push - 3 * ramp)[..., None]
    sideways = (-drift_free_ratio() * a_next * fall - released)[..., :2]
    n = terminal.normal
    return dataclasses.replace(terminal, tangential_velocity=np.concatenate(
        [sideways, -(sideways @ n[:2])[..., None] / n[2]], axis=-1))


def catch_state(terminal: TerminalState, push, ramp, A, f,
                disturbance) -> np.ndarray:
    """(..., 5, 3): [p, v, a, jerk, snap] where the catch ramp begins,
    push + 2 ramp s before the bat, found back from the bat: what the
    fall must end at."""
    push, ramp = (np.asarray(x, dtype=float)[..., None] for x in (push, ramp))
    a_push = accelerations(terminal, A, disturbance)
    a_fall = accelerations(terminal, f, disturbance)
    a_bat = accelerations(terminal, 0.0, disturbance)
    p, v = _ramp_start(terminal.position, terminal.racket_velocity, a_push,
                       a_bat, ramp)
    v = v - a_push * push
    p = p - v * push - a_push * push**2 / 2
    p, v = _ramp_start(p, v, a_fall, a_push, ramp)
    zeros = np.zeros_like(p)
    return np.stack([p, v, a_fall, zeros, zeros], axis=-2)


def stroke_reference(*, start_time: float, start, terminal: TerminalState,
                     mass: float, push: float, ramp: float, period: float,
                     disturbance=(0.0, 0.0, 0.0)) -> Reference:
    """The stroke from `start` = [p, v, a, jerk, snap] (5, 3) at
    `start_time` s to the bat of `terminal` and on through the release
    ramp and FOLLOW_THROUGH s of the periodic_levels fall for the next bat
    `period` s later, with a push of `push` s and ramps of `ramp` s,
    flown under `disturbance` (m/s^2)."""
    A, f = (float(x) for x in levels(start, start_time, terminal, push,
                                     ramp))
    catch = catch_state(terminal, push, ramp, A, f, disturbance)
    a_push, a_bat, a_next = (accelerations(terminal, x, disturbance) for x in
                             (A, 0.0, periodic_levels(
                                 terminal, period, push, ramp)[1]))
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
