"""The quadrotor of Section 2.1: Eq. 1 mixing, Eq. 2 dynamics, motor lag."""

import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from quadbat_drake.plants.rotors import RotorModel, RotorModels, rotor_world
from quadbat_drake.quadrotor_model import translational_acceleration
from quadbat_drake.scenario import QuadrotorParams
from quadbat_drake.signals import (
    QUADROTOR_POSITION,
    QUADROTOR_RATES,
    QuadrotorState,
    size,
)


def plant_world(params: QuadrotorParams) -> list[float]:
    """QuadrotorPlant's numeric parameter: the mass (kg), the principal
    moments of inertia (kg m^2), the wind (N, inertial frame) and the
    rotor_world of `params`."""
    return [params.mass, *params.inertia, *params.disturbance_force,
            *rotor_world(params)]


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

        Numeric parameter: the values a world draws (plant_world: mass,
        inertia, wind, rotor_world), set by set_world, so one diagram
        flies any world; the lag stays on or off as built.

        Continuous state: the QuadrotorState layout (signals.py: [x, y, z,
        phi, theta, psi] (m, rad; inertial frame, Z-Y-X Euler angles), their
        rates), then the four lagged rotor thrusts (N, before the gains)
        when the lag is on. ``state`` is the first 12 of these.
        """

        def _construct(self, params=None, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.params = params if params is not None else QuadrotorParams()
            p = self.params
            # math is several times faster than numpy on Python floats.
            self._trig = math if T is float else np
            self._rotors = RotorModels(p, memoize=T is float)
            rotors = RotorModel(p)
            self._has_lag = rotors.has_lag
            self._world_index = self.DeclareNumericParameter(
                BasicVector_[T](plant_world(p)))
            num_states = 16 if self._has_lag else 12
            initial = np.zeros(num_states)
            initial[QUADROTOR_POSITION] = p.initial_position
            if self._has_lag:
                initial[12:] = rotors.hover_thrusts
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
                    else self.control_port.ticket(),
                    self.all_parameters_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def set_initial_state(self, context, state) -> None:
            """Sets the QuadrotorState `state` in this plant's `context`;
            the rotor thrusts keep theirs."""
            x = context.get_mutable_continuous_state_vector()
            x.SetFromVector(np.concatenate(
                [np.asarray(state)[:12], x.CopyToVector()[12:]]))

        def set_world(self, context, params: QuadrotorParams) -> None:
            """The drawn values of `params` in this plant's `context`, and
            the lagged rotor thrusts at its hover."""
            rotors = RotorModel(params)
            if rotors.has_lag != self._has_lag:
                raise ValueError(
                    "quadrotor.motor_time_constant_up: the motor lag cannot "
                    "be switched in a built diagram")
            context.get_mutable_numeric_parameter(self._world_index) \
                .SetFromVector(plant_world(params))
            if self._has_lag:
                x = context.get_mutable_continuous_state_vector()
                x.SetFromVector(np.concatenate(
                    [x.CopyToVector()[:12], rotors.hover_thrusts]))

        def _world(self, context):
            """(mass (kg), inertia (kg m^2), wind (N), RotorModel) of the
            world in `context`."""
            w = context.get_numeric_parameter(self._world_index) \
                .CopyToVector().tolist()
            key = (w[7:] if T is float
                   else [v.value() for v in w[7:]])
            return w[0], w[1:4], w[4:7], self._rotors(key)

        def _lagged_thrusts(self, context, x, rotors):
            if self._has_lag:
                return x[12:]
            return rotors.commanded_thrusts(self.control_port.Eval(context))

        def _calc_state(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(x[:12])

        def _calc_rotor_thrusts(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            rotors = self._world(context)[3]
            output.SetFromVector(list(rotors.actual_thrusts(
                self._lagged_thrusts(context, x, rotors))))

        def DoCalcTimeDerivatives(self, context, derivatives):
            p = self.params
            mass, inertia, wind, rotors = self._world(context)
            # A list: Python float arithmetic beats numpy scalars here.
            x = context.get_continuous_state_vector().CopyToVector().tolist()
            lagged = self._lagged_thrusts(context, x, rotors)
            F1, F2, F3, F4 = thrusts = rotors.actual_thrusts(lagged)
            L, k = p.arm_length, p.yaw_moment_coefficient
            U1 = F1 + F2 + F3 + F4
            U2, U3 = (F4 - F2) * L, (F3 - F1) * L
            U4 = (F1 - F2 + F3 - F4) * k
            phi, theta, psi = x[3], x[4], x[5]
            phi_dot, theta_dot, psi_dot = x[9], x[10], x[11]
            Ixx, Iyy, Izz = inertia
            if p.gyroscopic:
                gyro = p.rotor_inertia * rotors.signed_speed(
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
                U1, phi, theta, psi, mass, self._trig)
            if any(f != 0 for f in wind):
                acceleration = [a + f / mass
                                for a, f in zip(acceleration, wind)]
            xdot = [*x[QUADROTOR_RATES], *acceleration,
                    phi_ddot, theta_ddot, psi_ddot]
            if self._has_lag:
                xdot += rotors.lag_rates(
                    rotors.commanded_thrusts(
                        self.control_port.Eval(context)), lagged)
            derivatives.SetFromVector(xdot)

    return Impl


QuadrotorPlant = QuadrotorPlant_[None]
