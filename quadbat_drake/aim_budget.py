"""The aim error of one bat linearised into what each error at the
impact contributes: the racket's position, velocity, attitude and
angular velocity against the plan's (Eq. 32's terminal state carried
along segment two), the incoming ball against its prediction, and the
world's COR against the model's.

The map from those values to the aim error (aim_error) is the impact
model and the batted ball's flight: the ball meets the racket plane (the
racket moving at its velocity, the ball on a straight line over the
millisecond between), leaves it with v+ = v- - (1 + e) ((v- - v_c).n) n
(frictionless; v_c the racket's velocity at the contact point, with its
rotation), then flies Eq. 31 with the world's drag to its closest
approach to the target. Its Jacobian at the planned values, by central
differences, times each group's error is that group's contribution."""

import dataclasses

import numpy as np

from quadbat_drake.plants.ball_model import (
    flight_step,
    hermite_point,
    propagate,
)
from quadbat_drake.quadrotor_model import angular_velocity, body_rotation
from quadbat_drake.scenario import BallParams, believed
from quadbat_drake.simulation import log_at
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    Impact,
    QuadrotorState,
    ReferenceState,
)

GROUPS = ("position", "velocity", "attitude", "rates", "ball",
          "restitution")
# The layout of the values the aim error is a function of.
_SLICES = {"position": slice(0, 3), "velocity": slice(3, 6),
           "attitude": slice(6, 9), "rates": slice(9, 12),
           "ball": slice(12, 18), "restitution": slice(18, 19)}
# central-difference steps (m, m/s, rad, rad/s, m and m/s, -)
_STEPS = np.array([1e-5] * 3 + [1e-5] * 3 + [1e-6] * 3 + [1e-5] * 3
                  + [1e-5] * 6 + [1e-6])
_FLIGHT_STEP = 0.005  # s, RK4 steps of the batted flight
_MAX_FLIGHT = 4.0  # s, a batted flight longer than this has no approach
_BELOW = 0.5  # m, a ball this far below start and target only recedes


@dataclasses.dataclass(frozen=True)
class BatValues:
    """What the aim error depends on, at one time: the quadrotor's CoM
    (m) and velocity (m/s), its Euler angles (rad) and angular velocity
    (rad/s, inertial frame), the ball's centre (m) and velocity (m/s), and
    the racket's COR."""
    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray  # [phi, theta, psi]
    rates: np.ndarray
    ball: np.ndarray  # [position, velocity] (6,)
    restitution: float

    def vector(self) -> np.ndarray:
        return np.concatenate([self.position, self.velocity, self.attitude,
                               self.rates, self.ball, [self.restitution]])


def aim_error(x, *, target, ball: BallParams,
              racket_offset: float) -> np.ndarray:
    """Closest approach (m) minus `target` of the ball batted from the
    values `x` (BatValues.vector), its flight with `ball`'s drag (and
    radius); the racket face is `racket_offset` m above the CoM along
    body z."""
    x = np.asarray(x, dtype=float)
    p, v_r, omega = (x[_SLICES[name]]
                     for name in ("position", "velocity", "rates"))
    body_z = body_rotation(*x[_SLICES["attitude"]])[:, 2]
    b, u = np.split(x[_SLICES["ball"]], 2)
    restitution = x[_SLICES["restitution"]][0]
    # body_z . (b + u s - p - v_r s) = ball radius + racket offset
    s = (ball.radius + racket_offset - body_z @ (b - p)) \
        / (body_z @ (u - v_r))
    start = b + u * s
    contact = start - ball.radius * body_z
    v_c = v_r + np.cross(omega, contact - p)
    n = -body_z
    after = u - (1.0 + restitution) * ((u - v_c) @ n) * n
    return _closest_approach(start, after, np.asarray(target, float),
                             ball) - target


def _closest_approach(p, v, target, ball: BallParams) -> np.ndarray:
    """The point of the flight from `p` with `v` closest to `target`: of
    the roots of (p - target).v where the ball stops closing in (cubic
    Hermite between RK4 steps), the nearest, until the ball has fallen
    _BELOW m under both the start and the target."""
    h = _FLIGHT_STEP
    floor = min(p[2], target[2]) - _BELOW
    p, v = np.asarray(p, float), np.asarray(v, float)
    best = p
    for _ in range(int(_MAX_FLIGHT / h)):
        p1, v1 = flight_step(p, v, h, ball)
        g0, g1 = (p - target) @ v, (p1 - target) @ v1
        if g0 < 0.0 <= g1:
            point = hermite_point(p, v * h, p1, v1 * h, g0 / (g0 - g1))
            if (np.linalg.norm(point - target)
                    < np.linalg.norm(best - target)):
                best = point
        p, v = p1, v1
        if p[2] < floor and v[2] < 0:
            break
    return best


def aim_budget(planned: BatValues, flown: BatValues, *, target,
               ball: BallParams, racket_offset: float) -> dict:
    """The aim error's linear budget (m, each an [x, y, z] and its norm):
    per group of GROUPS, the Jacobian of aim_error at `planned` times
    flown - planned; `planned_aim`, aim_error at `planned` (the plan's
    own shooting error); `linear`, their sum; `nonlinear`, aim_error at
    `flown`; and `dominant`, the group of the largest contribution."""
    x0, x1 = planned.vector(), flown.vector()

    def f(x):
        return aim_error(x, target=target, ball=ball,
                         racket_offset=racket_offset)

    base = f(x0)
    budget = {}
    total = base.copy()
    for group in GROUPS:
        part = _SLICES[group]
        delta = np.zeros(3)
        for i in range(part.start, part.stop):
            step = np.zeros_like(x0)
            step[i] = _STEPS[i]
            column = (f(x0 + step) - f(x0 - step)) / (2 * _STEPS[i])
            delta += column * (x1[i] - x0[i])
        total += delta
        budget[group] = _vector(delta)
    budget["planned_aim"] = _vector(base)
    budget["linear"] = _vector(total)
    budget["nonlinear"] = _vector(f(x1))
    budget["dominant"] = max(GROUPS, key=lambda g: budget[g]["norm"])
    return budget


def _vector(v) -> dict:
    return dict(x=float(v[0]), y=float(v[1]), z=float(v[2]),
                norm=float(np.linalg.norm(v)))


def run_aim_budget(result) -> dict | None:
    """aim_budget of a SimulationResult's bat (None without a hit or a
    plan), both sides at the impact time: planned, the reference there
    (the logged desired state: Eq. 32's terminal state carried along
    segment two), the predicted ball carried there with the model's drag
    and the model's COR; flown, the quadrotor there (its log
    interpolated), the ball's last logged state before the impact carried
    there with the world's drag, and the COR the world applied; the
    batted flight with the world's drag."""
    scenario, logs = result.scenario, result.logs
    terminal = result.planner.terminal
    impact = Impact(result.impact)
    times = logs["time"]
    before = np.nonzero(times < impact.time)[0]
    if terminal is None or impact.count < 1 or len(before) == 0:
        return None
    t = float(impact.time)
    q = QuadrotorState(log_at(times, logs["quadrotor_state"], t))
    r = ReferenceState(log_at(times, logs["reference"], t))
    model = believed(scenario)
    world_ball = dataclasses.replace(scenario.ball, **result.world["ball"])
    k = before[-1]
    ball = logs["ball_state"][k]
    flown_ball = propagate(ball[BALL_POSITION], ball[BALL_VELOCITY],
                           t - times[k], world_ball, most=0.001)
    planned_ball = propagate(terminal.ball_position,
                             terminal.ball_velocity_before,
                             t - terminal.time, model.ball, most=0.001)
    # Segment two holds the attitude, yaw at 0: the plan does not turn
    # the racket.
    planned = BatValues(
        np.array([r.x, r.y, r.z]), np.array([r.x_dot, r.y_dot, r.z_dot]),
        np.array([r.phi, r.theta, 0.0]), np.zeros(3),
        np.concatenate(planned_ball), model.racket.restitution)
    flown = BatValues(
        q[QUADROTOR_POSITION], q[QUADROTOR_VELOCITY],
        np.array([q.phi, q.theta, q.psi]), angular_velocity(q[:]),
        np.concatenate(flown_ball), float(impact.restitution))
    return aim_budget(planned, flown, target=scenario.batting.target,
                      ball=world_ball, racket_offset=scenario.racket.offset)
