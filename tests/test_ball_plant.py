"""Tests of BallPlant: Eq. 31 flight and the witness-function racket impact.

Hand-checkable states use drag_coefficient = 0 so that the flight is an
exact parabola, which the error-controlled RK3 integrator reproduces to
round-off; then every tolerance below only has to cover the witness
isolation window (0.01 * accuracy * 1 s in Drake's Simulator).

The flight and impact tests throw the ball at t = 0 (release_time 0, see
_ball); the hold before a later release has its own tests at the end.
"""

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from helpers import GRAVITY_VECTOR, eq31
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from quadbat_drake.plants.ball_model import drag_constant
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.racket import Racket, body_rotation
from quadbat_drake.scenario import (
    GRAVITY,
    BallParams,
    RacketParams,
    load_scenario,
)
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    IMPACT_POINT,
    IMPACT_VELOCITY_AFTER,
    IMPACT_VELOCITY_BEFORE,
    QUADROTOR_ATTITUDE,
    QUADROTOR_POSE,
    QUADROTOR_POSITION,
    QUADROTOR_RATES,
    Impact,
    size,
)

ACCURACY = 1e-8  # Simulator accuracy for the physics checks
HOVER = np.array([0.0, 0.0, 0.4])  # m, quadrotor CoM in the impact tests
DROP = 0.05  # m, fall of the ball's surface onto the racket


def _ball(**kwargs) -> BallParams:
    """BallParams thrown at t = 0: released at once, not held at rest."""
    return BallParams(**{"release_time": 0.0, **kwargs})


def _no_drag(**kwargs) -> BallParams:
    return _ball(drag_coefficient=0.0, **kwargs)


def _quadrotor_state(position=HOVER, angles=(0.0, 0.0, 0.0),
                     velocity=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    return np.array([*position, *angles, *velocity, *rates], dtype=float)


def _far_away():
    """A quadrotor state whose racket the ball can never reach."""
    return _quadrotor_state(position=(0.0, 0.0, -100.0))


@dataclass
class _Rig:
    """The system to simulate, the BallPlant in it, the plant's context and
    the root context."""
    system: object
    plant: BallPlant
    context: object
    root: object


def _still(ball, racket, quadrotor_state):
    """BallPlant alone, the racket held still by FixValue."""
    plant = BallPlant(ball, racket)
    context = plant.CreateDefaultContext()
    plant.quadrotor_state_port.FixValue(context, quadrotor_state)
    return _Rig(plant, plant, context, context)


def _moving(ball, racket, quadrotor_state, t_end=1.0):
    """BallPlant fed by a TrajectorySource whose pose moves at the constant
    rates in `quadrotor_state` (its pose is the one at t = 0): a racket
    translating and rotating with consistent position and velocity."""
    q0 = np.asarray(quadrotor_state, dtype=float)
    q1 = q0.copy()
    q1[:6] += t_end * q0[6:]
    motion = PiecewisePolynomial.FirstOrderHold(
        [0.0, t_end], np.column_stack([q0, q1]))
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("racket_motion", TrajectorySource(motion))
    plant = builder.AddNamedSystem("ball", BallPlant(ball, racket))
    builder.Connect(source.get_output_port(),
                    plant.GetInputPort("quadrotor_state"))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    return _Rig(diagram, plant, plant.GetMyContextFromRoot(root), root)


def _simulate(system, root_context, t_final, accuracy=ACCURACY):
    """Runs a Simulator to t_final. Drake needs the accuracy in the context:
    without it the first witness trigger raises ("accuracy is not set in
    the context"), since the isolation window is derived from it."""
    simulator = Simulator(system, root_context)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    root_context.SetAccuracy(accuracy)
    simulator.AdvanceTo(t_final)
    return simulator


def _run(rig, position, velocity, t_final, accuracy=ACCURACY):
    """Throws the ball from `position` with `velocity` at t = 0; returns its
    position, velocity and impact record at t_final."""
    rig.plant.set_initial_state(rig.context, position, velocity)
    _simulate(rig.system, rig.root, t_final, accuracy)
    state = rig.plant.state_port.Eval(rig.context)
    return (state[BALL_POSITION], state[BALL_VELOCITY],
            Impact(rig.plant.impact_port.Eval(rig.context)))


def _parabola(position, velocity, t):
    p0, v0 = np.asarray(position, float), np.asarray(velocity, float)
    return p0 + v0 * t + 0.5 * GRAVITY_VECTOR * t**2, v0 + GRAVITY_VECTOR * t


def _drop(rig, radial=0.0, t_after=0.01, accuracy=ACCURACY):
    """Drops the ball from rest, `radial` m off the axis along x, with its
    surface DROP m above the level racket face of a quadrotor at HOVER at
    t = 0. Returns the start, the analytic time t* at which the surface
    reaches a still face (drag 0), and the state and record at
    t* + t_after."""
    top = HOVER[2] + rig.plant.racket.params.offset
    start = [radial, 0.0, top + rig.plant.ball.radius + DROP]
    t_hit = np.sqrt(2.0 * DROP / GRAVITY)
    p, v, impact = _run(rig, start, [0.0, 0.0, 0.0], t_hit + t_after,
                        accuracy)
    return start, t_hit, p, v, impact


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
        plant.quadrotor_state_port.FixValue(context, _far_away())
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


# Impacts ----------------------------------------------------------------

def test_centred_impact_on_still_level_racket():
    """Dropped onto the centre of a still, level racket, the ball bounces
    with v_z+ = -0.7 v_z-: one impact, contact at the racket-frame origin,
    COR 0.7, and the rebound parabola afterwards. Drag 0, so v_z- = -g t*;
    1e-6 covers the isolation window (1e-10 s) many times over."""
    rig = _still(_no_drag(), RacketParams(), _quadrotor_state())
    t_after = 0.05
    start, t_hit, p, v, impact = _drop(rig, t_after=t_after)
    v_before = np.array([0.0, 0.0, -GRAVITY * t_hit])
    assert impact.count == 1
    assert impact.restitution == 0.7
    np.testing.assert_allclose(impact[IMPACT_POINT], [0.0, 0.0, 0.0],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_BEFORE], v_before,
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_AFTER],
                               -0.7 * impact[IMPACT_VELOCITY_BEFORE],
                               rtol=1e-12, atol=0)
    p_ref, v_ref = _parabola([0.0, 0.0, start[2] - DROP], -0.7 * v_before,
                             t_after)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-6)


def test_repeated_bounces_are_counted_and_timed():
    """Two bounces on a still racket: the count reaches 2, and the second
    impact comes 2 * 0.7 g t* / g after the first, with speed 0.7 g t*
    before and 0.49 g t* after it (drag 0; 1e-6 s and 1e-6 m/s)."""
    rig = _still(_no_drag(), RacketParams(), _quadrotor_state())
    t_hit = np.sqrt(2.0 * DROP / GRAVITY)
    t_second = t_hit + 2.0 * 0.7 * t_hit
    *_, impact = _drop(rig, t_after=t_second - t_hit + 0.01)
    assert impact.count == 2
    assert impact.time == pytest.approx(t_second, abs=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_BEFORE],
                               [0.0, 0.0, -0.7 * GRAVITY * t_hit],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_AFTER],
                               [0.0, 0.0, 0.49 * GRAVITY * t_hit],
                               rtol=0, atol=1e-6)


def test_impact_time_accuracy():
    """The recorded impact time equals the analytic time at which the
    ball's surface reaches the racket plane (drag 0), at the scenario's
    integrator accuracy. Drake isolates a witness to 0.01 * accuracy * 1 s
    (1e-6 s at the scenario's 1e-4; measured error 1.1e-7 s); asserted:
    ten times that window, and 1e-4 s whatever the accuracy."""
    accuracy = load_scenario().simulation.simulator.accuracy
    rig = _still(_no_drag(), RacketParams(), _quadrotor_state())
    _, t_hit, _, _, impact = _drop(rig, accuracy=accuracy)
    assert impact.count == 1
    error = impact.time - t_hit
    assert abs(error) < min(1e-4, 0.1 * accuracy), \
        f"impact time error {error:.3g} s"


def test_impact_on_racket_moving_up():
    """A level racket rising at V = 0.5 m/s: the relative normal velocity
    reverses times the COR, v+ = -e v- + (1 + e) V, with the impact at
    the root of DROP - g t^2 / 2 = V t. Ignoring the racket velocity
    would be off by (1 + e) V = 0.85 m/s; 1e-6 covers the isolation."""
    V = 0.5
    e = RacketParams().restitution
    rig = _moving(_no_drag(), RacketParams(),
                  _quadrotor_state(velocity=(0.0, 0.0, V)))
    _, _, _, _, impact = _drop(rig)
    t_hit = (-V + np.sqrt(V**2 + 2.0 * GRAVITY * DROP)) / GRAVITY
    v_before = -GRAVITY * t_hit
    assert impact.count == 1
    assert impact.time == pytest.approx(t_hit, abs=1e-6)
    np.testing.assert_allclose(impact[IMPACT_POINT], [0.0, 0.0, 0.0],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_BEFORE],
                               [0.0, 0.0, v_before], rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        impact[IMPACT_VELOCITY_AFTER],
        [0.0, 0.0, -e * v_before + (1.0 + e) * V], rtol=0, atol=1e-6)
    assert impact.vz_after - V == pytest.approx(
        -e * (impact.vz_before - V), abs=1e-12)


def test_impact_on_tilted_racket():
    """A still racket pitched by theta = 0.2 rad and yawed by psi = 0.5 rad
    (Z-Y-X: normal n = (cos psi sin theta, sin psi sin theta, cos theta);
    an X-Y-Z reading would give (sin theta, 0, cos theta)). The ball falls
    vertically onto the racket centre. By hand, v+ = v- - (1 + e)(v-.n) n:
    the normal component reverses times 0.7, the tangential one is kept.
    1e-6 covers the isolation window."""
    theta, psi = 0.2, 0.5
    racket = RacketParams()
    ball = _no_drag()
    n = np.array([np.cos(psi) * np.sin(theta), np.sin(psi) * np.sin(theta),
                  np.cos(theta)])
    rig = _still(ball, racket, _quadrotor_state(angles=(0.0, theta, psi)))
    start = HOVER + (racket.offset + ball.radius) * n + [0.0, 0.0, DROP]
    t_hit = np.sqrt(2.0 * DROP / GRAVITY)
    _, _, impact = _run(rig, start, [0.0, 0.0, 0.0], t_hit + 0.01)
    v_before = np.array([0.0, 0.0, -GRAVITY * t_hit])
    v_after = v_before - 1.7 * (v_before @ n) * n
    assert impact.count == 1
    assert impact.time == pytest.approx(t_hit, abs=1e-6)
    assert impact.restitution == pytest.approx(0.7, abs=1e-9)
    np.testing.assert_allclose(impact[IMPACT_POINT], [0.0, 0.0, 0.0],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_AFTER], v_after,
                               rtol=0, atol=1e-6)
    after = impact[IMPACT_VELOCITY_AFTER]
    before = impact[IMPACT_VELOCITY_BEFORE]
    assert after @ n == pytest.approx(-0.7 * (before @ n), abs=1e-12)
    np.testing.assert_allclose(after - (after @ n) * n,
                               before - (before @ n) * n, rtol=0, atol=1e-12)
    assert np.linalg.norm(after[:2]) > 0.3  # the tilt deflects the ball


def test_impact_on_rolling_racket_includes_rotation():
    """A racket rolling at phi_dot = 5 rad/s (level at t0, 30 ms before
    the ball arrives), hit 4 cm off-centre along y: the racket point velocity
    is omega x r, omega = (phi_dot, 0, 0), r from the CoM to the contact,
    about 0.2 m/s up here. Impact time, COR and after-velocity come from
    hand formulas for a racket rolled about x, n = (0, -sin phi, cos phi).
    1e-6 s and 1e-5 m/s cover the isolation window."""
    w, y0 = 5.0, 0.04
    racket = RacketParams()
    ball = _no_drag()
    t_fall = np.sqrt(2.0 * DROP / GRAVITY)  # onto the level racket
    t0 = t_fall - 0.03
    rig = _moving(ball, racket, _quadrotor_state(angles=(-w * t0, 0.0, 0.0),
                                                 rates=(w, 0.0, 0.0)))
    start = np.array([0.0, y0, HOVER[2] + racket.offset + ball.radius + DROP])
    _, _, impact = _run(rig, start, [0.0, 0.0, 0.0], t_fall + 0.02)

    def normal(t):
        phi = w * (t - t0)
        return np.array([0.0, -np.sin(phi), np.cos(phi)])

    def gap(t):
        n = normal(t)
        p, _ = _parabola(start, [0.0, 0.0, 0.0], t)
        return (p - HOVER - racket.offset * n) @ n - ball.radius

    t_hit = brentq(gap, 0.5 * t_fall, 1.5 * t_fall, xtol=1e-14)
    n = normal(t_hit)
    p, v = _parabola(start, [0.0, 0.0, 0.0], t_hit)
    lever = p - ball.radius * n - HOVER
    racket_velocity = np.array([0.0, -w * lever[2], w * lever[1]])
    offset = p - HOVER - racket.offset * n
    radial = np.linalg.norm(offset - (offset @ n) * n)
    e = 0.7 - 0.2 * (radial / racket.radius) ** 2
    v_after = v - (1.0 + e) * ((v - racket_velocity) @ n) * n
    v_after_without_spin = v - (1.0 + e) * (v @ n) * n
    body_y = np.array([0.0, n[2], -n[1]])  # Rx(phi) y
    contact_in_racket = [0.0, (lever - racket.offset * n) @ body_y, 0.0]

    assert impact.count == 1
    assert impact.time == pytest.approx(t_hit, abs=1e-6)
    assert impact.restitution == pytest.approx(e, abs=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_BEFORE], v,
                               rtol=0, atol=1e-5)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_AFTER], v_after,
                               rtol=0, atol=1e-5)
    np.testing.assert_allclose(impact[IMPACT_POINT], contact_in_racket,
                               rtol=0, atol=1e-6)
    assert np.linalg.norm(v_after - v_after_without_spin) > 0.2
    assert abs(n[1]) > 0.01  # rolled at the impact: racket frame != world


def test_racket_point_velocity_is_the_derivative_of_the_point():
    """Racket.point_velocity (CoM velocity plus omega x r, omega from the
    Z-Y-X Euler rates) equals the central difference of a body-fixed
    point x(t) + R(t) b at a general attitude and rates. h = 1e-5 s keeps
    truncation and round-off below 1e-9 m/s; 1e-7 is asserted."""
    q = _quadrotor_state(position=(0.3, -0.2, 0.5), angles=(0.3, -0.4, 1.1),
                         velocity=(0.5, -1.0, 2.0), rates=(2.0, -3.0, 4.0))
    body_point = np.array([0.02, -0.04, 0.05])
    racket = Racket(RacketParams())

    def point(t):
        q_t = q[QUADROTOR_POSE] + t * q[QUADROTOR_RATES]
        return q_t[QUADROTOR_POSITION] \
            + body_rotation(*q_t[QUADROTOR_ATTITUDE]) @ body_point

    h = 1e-5
    expected = (point(h) - point(-h)) / (2.0 * h)
    np.testing.assert_allclose(racket.point_velocity(q, point(0.0)),
                               expected, rtol=0, atol=1e-7)


def test_restitution_falls_from_centre_to_rim():
    """Racket.restitution: 0.7 at the centre, 0.5 at and beyond the rim,
    quadratic and decreasing in between (the Fig. 6 trend)."""
    params = RacketParams()
    racket = Racket(params)
    radii = np.linspace(0.0, params.radius, 14)
    values = np.array([racket.restitution(r) for r in radii])
    assert values[0] == params.restitution == 0.7
    assert values[-1] == pytest.approx(params.rim_restitution, abs=1e-15)
    assert racket.restitution(2.0 * params.radius) == pytest.approx(
        params.rim_restitution, abs=1e-15)
    assert np.all(np.diff(values) < 0)
    np.testing.assert_allclose(
        values, 0.7 - 0.2 * (radii / params.radius) ** 2, rtol=1e-12)


@pytest.mark.parametrize("radial", [0.0, 0.03, 0.062])
def test_off_centre_impacts_use_the_local_restitution(radial):
    """Vertical drops 0, 3 and 6.2 cm from the axis (the last 3 mm inside
    the rim) are batted with COR 0.7 - 0.2 (rho / R)^2 (0.518 near the
    rim) and v+ = -COR v-; the contact point is (rho, 0, 0) +- 1e-6 m."""
    rig = _still(_no_drag(), RacketParams(), _quadrotor_state())
    *_, impact = _drop(rig, radial=radial)
    cor = 0.7 - 0.2 * (radial / RacketParams().radius) ** 2
    assert impact.count == 1
    assert impact.restitution == pytest.approx(cor, abs=1e-12)
    np.testing.assert_allclose(impact[IMPACT_POINT], [radial, 0.0, 0.0],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_AFTER],
                               -cor * impact[IMPACT_VELOCITY_BEFORE],
                               rtol=1e-12, atol=0)


def test_a_world_set_in_the_context_is_flown_as_if_built():
    """A plant built for the nominal ball and racket, with another
    world's drag (ball 40 % draggier, 10 % lighter) and COR (0.6 / 0.45)
    set in its context (set_world), bats a ball dropped 3 cm off the axis
    exactly as a plant built for that world does: the same state and
    record, bit for bit; and not as the nominal plant does."""
    ball = _ball(drag_coefficient=0.658, mass=0.00414)
    racket = dataclasses.replace(RacketParams(), restitution=0.6,
                                 rim_restitution=0.45)
    reused = _still(_ball(), RacketParams(), _quadrotor_state())
    reused.plant.set_world(reused.context, ball, racket)
    built = _still(ball, racket, _quadrotor_state())
    nominal = _still(_ball(), RacketParams(), _quadrotor_state())
    flown = [_drop(rig, radial=0.03, t_after=0.2)
             for rig in (reused, built, nominal)]
    for a, b in zip(flown[0][2:4], flown[1][2:4]):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(flown[0][4][:], flown[1][4][:])
    assert flown[0][4].restitution != flown[2][4].restitution
    assert np.abs(flown[0][2] - flown[2][2]).max() > 1e-3


def test_ball_just_outside_the_rim_passes():
    """Centre 3 mm outside the rim: no impact, and the ball falls on 5 cm
    through the racket plane exactly as in free flight (1e-9: round-off).
    The model only bats a centre over the disc; a real 10 mm ball would
    clip the edge."""
    rig = _still(_no_drag(), RacketParams(), _quadrotor_state())
    start, t_hit, p, v, impact = _drop(rig, radial=RacketParams().radius
                                       + 0.003, t_after=0.1)
    p_ref, v_ref = _parabola(start, [0.0, 0.0, 0.0], t_hit + 0.1)
    assert impact.count == 0
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-9)
    assert p[2] < HOVER[2] + RacketParams().offset - 0.05


def test_ball_from_below_passes_up_through_the_racket():
    """A ball thrown up from 5 cm below the racket face on its axis passes
    up through the plane untouched (the racket is one-sided): no impact,
    free-flight state (1e-9: round-off), stopped at t = 0.15 s before it
    can fall back onto the face."""
    racket = RacketParams()
    rig = _still(_no_drag(), racket, _quadrotor_state())
    start = [0.0, 0.0, HOVER[2] + racket.offset - 0.05]
    velocity = [0.0, 0.0, 2.0]
    p, v, impact = _run(rig, start, velocity, 0.15)
    p_ref, v_ref = _parabola(start, velocity, 0.15)
    assert impact.count == 0
    assert p[2] > HOVER[2] + racket.offset + 0.1
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-9)


SLIDE_TIME = 0.02  # s


def _slide_over_rim(height_above_plane, vz):
    """The ball's centre starts `height_above_plane` m above the level
    racket face, 1 cm outside the rim, moving towards the axis at 1 m/s
    with vertical velocity vz (drag 0); it crosses the rim at 0.01 s, with
    its surface below the face in all cases used, so the witness
    max(gap, rho - R) turns non-positive there."""
    racket = RacketParams()
    rig = _still(_no_drag(), racket, _quadrotor_state())
    start = [racket.radius + 0.01, 0.0,
             HOVER[2] + racket.offset + height_above_plane]
    velocity = [-1.0, 0.0, vz]
    p, v, impact = _run(rig, start, velocity, SLIDE_TIME)
    return start, velocity, p, v, impact


@pytest.mark.parametrize("height, vz", [
    (0.002, 0.2),     # surface below the face, ball moving away from it
    (-0.015, -0.5),   # centre below the face, ball moving down
])
def test_rim_crossing_below_the_face_is_not_an_impact(height, vz):
    """A ball moving away from the racket, or one whose centre is already
    below the face, slides in over the rim untouched: no impact, and the
    free-flight state (1e-9: round-off)."""
    start, velocity, p, v, impact = _slide_over_rim(height, vz)
    p_ref, v_ref = _parabola(start, velocity, SLIDE_TIME)
    assert impact.count == 0
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-9)


def test_ball_clipping_the_rim_while_descending_is_batted():
    """Contrast to the test above: a descending ball whose centre is above
    the face (surface below it) as it crosses the rim is batted there, at
    contact radius R with the rim COR 0.5, so the witness does fire at the
    rim and the no-impact cases above rest on the impact guard."""
    racket = RacketParams()
    *_, impact = _slide_over_rim(0.005, -0.2)
    assert impact.count == 1
    assert impact.time == pytest.approx(0.01, abs=1e-6)
    assert impact.point_x == pytest.approx(racket.radius, abs=1e-6)
    assert impact.restitution == pytest.approx(
        racket.rim_restitution, abs=1e-6)
    assert impact.vz_after > 0


def _oblique_pass(vx, crossing_radial, t_cross=0.5011, max_step=None):
    """A drag-free ball whose surface crosses the still, level racket face
    at t_cross, `crossing_radial` m from the axis along x, with velocity
    (vx, 0, -3) m/s there. Returns the impact record at t_cross + 0.05."""
    racket = RacketParams()
    ball = _no_drag()
    rig = _still(ball, racket, _quadrotor_state())
    v_cross = np.array([vx, 0.0, -3.0])
    p_cross = np.array([crossing_radial, 0.0,
                        HOVER[2] + racket.offset + ball.radius])
    v0 = v_cross - GRAVITY_VECTOR * t_cross
    p0 = p_cross - v0 * t_cross - 0.5 * GRAVITY_VECTOR * t_cross**2
    rig.plant.set_initial_state(rig.context, p0, v0)
    simulator = Simulator(rig.system, rig.root)
    if max_step is not None:
        simulator.get_mutable_integrator().set_maximum_step_size(max_step)
    rig.root.SetAccuracy(ACCURACY)
    simulator.AdvanceTo(t_cross + 0.05)
    return Impact(rig.plant.impact_port.Eval(rig.context))


def test_fast_oblique_ball_is_batted_whatever_the_step_size():
    """A ball crossing the racket centre at 2 m/s sideways is inside the
    disc's cylinder for 65 ms, less than Drake's default 0.1 s maximum
    step, so no step need end while it is there (the witness
    max(gap, rho - R) alone then missed the hit). It must be batted: one
    impact at the crossing time (1e-6 s), COR 0.7, v_z reversed x 0.7."""
    impact = _oblique_pass(2.0, 0.0)
    assert impact.count == 1
    assert impact.time == pytest.approx(0.5011, abs=1e-6)
    assert impact.restitution == pytest.approx(0.7, abs=1e-6)
    np.testing.assert_allclose(impact[IMPACT_VELOCITY_AFTER],
                               [2.0, 0.0, 0.7 * 3.0], rtol=0, atol=1e-5)


def test_rim_graze_is_batted_with_the_scenario_step():
    """Even with the scenario's 2 ms maximum step, a ball whose surface
    reaches the face 0.2 mm inside the rim while moving outwards at 4 m/s
    leaves the disc's cylinder 0.05 ms later; it must be batted there,
    with about the rim COR."""
    racket = RacketParams()
    step = load_scenario().simulation.simulator.max_step_size
    impact = _oblique_pass(4.0, racket.radius - 0.0002, max_step=step)
    assert impact.count == 1
    assert impact.time == pytest.approx(0.5011, abs=1e-6)
    assert impact.restitution == pytest.approx(
        Racket(racket).restitution(racket.radius - 0.0002), abs=1e-6)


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
