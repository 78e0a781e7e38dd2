"""The ground station's planner (planning/batting_planner.py): plan_batting
on the shipped throw, its failures, check_feasible, and the BattingPlanner
system (ports, state, ticks at the link rate, planning from the ball
tracker's estimate and prediction, the preview, replanning and how often
the prediction is looked at, the switch to the return (the bat, the
batting time passed with no ball still coming, the extension), hovering on
an infeasible task, the feed-forward lead)."""

import dataclasses
import re

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from quadbat_drake.estimators.ball_tracker import (
    ESTIMATE_SIZE,
    ESTIMATE_STATE,
    ESTIMATE_VALID,
    PREDICTION_POSITION,
    PREDICTION_SIZE,
    PREDICTION_TIME,
    PREDICTION_VALID,
    crossing_prediction,
)
from quadbat_drake.planning import batting_planner
from quadbat_drake.planning.ball_flight import (
    predict_plane_crossing,
    propagate,
)
from quadbat_drake.planning.batting_planner import (
    BAT_RANGE,
    BATTING,
    EXTENSION,
    HOVER,
    MIN_SEGMENT_ONE,
    REPLAN_CUTOFF,
    REPLAN_DISTANCE,
    REPLAN_PERIOD,
    REPLAN_TIME,
    RETURNING,
    BattingPlanner,
    PlannerState,
    PlanningFailure,
    check_feasible,
    crossing_from_prediction,
    plan_batting,
    segment_two_start,
)
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.scenario import GRAVITY, load_scenario
from quadbat_drake.simulation import resolve, smith_delay

SCENARIO = resolve(load_scenario())
QUAD = SCENARIO.quadrotor
HOVER_STATE = np.concatenate([QUAD.initial_position, np.zeros(9)])
HOVER_START = (np.array(QUAD.initial_position), np.zeros(3), np.zeros(3))
THROW = np.concatenate([SCENARIO.ball.initial_position,
                        SCENARIO.ball.initial_velocity])
HOVER_THRUST = QUAD.mass * GRAVITY
HOVER_OUTPUT = [0, 0, 0, 0, 0.4, 0, 0, 0]
TAU = SCENARIO.controller.segment_two_duration
PERIOD = 1.0 / SCENARIO.link.rate  # s
PREVIEW = smith_delay(SCENARIO)  # s, what the batting diagram uses


def _replace(scenario, **sections):
    """The scenario with fields of its sections replaced:
    _replace(s, batting=dict(target=...))."""
    return dataclasses.replace(scenario, **{
        name: dataclasses.replace(getattr(scenario, name), **fields)
        for name, fields in sections.items()})


def _estimate(ball_state, valid=True):
    """A `ball_estimate` vector (BallTracker layout, no uncertainty)."""
    estimate = np.zeros(ESTIMATE_SIZE)
    estimate[ESTIMATE_VALID] = 1.0 if valid else 0.0
    estimate[ESTIMATE_STATE] = ball_state
    return estimate


def _prediction(ball_state, time=0.0, scenario=SCENARIO):
    """The `prediction` vector of a ball in state `ball_state` at `time` s,
    as PerfectBallTracker makes it."""
    return crossing_prediction(np.asarray(ball_state, dtype=float),
                               np.zeros((6, 6)), time, scenario)


def _crossing(ball_state, time=0.0):
    return crossing_from_prediction(_prediction(ball_state, time))


def _moved(prediction, offset=(0.0, 0.0, 0.0), delay=0.0):
    """`prediction` with the batting point moved by `offset` (m) and the
    batting time by `delay` (s)."""
    moved = np.array(prediction, dtype=float)
    moved[PREDICTION_POSITION] += offset
    moved[PREDICTION_TIME] += delay
    return moved


PREDICTION = _prediction(THROW)  # the shipped throw, seen at t = 0


@pytest.fixture(scope="module")
def plan():
    return plan_batting(SCENARIO, time=0.0, start=HOVER_START,
                        crossing=_crossing(THROW))


@pytest.fixture
def attempts(monkeypatch):
    """Every plan_batting call the planner system makes, as (time, the
    PlanningFailure message or None)."""
    calls = []

    def recording(scenario, **kwargs):
        try:
            result = plan_batting(scenario, **kwargs)
        except PlanningFailure as failure:
            calls.append((kwargs["time"], str(failure)))
            raise
        calls.append((kwargs["time"], None))
        return result
    monkeypatch.setattr(batting_planner, "plan_batting", recording)
    return calls


def _planner(scenario=SCENARIO, quadrotor_state=HOVER_STATE,
             ball_state=THROW, *, estimate=None, prediction=None,
             preview=0.0):
    """A standalone planner with fixed inputs: by default the ball
    estimate is `ball_state` (valid) and the prediction that of
    `ball_state` seen at t = 0."""
    planner = BattingPlanner(scenario, preview=preview)
    context = planner.CreateDefaultContext()
    planner.quadrotor_state_port.FixValue(context, quadrotor_state)
    planner.ball_estimate_port.FixValue(
        context, _estimate(ball_state) if estimate is None else estimate)
    planner.prediction_port.FixValue(
        context, _prediction(ball_state, 0.0, scenario)
        if prediction is None else prediction)
    return planner, context


def _advance(planner, context, start, end):
    """Simulate the planner alone from `start` to `end` s."""
    context.SetTime(start)
    simulator = Simulator(planner, context)
    simulator.Initialize()
    simulator.AdvanceTo(end)


def _outputs(planner, context, t):
    """All four outputs at time `t` (the state is left as it is)."""
    context.SetTime(t)
    return {name: planner.GetOutputPort(name).Eval(context).copy()
            for name in ("reference", "feedforward", "time_to_go",
                         "desired_state")}


def _assert_hover_outputs(out):
    """The outputs of a planner hovering at the initial position."""
    np.testing.assert_allclose(out["reference"], HOVER_OUTPUT, atol=1e-12)
    np.testing.assert_allclose(out["desired_state"], HOVER_OUTPUT,
                               atol=1e-12)
    np.testing.assert_allclose(out["feedforward"], [HOVER_THRUST, 0, 0],
                               atol=1e-12)
    assert out["time_to_go"][0] == -1.0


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
    # The reference starts at the hovering quadrotor, gets it there and
    # is within its limits.
    for k, wanted in enumerate(HOVER_START):
        np.testing.assert_allclose(reference.position.EvalDerivative(0.0, k)
                                   .ravel(), wanted, rtol=0, atol=1e-12)
    np.testing.assert_allclose(reference.position.value(terminal.time)
                               .ravel(), terminal.position, atol=1e-9)
    check_feasible(reference, SCENARIO, 0.0, terminal.time + EXTENSION)
    ff = np.array([reference.feedforward(t)
                   for t in np.arange(0.0, terminal.time + EXTENSION, 0.01)])
    assert ff[:, 0].max() <= 4 * QUAD.max_rotor_thrust
    assert np.abs(ff[:, 1:]).max() <= SCENARIO.controller.max_tilt


def test_crossing_from_prediction_round_trips():
    """crossing_from_prediction reads the PREDICTION_* layout back into
    the PlaneCrossing of predict_plane_crossing, its time made absolute
    (here the throw seen at 0.3 s): exactly. An invalid prediction gives
    None."""
    p, v = propagate(THROW[:3], THROW[3:], 0.3, SCENARIO.ball)
    crossing = _crossing(np.concatenate([p, v]), 0.3)
    direct = predict_plane_crossing(p, v, SCENARIO.batting.height,
                                    SCENARIO.ball)
    assert crossing.time == 0.3 + direct.time
    np.testing.assert_array_equal(crossing.position, direct.position)
    np.testing.assert_array_equal(crossing.velocity, direct.velocity)
    assert crossing_from_prediction(np.zeros(PREDICTION_SIZE)) is None


def test_ball_below_the_plane_moving_down_fails():
    """A ball already under the batting plane and falling never crosses
    it downwards: its prediction is invalid, and the planner (with the
    ball estimate valid) makes no plan, and the message says so."""
    ball = np.array([0.0, 0.0, 0.3, 0.0, 0.0, -1.0])
    assert predict_plane_crossing(ball[:3], ball[3:],
                                  SCENARIO.batting.height,
                                  SCENARIO.ball) is None
    prediction = _prediction(ball)
    assert prediction[PREDICTION_VALID] == 0.0
    assert crossing_from_prediction(prediction) is None
    planner, context = _planner(ball_state=ball)
    _advance(planner, context, 0.0, 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert state.terminal is None and state.plan_time is None
    assert state.failure is not None
    assert re.search("does not descend", state.failure)


def test_late_plan_is_out_of_reach():
    """Planning at 1.0 s (ball state flown on to then) leaves less than
    the shortest segment one before t1 = T - tau."""
    p, v = propagate(THROW[:3], THROW[3:], 1.0, SCENARIO.ball)
    with pytest.raises(PlanningFailure, match="out of reach"):
        plan_batting(SCENARIO, time=1.0, start=HOVER_START,
                     crossing=_crossing(np.concatenate([p, v]), 1.0))


def test_plan_from_a_later_time_keeps_absolute_times(plan):
    """Planning at 0.3 s from the ball state flown on to 0.3 s gives the
    same batting time (absolute, not relative to the plan): 1e-6 s. The
    same through predict_plane_crossing with its time shifted by 0.3 s."""
    p, v = propagate(THROW[:3], THROW[3:], 0.3, SCENARIO.ball)
    terminal, reference = plan_batting(
        SCENARIO, time=0.3, start=HOVER_START,
        crossing=_crossing(np.concatenate([p, v]), 0.3))
    assert terminal.time == pytest.approx(plan[0].time, abs=1e-6)
    np.testing.assert_allclose(reference.position.value(0.3).ravel(),
                               QUAD.initial_position, atol=1e-12)
    direct = predict_plane_crossing(p, v, SCENARIO.batting.height,
                                    SCENARIO.ball)
    shifted, _ = plan_batting(
        SCENARIO, time=0.3, start=HOVER_START,
        crossing=dataclasses.replace(direct, time=direct.time + 0.3))
    assert shifted.time == pytest.approx(plan[0].time, abs=1e-6)


def test_plan_starts_from_the_given_state(plan):
    """`start` is (position, velocity, acceleration) at `time`: a plan
    from a moving, accelerating state starts there (1e-9) and still ends
    at the same terminal state at T (1e-9)."""
    start = (np.array([0.05, 0.1, 0.45]), np.array([0.3, 0.4, 0.1]),
             np.array([0.5, 0.8, -0.2]))
    terminal, reference = plan_batting(SCENARIO, time=0.2, start=start,
                                       crossing=_crossing(THROW))
    assert reference.position.start_time() == pytest.approx(0.2, abs=1e-12)
    for k, wanted in enumerate(start):
        np.testing.assert_allclose(reference.position.EvalDerivative(0.2, k)
                                   .ravel(), wanted, rtol=0, atol=1e-9)
    assert terminal.time == plan[0].time
    np.testing.assert_allclose(reference.position.value(terminal.time)
                               .ravel(), plan[0].position, atol=1e-9)
    np.testing.assert_allclose(reference.velocity.value(terminal.time)
                               .ravel(), plan[0].racket_velocity, atol=1e-9)


@pytest.mark.parametrize("sections", [
    dict(controller=dict(max_tilt=0.1)),  # the bat itself needs 0.22 rad
    dict(batting=dict(target=[10.0, 0.0, 0.6])),  # far: a steep dash
], ids=["small_max_tilt", "far_target"])
def test_too_much_tilt_fails(sections):
    """A task needing more tilt than controller.max_tilt is refused, with
    the limit named."""
    with pytest.raises(PlanningFailure, match="tilt.*max_tilt"):
        plan_batting(_replace(SCENARIO, **sections), time=0.0,
                     start=HOVER_START, crossing=_crossing(THROW))


def test_too_much_thrust_fails(plan):
    """The shipped plan peaks above 7 N; with 1.75 N per rotor (7.0 N in
    all, still above the 6.67 N hover) it is refused for thrust."""
    _, reference = plan
    peak = max(reference.feedforward(t)[0]
               for t in np.arange(0.0, plan[0].time, 0.01))
    assert HOVER_THRUST < 7.0 < peak
    scenario = _replace(SCENARIO, quadrotor=dict(max_rotor_thrust=1.75))
    with pytest.raises(PlanningFailure, match="thrust.*limit 7.00 N"):
        plan_batting(scenario, time=0.0, start=HOVER_START,
                     crossing=_crossing(THROW))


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
    """Inputs quadrotor_state (12), ball_estimate (13) and prediction (10);
    outputs reference (8), feedforward (3), time_to_go (1) and
    desired_state (8); one abstract state and nothing else."""
    planner, context = _planner()
    assert [planner.get_input_port(i).get_name()
            for i in range(planner.num_input_ports())] == \
        ["quadrotor_state", "ball_estimate", "prediction"]
    assert planner.GetInputPort("quadrotor_state").size() == 12
    assert planner.GetInputPort("ball_estimate").size() == ESTIMATE_SIZE == 13
    assert planner.GetInputPort("prediction").size() == PREDICTION_SIZE == 10
    assert [planner.get_output_port(i).get_name()
            for i in range(planner.num_output_ports())] == \
        ["reference", "feedforward", "time_to_go", "desired_state"]
    assert planner.GetOutputPort("reference").size() == 8
    assert planner.GetOutputPort("feedforward").size() == 3
    assert planner.GetOutputPort("time_to_go").size() == 1
    assert planner.GetOutputPort("desired_state").size() == 8
    assert context.num_abstract_states() == 1
    assert context.num_discrete_state_groups() == 0
    assert context.num_continuous_states() == 0


@pytest.mark.parametrize("preview", [0.0, PREVIEW])
def test_before_any_tick_it_hovers(preview):
    """The default context hovers at the initial position at hover thrust,
    with no time to go, with or without a preview."""
    planner, context = _planner(preview=preview)
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.failure is None
    assert state.replans == 0 and state.replan_time is None
    out = _outputs(planner, context, 0.3)
    _assert_hover_outputs(out)


def test_first_tick_commits_the_plan(plan, attempts):
    """A short run from t = 0 (ticks at 0, 0.02, 0.04): the tick at 0 plans
    (once) and commits; the reference and time to go then follow the
    plan, and an unchanged prediction makes no replan."""
    planner, context = _planner()
    _advance(planner, context, 0.0, 0.05)
    state = planner.planner_state(context)
    assert state.phase == BATTING
    assert state.plan_time == 0.0 and state.replan_time == 0.0
    assert state.replans == 0
    assert state.failure is None and state.return_time is None
    assert attempts == [(0.0, None)]
    assert state.terminal.time == pytest.approx(plan[0].time, abs=1e-12)
    t = context.get_time()
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == \
        pytest.approx(state.terminal.time - t, abs=1e-12)
    np.testing.assert_allclose(
        planner.GetOutputPort("reference").Eval(context),
        plan[1].output_vector(t), atol=1e-12)
    np.testing.assert_allclose(
        planner.GetOutputPort("desired_state").Eval(context),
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


def test_infeasible_task_keeps_hovering(attempts):
    """An infeasible task (max_tilt 0.1 rad): after several ticks the
    planner still hovers at the initial position and records the reason;
    it tried once at the first tick, and tries again only REPLAN_PERIOD
    later (ticks at 0.02 s in between make no attempt)."""
    scenario = _replace(SCENARIO, controller=dict(max_tilt=0.1))
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, REPLAN_PERIOD - 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert state.failure is not None and "tilt" in state.failure
    assert state.terminal is None and state.plan_time is None
    assert state.replan_time == 0.0
    assert [time for time, _ in attempts] == [0.0]
    assert "tilt" in attempts[0][1]
    out = _outputs(planner, context, context.get_time())
    _assert_hover_outputs(out)
    _advance(planner, context, REPLAN_PERIOD - 0.01, 2 * REPLAN_PERIOD - 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER and "tilt" in state.failure
    assert [time for time, _ in attempts] == pytest.approx(
        [0.0, REPLAN_PERIOD], abs=1e-9)
    assert state.replan_time == pytest.approx(REPLAN_PERIOD, abs=1e-9)


# --- BattingPlanner: sensing inputs and the preview --------------------------

def test_no_plan_while_the_ball_estimate_is_invalid(attempts):
    """While ball_estimate is invalid (no confirmed ball), a valid
    prediction is not planned from: the planner keeps hovering, with no
    failure and no attempt. The first tick with a valid estimate plans."""
    planner, context = _planner(estimate=_estimate(THROW, valid=False))
    _advance(planner, context, 0.0, 0.305)
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.failure is None
    assert state.terminal is None and state.plan_time is None
    assert state.replan_time is None
    assert attempts == []
    out = _outputs(planner, context, 0.305)
    _assert_hover_outputs(out)
    planner.ball_estimate_port.FixValue(context, _estimate(THROW))
    _advance(planner, context, 0.305, 0.325)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.failure is None
    assert state.plan_time == pytest.approx(0.32, abs=1e-9)
    assert [time for time, _ in attempts] == pytest.approx([0.32], abs=1e-9)
    assert state.terminal.time == crossing_from_prediction(PREDICTION).time


def test_invalid_prediction_fails_and_retries_after_the_period(attempts):
    """A valid estimate with an invalid prediction (the ball does not come
    down through the plane) records the "does not descend" failure at the
    first tick; it is retried REPLAN_PERIOD later (still failing) and not
    in between, and after a prediction turns valid the plan waits for the
    next retry, REPLAN_PERIOD after the last one."""
    planner, context = _planner(prediction=np.zeros(PREDICTION_SIZE))
    _advance(planner, context, 0.0, 0.09)  # ticks 0 ... 0.08
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.terminal is None
    assert re.search("does not descend", state.failure)
    assert state.replan_time == 0.0
    _advance(planner, context, 0.09, 0.11)  # the tick at 0.1 retries
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert re.search("does not descend", state.failure)
    assert state.replan_time == pytest.approx(REPLAN_PERIOD, abs=1e-9)
    planner.prediction_port.FixValue(context, PREDICTION)
    _advance(planner, context, 0.11, 0.19)  # ticks 0.12 ... 0.18: waiting
    assert planner.planner_state(context) is state
    _advance(planner, context, 0.19, 0.21)  # the tick at 0.2 plans
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.failure is None
    assert state.plan_time == pytest.approx(2 * REPLAN_PERIOD, abs=1e-9)
    assert state.replan_time == state.plan_time
    assert state.terminal.time == crossing_from_prediction(PREDICTION).time
    # Only that last attempt got as far as plan_batting.
    assert [time for time, _ in attempts] == pytest.approx(
        [2 * REPLAN_PERIOD], abs=1e-9)
    assert attempts[0][1] is None


def test_preview_shifts_reference_feedforward_and_time_to_go():
    """With preview p the planner commits the same plan as without
    (planned at t from the quadrotor's state), but reference, feedforward
    and time_to_go are those of the planner without preview p s later:
    the reference at t + p, the feed-forward at t + p + lead, time to go
    T - t - p; desired_state stays the reference at t. Same arithmetic,
    so exact (time to go: 1e-12), and the shift is not negligible."""
    lead = SCENARIO.controller.feedforward_lead
    shifted, shifted_context = _planner(preview=PREVIEW)
    plain, plain_context = _planner()
    _advance(shifted, shifted_context, 0.0, 0.05)
    _advance(plain, plain_context, 0.0, 0.05)
    state = shifted.planner_state(shifted_context)
    assert state.phase == BATTING and state.plan_time == 0.0
    assert state.replans == 0
    terminal, reference = state.terminal, state.reference
    plain_state = plain.planner_state(plain_context)
    assert terminal.time == plain_state.terminal.time
    for t in (0.05, 0.3, 0.6, terminal.time - TAU, terminal.time - 0.01):
        got = _outputs(shifted, shifted_context, t)
        now = _outputs(plain, plain_context, t)
        later = _outputs(plain, plain_context, t + PREVIEW)
        np.testing.assert_array_equal(got["reference"], later["reference"])
        np.testing.assert_array_equal(got["reference"],
                                      reference.output_vector(t + PREVIEW))
        np.testing.assert_array_equal(got["feedforward"],
                                      later["feedforward"])
        np.testing.assert_array_equal(
            got["feedforward"], reference.feedforward(t + PREVIEW + lead))
        assert got["time_to_go"][0] == pytest.approx(
            now["time_to_go"][0] - PREVIEW, abs=1e-12)
        assert got["time_to_go"][0] == pytest.approx(
            later["time_to_go"][0], abs=1e-12)
        assert got["time_to_go"][0] == pytest.approx(
            terminal.time - t - PREVIEW, abs=1e-12)
        np.testing.assert_array_equal(got["desired_state"],
                                      now["desired_state"])
        np.testing.assert_array_equal(got["desired_state"],
                                      reference.output_vector(t))
        np.testing.assert_array_equal(now["desired_state"], now["reference"])
    mid = _outputs(shifted, shifted_context, 0.5)
    assert np.abs(mid["reference"] - mid["desired_state"]).max() > 1e-3


# --- BattingPlanner: replanning ----------------------------------------------

MOVE_TIME = 0.105  # s, the prediction changes then (just after a check)
REPLAN_TICK = 0.2  # s, the next check: REPLAN_PERIOD after the last one


def _replan_after_move(prediction, preview=PREVIEW):
    """A planner that planned at 0 from PREDICTION (and looked at it again,
    unchanged, at REPLAN_PERIOD) and sees `prediction` from MOVE_TIME on;
    returns it after the tick at REPLAN_TICK, the next check, with its
    state from before the move. The ticks between MOVE_TIME and
    REPLAN_TICK do not look at the prediction: the state stays the same
    object."""
    planner, context = _planner(preview=preview)
    _advance(planner, context, 0.0, MOVE_TIME)
    before = planner.planner_state(context)
    assert before.phase == BATTING and before.plan_time == 0.0
    assert before.replan_time == 0.0 and before.replans == 0
    assert before.check_time == pytest.approx(REPLAN_TICK - REPLAN_PERIOD,
                                              abs=1e-9)
    assert MOVE_TIME > before.check_time
    planner.prediction_port.FixValue(context, prediction)
    _advance(planner, context, MOVE_TIME, REPLAN_TICK - 0.005)
    assert planner.planner_state(context) is before
    _advance(planner, context, REPLAN_TICK - 0.005, REPLAN_TICK + 0.005)
    return planner, context, before


def _assert_checked_only(state, before, t):
    """`state` is `before` after a look at the prediction at the tick at
    `t` s that made no new plan: every field but check_time is the very
    same object as before's (plan, terminal state, replans, replan_time,
    failure, ...), and check_time advanced to t."""
    assert state is not before
    for field in dataclasses.fields(PlannerState):
        if field.name != "check_time":
            assert getattr(state, field.name) is getattr(before, field.name), \
                field.name
    assert state == dataclasses.replace(before, check_time=state.check_time)
    assert state.check_time == pytest.approx(t, abs=1e-9)
    assert before.check_time is None or state.check_time > before.check_time


# Components each below REPLAN_DISTANCE, the distance above it.
DIAGONAL = 1.2 * REPLAN_DISTANCE * np.array([0.6, 0.8, 0.0])


@pytest.mark.parametrize("offset, delay", [
    (DIAGONAL, 0.0),
    (np.zeros(3), 1.5 * REPLAN_TIME),
    (np.array([0.0, 0.0, 0.05]), -0.01),
], ids=["point_moved", "time_moved", "both_moved"])
def test_moved_prediction_replans_continuously(offset, delay, attempts):
    """A batting point moved by more than REPLAN_DISTANCE (in distance;
    each component less) or a batting time moved by more than REPLAN_TIME
    between two looks at the prediction makes a new plan at the next look
    (REPLAN_PERIOD after the last one, not the next tick), for the moved
    crossing,
    starting at t + preview from the old reference's position, velocity
    and acceleration there (1e-9: the reference stays smooth), and
    reaching the new terminal state. The outputs follow the new plan."""
    assert np.all(np.abs(DIAGONAL) < REPLAN_DISTANCE)
    assert np.linalg.norm(DIAGONAL) > REPLAN_DISTANCE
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
    assert new.position.start_time() == pytest.approx(start, abs=1e-12)
    for k in (0, 1, 2):
        np.testing.assert_allclose(
            new.position.EvalDerivative(start, k).ravel(),
            old.position.EvalDerivative(start, k).ravel(), rtol=0,
            atol=1e-9)
    np.testing.assert_allclose(new.velocity.value(start).ravel(),
                               old.velocity.value(start).ravel(), rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(new.acceleration_at(start),
                               old.acceleration_at(start), rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(new.position.value(terminal.time).ravel(),
                               terminal.position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(new.velocity.value(terminal.time).ravel(),
                               terminal.racket_velocity, rtol=0, atol=1e-9)
    # It is the plan made from there, and it differs from the old one.
    expected_terminal, expected = plan_batting(
        SCENARIO, time=start, crossing=crossing,
        start=(old.position.value(start).ravel(),
               old.velocity.value(start).ravel(),
               old.acceleration_at(start)))
    assert expected_terminal.time == terminal.time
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


@pytest.mark.parametrize("offset, delay", [
    (0.8 * REPLAN_DISTANCE * np.array([0.6, 0.8, 0.0]), 0.0),
    (np.zeros(3), 0.8 * REPLAN_TIME),
    (0.8 * REPLAN_DISTANCE * np.array([0.0, 0.0, -1.0]),
     -0.8 * REPLAN_TIME),
], ids=["point", "time", "both"])
def test_small_prediction_changes_do_not_replan(offset, delay, attempts):
    """A prediction within REPLAN_DISTANCE and REPLAN_TIME of the plan's
    crossing keeps the plan (no attempt at all), however often it is
    looked at: each look (every REPLAN_PERIOD) only moves check_time on,
    and the ticks in between leave the state as it is."""
    planner, context, before = _replan_after_move(
        _moved(PREDICTION, offset, delay))
    state = planner.planner_state(context)
    _assert_checked_only(state, before, REPLAN_TICK)
    for check in (REPLAN_TICK + REPLAN_PERIOD,
                  REPLAN_TICK + 2 * REPLAN_PERIOD):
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
    replan clock at 0, long due), that sees `prediction`."""
    planner, context = _planner(prediction=prediction, preview=preview)
    terminal, reference = plan_batting(SCENARIO, time=0.0,
                                       start=HOVER_START,
                                       crossing=_crossing(THROW))
    state = PlannerState(BATTING, reference, terminal=terminal,
                         plan_time=0.0, replan_time=0.0)
    context.SetAbstractState(0, state)
    return planner, context, state


@pytest.mark.parametrize("preview", [0.0, PREVIEW])
def test_no_replan_after_the_cutoff(preview, attempts):
    """A new plan would start at t + preview; once that is later than
    T - tau - REPLAN_CUTOFF (REPLAN_CUTOFF s before segment two) the
    planner no longer replans, however far the prediction moved and
    however long it has been since the last plan: no attempt from the
    first such tick to T. The last tick before the cutoff still replans."""
    moved = _moved(PREDICTION, 4 * DIAGONAL)
    planner, context, state = _cutoff_context(moved, preview)
    t1 = state.reference.position.get_segment_times()[1]  # segment two
    assert t1 == pytest.approx(state.terminal.time - TAU, abs=1e-12)
    cutoff = t1 - REPLAN_CUTOFF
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


def test_replans_at_most_every_period(attempts):
    """A prediction that drifts at every tick (by 4 mm, over REPLAN_DISTANCE
    within two ticks) is replanned for exactly every REPLAN_PERIOD, at the
    ticks REPLAN_PERIOD after the last look at it (here the last plan),
    never in between; each new plan continues the last one (1e-9)."""
    ticks_per_period = int(round(REPLAN_PERIOD / PERIOD))
    planner, context = _planner(preview=PREVIEW)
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
    assert 4 * REPLAN_PERIOD + PREVIEW < (
        history[0].reference.position.get_segment_times()[1]
        - REPLAN_CUTOFF)
    times = [s.replan_time for s in history]
    assert times == pytest.approx(
        [j * REPLAN_PERIOD for j in range(5)], abs=1e-9)
    assert [s.check_time for s in history] == times
    assert [s.replans for s in history] == [0, 1, 2, 3, 4]
    assert [time for time, _ in attempts] == pytest.approx(
        [0.0] + [j * REPLAN_PERIOD + PREVIEW for j in range(1, 5)],
        abs=1e-9)
    for previous, state in zip(history, history[1:]):
        start = state.replan_time + PREVIEW
        for k in (0, 1, 2):
            np.testing.assert_allclose(
                state.reference.position.EvalDerivative(start, k).ravel(),
                previous.reference.position.EvalDerivative(start, k).ravel(),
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
        self.DeclareVectorOutputPort("prediction", PREDICTION_SIZE,
                                     self._calc,
                                     prerequisites_of_calc={
                                         self.time_ticket()})

    def _calc(self, context, output):
        self.times.append(context.get_time())
        output.SetFromVector(self._prediction(context.get_time()))


def test_prediction_is_evaluated_at_most_once_per_period():
    """While batting, the prediction port (in the batting diagram, the
    tracker's propagation to the batting plane) is evaluated at most once
    per REPLAN_PERIOD: at the first plan (0), then at each look, every
    REPLAN_PERIOD from the last one, until the cutoff, and never after
    (through the return), whether or not the look replans. Here the
    prediction drifts at every tick, by 3 mm per REPLAN_PERIOD, so every
    other look replans (6 mm > REPLAN_DISTANCE) and the others do not;
    each look sets check_time to its tick. Counted at the source of the
    port, with the diagram's caching disabled."""
    ticks_per_period = int(round(REPLAN_PERIOD / PERIOD))
    step = np.array([0.6e-3, 0.0, 0.0])  # m per tick
    assert ticks_per_period * np.linalg.norm(step) < REPLAN_DISTANCE
    assert 2 * ticks_per_period * np.linalg.norm(step) > REPLAN_DISTANCE
    source = _CountingPrediction(
        lambda t: _moved(PREDICTION, round(t / PERIOD) * step))
    builder = DiagramBuilder()
    planner = builder.AddSystem(BattingPlanner(SCENARIO, preview=PREVIEW))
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
    cutoff = t1.pop() - REPLAN_CUTOFF
    looks = [j * REPLAN_PERIOD
             for j in range(int(cutoff / REPLAN_PERIOD) + 2)
             if j * REPLAN_PERIOD + PREVIEW <= cutoff]
    assert len(looks) >= 4
    assert source.times == pytest.approx(looks, abs=1e-9)
    assert np.diff(source.times).min() >= REPLAN_PERIOD - 1e-9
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
    # The ball would cross the plane half MIN_SEGMENT_ONE after the new
    # plan's start: out of reach whatever the segments.
    (_moved(PREDICTION, delay=REPLAN_TICK + PREVIEW + 0.5 * MIN_SEGMENT_ONE
            - PREDICTION[PREDICTION_TIME]), "out of reach"),
    (_moved(PREDICTION, [10.0, 0.0, 0.0]), "tilt"),  # a 10 m dash
    (np.zeros(PREDICTION_SIZE), None),
], ids=["out_of_reach", "too_much_tilt", "invalid_prediction"])
def test_failing_replan_keeps_the_old_plan(prediction, message, attempts):
    """A moved prediction whose new plan fails (out of reach, too much
    tilt), or a prediction gone invalid, leaves the planner state as it
    was but for the time of the look (check_time): the old plan, no replan
    counted, replan_time unchanged, no failure recorded; the outputs follow
    the old plan. A feasible move afterwards is replanned at the next look,
    REPLAN_PERIOD later (not at the next tick)."""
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
    check = REPLAN_TICK + REPLAN_PERIOD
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


# --- BattingPlanner: the return ----------------------------------------------

def _batting_context(plan, quadrotor_state, ball_state, scenario=SCENARIO,
                     estimate=None):
    """A planner whose context is already batting with `plan` (made at 0),
    its prediction still the one planned from."""
    terminal, reference = plan
    planner, context = _planner(scenario, quadrotor_state, ball_state,
                                estimate=estimate, prediction=PREDICTION)
    context.SetAbstractState(0, PlannerState(
        BATTING, reference, terminal=terminal, plan_time=0.0,
        replan_time=0.0))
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
    # ... with the batting reference's acceleration then (1e-9).
    np.testing.assert_allclose(ref.acceleration_at(state.return_time),
                               plan[1].acceleration_at(state.return_time),
                               rtol=0, atol=1e-9)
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
    """A rising ball farther than BAT_RANGE, a rising ball near the
    quadrotor before t1 = T - tau, or a rising ball near it whose estimate
    is not valid, does not start the return."""
    q, ball = _at_bat(plan)
    far = ball.copy()
    far[:3] = q[:3] + [0.0, 0.0, 2 * BAT_RANGE]
    planner, context = _batting_context(plan, q, far)
    _advance(planner, context, 1.095, 1.145)
    assert planner.planner_state(context).phase == BATTING

    planner, context = _batting_context(
        plan, q, ball, estimate=_estimate(ball, valid=False))
    _advance(planner, context, 1.095, 1.145)
    assert planner.planner_state(context).phase == BATTING

    assert 1.145 < plan[0].time  # all before the batting time
    early = plan[0].time - TAU - 0.1
    planner, context = _batting_context(plan, q, ball)
    _advance(planner, context, early - 0.05, early)
    assert planner.planner_state(context).phase == BATTING


def _ticks_after(time):
    """The first planner tick strictly after `time` s (kept well clear of
    it, so the tick is unambiguous)."""
    tick = (np.floor(time / PERIOD) + 1) * PERIOD
    assert tick - PERIOD < time - 1e-9 and tick > time + 1e-9
    return tick


def _assert_returning_from(planner, context, tick, q):
    """The planner switched to the return at `tick`, from state `q`."""
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(tick, abs=1e-9)
    ref = state.reference
    np.testing.assert_allclose(ref.position.value(state.return_time).ravel(),
                               q[:3], atol=1e-12)
    np.testing.assert_allclose(ref.velocity.value(state.return_time).ravel(),
                               q[6:9], atol=1e-12)
    end = state.return_time + SCENARIO.controller.return_duration
    np.testing.assert_allclose(ref.position.value(end).ravel(),
                               QUAD.home_position, atol=1e-9)
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == -1.0


def _coming(q, offset):
    """A ball `offset` (m) from the quadrotor, falling at 2 m/s."""
    return np.concatenate([q[:3] + offset, [0.0, 0.0, -2.0]])


# Balls past T that do not hold the return back, and what they show.
_NOT_COMING = {
    # Missed: falling, already below the quadrotor (and far from it).
    "below": lambda q: (np.array([2.0, 2.0, 0.3, 0.0, 0.0, -3.0]), True),
    # Falling just below the quadrotor, within BAT_RANGE.
    "just_below": lambda q: (_coming(q, [0.0, 0.0, -0.05]), True),
    # Lost: the estimate is invalid (its state, still coming, is ignored).
    "invalid": lambda q: (_coming(q, [0.5, 0.0, 0.4]), False),
    # Rising beyond BAT_RANGE above it (not the bat, not coming either).
    "rising_far": lambda q: (np.concatenate([q[:3] + [0.0, 0.0, 0.6],
                                             [0.0, 0.0, 1.0]]), True),
}


@pytest.mark.parametrize("ball", list(_NOT_COMING))
def test_past_the_batting_time_the_return_starts_unless_the_ball_is_coming(
        plan, ball):
    """No bat seen, and past T the ball is not (validly) seen coming down
    above the quadrotor: below it, lost, or rising far away. The planner
    keeps batting through the last tick before T and starts the return
    at the first tick after T (not after T + EXTENSION), from the
    quadrotor's state."""
    terminal, _ = plan
    q, _ = _at_bat(plan)
    state, valid = _NOT_COMING[ball](q)
    assert valid or state[5] < 0 and state[2] > q[2]
    assert not valid or not (state[5] < 0 and state[2] > q[2])
    planner, context = _batting_context(
        plan, q, state, estimate=_estimate(state, valid=valid))
    tick = _ticks_after(terminal.time)
    _advance(planner, context, tick - 3.5 * PERIOD, tick - 0.5 * PERIOD)
    assert planner.planner_state(context).phase == BATTING
    _advance(planner, context, tick - 0.5 * PERIOD, tick + 0.5 * PERIOD)
    _assert_returning_from(planner, context, tick, q)


@pytest.mark.parametrize("offset", [[0.5, 0.0, 0.4], [0.0, 0.0, 0.1]],
                         ids=["far", "within_bat_range"])
def test_a_late_ball_coming_down_above_delays_the_return(plan, offset):
    """A valid estimate of a ball still falling above the quadrotor (late:
    far, or already within BAT_RANGE but not yet rising) keeps the planner
    batting past T, through the last tick before T + EXTENSION; it
    returns at the first tick after T + EXTENSION at the latest."""
    terminal, _ = plan
    q, _ = _at_bat(plan)
    planner, context = _batting_context(plan, q, _coming(q, offset))
    last = _ticks_after(terminal.time + EXTENSION)
    _advance(planner, context, terminal.time - 0.5 * PERIOD,
             last - 0.5 * PERIOD)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.return_time is None
    _advance(planner, context, last - 0.5 * PERIOD, last + 0.5 * PERIOD)
    _assert_returning_from(planner, context, last, q)


@pytest.mark.parametrize("then", ["below", "batted", "invalid"])
def test_a_late_ball_returns_when_it_passes_is_batted_or_is_lost(plan, then):
    """A late ball coming down above the quadrotor holds the return past T
    until the tick at which it is seen below the quadrotor, is batted
    (rising within BAT_RANGE), or its estimate turns invalid: the return
    starts at exactly that tick (here the third after T, before T +
    EXTENSION)."""
    terminal, _ = plan
    q, batted = _at_bat(plan)
    coming = _coming(q, [0.0, 0.0, 0.2])
    planner, context = _batting_context(plan, q, coming)
    tick = _ticks_after(terminal.time) + 2 * PERIOD
    assert tick < terminal.time + EXTENSION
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
    _assert_returning_from(planner, context, tick, q)


def test_before_the_batting_time_only_the_bat_starts_the_return(plan):
    """Before T, none of the past-T triggers counts: a ball below the
    quadrotor, an invalid estimate, a ball rising far away leave the
    planner batting through the last tick before T."""
    terminal, _ = plan
    q, _ = _at_bat(plan)
    tick = _ticks_after(terminal.time)
    for ball, make in _NOT_COMING.items():
        state, valid = make(q)
        planner, context = _batting_context(
            plan, q, state, estimate=_estimate(state, valid=valid))
        _advance(planner, context, terminal.time - TAU + 0.005,
                 tick - 0.5 * PERIOD)
        assert planner.planner_state(context).phase == BATTING, ball
