"""Tests of BallPlant's witness-function racket impact
(plants/ball_plant.py): centred impacts on a still, moving, tilted or
rolling racket, repeated bounces, the impact time's accuracy, off-centre
impacts with the local restitution, a world set in the context, and the
balls that pass the rim or the face without a bat or are batted at it.

Hand-checkable states use drag_coefficient = 0 so that the flight is an
exact parabola, which the error-controlled RK3 integrator reproduces to
round-off; then every tolerance below only has to cover the witness
isolation window (0.01 * accuracy * 1 s in Drake's Simulator). The ball
is thrown at t = 0 (release_time 0, see _ball)."""

import dataclasses

import numpy as np
import pytest
from helpers import GRAVITY_VECTOR
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from scipy.optimize import brentq

from helpers.ball_plant import (
    ACCURACY,
    HOVER,
    _Rig,
    _ball,
    _no_drag,
    _parabola,
    _quadrotor_state,
    _run,
    _still,
)
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.racket import Racket
from quadbat_drake.scenario import GRAVITY, RacketParams, load_scenario
from quadbat_drake.signals import (
    IMPACT_POINT,
    IMPACT_VELOCITY_AFTER,
    IMPACT_VELOCITY_BEFORE,
    Impact,
)


DROP = 0.05  # m, fall of the ball's surface onto the racket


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


def _drop(rig, radial=0.0, t_after=0.01, accuracy=ACCURACY):
    """Drops the ball from rest, `radial` m off the axis along x, with its
    surface DROP m above the level racket face of a quadrotor at HOVER at
    t = 0. Returns the start, the analytic time t* at which the surface
    reaches a still face (drag 0), and the state and record at
    t* + t_after."""
    top = HOVER[2] + rig.plant.rackets[0].params.offset
    start = [radial, 0.0, top + rig.plant.ball.radius + DROP]
    t_hit = np.sqrt(2.0 * DROP / GRAVITY)
    p, v, impact = _run(rig, start, [0.0, 0.0, 0.0], t_hit + t_after,
                        accuracy)
    return start, t_hit, p, v, impact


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
