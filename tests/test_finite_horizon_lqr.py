"""Finite-horizon LQR of Section 4.2: the Eq. 25 model and its
linearisation along a reference (Eq. 2 with a zero-order hold), the
Riccati recursion (constant and time-varying) against Drake's
FiniteHorizonLinearQuadraticRegulator and scipy's DARE, the
TranslationalDynamics system, and the FiniteHorizonLqr system (ports,
gain schedule for both LQR models and both solvers, signs, limits,
feed-forward pass-through, the cancellation of the Smith predictor's
disturbance, sample-and-hold at the link rate with the preview)."""

import dataclasses
import functools

import numpy as np
import pytest
import scipy.linalg
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw, RollPitchYaw_
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.framework import (
    DiagramBuilder,
    LeafSystem_,
    PortDataType,
)
from pydrake.systems.primitives import (
    ConstantValueSource,
    ConstantVectorSource,
    LinearSystem,
    TrajectorySource,
)
from pydrake.systems.scalar_conversion import TemplateSystem
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.control.finite_horizon_lqr import (
    FiniteHorizonLqr,
    TranslationalDynamics,
    drake_gains,
    drake_reference_gains,
    infinite_horizon_gain,
    riccati_gains,
    translational_model,
)
from quadbat_drake.estimators.ball_tracker import crossing_prediction
from quadbat_drake.planning.batting_plan import plan_batting
from quadbat_drake.planning.batting_planner import crossing_from_prediction
from quadbat_drake.control.subspace_lqr import PRESETS, SubspaceLqrParams
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.quadrotor_model import (
    translational_acceleration,
    translational_input_jacobian,
)
from quadbat_drake.scenario import (
    GRAVITY,
    Scenario,
    thrust_band,
)
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    COMMAND_DERIVATIVES,
    COMMAND_INPUTS,
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    REFERENCE_W_PERP,
    Command,
    Disturbance,
    QuadrotorState,
    size,
    zeros,
)

DT = 0.02  # s, the 50 Hz link
MASS = 0.68  # kg
RATE = 50.0  # Hz
HORIZON = 1.0  # s -> 50 steps
SCENARIO = Scenario()
QUAD = SCENARIO.quadrotor
GAINS = SCENARIO.controller  # the default preset: lqr_model "reference"
HOVER_GAINS = dataclasses.replace(GAINS, lqr_model="hover")  # Eq. 25
HOVER = QUAD.mass * GRAVITY


@functools.cache
def _batting_plan():
    """The default scenario's throw, planned from rest at the initial
    position at t = 0: (batting time T (s), the Reference). Its nominal
    attitude is far from level and its thrust far from m g (measured: roll
    up to 0.33 rad, thrust 5.9 to 8.2 N), so linearising along it is not
    linearising at hover."""
    throw = np.concatenate([SCENARIO.ball.initial_position,
                            SCENARIO.ball.initial_velocity])
    crossing = crossing_from_prediction(crossing_prediction(
        throw, np.zeros((6, 6)), 0.0, SCENARIO.batting.height, SCENARIO.ball))
    start = np.zeros((5, 3))
    start[0] = QUAD.initial_position
    terminal, reference, _ = plan_batting(SCENARIO, time=0.0, start=start,
                                          crossing=crossing)
    return terminal.time, reference


def _weights(preset):
    p = PRESETS[preset]
    return np.diag(p["q_diagonal"]), np.diag(p["r_diagonal"])


def _eq25_by_hand(dt, m):
    """Eq. 25 with the columns in the order [U1 - m g, phi, theta]."""
    g = GRAVITY
    A = np.array([[1, dt, 0, 0, 0, 0],
                  [0, 1, 0, 0, 0, 0],
                  [0, 0, 1, dt, 0, 0],
                  [0, 0, 0, 1, 0, 0],
                  [0, 0, 0, 0, 1, dt],
                  [0, 0, 0, 0, 0, 1]], dtype=float)
    B = np.array([[0, 0, g * dt**2 / 2],
                  [0, 0, g * dt],
                  [0, -g * dt**2 / 2, 0],
                  [0, -g * dt, 0],
                  [dt**2 / (2 * m), 0, 0],
                  [dt / m, 0, 0]])
    return A, B


def _rel_error(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("dt, m", [(0.02, 0.68), (0.005, 1.3)])
def test_translational_model_is_eq25_and_exact_zoh(dt, m):
    """A, B equal Eq. 25 (x rows driven by +g theta in column 2, y rows by
    -g phi in column 1, z by 1/m in column 0) and the exact zero-order-hold
    discretisation of Eq. 3's continuous model (expm of the augmented
    matrix); both are the same polynomial in dt, so 1e-12."""
    A, B = translational_model(dt, m)
    A_hand, B_hand = _eq25_by_hand(dt, m)
    np.testing.assert_allclose(A, A_hand, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, B_hand, rtol=0, atol=1e-12)

    # Eq. 3: x_ddot = g theta, y_ddot = -g phi, z_ddot = (U1 - m g)/m.
    Ac = np.zeros((6, 6))
    Ac[0, 1] = Ac[2, 3] = Ac[4, 5] = 1.0
    Bc = np.zeros((6, 3))
    Bc[1, 2], Bc[3, 1], Bc[5, 0] = GRAVITY, -GRAVITY, 1.0 / m
    augmented = np.zeros((9, 9))
    augmented[:6, :6], augmented[:6, 6:] = Ac, Bc
    zoh = scipy.linalg.expm(augmented * dt)
    np.testing.assert_allclose(A, zoh[:6, :6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, zoh[:6, 6:], rtol=0, atol=1e-12)


def _eq2_acceleration(v, mass):
    """Eq. 2's translation written out independently: U1 / m along the
    body z axis of Drake's RollPitchYaw(phi, theta, 0), minus gravity."""
    U1, phi, theta = v
    body_z = RollPitchYaw_[type(U1)](phi, theta, 0.0 * phi) \
        .ToRotationMatrix().matrix()[:, 2]
    return U1 / mass * body_z - np.array([0.0, 0.0, GRAVITY])


def _zoh(dt, jacobian):
    """The exact zero-order hold of the double integrators driven by
    `jacobian` (d accel / d v, 3x3): expm of the augmented matrix, in the
    w_perp order."""
    Ac = np.zeros((6, 6))
    Ac[0, 1] = Ac[2, 3] = Ac[4, 5] = 1.0
    Bc = np.zeros((6, 3))
    Bc[[1, 3, 5]] = jacobian
    augmented = np.zeros((9, 9))
    augmented[:6, :6], augmented[:6, 6:] = Ac, Bc
    zoh = scipy.linalg.expm(augmented * dt)
    return zoh[:6, :6], zoh[:6, 6:]


# Nominal [U1 (N), phi, theta (rad)] away from hover: the first is about
# the batting plan's most tilted instant, the others are steeper still.
TILTED = [[7.5, 0.35, -0.15], [5.2, -0.3, 0.4], [9.0, 0.8, -0.6]]


@pytest.mark.parametrize("dt, m", [(0.02, 0.68), (0.005, 1.3), (0.02, 0.1)])
def test_translational_model_at_hover_nominal_is_eq25(dt, m):
    """The hover nominal [m g, 0, 0] given explicitly is the unset (hover)
    model bit for bit, and both are Eq. 25 up to the order of one
    multiplication (dt (1/m) against dt/m: 1e-15 relative; A and every
    zero of Eq. 25 exact)."""
    A, B = translational_model(dt, m, [m * GRAVITY, 0.0, 0.0])
    A_unset, B_unset = translational_model(dt, m)
    np.testing.assert_array_equal(A, A_unset)
    np.testing.assert_array_equal(B, B_unset)
    A_hand, B_hand = _eq25_by_hand(dt, m)
    np.testing.assert_array_equal(A, A_hand)
    np.testing.assert_allclose(B, B_hand, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(B == 0, B_hand == 0)


@pytest.mark.parametrize("nominal", TILTED)
def test_translational_model_along_tilted_nominal_is_zoh_of_jacobian(
        nominal):
    """Along a tilted nominal, A is still Eq. 25's (the translation is a
    double integrator whatever the input) and B is the exact zero-order
    hold of translational_input_jacobian (expm, 1e-12), which is the
    derivative of the independent _eq2_acceleration (central differences,
    h = 1e-6: truncation ~h^2 |a| ~ 1e-11, rounding 1e-16 |a| / h ~ 1e-9;
    bound 1e-8). B is not Eq. 25's: tilt couples the channels."""
    A, B = translational_model(DT, MASS, nominal)
    J = translational_input_jacobian(*nominal, MASS)
    A_zoh, B_zoh = _zoh(DT, J)
    np.testing.assert_allclose(A, A_zoh, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, B_zoh, rtol=0, atol=1e-12)
    h = 1e-6
    nominal = np.asarray(nominal, dtype=float)
    numeric = np.column_stack([
        (_eq2_acceleration(nominal + h * e, MASS)
         - _eq2_acceleration(nominal - h * e, MASS)) / (2 * h)
        for e in np.eye(3)])
    np.testing.assert_allclose(J, numeric, rtol=0, atol=1e-8)
    assert np.abs(B - _eq25_by_hand(DT, MASS)[1]).max() > 1e-3


def test_translational_model_stacks_nominal_inputs():
    """Nominal inputs of shape (N, 3) (the batting plan's, one per link
    step) give A (N, 6, 6) and B (N, 6, 3) whose every slice is the model
    for that one nominal, bit for bit."""
    batting_time, reference = _batting_plan()
    times = np.arange(0.0, batting_time, DT)
    nominal = reference.nominal_inputs(times)
    A, B = translational_model(DT, MASS, nominal)
    assert A.shape == (len(times), 6, 6) and B.shape == (len(times), 6, 3)
    for k in range(len(times)):
        A_k, B_k = translational_model(DT, MASS, nominal[k])
        np.testing.assert_array_equal(A[k], A_k)
        np.testing.assert_array_equal(B[k], B_k)


def _update(system, context, w, v):
    """One discrete update of a TranslationalDynamics-like system."""
    context.SetDiscreteState(w)
    system.get_input_port().FixValue(context, v)
    return system.EvalUniquePeriodicDiscreteUpdate(context).get_vector(
        0).CopyToVector()


@pytest.mark.parametrize("nominal", [[HOVER, 0.0, 0.0]] + TILTED)
def test_translational_dynamics_update_matches_model(nominal):
    """TranslationalDynamics (float) steps w_perp exactly as a constant
    acceleration held over dt, the acceleration being the independent
    _eq2_acceleration (1e-12); and its finite-difference Jacobians at the
    nominal are translational_model's A (the update is linear in w: 1e-9,
    rounding over h = 1e-4) and B (central differences in v, h = 1e-6:
    truncation ~1e-13, rounding 1e-16 |w| / h ~ 1e-10; bound 1e-8)."""
    system = TranslationalDynamics(DT, MASS)
    context = system.CreateDefaultContext()
    timing = system.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == DT
    nominal = np.asarray(nominal, dtype=float)
    w = np.array([0.3, -1.2, 0.1, 0.8, 0.4, 2.5])
    a = _eq2_acceleration(nominal, MASS)
    expected = w.copy()
    expected[[0, 2, 4]] += w[[1, 3, 5]] * DT + a * DT**2 / 2
    expected[[1, 3, 5]] += a * DT
    np.testing.assert_allclose(_update(system, context, w, nominal),
                               expected, rtol=0, atol=1e-12)
    A, B = translational_model(DT, MASS, nominal)
    h = 1e-4
    A_fd = np.column_stack([
        (_update(system, context, w + h * e, nominal)
         - _update(system, context, w - h * e, nominal)) / (2 * h)
        for e in np.eye(6)])
    np.testing.assert_allclose(A_fd, A, rtol=0, atol=1e-9)
    h = 1e-6
    B_fd = np.column_stack([
        (_update(system, context, w, nominal + h * e)
         - _update(system, context, w, nominal - h * e)) / (2 * h)
        for e in np.eye(3)])
    np.testing.assert_allclose(B_fd, B, rtol=0, atol=1e-8)


def test_riccati_shapes_and_cost_to_go():
    """K is (N, m, n), P is (N + 1, n, n) with P[N] = Qf; every P[k] is
    symmetric positive definite and at least Q (cost-to-go never below the
    stage cost)."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights("default")
    Qf = 10.0 * Q
    K, P = riccati_gains(A, B, Q, R, Qf, 60)
    assert K.shape == (60, 3, 6)
    assert P.shape == (61, 6, 6)
    np.testing.assert_array_equal(P[60], Qf)
    for Pk in P:
        np.testing.assert_allclose(Pk, Pk.T, rtol=0,
                                   atol=1e-12 * np.abs(Pk).max())
        assert np.linalg.eigvalsh(Pk).min() > 0
        assert np.linalg.eigvalsh(Pk - Q).min() > -1e-9 * np.abs(Pk).max()
    # The gains really change over the horizon (Qf != stationary P).
    assert _rel_error(K[-1], K[0]) > 0.05


def _drake_by_hand(A, B, Q, R, Qf, N, dt):
    """Drake's finite-horizon LQR on the discrete LinearSystem of Eq. 25,
    built here independently of the module; returns K (N, m, n) and the
    cost-to-go S (N, n, n) at the sample times."""
    n, m = B.shape
    system = LinearSystem(A, B, np.eye(n), np.zeros((n, m)), dt)
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, np.zeros(m))
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    result = FiniteHorizonLinearQuadraticRegulator(
        system, context, 0.0, N * dt, Q, R, options)
    K = np.array([result.K.value(k * dt) for k in range(N)])
    S = np.array([result.S.value(k * dt) for k in range(N)])
    return K, S


@pytest.mark.parametrize("preset", ["paper", "default"])
@pytest.mark.parametrize("terminal_weight", [1.0, 10.0])
def test_riccati_matches_drake_finite_horizon_lqr(preset, terminal_weight):
    """The hand-written recursion (K_k from P_{k+1}) equals Drake's
    discrete FiniteHorizonLinearQuadraticRegulator at every one of N = 60
    steps, both through the module's drake_gains and through a Drake call
    built here; the cost-to-go matches too. Same algebra, different code:
    relative error 1e-9."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights(preset)
    Qf = terminal_weight * Q
    N = 60
    K, P = riccati_gains(A, B, Q, R, Qf, N)
    K_drake, S_drake = _drake_by_hand(A, B, Q, R, Qf, N, DT)
    for k in range(N):
        assert _rel_error(K[k], K_drake[k]) < 1e-9, k
        assert _rel_error(P[k], S_drake[k]) < 1e-9, k
    K_module = drake_gains(A, B, Q, R, Qf, N, DT)
    assert K_module.shape == K.shape
    for k in range(N):
        assert _rel_error(K[k], K_module[k]) < 1e-9, k


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_long_horizon_converges_to_dare_gain(preset):
    """With N = 1000 steps (20 s) the first gain is the stationary one from
    scipy.linalg.solve_discrete_are (the closed loop contracts the
    terminal-weight transient by far more than 1e-9 over 1000 steps), and
    infinite_horizon_gain returns that same gain; relative error 1e-9."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights(preset)
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K_dare = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    K, _ = riccati_gains(A, B, Q, R, 10.0 * Q, 1000)
    assert _rel_error(K[0], K_dare) < 1e-9
    assert _rel_error(infinite_horizon_gain(A, B, Q, R), K_dare) < 1e-9


@TemplateSystem.define("Eq2Translation_", T_list=[float, AutoDiffXd])
def Eq2Translation_(T):

    class Impl(LeafSystem_[T]):
        """w_perp[k+1] under v = [U1, phi, theta] held over dt, written
        here independently of the module (Drake's RollPitchYaw for the
        thrust direction), convertible to AutoDiffXd so that Drake's LQR
        can linearise it."""

        def _construct(self, dt=DT, mass=MASS, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.dt, self.mass = dt, mass
            self.DeclareVectorInputPort("v", 3)
            self.DeclareDiscreteState(6)
            self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.dt, other.mass, converter=converter)

        def _update(self, context, discrete_state):
            w = context.get_discrete_state_vector().CopyToVector()
            a = _eq2_acceleration(self.get_input_port().Eval(context),
                                  self.mass)
            p, v = w[[0, 2, 4]], w[[1, 3, 5]]
            nxt = np.ravel(np.column_stack(
                [p + v * self.dt + a * self.dt**2 / 2, v + a * self.dt]))
            discrete_state.get_mutable_vector().SetFromVector(nxt)

    return Impl


def _drake_along(reference, times, Q, R, Qf, dt=DT, mass=MASS):
    """Drake's discrete FiniteHorizonLinearQuadraticRegulator on
    Eq2Translation_ with the time-varying nominal trajectories options.x0
    (the reference's w_perp) and options.u0 (its nominal [U1, phi,
    theta]) at `times` and one step beyond, built here; returns K (N, m,
    n) and the cost-to-go S (N, n, n) at `times`. Drake wants the horizon
    to start on the system's sample grid (offset 0), so the nominal
    trajectories are laid on the grid from 0 (the system is time
    invariant)."""
    grid = np.append(times, times[-1] + dt)
    local = dt * np.arange(len(grid))
    system = Eq2Translation_[None](dt, mass)
    context = system.CreateDefaultContext()
    inputs = reference.nominal_inputs(grid).T
    system.get_input_port().FixValue(context, inputs[:, 0])
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    options.x0 = PiecewisePolynomial.FirstOrderHold(local, np.array(
        [reference.output_vector(t)[REFERENCE_W_PERP] for t in grid]).T)
    options.u0 = PiecewisePolynomial.FirstOrderHold(local, inputs)
    result = FiniteHorizonLinearQuadraticRegulator(
        system, context, local[0], local[-1], Q, R, options)
    return (np.array([result.K.value(t) for t in local[:-1]]),
            np.array([result.S.value(t) for t in local[:-1]]))


def _plan_weights(preset):
    Q, R = _weights(preset)
    return Q, R, PRESETS[preset]["terminal_weight"] * Q


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_time_varying_riccati_matches_drake_along_batting_reference(preset):
    """riccati_gains with A (N, 6, 6) and B (N, 6, 3) from
    translational_model along the batting plan's nominal inputs (one per
    link step up to the batting time, N = 59) equals Drake's discrete
    FiniteHorizonLinearQuadraticRegulator linearising the independent
    Eq2Translation_ about the same reference (options.x0, options.u0) at
    every step: gains and cost-to-go within 1e-9 relative (measured 3e-14:
    the same algebra). Not a hover problem in disguise: the hover gains
    differ from these by more than 10 %."""
    batting_time, reference = _batting_plan()
    times = np.arange(0.0, batting_time, DT)
    N = len(times)
    Q, R, Qf = _plan_weights(preset)
    A, B = translational_model(DT, MASS, reference.nominal_inputs(times))
    K, P = riccati_gains(A, B, Q, R, Qf, N)
    assert K.shape == (N, 3, 6) and P.shape == (N + 1, 6, 6)
    np.testing.assert_array_equal(P[N], Qf)
    K_drake, S_drake = _drake_along(reference, times, Q, R, Qf)
    for k in range(N):
        assert _rel_error(K[k], K_drake[k]) < 1e-9, k
        assert _rel_error(P[k], S_drake[k]) < 1e-9, k
    A0, B0 = _eq25_by_hand(DT, MASS)
    K_hover, _ = riccati_gains(A0, B0, Q, R, Qf, N)
    assert max(_rel_error(K_hover[k], K[k]) for k in range(N)) > 0.1


def test_time_varying_riccati_with_constant_stack_is_constant_riccati():
    """A and B stacked N times (the same system at every step) give the
    constant recursion's K and P bit for bit."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights("default")
    N = 30
    K, P = riccati_gains(A, B, Q, R, 10.0 * Q, N)
    K_stack, P_stack = riccati_gains(np.repeat(A[None], N, axis=0),
                                     np.repeat(B[None], N, axis=0),
                                     Q, R, 10.0 * Q, N)
    np.testing.assert_array_equal(K_stack, K)
    np.testing.assert_array_equal(P_stack, P)


@pytest.mark.parametrize("preset", ["paper", "default"])
@pytest.mark.parametrize("start", [
    pytest.param(0.0, id="from-0"),
    pytest.param(0.53, id="from-0.53")])
def test_drake_reference_gains_match_riccati_along_batting_reference(
        preset, start):
    """The module's drake_reference_gains (Drake's LQR on
    TranslationalDynamics with options.x0, options.u0 along the
    Reference) gives the time-varying Riccati gains of the test above at
    every step, from the plan's start or from between two link samples,
    relative error 1e-9."""
    batting_time, reference = _batting_plan()
    times = np.arange(start, batting_time, DT)
    Q, R, Qf = _plan_weights(preset)
    A, B = translational_model(DT, MASS, reference.nominal_inputs(times))
    K, _ = riccati_gains(A, B, Q, R, Qf, len(times))
    K_module = drake_reference_gains(reference, times, DT, MASS, Q, R, Qf)
    assert K_module.shape == K.shape
    for k in range(len(times)):
        assert _rel_error(K_module[k], K[k]) < 1e-9, k


def _lqr(controller=GAINS, rate=RATE, preview=0.0):
    return FiniteHorizonLqr(QUAD, controller, rate=rate,
                            max_horizon=HORIZON, preview=preview)


def _module_gains(controller=HOVER_GAINS, rate=RATE):
    """The recursion run here on Eq. 25 with the controller's weights."""
    A, B = _eq25_by_hand(1.0 / rate, QUAD.mass)
    Q = np.diag(controller.q_diagonal)
    R = np.diag(controller.r_diagonal)
    N = int(round(HORIZON * rate))
    K, _ = riccati_gains(A, B, Q, R, controller.terminal_weight * Q, N)
    return K, infinite_horizon_gain(A, B, Q, R), N


def _controller_weights(controller):
    Q = np.diag(controller.q_diagonal)
    return Q, np.diag(controller.r_diagonal), controller.terminal_weight * Q


def test_structure():
    """Ports by name and size (the trajectory abstract, for the planner's
    Reference; the Smith predictor's disturbance, the Disturbance layout,
    which may stay unconnected), a command of 7 (the Command layout), one
    discrete
    group holding hover thrust, level attitude and no feed-forward at
    start, and one periodic update at the link rate."""
    lqr = _lqr()
    sizes = {"quadrotor_state": 12, "reference": 8,
             "feedforward": size(Command), "time_to_go": 1,
             "disturbance": size(Disturbance)}
    assert size(Disturbance) == 3
    assert lqr.num_input_ports() == len(sizes) + 1
    for name, length in sizes.items():
        assert lqr.GetInputPort(name).size() == length
    trajectory = lqr.GetInputPort("trajectory")
    assert trajectory.get_data_type() == PortDataType.kAbstractValued
    context = lqr.CreateDefaultContext()
    trajectory.FixValue(context, AbstractValue.Make(_batting_plan()[1]))
    assert lqr.num_output_ports() == 1
    assert lqr.GetOutputPort("command").size() == size(Command)
    assert lqr.num_continuous_states() == 0
    assert lqr.num_discrete_state_groups() == 1
    np.testing.assert_array_equal(
        lqr.GetOutputPort("command").Eval(context),
        [HOVER, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    timing = lqr.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == pytest.approx(1.0 / RATE)
    assert timing.offset_sec() == 0.0


@pytest.mark.parametrize("time_to_go, steps", [
    (0.06, 3),  # on a multiple of dt (0.06 / 0.02 rounds below 3)
    (0.06 + 1e-6, 4),  # just above it: one more step
    (0.05, 3),  # between samples: rounds up
    (0.02, 1),
    (0.001, 1),
    (1e-15, 1),  # rounding residue of T - t at the batting time
    (0.4, 20),
    (1.0, 50),  # the whole horizon
    (5.0, 50),  # beyond it: the first gain
])
def test_gain_schedule(time_to_go, steps):
    """lqr_model "hover" (the old behaviour, the paper's Eq. 25):
    gain(time_to_go) is the recursion's K[N - ceil(time_to_go / dt)]
    (exactly the same arithmetic, so 1e-12), and never the stationary gain
    while time_to_go > 0."""
    K, K_stationary, N = _module_gains()
    lqr = _lqr(HOVER_GAINS)
    np.testing.assert_allclose(lqr.gain(time_to_go), K[N - steps],
                               rtol=1e-12, atol=1e-12)
    if steps < 20:  # near the end the gains differ from the stationary
        assert _rel_error(lqr.gain(time_to_go), K_stationary) > 1e-3


@pytest.mark.parametrize("time_to_go, now", [(0.4, 0.0), (0.06, 1.1)])
def test_hover_model_ignores_the_trajectory(time_to_go, now):
    """With lqr_model "hover" the gain does not depend on the trajectory:
    along the tilted batting plan it is the Eq. 25 table's, bit for bit."""
    lqr = _lqr(HOVER_GAINS)
    np.testing.assert_array_equal(
        lqr.gain(time_to_go, _batting_plan()[1], now), lqr.gain(time_to_go))


@pytest.mark.parametrize("controller", [HOVER_GAINS, GAINS])
@pytest.mark.parametrize("time_to_go", [0.0, -1.0, -1e-12])
def test_stationary_gain_when_not_batting(controller, time_to_go):
    """time_to_go <= 0 (hover, return) uses the DARE gain of Eq. 25,
    whichever the LQR model and whatever the trajectory."""
    _, K_stationary, _ = _module_gains(controller)
    # atol: the entries that are zero in exact arithmetic come out of the
    # DARE at about 1e-12 (gains up to 27).
    np.testing.assert_allclose(
        _lqr(controller).gain(time_to_go, _batting_plan()[1], 0.3),
        K_stationary, rtol=1e-12, atol=1e-10)


# (time_to_go, now) along the batting plan (T = 1.18 s): from the plan's
# start, from between two link samples half-way, near the end (3 steps),
# at the rounding residue of the batting time (1 step).
ALONG_PLAN = [(None, 0.0), (None, 0.53), (0.05, -0.05), (1e-15, 0.0)]


def _along_plan(case):
    """(time_to_go, now) for an ALONG_PLAN entry: None = to the batting
    time; a negative `now` counts from the batting time."""
    batting_time, _ = _batting_plan()
    time_to_go, now = case
    if now < 0 or time_to_go == 1e-15:
        now += batting_time
    if time_to_go is None:
        time_to_go = batting_time - now
    return time_to_go, now


def _unit_body_z(nominal):
    """The racket normal (body z) at nominal [U1, phi, theta], yaw 0."""
    return RollPitchYaw(nominal[1], nominal[2], 0.0).ToRotationMatrix() \
        .matrix()[:, 2]


@pytest.mark.parametrize("weight", [0.01, 0.3, 1.0])
@pytest.mark.parametrize("nominal", [[HOVER, 0.0, 0.0]] + TILTED)
def test_terminal_cost_weighs_the_racket_normal_velocity(nominal, weight):
    """The reference model's Qf at the batting time (terminal_cost of the
    nominal there): the position entries are terminal_weight Q's; a
    velocity error along the racket normal (body z at the nominal
    attitude) costs what terminal_weight Q charges for it, one across the
    normal `tangential_velocity_weight` times that (the frictionless
    impact does not see it), and the two do not mix; Qf is symmetric
    positive semi-definite. At weight 1 it is terminal_weight Q itself.
    1e-12: rounding."""
    controller = dataclasses.replace(GAINS,
                                     tangential_velocity_weight=weight)
    Qf = _lqr(controller).terminal_cost(np.asarray(nominal))
    Q, _, Qf_plain = _controller_weights(controller)
    position, velocity = [0, 2, 4], [1, 3, 5]
    np.testing.assert_array_equal(Qf[np.ix_(position, position)],
                                  Qf_plain[np.ix_(position, position)])
    np.testing.assert_array_equal(Qf[np.ix_(position, velocity)], 0.0)
    # The presets weigh the three velocities alike: q_v.
    q_v = Qf_plain[1, 1]
    assert np.all(np.diag(Qf_plain)[velocity] == q_v)
    normal = _unit_body_z(nominal)
    across = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9
                      else [0.0, 1.0, 0.0])
    across /= np.linalg.norm(across)
    V = Qf[np.ix_(velocity, velocity)]
    assert normal @ V @ normal == pytest.approx(q_v, rel=1e-12)
    assert across @ V @ across == pytest.approx(weight * q_v, rel=1e-12)
    assert abs(normal @ V @ across) < 1e-12 * q_v
    np.testing.assert_allclose(Qf, Qf.T, rtol=0, atol=1e-12 * q_v)
    assert np.linalg.eigvalsh(Qf).min() > -1e-12 * q_v
    if weight == 1.0:
        np.testing.assert_allclose(Qf, Qf_plain, rtol=0, atol=1e-12 * q_v)


def _reference_model_drake_gain(controller, reference, time_to_go, now):
    """The first gain of Drake's LQR (_drake_along) for the reference
    model: the ceil(time_to_go / dt) steps left from `now`, Qf the
    terminal cost of the nominal at the step after the last."""
    steps = FiniteHorizonLqr.steps_left(time_to_go, DT)
    times = now + DT * np.arange(steps)
    Q, R, _ = _controller_weights(controller)
    Qf = _lqr(controller).terminal_cost(
        reference.nominal_inputs([now + steps * DT])[0])
    return _drake_along(reference, times, Q, R, Qf)[0][0]


@pytest.mark.parametrize("weight", [0.01, 1.0])
@pytest.mark.parametrize("case", ALONG_PLAN)
def test_reference_model_gain_is_drakes_along_the_trajectory(case, weight):
    """lqr_model "reference" (the default preset): gain(time_to_go,
    trajectory, now) is the first gain of Drake's finite-horizon LQR on
    the independent Eq2Translation_ linearised along the trajectory at
    now, now + dt, ... for the ceil(time_to_go / dt) steps left, with the
    controller's Q, R and the terminal cost at the batting step (plain
    terminal_weight Q at tangential weight 1); relative error 1e-9. Where
    the plan is tilted it is not the hover gain (more than 1 % off)."""
    time_to_go, now = _along_plan(case)
    _, reference = _batting_plan()
    controller = dataclasses.replace(GAINS,
                                     tangential_velocity_weight=weight)
    gain = _lqr(controller).gain(time_to_go, reference, now)
    K_drake = _reference_model_drake_gain(controller, reference, time_to_go,
                                          now)
    assert _rel_error(gain, K_drake) < 1e-9
    hover = _lqr(dataclasses.replace(controller, lqr_model="hover"))
    assert _rel_error(gain, hover.gain(time_to_go)) > 0.01


def test_reference_model_ticks_along_one_plan_reuse_its_recursion():
    """Ticks dt apart on one trajectory (the LQR's 50 Hz along a plan)
    take the gains of the first tick's recursion: each equals a fresh
    LQR's gain at that tick (relative 1e-12: the same recursion on the
    same grid); another trajectory object is solved afresh."""
    T, reference = _batting_plan()
    lqr = _lqr()
    now = 0.3
    first = lqr.gain(T - now, reference, now)
    memo = lqr._plan_gains
    for k in range(1, 6):
        t = now + k * DT
        np.testing.assert_allclose(lqr.gain(T - t, reference, t),
                                   _lqr().gain(T - t, reference, t),
                                   rtol=1e-12, atol=1e-12)
        assert lqr._plan_gains is memo
    replanned = dataclasses.replace(reference)
    np.testing.assert_allclose(lqr.gain(T - now, replanned, now), first,
                               rtol=1e-12, atol=1e-12)
    assert lqr._plan_gains[0] is replanned


@pytest.mark.parametrize("time_to_go", [0.02, 0.3, 1.0])
def test_reference_model_along_hover_is_the_hover_model(time_to_go):
    """Along a hover reference the reference model's nominal is [m g, 0,
    0] at every step, so with tangential weight 1 its gain is Eq. 25's
    (1e-12: m g through the flat outputs may differ in the last bit).
    With the default weight (0.01) the horizontal velocity at the end
    (across the level racket's normal) is barely weighed, and the gain
    differs within reach of the batting time, most near it (measured with
    the default preset's P_N = Q, R = diag(0.01, 30, 30): 2.4e-3 one step
    before, 2.1e-4 at 0.3 s); over a 1 s horizon that has faded (3.9e-5)."""
    trajectory = hover_reference(QUAD.initial_position, 0.0, QUAD.mass)
    plain = dataclasses.replace(GAINS, tangential_velocity_weight=1.0)
    hover = _lqr(dataclasses.replace(plain, lqr_model="hover"))
    np.testing.assert_allclose(
        _lqr(plain).gain(time_to_go, trajectory, 0.2),
        hover.gain(time_to_go), rtol=1e-12, atol=1e-12)
    difference = _rel_error(_lqr(GAINS).gain(time_to_go, trajectory, 0.2),
                            hover.gain(time_to_go))
    assert difference > {0.02: 1e-3, 0.3: 1e-4, 1.0: 1e-5}[time_to_go]


def _quad_state(position=(0.2, -0.1, 0.5), velocity=(0.3, 0.1, -0.2)):
    state = np.zeros(size(QuadrotorState))
    state[QUADROTOR_POSITION], state[QUADROTOR_VELOCITY] = position, velocity
    # Attitude and rates are not w_perp: the LQR must ignore them.
    state[QUADROTOR_ATTITUDE] = (0.05, -0.04, 0.02)
    state[QUADROTOR_EULER_RATES] = (0.3, 0.2, -0.1)
    return state


def _reference_for(state, phi=0.23, theta=0.17):
    """The reference (ReferenceState) that the quadrotor state tracks
    exactly. Its attitude entries are deliberately unlike the feed-forward
    attitude used in the tests (FEEDFORWARD): the LQR must not read
    them."""
    q = QuadrotorState(state)
    return np.array([q.x, q.x_dot, q.y, q.y_dot, q.z, q.z_dot, phi, theta])


# A feed-forward (the Command layout) at hover thrust.
FEEDFORWARD = np.array([HOVER, 0.1, -0.05, 0.4, -0.3, 6.0, -4.0])

# (controller, time_to_go, trajectory, now) for the command tests: the
# hover model batting and not, the reference model batting along the plan.
MODES = [
    pytest.param(HOVER_GAINS, 0.3, None, 0.0, id="hover-batting"),
    pytest.param(HOVER_GAINS, -1.0, None, 0.0, id="hover-stationary"),
    pytest.param(GAINS, 0.3, "plan", 0.8, id="reference-batting"),
]


def _trajectory(trajectory):
    return _batting_plan()[1] if trajectory == "plan" else trajectory


@pytest.mark.parametrize("controller, time_to_go, trajectory, now", MODES)
def test_zero_error_passes_feedforward(controller, time_to_go, trajectory,
                                       now):
    """With no w_perp error the command is the feedforward vector itself
    (thrust, attitude, rates and accelerations), whatever the gain; the
    attitude comes from the feedforward, not from the reference's
    [6:8]."""
    state = _quad_state()
    lqr = _lqr(controller)
    trajectory = _trajectory(trajectory)
    for feedforward in ([7.1, 0.1, -0.05, 0.4, -0.3, 6.0, -4.0],
                        [7.1, -0.2, 0.3, -1.5, 2.0, -30.0, 25.0]):
        command = lqr.compute_command(state, _reference_for(state),
                                      np.array(feedforward), time_to_go,
                                      trajectory, now)
        np.testing.assert_allclose(command, feedforward, rtol=0,
                                   atol=1e-12)


def _fixed_context(lqr, state, reference, feedforward, time_to_go,
                   trajectory):
    context = lqr.CreateDefaultContext()
    lqr.GetInputPort("quadrotor_state").FixValue(context, state)
    lqr.GetInputPort("reference").FixValue(context, reference)
    lqr.GetInputPort("feedforward").FixValue(context, feedforward)
    lqr.GetInputPort("time_to_go").FixValue(context, [time_to_go])
    lqr.GetInputPort("trajectory").FixValue(
        context, AbstractValue.Make(trajectory))
    return context


@pytest.mark.parametrize("time_to_go", [0.3, -1.0])
def test_reference_attitude_does_not_influence_command(time_to_go):
    """reference[6:8] is not used: with and without a w_perp error, any
    reference attitude (including values past max_tilt) gives exactly the
    same command, both from compute_command and from the system's periodic
    update through its input ports (the default, reference model, along
    the batting plan from t = 0)."""
    lqr = _lqr()
    trajectory = _batting_plan()[1]
    clean = _quad_state()
    off = clean.copy()
    off[QUADROTOR_POSITION] += (0.04, -0.03, 0.02)  # a w_perp error
    off[QUADROTOR_VELOCITY] += (-0.05, 0.02, 0.03)  # on every axis
    attitudes = [(0.0, 0.0), (0.23, 0.17), (-0.4, 0.5), (2.0, -3.0)]
    for state in (clean, off):
        base_reference = _reference_for(clean, 0.0, 0.0)
        expected = lqr.compute_command(state, base_reference, FEEDFORWARD,
                                       time_to_go, trajectory, 0.0)
        if state is off:  # the error really moves the command
            assert np.max(np.abs(expected - FEEDFORWARD)) > 1e-3
        for phi, theta in attitudes:
            reference = _reference_for(clean, phi, theta)
            command = lqr.compute_command(state, reference, FEEDFORWARD,
                                          time_to_go, trajectory, 0.0)
            np.testing.assert_array_equal(command, expected)
            context = _fixed_context(lqr, state, reference, FEEDFORWARD,
                                     time_to_go, trajectory)
            updated = lqr.EvalUniquePeriodicDiscreteUpdate(context)
            np.testing.assert_array_equal(updated.get_vector(0).value(),
                                          expected)


@pytest.mark.parametrize("time_to_go", [0.3, -1.0])
def test_correction_signs(time_to_go):
    """Eq. 30 signs (Eq. 25's decoupled channels, lqr_model "hover"). x
    is driven by +g theta, so a +x error (ahead of the reference) tilts
    theta negative; y by -g phi, so a +y error tilts phi positive; a +z
    error lowers the thrust. Each correction stays on its own channel and
    equals -K times the error; the rate and acceleration feed-forward is
    never corrected."""
    lqr = _lqr(HOVER_GAINS)
    K = lqr.gain(time_to_go)
    state = _quad_state()
    reference = _reference_for(state)
    base = FEEDFORWARD
    for index, column, sign in [(0, 2, -1.0), (1, 1, +1.0), (2, 0, -1.0)]:
        moved = state.copy()
        moved[index] += 0.05
        delta = lqr.compute_command(moved, reference, FEEDFORWARD,
                                    time_to_go) - base
        channel = [0, 1, 2].index(column)
        assert np.sign(delta[channel]) == sign
        assert abs(delta[channel]) > 1e-3
        error_column = 2 * index  # position entry of w_perp
        assert delta[channel] == pytest.approx(
            -K[column, error_column] * 0.05, rel=1e-9)
        others = [i for i in range(3) if i != channel]
        np.testing.assert_allclose(delta[others], 0.0, atol=1e-9)
        np.testing.assert_array_equal(delta[COMMAND_DERIVATIVES], 0.0)
    # Velocity errors push the same way as position errors (damping).
    moving = state.copy()
    QuadrotorState(moving).x_dot += 0.1
    theta = Command(lqr.compute_command(moving, reference, FEEDFORWARD,
                                        time_to_go)).theta
    assert theta < -0.05


def test_command_limits():
    """The thrust is clipped to thrust_band (controller.thrust_margin of
    every rotor's range kept free: [1.2, 22.8] N, inside [0, 4
    max_rotor_thrust]) and the tilts to +-max_tilt (derived from the
    band's top) for errors that ask for more; the unsaturated channels
    keep the feedforward values (the hover model's stationary gain keeps
    the channels apart), and the rate and acceleration feed-forward
    passes through unchanged, even when the rest saturates."""
    lqr = _lqr(HOVER_GAINS)
    state = _quad_state()
    reference = _reference_for(state)
    low, high = thrust_band(GAINS, QUAD)
    assert (low, high) == pytest.approx((1.2, 22.8), rel=1e-12)
    tilt = GAINS.max_tilt
    assert tilt == pytest.approx(np.arccos(HOVER / high), rel=1e-12)
    rest = list(FEEDFORWARD[COMMAND_DERIVATIVES])
    cases = [
        # (state index, offset, expected [thrust, phi, theta]).
        (2, -10.0, [high, 0.1, -0.05]),
        (2, +10.0, [low, 0.1, -0.05]),
        (0, +10.0, [HOVER, 0.1, -tilt]),
        (0, -10.0, [HOVER, 0.1, +tilt]),
        (1, +10.0, [HOVER, +tilt, -0.05]),
        (1, -10.0, [HOVER, -tilt, -0.05]),
    ]
    for index, offset, expected in cases:
        moved = state.copy()
        moved[index] += offset
        command = lqr.compute_command(moved, reference, FEEDFORWARD, -1.0)
        np.testing.assert_allclose(command[COMMAND_INPUTS], expected, rtol=0,
                                   atol=1e-9)
        np.testing.assert_array_equal(command[COMMAND_DERIVATIVES], rest)
    # A feed-forward outside the limits is clipped too, on every channel;
    # large rates and accelerations are not limited.
    big = [50.0, -60.0, 900.0, -800.0]
    for feedforward, expected in [
            ([100.0, 0.1, -0.05], [high, 0.1, -0.05]),
            ([-5.0, 0.1, -0.05], [low, 0.1, -0.05]),
            ([HOVER, 2.0, -2.0], [HOVER, tilt, -tilt]),
            ([HOVER, -2.0, 2.0], [HOVER, -tilt, tilt])]:
        command = lqr.compute_command(state, reference, feedforward + big,
                                      -1.0)
        np.testing.assert_array_equal(command, expected + big)


@pytest.mark.parametrize("index", [0, 1, 2])
@pytest.mark.parametrize("offset", [-10.0, 10.0])
def test_command_limits_along_the_reference(index, offset):
    """The same limits with the reference model along the tilted batting
    plan, where the channels couple: a 10 m error on any axis still puts
    its own channel exactly on its limit (thrust for z, theta for x, phi
    for y), every channel stays within thrust_band and +-max_tilt, and
    the rate and acceleration feed-forward is untouched."""
    lqr = _lqr(GAINS)
    low, high = thrust_band(GAINS, QUAD)
    tilt = GAINS.max_tilt
    state = _quad_state()
    reference = _reference_for(state)
    moved = state.copy()
    moved[index] += offset
    command = lqr.compute_command(moved, reference, FEEDFORWARD, 0.3,
                                  _batting_plan()[1], 0.8)
    assert low <= Command(command).U1 <= high
    assert np.all(np.abs(command[COMMAND_ATTITUDE]) <= tilt)
    limit = {(2, -10.0): high, (2, 10.0): low, (0, 10.0): -tilt,
             (0, -10.0): tilt, (1, 10.0): tilt, (1, -10.0): -tilt}
    channel = {2: 0, 0: 2, 1: 1}[index]
    assert command[channel] == limit[index, offset]
    np.testing.assert_array_equal(command[COMMAND_DERIVATIVES],
                                  FEEDFORWARD[COMMAND_DERIVATIVES])


def _eq2(command, thrust_error=0.0):
    """Eq. 2's acceleration (m/s^2, yaw 0) under the [U1, phi, theta] of
    `command` with the thrust scaled by 1 + thrust_error."""
    c = Command(command)
    return np.array(translational_acceleration(
        c.U1 * (1.0 + thrust_error), c.phi, c.theta, 0.0, QUAD.mass))


def _off_reference():
    """A state off its reference on every axis (so the LQR corrects) and
    the reference."""
    state = _quad_state()
    reference = _reference_for(state)
    state[QUADROTOR_POSITION] += (0.04, -0.03, 0.02)
    return state, reference


# Disturbances (the Disturbance layout): a 10 % heavy quadrotor (its
# thrust_error m_model / m_world - 1) in a draught, and a light one.
DISTURBANCES = [[0.3, -0.2, 1.0 / 1.1 - 1.0], [-0.5, 0.4, 0.1]]


@pytest.mark.parametrize("disturbance", DISTURBANCES)
@pytest.mark.parametrize("controller, time_to_go, trajectory, now", MODES)
def test_disturbance_is_cancelled(controller, time_to_go, trajectory, now,
                                  disturbance):
    """The command with the disturbance [ax, ay, thrust_error] cancels
    it: Eq. 2 under its thrust times 1 + thrust_error, plus [ax, ay, 0],
    is the acceleration the command without the disturbance asks for.
    The thrust error is undone exactly (a division), the horizontal part
    through Eq. 2's Jacobian, so to first order: the residual is second
    order in (ax, ay), at hover (ax^2 + ay^2) / (2 g) along z (the tilt
    |a| / g costs g (1 - cos) of lift); bound twice that, (ax^2 + ay^2) /
    g, for the tilted commands here (measured 0.53 of it), and halving
    (ax, ay) quarters it. Without the cancellation its horizontal part
    alone would be |(ax, ay)| = 0.36 and 0.64 m/s^2, 15 times the bound or
    more. The attitude's rates and accelerations are not touched."""
    lqr = _lqr(controller)
    trajectory = _trajectory(trajectory)
    state, reference = _off_reference()
    plain = lqr.compute_command(state, reference, FEEDFORWARD, time_to_go,
                                trajectory, now)
    assert np.abs(plain - FEEDFORWARD).max() > 1e-3  # the LQR corrects

    def residual(d):
        command = lqr.compute_command(state, reference, FEEDFORWARD,
                                      time_to_go, trajectory, now,
                                      disturbance=np.array(d))
        np.testing.assert_array_equal(command[COMMAND_DERIVATIVES],
                                      FEEDFORWARD[COMMAND_DERIVATIVES])
        ax, ay, thrust_error = d
        return (_eq2(command, thrust_error) + [ax, ay, 0.0]
                - _eq2(plain))
    d = Disturbance(np.array(disturbance, dtype=float))
    horizontal = d.ax**2 + d.ay**2
    full = residual(d[:])
    assert np.linalg.norm(full) <= horizontal / GRAVITY
    half = residual([d.ax / 2, d.ay / 2, d.thrust_error])
    assert np.linalg.norm(full) / np.linalg.norm(half) == pytest.approx(
        4.0, rel=0.05)
    # The thrust error alone: the same attitude, the thrust divided by
    # 1 + thrust_error (rounding only).
    command = Command(lqr.compute_command(
        state, reference, FEEDFORWARD, time_to_go, trajectory, now,
        disturbance=np.array([0.0, 0.0, d.thrust_error])))
    np.testing.assert_array_equal(command[COMMAND_ATTITUDE],
                                  plain[COMMAND_ATTITUDE])
    assert command.U1 * (1.0 + d.thrust_error) == pytest.approx(
        Command(plain).U1, rel=1e-14)


@pytest.mark.parametrize("controller, time_to_go, trajectory, now", MODES)
def test_no_disturbance_gives_the_same_command(controller, time_to_go,
                                               trajectory, now):
    """A zero disturbance and none (None; the port left unconnected in
    the system's update) give exactly the command of before the port; a
    disturbance fixed on the port gives compute_command's with it (and a
    different command, so the port is read)."""
    lqr = _lqr(controller)
    trajectory = _trajectory(trajectory)
    state, reference = _off_reference()
    plain = lqr.compute_command(state, reference, FEEDFORWARD, time_to_go,
                                trajectory, now)
    for none in (None, np.zeros(3), [0.0, 0.0, 0.0]):
        np.testing.assert_array_equal(
            lqr.compute_command(state, reference, FEEDFORWARD, time_to_go,
                                trajectory, now, disturbance=none), plain)
    if trajectory is None:
        trajectory = hover_reference(QUAD.initial_position, 0.0, QUAD.mass)
    # The system's update works at its context time 0 (with preview 0).
    at_zero = lqr.compute_command(state, reference, FEEDFORWARD, time_to_go,
                                  trajectory, 0.0)
    context = _fixed_context(lqr, state, reference, FEEDFORWARD, time_to_go,
                             trajectory)

    def updated():
        return lqr.EvalUniquePeriodicDiscreteUpdate(context).get_vector(
            0).value()
    np.testing.assert_array_equal(updated(), at_zero)
    lqr.GetInputPort("disturbance").FixValue(context, np.zeros(3))
    np.testing.assert_array_equal(updated(), at_zero)
    d = np.array(DISTURBANCES[0])
    lqr.GetInputPort("disturbance").FixValue(context, d)
    with_d = lqr.compute_command(state, reference, FEEDFORWARD, time_to_go,
                                 trajectory, 0.0, disturbance=d)
    np.testing.assert_array_equal(updated(), with_d)
    assert np.abs(with_d - at_zero).max() > 0.01


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_drake_solver_option_gives_riccati_gains(preset):
    """lqr_model "hover" with lqr_solver "drake" fills the same gain table
    (1e-9 relative)."""
    base = Scenario(controller=SubspaceLqrParams(preset=preset,
                                                lqr_model="hover"))
    riccati = _lqr(base.controller)
    drake = _lqr(dataclasses.replace(base.controller, lqr_solver="drake"))
    assert drake.gains.shape == riccati.gains.shape == (50, 3, 6)
    for k in range(50):
        assert _rel_error(drake.gains[k], riccati.gains[k]) < 1e-9, k
    np.testing.assert_allclose(drake.stationary_gain,
                               riccati.stationary_gain, rtol=1e-12)


@pytest.mark.parametrize("case", [
    pytest.param(ALONG_PLAN[0], id="on-grid"),
    pytest.param(ALONG_PLAN[1], id="off-grid"),
    pytest.param(ALONG_PLAN[2], id="off-grid-end")])
def test_drake_solver_along_the_reference_gives_riccati_command(case):
    """lqr_model "reference" with lqr_solver "drake" (Drake's LQR on
    TranslationalDynamics along the trajectory) gives the command of
    lqr_solver "riccati" for the same inputs: the correction -K dw within
    1e-9 relative."""
    time_to_go, now = _along_plan(case)
    trajectory = _batting_plan()[1]
    state = _quad_state()
    state[0:3] += (0.04, -0.03, 0.02)
    reference = _reference_for(_quad_state())
    commands = [
        _lqr(dataclasses.replace(GAINS, lqr_solver=solver)).compute_command(
            state, reference, FEEDFORWARD, time_to_go, trajectory, now)
        for solver in ("riccati", "drake")]
    correction = commands[0] - FEEDFORWARD
    assert np.abs(correction).max() > 1e-3
    assert _rel_error(commands[1] - FEEDFORWARD, correction) < 1e-9


PREVIEW = 0.03  # s, the Smith predictor's delay in the default scenario


def test_output_is_sampled_and_held_at_link_rate():
    """In a Simulator run of the default (reference model) LQR with
    inputs that change continuously (x drifting at 0.1 m/s, time_to_go
    counting down to the plan's batting time, the batting plan on the
    trajectory port) and a preview of 30 ms, the command at any time t is
    compute_command of the inputs at the last link sample k dt <= t, the
    gain taken along the trajectory from k dt + preview; not of the inputs
    at t, nor without the preview. Exact arithmetic on sampled inputs:
    1e-12."""
    batting_time, trajectory = _batting_plan()
    lqr = _lqr(preview=PREVIEW)
    builder = DiagramBuilder()
    builder.AddNamedSystem("lqr", lqr)
    # x = 0.1 t (m), x_dot = 0.1 m/s; time_to_go = T - preview - t (s).
    state_ramp = np.zeros((12, 2))
    state_ramp[0] = [0.0, 0.1]
    state_ramp[6] = [0.1, 0.1]
    state_ramp[2] = [0.4, 0.4]
    state_source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold([0.0, 1.0], state_ramp)))
    start_to_go = batting_time - PREVIEW
    ttg_source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(
            [0.0, 1.0], [[start_to_go, start_to_go - 1.0]])))
    # The reference attitude [6:8] differs from the feed-forward one and
    # must not show up in the command.
    reference = np.array([0.0, 0.0, 0.0, 0.0, 0.4, 0.0, 0.3, -0.2])
    reference_source = builder.AddSystem(ConstantVectorSource(reference))
    feedforward = np.array([HOVER, 0.02, -0.03, 0.1, -0.2, 1.0, -2.0])
    feedforward_source = builder.AddSystem(ConstantVectorSource(feedforward))
    trajectory_source = builder.AddSystem(ConstantValueSource(
        AbstractValue.Make(trajectory)))
    for source, port in [(state_source, "quadrotor_state"),
                         (ttg_source, "time_to_go"),
                         (reference_source, "reference"),
                         (feedforward_source, "feedforward"),
                         (trajectory_source, "trajectory")]:
        builder.Connect(source.get_output_port(), lqr.GetInputPort(port))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    sub = lqr.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.Initialize()

    def expected(t, preview=PREVIEW):
        state = zeros(QuadrotorState)
        state.x, state.x_dot, state.z = 0.1 * t, 0.1, 0.4
        return lqr.compute_command(state[:], reference, feedforward,
                                   start_to_go - t, trajectory, t + preview)

    dt = 1.0 / RATE
    for k in range(5):
        for fraction in (1e-6, 0.5, 1.0 - 1e-6):
            t = (k + fraction) * dt
            simulator.AdvanceTo(t)
            output = lqr.GetOutputPort("command").Eval(sub)
            np.testing.assert_allclose(output, expected(k * dt), rtol=0,
                                       atol=1e-12)
            if fraction >= 0.5:
                # Half a sample of drift and count-down changes theta.
                assert np.max(np.abs(output - expected(t))) > 1e-4
        # The gain is taken along the trajectory from the preview on.
        # (measured at least 6e-3 over these samples)
        assert np.max(np.abs(output - expected(k * dt, 0.0))) > 1e-3
    assert np.all(np.abs(output[COMMAND_ATTITUDE])
                  < GAINS.max_tilt)  # not clipped
    np.testing.assert_array_equal(output[COMMAND_DERIVATIVES],
                                  feedforward[COMMAND_DERIVATIVES])


def test_riccati_gains_is_exported_from_control():
    """The documented entry point quadbat_drake.control.riccati_gains."""
    import quadbat_drake.control as control
    assert control.riccati_gains is riccati_gains
