"""RigidBodyQuadrotor: ports, default hover and make_quadrotor; the forces
and torques at hand-checkable states (thrust along body z, wind, rotor
thrust gains, centre-of-mass offset, the racket frame); a cross-check
against a hand-written Newton-Euler model at tilts up to 1 rad (the
derivatives, and a short open-loop flight integrated by scipy), where the
Eq. 2 QuadrotorPlant parts from both; and agreement with the Eq. 2 plant
near hover; the gyroscopic rotor torque, whose sign follows the
reaction torques (the angular momentum balance of body and rotors), the
opposite of Eq. 2's."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    MatrixGain,
    Sine,
)
from scipy.integrate import simpson, solve_ivp

from quadbat_drake.plants.quadrotor import make_quadrotor
from quadbat_drake.plants.quadrotor_plant import QuadrotorPlant
from quadbat_drake.plants.racket import Racket
from quadbat_drake.plants.rigid_body_quadrotor import (
    RigidBodyQuadrotor,
    rotor_moment_ratios,
    rotor_positions,
)
from quadbat_drake.quadrotor_model import (
    allocate_rotor_thrusts,
    body_rotation,
    mixer_matrix,
)
from quadbat_drake.scenario import GRAVITY, QuadrotorParams, RacketParams
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
)

DEFAULT = QuadrotorParams()
NO_LAG = dataclasses.replace(
    DEFAULT, motor_time_constant_up=0.0, motor_time_constant_down=0.0)
HOVER_THRUST = DEFAULT.mass * GRAVITY / 4  # N per rotor
EULER_ACCELERATIONS = slice(9, 12)  # of the state's time derivative

# A state far from hover: tilted up to 0.9 rad, turning about all axes.
TILTED = np.array([0.1, -0.2, 0.8, 0.9, 0.6, 0.3,
                   0.3, -0.1, 0.2, 0.8, -0.6, 0.5])
# Rotor thrusts (N) that Eq. 1 maps to a control both mixers pass through.
UNEQUAL_THRUSTS = np.array([2.2, 1.4, 1.0, 1.9])


def _state(x=(0.0, 0.0, 0.4), rpy=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0),
           rpy_dot=(0.0, 0.0, 0.0)):
    return np.array([*x, *rpy, *v, *rpy_dot], dtype=float)


def _context(quadrotor, state, control, lagged=None):
    """A context of `quadrotor` (either plant) at QuadrotorState `state`
    with `control` fixed and, if given, the lagged rotor thrusts (the
    rigid body's motors hold them times their gains)."""
    context = quadrotor.CreateDefaultContext()
    quadrotor.set_initial_state(context, state)
    if lagged is not None:
        if isinstance(quadrotor, QuadrotorPlant):
            x = context.get_mutable_continuous_state_vector()
            x.SetFromVector(np.concatenate([x.CopyToVector()[:12], lagged]))
        else:
            quadrotor.motors.set_rotor_thrusts(
                quadrotor.motors.GetMyMutableContextFromRoot(context),
                np.multiply(quadrotor.params.rotor_thrust_gains, lagged))
    quadrotor.GetInputPort("control").FixValue(context, control)
    return context


def _state_rates(quadrotor, context):
    """d/dt of the `state` output (12). For the rigid body: central
    differences of the output along the plant's own derivative
    (h = 1e-5 s: truncation and rounding below 1e-9), so that only its
    dynamics and its quaternion-to-Euler map enter, no hand kinematics."""
    if isinstance(quadrotor, QuadrotorPlant):
        return quadrotor.EvalTimeDerivatives(context).CopyToVector()[:12]
    plant = quadrotor.plant
    plant_context = quadrotor.GetMutableSubsystemContext(plant, context)
    x = plant.GetPositionsAndVelocities(plant_context)
    xdot = plant.EvalTimeDerivatives(plant_context).CopyToVector()
    h = 1e-5
    state = []
    for sign in (1, -1):
        plant.SetPositionsAndVelocities(plant_context, x + sign * h * xdot)
        state.append(quadrotor.GetOutputPort("state").Eval(context).copy())
    plant.SetPositionsAndVelocities(plant_context, x)
    return (state[0] - state[1]) / (2 * h)


def _rates(quadrotor, state, control, lagged=None):
    return _state_rates(quadrotor, _context(quadrotor, state, control,
                                            lagged))


def _both(params):
    return RigidBodyQuadrotor(params), QuadrotorPlant(params)


def _signed_speed(params, thrusts):
    """Omega_R (rad/s) of actual `thrusts`, each rotor at
    sqrt(F_i / (gain_i k_F))."""
    speed = np.sqrt(np.asarray(thrusts) / (
        np.asarray(params.rotor_thrust_gains) * params.thrust_coefficient))
    return speed @ [1, -1, 1, -1]


def _newton_euler_rates(params, state, thrusts):
    """The rigid body by hand: d/dt of QuadrotorState `state` under actual
    rotor `thrusts` (N), centre of mass at the body origin, no wind.
    omega_dot = I^-1 (tau - omega x I omega) in the body frame, with
    omega = E(phi, theta) q_dot (Z-Y-X Euler-rate kinematics) and
    q_ddot = E^-1 (omega_dot - E_dot q_dot). The gyroscopic torque is
    -omega x h, h = -J_R Omega_R z_B the rotors' angular momentum with
    the spins that the reaction torques imply (Motors' docstring)."""
    phi, theta, psi = state[QUADROTOR_ATTITUDE]
    q_dot = state[QUADROTOR_EULER_RATES]
    phi_dot, theta_dot, _ = q_dot
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    E = np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])
    E_dot = np.array([
        [0.0, 0.0, -ct * theta_dot],
        [0.0, -sf * phi_dot, cf * ct * phi_dot - sf * st * theta_dot],
        [0.0, -cf * phi_dot, -sf * ct * phi_dot - cf * st * theta_dot]])
    omega = E @ q_dot
    F1, F2, F3, F4 = thrusts
    L, k = params.arm_length, params.yaw_moment_coefficient
    tau = np.array([L * (F4 - F2), L * (F3 - F1), k * (F1 - F2 + F3 - F4)])
    if params.gyroscopic:
        h = -params.rotor_inertia * _signed_speed(params, thrusts)
        tau -= np.cross(omega, [0.0, 0.0, h])
    inertia = np.array(params.inertia)
    omega_dot = (tau - np.cross(omega, inertia * omega)) / inertia
    q_ddot = np.linalg.solve(E, omega_dot - E_dot @ q_dot)
    acceleration = (body_rotation(phi, theta, psi)[:, 2] * sum(thrusts)
                    / params.mass - [0.0, 0.0, GRAVITY])
    return np.concatenate([state[QUADROTOR_VELOCITY], q_dot, acceleration,
                           q_ddot])


# --- Structure and default context ------------------------------------------

def test_ports():
    """The QuadrotorPlant's ports, by name and size; the rotor lag is four
    continuous states beside the plant's 13 (quaternion, position, spatial
    velocity), none when off, and then rotor_thrusts feed control through
    (and state never does). The rigid body's rotor_thrusts report a feed-
    through with the lag on as well: its motors are one
    SymbolicVectorSystem, one input port (control's thrusts beside the
    plant state) and one output (the thrusts beside the body forces), so
    Drake sees the control reach them; only a logger reads them."""
    for params, states in [(DEFAULT, 17), (NO_LAG, 13)]:
        for quadrotor in _both(params):
            assert quadrotor.num_input_ports() == 1
            assert quadrotor.GetInputPort("control").size() == 4
            assert [quadrotor.get_output_port(i).get_name()
                    for i in range(2)] == ["state", "rotor_thrusts"]
            assert quadrotor.GetOutputPort("state").size() == 12
            assert quadrotor.GetOutputPort("rotor_thrusts").size() == 4
            control = quadrotor.GetInputPort("control").get_index()
            rigid = isinstance(quadrotor, RigidBodyQuadrotor)
            for name, feeds in [("state", False), ("rotor_thrusts",
                                                   params is NO_LAG or rigid)]:
                assert quadrotor.HasDirectFeedthrough(
                    control, quadrotor.GetOutputPort(name).get_index()) \
                    == feeds
        assert RigidBodyQuadrotor(params).num_continuous_states() == states


def test_default_context_hovers():
    """Default context: level and at rest at initial_position, the rotors
    at hover thrust; with the hover control every state derivative is
    zero (rounding only: 4 (m g / 4) - m g), for both plants; and
    SetDefaultContext brings a moved context back there."""
    params = dataclasses.replace(DEFAULT, initial_position=[0.3, -0.2, 1.1])
    hover = [params.mass * GRAVITY, 0.0, 0.0, 0.0]
    for quadrotor in _both(params):
        context = quadrotor.CreateDefaultContext()
        quadrotor.set_initial_state(context, TILTED)
        quadrotor.SetDefaultContext(context)
        quadrotor.GetInputPort("control").FixValue(context, hover)
        np.testing.assert_array_equal(
            quadrotor.GetOutputPort("state").Eval(context),
            _state(x=params.initial_position))
        np.testing.assert_allclose(
            quadrotor.GetOutputPort("rotor_thrusts").Eval(context),
            HOVER_THRUST, rtol=1e-15)
        np.testing.assert_allclose(
            quadrotor.EvalTimeDerivatives(context).CopyToVector(), 0.0,
            atol=1e-12)


def test_set_initial_state_round_trip():
    """set_initial_state then the state output gives the state back (the
    Euler angles through the plant's quaternion), the rotors untouched."""
    lagged = [1.0, 2.0, 3.0, 4.0]
    for quadrotor in _both(DEFAULT):
        context = _context(quadrotor, TILTED, np.zeros(4), lagged)
        np.testing.assert_allclose(
            quadrotor.GetOutputPort("state").Eval(context), TILTED,
            rtol=0, atol=1e-14)
        np.testing.assert_allclose(
            quadrotor.GetOutputPort("rotor_thrusts").Eval(context), lagged,
            rtol=1e-15)


def test_make_quadrotor():
    """The plant that dynamics names, with the racket frame when a racket
    is given: at TILTED it is where the Racket puts the racket's centre."""
    paper = make_quadrotor(dataclasses.replace(DEFAULT, dynamics="paper"))
    assert isinstance(paper, QuadrotorPlant)
    racket = RacketParams()
    rigid = make_quadrotor(DEFAULT, racket)
    assert isinstance(rigid, RigidBodyQuadrotor)
    assert rigid.params == DEFAULT
    context = _context(rigid, TILTED, np.zeros(4))
    plant = rigid.plant
    X_WR = plant.GetFrameByName("racket").CalcPoseInWorld(
        rigid.GetSubsystemContext(plant, context))
    centre, R = Racket(racket).frame(TILTED)
    np.testing.assert_allclose(X_WR.translation(), centre, atol=1e-15)
    np.testing.assert_allclose(X_WR.rotation().matrix(), R, atol=1e-15)
    assert not RigidBodyQuadrotor(DEFAULT).plant.HasFrameNamed("racket")


@pytest.mark.parametrize("mixer", ["clip", "torque_priority"])
def test_rotors_lag_as_eq2_plant(mixer):
    """The rotors in front of the propellers are the Eq. 2 plant's: with
    a command that saturates the mixer and rotors away from it, the
    actual thrusts (gains on) are the same in both, bit for bit (the same
    RotorModel), and their derivatives the gains times the lagged
    thrusts' (tau up or down by the sign of command - thrust) to
    round-off (the rigid body's rotors integrate the actual thrusts)."""
    params = dataclasses.replace(DEFAULT, mixer=mixer,
                                 rotor_thrust_gains=[1.1, 0.9, 1.0, 1.05])
    U = mixer_matrix(params) @ np.array([7.0, 2.0, -1.0, 3.0])
    lagged = [5.0, 2.5, 0.5, 2.0]
    rigid, paper = _both(params)
    law = rigid.motors.law
    rigid_context = _context(rigid, TILTED, U, lagged)
    paper_context = _context(paper, TILTED, U, lagged)
    rates = law.EvalTimeDerivatives(law.GetMyContextFromRoot(
        rigid_context)).CopyToVector()
    expected = paper.EvalTimeDerivatives(paper_context).CopyToVector()[12:]
    assert np.abs(expected).min() > 1  # every rotor is moving
    np.testing.assert_allclose(
        rates, np.multiply(params.rotor_thrust_gains, expected),
        rtol=1e-14, atol=0)
    np.testing.assert_array_equal(
        rigid.GetOutputPort("rotor_thrusts").Eval(rigid_context),
        paper.GetOutputPort("rotor_thrusts").Eval(paper_context))


# --- Forces and torques at hand-checkable states ----------------------------

def test_translational_acceleration():
    """At TILTED with unequal commanded thrusts, thrust gains and wind:
    the body origin (here the centre of mass) accelerates by the actual
    thrusts along body z over m, minus g, plus wind / m, in both plants
    (1e-9: the rigid body's finite differences)."""
    gains = [1.1, 0.9, 1.0, 1.05]
    wind = [0.3, -0.2, 0.1]  # N
    params = dataclasses.replace(NO_LAG, rotor_thrust_gains=gains,
                                 disturbance_force=wind)
    U = mixer_matrix(params) @ UNEQUAL_THRUSTS
    np.testing.assert_allclose(allocate_rotor_thrusts(U, params),
                               UNEQUAL_THRUSTS, rtol=1e-14)
    actual = np.multiply(gains, UNEQUAL_THRUSTS)
    expected = (body_rotation(*TILTED[QUADROTOR_ATTITUDE])[:, 2]
                * actual.sum() / params.mass - [0.0, 0.0, GRAVITY]
                + np.divide(wind, params.mass))
    for quadrotor in _both(params):
        context = _context(quadrotor, TILTED, U)
        np.testing.assert_allclose(
            quadrotor.GetOutputPort("rotor_thrusts").Eval(context), actual,
            rtol=1e-14)
        d = _state_rates(quadrotor, context)
        np.testing.assert_allclose(d[QUADROTOR_VELOCITY], expected,
                                   atol=1e-9)
        np.testing.assert_allclose(d[QUADROTOR_POSITION],
                                   TILTED[QUADROTOR_VELOCITY], atol=1e-9)


def test_rotor_thrust_gains():
    """Level, at rest, every rotor commanded (and lagged) at hover
    thrust h, gains [1.2, 1, 0.9, 1]: the actual thrusts are
    [1.2, 1, 0.9, 1] h, so U3 = L (F3 - F1) = -0.3 h L, U4 =
    k (F1 - F2 + F3 - F4) = 0.1 h k (the reaction torques scale with the
    thrusts), U2 = 0 and z_ddot = 4.1 h / m - g, in both plants. Level and
    at rest the Euler-angle accelerations are the body's angular ones, so
    the models agree here (1e-9)."""
    gains = [1.2, 1.0, 0.9, 1.0]
    params = dataclasses.replace(DEFAULT, rotor_thrust_gains=gains)
    h, L = HOVER_THRUST, params.arm_length
    k, (_, Iyy, Izz) = params.yaw_moment_coefficient, params.inertia
    for quadrotor in _both(params):
        context = _context(quadrotor, _state(), [4 * h, 0.0, 0.0, 0.0])
        np.testing.assert_allclose(
            quadrotor.GetOutputPort("rotor_thrusts").Eval(context),
            np.multiply(gains, h), rtol=1e-15)
        d = _state_rates(quadrotor, context)
        np.testing.assert_allclose(d[QUADROTOR_VELOCITY],
                                   [0.0, 0.0, 4.1 * h / params.mass - GRAVITY],
                                   atol=1e-9)
        np.testing.assert_allclose(d[EULER_ACCELERATIONS],
                                   [0.0, -0.3 * h * L / Iyy,
                                    0.1 * h * k / Izz], atol=1e-9)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_center_of_mass_offset(axis):
    """Level, at rest, equal thrusts T = 4 h (hover), the centre of mass c
    d = 1 cm off the body origin o, wind on. The thrust acts through o and
    turns the body about c with moment (o - c) x T z_B: c at +x d gives
    the pitch moment +d T (positive pitch tips +x, the heavy side, down),
    theta_ddot = d T / Iyy = 9.53 rad/s^2; c at +y d the roll moment -d T
    (+y down). The wind acts at c and turns nothing. The origin, on the
    rising side, accelerates by alpha x (o - c) = d^2 T / I = 0.095 m/s^2
    up on top of T / m - g + wind / m. 1e-9: finite differences."""
    d = 0.01  # m
    offset = [d, 0.0, 0.0] if axis == "x" else [0.0, d, 0.0]
    params = dataclasses.replace(DEFAULT, center_of_mass_offset=offset,
                                 disturbance_force=[0.5, -0.4, 0.3])
    T = 4 * HOVER_THRUST
    Ixx, Iyy, _ = params.inertia
    alpha = ([0.0, d * T / Iyy, 0.0] if axis == "x"
             else [-d * T / Ixx, 0.0, 0.0])
    assert np.abs(alpha).max() == pytest.approx(9.53, abs=0.01)
    lift = np.cross(alpha, -np.array(offset))  # alpha x (o - c)
    np.testing.assert_allclose(lift, [0.0, 0.0, d * d * T / Iyy],
                               atol=1e-15)
    expected = (np.array([0.0, 0.0, T / params.mass - GRAVITY])
                + np.divide(params.disturbance_force, params.mass) + lift)
    rates = _rates(RigidBodyQuadrotor(params), _state(),
                   [T, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(rates[EULER_ACCELERATIONS], alpha, atol=1e-9)
    np.testing.assert_allclose(rates[QUADROTOR_VELOCITY], expected,
                               atol=1e-9)


# --- Newton-Euler, where Eq. 2 parts ----------------------------------------

LARGE_TILT = dataclasses.replace(NO_LAG, inertia=[0.006, 0.008, 0.012])


def test_matches_newton_euler_at_large_tilt():
    """At TILTED (roll 0.9, pitch 0.6 rad; Euler rates 0.8, -0.6, 0.5
    rad/s) with unequal thrusts, gyroscopic term on, unequal inertias: the
    rigid body's derivatives are the hand-written Newton-Euler model's
    (1e-8). Eq. 2 takes Euler rates for body rates and body torques for
    torques on the Euler angles: it gives Euler-angle accelerations
    [14.3, -25.3, -0.05] rad/s^2 where Newton-Euler gives [-0.04, -15.9,
    -24.8] (measured: rolled 0.9 rad, the body's pitch torque turns it
    mostly in Euler yaw), a gap of [14.3, -9.4, 24.7] (part of it,
    about 0.1, the gyroscopic torques' opposite signs). The translation
    agrees (the same formula)."""
    p = LARGE_TILT
    U = mixer_matrix(p) @ UNEQUAL_THRUSTS
    rigid, paper = _both(p)
    expected = _newton_euler_rates(p, TILTED, UNEQUAL_THRUSTS)
    np.testing.assert_allclose(_rates(rigid, TILTED, U), expected,
                               atol=1e-8)
    eq2 = _rates(paper, TILTED, U)
    np.testing.assert_allclose(eq2[:9], expected[:9], atol=1e-12)
    gap = eq2[EULER_ACCELERATIONS] - expected[EULER_ACCELERATIONS]
    print(f"\nEq. 2 minus Newton-Euler Euler-angle accelerations: {gap}")
    np.testing.assert_allclose(gap, [14.3, -9.4, 24.7], atol=0.05)


def test_open_loop_flight_at_large_tilt():
    """0.3 s open loop from TILTED, constant unequal thrusts: the rigid
    body (RK3, accuracy 1e-10) follows the hand-written Newton-Euler model
    integrated by scipy (rtol 1e-11) to 1e-7; Eq. 2 from the same start
    ends 1.15 rad away in attitude, 0.056 m in position (measured)."""
    p = LARGE_TILT
    U = mixer_matrix(p) @ UNEQUAL_THRUSTS
    T = 0.3
    reference = solve_ivp(
        lambda t, x: _newton_euler_rates(p, x, UNEQUAL_THRUSTS), (0.0, T),
        TILTED, rtol=1e-11, atol=1e-12).y[:, -1]
    ends = {}
    for quadrotor in _both(p):
        simulator = Simulator(quadrotor)
        simulator.get_mutable_integrator().set_target_accuracy(1e-10)
        context = simulator.get_mutable_context()
        quadrotor.set_initial_state(context, TILTED)
        quadrotor.GetInputPort("control").FixValue(context, U)
        simulator.AdvanceTo(T)
        ends[type(quadrotor)] = quadrotor.GetOutputPort("state").Eval(
            context).copy()
    np.testing.assert_allclose(ends[RigidBodyQuadrotor], reference,
                               atol=1e-7)
    gap = np.abs(ends[QuadrotorPlant] - reference)
    print(f"\nEq. 2 after {T} s: attitude {gap[QUADROTOR_ATTITUDE].max():.3f}"
          f" rad, position {gap[QUADROTOR_POSITION].max():.3f} m away")
    assert gap[QUADROTOR_ATTITUDE].max() == pytest.approx(1.15, abs=0.01)
    assert gap[QUADROTOR_POSITION].max() == pytest.approx(0.056, abs=0.002)


# --- Agreement with Eq. 2 near hover ----------------------------------------

def test_agrees_with_eq2_at_small_tilt():
    """At a small tilt (0.05 rad) and small Euler rates (w = 0.1 rad/s),
    lag and gyroscopic term on, the rotors lagging behind a torque command
    (their thrusts give roll and pitch accelerations of -+4.9 rad/s^2):
    the translation is the same formula in both (1e-9); the Euler-angle
    accelerations differ by the Euler-rate kinematics, q_ddot =
    E^-1 (omega_dot - E_dot q_dot) against Eq. 2's omega_dot, so by at
    most |E^-1 - I| |q_ddot| + 2 w^2 = 0.051 * 4.9 + 0.02 = 0.27 rad/s^2
    (measured 0.23: the pitch acceleration's share sin(phi) / cos(theta)
    in yaw), plus 2 J_R |Omega_R| w / Ixx = 0.023 in roll and pitch: the
    two gyroscopic terms have opposite signs (Motors' docstring)."""
    phi, theta = 0.05, -0.04
    state = _state(rpy=(phi, theta, 0.03), v=(0.1, 0.0, -0.1),
                   rpy_dot=(0.1, -0.1, 0.05))
    lagged = [1.5, 1.8, 1.7, 1.6]
    U = [4 * HOVER_THRUST, 0.02, -0.03, 0.002]
    rigid, paper = (_rates(q, state, U, lagged) for q in _both(DEFAULT))
    np.testing.assert_allclose(rigid[:9], paper[:9], atol=1e-9)
    q_ddot = np.abs(paper[EULER_ACCELERATIONS]).max()
    assert q_ddot == pytest.approx(4.9, abs=0.05)
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    E = np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])
    tilt = np.linalg.norm(np.linalg.inv(E) - np.eye(3), np.inf)
    assert tilt == pytest.approx(0.051, abs=0.001)
    difference = np.abs(rigid - paper)[EULER_ACCELERATIONS].max()
    print(f"\nEuler-angle accelerations differ by {difference:.4f} rad/s^2")
    gyro = (2 * DEFAULT.rotor_inertia * abs(_signed_speed(DEFAULT, lagged))
            * 0.1 / DEFAULT.inertia[0])
    assert gyro == pytest.approx(0.023, abs=0.001)
    assert difference < tilt * q_ddot + 2 * 0.1**2 + gyro


def _fly_both_open_loop(params, rotor_perturbation_gain, times):
    """Both plants from hover under the same control, Eq. 1 of the rotor
    thrusts hover + G sin(w t + phase); returns (rigid, eq2) states at
    `times`."""
    builder = DiagramBuilder()
    rigid = builder.AddNamedSystem("rigid", RigidBodyQuadrotor(params))
    paper = builder.AddNamedSystem("paper", QuadrotorPlant(params))
    sine = builder.AddSystem(Sine(
        np.ones(5), 2 * np.pi * np.array([1.3, 1.7, 2.1, 2.9, 1.1]),
        np.array([0.0, 0.5, 1.0, 1.5, 0.3])))
    gain = builder.AddSystem(MatrixGain(rotor_perturbation_gain))
    hover = builder.AddSystem(ConstantVectorSource(np.full(4, HOVER_THRUST)))
    thrusts = builder.AddSystem(Adder(2, 4))
    mix = builder.AddSystem(MatrixGain(mixer_matrix(params)))
    builder.Connect(sine.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), thrusts.get_input_port(0))
    builder.Connect(hover.get_output_port(), thrusts.get_input_port(1))
    builder.Connect(thrusts.get_output_port(), mix.get_input_port())
    for quadrotor in (rigid, paper):
        builder.Connect(mix.get_output_port(),
                        quadrotor.GetInputPort("control"))
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    root = simulator.get_mutable_context()
    logs = ([], [])
    for t in times:
        simulator.AdvanceTo(t)
        for log, quadrotor in zip(logs, (rigid, paper)):
            log.append(quadrotor.GetOutputPort("state").Eval(
                quadrotor.GetMyContextFromRoot(root)).copy())
    return np.array(logs[0]), np.array(logs[1])


def test_agrees_with_eq2_in_open_loop_near_hover():
    """Lag on, gyroscopic term off, 1 s open loop from hover with +-1 %
    sinusoids on each rotor and a +-4 % yaw pattern: the two models agree
    within the bounds of the Eq. 2 body-rate approximation (see
    test_quadrotor_plant's cross-check with Drake's QuadrotorPlant:
    eps = a w with a the largest angle, w the largest rate; rates
    <= eps, angles <= eps T, velocity <= g eps T^2 / 2, position
    <= g eps T^3 / 6). Both use the same motor lag, driven by the same
    control. The gyroscopic terms have opposite signs (Motors' docstring)
    and are left out: with them on, the gap grows to 5.4e-3 rad/s,
    3.1e-3 rad, 1.3e-2 m/s, 3.4e-3 m (measured). With a <= 0.06 rad,
    w <= 0.15 rad/s (checked), eps = 9e-3 rad/s. Measured: 2.2e-3 rad/s,
    6.0e-4 rad, 2.7e-3 m/s, 7.7e-4 m, at least 4x inside."""
    gain = np.hstack([0.01 * HOVER_THRUST * np.eye(4),
                      0.04 * HOVER_THRUST * np.array([[1], [-1], [1], [-1]])])
    T = 1.0
    rigid, paper = _fly_both_open_loop(
        dataclasses.replace(DEFAULT, gyroscopic=False), gain,
        np.linspace(0.0, T, 51))
    a, w = 0.06, 0.15
    for x in (rigid, paper):
        assert np.abs(x[:, QUADROTOR_ATTITUDE]).max() < a
        assert np.abs(x[:, QUADROTOR_EULER_RATES]).max() < w
    assert np.all(np.abs(rigid[:, QUADROTOR_ATTITUDE]).max(axis=0) > 0.02)
    eps = a * w
    error = np.abs(rigid - paper).max(axis=0)
    print(f"\nrigid body vs Eq. 2, largest error: position "
          f"{error[QUADROTOR_POSITION].max():.2e} m, attitude "
          f"{error[QUADROTOR_ATTITUDE].max():.2e} rad, velocity "
          f"{error[QUADROTOR_VELOCITY].max():.2e} m/s, rates "
          f"{error[QUADROTOR_EULER_RATES].max():.2e} rad/s")
    assert error[QUADROTOR_POSITION].max() < GRAVITY * eps * T**3 / 6
    assert error[QUADROTOR_ATTITUDE].max() < eps * T
    assert error[QUADROTOR_VELOCITY].max() < GRAVITY * eps * T**2 / 2
    assert error[QUADROTOR_EULER_RATES].max() < eps


# --- Gyroscopic term --------------------------------------------------------

def _gyroscopic_part(params, state, U):
    """Each plant's Euler-angle accelerations with the gyroscopic term on
    minus those with it off."""
    on = [_rates(q, state, U)[EULER_ACCELERATIONS] for q in _both(params)]
    off = [_rates(q, state, U)[EULER_ACCELERATIONS] for q in _both(
        dataclasses.replace(params, gyroscopic=False))]
    return on[0] - off[0], on[1] - off[1]


def test_gyroscopic_term_opposes_eq2_plant():
    """Rotors 1, 3 at 2 N and 2, 4 at 1.5 N (Omega_R = 129.6 rad/s), level,
    body rates (0.3, -0.5, 0.7) rad/s: QuadrotorPlant's term (the paper's
    spin directions) gives the Euler-angle accelerations
    -J_R Omega_R theta_dot / Ixx = 0.278 and +J_R Omega_R phi_dot / Iyy =
    0.167 rad/s^2, nothing in yaw; the rigid body's torque
    +omega x (J_R Omega_R z_B) (the spins its reaction torques imply,
    test_angular_momentum_balance) gives their negatives (1e-8: finite
    differences). It once had the paper's sign. Tilted by a = 0.05 rad
    they part from that by O(a): the rigid body's torque is about the
    body axes and uses the body rates, Eq. 2's acts on the Euler angles
    with the Euler rates, so the gap is below
    a (0.28 + J_R Omega_R |q_dot| / Ixx) = 0.034 rad/s^2 (measured
    0.020)."""
    p = dataclasses.replace(NO_LAG, gyroscopic=True)
    F = np.array([2.0, 1.5, 2.0, 1.5])
    U = mixer_matrix(p) @ F
    omega_r = _signed_speed(p, F)
    assert omega_r == pytest.approx(129.6, abs=0.1)
    rates = (0.3, -0.5, 0.7)
    rigid, paper = _gyroscopic_part(p, _state(rpy_dot=rates), U)
    Ixx, Iyy, _ = p.inertia
    expected = [-p.rotor_inertia * omega_r * rates[1] / Ixx,
                p.rotor_inertia * omega_r * rates[0] / Iyy, 0.0]
    assert expected[0] == pytest.approx(0.278, abs=1e-3)
    np.testing.assert_allclose(paper, expected, atol=1e-12)
    np.testing.assert_allclose(rigid, -np.array(expected), atol=1e-8)
    rigid, paper = _gyroscopic_part(
        p, _state(rpy=(0.05, -0.05, 0.2), rpy_dot=rates), U)
    gap = np.abs(rigid + paper).max()
    print(f"\ngyroscopic term at 0.05 rad tilt: gap {gap:.4f} rad/s^2")
    assert gap < 0.05 * (0.278 + p.rotor_inertia * omega_r * 0.7 / Ixx)


# Rotor thrusts (N) with a large Omega_R (232.0 rad/s), which Eq. 1 maps to
# a control both mixers pass through.
SPINNING_THRUSTS = np.array([2.2, 1.0, 1.9, 1.4])


def test_angular_momentum_balance():
    """Body and rotors obey d/dt (I omega + h) = tau about the centre of
    mass (inertial frame): 0.3 s open loop from TILTED (unequal inertias,
    constant SPINNING_THRUSTS, no lag, so the rotor speeds are constant),
    the total angular momentum changes by the time integral of the
    external torques, sum r_i x F_i z_B plus the propellers' reaction
    torques (Simpson over 1 ms samples), to 1e-11 N m s (measured 1e-14).
    h = J_R sum_i s_i Omega_i z_B with each rotor's spin sign s_i
    opposite to its reaction torque's (a drag torque opposes the spin).
    With the paper's spin directions (the world's old gyroscopic torque,
    -omega x (J_R Omega_R z_B)) the balance missed by 7.5e-3 N m s
    (measured), 40 % of the change itself."""
    p = dataclasses.replace(LARGE_TILT, gyroscopic=True)
    U = mixer_matrix(p) @ SPINNING_THRUSTS
    np.testing.assert_allclose(allocate_rotor_thrusts(U, p),
                               SPINNING_THRUSTS, rtol=1e-14)
    speeds = np.sqrt(SPINNING_THRUSTS / p.thrust_coefficient)  # rad/s
    moments = np.array(rotor_moment_ratios(p)) * SPINNING_THRUSTS  # N m
    spins = -np.sign(moments)
    assert spins @ speeds == pytest.approx(-232.0, abs=0.1)
    h = p.rotor_inertia * spins @ speeds  # kg m^2/s, along z_B
    tau_B = sum(np.cross(r, [0.0, 0.0, F]) for r, F in zip(
        rotor_positions(p), SPINNING_THRUSTS)) + [0.0, 0.0, moments.sum()]
    quadrotor = RigidBodyQuadrotor(p)
    plant = quadrotor.plant
    simulator = Simulator(quadrotor)
    simulator.get_mutable_integrator().set_target_accuracy(1e-12)
    context = simulator.get_mutable_context()
    quadrotor.set_initial_state(context, TILTED)
    quadrotor.GetInputPort("control").FixValue(context, U)
    plant_context = plant.GetMyContextFromRoot(context)
    times = np.linspace(0.0, 0.3, 301)
    momenta, torques = [], []
    for t in times:
        simulator.AdvanceTo(t)
        R = plant.EvalBodyPoseInWorld(plant_context,
                                      quadrotor.body).rotation().matrix()
        omega = plant.EvalBodySpatialVelocityInWorld(
            plant_context, quadrotor.body).rotational()
        I_W = R @ np.diag(p.inertia) @ R.T
        momenta.append(I_W @ omega + h * R[:, 2])
        torques.append(R @ tau_B)
    change = momenta[-1] - momenta[0]
    impulse = simpson(np.array(torques), x=times, axis=0)
    print(f"\nangular momentum change {change}, residual {change - impulse}")
    np.testing.assert_allclose(change, impulse, rtol=0, atol=1e-11)
