"""The FiniteHorizonLqr system's commands (control/finite_horizon_lqr.py):
the feed-forward passed through at zero error, the reference attitude's
lack of influence, the correction's signs, the command limits (at hover
and along the reference), the cancellation of the Smith predictor's
disturbance, and sample-and-hold at the link rate with the preview."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantValueSource,
    ConstantVectorSource,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from helpers.finite_horizon_lqr import (
    FEEDFORWARD,
    GAINS,
    HOVER,
    HOVER_GAINS,
    QUAD,
    RATE,
    _batting_plan,
    _lqr,
    _quad_state,
    _reference_for,
)
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.quadrotor_model import translational_acceleration
from quadbat_drake.scenario import GRAVITY, thrust_band
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    COMMAND_DERIVATIVES,
    COMMAND_INPUTS,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    Command,
    Disturbance,
    QuadrotorState,
    zeros,
)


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
