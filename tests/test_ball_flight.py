"""Tests of the shooting (planning/ball_flight.py) against an independent
solve_ivp integration of a hand-written Eq. 31 and, with drag 0, against
the ballistic formulas."""

import numpy as np
import pytest
from helpers import GRAVITY_VECTOR, reference_event, reference_flight

from quadbat_drake.planning.ball_flight import (
    apex_height,
    post_batting_velocity,
    velocity_to_reach,
)
from quadbat_drake.scenario import GRAVITY, BallParams

BATTING_POINT = np.array([0.2, 0.52, 0.6])  # m, the paper's (Section 5.3)
TARGET = np.array([0.0, 0.0, 0.6])  # m, on the batting plane


GOALS = [([0.2, 0.52, 0.6], [0.0, 0.0, 0.6], 0.8),
         ([-1.5, -1.5, 1.0], [0.2, 0.52, 0.6], 1.18),
         ([0.0, 0.0, 0.6], [1.0, 0.0, 1.2], 0.5)]


@pytest.mark.parametrize("start, goal, flight_time", GOALS)
def test_velocity_to_reach_with_drag(start, goal, flight_time):
    """With drag, the ball launched with velocity_to_reach is at the goal
    after flight_time by an independent solve_ivp (1e-6 m; the shooting
    stops at 1e-7 m, its RK4 steps of SHOOTING_STEP add up to 3e-7)."""
    ball = BallParams()
    v = velocity_to_reach(start, goal, flight_time, ball)
    p, _ = reference_flight(ball, np.array(start), v, flight_time)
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
    _, x_apex = reference_event(ball, BATTING_POINT, v, lambda x: x[5])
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
    _, x_apex = reference_event(ball, BATTING_POINT, v, lambda x: x[5])
    assert x_apex[2] - BATTING_POINT[2] == pytest.approx(apex, abs=1e-3)
    # Batting point and target share z = 0.6: the first descending zero.
    _, x_land = reference_event(ball, BATTING_POINT, v,
                                 lambda x: x[2] - TARGET[2])
    np.testing.assert_allclose(x_land[:3], TARGET, rtol=0, atol=1e-3)


def test_post_batting_velocity_with_apex_to_a_higher_target():
    """A target 0.15 m above the batting point and an apex 0.25 m above
    it: the ball's apex is there within 1 mm, and it comes down through
    the target's plane at the target (the search starts from the
    drag-free path, which reaches the target descending; a search that
    assumed the apex to grow with the flight time from 0.05 s refused
    this one)."""
    ball = BallParams()
    target = BATTING_POINT + np.array([-0.1, 0.1, 0.15])
    v = post_batting_velocity(BATTING_POINT, target, ball, flight_time=0.8,
                              apex=0.25)
    _, x_apex = reference_event(ball, BATTING_POINT, v, lambda x: x[5])
    assert x_apex[2] - BATTING_POINT[2] == pytest.approx(0.25, abs=1e-3)
    # The first descending crossing of the target's plane.
    _, x_land = reference_event(ball, BATTING_POINT, v,
                                lambda x: x[2] - target[2])
    np.testing.assert_allclose(x_land[:3], target, rtol=0, atol=1e-3)
