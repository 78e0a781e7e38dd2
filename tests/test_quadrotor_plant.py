"""QuadrotorPlant: Eq. 1 mixing, Eq. 2 dynamics, Eq. 3 linearisation, motor
lag, rotor saturation under both mixers ("clip" and "torque_priority",
also in closed loop with the attitude stabiliser) and the gyroscopic term,
plus a cross-check against Drake's rigid-body
`pydrake.examples.QuadrotorPlant`."""

import dataclasses

import numpy as np
import pytest
from helpers import fly_stabilized
from pydrake.autodiffutils import (
    AutoDiffXd,
    ExtractGradient,
    ExtractValue,
    InitializeAutoDiff,
)
from pydrake.examples import QuadrotorPlant as DrakeQuadrotorPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    FirstOrderTaylorApproximation,
    Linearize,
    MatrixGain,
    Sine,
)

from quadbat_drake.control.attitude_stabilizer import PdAttitudeStabilizer
from quadbat_drake.plants.quadrotor_plant import QuadrotorPlant
from quadbat_drake.quadrotor_model import allocate_rotor_thrusts, mixer_matrix
from quadbat_drake.scenario import (
    GRAVITY,
    QuadrotorParams,
    Scenario,
    thrust_band,
)
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    QUADROTOR_POSITION,
    QUADROTOR_RATES,
    QUADROTOR_VELOCITY,
    QuadrotorState,
)

DEFAULT = QuadrotorParams()
NO_LAG = dataclasses.replace(
    DEFAULT, motor_time_constant_up=0.0, motor_time_constant_down=0.0)
HOVER_THRUST = DEFAULT.mass * GRAVITY / 4  # N per rotor


def _state(x=(0.0, 0.0, 0.4), rpy=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0),
           rpy_dot=(0.0, 0.0, 0.0)):
    return np.array([*x, *rpy, *v, *rpy_dot], dtype=float)


def _derivatives(plant, control, state12, rotor_state=None):
    """Time derivatives of the plant's full continuous state."""
    context = plant.CreateDefaultContext()
    x = np.asarray(state12, dtype=float)
    if rotor_state is not None:
        x = np.concatenate([x, rotor_state])
    elif plant.num_continuous_states() == 16:
        x = np.concatenate([x, context.get_continuous_state_vector()
                            .CopyToVector()[12:]])
    context.SetContinuousState(x)
    plant.GetInputPort("control").FixValue(context, control)
    return plant.EvalTimeDerivatives(context).CopyToVector()


def _rotor_thrusts(plant, control):
    context = plant.CreateDefaultContext()
    plant.GetInputPort("control").FixValue(context, control)
    return plant.GetOutputPort("rotor_thrusts").Eval(context)


def _unmix_by_hand(U, p):
    """Eq. 1 solved for the rotor thrusts, written out per rotor."""
    U1, U2, U3, U4 = U
    L, k = p.arm_length, p.yaw_moment_coefficient
    return np.array([
        U1 / 4 - U3 / (2 * L) + U4 / (4 * k),
        U1 / 4 - U2 / (2 * L) - U4 / (4 * k),
        U1 / 4 + U3 / (2 * L) + U4 / (4 * k),
        U1 / 4 + U2 / (2 * L) - U4 / (4 * k),
    ])


def _eq3(p):
    """A, B of Eq. 3 over the state [q, q_dot] and the input [U1..U4]."""
    A = np.zeros((12, 12))
    A[:6, 6:] = np.eye(6)
    A[6, 4] = GRAVITY    # x_ddot = g theta
    A[7, 3] = -GRAVITY   # y_ddot = -g phi
    B = np.zeros((12, 4))
    B[8, 0] = 1 / p.mass
    B[9, 1] = 1 / p.inertia[0]
    B[10, 2] = 1 / p.inertia[1]
    B[11, 3] = 1 / p.inertia[2]
    return A, B


# --- Structure -------------------------------------------------------------

@pytest.mark.parametrize("params, num_states", [(DEFAULT, 16), (NO_LAG, 12)],
                         ids=["lag", "no_lag"])
def test_ports_and_state_size(params, num_states):
    """Named ports with the documented sizes; the four rotor thrusts are
    state only when the motor lag is on."""
    plant = QuadrotorPlant(params)
    assert plant.GetInputPort("control").size() == 4
    assert plant.GetOutputPort("state").size() == 12
    assert plant.GetOutputPort("rotor_thrusts").size() == 4
    assert plant.num_input_ports() == 1
    assert plant.num_output_ports() == 2
    assert plant.num_continuous_states() == num_states

    context = plant.CreateDefaultContext()
    x = np.arange(num_states, dtype=float) + 1.0
    context.SetContinuousState(x)
    np.testing.assert_array_equal(
        plant.GetOutputPort("state").Eval(context), x[:12])


# --- Hover -----------------------------------------------------------------

@pytest.mark.parametrize("params", [DEFAULT, NO_LAG], ids=["lag", "no_lag"])
def test_hover_is_an_equilibrium(params):
    """U1 = m g, U2..U4 = 0 holds any level pose (any position and yaw) at
    rest: all derivatives vanish, including the rotor-thrust derivatives,
    since the default rotor state is the hover thrust. Only rounding
    (1e-12) is allowed."""
    plant = QuadrotorPlant(params)
    hover = [params.mass * GRAVITY, 0.0, 0.0, 0.0]
    context = plant.CreateDefaultContext()
    x0 = context.get_continuous_state_vector().CopyToVector()
    np.testing.assert_array_equal(x0[QUADROTOR_POSITION],
                                  params.initial_position)
    if params.motor_time_constant_up > 0:
        np.testing.assert_allclose(x0[12:], HOVER_THRUST, rtol=1e-15)
    for pose in [_state(), _state(x=(1.0, -2.0, 3.0), rpy=(0, 0, 0.7))]:
        np.testing.assert_allclose(
            _derivatives(plant, hover, pose), 0.0, atol=1e-12)
    np.testing.assert_allclose(
        _rotor_thrusts(plant, hover), HOVER_THRUST, rtol=1e-12)


def test_free_fall_without_thrust():
    """U = 0 (all rotors off) gives z_ddot = -g and nothing else."""
    d = _derivatives(QuadrotorPlant(NO_LAG), np.zeros(4), _state())
    expected = np.zeros(12)
    expected[8] = -GRAVITY
    np.testing.assert_allclose(d, expected, atol=1e-12)


# --- Linearisation ---------------------------------------------------------

def _hover_context(plant, params):
    context = plant.CreateDefaultContext()
    plant.GetInputPort("control").FixValue(
        context, [params.mass * GRAVITY, 0.0, 0.0, 0.0])
    return context


def _linearize(plant, context):
    return Linearize(
        plant, context,
        input_port_index=plant.GetInputPort("control").get_index(),
        output_port_index=plant.GetOutputPort("state").get_index())


def test_linearization_at_hover_is_eq3():
    """Drake's AutoDiff linearisation of the lag-free plant at hover is
    exactly Eq. 3 (x_ddot = g theta, y_ddot = -g phi, z_ddot = U1/m,
    angular accelerations U_i/I_ii); rounding only. The gyroscopic term is
    on, but it is multiplied by a zero rate at hover."""
    plant = QuadrotorPlant(NO_LAG)
    lin = _linearize(plant, _hover_context(plant, NO_LAG))
    A, B = _eq3(NO_LAG)
    np.testing.assert_allclose(lin.A(), A, atol=1e-12)
    np.testing.assert_allclose(lin.B(), B, atol=1e-12)
    np.testing.assert_allclose(lin.C(), np.eye(12), atol=0)
    np.testing.assert_allclose(lin.D(), np.zeros((12, 4)), atol=0)


def test_linearization_at_hover_with_motor_lag():
    """With the lag on, the rigid-body block is still Eq. 3's A; the input
    now acts through the rotor thrusts (accelerations = Eq. 3's B times
    the Eq. 1 mixer) and the control enters only the lag rows."""
    plant = QuadrotorPlant(DEFAULT)
    lin = _linearize(plant, _hover_context(plant, DEFAULT))
    A, B = _eq3(DEFAULT)
    np.testing.assert_allclose(lin.A()[:12, :12], A, atol=1e-12)
    np.testing.assert_allclose(
        lin.A()[:12, 12:], B @ mixer_matrix(DEFAULT), atol=1e-12)
    np.testing.assert_allclose(lin.B()[:12], 0.0, atol=0)
    np.testing.assert_allclose(lin.C(), np.eye(12, 16), atol=0)


@pytest.mark.parametrize("direction", ["rising", "falling"])
def test_motor_lag_rows(direction):
    """d F_i/dt = (F_cmd,i - F_i) / tau with tau_up while a thrust rises and
    tau_down while it falls. At hover F_cmd = F (a kink between the two
    branches), so the rows are taken at rotor states 10 % off hover, where
    each branch is smooth; AutoDiff is exact there (1e-9 is rounding)."""
    plant = QuadrotorPlant(DEFAULT)
    if direction == "rising":
        rotors = np.full(4, 0.9 * HOVER_THRUST)
        tau = DEFAULT.motor_time_constant_up
    else:
        rotors = np.full(4, 1.1 * HOVER_THRUST)
        tau = DEFAULT.motor_time_constant_down
    context = _hover_context(plant, DEFAULT)
    context.SetContinuousState(np.concatenate([_state(), rotors]))
    taylor = FirstOrderTaylorApproximation(
        plant, context,
        input_port_index=plant.GetInputPort("control").get_index(),
        output_port_index=plant.GetOutputPort("state").get_index())
    np.testing.assert_allclose(taylor.A()[12:, :12], 0.0, atol=0)
    np.testing.assert_allclose(taylor.A()[12:, 12:], -np.eye(4) / tau,
                               rtol=1e-12)
    np.testing.assert_allclose(
        taylor.B()[12:], np.linalg.inv(mixer_matrix(DEFAULT)) / tau,
        rtol=1e-9, atol=1e-9)
    # The affine model x_dot = A x + B u + f0 reproduces the value too.
    x0 = context.get_continuous_state_vector().CopyToVector()
    u0 = plant.GetInputPort("control").Eval(context)
    xdot0 = taylor.A() @ x0 + taylor.B() @ u0 + taylor.f0()
    np.testing.assert_allclose(xdot0[12:], (HOVER_THRUST - rotors) / tau,
                               rtol=1e-9)


# --- Mixing and saturation -------------------------------------------------

@pytest.mark.parametrize("mixer", ["clip", "torque_priority"])
def test_mixing_is_the_inverse_of_eq1(mixer):
    """A control vector inside the rotor limits gives, with either mixer,
    the rotor thrusts of Eq. 1 solved by hand, and, level and at rest, the
    accelerations U1/m - g, U2/Ixx, U3/Iyy, U4/Izz (rounding only)."""
    plant = QuadrotorPlant(dataclasses.replace(NO_LAG, mixer=mixer))
    U = np.array([7.0, 0.05, -0.03, 0.004])
    F = _unmix_by_hand(U, NO_LAG)
    assert np.all((F > 0) & (F < NO_LAG.max_rotor_thrust))
    np.testing.assert_allclose(_rotor_thrusts(plant, U), F, rtol=1e-12)
    d = _derivatives(plant, U, _state())
    Ixx, Iyy, Izz = NO_LAG.inertia
    np.testing.assert_allclose(
        d[QUADROTOR_RATES], [0, 0, U[0] / NO_LAG.mass - GRAVITY,
                U[1] / Ixx, U[2] / Iyy, U[3] / Izz], atol=1e-12)


# The rotor thrusts [8, 2, -1, 2] N through Eq. 1: rotor 1 above the 6 N
# limit, rotor 3 below zero; U2 = 0, U3 = -9 L, U4 = 3 k, U1 = 11 N.
SATURATING_THRUSTS = np.array([8.0, 2.0, -1.0, 2.0])
# What each mixer makes of it. "clip": each rotor clamped alone.
# "torque_priority": the pitch torque alone needs a 9 N spread between
# rotors 1 and 3, more than the 6 N range, so it is scaled to the largest
# spread (3 N either way of the collective, roll stays 0: the ratio is
# kept), the collective moves to the only value that fits (3 N per rotor),
# and the yaw torque, which would push rotor 1 over 6 N, is given up.
SATURATED = {"clip": [6.0, 2.0, 0.0, 2.0],
             "torque_priority": [6.0, 3.0, 0.0, 3.0]}


@pytest.mark.parametrize("mixer", ["clip", "torque_priority"])
def test_rotor_thrusts_saturate(mixer):
    """The saturating command above gets the rotor thrusts worked out by
    hand for each mixer (all in [0, 6] N), and the dynamics see only those
    thrusts. Rounding only (1e-12)."""
    p = dataclasses.replace(NO_LAG, mixer=mixer)
    plant = QuadrotorPlant(p)
    U = mixer_matrix(p) @ SATURATING_THRUSTS
    F = np.array(SATURATED[mixer])
    np.testing.assert_allclose(_rotor_thrusts(plant, U), F, rtol=1e-12,
                               atol=1e-12)
    L, k = p.arm_length, p.yaw_moment_coefficient
    Ixx, Iyy, Izz = p.inertia
    d = _derivatives(plant, U, _state())
    np.testing.assert_allclose(
        d[8:], [F.sum() / p.mass - GRAVITY,
                L * (F[3] - F[1]) / Ixx,
                L * (F[2] - F[0]) / Iyy,
                k * (F[0] - F[1] + F[2] - F[3]) / Izz], rtol=1e-12,
        atol=1e-12)


@pytest.mark.parametrize("mixer", ["clip", "torque_priority"])
def test_lagged_thrusts_saturate(mixer):
    """With the lag on the rotors chase the saturated command: a rotor at
    max_rotor_thrust asked for more stays put; a rotor asked for a negative
    thrust decays towards 0 N with tau_down; under torque priority rotors 2
    and 4, at 2 N, rise towards their 3 N with tau_up."""
    p = dataclasses.replace(DEFAULT, mixer=mixer)
    plant = QuadrotorPlant(p)
    U = mixer_matrix(p) @ SATURATING_THRUSTS
    rotors = np.array([6.0, 2.0, 0.5, 2.0])
    d = _derivatives(plant, U, _state(), rotor_state=rotors)
    expected = (np.array(SATURATED[mixer]) - rotors) / np.where(
        np.array(SATURATED[mixer]) > rotors, p.motor_time_constant_up,
        p.motor_time_constant_down)
    if mixer == "clip":
        np.testing.assert_allclose(
            expected, [0.0, 0.0, -0.5 / p.motor_time_constant_down, 0.0])
    else:
        np.testing.assert_allclose(
            expected, [0.0, 1.0 / p.motor_time_constant_up,
                       -0.5 / p.motor_time_constant_down,
                       1.0 / p.motor_time_constant_up])
    np.testing.assert_allclose(d[12:], expected, atol=1e-9)


# --- Saturation in closed loop ---------------------------------------------

ROLL_STEP = 0.3  # rad


def _saturating_roll_step(mixer, thrust, duration=0.5):
    """PdAttitudeStabilizer (default gains) on the QuadrotorPlant (default
    params, motor lag on, `mixer`) from hover, with the command: collective
    `thrust`, roll set-point ROLL_STEP, no feed-forward; returns (times,
    12-state log)."""
    scenario = Scenario()
    quadrotor = dataclasses.replace(scenario.quadrotor, mixer=mixer)
    return fly_stabilized(quadrotor, scenario.controller,
                          [thrust, ROLL_STEP, 0.0, 0.0, 0.0, 0.0, 0.0],
                          duration)


@pytest.mark.parametrize("end", ["top", "bottom"])
def test_torque_priority_reduces_attitude_error_under_saturation(end):
    """A 0.3 rad roll step while the collective thrust is commanded at the
    top (22.8 N, climbing) or bottom (1.2 N, falling) of the LQR's thrust
    band. The first PD torque, 0.007 * 40 * 20 * 0.3 = 1.68 N m, asks
    rotors 2 and 4 for -+4.9 N around 5.7 N (or 0.3 N) per rotor: the
    "clip" mixer realises only 0.89 N m of it (checked) and, worse, while
    braking the roll it can raise the rotor that is already near 6 N (or
    lower the one near 0 N) only by the 0.3 N left, so it overshoots; its
    unequal clipping also gives a yaw torque. "torque_priority" gives the
    first command the largest roll torque there is, 6 N * 0.17 m =
    1.02 N m (rotors 2 and 4 at 0 and 6 N, checked), and moves the
    collective to keep the torques while braking.

    Attitude error |[phi - phi_d, theta, psi]|, after phi first reaches
    the set-point (peak) and from 0.2 s on (late). Measured (clip /
    torque_priority): top: peak 0.109 / 0.047 rad, late 0.093 / 0.014
    rad; bottom: peak 0.122 / 0.047 rad, late 0.100 / 0.031 rad."""
    scenario = Scenario()
    thrust = dict(zip(["bottom", "top"],
                      thrust_band(scenario.controller,
                                  scenario.quadrotor)))[end]
    # The first command saturates both mixers.
    stabilizer = PdAttitudeStabilizer(
        scenario.quadrotor, scenario.controller.attitude_gains(),
        rate=scenario.controller.stabilizer_rate)
    control = stabilizer.compute_control(
        [thrust, ROLL_STEP, 0.0, 0.0, 0.0, 0.0, 0.0], np.zeros(12))
    assert control[1] == pytest.approx(1.68)
    for mixer, roll_torque in [("clip", 0.89), ("torque_priority", 1.02)]:
        params = dataclasses.replace(scenario.quadrotor, mixer=mixer)
        realised = mixer_matrix(params) @ allocate_rotor_thrusts(control,
                                                                 params)
        assert realised[1] == pytest.approx(roll_torque, abs=0.005)

    errors = {}
    for mixer in ("clip", "torque_priority"):
        times, states = _saturating_roll_step(mixer, thrust)
        error = np.linalg.norm(
            states[:, QUADROTOR_ATTITUDE] - [ROLL_STEP, 0.0, 0.0], axis=1)
        reached = np.argmax(QuadrotorState(states.T).phi >= ROLL_STEP)
        assert 0 < reached and times[reached] < 0.15  # the step is taken
        errors[mixer] = (error[reached:].max(), error[times >= 0.2].max())
    print(f"\nroll step {ROLL_STEP} rad at {thrust:.1f} N: attitude error "
          "(peak, late) clip %.3f, %.3f, torque_priority %.3f, %.3f rad"
          % (*errors["clip"], *errors["torque_priority"]))
    peak_clip, late_clip = errors["clip"]
    peak_priority, late_priority = errors["torque_priority"]
    assert peak_priority < peak_clip
    assert late_priority < late_clip


# --- Motor lag in time -----------------------------------------------------

@pytest.mark.parametrize("step", [+1.0, -1.0], ids=["up", "down"])
def test_motor_lag_step_response(step):
    """A 1 N step in every rotor command from hover: the rotor thrust
    follows F_cmd - step exp(-t/tau), with tau_up rising and tau_down
    falling; at t = tau it has covered 1 - 1/e of the step. Tolerance 1e-6 N
    covers the integrator error at accuracy 1e-10 (the lag is linear)."""
    p = DEFAULT
    tau = p.motor_time_constant_up if step > 0 else p.motor_time_constant_down
    plant = QuadrotorPlant(p)
    simulator = Simulator(plant)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    command = HOVER_THRUST + step
    plant.GetInputPort("control").FixValue(
        context, [4 * command, 0.0, 0.0, 0.0])
    for t in [0.5 * tau, tau, 3 * tau]:
        simulator.AdvanceTo(t)
        expected = command - step * np.exp(-t / tau)
        np.testing.assert_allclose(
            plant.GetOutputPort("rotor_thrusts").Eval(context), expected,
            atol=1e-6)


# --- Gyroscopic term -------------------------------------------------------

def _gyro_case(params):
    """Unequal rotor speeds (a yaw command: rotors 1, 3 at 2 N, 2, 4 at
    1.5 N), level attitude, lag off."""
    F = np.array([2.0, 1.5, 2.0, 1.5])
    omega = np.sqrt(F / params.thrust_coefficient)  # rad/s, F = k Omega^2
    omega_r = omega[0] - omega[1] + omega[2] - omega[3]
    return F, mixer_matrix(params) @ F, omega_r


@pytest.mark.parametrize("gyroscopic", [True, False])
def test_gyroscopic_roll_term(gyroscopic):
    """Eq. 2: phi_ddot = ... - J_R/Ixx theta_dot Omega_R, with Omega_R =
    Omega1 - Omega2 + Omega3 - Omega4 (rotors 1, 3 counter-clockwise).
    With theta_dot = 0.5 rad/s and psi_dot = 0 (no Euler coupling) and
    U2 = 0, phi_ddot is the gyroscopic term alone: -0.278 rad/s^2 by hand;
    zero with the term switched off. Rounding only (1e-12)."""
    p = dataclasses.replace(NO_LAG, gyroscopic=gyroscopic)
    F, U, omega_r = _gyro_case(p)
    assert U[1] == 0.0 and U[2] == 0.0
    # Hand computation: sqrt(2 / 8.54858e-6) - sqrt(1.5 / 8.54858e-6).
    assert omega_r == pytest.approx(2 * (483.69 - 418.89), abs=0.05)
    theta_dot = 0.5
    d = _derivatives(QuadrotorPlant(p), U, _state(rpy_dot=(0, theta_dot, 0)))
    expected = (-p.rotor_inertia * theta_dot * omega_r / p.inertia[0]
                if gyroscopic else 0.0)
    if gyroscopic:
        assert expected == pytest.approx(-0.2777, abs=1e-3)
    assert d[9] == pytest.approx(expected, abs=1e-12)
    assert d[10] == pytest.approx(0.0, abs=1e-12)


def test_gyroscopic_term_does_no_work():
    """The rotor gyroscopic torque is -omega x (J_R Omega_R z_B): it is
    perpendicular to omega, so the rotational kinetic energy
    1/2 sum I_ii qdot_i^2 changes only by the power of U2..U4 (the
    Euler-coupling terms of Eq. 2 cancel in this sum too). This fixes the
    sign of the pitch term relative to the roll term: theta_ddot gets
    +J_R/Iyy phi_dot Omega_R. Unequal Ixx, Iyy so that every coupling
    term counts."""
    p = dataclasses.replace(NO_LAG, inertia=[0.006, 0.008, 0.012])
    _, U, omega_r = _gyro_case(p)
    rates = np.array([0.3, -0.5, 0.7])
    d = _derivatives(QuadrotorPlant(p), U, _state(rpy_dot=rates))
    power = np.dot(np.multiply(p.inertia, rates), d[QUADROTOR_EULER_RATES])
    assert power == pytest.approx(np.dot(rates, U[1:]), abs=1e-12)
    Ixx, Iyy, Izz = p.inertia
    assert d[10] == pytest.approx(
        (rates[0] * rates[2] * (Izz - Ixx)
         + p.rotor_inertia * rates[0] * omega_r) / Iyy, abs=1e-12)


# --- Cross-check against Drake's rigid-body quadrotor ----------------------

# Drake's input is kF * u per rotor with its rotors at +X, +Y, -X, -Y and
# torques M = [L (u1 - u3), L (u2 - u0), kM (u0 - u1 + u2 - u3)]
# (examples/quadrotor/quadrotor_plant.cc). Ours are 1 +X, 2 -Y, 3 -X, 4 +Y,
# so drake_u = [F1, F4, F3, F2].
TO_DRAKE_ROTORS = np.eye(4)[[0, 3, 2, 1]]


def _fly_open_loop(params, rotor_perturbation_gain, times):
    """Both plants from hover, driven by the same rotor thrusts
    hover + G sin(w t + phase); returns (ours, drake) states at `times`."""
    builder = DiagramBuilder()
    ours = builder.AddSystem(QuadrotorPlant(params))
    drake = builder.AddSystem(DrakeQuadrotorPlant(
        params.mass, params.arm_length, np.diag(params.inertia), 1.0,
        params.yaw_moment_coefficient))
    sine = builder.AddSystem(Sine(
        np.ones(5), 2 * np.pi * np.array([1.3, 1.7, 2.1, 2.9, 1.1]),
        np.array([0.0, 0.5, 1.0, 1.5, 0.3])))
    gain = builder.AddSystem(MatrixGain(rotor_perturbation_gain))
    hover = builder.AddSystem(ConstantVectorSource(np.full(4, HOVER_THRUST)))
    thrusts = builder.AddSystem(Adder(2, 4))
    mix = builder.AddSystem(MatrixGain(mixer_matrix(params)))
    to_drake = builder.AddSystem(MatrixGain(TO_DRAKE_ROTORS))
    builder.Connect(sine.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), thrusts.get_input_port(0))
    builder.Connect(hover.get_output_port(), thrusts.get_input_port(1))
    builder.Connect(thrusts.get_output_port(), mix.get_input_port())
    builder.Connect(mix.get_output_port(), ours.GetInputPort("control"))
    builder.Connect(thrusts.get_output_port(), to_drake.get_input_port())
    builder.Connect(to_drake.get_output_port(), drake.get_input_port(0))
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    root = simulator.get_mutable_context()
    drake_context = drake.GetMyMutableContextFromRoot(root)
    drake_context.SetContinuousState(_state(x=params.initial_position))
    ours_log, drake_log = [], []
    for t in times:
        simulator.AdvanceTo(t)
        ours_log.append(ours.GetOutputPort("state").Eval(
            ours.GetMyContextFromRoot(root)).copy())
        drake_log.append(drake.get_output_port(0).Eval(drake_context).copy())
    return np.array(ours_log), np.array(drake_log)


def test_matches_drake_quadrotor_plant():
    """Lag and gyroscopic term off, 1 s open loop from hover with +-1 %
    sinusoids on each rotor and a +-4 % yaw pattern: the 12 states agree
    with Drake's rigid body (same [x, y, z, roll, pitch, yaw, rates] order,
    same Z-Y-X angles).

    Eq. 2 uses Euler-angle rates as body rates. The body-rate error of that
    is |E(phi, theta) - I| |q_dot| <= a w, with a the largest angle and w
    the largest rate; the torques are the same function of time in both
    models, so the rate error stays ~ eps = a w, the angle error
    <= eps T, and since the translational equations are identical given
    the attitude, velocity <= g eps T^2/2 and position <= g eps T^3/6.
    With a <= 0.06 rad and w <= 0.15 rad/s (checked), eps = 9e-3 rad/s.
    Measured: 2.1e-3 rad/s, 6.7e-4 rad, 3.3e-3 m/s, 9.3e-4 m, at least 3x
    inside. A wrong rotor order, a sign flip of U2, U3 or U4, or swapped
    U2/U3 in the mixer gives rate errors of 0.11 to 0.22 rad/s."""
    p = dataclasses.replace(NO_LAG, gyroscopic=False)
    gain = np.hstack([0.01 * HOVER_THRUST * np.eye(4),
                      0.04 * HOVER_THRUST * np.array([[1], [-1], [1], [-1]])])
    T = 1.0
    ours, drake = _fly_open_loop(p, gain, np.linspace(0.0, T, 51))
    a, w = 0.06, 0.15
    for x in (ours, drake):
        assert np.abs(x[:, QUADROTOR_ATTITUDE]).max() < a
        assert np.abs(x[:, QUADROTOR_EULER_RATES]).max() < w
    # The perturbation really moves every attitude angle.
    assert np.all(np.abs(drake[:, QUADROTOR_ATTITUDE]).max(axis=0) > 0.02)
    eps = a * w
    error = np.abs(ours - drake).max(axis=0)
    assert error[QUADROTOR_POSITION].max() < GRAVITY * eps * T**3 / 6
    assert error[QUADROTOR_ATTITUDE].max() < eps * T
    assert error[QUADROTOR_VELOCITY].max() < GRAVITY * eps * T**2 / 2
    assert error[QUADROTOR_EULER_RATES].max() < eps


# --- Scalar conversion -----------------------------------------------------

def test_autodiff_conversion_matches_double():
    """ToAutoDiffXd keeps the parameters; at a generic state (tilted,
    rotating, rotor states off the command, gyroscopic on) the AutoDiff
    derivatives equal the double ones, and their gradient matches central
    differences (1e-5 relative: finite-difference error at h = 1e-6)."""
    plant = QuadrotorPlant(DEFAULT)
    ad_plant = plant.ToAutoDiffXd()
    assert ad_plant.params == DEFAULT
    assert ad_plant.num_continuous_states() == 16
    x = np.concatenate([
        _state(x=(0.1, -0.2, 0.5), rpy=(0.1, -0.15, 0.3),
               v=(0.2, 0.1, -0.3), rpy_dot=(0.4, -0.3, 0.2)),
        [1.2, 1.9, 1.5, 2.1]])
    U = np.array([7.0, 0.05, -0.03, 0.004])

    def f(x_):
        return _derivatives(plant, U, x_[:12], rotor_state=x_[12:])

    ad_context = ad_plant.CreateDefaultContext()
    ad_context.SetContinuousState(InitializeAutoDiff(x).flatten())
    ad_plant.GetInputPort("control").FixValue(
        ad_context, np.array([AutoDiffXd(u) for u in U]))
    ad_xdot = ad_plant.EvalTimeDerivatives(ad_context).CopyToVector()
    np.testing.assert_allclose(ExtractValue(ad_xdot).flatten(), f(x),
                               rtol=1e-14, atol=1e-14)
    h = 1e-6
    numeric = np.column_stack([
        (f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(16)])
    np.testing.assert_allclose(ExtractGradient(ad_xdot), numeric,
                               rtol=1e-5, atol=1e-5)
