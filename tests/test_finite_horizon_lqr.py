"""Finite-horizon LQR of Section 4.2: the Eq. 25 model, the Riccati
recursion against Drake's FiniteHorizonLinearQuadraticRegulator and
scipy's DARE, and the FiniteHorizonLqr system (ports, gain schedule, signs,
limits, sample-and-hold at the link rate)."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LinearSystem,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.control.finite_horizon_lqr import (
    FiniteHorizonLqr,
    drake_gains,
    infinite_horizon_gain,
    riccati_gains,
    translational_model,
)
from quadbat_drake.control.presets import PRESETS
from quadbat_drake.scenario import GRAVITY, ControllerParams, Scenario
from quadbat_drake.simulation import resolve

DT = 0.02  # s, the 50 Hz link
MASS = 0.68  # kg
RATE = 50.0  # Hz
HORIZON = 1.0  # s -> 50 steps
SCENARIO = resolve(Scenario())
QUAD = SCENARIO.quadrotor
GAINS = SCENARIO.controller
HOVER = QUAD.mass * GRAVITY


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


def _lqr(controller=GAINS, rate=RATE):
    return FiniteHorizonLqr(QUAD, controller, rate=rate,
                            max_horizon=HORIZON)


def _module_gains(controller=GAINS, rate=RATE):
    """The recursion run here on Eq. 25 with the controller's weights."""
    A, B = _eq25_by_hand(1.0 / rate, QUAD.mass)
    Q = np.diag(controller.q_diagonal)
    R = np.diag(controller.r_diagonal)
    N = int(round(HORIZON * rate))
    K, _ = riccati_gains(A, B, Q, R, controller.terminal_weight * Q, N)
    return K, infinite_horizon_gain(A, B, Q, R), N


def test_structure():
    """Ports by name and size, one discrete group of 3 holding hover
    thrust and level attitude at start, and one periodic update at the
    link rate."""
    lqr = _lqr()
    sizes = {"quadrotor_state": 12, "reference": 8,
             "feedforward": 3, "time_to_go": 1}
    assert lqr.num_input_ports() == len(sizes)
    for name, size in sizes.items():
        assert lqr.GetInputPort(name).size() == size
    assert lqr.num_output_ports() == 1
    assert lqr.GetOutputPort("command").size() == 3
    assert lqr.num_continuous_states() == 0
    assert lqr.num_discrete_state_groups() == 1
    context = lqr.CreateDefaultContext()
    np.testing.assert_array_equal(
        lqr.GetOutputPort("command").Eval(context), [HOVER, 0.0, 0.0])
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
    """gain(time_to_go) is the recursion's K[N - ceil(time_to_go / dt)]
    (exactly the same arithmetic, so 1e-12), and never the stationary gain
    while time_to_go > 0."""
    K, K_stationary, N = _module_gains()
    lqr = _lqr()
    np.testing.assert_allclose(lqr.gain(time_to_go), K[N - steps],
                               rtol=1e-12, atol=1e-12)
    if steps < 20:  # near the end the gains differ from the stationary
        assert _rel_error(lqr.gain(time_to_go), K_stationary) > 1e-3


@pytest.mark.parametrize("time_to_go", [0.0, -1.0, -1e-12])
def test_stationary_gain_when_not_batting(time_to_go):
    """time_to_go <= 0 (hover, return) uses the DARE gain."""
    _, K_stationary, _ = _module_gains()
    np.testing.assert_allclose(_lqr().gain(time_to_go), K_stationary,
                               rtol=1e-12, atol=1e-12)


def _quad_state(position=(0.2, -0.1, 0.5), velocity=(0.3, 0.1, -0.2)):
    state = np.zeros(12)
    state[0:3], state[6:9] = position, velocity
    # Attitude and rates are not w_perp: the LQR must ignore them.
    state[3:6], state[9:12] = (0.05, -0.04, 0.02), (0.3, 0.2, -0.1)
    return state


def _reference_for(state, phi=0.23, theta=0.17):
    """The reference that the quadrotor state tracks exactly. Its attitude
    entries [6:8] are deliberately unlike the feed-forward attitude used in
    the tests (FEEDFORWARD): the LQR must not read them."""
    return np.array([state[0], state[6], state[1], state[7], state[2],
                     state[8], phi, theta])


# [U1 (N), phi (rad), theta (rad)] fed forward at hover thrust.
FEEDFORWARD = np.array([HOVER, 0.1, -0.05])


@pytest.mark.parametrize("time_to_go", [0.3, -1.0])
def test_zero_error_passes_feedforward(time_to_go):
    """With no w_perp error the command is the feedforward vector [U1,
    phi, theta] itself, whatever the gain; the attitude comes from the
    feedforward, not from the reference's [6:8]."""
    state = _quad_state()
    command = _lqr().compute_command(state, _reference_for(state),
                                     [7.1, 0.1, -0.05], time_to_go)
    np.testing.assert_allclose(command, [7.1, 0.1, -0.05], rtol=0,
                               atol=1e-12)
    # A different feed-forward attitude comes straight through as well.
    command = _lqr().compute_command(state, _reference_for(state),
                                     np.array([7.1, -0.2, 0.3]), time_to_go)
    np.testing.assert_allclose(command, [7.1, -0.2, 0.3], rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("time_to_go", [0.3, -1.0])
def test_reference_attitude_does_not_influence_command(time_to_go):
    """reference[6:8] is not used: with and without a w_perp error, any
    reference attitude (including values past max_tilt) gives exactly the
    same command, both from compute_command and from the system's periodic
    update through its input ports."""
    lqr = _lqr()
    clean = _quad_state()
    off = clean.copy()
    off[0:3] += (0.04, -0.03, 0.02)  # a w_perp error on every axis
    off[6:9] += (-0.05, 0.02, 0.03)
    attitudes = [(0.0, 0.0), (0.23, 0.17), (-0.4, 0.5), (2.0, -3.0)]
    for state in (clean, off):
        base_reference = _reference_for(clean, 0.0, 0.0)
        expected = lqr.compute_command(state, base_reference, FEEDFORWARD,
                                       time_to_go)
        if state is off:  # the error really moves the command
            assert np.max(np.abs(expected - FEEDFORWARD)) > 1e-3
        for phi, theta in attitudes:
            reference = _reference_for(clean, phi, theta)
            command = lqr.compute_command(state, reference, FEEDFORWARD,
                                          time_to_go)
            np.testing.assert_array_equal(command, expected)

            context = lqr.CreateDefaultContext()
            lqr.GetInputPort("quadrotor_state").FixValue(context, state)
            lqr.GetInputPort("reference").FixValue(context, reference)
            lqr.GetInputPort("feedforward").FixValue(context, FEEDFORWARD)
            lqr.GetInputPort("time_to_go").FixValue(context, [time_to_go])
            updated = lqr.EvalUniquePeriodicDiscreteUpdate(context)
            np.testing.assert_array_equal(updated.get_vector(0).value(),
                                          expected)


@pytest.mark.parametrize("time_to_go", [0.3, -1.0])
def test_correction_signs(time_to_go):
    """Eq. 30 signs. x is driven by +g theta, so a +x error (ahead of the
    reference) tilts theta negative; y by -g phi, so a +y error tilts phi
    positive; a +z error lowers the thrust. Each correction stays on its
    own channel and equals -K times the error."""
    lqr = _lqr()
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
    # Velocity errors push the same way as position errors (damping).
    moving = state.copy()
    moving[6] += 0.1
    theta = lqr.compute_command(moving, reference, FEEDFORWARD,
                                time_to_go)[2]
    assert theta < -0.05


def test_command_limits():
    """Thrust is clipped to [0, 4 max_rotor_thrust] and the tilts to
    +-max_tilt for errors that would ask for more; the unsaturated
    channels keep the feedforward values."""
    lqr = _lqr()
    state = _quad_state()
    reference = _reference_for(state)
    max_thrust = 4 * QUAD.max_rotor_thrust
    tilt = GAINS.max_tilt
    cases = [
        # (state index, offset, expected [thrust, phi, theta] or None).
        (2, -10.0, [max_thrust, 0.1, -0.05]),
        (2, +10.0, [0.0, 0.1, -0.05]),
        (0, +10.0, [HOVER, 0.1, -tilt]),
        (0, -10.0, [HOVER, 0.1, +tilt]),
        (1, +10.0, [HOVER, +tilt, -0.05]),
        (1, -10.0, [HOVER, -tilt, -0.05]),
    ]
    for index, offset, expected in cases:
        moved = state.copy()
        moved[index] += offset
        np.testing.assert_allclose(
            lqr.compute_command(moved, reference, FEEDFORWARD, -1.0),
            expected,
            rtol=0, atol=1e-9)
    # A feed-forward above the limit is clipped too, on every channel.
    assert lqr.compute_command(state, reference, [100.0, 0.1, -0.05],
                               -1.0)[0] == max_thrust
    assert lqr.compute_command(state, reference, [-5.0, 0.1, -0.05],
                               -1.0)[0] == 0.0
    np.testing.assert_array_equal(
        lqr.compute_command(state, reference, [HOVER, 2.0, -2.0], -1.0),
        [HOVER, tilt, -tilt])
    np.testing.assert_array_equal(
        lqr.compute_command(state, reference, [HOVER, -2.0, 2.0], -1.0),
        [HOVER, -tilt, tilt])


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_drake_solver_option_gives_riccati_gains(preset):
    """lqr_solver='drake' fills the same gain table (1e-9 relative)."""
    base = resolve(Scenario(controller=ControllerParams(preset=preset)))
    riccati = _lqr(base.controller)
    drake = _lqr(dataclasses.replace(base.controller, lqr_solver="drake"))
    assert drake.gains.shape == riccati.gains.shape == (50, 3, 6)
    for k in range(50):
        assert _rel_error(drake.gains[k], riccati.gains[k]) < 1e-9, k
    np.testing.assert_allclose(drake.stationary_gain,
                               riccati.stationary_gain, rtol=1e-12)


def test_output_is_sampled_and_held_at_link_rate():
    """In a Simulator run with inputs that change continuously (x drifting
    at 0.1 m/s, time_to_go counting down), the command at any time t is
    compute_command of the inputs at the last link sample k dt <= t, and
    not of the inputs at t. Exact arithmetic on sampled inputs: 1e-12."""
    lqr = _lqr()
    builder = DiagramBuilder()
    builder.AddNamedSystem("lqr", lqr)
    # x = 0.1 t (m), x_dot = 0.1 m/s; time_to_go = 0.5 - t (s).
    state_ramp = np.zeros((12, 2))
    state_ramp[0] = [0.0, 0.1]
    state_ramp[6] = [0.1, 0.1]
    state_ramp[2] = [0.4, 0.4]
    state_source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold([0.0, 1.0], state_ramp)))
    ttg_source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.5, -0.5]])))
    # The reference attitude [6:8] differs from the feed-forward one and
    # must not show up in the command.
    reference = np.array([0.0, 0.0, 0.0, 0.0, 0.4, 0.0, 0.3, -0.2])
    reference_source = builder.AddSystem(ConstantVectorSource(reference))
    feedforward = np.array([HOVER, 0.02, -0.03])
    feedforward_source = builder.AddSystem(ConstantVectorSource(feedforward))
    for source, port in [(state_source, "quadrotor_state"),
                         (ttg_source, "time_to_go"),
                         (reference_source, "reference"),
                         (feedforward_source, "feedforward")]:
        builder.Connect(source.get_output_port(), lqr.GetInputPort(port))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    sub = lqr.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.Initialize()

    def expected(t):
        state = np.zeros(12)
        state[0], state[6], state[2] = 0.1 * t, 0.1, 0.4
        return lqr.compute_command(state, reference, feedforward, 0.5 - t)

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
    assert np.all(np.abs(output[1:]) < GAINS.max_tilt)  # not clipped


def test_riccati_gains_is_exported_from_control():
    """The documented entry point quadbat_drake.control.riccati_gains."""
    import quadbat_drake.control as control
    assert control.riccati_gains is riccati_gains
