"""Tests of BallPlant (plants/ball_plant.py): its ports and state, Eq. 31
flight (an exact parabola without drag, the drag laws' directions,
against an independent integration with drag), and the hold before a
later release. The racket impact is in test_ball_plant_impact.py.

Hand-checkable states use drag_coefficient = 0 so that the flight is an
exact parabola, which the error-controlled RK3 integrator reproduces to
round-off.

The flight tests throw the ball at t = 0 (release_time 0, see _ball);
the hold before a later release has its own tests at the end."""

import dataclasses

import numpy as np
import pytest
from helpers import GRAVITY_VECTOR, eq31
from pydrake.systems.analysis import Simulator
from scipy.integrate import solve_ivp

from helpers.ball_plant import (
    ACCURACY,
    _ball,
    _no_drag,
    _parabola,
    _quadrotor_state,
    _run,
    _still,
)
from quadbat_drake.plants.ball_model import drag_constant
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.scenario import BallParams, RacketParams, load_scenario
from quadbat_drake.signals import BALL_POSITION, BALL_VELOCITY, Impact, size


def _far_away():
    """A quadrotor state whose racket the ball can never reach."""
    return _quadrotor_state(position=(0.0, 0.0, -100.0))


# Structure -------------------------------------------------------------

def test_ports_and_state_layout():
    """Named ports with the documented sizes, 3 + 3 continuous states."""
    plant = BallPlant(BallParams(), RacketParams())
    assert plant.num_input_ports() == 1
    assert plant.GetInputPort("quadrotor_state").size() == 12
    assert plant.num_output_ports() == 2
    assert plant.GetOutputPort("state").size() == 6
    assert plant.GetOutputPort("impact").size() == size(Impact)
    context = plant.CreateDefaultContext()
    assert context.num_continuous_states() == 6
    assert context.get_continuous_state().num_q() == 3
    assert context.get_continuous_state().num_v() == 3


def test_default_state_is_the_scenario_throw():
    """The default context holds the scenario's throw: the scenario's ball
    (released at 2 s) at rest at initial_position, not yet released, the
    throw's velocity in the plant's first numeric parameter, the world's
    drag constant and COR (centre, rim) in its second; a ball released
    at t = 0 already flying with it. The impact record starts empty. A
    second, non-default BallParams guards against values typed into the
    plant."""
    ball = load_scenario().ball
    assert ball.release_time == 2.0
    other = BallParams(initial_position=[0.1, 0.2, 0.3],
                       initial_velocity=[-1.0, 2.0, -3.0], release_time=0.0)
    for params, velocity, released in (
            (ball, [0.0, 0.0, 0.0], 0.0),
            (other, other.initial_velocity, 1.0)):
        plant = BallPlant(params, RacketParams())
        context = plant.CreateDefaultContext()
        plant.GetInputPort("quadrotor_state").FixValue(context, _far_away())
        np.testing.assert_array_equal(plant.state_port.Eval(context),
                                      [*params.initial_position, *velocity])
        np.testing.assert_array_equal(plant.impact_port.Eval(context),
                                      np.zeros(size(Impact)))
        assert context.num_numeric_parameter_groups() == 2
        np.testing.assert_array_equal(
            context.get_numeric_parameter(0).value(),
            params.initial_velocity)
        np.testing.assert_array_equal(
            context.get_numeric_parameter(1).value(),
            [drag_constant(params), 0.7, 0.5])
        assert context.num_discrete_state_groups() == 2
        np.testing.assert_array_equal(context.get_discrete_state(1).value(),
                                      [released])


# Free flight and drag --------------------------------------------------

def test_free_flight_without_drag_is_the_parabola():
    """Drag-free flight of the scenario's throw with the racket far away is
    the analytic parabola. RK3 integrates a quadratic exactly, so 1e-9 m
    and 1e-9 m/s leave room only for round-off."""
    ball = _no_drag()
    rig = _still(ball, RacketParams(), _far_away())
    p, v, impact = _run(rig, ball.initial_position, ball.initial_velocity,
                        1.2)
    p_ref, v_ref = _parabola(ball.initial_position, ball.initial_velocity,
                             1.2)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-9)
    assert impact.count == 0


def _acceleration(ball, velocity):
    """The plant's acceleration at `velocity` (it checks p_dot = v too)."""
    rig = _still(ball, RacketParams(), _far_away())
    rig.plant.set_initial_state(rig.context, [0.0, 0.0, 1.0], velocity)
    derivatives = rig.plant.EvalTimeDerivatives(rig.context).CopyToVector()
    np.testing.assert_array_equal(derivatives[BALL_POSITION], velocity)
    return derivatives[BALL_VELOCITY]


def _k(ball):
    return ball.drag_coefficient * ball.air_density * np.pi \
        * ball.radius**2 / (2.0 * ball.mass)


def test_at_rest_the_ball_falls_with_g():
    """Zero velocity means zero drag: the acceleration is exactly -g z."""
    np.testing.assert_array_equal(
        _acceleration(_ball(), [0.0, 0.0, 0.0]), GRAVITY_VECTOR)


def test_norm_drag_is_antiparallel_with_quadratic_magnitude():
    """drag_law 'norm': a + g z is antiparallel to v with magnitude
    C_d rho pi r^2 |v|^2 / (2 m); v = (3, -4, 12) has |v| = 13 m/s.
    1e-12 covers round-off only."""
    ball = _ball(drag_law="norm")
    v = np.array([3.0, -4.0, 12.0])
    drag = _acceleration(ball, v) - GRAVITY_VECTOR
    assert drag @ v < 0
    np.testing.assert_allclose(np.linalg.norm(drag), _k(ball) * 13.0**2,
                               rtol=1e-12)
    np.testing.assert_allclose(drag / np.linalg.norm(drag), -v / 13.0,
                               rtol=0, atol=1e-12)


def test_elementwise_drag_opposes_each_component():
    """drag_law 'elementwise' (Eq. 31 as printed): component i is
    -k |v_i| v_i with k = C_d rho pi r^2 / (2 m), so it opposes v_i."""
    ball = _ball(drag_law="elementwise")
    v = np.array([3.0, -4.0, 12.0])
    drag = _acceleration(ball, v) - GRAVITY_VECTOR
    assert drag @ v < 0
    assert np.all(np.sign(drag) == -np.sign(v))
    np.testing.assert_allclose(drag, -_k(ball) * np.abs(v) * v, rtol=1e-12)


@pytest.mark.parametrize("drag_law", ["norm", "elementwise"])
def test_flight_with_drag_matches_independent_integration(drag_law):
    """The Simulator's flight of the scenario throw, with drag, agrees with
    solve_ivp (DOP853, rtol 1e-10) of a hand-written Eq. 31 to 1e-5 m and
    1e-5 m/s at four times of a 1.2 s flight. Drag moves the ball by
    several cm over that flight, so a wrong law fails by far."""
    ball = _ball(drag_law=drag_law)
    rig = _still(ball, RacketParams(), _far_away())
    x0 = np.array([*ball.initial_position, *ball.initial_velocity])
    times = [0.3, 0.6, 0.9, 1.2]
    reference = solve_ivp(eq31(ball), (0.0, times[-1]), x0, method="DOP853",
                          rtol=1e-10, atol=1e-12, t_eval=times).y.T
    rig.plant.set_initial_state(rig.context, x0[BALL_POSITION],
                                x0[BALL_VELOCITY])
    simulator = Simulator(rig.system, rig.root)
    simulator.get_mutable_integrator().set_target_accuracy(ACCURACY)
    rig.root.SetAccuracy(ACCURACY)
    for t, x_ref in zip(times, reference):
        simulator.AdvanceTo(t)
        x = rig.plant.state_port.Eval(rig.context)
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-5)
    p_free, _ = _parabola(x0[BALL_POSITION], x0[BALL_VELOCITY], times[-1])
    assert np.linalg.norm(p_free - reference[-1][BALL_POSITION]) > 0.03


# The release --------------------------------------------------------------

RELEASE = 0.5  # s
HOLD_TIMES = [0.0, 0.1, 0.25, 0.4, 0.4999, RELEASE]  # s, in the hold
FLIGHT_TIMES = [1e-6, 0.3, 0.6, 0.9, 1.2]  # s after the release


def _simulator(rig):
    """A Simulator of `rig` with the physics checks' accuracy."""
    simulator = Simulator(rig.system, rig.root)
    simulator.get_mutable_integrator().set_target_accuracy(ACCURACY)
    rig.root.SetAccuracy(ACCURACY)
    return simulator


def _released(rig):
    """The plant's discrete `released` flag (its second group)."""
    return rig.context.get_discrete_state(1).value()[0]


def _assert_held(rig, simulator, position, times):
    """At each of `times` (s) the ball is exactly at `position`, at rest,
    with zero derivatives and not yet released."""
    for t in times:
        simulator.AdvanceTo(t)
        np.testing.assert_array_equal(rig.plant.state_port.Eval(rig.context),
                                      [*position, 0.0, 0.0, 0.0])
        np.testing.assert_array_equal(
            rig.plant.EvalTimeDerivatives(rig.context).CopyToVector(),
            np.zeros(6))
        assert _released(rig) == 0.0


def _assert_flies_as_thrown(rig, simulator, position, velocity, ball):
    """After the release at RELEASE the ball's state at RELEASE + tau is
    that of a ball released at t = 0 (release_time 0, otherwise `ball`),
    thrown from `position` with `velocity` and simulated alike for tau,
    at each tau of FLIGHT_TIMES. The two integrations take different
    steps (the held one starts the flight from the hold's long steps):
    1e-9 m and m/s covers that at ACCURACY (measured 1.3e-11 with drag,
    round-off without)."""
    thrown = _still(dataclasses.replace(ball, release_time=0.0),
                    RacketParams(), _far_away())
    thrown.plant.set_initial_state(thrown.context, position, velocity)
    reference = _simulator(thrown)
    for tau in FLIGHT_TIMES:
        simulator.AdvanceTo(RELEASE + tau)
        reference.AdvanceTo(tau)
        assert _released(rig) == 1.0
        np.testing.assert_allclose(
            rig.plant.state_port.Eval(rig.context),
            thrown.plant.state_port.Eval(thrown.context), rtol=0, atol=1e-9)
    assert Impact(rig.plant.impact_port.Eval(rig.context)).count == 0


@pytest.mark.parametrize("drag_coefficient",
                         [BallParams().drag_coefficient, 0.0])
def test_ball_is_held_at_rest_until_the_release(drag_coefficient):
    """Released at 0.5 s, the ball stays exactly at initial_position with
    zero velocity (and zero derivatives) up to the release instant, then
    flies exactly as the throw from that state released at t = 0 does
    over the same flight time; without drag that is the parabola from
    0.5 s (1e-9: round-off)."""
    ball = BallParams(drag_coefficient=drag_coefficient,
                      release_time=RELEASE)
    rig = _still(ball, RacketParams(), _far_away())
    simulator = _simulator(rig)
    _assert_held(rig, simulator, ball.initial_position, HOLD_TIMES)
    _assert_flies_as_thrown(rig, simulator, ball.initial_position,
                            ball.initial_velocity, ball)
    if drag_coefficient == 0.0:
        p_ref, v_ref = _parabola(ball.initial_position,
                                 ball.initial_velocity, FLIGHT_TIMES[-1])
        x = rig.plant.state_port.Eval(rig.context)
        np.testing.assert_allclose(x[BALL_POSITION], p_ref, rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(x[BALL_VELOCITY], v_ref, rtol=0,
                                   atol=1e-9)


def test_set_initial_state_before_the_release_holds_the_new_throw():
    """set_initial_state before the release, at t = 0 and again in the
    middle of the hold, moves the ball to the new position at rest and
    stores the new velocity (the numeric parameter), not the state's; the
    release then throws it from the last position set with the last
    velocity set, exactly as a ball released at t = 0 from there."""
    ball = BallParams(release_time=RELEASE)
    rig = _still(ball, RacketParams(), _far_away())
    first = ([0.2, -0.3, 1.5], [-0.5, 1.0, 4.0])
    second = ([-0.4, 0.6, 1.2], [1.0, -0.8, 5.0])
    rig.plant.set_initial_state(rig.context, *first)
    np.testing.assert_array_equal(rig.context.get_numeric_parameter(0)
                                  .value(), first[1])
    simulator = _simulator(rig)
    _assert_held(rig, simulator, first[0], [0.0, 0.1, 0.25])
    rig.plant.set_initial_state(rig.context, *second)
    np.testing.assert_array_equal(rig.context.get_numeric_parameter(0)
                                  .value(), second[1])
    _assert_held(rig, simulator, second[0], [0.25, 0.4, 0.4999, RELEASE])
    _assert_flies_as_thrown(rig, simulator, *second, ball)


def test_ball_released_at_zero_flies_at_once():
    """release_time 0: the default context is the throw itself, already
    released, its derivatives the flight's ([v, -g z], drag 0), and the
    ball flies the parabola from t = 0 (1e-9: round-off) without any
    set_initial_state."""
    ball = _no_drag()
    rig = _still(ball, RacketParams(), _far_away())
    x0 = [*ball.initial_position, *ball.initial_velocity]
    np.testing.assert_array_equal(rig.plant.state_port.Eval(rig.context), x0)
    assert _released(rig) == 1.0
    np.testing.assert_array_equal(
        rig.plant.EvalTimeDerivatives(rig.context).CopyToVector(),
        [*ball.initial_velocity, *GRAVITY_VECTOR])
    simulator = _simulator(rig)
    for t in [0.01, 0.3, 1.2]:
        simulator.AdvanceTo(t)
        p_ref, v_ref = _parabola(ball.initial_position,
                                 ball.initial_velocity, t)
        x = rig.plant.state_port.Eval(rig.context)
        np.testing.assert_allclose(x[BALL_POSITION], p_ref, rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(x[BALL_VELOCITY], v_ref, rtol=0,
                                   atol=1e-9)
