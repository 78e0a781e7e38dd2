"""SmithPredictor (control/smith_predictor.py, Section 4.3, Fig. 3): its
ports, the nominal model (the stabiliser's law with the 7-long command's
rate and acceleration feed-forward) at hand-checkable states, the
delay-free prediction against a plant that is the nominal model behind
the link delay, the mismatch feedback under a constant disturbance, the
bookkeeping of the delay line, and one Drake Simulator run against
step(). The disturbance observer is in test_smith_predictor_observer.py."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from helpers.smith_predictor import (
    CONTROLLER,
    DELAY,
    GAINS,
    H,
    HOVER,
    MASS,
    OBSERVER,
    PERIOD,
    SPREAD,
    TAU,
    TICKS,
    X0,
    _commands,
    _eq2_stabilised,
    _initial,
    _plant_rk4,
    _predictor,
)
from quadbat_drake.control.smith_predictor import SUBSTEPS
from quadbat_drake.scenario import GRAVITY
from quadbat_drake.signals import Command, Disturbance, QuadrotorState, size


def _plant_exact(commands, *, extra_z=0.0):
    """The same plant from solve_ivp (DOP853, tolerance 1e-12) with the
    independent _eq2_stabilised, between the command switches; x at
    n H."""
    x, out = X0.copy(), [X0.copy()]
    for n in range(SUBSTEPS * (TICKS + 2)):
        j = math.floor((n * H - DELAY) / PERIOD + 1e-9)
        u = HOVER if j < 0 else commands[j]
        x = solve_ivp(lambda t, y: _eq2_stabilised(y, u, extra_z=extra_z),
                      (n * H, (n + 1) * H), x, method="DOP853", rtol=1e-12,
                      atol=1e-12).y[:, -1]
        out.append(x)
    return np.array(out)


def _fly(predictor, plant, commands, ticks=TICKS):
    """Ticks k = 0..ticks at t_k = k PERIOD, measuring the plant at t_k,
    with the command held over the last period (the one sent at t_{k-1},
    as the LQR's state output gives it to the predictor's update).
    Returns the final state and predicted(t_k) - plant(t_k + delay)."""
    state = _initial(predictor)
    ahead = round(predictor.delay / H)
    errors = []
    for k in range(ticks + 1):
        state = predictor.step(state, k * PERIOD, plant[SUBSTEPS * k],
                               HOVER if k == 0 else commands[k - 1])
        errors.append(state.predicted - plant[SUBSTEPS * k + ahead])
    return state, np.array(errors)


def test_structure():
    """Ports by name and size (the disturbance in the Disturbance layout:
    [ax, ay, thrust_error]; the optional measurement time), one abstract
    state, and the outputs before the first tick are the initial state
    and no disturbance."""
    predictor = _predictor(disturbance=OBSERVER)
    assert predictor.num_input_ports() == 4
    assert predictor.GetInputPort("measured_state").size() == 12
    assert predictor.GetInputPort("command").size() == size(Command) == 7
    assert predictor.GetInputPort("measurement_time").size() == 1
    assert predictor.num_output_ports() == 2
    assert predictor.GetOutputPort("predicted_state").size() == 12
    assert predictor.GetOutputPort("disturbance").size() == size(
        Disturbance) == 3
    context = predictor.CreateDefaultContext()
    assert context.num_abstract_states() == 1
    assert context.num_continuous_states() == 0
    assert context.num_discrete_state_groups() == 0
    np.testing.assert_array_equal(
        predictor.GetOutputPort("predicted_state").Eval(context), X0)
    np.testing.assert_array_equal(
        predictor.GetOutputPort("disturbance").Eval(context), np.zeros(3))


def test_hover_is_an_equilibrium():
    """[m g, 0, 0] at rest (any position, yaw 0) has zero derivatives, and
    ticking on such measurements keeps the prediction there (to rounding:
    m g / m is g within one ulp)."""
    predictor = _predictor()
    x = np.r_[0.3, -0.7, 1.2, np.zeros(9)]
    np.testing.assert_allclose(predictor.nominal_derivatives(x, HOVER),
                               np.zeros(12), atol=1e-14)
    state = _initial(predictor)
    for k in range(20):
        state = predictor.step(state, k * PERIOD, x, HOVER)
    np.testing.assert_allclose(state.predicted, x, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nominal_model_at_random_states(seed):
    """At random states and commands the nominal derivatives equal the
    independent _eq2_stabilised (Drake's RollPitchYaw for the thrust
    direction, Eq. 21 per axis with the rate and acceleration
    feed-forward). 1e-12: rounding only."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=12) * np.r_[[1.0] * 3, [0.4] * 3, [1.0] * 6]
    command = HOVER + rng.normal(size=size(Command)) * 2 * SPREAD
    np.testing.assert_allclose(
        _predictor().nominal_derivatives(x, command),
        _eq2_stabilised(x, command), rtol=0, atol=1e-12)


def test_attitude_set_point_converges_like_the_pd_law():
    """From rest, the command [m g, 0.1, -0.05] with no feed-forward (so
    the law is Eq. 21 itself), and from rest at yaw 0.2 rad the level
    command (which the yaw does not turn): each nominal angle follows
    the linear PD response phi'' = kd (kp (phi_d - phi) - phi'), whose
    exact solution comes from a matrix exponential, to 1e-9 (solve_ivp
    at 1e-12). Roll and pitch (poles -20 +- 20i with the default gains)
    are within 1e-4 rad of the set-point from 0.5 s on, yaw (-5 +- 5i)
    within 1e-3 rad at 3 s."""
    predictor = _predictor()
    times = np.linspace(0.0, 3.0, 31)
    gains = tuple(zip(GAINS.kp, GAINS.kd))
    for tilt, yaw in (((0.1, -0.05), 0.0), ((0.0, 0.0), 0.2)):
        command = np.array([MASS * GRAVITY, *tilt, 0.0, 0.0, 0.0, 0.0])
        x0 = np.zeros(size(QuadrotorState))
        QuadrotorState(x0).psi = yaw
        solution = solve_ivp(lambda t, x: predictor.nominal_derivatives(
            x, command), (0.0, 3.0), x0, t_eval=times, method="DOP853",
            rtol=1e-12, atol=1e-12)
        targets = (*tilt, 0.0)
        for axis, (target, (kp, kd)) in enumerate(zip(targets, gains)):
            # Error e = angle - target:
            # [e, e']' = [[0, 1], [-kd kp, -kd]] [e, e'].
            A = np.array([[0.0, 1.0], [-kd * kp, -kd]])
            e0 = np.array([x0[3 + axis] - target, 0.0])
            exact = np.array([(expm(A * t) @ e0)[0] + target
                              for t in times])
            np.testing.assert_allclose(solution.y[3 + axis], exact,
                                       atol=1e-9)
        assert np.all(np.abs(solution.y[3:5, times >= 0.5]
                             - np.array(targets[:2])[:, None]) < 1e-4)
        assert abs(solution.y[5, -1]) < 1e-3


@pytest.mark.parametrize("feedforward", [True, False])
def test_feedforward_tracks_a_moving_set_point(feedforward):
    """A set-point moving as phi_d = 0.1 sin(4 t), theta_d = -0.05 t,
    started on it (angle and rate): with its rates and accelerations fed
    forward in the command the nominal attitude stays on it (the PD error
    obeys e'' = -kd (kp e + e'), which stays 0 from e = e' = 0: 1e-9,
    solve_ivp at 1e-12). With the set-point alone (Eq. 21 only) the
    nominal angles lag it, pitch by about the ramp rate / kp once settled
    (on the ramp theta' = -0.05 rad/s, theta'' = 0, so kd (-kp e + 0.05)
    = 0): 2.5 mrad with the default gains."""
    predictor = _predictor()
    use = 1.0 if feedforward else 0.0

    def command(t):
        return np.array([MASS * GRAVITY, 0.1 * math.sin(4 * t), -0.05 * t,
                         use * 0.4 * math.cos(4 * t), use * -0.05,
                         use * -1.6 * math.sin(4 * t), 0.0])
    x0 = np.zeros(12)
    x0[9], x0[10] = 0.4, -0.05  # on the set-point's rates at t = 0
    times = np.linspace(0.0, 1.0, 11)
    solution = solve_ivp(lambda t, x: predictor.nominal_derivatives(
        x, command(t)), (0.0, 1.0), x0, t_eval=times, method="DOP853",
        rtol=1e-12, atol=1e-12)
    desired = np.array([command(t)[1:3] for t in times]).T
    error = solution.y[3:5] - desired
    if feedforward:
        assert np.abs(error).max() < 1e-9
    else:
        assert np.abs(error).max() > 1e-3
        assert error[1, -1] == pytest.approx(0.05 / CONTROLLER.attitude_kp,
                                             rel=1e-3)


def test_output_is_the_delay_free_state_with_an_exact_model():
    """The plant IS the nominal model with every command arriving DELAY
    late, integrated with the predictor's own RK4 step (the switches, at
    t_j + 30 ms, lie on its 5 ms grid). Started at hover, the prediction
    at t_k equals the plant at t_k + DELAY (the delay-free state) at every
    tick to 1e-9 (rounding), and the mismatch fed back stays at rounding
    level: with an exact model the predictor is a pure time shift."""
    predictor = _predictor()
    commands = _commands()
    plant = _plant_rk4(predictor.nominal_derivatives, commands)
    state, errors = _fly(predictor, plant, commands)
    assert np.abs(errors).max() < 1e-9
    assert np.abs(state.mismatch).max() < 1e-9
    # Not trivially so: the commands swing the attitude over 0.16 rad and
    # the rates over 4.2 rad/s.
    assert np.ptp(plant[:, 3:6]) > 0.1 and np.ptp(plant[:, 9:]) > 2.0


def test_delay_free_state_against_an_independent_plant():
    """The same with the plant from solve_ivp on the independent
    _eq2_stabilised: now the prediction differs from the plant at t_k +
    DELAY by the predictor's RK4 error only, measured about 3e-7 in
    position/velocity/angle and 1e-5 rad/s in rates (the PD poles at 28
    rad/s, h = 5 ms); bounds 1e-6 and 3e-5. A command applied one period
    off would be wrong by 0.1 rad/s or more."""
    predictor = _predictor()
    commands = _commands()
    plant = _plant_exact(commands)
    _, errors = _fly(predictor, plant, commands)
    print(f"\nmax |error|: pos/vel/angles {np.abs(errors[:, :9]).max():.1e}, "
          f"rates {np.abs(errors[:, 9:]).max():.1e}")
    assert np.abs(errors[:, :9]).max() < 1e-6
    assert np.abs(errors[:, 9:]).max() < 3e-5
    shifted = [predictor.step(_initial(predictor), 0.0, plant[0], HOVER)]
    for k in range(1, TICKS + 1):  # the command one period late
        shifted.append(predictor.step(shifted[-1], k * PERIOD,
                                      plant[SUBSTEPS * k],
                                      HOVER if k < 2 else commands[k - 2]))
    late = [s.predicted - plant[SUBSTEPS * k + 6]
            for k, s in enumerate(shifted)]
    assert np.abs(np.array(late)[:, 9:]).max() > 0.1


@pytest.mark.parametrize("disturbance", [0.5, -1.0])
def test_corrects_a_constant_disturbance(disturbance):
    """The plant has an extra vertical acceleration a (m/s^2) the model
    lacks. The prediction error converges (unchanged to 1e-9 over the
    last 10 ticks) to a small steady value: in vertical velocity exactly
    -a (DELAY + PERIOD (1 - b) / b), b = 1 - exp(-PERIOD / tau) the
    filter's blend per tick (the correction is proportional to the
    mismatch, so a residual lag remains; the disturbance over the delay
    itself is not anticipated), in height a few mm (printed). With the
    mismatch feedback off (tau = 1e9 s) the same error grows as a t^2 / 2
    to over 0.2 m after 1 s: at least 50 times more. With tau = 0 (no
    filter) the velocity error is -a DELAY."""
    commands = _commands(1)

    def plant_derivatives(x, u):
        return _eq2_stabilised(x, u, extra_z=disturbance)
    plant = _plant_rk4(plant_derivatives, commands)
    _, errors = _fly(_predictor(), plant, commands)
    blend = 1.0 - math.exp(-PERIOD / TAU)
    tail = errors[-10:]
    assert np.ptp(tail, axis=0).max() < 1e-9
    assert tail[-1, 8] == pytest.approx(
        -disturbance * (DELAY + PERIOD * (1 - blend) / blend), abs=1e-9)
    assert abs(tail[-1, 2]) < 0.005 * abs(disturbance)
    np.testing.assert_allclose(tail[-1, [0, 1, 3, 4, 5, 6, 7, 9, 10, 11]],
                               0.0, atol=1e-9)
    _, open_loop = _fly(_predictor(tau=1e9), plant, commands)
    _, unfiltered = _fly(_predictor(tau=0.0), plant, commands)
    print(f"\na = {disturbance} m/s^2: steady error z "
          f"{1e3 * tail[-1, 2]:.2f} mm, vz {tail[-1, 8]:.4f} m/s; "
          f"without feedback z {1e3 * open_loop[-1, 2]:.0f} mm; "
          f"tau = 0: z {1e3 * unfiltered[-1, 2]:.2f} mm, "
          f"vz {unfiltered[-1, 8]:.4f} m/s")
    assert abs(open_loop[-1, 2]) > 0.2 * abs(disturbance) / 0.5
    assert abs(open_loop[-1, 2]) > 50 * abs(tail[-1, 2])
    assert unfiltered[-1, 8] == pytest.approx(-disturbance * DELAY, abs=1e-9)


def test_first_tick_starts_at_the_measurement():
    """Whatever the initial state, the first tick (at any time) sets the
    model, its one-sample history and the output to the measurement, with
    zero mismatch; the command is not used yet."""
    predictor = _predictor()
    measured = np.arange(12) * 0.1
    state = predictor.step(_initial(predictor), 0.7, measured,
                           [100.0, 1.0, -1.0, 2.0, -2.0, 30.0, -30.0])
    assert state.time == 0.7
    np.testing.assert_array_equal(state.predicted, measured)
    np.testing.assert_array_equal(state.nominal, measured)
    assert len(state.history) == 1 and state.history[0][0] == 0.7
    np.testing.assert_array_equal(state.history[0][1], measured)
    np.testing.assert_array_equal(state.mismatch, np.zeros(12))


@pytest.mark.parametrize("delay", [DELAY, 0.033, 0.0])
def test_history_is_pruned(delay):
    """After many ticks the history covers just the delay plus one period:
    its first sample is at or before t - delay - PERIOD and its second
    after, it ends at t, sampled every H; so at most (delay + PERIOD) / H
    + 2 samples. The interpolated delayed copy needs only t - delay."""
    predictor = _predictor(delay=delay)
    state = _initial(predictor)
    commands = _commands(2)
    for k in range(TICKS + 1):
        state = predictor.step(state, k * PERIOD, X0, commands[k])
    t = TICKS * PERIOD
    times = np.array([s[0] for s in state.history])
    assert times[0] <= t - delay - PERIOD + 1e-12 < times[1]
    assert times[-1] == pytest.approx(t)
    np.testing.assert_allclose(np.diff(times), H, rtol=1e-9)
    assert len(times) <= (delay + PERIOD) / H + 2


def test_angle_mismatch_wraps():
    """A measured roll of -pi + 5 mrad against a model at pi - 5 mrad is a
    mismatch of +10 mrad, not -2 pi + 10 mrad: the correction is blend *
    10 mrad. Thrust off and roll held (phi_d = roll), so the model only
    falls between the two ticks."""
    predictor = _predictor()
    blend = 1.0 - math.exp(-PERIOD / TAU)
    roll = math.pi - 0.005
    x = np.r_[0.0, 0.0, 1.0, roll, 0.0, 0.0, np.zeros(6)]
    command = [0.0, roll, 0.0, 0.0, 0.0, 0.0, 0.0]
    state = predictor.step(_initial(predictor), 0.0, x, command)
    measured = x.copy()
    measured[3] = roll - 2 * math.pi + 0.01  # = -pi + 0.005
    # At t = DELAY the delayed copy is the model at 0, i.e. x.
    state = predictor.step(state, DELAY, measured, command)
    assert state.mismatch[3] == pytest.approx(blend * 0.01, abs=1e-12)
    assert state.predicted[3] == pytest.approx(roll + blend * 0.01,
                                               abs=1e-12)
    np.testing.assert_allclose(state.mismatch[[0, 1, 4, 5]], 0.0, atol=1e-15)


def test_simulator_output_equals_step():
    """In a Drake Simulator with a moving measurement (a cubic through
    random points) and a constant command, the update fires at every
    link tick from 0 (AdvanceTo(t) leaves the one at t itself for later),
    and the output ports equal the predicted state and the disturbance of
    step() replayed on the same inputs at those ticks (the shipped
    observer running); so does the whole state."""
    rng = np.random.default_rng(4)
    knots = np.linspace(0.0, 0.2, 6)
    values = X0[:, None] + 0.05 * rng.normal(size=(12, 6))
    measured = PiecewisePolynomial.CubicShapePreserving(knots, values)
    command = HOVER + [0.3, 0.05, -0.02, 0.2, -0.1, 1.0, -2.0]
    builder = DiagramBuilder()
    predictor = builder.AddSystem(_predictor(disturbance=OBSERVER))
    source = builder.AddSystem(TrajectorySource(measured))
    builder.Connect(source.get_output_port(),
                    predictor.GetInputPort("measured_state"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(command))
                    .get_output_port(), predictor.GetInputPort("command"))
    simulator = Simulator(builder.Build())
    context = predictor.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.11)
    in_context = context.get_abstract_state(0).get_value()
    state = _initial(predictor)
    for k in range(6):  # ticks at 0, 0.02, ..., 0.1
        t = k * PERIOD
        state = predictor.step(state, t, measured.value(t).ravel(), command)
    assert in_context.time == pytest.approx(state.time)
    np.testing.assert_allclose(
        predictor.GetOutputPort("predicted_state").Eval(context),
        state.predicted, rtol=0, atol=1e-12)
    np.testing.assert_allclose(in_context.mismatch, state.mismatch,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        predictor.GetOutputPort("disturbance").Eval(context),
        state.disturbance, rtol=0, atol=1e-12)
    assert len(in_context.history) == len(state.history)
    assert np.abs(state.mismatch).max() > 1e-3  # the feedback was used
    assert np.abs(state.disturbance).max() > 1e-3  # and the observer
