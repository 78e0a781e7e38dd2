"""The BattingPlanner system's switch to the return
(planning/batting_planner.py): a rising ball near the bat starts it, at
the link rate's ticks; a ball far away or early does not; once the
batting time has passed with no ball still coming the return starts, a
late ball coming down above the bat waits for it, and only the bat ends
batting before the batting time."""

import numpy as np
import pytest

from helpers import segment_two_start
from helpers.batting_planner import (
    PERIOD,
    PLANNER,
    PREDICTION,
    QUAD,
    SCENARIO,
    _advance,
    _estimate,
    _planner,
    _replace,
    _ticks_after,
)
from quadbat_drake.planning.batting_planner import (
    BATTING,
    RETURNING,
    PlannerState,
)
from quadbat_drake.signals import (
    BALL_POSITION,
    QUADROTOR_POSITION,
    BallState,
    QuadrotorState,
)


def _batting_context(plan, quadrotor_state, ball_state, scenario=SCENARIO,
                     estimate=None):
    """A planner whose context is already batting with `plan` (made at 0),
    its prediction still the one planned from."""
    terminal, reference, choice = plan
    planner, context = _planner(scenario, quadrotor_state, ball_state,
                                estimate=estimate, prediction=PREDICTION)
    context.SetAbstractState(0, PlannerState(
        BATTING, reference, terminal=terminal, plan_time=0.0,
        replan_time=0.0, choice=choice))
    return planner, context


def _at_bat(plan):
    """Quadrotor at the terminal state; ball just batted, rising beside
    it."""
    terminal = plan[0]
    q = np.concatenate([terminal.position, [terminal.phi, terminal.theta, 0],
                        terminal.racket_velocity, np.zeros(3)])
    ball = np.concatenate([terminal.ball_position + [0, 0, 0.02],
                           terminal.ball_velocity_after])
    assert np.linalg.norm(ball[BALL_POSITION] - q[QUADROTOR_POSITION]) \
        < PLANNER.bat_range
    assert BallState(ball).vz > 0
    return q, ball


def test_rising_ball_near_the_bat_starts_the_return(plan):
    """After t1 = T - tau a rising ball within planner.bat_range is the bat:
    the next tick (1.10 s) switches to the return, which starts from the
    batting reference's state then (position to snap, 1e-9; not the
    quadrotor's, which is elsewhere here) and ends at rest at home
    return_duration later."""
    q, ball = _at_bat(plan)
    planner, context = _batting_context(plan, q, ball)
    assert segment_two_start(plan[1]) < 1.10 < plan[0].time
    _advance(planner, context, 1.095, 1.105)
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(1.10, abs=1e-9)
    ref = state.reference
    np.testing.assert_allclose(ref.state_at(state.return_time),
                               plan[1].state_at(state.return_time), rtol=0,
                               atol=1e-9)
    assert np.linalg.norm(ref.state_at(state.return_time)[0]
                          - q[QUADROTOR_POSITION]) > 1e-3
    end = state.return_time + SCENARIO.planner.return_duration
    np.testing.assert_allclose(ref.derivatives(end)[0], QUAD.home_position,
                               atol=1e-9)
    np.testing.assert_allclose(ref.derivatives(end + 0.5)[1:], 0.0,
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
    """A rising ball farther than planner.bat_range, a rising ball near the
    quadrotor before t1 = T - tau, or a rising ball near it whose estimate
    is not valid, does not start the return."""
    q, ball = _at_bat(plan)
    far = ball.copy()
    far[BALL_POSITION] = (q[QUADROTOR_POSITION]
                          + [0.0, 0.0, 2 * PLANNER.bat_range])
    planner, context = _batting_context(plan, q, far)
    _advance(planner, context, 1.095, 1.145)
    assert planner.planner_state(context).phase == BATTING

    planner, context = _batting_context(
        plan, q, ball, estimate=_estimate(ball, valid=False))
    _advance(planner, context, 1.095, 1.145)
    assert planner.planner_state(context).phase == BATTING

    assert 1.145 < plan[0].time  # all before the batting time
    early = segment_two_start(plan[1]) - 0.1
    planner, context = _batting_context(plan, q, ball)
    _advance(planner, context, early - 0.05, early)
    assert planner.planner_state(context).phase == BATTING


def _assert_returning_from(planner, context, tick, plan):
    """The planner switched to the return at `tick`, from the state of the
    plan's batting reference then (position to snap, 1e-9), to home."""
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(tick, abs=1e-9)
    ref = state.reference
    np.testing.assert_allclose(ref.state_at(state.return_time),
                               plan[1].state_at(state.return_time), rtol=0,
                               atol=1e-9)
    end = state.return_time + SCENARIO.planner.return_duration
    np.testing.assert_allclose(ref.derivatives(end)[0], QUAD.home_position,
                               atol=1e-9)
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == -1.0


def _coming(q, offset):
    """A ball `offset` (m) from the quadrotor, falling at 2 m/s."""
    return np.concatenate([q[QUADROTOR_POSITION] + offset, [0.0, 0.0, -2.0]])


# Balls past T that do not hold the return back, and what they show.
_NOT_COMING = {
    # Missed: falling, already below the quadrotor (and far from it).
    "below": lambda q: (np.array([2.0, 2.0, 0.3, 0.0, 0.0, -3.0]), True),
    # Falling just below the quadrotor, within planner.bat_range.
    "just_below": lambda q: (_coming(q, [0.0, 0.0, -0.05]), True),
    # Lost: the estimate is invalid (its state, still coming, is ignored).
    "invalid": lambda q: (_coming(q, [0.5, 0.0, 0.4]), False),
    # Rising beyond planner.bat_range above it (not the bat, not coming
    # either).
    "rising_far": lambda q: (np.concatenate([q[QUADROTOR_POSITION]
                                             + [0.0, 0.0, 0.6],
                                             [0.0, 0.0, 1.0]]), True),
}


@pytest.mark.parametrize("ball", list(_NOT_COMING))
def test_past_the_batting_time_the_return_starts_unless_the_ball_is_coming(
        plan, ball):
    """No bat seen, and past T the ball is not (validly) seen coming down above
    the quadrotor: below it, lost, or rising far away. The planner keeps
    batting through the last tick before T and starts the return at the first
    tick after T (not after T + planner.extension), from the batting
    reference's state."""
    terminal = plan[0]
    q, _ = _at_bat(plan)
    state, valid = _NOT_COMING[ball](q)
    ball, z = BallState(state), QuadrotorState(q).z
    assert valid or ball.vz < 0 and ball.z > z
    assert not valid or not (ball.vz < 0 and ball.z > z)
    planner, context = _batting_context(
        plan, q, state, estimate=_estimate(state, valid=valid))
    tick = _ticks_after(terminal.time)
    _advance(planner, context, tick - 3.5 * PERIOD, tick - 0.5 * PERIOD)
    assert planner.planner_state(context).phase == BATTING
    _advance(planner, context, tick - 0.5 * PERIOD, tick + 0.5 * PERIOD)
    _assert_returning_from(planner, context, tick, plan)


@pytest.mark.parametrize("offset", [[0.5, 0.0, 0.4], [0.0, 0.0, 0.1]],
                         ids=["far", "within_bat_range"])
def test_a_late_ball_coming_down_above_delays_the_return(plan, offset):
    """A valid estimate of a ball still falling above the quadrotor (late: far,
    or already within planner.bat_range but not yet rising) keeps the planner
    batting past T, through the last tick before T + planner.extension; it
    returns at the first tick after T + planner.extension at the latest."""
    terminal = plan[0]
    q, _ = _at_bat(plan)
    planner, context = _batting_context(plan, q, _coming(q, offset))
    last = _ticks_after(terminal.time + PLANNER.extension)
    _advance(planner, context, terminal.time - 0.5 * PERIOD,
             last - 0.5 * PERIOD)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.return_time is None
    _advance(planner, context, last - 0.5 * PERIOD, last + 0.5 * PERIOD)
    _assert_returning_from(planner, context, last, plan)


@pytest.mark.parametrize("then", ["below", "batted", "invalid"])
def test_a_late_ball_returns_when_it_passes_is_batted_or_is_lost(plan, then):
    """A late ball coming down above the quadrotor holds the return past T
    until the tick at which it is seen below the quadrotor, is batted (rising
    within planner.bat_range), or its estimate turns invalid: the return starts
    at exactly that tick (here the third after T, before T +
    planner.extension)."""
    terminal = plan[0]
    q, batted = _at_bat(plan)
    coming = _coming(q, [0.0, 0.0, 0.2])
    planner, context = _batting_context(plan, q, coming)
    tick = _ticks_after(terminal.time) + 2 * PERIOD
    assert tick < terminal.time + PLANNER.extension
    _advance(planner, context, terminal.time - 0.5 * PERIOD,
             tick - 0.5 * PERIOD)
    assert planner.planner_state(context).phase == BATTING
    estimate = {
        "below": _estimate(_coming(q, [0.0, 0.0, -0.02])),
        "batted": _estimate(batted),
        "invalid": _estimate(coming, valid=False),
    }[then]
    planner.ball_estimate_port.FixValue(context, estimate)
    _advance(planner, context, tick - 0.5 * PERIOD, tick + 0.5 * PERIOD)
    _assert_returning_from(planner, context, tick, plan)


def test_before_the_batting_time_only_the_bat_starts_the_return(plan):
    """Before T, none of the past-T triggers counts: a ball below the
    quadrotor, an invalid estimate, a ball rising far away leave the
    planner batting through the last tick before T."""
    terminal = plan[0]
    q, _ = _at_bat(plan)
    tick = _ticks_after(terminal.time)
    for ball, make in _NOT_COMING.items():
        state, valid = make(q)
        planner, context = _batting_context(
            plan, q, state, estimate=_estimate(state, valid=valid))
        _advance(planner, context, segment_two_start(plan[1]) + 0.005,
                 tick - 0.5 * PERIOD)
        assert planner.planner_state(context).phase == BATTING, ball
