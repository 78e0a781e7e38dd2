"""SmithPredictor (Section 4.3, Fig. 3): the nominal model (the
stabiliser's law with the 7-long command's rate and acceleration
feed-forward) at hand-checkable states, the delay-free prediction against
a plant that is the nominal model behind the link delay, the mismatch
feedback under a constant disturbance, the disturbance observer (a wrong
mass, a constant horizontal acceleration, and off when its time constants
are 0), the bookkeeping of the delay line, and one Drake Simulator run
against step()."""

import math

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from quadbat_drake.control.smith_predictor import (
    MAX_INTEGRATED_MISMATCH,
    MAX_MEASUREMENT_AGE,
    SETTLE_TIME,
    SUBSTEPS,
    SmithPredictor,
    SmithState,
)
from quadbat_drake.scenario import GRAVITY, Scenario
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    QUADROTOR_RATES,
    QUADROTOR_VELOCITY,
    Command,
    Disturbance,
    QuadrotorState,
    size,
)

SCENARIO = Scenario()
CONTROLLER = SCENARIO.controller
GAINS = CONTROLLER.attitude_gains()
MASS = SCENARIO.quadrotor.mass
RATE = SCENARIO.link.rate  # Hz, 50
PERIOD = 1.0 / RATE  # s, 20 ms
DELAY = SCENARIO.link.delay  # s, 30 ms: 1.5 periods, 6 RK4 sub-steps
TAU = SCENARIO.smith.filter_time_constant  # s, 40 ms
H = PERIOD / SUBSTEPS  # s, the predictor's RK4 step
# A command (the Command layout) at hover: all but U1 are 0.
HOVER = np.array([MASS * GRAVITY, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
X0 = np.r_[0.1, -0.2, 0.4, np.zeros(9)]  # hovering at rest
TICKS = 50  # 1 s of link ticks
# s, the shipped disturbance observer's time constants: x, y, along thrust
OBSERVER = tuple(SCENARIO.smith.disturbance_time_constant)
NO_OBSERVER = (0.0, 0.0, 0.0)


def _predictor(*, delay=DELAY, tau=TAU, mass=MASS, disturbance=None):
    """The predictor; `disturbance`: its disturbance_time_constant (unset:
    the constructor's default)."""
    extra = ({} if disturbance is None
             else {"disturbance_time_constant": disturbance})
    return SmithPredictor(GAINS, mass=mass, delay=delay,
                          filter_time_constant=tau, rate=RATE,
                          initial_state=X0, **extra)


def _initial(predictor):
    return predictor.CreateDefaultContext().get_abstract_state(
        0).get_value()


# Half-widths of the random commands: thrust, set-point, the fed-forward
# rates and accelerations (of the size a batting reference asks for).
SPREAD = np.array([1.0, 0.15, 0.15, 0.5, 0.5, 5.0, 5.0])


def _commands(seed=0, count=TICKS + 4):
    """Random commands around hover, set-point and feed-forward alike,
    one per link tick."""
    rng = np.random.default_rng(seed)
    return HOVER + rng.uniform(-SPREAD, SPREAD, (count, size(Command)))


def _eq2_stabilised(x, command, *, mass=MASS, extra_z=0.0):
    """The stabilised quadrotor written out independently: the cascaded
    PD of Eq. 21 on the Euler angles (yaw towards 0) with the command's
    rate and acceleration feed-forward on roll and pitch, kd (kp (w_d -
    w) + w_dot_d - w_dot) + w_ddot_d, the command taken at the vehicle's
    yaw, and Eq. 2's translation with the thrust along the body z axis of
    Drake's RollPitchYaw, plus a constant vertical acceleration
    `extra_z`. (The yaw here is never near pi, so no wrapping is
    needed.)"""
    c = Command(command)
    attitude = x[QUADROTOR_ATTITUDE]
    # The command's roll and pitch at the vehicle's yaw: the attitude
    # whose thrust axis is the command's at yaw zero; the rates turned as
    # the tilt vector [theta, -phi].
    psi = attitude[2]
    axis = (RotationMatrix.MakeZRotation(-psi) @ RollPitchYaw(
        c.phi, c.theta, 0.0).ToRotationMatrix()).matrix()[:, 2]
    target = np.array([np.arctan2(-axis[1], np.hypot(axis[0], axis[2])),
                       np.arctan2(axis[0], axis[2]), 0.0])
    turn = np.array([[np.cos(psi), np.sin(psi)],
                     [-np.sin(psi), np.cos(psi)]])

    def turned(phi, theta):
        tilt = turn @ [theta, -phi]
        return np.array([-tilt[1], tilt[0], 0.0])
    rates = turned(c.phi_dot, c.theta_dot)
    accelerations = turned(c.phi_ddot, c.theta_ddot)
    kp, kd = np.array(GAINS.kp), np.array(GAINS.kd)
    body_z = RollPitchYaw(attitude).ToRotationMatrix().matrix()[:, 2]
    accel = c.U1 / mass * body_z + [0.0, 0.0, extra_z - GRAVITY]
    return np.concatenate([
        x[QUADROTOR_RATES], accel,
        kd * (kp * (target - attitude) + rates - x[QUADROTOR_EULER_RATES])
        + accelerations])


def _plant_rk4(derivatives, commands, *, delay=DELAY, steps=None):
    """The true plant: `derivatives` driven by command j from t_j + delay
    to t_{j+1} + delay (hover before), integrated with the predictor's RK4
    step H from X0. Returns x at n H, n = 0..steps. Every switch lies on
    the H grid when delay is a multiple of H."""
    steps = steps or SUBSTEPS * (TICKS + 2)
    x, out = X0.copy(), [X0.copy()]
    for n in range(steps):
        j = math.floor((n * H - delay) / PERIOD + 1e-9)
        u = HOVER if j < 0 else commands[j]
        k1 = derivatives(x, u)
        k2 = derivatives(x + 0.5 * H * k1, u)
        k3 = derivatives(x + 0.5 * H * k2, u)
        k4 = derivatives(x + H * k3, u)
        x = x + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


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


def _observe(predictor, derivatives, commands, ticks):
    """_fly over `ticks` link ticks against the plant `derivatives`
    (_plant_rk4): the disturbance estimate (Disturbance layout) and
    predicted(t_k) - plant(t_k + delay) at each tick k = 0..ticks."""
    plant = _plant_rk4(derivatives, commands,
                       steps=SUBSTEPS * (ticks + 2))
    state = _initial(predictor)
    ahead = round(predictor.delay / H)
    disturbances, errors = [], []
    for k in range(ticks + 1):
        state = predictor.step(state, k * PERIOD, plant[SUBSTEPS * k],
                               HOVER if k == 0 else commands[k - 1])
        disturbances.append(state.disturbance)
        errors.append(state.predicted - plant[SUBSTEPS * k + ahead])
    return np.array(disturbances), np.array(errors)


def _with_acceleration(ax, ay, *, mass=MASS):
    """_eq2_stabilised (of `mass`) plus a constant horizontal acceleration
    (m/s^2)."""
    def derivatives(x, u):
        dx = _eq2_stabilised(x, u, mass=mass)
        dx[QUADROTOR_VELOCITY] += [ax, ay, 0.0]
        return dx
    return derivatives


def test_observer_estimates_a_wrong_mass_as_thrust_error():
    """The plant is 10 % heavier than the predictor's model (the random
    commands of _commands, thrust +-1 N and set-points +-0.15 rad about
    hover): its specific thrust is m_model / m_world times the model's, so
    the thrust_error estimate converges to m_model / m_world - 1 = -1/11
    = -0.0909 with the shipped time constant along the thrust (0.3 s):
    within 3 % after three time constants (measured 1.8 %), within 1e-4
    after 2 s (measured 8e-6: the commands' ripple); the horizontal
    estimates stay below 3e-3 m/s^2 throughout (measured 7.5e-4, in the
    transient) against the plant's 0.9 m/s^2 shortfall. The prediction
    then carries no steady velocity error (measured 1e-5 m/s over the
    last 10 ticks), where without the observer the lag of the
    proportional feedback leaves one over 0.05 m/s (about the shortfall
    times DELAY + PERIOD (1 - b) / b)."""
    ticks = 100  # 2 s
    commands = _commands(3, ticks + 4)
    heavier = 1.1 * MASS

    def plant(x, u):
        return _eq2_stabilised(x, u, mass=heavier)
    expected = MASS / heavier - 1.0
    assert expected == pytest.approx(-0.0909, abs=1e-4)
    tau = OBSERVER[2]
    d, errors = _observe(_predictor(disturbance=OBSERVER), plant, commands,
                         ticks)
    estimate = Disturbance(d.T)
    three_tau = round(3 * tau / PERIOD)
    assert estimate.thrust_error[three_tau] == pytest.approx(expected,
                                                             rel=0.03)
    assert estimate.thrust_error[-1] == pytest.approx(expected, abs=1e-4)
    assert np.abs(d[:, :2]).max() < 3e-3
    _, open_loop = _observe(_predictor(disturbance=NO_OBSERVER), plant,
                            commands, ticks)
    velocity = np.abs(errors[-10:, QUADROTOR_VELOCITY]).max()
    without = np.abs(open_loop[-10:, QUADROTOR_VELOCITY]).max()
    print(f"\nthrust_error {estimate.thrust_error[three_tau]:.5f} at 3 tau,"
          f" {estimate.thrust_error[-1]:.6f} at 2 s; velocity error "
          f"{velocity:.1e} m/s, without the observer {without:.3f} m/s")
    assert velocity < 1e-3
    assert without > 0.05


def test_observer_estimates_a_constant_horizontal_acceleration():
    """The plant has a constant horizontal acceleration (0.2, -0.15)
    m/s^2 (wind) the model lacks, under random commands. With the shipped
    1 s time constants in x and y the estimate follows the slow pole of
    s^2 + c s + c / tau (c = blend / PERIOD = 19.7 /s: 1.05 /s, about
    1 / tau): after one time constant about 1 - 1/e = 63 % of the truth
    (measured 65 %; band 55 to 72 %), after five within 1.5 % (measured
    0.5 %), while thrust_error stays below 3e-3 (the random tilts put a
    little of the wind along the thrust)."""
    ax, ay = 0.2, -0.15
    tau = OBSERVER[0]
    assert OBSERVER[1] == tau
    ticks = round(5 * tau / PERIOD)  # 5 s
    d, _ = _observe(_predictor(disturbance=OBSERVER),
                    _with_acceleration(ax, ay), _commands(5, ticks + 4),
                    ticks)
    one_tau = round(tau / PERIOD)
    share = d[one_tau, :2] / [ax, ay]
    print(f"\nafter one time constant {share}, after five "
          f"{d[-1, :2] / [ax, ay]}")
    assert np.all((0.55 < share) & (share < 0.72))
    np.testing.assert_allclose(d[-1, :2], [ax, ay], rtol=0.015)
    assert np.abs(Disturbance(d.T).thrust_error).max() < 3e-3


def test_observer_off_changes_nothing():
    """With every time constant 0 (the constructor's default) the
    disturbance stays exactly zero against a plant with a wrong mass and
    wind, and every tick's state (prediction, model, history, mismatch)
    is bit for bit that of the default predictor: the predictor of before
    the observer, which the tests above pin down. One time constant 0
    switches its axis alone off: (0, 0, 0.3) leaves ax and ay exactly 0
    and still moves thrust_error; and a running observer does change the
    prediction (so the comparison can fail)."""
    commands = _commands(6)
    trajectory = _plant_rk4(_with_acceleration(0.2, -0.15, mass=1.1 * MASS),
                            commands)

    def run(predictor):
        states = [_initial(predictor)]
        for k in range(TICKS + 1):
            states.append(predictor.step(
                states[-1], k * PERIOD, trajectory[SUBSTEPS * k],
                HOVER if k == 0 else commands[k - 1]))
        return states
    default = run(_predictor())
    off = run(_predictor(disturbance=NO_OBSERVER))
    for a, b in zip(default, off):
        assert a.time == b.time
        np.testing.assert_array_equal(a.disturbance, np.zeros(3))
        np.testing.assert_array_equal(b.disturbance, np.zeros(3))
        np.testing.assert_array_equal(a.predicted, b.predicted)
        np.testing.assert_array_equal(a.nominal, b.nominal)
        np.testing.assert_array_equal(a.mismatch, b.mismatch)
        assert len(a.history) == len(b.history)
        for (ta, xa), (tb, xb) in zip(a.history, b.history):
            assert ta == tb
            np.testing.assert_array_equal(xa, xb)
    thrust_only = run(_predictor(disturbance=(0.0, 0.0, OBSERVER[2])))
    assert all(not s.disturbance[:2].any() for s in thrust_only)
    assert thrust_only[-1].disturbance[2] < -0.05
    on = run(_predictor(disturbance=OBSERVER))
    assert np.abs(on[-1].predicted - off[-1].predicted).max() > 1e-3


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


def test_observer_holds_through_a_measurement_gap():
    """While the measurement is older than MAX_MEASUREMENT_AGE (a mocap
    blackout: the estimate is dead-reckoned) and for SETTLE_TIME after it
    is fresh again, the disturbance estimate holds; with fresh
    measurements it integrates. A mismatch larger than
    MAX_INTEGRATED_MISMATCH (a transient) is not integrated either."""
    predictor = _predictor(disturbance=OBSERVER)
    state = predictor.step(SmithState(-1.0, X0, (), np.zeros(12),
                                      np.zeros(3)), 0.0, X0, HOVER, 0.0)
    rising = X0.copy()
    rising[8] = 0.05  # m/s up: the model's thrust is too weak
    t = 0.0
    for _ in range(5):
        t += PERIOD
        state = predictor.step(state, t, rising, HOVER, t)
    assert Disturbance(state.disturbance).thrust_error > 0
    gap_start, held = t, None
    for _ in range(8):  # blind: the last frame at gap_start
        t += PERIOD
        state = predictor.step(state, t, rising, HOVER, gap_start)
        if t - gap_start <= MAX_MEASUREMENT_AGE:
            continue  # a frame or two late: still fresh
        if held is None:
            held = state.disturbance.copy()
        np.testing.assert_array_equal(state.disturbance, held)
    assert held is not None
    resumed = t
    while t - resumed < SETTLE_TIME - 1e-9:
        np.testing.assert_array_equal(state.disturbance, held)
        t += PERIOD
        state = predictor.step(state, t, rising, HOVER, t)
    t += PERIOD
    state = predictor.step(state, t, rising, HOVER, t)
    assert not np.array_equal(state.disturbance, held)
    jump = X0.copy()
    jump[8] = 2 * MAX_INTEGRATED_MISMATCH + 1.0  # far beyond any bias
    before = state.disturbance.copy()
    state = predictor.step(state, t + PERIOD, jump, HOVER, t + PERIOD)
    np.testing.assert_array_equal(state.disturbance, before)


def test_observer_holds_while_the_reference_moves():
    """Held on x and y (hold_while_maneuvering), the estimate of a wind
    stops where it is while `maneuvering` (the planner's reference moves:
    ticks 50 to 99 here) and goes on converging once the reference is at
    rest again; not held, maneuvering changes nothing."""
    ax, ay = 0.2, -0.15
    ticks = 3 * TICKS
    commands = _commands(7, ticks + 4)
    plant = _plant_rk4(_with_acceleration(ax, ay), commands,
                       steps=SUBSTEPS * (ticks + 2))
    estimates = {}
    for hold in (True, False):
        predictor = SmithPredictor(
            GAINS, mass=MASS, delay=DELAY, filter_time_constant=TAU,
            rate=RATE, initial_state=X0, disturbance_time_constant=OBSERVER,
            hold_while_maneuvering=(hold, hold, False))
        state, history = _initial(predictor), []
        for k in range(ticks + 1):
            state = predictor.step(
                state, k * PERIOD, plant[SUBSTEPS * k],
                HOVER if k == 0 else commands[k - 1],
                maneuvering=TICKS <= k < 2 * TICKS)
            history.append(state.disturbance)
        estimates[hold] = np.array(history)
    held = estimates[True]
    assert np.abs(held[TICKS - 1, :2]).min() > 0.05
    np.testing.assert_array_equal(held[TICKS:2 * TICKS, :2],
                                  np.tile(held[TICKS - 1, :2], (TICKS, 1)))
    assert (np.abs(held[-1, :2] - [ax, ay]).max()
            < 0.5 * np.abs(held[TICKS - 1, :2] - [ax, ay]).max())
    free = estimates[False]
    assert np.abs(free[2 * TICKS - 1] - free[TICKS - 1]).max() > 0.01
