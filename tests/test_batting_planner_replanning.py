"""The BattingPlanner system's replanning (planning/batting_planner.py):
replanning from the reference's state when the prediction moves, the gate
on a harder replan, no replan for small changes or after the cutoff, at
most one replan a link period, how often the prediction is looked at, and
a failing replan keeping the old plan."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from helpers import segment_two_start
from helpers.batting_planner import (
    CROSSING,
    HOVER_START,
    HOVER_STATE,
    PERIOD,
    PLANNER,
    PREDICTION,
    PREVIEW,
    SCENARIO,
    THROW,
    _advance,
    _estimate,
    _outputs,
    _planner,
    _replace,
    _ticks_after,
)
from quadbat_drake.planning.batting_plan import plan_batting
from quadbat_drake.planning.batting_planner import (
    BATTING,
    RETURNING,
    BattingPlanner,
    PlannerState,
    crossing_from_prediction,
)
from quadbat_drake.scenario import load_scenario
from quadbat_drake.signals import PREDICTION_POSITION, Prediction, size


def _moved(prediction, offset=(0.0, 0.0, 0.0), delay=0.0):
    """`prediction` with the batting point moved by `offset` (m) and the
    batting time by `delay` (s)."""
    moved = np.array(prediction, dtype=float)
    moved[PREDICTION_POSITION] += offset
    Prediction(moved).time += delay
    return moved


MOVE_TIME = 0.105  # s, the prediction changes then (just after a check)
# s, the next check: planner.replan_period after the last one
REPLAN_TICK = 0.2


def _replan_after_move(prediction, preview=PREVIEW, scenario=SCENARIO):
    """A planner that planned at 0 from PREDICTION (and looked at it again,
    unchanged, at planner.replan_period) and sees `prediction` from MOVE_TIME
    on; returns it after the tick at REPLAN_TICK, the next check, with its
    state from before the move. The ticks between MOVE_TIME and REPLAN_TICK do
    not look at the prediction: the state stays the same object."""
    planner, context = _planner(scenario, preview=preview)
    _advance(planner, context, 0.0, MOVE_TIME)
    before = planner.planner_state(context)
    assert before.phase == BATTING and before.plan_time == 0.0
    assert before.replan_time == 0.0 and before.replans == 0
    assert before.check_time == pytest.approx(
        REPLAN_TICK - PLANNER.replan_period, abs=1e-9)
    assert MOVE_TIME > before.check_time
    planner.prediction_port.FixValue(context, prediction)
    _advance(planner, context, MOVE_TIME, REPLAN_TICK - 0.005)
    assert planner.planner_state(context) is before
    _advance(planner, context, REPLAN_TICK - 0.005, REPLAN_TICK + 0.005)
    return planner, context, before


def _assert_checked_only(state, before, t):
    """`state` is `before` after a look at the prediction at the tick at
    `t` s that made no new plan: every field but check_time and compute
    is the very same object as before's (plan, terminal state, replans,
    replan_time, failure, ...), check_time advanced to t, and compute
    has before's wall times and, if the look tried a plan, its own."""
    assert state is not before
    for field in dataclasses.fields(PlannerState):
        if field.name not in ("check_time", "compute"):
            assert getattr(state, field.name) is getattr(before, field.name), \
                field.name
    assert state.compute[:len(before.compute)] == before.compute
    assert len(state.compute) - len(before.compute) in (0, 1)
    assert state == dataclasses.replace(before, check_time=state.check_time,
                                        compute=state.compute)
    assert state.check_time == pytest.approx(t, abs=1e-9)
    assert before.check_time is None or state.check_time > before.check_time


# Components each below planner.replan_distance, the distance above it.
DIAGONAL = 1.2 * PLANNER.replan_distance * np.array([0.6, 0.8, 0.0])


@pytest.mark.parametrize("offset, delay", [
    (DIAGONAL, 0.0),
    (np.zeros(3), 1.5 * PLANNER.replan_time),
    (np.array([0.0, 0.0, 0.05]), -0.01),
], ids=["point_moved", "time_moved", "both_moved"])
def test_moved_prediction_replans_continuously(offset, delay, attempts):
    """A batting point moved by more than planner.replan_distance (in distance;
    each component less) or a batting time moved by more than
    planner.replan_time between two looks at the prediction makes a new plan at
    the next look (planner.replan_period after the last one, not the next
    tick), for the moved crossing, starting at t + preview from the old
    reference's state there (position to snap, 1e-9: the reference stays
    smooth, and so does its feed-forward, attitude, rates and angular
    accelerations), and reaching the new terminal state. The outputs follow the
    new plan."""
    assert np.all(np.abs(DIAGONAL) < PLANNER.replan_distance)
    assert np.linalg.norm(DIAGONAL) > PLANNER.replan_distance
    moved = _moved(PREDICTION, offset, delay)
    planner, context, before = _replan_after_move(moved)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.failure is None
    assert state.replans == 1
    assert state.plan_time == 0.0
    assert state.replan_time == pytest.approx(REPLAN_TICK, abs=1e-9)
    assert state.check_time == state.replan_time
    start = REPLAN_TICK + PREVIEW
    assert [time for time, _ in attempts] == pytest.approx([0.0, start],
                                                           abs=1e-9)
    assert attempts[1][1] is None
    terminal, new, old = state.terminal, state.reference, before.reference
    crossing = crossing_from_prediction(moved)
    assert terminal.time == crossing.time
    np.testing.assert_array_equal(terminal.ball_position, crossing.position)
    np.testing.assert_array_equal(terminal.ball_velocity_before,
                                  crossing.velocity)
    assert new.segments[0].start_time == pytest.approx(start, abs=1e-12)
    np.testing.assert_allclose(new.state_at(start), old.state_at(start),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(new.feedforward(start),
                               old.feedforward(start), rtol=0, atol=1e-9)
    at_bat = new.derivatives(terminal.time)
    np.testing.assert_allclose(at_bat[0], terminal.position, rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(at_bat[1], terminal.racket_velocity, rtol=0,
                               atol=1e-9)
    # It is the plan made from there, and it differs from the old one.
    expected_terminal, expected, choice = plan_batting(
        SCENARIO, time=start, crossing=crossing, start=old.state_at(start))
    assert expected_terminal.time == terminal.time
    assert state.choice == choice
    for t in (start, 0.5, terminal.time):
        np.testing.assert_allclose(new.output_vector(t),
                                   expected.output_vector(t), rtol=0,
                                   atol=1e-12)
    assert np.abs(new.output_vector(0.6)
                  - old.output_vector(0.6)).max() > 1e-4
    t = context.get_time()
    out = _outputs(planner, context, t)
    np.testing.assert_array_equal(out["reference"],
                                  new.output_vector(t + PREVIEW))
    assert out["time_to_go"][0] == pytest.approx(
        terminal.time - t - PREVIEW, abs=1e-12)


@pytest.mark.parametrize("forced", [False, True])
def test_a_replan_harder_than_the_gate_is_dropped(forced, attempts):
    """A moved prediction whose replan would be above planner.replan_effort
    and the current plan's effort is tried and dropped: the plan flown
    stays (only check_time moves on), unless the batting point moved more
    than planner.forced_replan_distance, which replans whatever the
    effort. (The shipped throw's replan is above an effort of 0.01.)"""
    moved = _moved(PREDICTION, DIAGONAL)
    distance = float(np.linalg.norm(DIAGONAL))
    scenario = _replace(SCENARIO, planner=dict(
        replan_effort=0.01,
        forced_replan_distance=0.5 * distance if forced else 2 * distance))
    planner, context, before = _replan_after_move(moved, scenario=scenario)
    state = planner.planner_state(context)
    assert before.choice.effort > 0.01
    assert len(attempts) == 2 and attempts[1][1] is None
    if forced:
        assert state.replans == 1
        assert state.terminal.time == crossing_from_prediction(moved).time
    else:
        _assert_checked_only(state, before, REPLAN_TICK)
        assert state.replans == 0


def test_a_replan_no_harder_than_the_plan_is_taken(attempts):
    """A replan within the current plan's effort passes the gate however
    low planner.replan_effort is: the gate only refuses plans that ask
    for more than the one flown."""
    moved = _moved(PREDICTION, DIAGONAL)
    planner, context, before = _replan_after_move(
        moved, scenario=_replace(SCENARIO, planner=dict(
            replan_effort=0.01, forced_replan_distance=1.0)))
    state = planner.planner_state(context)
    if state.replans == 1:
        assert state.choice.effort <= before.choice.effort
    else:
        assert attempts[1][1] is None
        replanned = plan_batting(
            SCENARIO, time=REPLAN_TICK + PREVIEW,
            crossing=crossing_from_prediction(moved),
            start=before.reference.state_at(REPLAN_TICK + PREVIEW))
        assert replanned[2].effort > before.choice.effort


@pytest.mark.parametrize("offset, delay", [
    (0.8 * PLANNER.replan_distance * np.array([0.6, 0.8, 0.0]), 0.0),
    (np.zeros(3), 0.8 * PLANNER.replan_time),
    (0.8 * PLANNER.replan_distance * np.array([0.0, 0.0, -1.0]),
     -0.8 * PLANNER.replan_time),
], ids=["point", "time", "both"])
def test_small_prediction_changes_do_not_replan(offset, delay, attempts):
    """A prediction within planner.replan_distance and planner.replan_time of
    the plan's crossing keeps the plan (no attempt at all), however often it is
    looked at: each look (every planner.replan_period) only moves check_time
    on, and the ticks in between leave the state as it is."""
    planner, context, before = _replan_after_move(
        _moved(PREDICTION, offset, delay))
    state = planner.planner_state(context)
    _assert_checked_only(state, before, REPLAN_TICK)
    for check in (REPLAN_TICK + PLANNER.replan_period,
                  REPLAN_TICK + 2 * PLANNER.replan_period):
        t = context.get_time()
        _advance(planner, context, t, check - 0.005)
        assert planner.planner_state(context) is state
        _advance(planner, context, check - 0.005, check + 0.005)
        checked = planner.planner_state(context)
        _assert_checked_only(checked, state, check)
        state = checked
    _assert_checked_only(state, before, 0.4)
    assert state.replans == 0 and state.replan_time == 0.0
    assert attempts == [(0.0, None)]


def _cutoff_context(prediction, preview):
    """A planner batting with the plan made at 0 from PREDICTION (the
    replan clock at 0, long due), that sees `prediction`; its replans
    are not gated by their effort (planner.replan_effort 1)."""
    planner, context = _planner(
        _replace(SCENARIO, planner=dict(replan_effort=1.0)),
        prediction=prediction, preview=preview)
    terminal, reference, choice = plan_batting(
        SCENARIO, time=0.0, start=HOVER_START, crossing=CROSSING)
    state = PlannerState(BATTING, reference, terminal=terminal,
                         plan_time=0.0, replan_time=0.0, choice=choice)
    context.SetAbstractState(0, state)
    return planner, context, state


@pytest.mark.parametrize("preview", [0.0, PREVIEW])
def test_no_replan_after_the_cutoff(preview, attempts):
    """A new plan would start at t + preview; once that is later than
    t1 - planner.replan_cutoff (planner.replan_cutoff s before segment two) the
    planner no longer replans, however far the prediction moved and
    however long it has been since the last plan: no attempt from the
    first such tick to T. The last tick before the cutoff still replans."""
    moved = _moved(PREDICTION, 4 * DIAGONAL)
    planner, context, state = _cutoff_context(moved, preview)
    t1 = segment_two_start(state.reference)
    assert t1 == pytest.approx(
        state.terminal.time - state.choice.segment_two_duration, abs=1e-12)
    cutoff = t1 - PLANNER.replan_cutoff
    last = np.floor((cutoff - preview) / PERIOD) * PERIOD  # last tick before
    assert last + preview <= cutoff < last + PERIOD + preview
    _advance(planner, context, last - 0.5 * PERIOD, last + 0.5 * PERIOD)
    assert attempts == [(pytest.approx(last + preview, abs=1e-9), None)]
    replanned = planner.planner_state(context)
    assert replanned.replans == 1
    assert replanned.replan_time == pytest.approx(last, abs=1e-9)

    attempts.clear()
    planner, context, state = _cutoff_context(moved, preview)
    _advance(planner, context, last + 0.5 * PERIOD,
             state.terminal.time - 0.005)
    assert attempts == []
    after = planner.planner_state(context)
    assert after is state and after.replans == 0


@pytest.mark.parametrize("overrides", [(), ("planner.replan_period=0.06",)],
                         ids=["shipped", "replan_period_0.06"])
def test_replans_at_most_every_period(overrides, attempts):
    """A prediction that drifts at every tick (by 4 mm, over
    planner.replan_distance within two ticks) is replanned for exactly every
    planner.replan_period (the shipped 0.1 s, or 0.06 s set in the YAML), at
    the ticks planner.replan_period after the last look at it (here the last
    plan), never in between; each new plan continues the last one to the snap
    (1e-9)."""
    scenario = load_scenario(overrides=overrides)
    period = scenario.planner.replan_period
    assert period == (0.06 if overrides else 0.1)
    ticks_per_period = int(round(period / PERIOD))
    planner, context = _planner(scenario, preview=PREVIEW)
    _advance(planner, context, 0.0, 0.5 * PERIOD)
    step = np.array([0.004, 0.0, 0.0])
    history = [planner.planner_state(context)]
    for k in range(1, 4 * ticks_per_period + 1):
        planner.prediction_port.FixValue(context,
                                         _moved(PREDICTION, k * step))
        _advance(planner, context, (k - 0.5) * PERIOD, (k + 0.5) * PERIOD)
        state = planner.planner_state(context)
        if state is not history[-1]:
            history.append(state)
    assert 4 * period + PREVIEW < (
        segment_two_start(history[0].reference) - PLANNER.replan_cutoff)
    times = [s.replan_time for s in history]
    assert times == pytest.approx([j * period for j in range(5)], abs=1e-9)
    assert [s.check_time for s in history] == times
    assert [s.replans for s in history] == [0, 1, 2, 3, 4]
    assert [time for time, _ in attempts] == pytest.approx(
        [0.0] + [j * period + PREVIEW for j in range(1, 5)],
        abs=1e-9)
    for previous, state in zip(history, history[1:]):
        start = state.replan_time + PREVIEW
        np.testing.assert_allclose(state.reference.state_at(start),
                                   previous.reference.state_at(start),
                                   rtol=0, atol=1e-9)
        ticks = int(round(state.replan_time / PERIOD))
        np.testing.assert_allclose(state.terminal.ball_position,
                                   PREDICTION[PREDICTION_POSITION]
                                   + ticks * step, rtol=0, atol=1e-12)


class _CountingPrediction(LeafSystem):
    """A `prediction` source, `prediction(t)` at time t, that records the
    time of every evaluation of its output (with caching disabled, every
    Eval of the port it feeds)."""

    def __init__(self, prediction):
        super().__init__()
        self._prediction = prediction
        self.times = []
        self.DeclareVectorOutputPort("prediction", size(Prediction),
                                     self._calc,
                                     prerequisites_of_calc={
                                         self.time_ticket()})

    def _calc(self, context, output):
        self.times.append(context.get_time())
        output.SetFromVector(self._prediction(context.get_time()))


def test_prediction_is_evaluated_at_most_once_per_period():
    """While batting, the prediction port (in the batting diagram, the
    tracker's propagation to the batting plane) is evaluated at most once per
    planner.replan_period: at the first plan (0), then at each look, every
    planner.replan_period from the last one, until the cutoff, and never after
    (through the return), whether or not the look replans. Here the prediction
    drifts at every tick, by 3 mm per planner.replan_period, so every other
    look replans (6 mm > planner.replan_distance) and the others do not; each
    look sets check_time to its tick. Counted at the source of the port, with
    the diagram's caching disabled. The fixed planner keeps segment two's
    length across these replans, so the cutoff stays put (the optimal one may
    choose another, moving the cutoff with it), and its replans are not
    gated by their effort (planner.replan_effort 1)."""
    scenario = _replace(SCENARIO,
                        planner=dict(kind="fixed", replan_effort=1.0))
    ticks_per_period = int(round(PLANNER.replan_period / PERIOD))
    step = np.array([0.6e-3, 0.0, 0.0])  # m per tick
    assert ticks_per_period * np.linalg.norm(step) < PLANNER.replan_distance
    assert (2 * ticks_per_period * np.linalg.norm(step)
            > PLANNER.replan_distance)
    source = _CountingPrediction(
        lambda t: _moved(PREDICTION, round(t / PERIOD) * step))
    builder = DiagramBuilder()
    planner = builder.AddSystem(BattingPlanner(scenario, preview=PREVIEW))
    builder.AddSystem(source)
    builder.Connect(source.get_output_port(), planner.prediction_port)
    for port, value in ((planner.quadrotor_state_port, HOVER_STATE),
                        (planner.ball_estimate_port, _estimate(THROW))):
        builder.Connect(builder.AddSystem(ConstantVectorSource(value))
                        .get_output_port(), port)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    root.DisableCaching()
    context = planner.GetMyContextFromRoot(root)
    simulator.Initialize()
    end = _ticks_after(crossing_from_prediction(PREDICTION).time) + PERIOD
    states = []  # the planner state after each tick
    for k in range(int(round(end / PERIOD)) + 1):
        simulator.AdvanceTo((k + 0.5) * PERIOD)
        states.append(planner.planner_state(context))
    ticks = [k * PERIOD for k in range(len(states))]
    assert states[-1].phase == RETURNING  # it ran through the return
    batting = [s for s in states if s.phase == BATTING]
    t1 = {segment_two_start(s.reference) for s in batting}
    assert len(t1) == 1  # the replans kept segment two's start
    cutoff = t1.pop() - PLANNER.replan_cutoff
    looks = [j * PLANNER.replan_period
             for j in range(int(cutoff / PLANNER.replan_period) + 2)
             if j * PLANNER.replan_period + PREVIEW <= cutoff]
    assert len(looks) >= 4
    assert source.times == pytest.approx(looks, abs=1e-9)
    assert np.diff(source.times).min() >= PLANNER.replan_period - 1e-9
    # Far fewer evaluations than batting ticks (one a tick before).
    assert len(batting) > (ticks_per_period - 1) * len(source.times)
    # Each evaluation was a look recorded at its tick, and only those
    # ticks changed the state before the return.
    changed = [t for t, s, previous in zip(ticks[1:], states[1:], states)
               if s is not previous and s.phase == BATTING]
    assert changed == pytest.approx(looks[1:], abs=1e-9)
    assert sorted({s.check_time for s in batting}) == pytest.approx(
        looks, abs=1e-9)
    # Every other look replanned; the others only moved check_time on.
    assert sorted({s.replan_time for s in batting}) == pytest.approx(
        looks[::2], abs=1e-9)
    assert states[-1].replans == len(looks[::2]) - 1 >= 1
    assert states[-1].check_time == pytest.approx(looks[-1], abs=1e-9)


@pytest.mark.parametrize("prediction, message", [
    # The ball would cross the plane half planner.min_segment_one after the new
    # plan's start: out of reach whatever the segments.
    (_moved(PREDICTION, delay=REPLAN_TICK + PREVIEW
            + 0.5 * PLANNER.min_segment_one - Prediction(PREDICTION).time),
     "out of reach"),
    # A 10 m dash: beyond the thrust band or the tilt limit.
    (_moved(PREDICTION, [10.0, 0.0, 0.0]), "the reference needs"),
    (np.zeros(size(Prediction)), None),
], ids=["out_of_reach", "too_far", "invalid_prediction"])
def test_failing_replan_keeps_the_old_plan(prediction, message, attempts):
    """A moved prediction whose new plan fails (out of reach, beyond the
    limits), or a prediction gone invalid, leaves the planner state as it
    was but for the time of the look (check_time): the old plan, no replan
    counted, replan_time unchanged, no failure recorded; the outputs follow
    the old plan. A feasible move afterwards is replanned at the next look,
    planner.replan_period later (not at the next tick)."""
    planner, context, before = _replan_after_move(prediction)
    if message is None:
        assert attempts == [(0.0, None)]
    else:
        assert [time for time, _ in attempts] == pytest.approx(
            [0.0, REPLAN_TICK + PREVIEW], abs=1e-9)
        assert message in attempts[1][1]
    state = planner.planner_state(context)
    _assert_checked_only(state, before, REPLAN_TICK)
    assert state.replans == 0 and state.failure is None
    assert state.replan_time == 0.0
    t = context.get_time()
    out = _outputs(planner, context, t)
    np.testing.assert_array_equal(out["reference"],
                                  before.reference.output_vector(t + PREVIEW))
    assert out["time_to_go"][0] == pytest.approx(
        before.terminal.time - t - PREVIEW, abs=1e-12)
    checked = state
    planner.prediction_port.FixValue(context, _moved(PREDICTION, DIAGONAL))
    check = REPLAN_TICK + PLANNER.replan_period
    _advance(planner, context, t, check - 0.005)
    assert planner.planner_state(context) is checked
    _advance(planner, context, check - 0.005, check + 0.005)
    state = planner.planner_state(context)
    assert state.replans == 1 and state.failure is None
    assert state.replan_time == pytest.approx(check, abs=1e-9)
    assert state.check_time == state.replan_time
    np.testing.assert_allclose(state.terminal.ball_position,
                               PREDICTION[PREDICTION_POSITION] + DIAGONAL,
                               rtol=0, atol=1e-12)
    assert [time for time, _ in attempts][-1] == pytest.approx(
        check + PREVIEW, abs=1e-9)
    assert attempts[-1][1] is None
    assert len(attempts) == (2 if message is None else 3)
