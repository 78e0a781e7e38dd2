"""The four rotors between the control and the body (Section 2.1): Eq. 1
mixing with saturation, first-order motor lag, per-rotor thrust gains and
the rotor speeds of the gyroscopic term. Written once for both quadrotor
plants: `RotorModel` is the arithmetic (any scalar type), `Rotors` the
Drake system that the rigid-body quadrotor puts in front of its
propellers (the Eq. 2 plant keeps the rotor states in its own state)."""

import math

from pydrake.systems.framework import BasicVector, LeafSystem

from quadbat_drake.quadrotor_model import allocate_rotor_thrusts, hover_thrust
from quadbat_drake.scenario import QuadrotorParams


class RotorModel:
    """The rotors' arithmetic, holding no state: the caller keeps the
    lagged thrusts in its Context.

    Thrusts (N) come in three kinds: *commanded* (the mixer's output,
    saturated to [0, max_rotor_thrust]), *lagged* (what each motor has
    reached: the first-order lag, time constant up when the command is
    above it, down when below; the commanded thrusts themselves when both
    time constants are zero) and *actual* (lagged times the rotor's
    thrust gain, its thrust coefficient over the nominal one). Each rotor
    spins at the speed its motor was commanded, sqrt(lagged / k_F), so
    its reaction torque (yaw_moment_coefficient * actual) and its thrust
    both scale with its gain.

    `memoize` keeps the last allocation, a pure function of the control,
    for float controls: the control is held between the stabiliser's
    updates, so one allocation serves every stage of a step."""

    def __init__(self, params: QuadrotorParams, memoize: bool = True):
        self.params = params
        self.has_lag = params.motor_time_constant_up > 0
        self.hover_thrusts = [hover_thrust(params) / 4] * 4  # N, lagged
        self._gains = tuple(params.rotor_thrust_gains)
        self._unit_gains = all(g == 1.0 for g in self._gains)
        # N/(rad/s)^2: each rotor's actual thrust over its speed squared.
        self._thrust_coefficients = tuple(
            g * params.thrust_coefficient for g in self._gains)
        self._memoize = memoize
        self._last_control = self._last_thrusts = None

    def commanded_thrusts(self, control) -> list:
        """The mixer: rotor thrusts (N) for `control` (Eq. 1)."""
        if not self._memoize:
            return allocate_rotor_thrusts(control, self.params)
        control = tuple(control)
        if control != self._last_control:
            self._last_control = control
            self._last_thrusts = allocate_rotor_thrusts(control, self.params)
        return self._last_thrusts

    def lag_rates(self, commanded, lagged) -> list:
        """d/dt of the lagged thrusts (N/s)."""
        up = self.params.motor_time_constant_up
        down = self.params.motor_time_constant_down
        return [(c - f) / (up if c > f else down)
                for c, f in zip(commanded, lagged)]

    def actual_thrusts(self, lagged) -> list:
        """The thrusts the rotors give (N): lagged times the gains."""
        if self._unit_gains:
            return lagged
        return [g * f for g, f in zip(self._gains, lagged)]

    def signed_speed(self, actual, sqrt=math.sqrt):
        """Omega_R of Eq. 2 (rad/s): Omega_1 - Omega_2 + Omega_3 - Omega_4,
        each Omega_i = sqrt(actual_i / (gain_i k_F)) (zero for a rotor at
        zero thrust). `sqrt` is the one for the scalar type."""
        s = [sqrt(f / k) if f > 0 else 0.0 * f
             for f, k in zip(actual, self._thrust_coefficients)]
        return s[0] - s[1] + s[2] - s[3]


class Rotors(LeafSystem):
    """Mixer, saturation, motor lag and thrust gains of the four rotors.

    .. pydrake_system::

        name: Rotors
        input_ports:
        - control
        output_ports:
        - rotor_thrusts

    ``control`` is [U1 (N), U2, U3, U4 (N m)] of Eq. 1; ``rotor_thrusts``
    are the four actual thrusts (N, rotors 1..4 at +X, -Y, -X, +Y; see
    RotorModel). Continuous state: the four lagged thrusts (N), hover
    thrust / 4 each by default; none when both motor time constants are
    zero (then ``rotor_thrusts`` feeds ``control`` through).
    """

    def __init__(self, params: QuadrotorParams):
        super().__init__()
        self.model = RotorModel(params)
        self.control_port = self.DeclareVectorInputPort("control", 4)
        if self.model.has_lag:
            self.DeclareContinuousState(
                BasicVector(self.model.hover_thrusts))
            prerequisite = self.xc_ticket()
        else:
            prerequisite = self.control_port.ticket()
        self.rotor_thrusts_port = self.DeclareVectorOutputPort(
            "rotor_thrusts", 4, self._calc_rotor_thrusts,
            prerequisites_of_calc={prerequisite})

    def _lagged(self, context) -> list:
        if self.model.has_lag:
            return context.get_continuous_state_vector().CopyToVector() \
                .tolist()
        return self.model.commanded_thrusts(self.control_port.Eval(context))

    def _calc_rotor_thrusts(self, context, output):
        output.SetFromVector(self.model.actual_thrusts(self._lagged(context)))

    def DoCalcTimeDerivatives(self, context, derivatives):
        if not self.model.has_lag:
            return
        commanded = self.model.commanded_thrusts(
            self.control_port.Eval(context))
        derivatives.get_mutable_vector().SetFromVector(
            self.model.lag_rates(commanded, self._lagged(context)))
