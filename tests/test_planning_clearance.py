"""Passing's planning (planning/clearance.py, candidate_search.py,
batting_plan.py, juggling_bats.PassingBats): each vehicle's plans keep
clear of the other's, the drift-free sideways velocity of a bat, and the
next bat planned right after one, for the pass the other is to send
back. A scenario without passing plans as before (test_*planner*)."""

import dataclasses

import numpy as np
import pytest

from quadbat_drake.passing_diagram import (
    VEHICLES,
    make_passing_diagram,
    vehicle_scenarios,
)
from quadbat_drake.planning.batting_plan import (
    PlanningFailure,
    batting_terminals,
    plan_batting,
    plan_return,
    return_candidates,
    return_efforts,
)
from quadbat_drake.planning.candidate_search import sideways_velocity
from quadbat_drake.planning.batting_planner import (
    BATTING,
    BattingPlanner,
    PlannerState,
)
from quadbat_drake.planning.clearance import (
    Clearance,
    TrackedPlan,
    own_batting_point,
    towards_other,
)
from quadbat_drake.planning.effort import EffortLimits
from quadbat_drake.planning.juggling_bats import PassingBats
from quadbat_drake.planning.motion_primitives import (
    plan_primitive,
    primitive_ends,
)
from quadbat_drake.planning.reference import (
    Segment,
    assemble,
    hover_reference,
    segment_two_start_state,
)
from quadbat_drake.plants.ball_model import PlaneCrossing
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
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


def _hovering(position) -> Clearance:
    """B's clearance from a plan hovering at `position` (m)."""
    return Clearance.of(B, hover_reference(position, 0.0, B.quadrotor.mass))


def _start(scenario):
    return hover_reference(scenario.quadrotor.home_position, 0.0,
                           scenario.quadrotor.mass).state_at(0.1)


def test_a_plan_keeps_the_minimum_and_the_margin_from_the_other_s():
    """1 m and the 0.1 m margin, at the same instant of the other's plan
    (here, flying 1 m/s along x from the origin)."""
    moving = Clearance.of(B, assemble(
        [Segment(0.0, 10.0, np.array([[0.0, 0.0, 0.4], [1.0, 0.0, 0.0]]))],
        B.quadrotor.mass))
    assert moving.distance == pytest.approx(1.1)
    points = np.array([[1.05, 0.0, 0.4], [1.15, 0.0, 0.4],
                       [0.0, 1.2, 0.4]])
    assert moving.violated(points, 0.0).tolist() == [True, False, False]
    assert moving.violated(points[:2], [0.0, 9.0]).tolist() == [True,
                                                                 False]


def test_each_vehicle_faces_the_other_and_bats_beyond_its_home():
    np.testing.assert_allclose(towards_other(A), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(towards_other(B), [-1.0, 0.0, 0.0])
    np.testing.assert_allclose(own_batting_point(A), [-0.1, 0.0, 0.6])
    np.testing.assert_allclose(own_batting_point(B), [2.1, 0.0, 0.6])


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
    np.testing.assert_allclose(at_bat @ towards_other(B), 0.0, atol=1e-12)
    np.testing.assert_allclose(sideways @ terminal.body_z, 0.0, atol=1e-12)
    none = sideways_velocity(B, terminal, start, 0.1, taus, [0.0] * 3,
                             thrusts, np.zeros(3))
    np.testing.assert_array_equal(none, np.zeros((3, 3)))


# b with the geometric controller, whose bats are motion primitives
B_GEOMETRIC = believed(vehicle_scenarios(load_scenario(
    DEFAULT_SCENARIO_PATH.parent / "passing.yaml",
    overrides=["controller.kind=geometric"]))[1])
PLANS = [(B, plan_batting), (B_GEOMETRIC, plan_primitive)]


def _plan_b(clearance, scenario=B, plan=plan_batting, time=0.1):
    """b's bat of a's pass coming down at its batting point 1.5 s after
    0, back to a's, planned at `time` s by `plan` keeping `clearance`."""
    return plan(scenario, time=time, start=_start(scenario),
                crossing=PlaneCrossing(1.5, own_batting_point(scenario),
                                       np.array([1.7, 0.0, -5.4])),
                target=np.array([-0.1, 0.0, 0.6]),
                apex=scenario.juggling.apex_height, clearance=clearance)


@pytest.mark.parametrize("scenario, plan", PLANS)
def test_a_batting_point_near_the_other_s_plan_is_refused(scenario, plan):
    _plan_b(None, scenario, plan)  # flies alone
    with pytest.raises(PlanningFailure, match="passing.min_separation"):
        _plan_b(_hovering([1.2, 0.0, 0.6]), scenario, plan)


@pytest.mark.parametrize("scenario, plan", PLANS)
def test_a_segment_one_that_comes_near_the_other_s_plan_is_refused(
        scenario, plan):
    """The other hovering 1.0 m from b's home and 1.13 m from where it
    bats: every segment one (every primitive) starts within the
    clearance."""
    _plan_b(_hovering([3.3, 0.0, 0.4]), scenario, plan)  # behind b
    with pytest.raises(PlanningFailure, match="other vehicle's plan"):
        _plan_b(_hovering([1.0, 0.0, 0.4]), scenario, plan)


def test_a_segment_two_that_comes_near_the_other_s_plan_is_refused():
    """The other hovering 1.12 m from b's batting point, the way its
    racket moves at the bat: the batting point keeps the 1.1 m, but
    segment two, flown on past the bat (planner.extension), comes within
    it; 1.2 m away, the bat flies."""
    terminal, _, _ = _plan_b(None)
    ahead = terminal.racket_velocity / np.linalg.norm(
        terminal.racket_velocity)
    _plan_b(_hovering(terminal.position + 1.2 * ahead))
    with pytest.raises(PlanningFailure, match=(
            r"^segment two comes within 1.10 m of the other vehicle's "
            r"plan")):
        _plan_b(_hovering(terminal.position + 1.12 * ahead))


def test_a_primitive_bat_leaves_a_return_home_holding_its_altitude():
    """Planned 1 s ahead, the least-cost primitive leaves the bat
    accelerating at 3 m/s^2 up and 4.4 towards a, with no return home
    within planner.return_effort (0.97 of the range, over 0.9); the bat
    flown holds its altitude at the racket's tilt (a_z = 0) and leaves
    one."""
    g = B_GEOMETRIC
    terminal, reference, _ = _plan_b(None, g, plan_primitive, time=0.5)
    limits = EffortLimits.of(g.quadrotor, g.controller)
    bat = reference.state_at(terminal.time)[:3]
    assert bat[2, 2] == pytest.approx(0.0, abs=1e-9)
    assert return_efforts(g, bat[None], limits, np.zeros(3))[0] <= \
        g.planner.return_effort
    q = g.quadrotor
    least = primitive_ends(
        _start(g)[:4], terminal.position, terminal.racket_velocity,
        terminal.body_z, terminal.time - 0.5, np.zeros(3),
        (4 * limits.low / q.mass, 4 * limits.high / q.mass), 4)
    assert least[2, 2] > 2.0
    assert return_efforts(g, least[None, :3], limits, np.zeros(3))[0] > \
        g.planner.return_effort


def test_the_next_bat_is_planned_for_the_pass_the_other_sends_back():
    """a's bat of a ball coming from b aimed at b's batting point: the
    ball a expects back comes down through a's batting point, one flight
    to b and one back after the bat."""
    crossing = _crossing(-0.1, -1.6)
    (_, terminal), *_ = batting_terminals(
        A, crossing, np.array([*A.juggling.batting_point, 0.6]), A.ball,
        A.juggling.apex_height, A.racket)
    back = PassingBats(A).expected_return(terminal, A.ball)
    np.testing.assert_allclose(back.position, own_batting_point(A),
                               atol=1e-4)
    assert back.velocity[0] < 0 and back.velocity[2] < 0  # from b, falling
    assert 2.0 < back.time - terminal.time < 2.5


def test_the_two_planners_read_each_other_s_plans_half_a_tick_apart():
    a, b = vehicle_scenarios(PASSING)
    assert a.planner.tick_offset == 0.0
    assert b.planner.tick_offset == pytest.approx(0.5 / PASSING.link.rate)
    diagram = make_passing_diagram(PASSING)
    connections = {
        (sink.get_name(), sink.get_input_port(i).get_name()):
        (source.get_name(), source.get_output_port(j).get_name())
        for (sink, i), (source, j) in diagram.connection_map().items()}
    for one, other in (VEHICLES, VEHICLES[::-1]):
        assert connections[(f"{other}_ground_station", "other_trajectory")] \
            == (f"{one}_ground_station", "trajectory")
        assert connections[(f"{other}_ground_station", "other_state")] \
            == (f"{one}_ground_station", "estimated_state")


def test_a_planner_tick_offset_past_the_link_s_period_is_refused():
    with pytest.raises(ScenarioError, match="planner.tick_offset"):
        load_scenario(DEFAULT_SCENARIO_PATH,
                      overrides=["planner.tick_offset=0.02"])


def test_with_no_return_clear_the_one_keeping_farthest_flies():
    """b at its home moving towards a at 0.5 m/s, a hovering 1.05 m away
    (within the 1.1 m clearance): every return comes within it, the
    longer ones running on farther towards a (the 3.6 s one to 0.61 m of
    it); the shortest keeps 0.90 m and flies, not the last."""
    start = np.zeros((5, 3))
    start[0] = B.quadrotor.home_position
    start[1, 0] = -0.5
    clearance = _hovering([0.95, 0.0, 0.4])
    found = return_candidates(B, time=1.0, start=start, clearance=clearance)
    gaps = [gap for *_, gap in found]
    assert gaps == sorted(gaps, reverse=True)
    assert gaps[0] == pytest.approx(0.90, abs=0.01)
    assert gaps[-1] == pytest.approx(0.61, abs=0.01)
    flown = plan_return(B, time=1.0, start=start, clearance=clearance)
    assert _ends(flown) == pytest.approx(1.0 + B.planner.return_duration)


def _ends(reference) -> float:
    """s, where the last segment of `reference` ends."""
    last = reference.segments[-1]
    return last.start_time + last.duration


def test_a_tracked_plan_is_the_plan_shifted_by_an_error_growing_then_held():
    plan = hover_reference([1.0, 0.0, 0.5], 0.0, A.quadrotor.mass)
    tracked = TrackedPlan(plan, 2.0, np.array([0.1, 0.0, 0.0]),
                          np.array([0.0, 0.0, -1.0]), 0.4)
    np.testing.assert_allclose(
        tracked.positions_at([2.0, 2.2, 2.4, 3.0]),
        [[1.1, 0.0, 0.5], [1.1, 0.0, 0.3], [1.1, 0.0, 0.1], [1.1, 0.0, 0.1]])


def _guarded(b_plan_x: float, a_error, a_rate, scenario=B):
    """(PassingBats.evasion, the least gap (m) over the guard's horizon
    between b's plan and a's tracked plan) of b at 1 s on a plan hovering
    at x = `b_plan_x` (on it, at rest), a's plan hovering at x = 0.85, a
    `a_error` (m, along x) off it and moving at `a_rate` (m/s)."""
    planner = BattingPlanner(scenario)
    context = planner.CreateDefaultContext()
    mass = B.quadrotor.mass
    plan = hover_reference([b_plan_x, 0.0, 0.4], 0.0, mass)
    other = hover_reference([0.85, 0.0, 0.4], 0.0, mass)
    mine, theirs = np.zeros(12), np.zeros(12)
    mine[:3] = [b_plan_x, 0.0, 0.4]
    theirs[:3] = [0.85 + a_error, 0.0, 0.4]
    theirs[6] = a_rate
    planner.quadrotor_state_port.FixValue(context, mine)
    planner.other_state_port.FixValue(context, theirs)
    planner.other_trajectory_port.FixValue(context, other)
    bats = planner._bats
    times = np.linspace(1.0, 1.0 + B.passing.guard_horizon, 5)
    tracked = bats.tracked_other(planner, context, plan, 1.0)
    gap = None if tracked is None else Clearance(tracked, 0.0).gaps(
        plan.positions_at(times), times).min()
    return bats.evasion(planner, context, PlannerState(BATTING, plan),
                        1.0), gap


def test_the_guard_keeps_a_plan_when_both_vehicles_track_theirs():
    evasion, gap = _guarded(2.05, 0.0, 0.0)
    assert gap == pytest.approx(1.2)
    assert evasion is None


def test_the_guard_flies_the_return_that_takes_the_vehicle_away():
    """b on a plan hovering 0.15 m short of its home towards a; a 0.1 m
    off its plan towards b, coming at 0.5 m/s (0.9 m from b's plan in
    0.4 s): the return home takes b away from a, and flies."""
    evasion, gap = _guarded(1.85, 0.1, 0.5)
    assert gap == pytest.approx(0.7)
    assert evasion is not None
    assert evasion.positions_at([1.0 + B.planner.return_duration])[0, 0] \
        == pytest.approx(B.quadrotor.home_position[0], abs=1e-6)


def test_the_guard_keeps_a_plan_that_runs_away_from_the_other():
    """b on a plan hovering 0.05 m beyond its home, away from a, a coming
    off its plan as above: the guard trips, but the return home would
    take b towards a, so b keeps its plan."""
    evasion, gap = _guarded(2.05, 0.1, 0.5)
    assert gap == pytest.approx(0.9)
    assert evasion is None


def test_the_guard_off_tracks_nothing_and_keeps_every_plan():
    off = dataclasses.replace(
        B, passing=dataclasses.replace(B.passing, guard=False))
    assert _guarded(1.85, 0.1, 0.5, off) == (None, None)
