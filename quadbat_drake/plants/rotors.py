"""The four rotors between the control and the body (Section 2.1): Eq. 1
mixing with saturation, first-order motor lag, per-rotor thrust gains and
the rotor speeds of the gyroscopic term. Written once for both quadrotor
plants: `RotorModel` is the arithmetic (any scalar type), `Mixer` the
Drake system that the rigid-body quadrotor puts in front of its motors
(the Eq. 2 plant keeps the rotor states in its own state)."""

import dataclasses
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


def rotor_world(params: QuadrotorParams) -> list[float]:
    """The rotors' values a world draws, as a numeric parameter: the four
    thrust gains, then the motor time constants up and down (s)."""
    return [*params.rotor_thrust_gains, params.motor_time_constant_up,
            params.motor_time_constant_down]


class RotorModels:
    """RotorModel of `params` with the values of a rotor_world parameter
    in place of its own: one model per distinct parameter (a run keeps
    one), so a system reads its world from the Context at the cost of a
    lookup."""

    MAX_MODELS = 16  # a campaign flies one world after another

    def __init__(self, params: QuadrotorParams, memoize: bool = True):
        self._params, self._memoize = params, memoize
        self._models = {}

    def __call__(self, world) -> RotorModel:
        key = tuple(world)
        model = self._models.get(key)
        if model is None:
            if len(self._models) >= self.MAX_MODELS:
                self._models.clear()
            model = self._models[key] = RotorModel(dataclasses.replace(
                self._params, rotor_thrust_gains=list(key[:4]),
                motor_time_constant_up=key[4],
                motor_time_constant_down=key[5]), memoize=self._memoize)
        return model


class Mixer(LeafSystem):
    """Eq. 1 mixing, saturation and the thrust gains: the thrusts the
    rotors are commanded to reach.

    .. pydrake_system::

        name: Mixer
        input_ports:
        - control
        output_ports:
        - commanded_thrusts

    ``control`` is [U1 (N), U2, U3, U4 (N m)] of Eq. 1;
    ``commanded_thrusts`` the four actual thrusts (N, rotors 1..4 at +X,
    -Y, -X, +Y) the rotors would give at once (RotorModel: the allocation
    times the gains). A pure function of the control, cached by Drake:
    the control is held between the stabiliser's updates, so this Python
    call is made once per new control, not at each of the integrator's
    stages. Numeric parameter: the rotor_world of `params` (set_world).
    """

    def __init__(self, params: QuadrotorParams):
        super().__init__()
        self._models = RotorModels(params, memoize=False)
        self._world_index = self.DeclareNumericParameter(
            BasicVector(rotor_world(params)))
        self.control_port = self.DeclareVectorInputPort("control", 4)
        self.DeclareVectorOutputPort(
            "commanded_thrusts", 4, self._calc_commanded_thrusts,
            prerequisites_of_calc={self.control_port.ticket(),
                                   self.all_parameters_ticket()})

    def set_world(self, context, params: QuadrotorParams) -> None:
        """The rotor_world of `params` in `context`."""
        context.get_mutable_numeric_parameter(self._world_index) \
            .SetFromVector(rotor_world(params))

    def _calc_commanded_thrusts(self, context, output):
        model = self._models(context.get_numeric_parameter(
            self._world_index).value().tolist())
        output.SetFromVector(model.actual_thrusts(
            model.commanded_thrusts(self.control_port.Eval(context)
                                    .tolist())))
