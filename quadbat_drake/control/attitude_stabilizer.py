"""The on-board PD stabiliser of the attitude subspace w = [phi, theta]."""

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    DiscreteStateIndex,
    LeafSystem,
)

from quadbat_drake.angles import wrap_angle
from quadbat_drake.scenario import GRAVITY, ControllerParams, QuadrotorParams


class PdAttitudeStabilizer(LeafSystem):
    """Eq. 21 on [phi, theta] plus a yaw hold, sampled on board.

    .. pydrake_system::

        name: PdAttitudeStabilizer
        input_ports:
        - command
        - quadrotor_state
        output_ports:
        - control

    Every 1/stabilizer_rate s it reads ``command`` = [U1 (N), phi_d,
    theta_d (rad)] and the on-board attitude and rates from
    ``quadrotor_state`` (12), and holds ``control`` = [U1, U2, U3, U4]
    (N, N m) until the next sample:
    U2 = Ixx kd (kp (phi_d - phi) - phi_dot) (Eq. 11, 20, 21), likewise U3
    with Iyy and theta, and U4 = Izz kd_yaw (kp_yaw (0 - psi) - psi_dot)
    with psi wrapped to [-pi, pi). The collective thrust passes through
    (Eq. 22). The output starts at hover thrust.
    """

    def __init__(self, quadrotor: QuadrotorParams,
                 controller: ControllerParams):
        super().__init__()
        self._inertia = np.asarray(quadrotor.inertia, dtype=float)
        self._kp = np.array([controller.attitude_kp, controller.attitude_kp,
                             controller.yaw_kp])
        self._kd = np.array([controller.attitude_kd, controller.attitude_kd,
                             controller.yaw_kd])
        self.command_port = self.DeclareVectorInputPort("command", 3)
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", 12)
        index = self.DeclareDiscreteState(
            BasicVector([quadrotor.mass * GRAVITY, 0.0, 0.0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / controller.stabilizer_rate, 0.0, self._update)
        self.control_port = self.DeclareStateOutputPort(
            "control", DiscreteStateIndex(index))

    def compute_control(self, command, quadrotor_state):
        """[U1, U2, U3, U4] (N, N m) for `command` = [U1, phi_d, theta_d]."""
        q = np.asarray(quadrotor_state)
        error = np.array([command[1] - q[3], command[2] - q[4],
                          -wrap_angle(q[5])])
        rate_command = self._kp * error
        torque = self._inertia * self._kd * (rate_command - q[9:12])
        return np.array([command[0], *torque])

    def _update(self, context, discrete_state):
        discrete_state.set_value(self.compute_control(
            self.command_port.Eval(context),
            self.quadrotor_state_port.Eval(context)))
