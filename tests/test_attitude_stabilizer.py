"""PdAttitudeStabilizer: ports and state, the Eq. 21 PD law (with the
reference's rate and acceleration feed-forward) at hand-checkable states,
sample-and-hold at the stabiliser rate, a roll step on the QuadrotorPlant
with motor lag, and tracking of a moving attitude reference with and
without feed-forward (all with the integral off: GAINS); then the
integral against a torque bias (a centre of mass off the rotors' centre
on the rigid-body plant), held while the reference turns."""

import dataclasses

import numpy as np
import pytest
from helpers import fly_stabilized
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Gain,
    LogVectorOutput,
    Multiplexer,
    Sine,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.control.attitude_stabilizer import (
    MAX_INTEGRAL,
    TURN_RATE,
    PdAttitudeStabilizer,
    command_at_yaw,
)
from quadbat_drake.plants.quadrotor import make_quadrotor
from quadbat_drake.plants.quadrotor_plant import QuadrotorPlant
from quadbat_drake.quadrotor_model import body_rotation
from quadbat_drake.scenario import GRAVITY, RacketParams, Scenario
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    Command,
    QuadrotorState,
    size,
)

SCENARIO = Scenario()
QUAD = SCENARIO.quadrotor
GAINS = dataclasses.replace(SCENARIO.controller, attitude_ki=0.0)  # Eq. 21
HOVER = QUAD.mass * GRAVITY


def _stabilizer(controller=GAINS):
    return PdAttitudeStabilizer(QUAD, controller.attitude_gains(),
                                rate=controller.stabilizer_rate)


def _state(rpy=(0.0, 0.0, 0.0), rpy_dot=(0.0, 0.0, 0.0)):
    return np.array([0.1, -0.2, 0.4, *rpy, 0.3, 0.0, -0.1, *rpy_dot])


def _command(thrust, attitude, rates=(0.0, 0.0),
             accelerations=(0.0, 0.0)):
    """[U1, phi_d, theta_d, phi_dot_d, theta_dot_d, phi_ddot_d,
    theta_ddot_d]; no feed-forward unless given."""
    return np.array([thrust, *attitude, *rates, *accelerations], dtype=float)


def _pd_by_hand(command, state, controller=GAINS):
    """Eq. 21 written out per axis with the reference's rate and
    acceleration fed forward, the command taken at the vehicle's yaw
    (command_at_yaw), and the yaw hold."""
    Ixx, Iyy, Izz = QUAD.inertia
    kp, kd = controller.attitude_kp, controller.attitude_kd
    phi, theta, psi = state[QUADROTOR_ATTITUDE]
    U1, phi_d, theta_d, phi_dot_d, theta_dot_d, phi_ddot_d, theta_ddot_d = \
        command_at_yaw(command, psi)
    phi_dot, theta_dot, psi_dot = state[QUADROTOR_EULER_RATES]
    return np.array([
        U1,
        Ixx * (kd * (kp * (phi_d - phi) + phi_dot_d - phi_dot)
               + phi_ddot_d),
        Iyy * (kd * (kp * (theta_d - theta) + theta_dot_d - theta_dot)
               + theta_ddot_d),
        Izz * controller.yaw_kd * (controller.yaw_kp * (0.0 - psi)
                                   - psi_dot),
    ])


def test_structure_and_hover_default():
    """Ports by name and size, discrete groups of 4 (the control) and 3
    (the integral, zero), no continuous state, a single periodic update at
    1/stabilizer_rate, and the output starts at hover thrust with zero
    torques."""
    stabilizer = _stabilizer()
    assert stabilizer.num_input_ports() == 2
    assert size(Command) == 7
    assert stabilizer.GetInputPort("command").size() == size(Command)
    assert stabilizer.GetInputPort("quadrotor_state").size() == 12
    assert stabilizer.num_output_ports() == 1
    assert stabilizer.GetOutputPort("control").size() == 4
    assert stabilizer.num_continuous_states() == 0
    assert stabilizer.num_discrete_state_groups() == 2
    context = stabilizer.CreateDefaultContext()
    assert context.get_discrete_state(0).size() == 4
    np.testing.assert_array_equal(context.get_discrete_state(1).value(),
                                  np.zeros(3))
    timing = stabilizer.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == pytest.approx(1.0 / GAINS.stabilizer_rate)
    assert timing.offset_sec() == 0.0
    np.testing.assert_array_equal(
        stabilizer.GetOutputPort("control").Eval(context),
        [HOVER, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("command, rpy, rpy_dot", [
    # Without feed-forward (Eq. 21 itself): pure angle errors, pure rate
    # damping, and everything at once.
    (_command(HOVER, (0.1, 0.0)), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    (_command(HOVER, (0.0, -0.2)), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    (_command(5.0, (0.0, 0.0)), (0.0, 0.0, 0.3), (0.0, 0.0, 0.0)),
    (_command(HOVER, (0.0, 0.0)), (0.0, 0.0, 0.0), (1.0, -2.0, 0.5)),
    (_command(7.3, (0.05, -0.08)), (0.02, 0.03, -0.1), (0.4, -0.3, 0.2)),
    # Rate feed-forward alone, acceleration feed-forward alone, and both
    # with errors and rates.
    (_command(HOVER, (0.0, 0.0), rates=(0.5, -0.3)), (0.0, 0.0, 0.0),
     (0.0, 0.0, 0.0)),
    (_command(HOVER, (0.0, 0.0), accelerations=(12.0, -7.0)),
     (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    (_command(7.3, (0.05, -0.08), (0.6, 0.2), (-4.0, 9.0)),
     (0.02, 0.03, -0.1), (0.4, -0.3, 0.2)),
])
def test_compute_control_matches_eq21(command, rpy, rpy_dot):
    """U2 equals Ixx (kd (kp (phi_d - phi) + phi_dot_d - phi_dot)
    + phi_ddot_d), U3 its pitch analogue, U4 the yaw hold
    Izz kd_yaw (kp_yaw (0 - psi) - psi_dot); U1 passes through. With the
    feed-forward entries zero this is Eq. 21 exactly. Pure arithmetic:
    1e-12."""
    state = _state(rpy, rpy_dot)
    stabilizer = _stabilizer()
    np.testing.assert_allclose(stabilizer.compute_control(command, state),
                               _pd_by_hand(command, state), rtol=1e-12,
                               atol=1e-12)


@pytest.mark.parametrize("psi", [0.3, -1.1, 2.5])
def test_command_at_yaw_points_the_thrust_as_at_yaw_zero(psi):
    """At yaw psi the re-expressed roll and pitch point the thrust where
    the command points it at yaw zero (R(phi', theta', psi) e_z =
    R(phi, theta, 0) e_z, 1e-12), and its rates and accelerations are
    the command's tilt vector [theta, -phi] turned by -psi; at yaw zero
    the command is unchanged."""
    command = _command(7.3, (0.4, -0.6), (0.6, 0.2), (-4.0, 9.0))
    np.testing.assert_array_equal(command_at_yaw(command, 0.0), command)
    turned = Command(command_at_yaw(command, psi))
    np.testing.assert_allclose(
        body_rotation(turned.phi, turned.theta, psi)[:, 2],
        body_rotation(command[1], command[2])[:, 2], rtol=0, atol=1e-12)
    c, s = np.cos(psi), np.sin(psi)
    for got, (phi, theta) in (((turned.phi_dot, turned.theta_dot),
                               (0.6, 0.2)),
                              ((turned.phi_ddot, turned.theta_ddot),
                               (-4.0, 9.0))):
        np.testing.assert_allclose(
            [got[1], -got[0]],
            [c * theta + s * -phi, -s * theta + c * -phi], rtol=1e-12)
    assert turned.U1 == command[0]


def test_compute_control_hand_numbers():
    """Default preset (kp 20, kd 40, yaw 5/10): a 0.1 rad roll error gives
    U2 = 0.007 * 40 * 20 * 0.1 = 0.56 N m; a 1 rad/s pitch rate gives
    U3 = -0.007 * 40 = -0.28 N m; 0.2 rad of yaw gives
    U4 = -0.012 * 10 * 5 * 0.2 = -0.12 N m (with a level command, which
    the yaw does not turn). Feeding forward the pitch rate itself
    (theta_dot_d = 1 rad/s) cancels the damping (U3 = 0), and a roll
    acceleration of 10 rad/s^2 adds 0.007 * 10 = 0.07 N m."""
    assert (GAINS.attitude_kp, GAINS.attitude_kd) == (20.0, 40.0)
    assert (GAINS.yaw_kp, GAINS.yaw_kd) == (5.0, 10.0)
    state = np.zeros(12)
    state[10] = 1.0
    stabilizer = _stabilizer()
    control = stabilizer.compute_control(_command(6.0, (0.1, 0.0)), state)
    np.testing.assert_allclose(control, [6.0, 0.56, -0.28, 0.0],
                               rtol=1e-12)
    control = stabilizer.compute_control(
        _command(6.0, (0.1, 0.0), rates=(0.0, 1.0),
                 accelerations=(10.0, 0.0)), state)
    np.testing.assert_allclose(control, [6.0, 0.63, 0.0, 0.0],
                               rtol=1e-12, atol=1e-15)
    yawed = np.zeros(12)
    yawed[5] = 0.2
    control = stabilizer.compute_control(_command(6.0, (0.0, 0.0)), yawed)
    np.testing.assert_allclose(control, [6.0, 0.0, 0.0, -0.12],
                               rtol=1e-12, atol=1e-15)


def _ramp_diagram(controller, state):
    """Stabiliser fed a ramp command [m g + t, t, -2 t, 0.5 t, t, 3 t,
    -t] (every entry moves) and a fixed quadrotor state."""
    builder = DiagramBuilder()
    stabilizer = builder.AddNamedSystem("stabilizer", _stabilizer(controller))
    slopes = np.array([1.0, 1.0, -2.0, 0.5, 1.0, 3.0, -1.0])
    start = _command(HOVER, (0.0, 0.0))
    ramp = PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], np.column_stack([start, start + slopes]))
    source = builder.AddSystem(TrajectorySource(ramp))
    fixed = builder.AddSystem(ConstantVectorSource(state))
    builder.Connect(source.get_output_port(),
                    stabilizer.GetInputPort("command"))
    builder.Connect(fixed.get_output_port(),
                    stabilizer.GetInputPort("quadrotor_state"))
    diagram = builder.Build()
    return diagram, stabilizer, ramp


@pytest.mark.parametrize("rate", [500.0, 100.0])
def test_output_is_sampled_and_held_at_stabilizer_rate(rate):
    """With a command that changes continuously, the output at any time t
    is the PD law applied to the command at the last sample k/rate <= t,
    and not the one at t: it holds between samples and updates exactly at
    multiples of 1/rate (checked just after and just before sample
    times). The output is exact arithmetic on sampled inputs: 1e-12."""
    controller = dataclasses.replace(GAINS, stabilizer_rate=rate)
    state = _state((0.01, -0.02, 0.03), (0.1, 0.2, -0.1))
    diagram, stabilizer, ramp = _ramp_diagram(controller, state)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    sub = stabilizer.GetMyContextFromRoot(context)
    simulator.Initialize()
    h = 1.0 / rate
    for k in range(6):
        for fraction in (1e-6, 0.5, 1.0 - 1e-6):
            t = (k + fraction) * h
            simulator.AdvanceTo(t)
            output = stabilizer.GetOutputPort("control").Eval(sub)
            held = _pd_by_hand(ramp.value(k * h).ravel(), state, controller)
            now = _pd_by_hand(ramp.value(t).ravel(), state, controller)
            np.testing.assert_allclose(output, held, rtol=0, atol=1e-12)
            if fraction >= 0.5:
                # Half a sample of ramp (>= 1e-5 here) tells "held" from
                # "evaluated now".
                assert np.max(np.abs(output - now)) > 1e-5


def _roll_step_log(duration=1.0):
    """The stabiliser on the QuadrotorPlant (default params, motor lag on)
    with the command [m g, 0.1, 0] and no feed-forward; returns (times,
    12-state log)."""
    return fly_stabilized(QUAD, GAINS, _command(HOVER, (0.1, 0.0)),
                          duration)


def test_roll_step_settles_on_plant_with_motor_lag():
    """Closed loop with the plant's motor lag (12.5/25 ms): a 0.1 rad roll
    set-point is reached within 3 % from 0.5 s on. The default gains
    (kp 20, kd 40: 28 rad/s, damping 0.71, 4 % overshoot without lag)
    overshoot by about 18 % with the lag; bound 25 %. Yaw and pitch are
    excited only by the asymmetric up/down motor lag (F4 rises faster than
    F2 falls: a transient yaw torque) and the gyroscopic coupling: yaw
    peaks at about 4 mrad (bound 10 mrad) and is back under 0.5 mrad at
    1 s; pitch peaks at about 0.2 mrad (bound 1 mrad)."""
    assert QUAD.motor_time_constant_up > 0
    times, states = _roll_step_log()
    state = QuadrotorState(states.T)
    phi, theta, psi = state.phi, state.theta, state.psi
    overshoot = (phi.max() - 0.1) / 0.1
    late = times >= 0.5
    print(f"\nroll step 0.1 rad: overshoot {100 * overshoot:.1f} %, "
          f"max |phi - 0.1| after 0.5 s {np.abs(phi[late] - 0.1).max():.2e}"
          f" rad, max |psi| {np.abs(psi).max():.2e} rad, "
          f"max |theta| {np.abs(theta).max():.2e} rad")
    assert np.all(np.abs(phi[late] - 0.1) < 0.003)
    assert 0.0 <= overshoot < 0.25
    # The step is reached at all (not a flat log): phi passes 0.09 early.
    assert times[np.argmax(phi > 0.09)] < 0.2
    assert np.abs(psi).max() < 1e-2
    # The slower yaw hold (kp 5, kd 10: 7 rad/s) brings it back.
    assert abs(psi[-1]) < 5e-4
    assert np.abs(theta).max() < 1e-3


# --- Feed-forward of a moving attitude reference ---------------------------

# phi_d = 0.2 sin(2 pi 2 t), theta_d = 0.15 sin(2 pi 1.5 t): well inside
# the rotor range (peak roll torque 0.007 * 0.2 * 12.6^2 = 0.22 N m, 0.65 N
# per rotor), fast against the 28 rad/s of the PD loop.
SWEEP_AMPLITUDE = np.array([0.2, 0.15])  # rad
SWEEP_FREQUENCY = 2 * np.pi * np.array([2.0, 1.5])  # rad/s


def _sweep_errors(feedforward, duration=1.5, settle=0.5):
    """The stabiliser on the QuadrotorPlant (default params, motor lag on)
    following the sinusoidal attitude reference at hover thrust, with its
    exact rates and accelerations fed forward (or zeros); returns the
    largest |w_d - w| per axis [phi, theta] after `settle` s."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("quadrotor", QuadrotorPlant(QUAD))
    stabilizer = builder.AddNamedSystem("stabilizer", _stabilizer())
    # Sine's ports: the value, its first and its second derivative.
    sine = builder.AddSystem(Sine(SWEEP_AMPLITUDE, SWEEP_FREQUENCY,
                                  np.zeros(2)))
    thrust = builder.AddSystem(ConstantVectorSource([HOVER]))
    mux = builder.AddSystem(Multiplexer([1, 2, 2, 2]))
    builder.Connect(thrust.get_output_port(), mux.get_input_port(0))
    builder.Connect(sine.get_output_port(0), mux.get_input_port(1))
    for order in (1, 2):
        switch = builder.AddSystem(Gain(1.0 if feedforward else 0.0, 2))
        builder.Connect(sine.get_output_port(order), switch.get_input_port())
        builder.Connect(switch.get_output_port(),
                        mux.get_input_port(order + 1))
    builder.Connect(mux.get_output_port(), stabilizer.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"),
                    stabilizer.GetInputPort("quadrotor_state"))
    builder.Connect(stabilizer.GetOutputPort("control"),
                    plant.GetInputPort("control"))
    state_log = LogVectorOutput(plant.GetOutputPort("state"), builder, 0.002)
    reference_log = LogVectorOutput(sine.get_output_port(0), builder, 0.002)
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_maximum_step_size(0.002)
    simulator.AdvanceTo(duration)
    states = state_log.FindLog(simulator.get_context())
    reference = reference_log.FindLog(simulator.get_context()).data().T
    state = QuadrotorState(states.data())
    error = reference - np.column_stack([state.phi, state.theta])
    late = states.sample_times() >= settle
    return np.abs(error[late]).max(axis=0)


def test_feedforward_tracks_a_moving_attitude_reference():
    """Without feed-forward, Eq. 21 closes w'' = kd kp (w_d - w) - kd w',
    so the error is (s^2 + kd s) / (s^2 + kd s + kd kp) times w_d: at
    12.6 rad/s (roll) and 9.4 rad/s (pitch) an amplitude of 0.129 and
    0.072 rad, computed here from the gains; the plant must show it
    within 10 % (motor lag and sampling are left out of that theory).

    With w_dot_d and w_ddot_d fed forward, the linear error dynamics have
    no input: what remains is the torque arriving late by the motor lag
    and half a sample, ~ tau A w^3 acting on the same loop, i.e. at most
    (tau_down + h/2) A w^3 / |(jw)^2 + kd jw + kd kp| = 0.0127 rad for
    roll and 0.0041 rad for pitch (the slower, falling time constant as
    the bound). Measured, after 0.5 s (the start transient, poles at
    -20 +- 20j rad/s, has decayed by e^-10): without 0.124 / 0.070 rad,
    with 0.0098 / 0.0032 rad, 13x and 22x smaller."""
    kp, kd = GAINS.attitude_kp, GAINS.attitude_kd
    s = 1j * SWEEP_FREQUENCY
    loop = np.abs(s**2 + kd * s + kd * kp)
    without_theory = SWEEP_AMPLITUDE * np.abs(s**2 + kd * s) / loop
    np.testing.assert_allclose(without_theory, [0.129, 0.072], atol=1e-3)
    lag = QUAD.motor_time_constant_down + 0.5 / GAINS.stabilizer_rate
    with_bound = lag * SWEEP_AMPLITUDE * SWEEP_FREQUENCY**3 / loop
    without = _sweep_errors(feedforward=False)
    with_ff = _sweep_errors(feedforward=True)
    print(f"\nattitude sweep: max |w_d - w| without feed-forward {without} "
          f"rad (theory {without_theory}), with {with_ff} rad (bound "
          f"{with_bound})")
    np.testing.assert_allclose(without, without_theory, rtol=0.1)
    assert np.all(with_ff < with_bound)
    assert np.all(with_ff < 0.1 * without)


def _pitch_under_torque_bias(controller, duration=3.0):
    """Pitch (rad) over the last 0.5 s of a hover command on the
    rigid-body plant whose centre of mass is 2 cm ahead (+x body) of the
    rotors' centre: the thrust then pitches it up by about
    0.02 m g / Iyy = 19 rad/s^2."""
    quadrotor = dataclasses.replace(QUAD, dynamics="rigid_body",
                                    center_of_mass_offset=[0.02, 0.0, 0.0])
    times, states = fly_stabilized(
        QUAD, controller, _command(HOVER, (0.0, 0.0)), duration,
        plant=make_quadrotor(quadrotor, RacketParams()))
    return QuadrotorState(states.T).theta[times >= duration - 0.5]


def test_integral_removes_a_torque_bias():
    """Eq. 21 alone leaves the steady pitch error torque / (Iyy kd kp) =
    0.02 m g / (Iyy kd kp) = 0.024 rad under the centre-of-mass offset
    (to 15 %: the rigid body's Newton-Euler and the motor lag); with the
    default integral (ki 2/s) it is gone to within 2 % of that by 2.5 s."""
    bias = 0.02 * QUAD.mass * GRAVITY / (
        QUAD.inertia[1] * GAINS.attitude_kd * GAINS.attitude_kp)
    without = _pitch_under_torque_bias(GAINS)
    np.testing.assert_allclose(without, bias, rtol=0.15)
    with_integral = _pitch_under_torque_bias(SCENARIO.controller)
    assert SCENARIO.controller.attitude_ki == 2.0
    assert np.abs(with_integral).max() < 0.02 * bias


def test_integral_holds_while_the_reference_turns():
    """The integral adds period x attitude error (against the command at
    the vehicle's yaw) per sample, clipped to MAX_INTEGRAL, and nothing while a feed-forward rate exceeds
    TURN_RATE; with ki 0 it stays zero."""
    stabilizer = _stabilizer(SCENARIO.controller)
    state = _state((0.01, -0.02, 0.03))
    period = 1.0 / SCENARIO.controller.stabilizer_rate
    command = _command(HOVER, (0.05, 0.0))
    phi_d, theta_d = command_at_yaw(command, 0.03)[1:3]  # at the yaw
    np.testing.assert_allclose(
        stabilizer.integrate(np.zeros(3), command, state),
        period * np.array([phi_d - 0.01, theta_d + 0.02, -0.03]), rtol=0,
        atol=1e-15)
    np.testing.assert_array_equal(
        stabilizer.integrate(np.full(3, MAX_INTEGRAL - 1e-5), command,
                             state),
        [MAX_INTEGRAL, MAX_INTEGRAL, MAX_INTEGRAL - 1e-5 - 0.03 * period])
    turning = _command(HOVER, (0.05, 0.0), rates=(0.0, 2 * TURN_RATE))
    np.testing.assert_array_equal(
        stabilizer.integrate(np.full(3, 0.01), turning, state),
        np.full(3, 0.01))
    off = _stabilizer(GAINS)
    np.testing.assert_array_equal(off.integrate(np.zeros(3), command,
                                                state), np.zeros(3))
