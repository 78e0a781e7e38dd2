"""Shared by the tests of the SmithPredictor (test_smith_predictor*.py):
the default scenario's gains, mass, link rate and delay, the observer's
time constants, a predictor, command sequences, the stabilised Eq. 2
model and a plant that is the nominal model behind the link delay."""

import math

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from quadbat_drake.control.smith_predictor import SUBSTEPS, SmithPredictor
from quadbat_drake.scenario import GRAVITY, Scenario
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    QUADROTOR_RATES,
    Command,
    size,
)


SCENARIO = Scenario()
CONTROLLER = SCENARIO.controller
GAINS = CONTROLLER.attitude_gains()
MASS = SCENARIO.quadrotor.mass
RATE = SCENARIO.link.rate  # Hz, 50
PERIOD = 1.0 / RATE  # s, 20 ms
DELAY = SCENARIO.link.delay  # s, 30 ms: 1.5 periods, 6 RK4 sub-steps
TAU = SCENARIO.smith.filter_time_constant  # s, 40 ms
H = PERIOD / SUBSTEPS  # s, the predictor's RK4 step
# A command (the Command layout) at hover: all but U1 are 0.
HOVER = np.array([MASS * GRAVITY, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
X0 = np.r_[0.1, -0.2, 0.4, np.zeros(9)]  # hovering at rest
TICKS = 50  # 1 s of link ticks
# s, the shipped disturbance observer's time constants: x, y, along thrust
OBSERVER = tuple(SCENARIO.smith.disturbance_time_constant)


def _predictor(*, delay=DELAY, tau=TAU, mass=MASS, disturbance=None):
    """The predictor; `disturbance`: its disturbance_time_constant (unset:
    the constructor's default)."""
    extra = ({} if disturbance is None
             else {"disturbance_time_constant": disturbance})
    return SmithPredictor(GAINS, mass=mass, delay=delay,
                          filter_time_constant=tau, rate=RATE,
                          initial_state=X0, **extra)


def _initial(predictor):
    return predictor.CreateDefaultContext().get_abstract_state(
        0).get_value()


# Half-widths of the random commands: thrust, set-point, the fed-forward
# rates and accelerations (of the size a batting reference asks for).
SPREAD = np.array([1.0, 0.15, 0.15, 0.5, 0.5, 5.0, 5.0])


def _commands(seed=0, count=TICKS + 4):
    """Random commands around hover, set-point and feed-forward alike,
    one per link tick."""
    rng = np.random.default_rng(seed)
    return HOVER + rng.uniform(-SPREAD, SPREAD, (count, size(Command)))


def _eq2_stabilised(x, command, *, mass=MASS, extra_z=0.0):
    """The stabilised quadrotor written out independently: the cascaded
    PD of Eq. 21 on the Euler angles (yaw towards 0) with the command's
    rate and acceleration feed-forward on roll and pitch, kd (kp (w_d -
    w) + w_dot_d - w_dot) + w_ddot_d, the command taken at the vehicle's
    yaw, and Eq. 2's translation with the thrust along the body z axis of
    Drake's RollPitchYaw, plus a constant vertical acceleration
    `extra_z`. (The yaw here is never near pi, so no wrapping is
    needed.)"""
    c = Command(command)
    attitude = x[QUADROTOR_ATTITUDE]
    # The command's roll and pitch at the vehicle's yaw: the attitude
    # whose thrust axis is the command's at yaw zero; the rates turned as
    # the tilt vector [theta, -phi].
    psi = attitude[2]
    axis = (RotationMatrix.MakeZRotation(-psi) @ RollPitchYaw(
        c.phi, c.theta, 0.0).ToRotationMatrix()).matrix()[:, 2]
    target = np.array([np.arctan2(-axis[1], np.hypot(axis[0], axis[2])),
                       np.arctan2(axis[0], axis[2]), 0.0])
    turn = np.array([[np.cos(psi), np.sin(psi)],
                     [-np.sin(psi), np.cos(psi)]])

    def turned(phi, theta):
        tilt = turn @ [theta, -phi]
        return np.array([-tilt[1], tilt[0], 0.0])
    rates = turned(c.phi_dot, c.theta_dot)
    accelerations = turned(c.phi_ddot, c.theta_ddot)
    kp, kd = np.array(GAINS.kp), np.array(GAINS.kd)
    body_z = RollPitchYaw(attitude).ToRotationMatrix().matrix()[:, 2]
    accel = c.U1 / mass * body_z + [0.0, 0.0, extra_z - GRAVITY]
    return np.concatenate([
        x[QUADROTOR_RATES], accel,
        kd * (kp * (target - attitude) + rates - x[QUADROTOR_EULER_RATES])
        + accelerations])


def _plant_rk4(derivatives, commands, *, delay=DELAY, steps=None):
    """The true plant: `derivatives` driven by command j from t_j + delay
    to t_{j+1} + delay (hover before), integrated with the predictor's RK4
    step H from X0. Returns x at n H, n = 0..steps. Every switch lies on
    the H grid when delay is a multiple of H."""
    steps = steps or SUBSTEPS * (TICKS + 2)
    x, out = X0.copy(), [X0.copy()]
    for n in range(steps):
        j = math.floor((n * H - delay) / PERIOD + 1e-9)
        u = HOVER if j < 0 else commands[j]
        k1 = derivatives(x, u)
        k2 = derivatives(x + 0.5 * H * k1, u)
        k3 = derivatives(x + 0.5 * H * k2, u)
        k4 = derivatives(x + H * k3, u)
        x = x + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)
