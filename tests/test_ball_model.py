"""Tests of the ball's model (plants/ball_model.py): the flight
prediction against an independent solve_ivp integration of a hand-written
Eq. 31 and, with drag 0, against the ballistic formulas."""

import numpy as np
import pytest
from helpers import GRAVITY_VECTOR, reference_event, reference_flight

from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.scenario import GRAVITY, BallParams

BATTING_HEIGHT = 0.6  # m, z of the batting plane (Section 5.3)


@pytest.mark.parametrize("drag_law", ["norm", "elementwise"])
def test_propagate_matches_independent_integration(drag_law):
    """propagate() of the scenario throw over 1.1837 s (not a multiple of
    the 10 ms RK4 step) agrees with solve_ivp to 1e-7 m and 1e-7 m/s
    (measured: about 1e-10 with the norm law, 2e-8 elementwise)."""
    ball = BallParams(drag_law=drag_law)
    p0, v0 = ball.initial_position, ball.initial_velocity
    p, v = propagate(p0, v0, 1.1837, ball)
    p_ref, v_ref = reference_flight(ball, p0, v0, 1.1837)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-7)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-7)


@pytest.mark.parametrize("drag_law", ["norm", "elementwise"])
def test_propagate_runs_backward_in_steps(drag_law):
    """A negative duration flies the ball backward in steps of at most
    STEP, like a positive one: back from where 1.1837 s of flight took
    it, it is at the throw again to 1e-7 m and 1e-7 m/s (one step of the
    whole 1.18 s, as a step count from the signed duration gave, is off
    by about 3 cm)."""
    ball = BallParams(drag_law=drag_law)
    p0, v0 = ball.initial_position, ball.initial_velocity
    p, v = propagate(*propagate(p0, v0, 1.1837, ball), -1.1837, ball)
    np.testing.assert_allclose(p, p0, rtol=0, atol=1e-7)
    np.testing.assert_allclose(v, v0, rtol=0, atol=1e-7)


def test_propagate_without_drag_is_the_parabola():
    """With drag 0, RK4 is exact for the parabola (round-off: 1e-12)."""
    ball = BallParams(drag_coefficient=0.0)
    p0, v0 = np.array(ball.initial_position), np.array(ball.initial_velocity)
    p, v = propagate(p0, v0, 0.77, ball)
    np.testing.assert_allclose(
        p, p0 + v0 * 0.77 + 0.5 * GRAVITY_VECTOR * 0.77**2, rtol=0,
        atol=1e-12)
    np.testing.assert_allclose(v, v0 + GRAVITY_VECTOR * 0.77, rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("drag_law", ["norm", "elementwise"])
def test_plane_crossing_matches_event_reference(drag_law):
    """The scenario throw descends through the batting plane z = 0.6 (after
    rising above it from z = 1.0): time, position and velocity of the
    crossing agree with a solve_ivp event on z - 0.6 (descending) to
    1e-7 s, 1e-7 m and 1e-7 m/s (measured: 1e-11 to 1e-10 with the norm
    law, up to 4e-9 elementwise)."""
    ball = BallParams(drag_law=drag_law)
    height = BATTING_HEIGHT
    p0, v0 = ball.initial_position, ball.initial_velocity
    crossing = predict_plane_crossing(p0, v0, height, ball)
    t_ref, x_ref = reference_event(ball, p0, v0, lambda x: x[2] - height)
    assert crossing is not None
    assert crossing.time == pytest.approx(t_ref, abs=1e-7)
    np.testing.assert_allclose(crossing.position, x_ref[:3], rtol=0,
                               atol=1e-7)
    np.testing.assert_allclose(crossing.velocity, x_ref[3:], rtol=0,
                               atol=1e-7)
    assert crossing.velocity[2] < 0


def test_plane_crossing_from_below_is_the_descent():
    """A ball thrown up from below the plane crosses it twice; the
    prediction is the descending crossing, at the later event time."""
    ball = BallParams()
    p0, v0 = [0.0, 0.0, 0.3], [0.5, 0.0, 4.0]
    crossing = predict_plane_crossing(p0, v0, 0.6, ball)
    t_ref, x_ref = reference_event(ball, p0, v0, lambda x: x[2] - 0.6)
    assert crossing.time == pytest.approx(t_ref, abs=1e-7)
    np.testing.assert_allclose(crossing.position, x_ref[:3], rtol=0,
                               atol=1e-7)
    assert crossing.time > 0.5  # not the rising crossing at about 0.08 s


@pytest.mark.parametrize("position, velocity, height", [
    ([0.0, 0.0, 0.3], [1.0, 0.0, -1.0], 0.6),  # below the plane, going down
    ([0.0, 0.0, 0.3], [1.0, 0.0, 2.0], 0.6),   # apex about 0.2 m below it
    ([-1.5, -1.5, 1.0], [1.5, 1.8, 5.5], 3.0),  # plane above the apex
])
def test_no_crossing_when_the_ball_never_descends_through(position,
                                                          velocity, height):
    """None when the ball never descends through the plane; the drag-free
    apex z0 + vz^2 / (2 g) bounds the drag flight, confirming each case."""
    ball = BallParams()
    assert position[2] + max(velocity[2], 0.0)**2 / (2 * GRAVITY) < height
    assert predict_plane_crossing(position, velocity, height, ball) is None


def test_no_crossing_beyond_the_horizon():
    """A crossing later than the horizon is not reported."""
    ball = BallParams()
    p0, v0 = ball.initial_position, ball.initial_velocity
    t_cross = predict_plane_crossing(p0, v0, 0.6, ball).time
    assert predict_plane_crossing(p0, v0, 0.6, ball,
                                  horizon=t_cross - 0.01) is None
