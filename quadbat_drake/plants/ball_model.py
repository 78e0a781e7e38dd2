"""The ball's model (Eq. 31), written once: gravity plus quadratic drag,
and its flight predicted with RK4 (used by the ball plant, the ball
trackers and the planner)."""

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from quadbat_drake.scenario import GRAVITY, BallParams

# s, RK4 step. Drag changes the velocity on a time scale of 1/(k |v|),
# about 8 s for the paper's ball at 6 m/s, so the error of a 10 ms step
# is far below a micrometre (tests/test_ball_model.py checks 1e-7 m).
STEP = 0.01


def with_drag_coefficient(ball: BallParams,
                          drag_coefficient: float) -> BallParams:
    """`ball` with its drag coefficient replaced by `drag_coefficient`,
    clipped at zero (an estimate a few sigmas off its prior can be
    negative; drag never pushes)."""
    return dataclasses.replace(ball,
                               drag_coefficient=max(float(drag_coefficient),
                                                    0.0))


def drag_constant(params: BallParams) -> float:
    """k (1/m) of Eq. 31 with a = -k |v| v: C_d rho S / (2 m_b)."""
    area = np.pi * params.radius ** 2
    return 0.5 * params.drag_coefficient * params.air_density * area \
        / params.mass


def drag_components(vx, vy, vz, k: float, elementwise: bool) -> list:
    """Eq. 31's drag alone in plain float arithmetic: [ax, ay, az] (m/s^2,
    inertial frame) at velocity (vx, vy, vz) (m/s), for drag constant k
    (1/m) and the elementwise drag law or the norm one."""
    if elementwise:
        return [-k * abs(vx) * vx, -k * abs(vy) * vy, -k * abs(vz) * vz]
    ks = k * math.sqrt(vx * vx + vy * vy + vz * vz)
    return [-ks * vx, -ks * vy, -ks * vz]


def acceleration_components(vx, vy, vz, k: float,
                            elementwise: bool) -> list:
    """Eq. 31 in plain float arithmetic: drag_components plus gravity."""
    ax, ay, az = drag_components(vx, vy, vz, k, elementwise)
    return [ax, ay, az - GRAVITY]


def drag_jacobian_rows(vx, vy, vz, k: float, elementwise: bool) -> list:
    """d(drag_components)/d(velocity) (1/s) in plain floats: three rows."""
    if elementwise:
        return [[-2.0 * k * abs(vx), 0.0, 0.0],
                [0.0, -2.0 * k * abs(vy), 0.0],
                [0.0, 0.0, -2.0 * k * abs(vz)]]
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    if speed == 0:
        return [[0.0] * 3 for _ in range(3)]
    ratio = -k / speed
    rows = [[a * (b * ratio) for b in (vx, vy, vz)] for a in (vx, vy, vz)]
    for i in range(3):
        rows[i][i] -= k * speed
    return rows


def ball_acceleration(velocity, params: BallParams) -> np.ndarray:
    """Eq. 31: gravity plus quadratic drag (m/s^2, inertial frame)."""
    return np.array(acceleration_components(
        *velocity, drag_constant(params), params.drag_law == "elementwise"))


def ball_accelerations(velocities, params: BallParams) -> np.ndarray:
    """ball_acceleration for an array of velocities (..., 3)."""
    return accelerations_for(params)(np.asarray(velocities, dtype=float))


def accelerations_for(params: BallParams):
    """ball_accelerations as a function of the velocities alone, its
    constants computed once (the shooting's inner loop calls it)."""
    k = drag_constant(params)
    gravity = np.array([0.0, 0.0, GRAVITY])
    if params.drag_law == "elementwise":
        return lambda v: -k * np.abs(v) * v - gravity
    add = np.add.reduce  # np.linalg.norm's own sum, without its checks
    return lambda v: -k * np.sqrt(add(v * v, axis=-1, keepdims=True)) * v \
        - gravity


def drag_constant_per_coefficient(params: BallParams) -> float:
    """d(k)/d(C_d) (1/m), k of drag_constant: rho S / (2 m_b), whatever
    params.drag_coefficient is."""
    return 0.5 * params.air_density * np.pi * params.radius ** 2 \
        / params.mass


def drag_coefficient_jacobian(velocity, params: BallParams) -> np.ndarray:
    """d(ball_acceleration)/d(drag_coefficient) (m/s^2 per unit C_d) at a
    velocity (3) or an array of them (..., 3): Eq. 31 is linear in C_d,
    so this is the drag of a ball with C_d = 1, -rho S / (2 m_b) |v| v
    ("norm") or its elementwise form."""
    v = np.asarray(velocity, dtype=float)
    scale = -drag_constant_per_coefficient(params)
    if params.drag_law == "elementwise":
        return scale * np.abs(v) * v
    if v.ndim > 1:
        return scale * np.linalg.norm(v, axis=-1, keepdims=True) * v
    return (scale * math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])) * v


@dataclass(frozen=True)
class PlaneCrossing:
    """The ball descending through a horizontal plane."""
    time: float  # s, from the start of the prediction
    position: np.ndarray  # m
    velocity: np.ndarray  # m/s


def _stepper(ball: BallParams):
    """One RK4 step of the flight in plain floats, its constants computed
    once: (p, v, dt) -> (p, v), p and v sequences of 3 floats (m, m/s).
    Eq. 31 is written out (acceleration_components' arithmetic, in its
    order, so the numbers are the same): the planner's shooting takes
    hundreds of steps per plan."""
    k, gravity, sqrt = drag_constant(ball), GRAVITY, math.sqrt
    if ball.drag_law == "elementwise":
        def accelerate(x, y, z):
            return (-k * abs(x) * x, -k * abs(y) * y,
                    -k * abs(z) * z - gravity)
    else:
        def accelerate(x, y, z):
            ks = k * sqrt(x * x + y * y + z * z)
            return -ks * x, -ks * y, -ks * z - gravity

    def step(p, v, dt):
        (px, py, pz), (vx, vy, vz), half, sixth = p, v, 0.5 * dt, dt / 6
        ax1, ay1, az1 = accelerate(vx, vy, vz)
        x2, y2, z2 = vx + half * ax1, vy + half * ay1, vz + half * az1
        ax2, ay2, az2 = accelerate(x2, y2, z2)
        x3, y3, z3 = vx + half * ax2, vy + half * ay2, vz + half * az2
        ax3, ay3, az3 = accelerate(x3, y3, z3)
        x4, y4, z4 = vx + dt * ax3, vy + dt * ay3, vz + dt * az3
        ax4, ay4, az4 = accelerate(x4, y4, z4)
        return ((px + sixth * (vx + 2 * x2 + 2 * x3 + x4),
                 py + sixth * (vy + 2 * y2 + 2 * y3 + y4),
                 pz + sixth * (vz + 2 * z2 + 2 * z3 + z4)),
                (vx + sixth * (ax1 + 2 * ax2 + 2 * ax3 + ax4),
                 vy + sixth * (ay1 + 2 * ay2 + 2 * ay3 + ay4),
                 vz + sixth * (az1 + 2 * az2 + 2 * az3 + az4)))
    return step


def _floats(x) -> list:
    return np.asarray(x, dtype=float).tolist()


def flight_step(p, v, dt, ball: BallParams):
    """Position (m) and velocity (m/s) after one RK4 step of dt s from
    position p and velocity v."""
    p, v = _stepper(ball)(_floats(p), _floats(v), dt)
    return np.array(p), np.array(v)


def propagate(position, velocity, duration, ball: BallParams,
              most: float = STEP):
    """Ball position (m) and velocity (m/s) after `duration` s of flight
    (backward for a negative one), in RK4 steps of at most `most` s."""
    step = _stepper(ball)
    p, v = _floats(position), _floats(velocity)
    steps = max(1, int(np.ceil(abs(duration) / most)))
    dt = duration / steps
    for _ in range(steps):
        p, v = step(p, v, dt)
    return np.array(p), np.array(v)


def predict_plane_crossing(position, velocity, height, ball: BallParams,
                           horizon: float = 5.0):
    """First descent of the ball through z = `height` within `horizon` s,
    or None if it does not descend through it."""
    step = _stepper(ball)
    p, v = _floats(position), _floats(velocity)
    t = 0.0
    while t < horizon:
        if p[2] < height and v[2] <= 0:
            return None  # below the plane and falling: it never rises again
        p_next, v_next = step(p, v, STEP)
        if p[2] > height >= p_next[2] and v_next[2] < 0:
            s = _hermite_root(p[2] - height, v[2] * STEP,
                              p_next[2] - height, v_next[2] * STEP)
            dt = s * STEP
            p_hit, v_hit = step(p, v, dt) if dt > 0 else (p, v)
            return PlaneCrossing(t + dt, np.array(p_hit), np.array(v_hit))
        p, v, t = p_next, v_next, t + STEP
    return None


def apex_height(start, velocity, ball: BallParams) -> float:
    """Highest z (m) the ball reaches from `start` with `velocity`."""
    if velocity[2] <= 0:
        return float(start[2])
    step = _stepper(ball)
    p, v = _floats(start), _floats(velocity)
    while v[2] > 0:
        p_prev, v_prev = p, v
        p, v = step(p, v, STEP)
    # Vertical velocity is nearly linear over one step: interpolate the apex.
    s = v_prev[2] / (v_prev[2] - v[2])
    return float(p_prev[2] + v_prev[2] * s * STEP * 0.5)


def hermite_point(p0, m0, p1, m1, s):
    """The cubic Hermite interpolant at s in [0, 1] between p0 and p1
    with end tangents m0 and m1 (each a velocity times the interval);
    arrays broadcast."""
    return ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0
            + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * m1)


def _hermite_root(z0, dz0, z1, dz1) -> float:
    """s in [0, 1] where the cubic Hermite interpolant through (z0, dz0)
    and (z1, dz1) (derivatives per unit s) crosses zero."""
    def z(s):
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        return h00 * z0 + h10 * dz0 + h01 * z1 + h11 * dz1
    if z1 == 0:
        return 1.0
    return brentq(z, 0.0, 1.0, xtol=1e-12)
