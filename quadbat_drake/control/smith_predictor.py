"""The Smith predictor of Section 4.3 (Fig. 3) against the radio delay."""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quadbat_drake.angles import wrap_angle
from quadbat_drake.control.attitude_stabilizer import (
    AttitudeGains,
    angular_acceleration_command,
)
from quadbat_drake.quadrotor_model import (
    body_rotation,
    translational_acceleration,
)
from quadbat_drake.scenario import Scenario
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_RATES,
    QUADROTOR_VELOCITY,
    Command,
    Disturbance,
    QuadrotorState,
    ReferenceState,
    size,
)

SUBSTEPS = 4  # RK4 steps of the nominal model per link period
MAX_MEASUREMENT_AGE = 0.05  # s, older: the estimate is dead-reckoned
SETTLE_TIME = 0.5  # s of fresh measurements before integrating again
# m/s: a larger velocity mismatch is a transient (a gap's drift, a
# reacquired estimate), which the filtered correction handles; a constant
# force of 1 m/s^2 leaves about 0.05 m/s
MAX_INTEGRATED_MISMATCH = 0.2
# the disturbance the observer may estimate: the Disturbance layout's
# bounds (m/s^2, m/s^2, and a thrust error of +-30 %)
DISTURBANCE_LIMIT = np.array([2.0, 2.0, 0.3])
# m/s: a reference slower than this is at rest
AT_REST = 1e-6


@dataclass(frozen=True)
class SmithState:
    """The predictor's abstract state."""
    time: float  # s, last update (-1: none yet)
    nominal: np.ndarray  # QuadrotorState, delay-free nominal y_p at `time`
    history: tuple  # ((t, y_p), ...) over the last delay + one period
    mismatch: np.ndarray  # QuadrotorState, the corrections fed back so far
    disturbance: np.ndarray  # the Disturbance layout
    # s, since when the measurement has been fresh (None: it is stale)
    fresh_since: float | None = -math.inf

    @property
    def predicted(self) -> np.ndarray:
        """The output: the corrected nominal state."""
        return self.nominal

    def __deepcopy__(self, memo):
        return self  # immutable: the Context's copies can share it


class SmithPredictor(LeafSystem):
    """Delay-free nominal model, delayed copy, filtered mismatch (Fig. 3).

    .. pydrake_system::

        name: SmithPredictor
        input_ports:
        - measured_state
        - command
        - measurement_time (optional)
        - reference (optional)
        output_ports:
        - predicted_state
        - disturbance

    The nominal model G_p is the stabilised quadrotor without the radio
    delay: the attitude follows the stabiliser's law
    (angular_acceleration_command with the `attitude` gains, an
    AttitudeGains: the on-board loop's, or its model about small angles)
    towards the command (yaw towards 0),
    and the Eq. 2 translation moves it under the commanded thrust U1 with
    the nominal mass. At each link tick (an unrestricted update, so the
    LQR's update at the same instant sees the new output) it advances G_p
    over the last link period
    with the ``command`` held over it (SUBSTEPS RK4 steps), reads the
    delayed copy y_1 = y_p(t - delay) from its history (linear
    interpolation), and adds the first-order filtered mismatch F(dy), dy =
    ``measured_state`` - y_1 (time constant filter_time_constant), back to
    G_p's state and history: with an integrating plant, an open-loop G_p
    drifts, and feeding the correction into the model (an observer form of
    Fig. 3) keeps y_p + F(dy) from lagging that drift. It holds
    ``predicted_state`` = the corrected y_p (the QuadrotorState layout,
    signals.py): the state the plant will have when a command sent now
    arrives. The first tick starts G_p at the measurement.

    Against what the model does not know the velocity mismatch is also
    integrated into a ``disturbance`` (the Disturbance layout, signals.py)
    that G_p includes and the LQR cancels (the disturbance observer of
    offset-free control): its part along the thrust into a thrust error
    (a wrong mass, weak rotors, the motor lag's mean surplus under noise:
    errors that scale with the thrust), its horizontal rest into a
    constant acceleration (wind). With the correction's rate c = blend /
    period, an integration gain c / tau puts the slow pole of the
    mismatch's loop near 1 / tau (s^2 + c s + c / tau), for the time
    constants tau of `disturbance_time_constant` (s: x, y, and along the
    thrust); 0 switches one off. The integration holds while the
    measurement is dead-reckoned (``measurement_time``, the capture time
    of the estimator's last frame, more than MAX_MEASUREMENT_AGE s old),
    for SETTLE_TIME s after it is fresh again, and while the velocity
    mismatch exceeds MAX_INTEGRATED_MISMATCH: a drifting estimate and its
    jump back are no constant force. On the axes of
    `hold_while_maneuvering` (x, y, along the thrust) it also holds while
    the planner's ``reference`` (ReferenceState) moves: the estimate is
    made in the hover before the throw (and at rest after the return)
    and held through the maneuver, whose transients (motor lag, the
    attitude loop's lag, mocap noise through the observer) are no
    constant force either. The estimate stays within DISTURBANCE_LIMIT.
    """

    def __init__(self, attitude: AttitudeGains, *, mass: float,
                 delay: float, filter_time_constant: float, rate: float,
                 initial_state, disturbance_time_constant=(0.0, 0.0, 0.0),
                 hold_while_maneuvering=(False, False, False)):
        super().__init__()
        self._hold_while_maneuvering = np.asarray(hold_while_maneuvering,
                                                  dtype=bool)
        self._mass = mass
        self.delay = delay
        self._period = 1.0 / rate
        self._kp, self._kd = attitude.kp, attitude.kd
        self._blend = (1.0 if filter_time_constant == 0 else
                       1.0 - math.exp(-self._period / filter_time_constant))
        self._disturbance_gain = np.array([
            0.0 if tau == 0 else self._blend / tau
            for tau in disturbance_time_constant])
        x0 = np.asarray(initial_state, dtype=float)
        initial = SmithState(-1.0, x0, (), np.zeros(size(QuadrotorState)),
                             np.zeros(size(Disturbance)))
        self._index = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.measured_state_port = self.DeclareVectorInputPort(
            "measured_state", size(QuadrotorState))
        self.command_port = self.DeclareVectorInputPort("command",
                                                        size(Command))
        self.measurement_time_port = self.DeclareVectorInputPort(
            "measurement_time", 1)
        self.reference_port = self.DeclareVectorInputPort(
            "reference", size(ReferenceState))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0,
                                                    self._update)
        ticket = {self.abstract_state_ticket(self._index)}
        self.predicted_state_port = self.DeclareVectorOutputPort(
            "predicted_state", size(QuadrotorState), self._calc_output,
            prerequisites_of_calc=ticket)
        self.disturbance_port = self.DeclareVectorOutputPort(
            "disturbance", size(Disturbance), self._calc_disturbance,
            prerequisites_of_calc=ticket)

    def nominal_derivatives(self, x, command,
                            disturbance=(0.0, 0.0, 0.0)) -> np.ndarray:
        """d/dt of the nominal state `x` under `command` (Command layout)
        and `disturbance` (Disturbance layout)."""
        return np.array(self._derivatives(
            *(np.asarray(v, dtype=float).tolist()
              for v in (x, command, disturbance))))

    def _derivatives(self, x, command, disturbance) -> list[float]:
        """nominal_derivatives in plain floats (lists in and out): 16
        calls per link tick."""
        ax, ay, thrust_error = disturbance
        angular = angular_acceleration_command(command, x, self._kp,
                                               self._kd)
        phi, theta, psi = x[QUADROTOR_ATTITUDE]
        accel = translational_acceleration(
            command[0] * (1.0 + thrust_error), phi, theta, psi, self._mass)
        return [*x[QUADROTOR_RATES], accel[0] + ax, accel[1] + ay,
                accel[2] + 0.0, *angular]

    def _advance(self, x, command, duration, disturbance):
        """RK4 steps of the nominal model; returns the (t offset, x) list."""
        h = duration / SUBSTEPS
        x = np.asarray(x, dtype=float).tolist()
        command = np.asarray(command, dtype=float).tolist()
        disturbance = np.asarray(disturbance, dtype=float).tolist()
        f = self._derivatives
        samples = []
        for i in range(SUBSTEPS):
            k1 = f(x, command, disturbance)
            k2 = f([a + 0.5 * h * b for a, b in zip(x, k1)], command,
                   disturbance)
            k3 = f([a + 0.5 * h * b for a, b in zip(x, k2)], command,
                   disturbance)
            k4 = f([a + h * b for a, b in zip(x, k3)], command, disturbance)
            x = [a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                 for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
            samples.append(((i + 1) * h, np.array(x)))
        return samples

    def _delayed(self, history, t):
        """y_p(t) from the history, linear between samples, clamped."""
        times = [s[0] for s in history]
        if t <= times[0]:
            return history[0][1]
        for (t0, x0), (t1, x1) in zip(history, history[1:]):
            if t <= t1:
                s = (t - t0) / (t1 - t0)
                return x0 + s * (x1 - x0)
        return history[-1][1]

    def step(self, state: SmithState, t: float, measured, command,
             measurement_time: float | None = None,
             maneuvering: bool = False) -> SmithState:
        """The predictor's state after its tick at time t, the measurement
        taken at `measurement_time` s (None: now; negative: none yet),
        while the reference moves (`maneuvering`) or not."""
        measured = np.asarray(measured, dtype=float)
        if state.time < 0:
            nominal, history = measured, ((t, measured),)
        else:
            samples = self._advance(state.nominal, command, t - state.time,
                                    state.disturbance)
            nominal = samples[-1][1]
            history = state.history + tuple(
                (state.time + dt, x) for dt, x in samples)
            oldest = t - self.delay - self._period
            while len(history) > 2 and history[1][0] <= oldest:
                history = history[1:]
        dy = measured - self._delayed(history, t - self.delay)
        dy[QUADROTOR_ATTITUDE] = wrap_angle(dy[QUADROTOR_ATTITUDE])
        # The filtered mismatch goes into the model, not only its output:
        # the quadrotor integrates, so an open-loop nominal model drifts
        # and a mismatch that only grows would lag behind F.
        correction = self._blend * dy
        history = tuple((ti, xi + correction) for ti, xi in history)
        nominal = nominal + correction
        # Before the first frame (time -1) the estimate is the initial
        # hover, which is where the quadrotor starts: not a gap.
        fresh = (measurement_time is None or measurement_time < 0
                 or t - measurement_time <= MAX_MEASUREMENT_AGE)
        fresh_since = (None if not fresh else t if state.fresh_since is None
                       else state.fresh_since)
        disturbance = state.disturbance
        if (fresh_since is not None and t - fresh_since >= SETTLE_TIME
                and np.linalg.norm(dy[QUADROTOR_VELOCITY])
                <= MAX_INTEGRATED_MISMATCH):
            gain = (self._disturbance_gain if not maneuvering else
                    np.where(self._hold_while_maneuvering, 0.0,
                             self._disturbance_gain))
            disturbance = np.clip(
                disturbance + gain
                * self._disturbance_mismatch(dy, nominal, command),
                -DISTURBANCE_LIMIT, DISTURBANCE_LIMIT)
        return SmithState(t, nominal, history, state.mismatch + correction,
                          disturbance, fresh_since)

    def _disturbance_mismatch(self, dy, x, command) -> np.ndarray:
        """The velocity mismatch `dy` (m/s) in the Disturbance layout: its
        part along the thrust (body z at the attitude of `x`) over the
        specific thrust of `command` (s), and the horizontal rest."""
        b3 = body_rotation(*x[QUADROTOR_ATTITUDE])[:, 2]
        dv = dy[QUADROTOR_VELOCITY]
        along = float(dv @ b3)
        across = dv - along * b3
        specific_thrust = max(Command(command).U1 / self._mass, 1.0)
        return np.array([across[0], across[1], along / specific_thrust])

    def _update(self, context, state):
        maneuvering = False
        if self.reference_port.HasValue(context):
            reference = ReferenceState(self.reference_port.Eval(context))
            maneuvering = bool(np.any(np.abs([
                reference.x_dot, reference.y_dot, reference.z_dot])
                > AT_REST))
        state.get_mutable_abstract_state(self._index).set_value(self.step(
            context.get_abstract_state(self._index).get_value(),
            context.get_time(), self.measured_state_port.Eval(context),
            self.command_port.Eval(context),
            self.measurement_time_port.Eval(context)[0]
            if self.measurement_time_port.HasValue(context) else None,
            maneuvering))

    def _calc_output(self, context, output):
        output.SetFromVector(
            context.get_abstract_state(self._index).get_value().predicted)

    def _calc_disturbance(self, context, output):
        output.SetFromVector(
            context.get_abstract_state(self._index).get_value().disturbance)


def smith_delay(scenario: Scenario) -> float:
    """The Smith predictor's delay estimate (s): smith.delay, else the
    command's transport delay (at least the stabiliser's sampling)."""
    if scenario.smith.delay is not None:
        return scenario.smith.delay
    return max(scenario.link.delay, 1.0 / scenario.controller.stabilizer_rate)


def smith_preview(scenario: Scenario) -> float:
    """How far ahead of now (s) the ground station's controller acts: the
    Smith predictor's delay estimate if controller.smith_predictor, else
    0 (it acts on the state now)."""
    return smith_delay(scenario) if scenario.controller.smith_predictor \
        else 0.0


def add_smith_predictor(builder, scenario: Scenario, estimates, *, command,
                        reference, attitude: AttitudeGains, state_to=(),
                        disturbance_to=()) -> dict:
    """Adds the ground station's "smith_predictor" (scenario.smith's
    settings, the stabilised model with the `attitude` gains, smith_delay
    s ahead) on the station's `estimates` (controllers.Estimates), the
    `command` output port it predicts the response to and the planner's
    `reference` output port, and feeds its predicted state to the input
    ports `state_to` and its disturbance to `disturbance_to`; returns its
    output ports by name."""
    smith = scenario.smith
    predictor = builder.AddNamedSystem("smith_predictor", SmithPredictor(
        attitude, rate=scenario.link.rate,
        mass=scenario.quadrotor.mass, delay=smith_delay(scenario),
        filter_time_constant=smith.filter_time_constant,
        disturbance_time_constant=smith.disturbance_time_constant,
        hold_while_maneuvering=smith.hold_disturbance_while_maneuvering,
        initial_state=np.concatenate(
            [scenario.quadrotor.initial_position, np.zeros(9)])))
    builder.Connect(estimates.quadrotor_state,
                    predictor.GetInputPort("measured_state"))
    if estimates.measurement_time is not None:
        builder.Connect(estimates.measurement_time,
                        predictor.GetInputPort("measurement_time"))
    builder.Connect(command, predictor.GetInputPort("command"))
    builder.Connect(reference, predictor.GetInputPort("reference"))
    outputs = {name: predictor.GetOutputPort(name)
               for name in ("predicted_state", "disturbance")}
    for name, inputs in (("predicted_state", state_to),
                         ("disturbance", disturbance_to)):
        for port in inputs:
            builder.Connect(outputs[name], port)
    return outputs
