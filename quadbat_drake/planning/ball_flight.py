"""Shooting with drag (Eq. 31, plants/ball_model.py): the velocity that
carries the ball to a point in a given time, and the velocity the bat
must give it to reach the target."""

import numpy as np
from scipy.optimize import brentq

from quadbat_drake.plants.ball_model import (
    STEP,
    accelerations_for,
    apex_height,
    propagate,
)
from quadbat_drake.scenario import GRAVITY, BallParams

_SHOOTING_SPEED_LIMIT = 200.0  # m/s, beyond it the shooting has diverged


class ShootingFailure(RuntimeError):
    """The ball cannot be sent where it is asked to go."""


def velocity_to_reach(start, goal, flight_time, ball: BallParams,
                      tolerance: float = 1e-7) -> np.ndarray:
    """Initial velocity (m/s) that takes the ball from `start` to `goal`
    (m) in `flight_time` s, with drag: velocities_to_reach for one flight
    time, its flights integrated in plain floats (propagate), which beats
    numpy for a single row."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)

    def land(velocities):
        return np.array([propagate(start, v, flight_time, ball,
                                   SHOOTING_STEP)[0] for v in velocities])
    v = _shoot(land, _drag_free(start, goal, np.array([[flight_time]])),
               goal, tolerance)[0]
    if not np.all(np.isfinite(v)):
        raise ShootingFailure(
            f"no velocity takes the ball from {np.round(start, 3).tolist()} "
            f"to {np.round(goal, 3).tolist()} in {flight_time:.3f} s")
    return v


# s, the shooting's RK4 step: with drag acting on a time scale of seconds,
# its error (3e-7 m on the 1 to 1.6 s flights of the envelope, 1.5e-6 m on
# a 3 s flight of the paper's ball) is far below the aim; half of it
# would cost twice as much.
SHOOTING_STEP = 8 * STEP
# m/s, the velocity perturbation of the finite-difference Jacobian: its
# truncation (the drag's curvature) and rounding are far below the change
# of the Jacobian from the drag-free start to the answer, which sets the
# chord method's rate (each iteration's miss a few hundred times smaller
# than the last: three integrations reach 1e-7 m on the envelope).
_JACOBIAN_STEP = 1e-4


def velocities_to_reach(start, goal, flight_times, ball: BallParams,
                        tolerance: float = 1e-7) -> np.ndarray:
    """The initial velocity (m/s) that takes the ball from `start` to
    `goal` (m) in each of `flight_times` (n,) s, with drag, at once:
    (n, 3), a row of NaN where the shooting did not converge within
    `tolerance` (m). The flights of all rows are integrated together, in
    SHOOTING_STEP RK4 steps (_land)."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    times = np.asarray(flight_times, dtype=float)[:, None]
    steps = max(1, int(np.ceil(times.max() / SHOOTING_STEP)))
    accelerations = accelerations_for(ball)

    def land(velocities):
        return _land(start, velocities,
                     np.tile(times, (len(velocities) // len(times), 1)),
                     steps, accelerations)
    return _shoot(land, _drag_free(start, goal, times), goal, tolerance)


def _drag_free(start, goal, times):
    """The velocities (n, 3) that reach `goal` in `times` ((n, 1), s)
    without drag: the shooting's first guess."""
    return (goal - start) / times \
        + np.array([0.0, 0.0, 0.5 * GRAVITY]) * times


def _shoot(land, v, goal, tolerance):
    """Newton's method on the landing points `land` ((n, 3) velocities ->
    (n, 3) positions) from the velocities `v`, with the Jacobian by finite
    differences at `v` (a chord method: the Jacobian is kept; the drag
    bends the map little). Rows that do not come within `tolerance` (m)
    of `goal`, or diverge, come back NaN."""
    n = len(v)
    with np.errstate(over="ignore", invalid="ignore"):  # diverging rows
        # The flights and, for each axis, the flights perturbed along it.
        landed = land(np.concatenate(
            [v, *(v + _JACOBIAN_STEP * e for e in np.eye(3))]))
        p = landed[:n]
        jacobian = np.stack([(landed[(j + 1) * n:(j + 2) * n] - p)
                             / _JACOBIAN_STEP for j in range(3)], axis=-1)
        for _ in range(50):
            converged = np.linalg.norm(p - goal, axis=1) < tolerance
            if converged.all() or not np.all(np.isfinite(p)):
                break
            v = v - np.linalg.solve(jacobian, (p - goal)[..., None])[..., 0]
            p = land(v)
        v[~converged] = np.nan
        v[~(np.linalg.norm(v, axis=1) < _SHOOTING_SPEED_LIMIT)] = np.nan
    return v


# s: the apex searches find the flight time to this
_APEX_TIME_TOLERANCE = 1e-6
_SECANT_ITERATIONS = 8


def _drag_free_apex_time(batting_point, target, apex: float) -> float:
    """The flight time (s) of the drag-free path from the batting point up
    to `apex` m above it and down to the target's height: the apex root
    search's first guess (drag changes it by 1e-6 to 1e-5 relative for
    apexes of 0.5 to 1.5 m)."""
    fall = max(apex + batting_point[2] - target[2], 0.0)
    return float(np.sqrt(2.0 * apex / GRAVITY) + np.sqrt(2.0 * fall
                                                         / GRAVITY))


def _secant_root(f, t0: float) -> float | None:
    """The root of the smooth f (of a flight time, s) near t0 by the
    secant method from t0 and 1.01 t0, to _APEX_TIME_TOLERANCE; None when
    it leaves [0.05, 5] s, fails to shoot or does not converge (then the
    bracketing search decides)."""
    try:
        t1 = 1.01 * t0
        f0, f1 = f(t0), f(t1)
        for _ in range(_SECANT_ITERATIONS):
            if f1 == f0:
                return None
            t0, t1 = t1, t1 - f1 * (t1 - t0) / (f1 - f0)
            if not 0.05 <= t1 <= 5.0:
                return None
            if abs(t1 - t0) < _APEX_TIME_TOLERANCE:
                return t1
            f0, f1 = f1, f(t1)
    except ShootingFailure:
        pass
    return None


def _bracketed_apex_time(apex_miss, apex: float) -> float:
    """The flight time (s) where apex_miss crosses zero, bracketed from
    short flights and found by brentq; ShootingFailure when no flight
    within 5 s has the apex."""
    # Grow the bracket from short flights: the shooting converges slowly
    # on long, fast ones (a 5 s flight rises some 30 m) and fails there
    # for a slightly draggier ball.
    lo, hi = 0.05, 0.4
    while hi < 5.0 and apex_miss(hi) < 0:
        lo, hi = hi, min(2.0 * hi, 5.0)
    if apex_miss(hi) < 0:
        raise ShootingFailure(
            f"no path from the batting point to the target has its apex "
            f"{apex} m above the batting point within 5 s of flight")
    if apex_miss(lo) > 0:  # even the shortest flight rises higher
        raise ShootingFailure(
            f"no path from the batting point to the target has its apex "
            f"as low as {apex} m above the batting point")
    return brentq(apex_miss, lo, hi, xtol=_APEX_TIME_TOLERANCE)


def _land(start, v, times, steps, accelerations):
    """Where the ball is after each of `times` ((n, 1), s) from `start`
    with each of the velocities `v` (n, 3), in `steps` RK4 steps each (the
    flight_step of every row at once, its position update in an equal
    form that rounds differently)."""
    dt = times / steps
    half, sixth = 0.5 * dt, dt / 6
    p, w = np.broadcast_to(start, v.shape).copy(), v.copy()
    for _ in range(steps):
        k1 = accelerations(w)
        k2 = accelerations(w + half * k1)
        k3 = accelerations(w + half * k2)
        k4 = accelerations(w + dt * k3)
        p = p + sixth * (6 * w + dt * (k1 + k2 + k3))
        w = w + sixth * (k1 + 2 * k2 + 2 * k3 + k4)
    return p


def post_batting_velocity(batting_point, target, ball: BallParams, *,
                          flight_time: float,
                          apex: float | None = None) -> np.ndarray:
    """Ball velocity right after the bat (m/s) that carries it from the
    batting point to the target: in `flight_time` s, or, when `apex` is
    given, on the path whose apex is `apex` m above the batting point."""
    if apex is None:
        return velocity_to_reach(batting_point, target, flight_time, ball)

    def apex_miss(t):
        v = velocity_to_reach(batting_point, target, t, ball)
        return apex_height(batting_point, v, ball) - batting_point[2] - apex
    t = _secant_root(apex_miss, _drag_free_apex_time(batting_point, target,
                                                     apex))
    if t is None:
        t = _bracketed_apex_time(apex_miss, apex)
    return velocity_to_reach(batting_point, target, t, ball)
