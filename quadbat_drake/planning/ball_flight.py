"""Shooting with drag (Eq. 31, plants/ball_model.py): the velocity that
carries the ball to a point in a given time and the velocity
the bat must give it to reach the target."""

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
    (m) in `flight_time` s, with drag. Shooting: start from the drag-free
    answer and correct by the miss divided by the flight time."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    v = (goal - start) / flight_time \
        + np.array([0.0, 0.0, 0.5 * GRAVITY * flight_time])
    for _ in range(50):
        p, _ = propagate(start, v, flight_time, ball)
        miss = p - goal
        if np.linalg.norm(miss) < tolerance:
            return v
        v = v - miss / flight_time
        if not np.linalg.norm(v) < _SHOOTING_SPEED_LIMIT:
            break
    raise ShootingFailure(
        f"no velocity takes the ball from {np.round(start, 3).tolist()} to "
        f"{np.round(goal, 3).tolist()} in {flight_time:.3f} s")


def velocities_to_reach(start, goal, flight_times, ball: BallParams,
                        tolerance: float = 1e-7) -> np.ndarray:
    """velocity_to_reach for each of `flight_times` (n,) at once: (n, 3)
    velocities, a row of NaN where the shooting did not converge."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    times = np.asarray(flight_times, dtype=float)[:, None]
    v = (goal - start) / times + np.array([0.0, 0.0, 0.5 * GRAVITY]) * times
    # A coarser step than STEP, at a quarter of the cost: with drag acting
    # on a time scale of seconds, the error of 0.04 s RK4 steps is far
    # below the shooting tolerance.
    steps = max(1, int(np.ceil(times.max() / (4 * STEP))))
    dt = times / steps
    with np.errstate(over="ignore", invalid="ignore"):  # diverging rows
        v = _shoot(start, goal, v, times, dt, steps, ball, tolerance)
        v[~(np.linalg.norm(v, axis=1) < _SHOOTING_SPEED_LIMIT)] = np.nan
    return v


def _shoot(start, goal, v, times, dt, steps, ball, tolerance):
    """The shooting iterations of velocities_to_reach; rows that do not
    converge come back NaN."""
    accelerations = accelerations_for(ball)
    for _ in range(50):
        p, w = np.broadcast_to(start, v.shape).copy(), v.copy()
        if not np.all(np.isfinite(v)):
            break  # some diverged: they stay unconverged
        # flight_step on every row at once, its position update in an
        # equal form that rounds differently.
        for _ in range(steps):
            k1 = accelerations(w)
            k2 = accelerations(w + 0.5 * dt * k1)
            k3 = accelerations(w + 0.5 * dt * k2)
            k4 = accelerations(w + dt * k3)
            p = p + dt / 6 * (6 * w + dt * (k1 + k2 + k3))
            w = w + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        miss = p - goal
        if np.all(np.linalg.norm(miss, axis=1) < tolerance):
            break
        v = v - miss / times
    v[~(np.linalg.norm(miss, axis=1) < tolerance)] = np.nan
    return v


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
    t = brentq(apex_miss, lo, hi, xtol=1e-6)
    return velocity_to_reach(batting_point, target, t, ball)
