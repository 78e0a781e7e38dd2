"""The quadrotor of Section 2.1: Eq. 1 mixing, Eq. 2 dynamics, motor lag."""

import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from quadbat_drake.plants.rotors import RotorModel
from quadbat_drake.quadrotor_model import translational_acceleration
from quadbat_drake.scenario import QuadrotorParams
from quadbat_drake.signals import (
    QUADROTOR_POSITION,
    QUADROTOR_RATES,
    QuadrotorState,
    size,
)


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
        four rotor thrusts in [0, max_rotor_thrust] N (``quadrotor.mixer``:
        torque priority or per-rotor clipping), then
        passed through a first-order motor lag (time constant up when the
        thrust rises, down when it falls). With both time constants zero
        the lag is off and the rotor thrusts are not state. Each rotor
        gives its lagged thrust times ``rotor_thrust_gains`` (and the
        reaction torque of that thrust); ``rotor_thrusts`` are these actual
        thrusts (N). ``disturbance_force`` (N, inertial frame) adds to the
        thrust and gravity. ``center_of_mass_offset`` has no place in
        Eq. 2 and is ignored (RigidBodyQuadrotor models it).

        Continuous state: the QuadrotorState layout (signals.py: [x, y, z,
        phi, theta, psi] (m, rad; inertial frame, Z-Y-X Euler angles), their
        rates), then the four lagged rotor thrusts (N, before the gains)
        when the lag is on. ``state`` is the first 12 of these.
        """

        def _construct(self, params=None, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params = params if params is not None else QuadrotorParams()
            p = self.params
            self._mass = p.mass
            self._inertia = tuple(p.inertia)
            self._disturbance = (
                tuple(f / p.mass for f in p.disturbance_force)
                if any(p.disturbance_force) else None)  # m/s^2
            # math is several times faster than numpy on Python floats.
            self._trig = math if T is float else np
            self.rotors = RotorModel(p, memoize=T is float)
            self._has_lag = self.rotors.has_lag
            num_states = 16 if self._has_lag else 12
            initial = np.zeros(num_states)
            initial[QUADROTOR_POSITION] = p.initial_position
            if self._has_lag:
                initial[12:] = self.rotors.hover_thrusts
            self.DeclareContinuousState(BasicVector_[T](initial), 6, 6,
                                        num_states - 12)
            self.control_port = self.DeclareVectorInputPort("control", 4)
            self.state_port = self.DeclareVectorOutputPort(
                "state", size(QuadrotorState), self._calc_state,
                prerequisites_of_calc={self.all_state_ticket()})
            self.rotor_thrusts_port = self.DeclareVectorOutputPort(
                "rotor_thrusts", 4, self._calc_rotor_thrusts,
                prerequisites_of_calc={
                    self.all_state_ticket() if self._has_lag
                    else self.control_port.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def set_initial_state(self, context, state) -> None:
            """Sets the QuadrotorState `state` in this plant's `context`;
            the rotor thrusts keep theirs."""
            x = context.get_mutable_continuous_state_vector()
            x.SetFromVector(np.concatenate(
                [np.asarray(state)[:12], x.CopyToVector()[12:]]))

        def commanded_rotor_thrusts(self, control):
            """The mixer: rotor thrusts (N) for `control` (Eq. 1)."""
            return self.rotors.commanded_thrusts(control)

        def _lagged_thrusts(self, context, x):
            if self._has_lag:
                return x[12:]
            return self.rotors.commanded_thrusts(
                self.control_port.Eval(context))

        def _calc_state(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(x[:12])

        def _calc_rotor_thrusts(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(list(self.rotors.actual_thrusts(
                self._lagged_thrusts(context, x))))

        def DoCalcTimeDerivatives(self, context, derivatives):
            p = self.params
            # A list: Python float arithmetic beats numpy scalars here.
            x = context.get_continuous_state_vector().CopyToVector().tolist()
            lagged = self._lagged_thrusts(context, x)
            F1, F2, F3, F4 = thrusts = self.rotors.actual_thrusts(lagged)
            L, k = p.arm_length, p.yaw_moment_coefficient
            U1 = F1 + F2 + F3 + F4
            U2, U3 = (F4 - F2) * L, (F3 - F1) * L
            U4 = (F1 - F2 + F3 - F4) * k
            phi, theta, psi = x[3], x[4], x[5]
            phi_dot, theta_dot, psi_dot = x[9], x[10], x[11]
            Ixx, Iyy, Izz = self._inertia
            if p.gyroscopic:
                gyro = p.rotor_inertia * self.rotors.signed_speed(
                    thrusts, self._trig.sqrt)
            else:
                gyro = 0.0
            phi_ddot = (U2 + theta_dot * psi_dot * (Iyy - Izz)
                        - gyro * theta_dot) / Ixx
            # The rotor torque -omega x (J_R Omega_R z_B) does no work, so
            # its pitch part has the opposite sign of its roll part; Eq. 2
            # as printed has "-" in both.
            theta_ddot = (U3 + phi_dot * psi_dot * (Izz - Ixx)
                          + gyro * phi_dot) / Iyy
            psi_ddot = (U4 + phi_dot * theta_dot * (Ixx - Iyy)) / Izz
            acceleration = translational_acceleration(
                U1, phi, theta, psi, self._mass, self._trig)
            if self._disturbance is not None:
                acceleration = [a + d for a, d in zip(acceleration,
                                                      self._disturbance)]
            xdot = [*x[QUADROTOR_RATES], *acceleration,
                    phi_ddot, theta_ddot, psi_ddot]
            if self._has_lag:
                xdot += self.rotors.lag_rates(
                    self.rotors.commanded_thrusts(
                        self.control_port.Eval(context)), lagged)
            derivatives.get_mutable_vector().SetFromVector(xdot)

    return Impl


QuadrotorPlant = QuadrotorPlant_[None]
