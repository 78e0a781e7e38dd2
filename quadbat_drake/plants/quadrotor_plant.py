"""The quadrotor of Section 2.1: Eq. 1 mixing, Eq. 2 dynamics, motor lag."""

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_, BasicVector_
from pydrake.systems.scalar_conversion import TemplateSystem

from quadbat_drake.scenario import GRAVITY, QuadrotorParams

# Rotor i sits on body axis: 1 at +X, 2 at -Y, 3 at -X, 4 at +Y (Eq. 1).
# Rotors 1 and 3 (X axis) spin counter-clockwise, 2 and 4 clockwise.
_ROTOR_SPIN = np.array([1.0, -1.0, 1.0, -1.0])


def mixer_matrix(params: QuadrotorParams) -> np.ndarray:
    """M with [U1, U2, U3, U4] = M @ [F1, F2, F3, F4] (Eq. 1), using
    M_i = yaw_moment_coefficient * F_i for the rotor drag torques."""
    L = params.arm_length
    k = params.yaw_moment_coefficient
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        [0.0, -L, 0.0, L],
        [-L, 0.0, L, 0.0],
        [k, -k, k, -k],
    ])


def body_z_axis(phi, theta, psi):
    """Body z axis in the inertial frame for Z-Y-X Euler angles (the thrust
    direction of Eq. 2)."""
    return np.array([
        np.cos(phi) * np.sin(theta) * np.cos(psi) + np.sin(phi) * np.sin(psi),
        np.cos(phi) * np.sin(theta) * np.sin(psi) - np.sin(phi) * np.cos(psi),
        np.cos(phi) * np.cos(theta),
    ])


@TemplateSystem.define("QuadrotorPlant_", T_list=[float, AutoDiffXd])
def QuadrotorPlant_(T):

    class Impl(LeafSystem_[T]):
        """Eq. 2 quadrotor with saturated, lagged rotor thrusts.

        .. pydrake_system::

            name: QuadrotorPlant
            input_ports:
            - control
            output_ports:
            - state
            - rotor_thrusts

        ``control`` is [U1 (N), U2, U3, U4 (N m)] of Eq. 1. It is mixed to
        four rotor thrusts, each saturated to [0, max_rotor_thrust] N, then
        passed through a first-order motor lag (time constant up when the
        thrust rises, down when it falls). With both time constants zero
        the lag is off and the rotor thrusts are not state.

        Continuous state: [x, y, z, phi, theta, psi] (m, rad; inertial
        frame, Z-Y-X Euler angles), their rates, then the four rotor thrusts
        (N) when the lag is on. ``state`` is the first 12 of these.
        """

        def _construct(self, params=None, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params = params if params is not None else QuadrotorParams()
            p = self.params
            self._mass = p.mass
            self._inertia = np.asarray(p.inertia, dtype=float)
            self._unmix = np.linalg.inv(mixer_matrix(p))
            self._has_lag = p.motor_time_constant_up > 0
            num_states = 16 if self._has_lag else 12
            self._hover = p.mass * GRAVITY / 4
            initial = np.zeros(num_states)
            initial[:3] = p.initial_position
            if self._has_lag:
                initial[12:] = self._hover
            self.DeclareContinuousState(BasicVector_[T](initial), 6, 6,
                                        num_states - 12)
            self.control_port = self.DeclareVectorInputPort("control", 4)
            self.state_port = self.DeclareVectorOutputPort(
                "state", 12, self._calc_state,
                prerequisites_of_calc={self.all_state_ticket()})
            self.rotor_thrusts_port = self.DeclareVectorOutputPort(
                "rotor_thrusts", 4, self._calc_rotor_thrusts,
                prerequisites_of_calc={
                    self.all_state_ticket() if self._has_lag
                    else self.control_port.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def commanded_rotor_thrusts(self, control):
            """Inverse of Eq. 1, each thrust saturated to [0, max] N."""
            thrusts = self._unmix @ control
            top = self.params.max_rotor_thrust
            return np.array([
                _clamp(f, 0.0, top) for f in thrusts])

        def _rotor_thrusts(self, context):
            if self._has_lag:
                x = context.get_continuous_state_vector().CopyToVector()
                return x[12:]
            control = self.control_port.Eval(context)
            return self.commanded_rotor_thrusts(control)

        def _calc_state(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(x[:12])

        def _calc_rotor_thrusts(self, context, output):
            output.SetFromVector(self._rotor_thrusts(context))

        def DoCalcTimeDerivatives(self, context, derivatives):
            p = self.params
            x = context.get_continuous_state_vector().CopyToVector()
            thrusts = self._rotor_thrusts(context)
            U = mixer_matrix(p) @ thrusts
            phi, theta, psi = x[3], x[4], x[5]
            phi_dot, theta_dot, psi_dot = x[9], x[10], x[11]
            Ixx, Iyy, Izz = self._inertia
            if p.gyroscopic:
                omega_r = sum(
                    s * _rotor_speed(f, p.thrust_coefficient)
                    for s, f in zip(_ROTOR_SPIN, thrusts))
                gyro = p.rotor_inertia * omega_r
            else:
                gyro = 0.0
            accel = U[0] / self._mass * body_z_axis(phi, theta, psi)
            accel[2] = accel[2] - GRAVITY
            phi_ddot = (U[1] + theta_dot * psi_dot * (Iyy - Izz)
                        - gyro * theta_dot) / Ixx
            theta_ddot = (U[2] + phi_dot * psi_dot * (Izz - Ixx)
                          - gyro * phi_dot) / Iyy
            psi_ddot = (U[3] + phi_dot * theta_dot * (Ixx - Iyy)) / Izz
            xdot = [*x[6:12], *accel, phi_ddot, theta_ddot, psi_ddot]
            if self._has_lag:
                command = self.commanded_rotor_thrusts(
                    self.control_port.Eval(context))
                for f_cmd, f in zip(command, thrusts):
                    tau = (p.motor_time_constant_up if f_cmd > f
                           else p.motor_time_constant_down)
                    xdot.append((f_cmd - f) / tau)
            derivatives.get_mutable_vector().SetFromVector(np.array(xdot))

    return Impl


def _clamp(value, low, high):
    """min(max(value, low), high), keeping AutoDiff derivatives inside."""
    if value < low:
        return 0.0 * value + low
    if value > high:
        return 0.0 * value + high
    return value


def _rotor_speed(thrust, thrust_coefficient):
    """Rotor speed (rad/s) from thrust F = k Omega^2; zero at zero thrust."""
    if thrust <= 0:
        return 0.0 * thrust
    return np.sqrt(thrust / thrust_coefficient)


QuadrotorPlant = QuadrotorPlant_[None]
