"""Tests of the ball flight prediction (planning/ball_flight.py) against
an independent solve_ivp integration of a hand-written Eq. 31 and, with
drag 0, against the ballistic formulas."""

import numpy as np
import pytest
from helpers import GRAVITY_VECTOR, eq31
from scipy.integrate import solve_ivp

from quadbat_drake.planning.ball_flight import (
    apex_height,
    post_batting_velocity,
    predict_plane_crossing,
    propagate,
    velocity_to_reach,
)
from quadbat_drake.scenario import GRAVITY, BallParams

REFERENCE = dict(method="DOP853", rtol=1e-12, atol=1e-13)
BATTING_HEIGHT = 0.6  # m, z of the batting plane (Section 5.3)
BATTING_POINT = np.array([0.2, 0.52, 0.6])  # m, the paper's (Section 5.3)
TARGET = np.array([0.0, 0.0, 0.6])  # m, on the batting plane


def _reference_flight(ball, position, velocity, duration):
    x0 = np.concatenate([position, velocity])
    x = solve_ivp(eq31(ball), (0.0, duration), x0, **REFERENCE).y[:, -1]
    return x[:3], x[3:]


def _reference_event(ball, position, velocity, event, horizon=5.0):
    """First zero of event(x) with event decreasing: (t, state), or None."""
    def fn(_, x):
        return event(x)
    fn.direction = -1
    fn.terminal = True
    x0 = np.concatenate([position, velocity])
    sol = solve_ivp(eq31(ball), (0.0, horizon), x0, events=fn, **REFERENCE)
    if sol.t_events[0].size == 0:
        return None
    return sol.t_events[0][0], sol.y_events[0][0]


@pytest.mark.parametrize("drag_law", ["norm", "elementwise"])
def test_propagate_matches_independent_integration(drag_law):
    """propagate() of the scenario throw over 1.1837 s (not a multiple of
    the 2 ms RK4 step) agrees with solve_ivp to 1e-7 m and 1e-7 m/s
    (measured: about 1e-10)."""
    ball = BallParams(drag_law=drag_law)
    p0, v0 = ball.initial_position, ball.initial_velocity
    p, v = propagate(p0, v0, 1.1837, ball)
    p_ref, v_ref = _reference_flight(ball, p0, v0, 1.1837)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-7)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-7)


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
    1e-7 s, 1e-7 m and 1e-7 m/s (measured: about 1e-11)."""
    ball = BallParams(drag_law=drag_law)
    height = BATTING_HEIGHT
    p0, v0 = ball.initial_position, ball.initial_velocity
    crossing = predict_plane_crossing(p0, v0, height, ball)
    t_ref, x_ref = _reference_event(ball, p0, v0, lambda x: x[2] - height)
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
    t_ref, x_ref = _reference_event(ball, p0, v0, lambda x: x[2] - 0.6)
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


GOALS = [([0.2, 0.52, 0.6], [0.0, 0.0, 0.6], 0.8),
         ([-1.5, -1.5, 1.0], [0.2, 0.52, 0.6], 1.18),
         ([0.0, 0.0, 0.6], [1.0, 0.0, 1.2], 0.5)]


@pytest.mark.parametrize("start, goal, flight_time", GOALS)
def test_velocity_to_reach_with_drag(start, goal, flight_time):
    """With drag, the ball launched with velocity_to_reach is at the goal
    after flight_time by an independent solve_ivp (1e-6 m; the shooting
    stops at 1e-7 m, RK4 adds about 1e-10)."""
    ball = BallParams()
    v = velocity_to_reach(start, goal, flight_time, ball)
    p, _ = _reference_flight(ball, np.array(start), v, flight_time)
    np.testing.assert_allclose(p, goal, rtol=0, atol=1e-6)
    drag_free = (np.subtract(goal, start) / flight_time
                 - 0.5 * GRAVITY_VECTOR * flight_time)
    assert np.linalg.norm(v - drag_free) > 1e-3  # drag matters here


@pytest.mark.parametrize("start, goal, flight_time", GOALS)
def test_velocity_to_reach_without_drag_is_ballistic(start, goal,
                                                     flight_time):
    """With drag 0 the answer is (goal - start) / T + g T / 2 z, to
    1e-12 m/s, and it reaches the goal (1e-9 m)."""
    ball = BallParams(drag_coefficient=0.0)
    v = velocity_to_reach(start, goal, flight_time, ball)
    expected = (np.subtract(goal, start) / flight_time
                - 0.5 * GRAVITY_VECTOR * flight_time)
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-12)
    p = np.array(start) + v * flight_time \
        + 0.5 * GRAVITY_VECTOR * flight_time**2
    np.testing.assert_allclose(p, goal, rtol=0, atol=1e-9)


def test_apex_height_without_drag_is_ballistic():
    """With drag 0, v_z is linear in time, so the apex interpolation is
    exact: z0 + vz^2 / (2 g) to 1e-12 m; a ball not rising stays at z0."""
    ball = BallParams(drag_coefficient=0.0)
    assert apex_height(BATTING_POINT, [0.3, -0.2, 2.5], ball) == \
        pytest.approx(BATTING_POINT[2] + 2.5**2 / (2 * GRAVITY), abs=1e-12)
    assert apex_height(BATTING_POINT, [0.3, -0.2, -1.0], ball) == \
        BATTING_POINT[2]


def test_apex_height_with_drag_matches_event_reference():
    """With drag, apex_height agrees with the z of a solve_ivp event on
    v_z = 0 to 1e-7 m (the interpolation error is about 1e-9 m)."""
    ball = BallParams()
    v = [0.3, -0.2, 2.5]
    _, x_apex = _reference_event(ball, BATTING_POINT, v, lambda x: x[5])
    assert apex_height(BATTING_POINT, v, ball) == pytest.approx(x_apex[2],
                                                                 abs=1e-7)


def test_post_batting_velocity_with_flight_time():
    """Without an apex, post_batting_velocity is velocity_to_reach over
    the given flight time."""
    ball = BallParams()
    np.testing.assert_array_equal(
        post_batting_velocity(BATTING_POINT, TARGET, ball, flight_time=0.8),
        velocity_to_reach(BATTING_POINT, TARGET, 0.8, ball))


@pytest.mark.parametrize("ball, apex", [
    (BallParams(), 0.3),
    (BallParams(), 1.0),
    (BallParams(drag_law="elementwise"), 0.3),
    (BallParams(drag_coefficient=0.5), 0.3),  # failed to converge once
], ids=["paper-0.3", "paper-1.0", "elementwise", "cd-0.5"])
def test_post_batting_velocity_with_apex(ball, apex):
    """With an apex given, the batted ball's apex (solve_ivp event on
    v_z = 0) is that height above the batting point within 1 mm, and its
    descent through the target's plane is at the target within 1 mm."""
    v = post_batting_velocity(BATTING_POINT, TARGET, ball, flight_time=0.8,
                              apex=apex)
    _, x_apex = _reference_event(ball, BATTING_POINT, v, lambda x: x[5])
    assert x_apex[2] - BATTING_POINT[2] == pytest.approx(apex, abs=1e-3)
    # Batting point and target share z = 0.6: the first descending zero.
    _, x_land = _reference_event(ball, BATTING_POINT, v,
                                 lambda x: x[2] - TARGET[2])
    np.testing.assert_allclose(x_land[:3], TARGET, rtol=0, atol=1e-3)
