"""PdAttitudeStabilizer: ports and state, the Eq. 21 PD law at
hand-checkable states, sample-and-hold at the stabiliser rate, and a roll
step on the QuadrotorPlant with motor lag."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.control.attitude_stabilizer import PdAttitudeStabilizer
from quadbat_drake.plants.quadrotor_plant import QuadrotorPlant
from quadbat_drake.scenario import GRAVITY, Scenario
from quadbat_drake.simulation import resolve

SCENARIO = resolve(Scenario())
QUAD = SCENARIO.quadrotor
GAINS = SCENARIO.controller
HOVER = QUAD.mass * GRAVITY


def _stabilizer(controller=GAINS):
    return PdAttitudeStabilizer(QUAD, controller)


def _state(rpy=(0.0, 0.0, 0.0), rpy_dot=(0.0, 0.0, 0.0)):
    return np.array([0.1, -0.2, 0.4, *rpy, 0.3, 0.0, -0.1, *rpy_dot])


def _pd_by_hand(command, state, controller=GAINS):
    """Eq. 21 written out per axis, with the yaw hold."""
    Ixx, Iyy, Izz = QUAD.inertia
    kp, kd = controller.attitude_kp, controller.attitude_kd
    phi, theta, psi = state[3:6]
    phi_dot, theta_dot, psi_dot = state[9:12]
    return np.array([
        command[0],
        Ixx * kd * (kp * (command[1] - phi) - phi_dot),
        Iyy * kd * (kp * (command[2] - theta) - theta_dot),
        Izz * controller.yaw_kd * (controller.yaw_kp * (0.0 - psi)
                                   - psi_dot),
    ])


def test_structure_and_hover_default():
    """Ports by name and size, one discrete group of 4, no continuous
    state, a single periodic update at 1/stabilizer_rate, and the output
    starts at hover thrust with zero torques."""
    stabilizer = _stabilizer()
    assert stabilizer.num_input_ports() == 2
    assert stabilizer.GetInputPort("command").size() == 3
    assert stabilizer.GetInputPort("quadrotor_state").size() == 12
    assert stabilizer.num_output_ports() == 1
    assert stabilizer.GetOutputPort("control").size() == 4
    assert stabilizer.num_continuous_states() == 0
    assert stabilizer.num_discrete_state_groups() == 1
    context = stabilizer.CreateDefaultContext()
    assert context.get_discrete_state(0).size() == 4
    timing = stabilizer.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == pytest.approx(1.0 / GAINS.stabilizer_rate)
    assert timing.offset_sec() == 0.0
    np.testing.assert_array_equal(
        stabilizer.GetOutputPort("control").Eval(context),
        [HOVER, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("command, rpy, rpy_dot", [
    # Pure angle errors, pure rate damping, and everything at once.
    ([HOVER, 0.1, 0.0], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ([HOVER, 0.0, -0.2], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ([5.0, 0.0, 0.0], (0.0, 0.0, 0.3), (0.0, 0.0, 0.0)),
    ([HOVER, 0.0, 0.0], (0.0, 0.0, 0.0), (1.0, -2.0, 0.5)),
    ([7.3, 0.05, -0.08], (0.02, 0.03, -0.1), (0.4, -0.3, 0.2)),
])
def test_compute_control_matches_eq21(command, rpy, rpy_dot):
    """U2..U4 equal Ixx kd (kp (phi_d - phi) - phi_dot) and its pitch and
    yaw analogues; U1 passes through. Pure arithmetic: 1e-12."""
    state = _state(rpy, rpy_dot)
    stabilizer = _stabilizer()
    np.testing.assert_allclose(stabilizer.compute_control(command, state),
                               _pd_by_hand(command, state), rtol=1e-12,
                               atol=1e-12)


def test_compute_control_hand_numbers():
    """Default preset (kp 20, kd 40, yaw 5/10): a 0.1 rad roll error gives
    U2 = 0.007 * 40 * 20 * 0.1 = 0.56 N m; a 1 rad/s pitch rate gives
    U3 = -0.007 * 40 = -0.28 N m; 0.2 rad of yaw gives
    U4 = -0.012 * 10 * 5 * 0.2 = -0.12 N m."""
    assert (GAINS.attitude_kp, GAINS.attitude_kd) == (20.0, 40.0)
    assert (GAINS.yaw_kp, GAINS.yaw_kd) == (5.0, 10.0)
    state = np.zeros(12)
    state[5] = 0.2
    state[10] = 1.0
    control = _stabilizer().compute_control([6.0, 0.1, 0.0], state)
    np.testing.assert_allclose(control, [6.0, 0.56, -0.28, -0.12],
                               rtol=1e-12)


def _ramp_diagram(controller, state):
    """Stabiliser fed a ramp command [m g + t, t, -2 t] and a fixed
    quadrotor state."""
    builder = DiagramBuilder()
    stabilizer = builder.AddNamedSystem("stabilizer", _stabilizer(controller))
    ramp = PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], np.array([[HOVER, HOVER + 1.0], [0.0, 1.0],
                              [0.0, -2.0]]))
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
    with the command [m g, 0.1, 0]; returns (times, 12-state log)."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("quadrotor", QuadrotorPlant(QUAD))
    stabilizer = builder.AddNamedSystem("stabilizer", _stabilizer())
    command = builder.AddSystem(ConstantVectorSource([HOVER, 0.1, 0.0]))
    builder.Connect(command.get_output_port(),
                    stabilizer.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"),
                    stabilizer.GetInputPort("quadrotor_state"))
    builder.Connect(stabilizer.GetOutputPort("control"),
                    plant.GetInputPort("control"))
    logger = LogVectorOutput(plant.GetOutputPort("state"), builder, 0.002)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_maximum_step_size(0.002)
    simulator.AdvanceTo(duration)
    log = logger.FindLog(simulator.get_context())
    return log.sample_times(), log.data().T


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
    phi, theta, psi = states[:, 3], states[:, 4], states[:, 5]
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
