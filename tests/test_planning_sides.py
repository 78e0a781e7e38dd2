"""Passing's planning (planning/sides.py, candidate_search.py,
batting_plan.py): each vehicle's side of the pass, the drift-free
sideways velocity of a bat, and the plans that leave a vehicle's side
refused. A scenario without passing plans as before (test_*planner*)."""

import numpy as np
import pytest

from quadbat_drake.passing_diagram import vehicle_scenarios
from quadbat_drake.planning.batting_plan import (
    PlanningFailure,
    batting_terminals,
    plan_batting,
)
from quadbat_drake.planning.candidate_search import sideways_velocity
from quadbat_drake.planning.reference import (
    hover_reference,
    segment_two_start_state,
)
from quadbat_drake.planning.sides import beyond_side, side_limit
from quadbat_drake.plants.ball_model import PlaneCrossing
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    believed,
    load_scenario,
)

PASSING = load_scenario(DEFAULT_SCENARIO_PATH.parent / "passing.yaml")
A, B = (believed(v) for v in vehicle_scenarios(PASSING))


def _crossing(x: float, vx: float) -> PlaneCrossing:
    """The ball coming down through the batting plane at (x, 0) at 1 s,
    at vx m/s along x."""
    return PlaneCrossing(1.0, np.array([x, 0.0, PASSING.batting.height]),
                         np.array([vx, 0.0, -4.5]))


def test_each_vehicle_has_half_the_room_the_minimum_leaves():
    """(2 - 1) / 2 = 0.5 m towards the other, each, less the tracking
    margin; none alone."""
    towards, farthest = side_limit(A)
    np.testing.assert_allclose(towards, [1.0, 0.0, 0.0])
    assert farthest == pytest.approx(0.5)
    np.testing.assert_allclose(side_limit(B)[0], [-1.0, 0.0, 0.0])
    assert side_limit(load_scenario(DEFAULT_SCENARIO_PATH)) is None
    narrower = believed(vehicle_scenarios(load_scenario(
        DEFAULT_SCENARIO_PATH.parent / "passing.yaml",
        overrides=["passing.tracking_margin=0.1"]))[0])
    assert side_limit(narrower)[1] == pytest.approx(0.4)
    points = [[0.4, 3.0, 0.4], [0.6, 0.0, 0.4], [-5.0, 0.0, 0.4]]
    assert beyond_side(A, points).tolist() == [False, True, False]
    assert beyond_side(B, points).tolist() == [True, True, True]


def test_the_drift_free_bat_meets_the_ball_without_moving_towards_the_other():
    """A NaN cruise factor's sideways velocity leaves the racket, at the
    bat, no horizontal velocity towards the other vehicle, for every
    segment-two duration and thrust; a cruise factor's is
    cruise_velocity's."""
    crossing = _crossing(2.0, 2.2)
    (_, terminal), *_ = batting_terminals(
        B, crossing, np.array([0.0, 0.0, 0.6]), B.ball,
        B.juggling.apex_height, B.racket)
    taus = np.array([0.1, 0.3, 0.5])
    thrusts = np.array([np.nan, 8.0, 9.0])
    start = np.array(B.quadrotor.home_position)
    sideways = sideways_velocity(B, terminal, start, 0.1, taus,
                                 [np.nan] * 3, thrusts, np.zeros(3))
    _, v1, accel, _, _ = segment_two_start_state(
        terminal, taus, mass=B.quadrotor.mass, variant=B.planner.reference,
        thrust=thrusts, sideways=sideways)
    at_bat = v1 + accel * taus[:, None]
    np.testing.assert_allclose(at_bat @ side_limit(B)[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(sideways @ terminal.body_z, 0.0, atol=1e-12)
    none = sideways_velocity(B, terminal, start, 0.1, taus, [0.0] * 3,
                             thrusts, np.zeros(3))
    np.testing.assert_array_equal(none, np.zeros((3, 3)))


def test_a_batting_point_past_the_side_is_refused():
    """b may bat 0.5 m towards a at most: a crossing 0.8 m towards it is
    refused, naming the key."""
    start = hover_reference(B.quadrotor.home_position, 0.0,
                            B.quadrotor.mass).state_at(0.1)
    with pytest.raises(PlanningFailure, match="passing.min_separation"):
        plan_batting(B, time=0.1, start=start, crossing=_crossing(1.2, 2.2),
                     target=np.array([0.0, 0.0, 0.6]),
                     apex=B.juggling.apex_height)
