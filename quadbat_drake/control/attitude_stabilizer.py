"""The on-board PD stabiliser of the attitude subspace w = [phi, theta]."""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    DiscreteStateIndex,
    LeafSystem,
)

from quadbat_drake.angles import wrap_angle
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import QuadrotorParams
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    COMMAND_DERIVATIVES,
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    Command,
    QuadrotorState,
    size,
)


@dataclass(frozen=True)
class AttitudeGains:
    """The PD law's gains over [phi, theta, psi] (1/s: Eq. 21's kp, kd)
    and its integral's (1/s, on all three)."""
    kp: tuple[float, float, float]
    kd: tuple[float, float, float]
    ki: float = 0.0


def command_at_yaw(command, psi: float) -> np.ndarray:
    """`command` (Command layout), whose roll and pitch are the ground
    station's at yaw zero, re-expressed at the vehicle's yaw `psi` (rad):
    the attitude that points the thrust the same way (Z-Y-X Euler angles),
    its rates and accelerations turned by -psi. At psi = 0 it is
    `command`; off it, the tilt the LQR asks for still pushes the way it
    means (a yaw the rotors cannot hold while saturated would otherwise
    turn the position loop's pushes with it)."""
    return np.array(_turned(np.asarray(command, dtype=float).tolist(),
                            psi))


def _turned(command: list, psi: float) -> list:
    """command_at_yaw in plain floats (lists in and out): the stabiliser
    calls it at 500 Hz, the Smith predictor at each of its model steps."""
    if psi == 0.0:
        return command
    U1, phi, theta, phi_dot, theta_dot, phi_ddot, theta_ddot = command
    cos, sin = math.cos(psi), math.sin(psi)
    # the thrust direction at yaw zero, turned by -psi about z
    bx = math.cos(phi) * math.sin(theta)
    by = -math.sin(phi)
    bz = math.cos(phi) * math.cos(theta)
    bx, by = cos * bx + sin * by, -sin * bx + cos * by
    # [phi, theta] rates and accelerations: a tilt vector [theta, -phi]
    # turned by -psi
    return [U1, math.atan2(-by, math.hypot(bx, bz)), math.atan2(bx, bz),
            cos * phi_dot + sin * theta_dot, cos * theta_dot - sin * phi_dot,
            cos * phi_ddot + sin * theta_ddot,
            cos * theta_ddot - sin * phi_ddot]


def attitude_error(command, quadrotor_state):
    """(error, turned, rates): the attitude error [phi_d - phi, theta_d -
    theta, -psi] (rad), psi wrapped to [-pi, pi), with w_d the command at
    the vehicle's yaw (command_at_yaw); that command (a list, Command
    layout); the Euler rates of `quadrotor_state` (rad/s). Plain floats:
    the stabiliser and each of the Smith predictor's model steps call
    it, with lists (other sequences are converted)."""
    x = _floats(quadrotor_state)
    phi, theta, psi = x[QUADROTOR_ATTITUDE]
    psi = wrap_angle(psi)
    turned = _turned(_floats(command), psi)
    phi_d, theta_d = turned[COMMAND_ATTITUDE]
    return ((phi_d - phi, theta_d - theta, -psi), turned,
            x[QUADROTOR_EULER_RATES])


def _floats(values) -> list:
    """`values` as a list of floats (a list is taken as it is)."""
    return values if isinstance(values, list) else np.asarray(
        values, dtype=float).tolist()


def angular_acceleration_command(command, quadrotor_state, kp, kd,
                                 error=None) -> list[float]:
    """The Euler-angle accelerations (rad/s^2) the stabiliser asks for:
    kd (kp (w_d - w) + w_dot_d - w_dot) + w_ddot_d on [phi, theta] (Eq. 21
    with the reference's rates and accelerations fed forward; without
    them Eq. 21 itself), w_d the command at the vehicle's yaw
    (command_at_yaw), and kd (kp (0 - psi) - psi_dot) on yaw, psi
    wrapped to [-pi, pi). `error`: attitude_error's, if the caller has
    it."""
    error, turned, rates = error or attitude_error(command, quadrotor_state)
    phi_dot, theta_dot, phi_ddot, theta_ddot = turned[COMMAND_DERIVATIVES]
    # [phi, theta]'s feed-forward rates, then accelerations; none on yaw
    rate_ff = (phi_dot, theta_dot, 0.0)
    acceleration_ff = (phi_ddot, theta_ddot, 0.0)
    return [d * (p * e + f - r) + a for p, d, e, f, r, a in zip(
        kp, kd, error, rate_ff, rates, acceleration_ff)]


# rad/s: while the reference turns the attitude faster than this (the
# command's feed-forward rates), the integral holds: a tracking lag is no
# bias.
TURN_RATE = 0.05
# rad s: the integral's bound, per axis (at the default gains a torque of
# about 0.1 N m about roll or pitch, 0.2 N m about yaw)
MAX_INTEGRAL = 0.05


class PdAttitudeStabilizer(LeafSystem):
    """Eq. 21 on [phi, theta] plus a yaw hold, sampled on board, with an
    integral of the attitude error against torque biases.

    .. pydrake_system::

        name: PdAttitudeStabilizer
        input_ports:
        - command
        - quadrotor_state
        output_ports:
        - control

    `gains` (AttitudeGains) are kp, kd over [phi, theta, psi] and ki.
    Every 1/`rate` s it reads ``command`` (the Command layout,
    signals.py: [U1 (N), phi_d, theta_d (rad)] and the reference's rates
    and accelerations of phi and theta) and the on-board attitude and
    rates from ``quadrotor_state`` (QuadrotorState), and holds
    ``control`` = [U1, U2, U3, U4] (N, N m) until the next sample: [U2,
    U3, U4] = diag(Ixx, Iyy, Izz) (angular_acceleration_command (Eq. 11,
    20, 21) + kd kp ki s), s the integral of the attitude error [phi_d -
    phi, theta_d - theta, -psi] (rad s, a second discrete state group).
    A torque the model does not know (a centre of mass off the rotors'
    centre, rotors of unequal thrust) would otherwise leave a steady
    attitude error of torque / (I kd kp); the integral (gains.ki, 1/s;
    0: Eq. 21 alone) removes it. It holds while the
    reference turns (a feed-forward rate above TURN_RATE) and stays within
    MAX_INTEGRAL. The collective thrust passes through (Eq. 22). The
    output starts at hover thrust.
    """

    def __init__(self, quadrotor: QuadrotorParams, gains: AttitudeGains, *,
                 rate: float):
        super().__init__()
        self._inertia = tuple(map(float, quadrotor.inertia))
        self._kp, self._kd = gains.kp, gains.kd
        self._ki = gains.ki
        self._period = 1.0 / rate
        self.command_port = self.DeclareVectorInputPort("command",
                                                        size(Command))
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", size(QuadrotorState))
        index = self.DeclareDiscreteState(
            BasicVector([hover_thrust(quadrotor), 0.0, 0.0, 0.0]))
        self._integral_index = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0,
                                                self._update)
        self.control_port = self.DeclareStateOutputPort(
            "control", DiscreteStateIndex(index))

    def compute_control(self, command, quadrotor_state,
                        integral=(0.0, 0.0, 0.0), error=None):
        """[U1, U2, U3, U4] (N, N m) for `command` (Command layout) and
        the attitude error's `integral` (rad s). `error`: attitude_error's,
        if the caller has it."""
        acceleration = angular_acceleration_command(
            command, quadrotor_state, self._kp, self._kd, error)
        return np.array([float(command[0]), *(
            inertia * (a + kd * kp * self._ki * s) for inertia, a, kd, kp, s
            in zip(self._inertia, acceleration, self._kd, self._kp,
                   np.asarray(integral, dtype=float).tolist()))])

    def integrate(self, integral, command, quadrotor_state,
                  error=None) -> np.ndarray:
        """The integral (rad s) one sample on: the attitude error added
        unless the reference turns, clipped to MAX_INTEGRAL. `error`:
        attitude_error's, if the caller has it."""
        phi_rate, theta_rate = np.asarray(
            command, dtype=float)[COMMAND_DERIVATIVES][:2].tolist()
        if self._ki == 0 or max(abs(phi_rate), abs(theta_rate)) > TURN_RATE:
            return np.asarray(integral)
        error = (error or attitude_error(command, quadrotor_state))[0]
        return np.array([
            min(max(s + self._period * e, -MAX_INTEGRAL), MAX_INTEGRAL)
            for s, e in zip(np.asarray(integral, dtype=float).tolist(),
                            error)])

    def _update(self, context, discrete_state):
        command = self.command_port.Eval(context).tolist()
        state = self.quadrotor_state_port.Eval(context)
        error = attitude_error(command, state)
        integral = self.integrate(
            context.get_discrete_state(self._integral_index).value(),
            command, state, error)
        discrete_state.set_value(0, self.compute_control(
            command, state, integral, error))
        discrete_state.set_value(self._integral_index, integral)
