"""The ground station's planner (planning/batting_planner.py): plan_batting
on the shipped throw, its failures, check_feasible, and the BattingPlanner
system (ports, state, ticks at the link rate, the switch to the return,
hovering on an infeasible task, the feed-forward lead)."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from quadbat_drake.planning.ball_flight import propagate
from quadbat_drake.planning.batting_planner import (
    BAT_RANGE,
    BATTING,
    EXTENSION,
    HOVER,
    RETURNING,
    BattingPlanner,
    PlannerState,
    PlanningFailure,
    check_feasible,
    plan_batting,
)
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.scenario import GRAVITY, load_scenario
from quadbat_drake.simulation import resolve

SCENARIO = resolve(load_scenario())
QUAD = SCENARIO.quadrotor
HOVER_STATE = np.concatenate([QUAD.initial_position, np.zeros(9)])
THROW = np.concatenate([SCENARIO.ball.initial_position,
                        SCENARIO.ball.initial_velocity])
HOVER_THRUST = QUAD.mass * GRAVITY
TAU = SCENARIO.controller.segment_two_duration
PERIOD = 1.0 / SCENARIO.link.rate  # s


def _replace(scenario, **sections):
    """The scenario with fields of its sections replaced:
    _replace(s, batting=dict(target=...))."""
    return dataclasses.replace(scenario, **{
        name: dataclasses.replace(getattr(scenario, name), **fields)
        for name, fields in sections.items()})


@pytest.fixture(scope="module")
def plan():
    return plan_batting(SCENARIO, time=0.0, quadrotor_state=HOVER_STATE,
                        ball_state=THROW)


def _planner(scenario=SCENARIO, quadrotor_state=HOVER_STATE,
             ball_state=THROW):
    planner = BattingPlanner(scenario)
    context = planner.CreateDefaultContext()
    planner.quadrotor_state_port.FixValue(context, quadrotor_state)
    planner.ball_state_port.FixValue(context, ball_state)
    return planner, context


def _advance(planner, context, start, end):
    """Simulate the planner alone from `start` to `end` s."""
    context.SetTime(start)
    simulator = Simulator(planner, context)
    simulator.Initialize()
    simulator.AdvanceTo(end)


# --- plan_batting ------------------------------------------------------------

def test_plan_of_the_shipped_throw(plan):
    """The shipped throw is batted at the paper's point and time
    ((0.20, 0.52, 0.6), t_r = 1.18 s; the scenario's velocity is rounded
    to 0.1 mm/s, so 1 mm and 1 ms), and the post-batting velocity carries
    the ball to the target in the flight time (shooting converges to
    1e-7 m; 1e-6)."""
    terminal, reference = plan
    assert terminal.time == pytest.approx(1.18, abs=1e-3)
    np.testing.assert_allclose(terminal.ball_position, [0.20, 0.52, 0.6],
                               rtol=0, atol=1e-3)
    landed, _ = propagate(terminal.ball_position,
                          terminal.ball_velocity_after,
                          SCENARIO.batting.flight_time, SCENARIO.ball)
    np.testing.assert_allclose(landed, SCENARIO.batting.target, rtol=0,
                               atol=1e-6)
    # The ball arriving at the bat is the thrown ball, flown to T.
    p, v = propagate(THROW[:3], THROW[3:], terminal.time, SCENARIO.ball)
    np.testing.assert_allclose(p, terminal.ball_position, atol=1e-6)
    np.testing.assert_allclose(v, terminal.ball_velocity_before, atol=1e-5)
    # The reference gets the quadrotor there and is within its limits.
    np.testing.assert_allclose(reference.position.value(terminal.time)
                               .ravel(), terminal.position, atol=1e-9)
    check_feasible(reference, SCENARIO, 0.0, terminal.time + EXTENSION)
    ff = np.array([reference.feedforward(t)
                   for t in np.arange(0.0, terminal.time + EXTENSION, 0.01)])
    assert ff[:, 0].max() <= 4 * QUAD.max_rotor_thrust
    assert np.abs(ff[:, 1:]).max() <= SCENARIO.controller.max_tilt


def test_ball_below_the_plane_moving_down_fails():
    """A ball already under the batting plane and falling never crosses
    it downwards: no plan, and the message says so."""
    ball = np.array([0.0, 0.0, 0.3, 0.0, 0.0, -1.0])
    with pytest.raises(PlanningFailure, match="does not descend"):
        plan_batting(SCENARIO, time=0.0, quadrotor_state=HOVER_STATE,
                     ball_state=ball)


def test_late_plan_is_out_of_reach():
    """Planning at 1.0 s (ball state flown on to then) leaves less than
    the shortest segment one before t1 = T - tau."""
    p, v = propagate(THROW[:3], THROW[3:], 1.0, SCENARIO.ball)
    with pytest.raises(PlanningFailure, match="out of reach"):
        plan_batting(SCENARIO, time=1.0, quadrotor_state=HOVER_STATE,
                     ball_state=np.concatenate([p, v]))


def test_plan_from_a_later_time_keeps_absolute_times(plan):
    """Planning at 0.3 s from the ball state flown on to 0.3 s gives the
    same batting time (absolute, not relative to the plan): 1e-6 s."""
    p, v = propagate(THROW[:3], THROW[3:], 0.3, SCENARIO.ball)
    terminal, reference = plan_batting(
        SCENARIO, time=0.3, quadrotor_state=HOVER_STATE,
        ball_state=np.concatenate([p, v]))
    assert terminal.time == pytest.approx(plan[0].time, abs=1e-6)
    np.testing.assert_allclose(reference.position.value(0.3).ravel(),
                               QUAD.initial_position, atol=1e-12)


@pytest.mark.parametrize("sections", [
    dict(controller=dict(max_tilt=0.1)),  # the bat itself needs 0.22 rad
    dict(batting=dict(target=[10.0, 0.0, 0.6])),  # far: a steep dash
], ids=["small_max_tilt", "far_target"])
def test_too_much_tilt_fails(sections):
    """A task needing more tilt than controller.max_tilt is refused, with
    the limit named."""
    with pytest.raises(PlanningFailure, match="tilt.*max_tilt"):
        plan_batting(_replace(SCENARIO, **sections), time=0.0,
                     quadrotor_state=HOVER_STATE, ball_state=THROW)


def test_too_much_thrust_fails(plan):
    """The shipped plan peaks above 7 N; with 1.75 N per rotor (7.0 N in
    all, still above the 6.67 N hover) it is refused for thrust."""
    _, reference = plan
    peak = max(reference.feedforward(t)[0]
               for t in np.arange(0.0, plan[0].time, 0.01))
    assert HOVER_THRUST < 7.0 < peak
    scenario = _replace(SCENARIO, quadrotor=dict(max_rotor_thrust=1.75))
    with pytest.raises(PlanningFailure, match="thrust.*limit 7.00 N"):
        plan_batting(scenario, time=0.0, quadrotor_state=HOVER_STATE,
                     ball_state=THROW)


def test_check_feasible_hover_passes_and_heavy_hover_fails():
    """Hover thrust is within four rotors' limit; the same hover for a
    quadrotor too heavy for its rotors is not."""
    ref = hover_reference(QUAD.initial_position, 0.0, QUAD.mass)
    check_feasible(ref, SCENARIO, 0.0, 1.0)
    heavy = 4 * QUAD.max_rotor_thrust / GRAVITY * 1.01
    with pytest.raises(PlanningFailure, match="thrust"):
        check_feasible(hover_reference(QUAD.initial_position, 0.0, heavy),
                       SCENARIO, 0.0, 1.0)


# --- BattingPlanner: structure -----------------------------------------------

def test_ports_and_state():
    """Inputs quadrotor_state (12) and ball_state (6); outputs reference
    (8), feedforward (3), time_to_go (1); one abstract state and nothing
    else."""
    planner, context = _planner()
    assert [planner.get_input_port(i).get_name()
            for i in range(planner.num_input_ports())] == \
        ["quadrotor_state", "ball_state"]
    assert planner.GetInputPort("quadrotor_state").size() == 12
    assert planner.GetInputPort("ball_state").size() == 6
    assert [planner.get_output_port(i).get_name()
            for i in range(planner.num_output_ports())] == \
        ["reference", "feedforward", "time_to_go"]
    assert planner.GetOutputPort("reference").size() == 8
    assert planner.GetOutputPort("feedforward").size() == 3
    assert planner.GetOutputPort("time_to_go").size() == 1
    assert context.num_abstract_states() == 1
    assert context.num_discrete_state_groups() == 0
    assert context.num_continuous_states() == 0


def test_before_any_tick_it_hovers():
    """The default context hovers at the initial position at hover thrust,
    with no time to go."""
    planner, context = _planner()
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.failure is None
    context.SetTime(0.3)
    np.testing.assert_allclose(
        planner.GetOutputPort("reference").Eval(context),
        [0, 0, 0, 0, 0.4, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        planner.GetOutputPort("feedforward").Eval(context),
        [HOVER_THRUST, 0, 0], atol=1e-12)
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == -1.0


def test_first_tick_commits_the_plan(plan):
    """A short run from t = 0 (ticks at 0, 0.02, 0.04): the tick at 0 plans
    and commits; the reference and time to go then follow the plan."""
    planner, context = _planner()
    _advance(planner, context, 0.0, 0.05)
    state = planner.planner_state(context)
    assert state.phase == BATTING
    assert state.plan_time == 0.0
    assert state.failure is None and state.return_time is None
    assert state.terminal.time == pytest.approx(plan[0].time, abs=1e-12)
    t = context.get_time()
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == \
        pytest.approx(state.terminal.time - t, abs=1e-12)
    np.testing.assert_allclose(
        planner.GetOutputPort("reference").Eval(context),
        plan[1].output_vector(t), atol=1e-12)


def test_feedforward_is_taken_lead_ahead():
    """feedforward = reference.feedforward(t + feedforward_lead), the lead
    resolved to 1/attitude_kp (0.05 s) by default; the lead matters here
    (segment one's thrust changes by more than 1 mN over it)."""
    lead = SCENARIO.controller.feedforward_lead
    assert lead == pytest.approx(1.0 / SCENARIO.controller.attitude_kp)
    assert lead == pytest.approx(0.05)
    planner, context = _planner()
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    got = planner.GetOutputPort("feedforward").Eval(context)
    np.testing.assert_allclose(got, reference.feedforward(t + lead),
                               rtol=0, atol=1e-12)
    assert np.abs(got - reference.feedforward(t)).max() > 1e-3


def test_feedforward_without_lead():
    """With the paper preset (no lead) the feed-forward is the current
    value of the reference."""
    scenario = resolve(_replace(load_scenario(),
                                controller=dict(preset="paper")))
    assert scenario.controller.feedforward_lead == 0.0
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    np.testing.assert_allclose(
        planner.GetOutputPort("feedforward").Eval(context),
        reference.feedforward(t), rtol=0, atol=1e-12)


def test_infeasible_task_keeps_hovering():
    """An infeasible task (max_tilt 0.1 rad): after several ticks the
    planner still hovers at the initial position, records the reason once
    and does not retry."""
    scenario = _replace(SCENARIO, controller=dict(max_tilt=0.1))
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, 0.1)
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert state.failure is not None and "tilt" in state.failure
    assert state.terminal is None and state.plan_time is None
    np.testing.assert_allclose(
        planner.GetOutputPort("reference").Eval(context),
        [0, 0, 0, 0, 0.4, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        planner.GetOutputPort("feedforward").Eval(context),
        [HOVER_THRUST, 0, 0], atol=1e-12)
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == -1.0


# --- BattingPlanner: the return ----------------------------------------------

def _batting_context(plan, quadrotor_state, ball_state, scenario=SCENARIO):
    """A planner whose context is already batting with `plan`."""
    terminal, reference = plan
    planner, context = _planner(scenario, quadrotor_state, ball_state)
    context.SetAbstractState(0, PlannerState(
        BATTING, reference, terminal=terminal, plan_time=0.0))
    return planner, context


def _at_bat(plan):
    """Quadrotor at the terminal state; ball just batted, rising beside
    it."""
    terminal, _ = plan
    q = np.concatenate([terminal.position, [terminal.phi, terminal.theta, 0],
                        terminal.racket_velocity, np.zeros(3)])
    ball = np.concatenate([terminal.ball_position + [0, 0, 0.02],
                           terminal.ball_velocity_after])
    assert np.linalg.norm(ball[:3] - q[:3]) < BAT_RANGE
    assert ball[5] > 0
    return q, ball


def test_rising_ball_near_the_bat_starts_the_return(plan):
    """After t1 = T - tau a rising ball within BAT_RANGE is the bat: the
    next tick (1.10 s) switches to the return, which starts at the
    quadrotor's state and ends at rest at home return_duration later."""
    q, ball = _at_bat(plan)
    planner, context = _batting_context(plan, q, ball)
    assert plan[0].time - TAU < 1.10 < plan[0].time
    _advance(planner, context, 1.095, 1.105)
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(1.10, abs=1e-9)
    ref = state.reference
    np.testing.assert_allclose(ref.position.value(state.return_time).ravel(),
                               q[:3], atol=1e-12)
    np.testing.assert_allclose(ref.velocity.value(state.return_time).ravel(),
                               q[6:9], atol=1e-12)
    end = state.return_time + SCENARIO.controller.return_duration
    np.testing.assert_allclose(ref.position.value(end).ravel(),
                               QUAD.home_position, atol=1e-9)
    np.testing.assert_allclose(ref.velocity.value(end + 0.5).ravel(), 0.0,
                               atol=1e-12)
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == -1.0
    np.testing.assert_allclose(
        planner.GetOutputPort("reference").Eval(context),
        ref.output_vector(context.get_time()), atol=1e-12)


@pytest.mark.parametrize("rate, expected", [(50.0, 1.10), (25.0, 1.12)])
def test_ticks_come_at_the_link_rate(plan, rate, expected):
    """The update is periodic at the link rate, phase 0: from 1.081 s the
    return starts on the next multiple of the link period."""
    q, ball = _at_bat(plan)
    scenario = _replace(SCENARIO, link=dict(rate=rate))
    planner, context = _batting_context(plan, q, ball, scenario)
    _advance(planner, context, 1.081, expected - 0.002)
    assert planner.planner_state(context).phase == BATTING
    _advance(planner, context, expected - 0.002, expected + 0.002)
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(expected, abs=1e-9)


def test_rising_ball_far_away_or_early_is_no_bat(plan):
    """A rising ball farther than BAT_RANGE, or a rising ball near the
    quadrotor before t1 = T - tau, does not start the return."""
    q, ball = _at_bat(plan)
    far = ball.copy()
    far[:3] = q[:3] + [0.0, 0.0, 2 * BAT_RANGE]
    planner, context = _batting_context(plan, q, far)
    _advance(planner, context, 1.095, 1.145)
    assert planner.planner_state(context).phase == BATTING

    early = plan[0].time - TAU - 0.1
    planner, context = _batting_context(plan, q, ball)
    _advance(planner, context, early - 0.05, early)
    assert planner.planner_state(context).phase == BATTING


def test_missed_ball_returns_after_the_extension(plan):
    """With no bat (the ball still far and falling), the planner keeps
    batting until T + EXTENSION and returns at the first tick after it."""
    terminal, _ = plan
    q, _ = _at_bat(plan)
    falling = np.array([2.0, 2.0, 0.3, 0.0, 0.0, -3.0])
    planner, context = _batting_context(plan, q, falling)
    last = terminal.time + EXTENSION
    _advance(planner, context, terminal.time, last - 0.001)
    assert planner.planner_state(context).phase == BATTING
    _advance(planner, context, last - 0.001, last + PERIOD + 0.001)
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert last < state.return_time <= last + PERIOD
