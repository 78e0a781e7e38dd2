"""Geometric tracking on SE(3) (Lee, Leok and McClamroch 2010, "Geometric
tracking control of a quadrotor UAV on SE(3)"), split as the test bed
splits a controller: the position loop on the ground station, at the
link rate, and the attitude loop on board, at the stabiliser's rate.
Z-Y-X Euler angles as everywhere (signals.py); yaw is held at zero."""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    DiscreteStateIndex,
    LeafSystem,
)

from quadbat_drake.angles import wrap_angle
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.quadrotor_model import (
    angular_velocity,
    body_rotation,
    hover_thrust,
)
from quadbat_drake.scenario import QuadrotorParams
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    Command,
    Disturbance,
    QuadrotorState,
    ReferenceState,
    size,
)


def thrust_vector(U1: float, phi: float, theta: float) -> np.ndarray:
    """The thrust (N, inertial frame) U1 along body z at yaw zero."""
    return U1 * np.array([math.cos(phi) * math.sin(theta), -math.sin(phi),
                          math.cos(phi) * math.cos(theta)])


def attitude_of(direction) -> tuple[float, float]:
    """(phi, theta) (rad) at yaw zero whose body z axis is along
    `direction` (inertial, any length)."""
    x, y, z = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    return math.asin(max(-1.0, min(1.0, -y))), math.atan2(x, z)


class GeometricPositionController(LeafSystem):
    """Lee et al.'s position loop: the thrust vector and the attitude
    set-point that track the reference, sampled at the link rate.

    .. pydrake_system::

        name: GeometricPositionController
        input_ports:
        - quadrotor_state
        - reference
        - feedforward
        - trajectory
        - time_to_go
        - disturbance (optional)
        output_ports:
        - command

    Every 1/rate s it forms the position and velocity errors e_x, e_v of
    ``quadrotor_state`` (QuadrotorState: the Smith predictor's, the state
    a command sent now meets) from ``reference`` (ReferenceState, at the
    same time) and the desired thrust vector F = -m (k_x e_x + k_v e_v) +
    f_ff b3_ff, with f_ff b3_ff the thrust vector of ``feedforward``
    (Command: the reference's thrust and attitude by flatness, with the
    disturbance the ``trajectory`` was planned for). Against the rest of
    ``disturbance`` (the Smith predictor's Disturbance) it subtracts m
    times its unplanned horizontal acceleration and divides the thrust by
    one plus its thrust error. Within `terminal_window` s of the bat
    (``time_to_go``, s, from the state's time; -1 when no bat is
    planned) and until the bat is over, the feedback keeps only its
    part along b3_ff: the racket's attitude is the reference's, and a
    position error moves the contact point on the racket instead of
    tilting it (a tilt turns the batted ball over its whole flight). It
    holds ``command`` = [F . b3 (N), b3 the vehicle's body z at yaw
    zero; the attitude at yaw zero that points body z along F; the
    feedforward's attitude rates and accelerations]: Lee's f = F . R e3
    and b3_d = F / |F|. The thrust is kept in `thrust_band` (N, lowest
    and highest) and each angle within +-`max_tilt` (rad); the output
    starts at hover. `position_gain` is k_x / m (1/s^2), `velocity_gain`
    k_v / m (1/s).
    """

    def __init__(self, quadrotor: QuadrotorParams, *, position_gain: float,
                 velocity_gain: float, terminal_window: float,
                 thrust_band: tuple[float, float], max_tilt: float,
                 rate: float):
        super().__init__()
        self._mass = quadrotor.mass
        self._kx, self._kv = position_gain, velocity_gain
        self._window = terminal_window
        self._band = thrust_band
        self._max_tilt = max_tilt
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", size(QuadrotorState))
        self.reference_port = self.DeclareVectorInputPort(
            "reference", size(ReferenceState))
        self.feedforward_port = self.DeclareVectorInputPort(
            "feedforward", size(Command))
        self.trajectory_port = self.DeclareAbstractInputPort(
            "trajectory", AbstractValue.Make(hover_reference(
                quadrotor.initial_position, 0.0, quadrotor.mass)))
        self.time_to_go_port = self.DeclareVectorInputPort("time_to_go", 1)
        self.disturbance_port = self.DeclareVectorInputPort(
            "disturbance", size(Disturbance))
        hover = np.zeros(size(Command))
        hover[0] = hover_thrust(quadrotor)
        index = self.DeclareDiscreteState(BasicVector(hover))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("command", DiscreteStateIndex(index))

    def compute_command(self, quadrotor_state, reference, feedforward,
                        planned=(0.0, 0.0, 0.0), disturbance=None,
                        time_to_go: float = -1.0) -> np.ndarray:
        """The command (Command layout) for the inputs; `planned` is the
        trajectory's disturbance (m/s^2), `time_to_go` (s) the time to
        the bat (-1: none planned; the batting planner's)."""
        x = QuadrotorState(np.asarray(quadrotor_state, dtype=float))
        r = ReferenceState(np.asarray(reference, dtype=float))
        ff = Command(np.array(feedforward, dtype=float))
        e_x = np.array([x.x - r.x, x.y - r.y, x.z - r.z])
        e_v = np.array([x.x_dot - r.x_dot, x.y_dot - r.y_dot,
                        x.z_dot - r.z_dot])
        feedback = -self._mass * (self._kx * e_x + self._kv * e_v)
        along = thrust_vector(1.0, ff.phi, ff.theta)
        if -1.0 < time_to_go <= self._window:  # -1: no bat planned
            feedback = (feedback @ along) * along
        F = feedback + ff.U1 * along
        scale = 1.0
        if disturbance is not None:
            d = Disturbance(np.asarray(disturbance, dtype=float))
            F -= self._mass * np.array([d.ax - planned[0],
                                        d.ay - planned[1], 0.0])
            scale = 1.0 + d.thrust_error
        command = Command(ff[:].copy())
        if F[2] <= 0.0:  # no thrust vector to follow: hold level
            F = np.array([0.0, 0.0, self._band[0]])
        command[COMMAND_ATTITUDE] = np.clip(attitude_of(F), -self._max_tilt,
                                            self._max_tilt)
        b3 = thrust_vector(1.0, x.phi, x.theta)
        command.U1 = np.clip(max(F @ b3, 0.0) / scale, *self._band)
        return command[:]

    def _update(self, context, discrete_state):
        trajectory = self.trajectory_port.Eval(context)
        command = self.compute_command(
            self.quadrotor_state_port.Eval(context),
            self.reference_port.Eval(context),
            self.feedforward_port.Eval(context), trajectory.disturbance,
            self.disturbance_port.Eval(context)
            if self.disturbance_port.HasValue(context) else None,
            self.time_to_go_port.Eval(context)[0])
        if np.all(np.isfinite(command)):
            discrete_state.set_value(command)


def _hat(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]],
                     [-w[1], w[0], 0.0]])


def _vee(M) -> np.ndarray:
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


class GeometricAttitudeController(LeafSystem):
    """Lee et al.'s attitude loop on SO(3), on board.

    .. pydrake_system::

        name: GeometricAttitudeController
        input_ports:
        - command
        - quadrotor_state
        output_ports:
        - control

    Every 1/stabilizer_rate s it reads ``command`` (Command: the thrust,
    the attitude set-point R_d at yaw zero and its Euler-angle rates and
    accelerations) and the on-board attitude R and body rates Omega from
    ``quadrotor_state`` (QuadrotorState), and holds ``control`` = [U1,
    M] (N, N m, body frame) with M = -k_R e_R - k_Omega e_Omega + Omega x
    J Omega - J (hat(Omega) R^T R_d Omega_d - R^T R_d Omega_d_dot), e_R =
    vee(R_d^T R - R^T R_d) / 2 and e_Omega = Omega - R^T R_d Omega_d
    (Lee et al., Eq. 11-12 and 16); Omega_d and its derivative are the
    command's Euler-angle rates and accelerations at R_d (the latter
    without the rates' product terms). k_R = J attitude_gain, k_Omega =
    J rate_gain (J = diag(inertia)). The output starts at hover.
    """

    def __init__(self, quadrotor: QuadrotorParams, *, attitude_gain: float,
                 rate_gain: float, rate: float):
        super().__init__()
        self._J = np.diag(quadrotor.inertia)
        self._kR = self._J @ np.full(3, attitude_gain)
        self._kW = self._J @ np.full(3, rate_gain)
        self.command_port = self.DeclareVectorInputPort("command",
                                                        size(Command))
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", size(QuadrotorState))
        index = self.DeclareDiscreteState(
            BasicVector([hover_thrust(quadrotor), 0.0, 0.0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("control", DiscreteStateIndex(index))

    def compute_control(self, command, quadrotor_state) -> np.ndarray:
        """[U1, M] (N, N m) for `command` and `quadrotor_state`."""
        c = Command(np.asarray(command, dtype=float))
        x = np.asarray(quadrotor_state, dtype=float)
        state = QuadrotorState(x)
        R = body_rotation(state.phi, state.theta, wrap_angle(state.psi))
        W = R.T @ angular_velocity(x)  # body rates
        Rd = body_rotation(c.phi, c.theta)
        desired = np.zeros(size(QuadrotorState))
        view = QuadrotorState(desired)
        view.phi, view.theta = c.phi, c.theta
        view.phi_dot, view.theta_dot = c.phi_dot, c.theta_dot
        Wd = Rd.T @ angular_velocity(desired)
        view.phi_dot, view.theta_dot = c.phi_ddot, c.theta_ddot
        Wd_dot = Rd.T @ angular_velocity(desired)
        e_R = 0.5 * _vee(Rd.T @ R - R.T @ Rd)
        relative = R.T @ Rd
        e_W = W - relative @ Wd
        M = (-self._kR * e_R - self._kW * e_W + np.cross(W, self._J @ W)
             - self._J @ (_hat(W) @ relative @ Wd - relative @ Wd_dot))
        return np.array([c.U1, *M])

    def _update(self, context, discrete_state):
        discrete_state.set_value(self.compute_control(
            self.command_port.Eval(context),
            self.quadrotor_state_port.Eval(context)))
