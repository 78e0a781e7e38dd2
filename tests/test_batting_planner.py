"""The BattingPlanner system (planning/batting_planner.py): ports and
state, hovering before any tick, committing the first plan from the hover
reference, the feed-forward and its lead, hovering on an infeasible task,
planning from the ball tracker's estimate and prediction (crossing_from_
prediction, an invalid prediction, a ball below the plane) and the
preview. Its replanning is in test_batting_planner_replanning.py, the
switch to the return in test_batting_planner_return.py."""

import re

import numpy as np
import pytest

from helpers import segment_two_start
from helpers.batting_planner import (
    HOVER_FEEDFORWARD,
    HOVER_START,
    HOVER_STATE,
    PLANNER,
    PREDICTION,
    PREVIEW,
    QUAD,
    SCENARIO,
    THROW,
    _advance,
    _crossing,
    _estimate,
    _outputs,
    _planner,
    _prediction,
    _replace,
)
from quadbat_drake.planning.batting_planner import (
    BATTING,
    HOVER,
    crossing_from_prediction,
)
from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    COMMAND_DERIVATIVES,
    COMMAND_INPUTS,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    Aim,
    BallEstimate,
    Command,
    Disturbance,
    Prediction,
    size,
)


HOVER_OUTPUT = [0, 0, 0, 0, 0.4, 0, 0, 0]


def _assert_hover_outputs(out):
    """The outputs of a planner hovering at the initial position."""
    np.testing.assert_allclose(out["reference"], HOVER_OUTPUT, atol=1e-12)
    np.testing.assert_allclose(out["desired_state"], HOVER_OUTPUT,
                               atol=1e-12)
    np.testing.assert_allclose(out["feedforward"], HOVER_FEEDFORWARD,
                               atol=1e-12)
    assert out["time_to_go"][0] == -1.0


def test_crossing_from_prediction_round_trips():
    """crossing_from_prediction reads the Prediction layout back into
    the PlaneCrossing of predict_plane_crossing, its time made absolute
    (here the throw seen at 0.3 s): exactly. An invalid prediction gives
    None."""
    p, v = propagate(THROW[BALL_POSITION], THROW[BALL_VELOCITY],
                     0.3, SCENARIO.ball)
    crossing = _crossing(np.concatenate([p, v]), 0.3)
    direct = predict_plane_crossing(p, v, SCENARIO.batting.height,
                                    SCENARIO.ball)
    assert crossing.time == 0.3 + direct.time
    np.testing.assert_array_equal(crossing.position, direct.position)
    np.testing.assert_array_equal(crossing.velocity, direct.velocity)
    assert crossing_from_prediction(np.zeros(size(Prediction))) is None


def test_ball_below_the_plane_moving_down_fails():
    """A ball already under the batting plane and falling never crosses
    it downwards: its prediction is invalid, and the planner (with the
    ball estimate valid) makes no plan, and the message says so."""
    ball = np.array([0.0, 0.0, 0.3, 0.0, 0.0, -1.0])
    assert predict_plane_crossing(ball[BALL_POSITION], ball[BALL_VELOCITY],
                                  SCENARIO.batting.height,
                                  SCENARIO.ball) is None
    prediction = _prediction(ball)
    assert Prediction(prediction).valid == 0.0
    assert crossing_from_prediction(prediction) is None
    planner, context = _planner(ball_state=ball)
    _advance(planner, context, 0.0, 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert state.terminal is None and state.plan_time is None
    assert state.failure is not None
    assert re.search("does not descend", state.failure)


def test_ports_and_state():
    """Inputs quadrotor_state (12), ball_estimate (15), prediction (10) and
    aim (9, read when juggling); outputs reference (8), feedforward
    (Command, 7), time_to_go (1), desired_state (8) and trajectory
    (abstract: the current Reference itself); one abstract state and
    nothing else."""
    planner, context = _planner()
    assert [planner.get_input_port(i).get_name()
            for i in range(planner.num_input_ports())] == \
        ["quadrotor_state", "ball_estimate", "prediction", "aim",
         "disturbance"]
    assert planner.GetInputPort("aim").size() == size(Aim) == 9
    assert planner.GetInputPort("disturbance").size() == size(Disturbance)
    assert planner.GetInputPort("quadrotor_state").size() == 12
    assert planner.GetInputPort("ball_estimate").size() \
        == size(BallEstimate) == 15
    assert planner.GetInputPort("prediction").size() == size(Prediction) \
        == 10
    assert [planner.get_output_port(i).get_name()
            for i in range(planner.num_output_ports())] == \
        ["reference", "feedforward", "time_to_go", "desired_state",
         "trajectory"]
    assert planner.GetOutputPort("reference").size() == 8
    assert planner.GetOutputPort("feedforward").size() == size(Command) \
        == 7
    assert planner.GetOutputPort("time_to_go").size() == 1
    assert planner.GetOutputPort("desired_state").size() == 8
    assert planner.GetOutputPort("trajectory").Eval(context) is \
        planner.planner_state(context).reference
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
    (once, from the hover reference's state) and commits the plan and its
    choice; the reference, trajectory, feed-forward and time to go then
    follow the plan, and an unchanged prediction makes no replan."""
    planner, context = _planner()
    _advance(planner, context, 0.0, 0.05)
    state = planner.planner_state(context)
    assert state.phase == BATTING
    assert state.plan_time == 0.0 and state.replan_time == 0.0
    assert state.replans == 0
    assert state.failure is None and state.return_time is None
    assert attempts == [(0.0, None)]
    assert state.terminal.time == pytest.approx(plan[0].time, abs=1e-12)
    assert state.choice == plan[2]
    t = context.get_time()
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == \
        pytest.approx(state.terminal.time - t, abs=1e-12)
    for name in ("reference", "desired_state"):
        np.testing.assert_allclose(
            planner.GetOutputPort(name).Eval(context),
            plan[1].output_vector(t), atol=1e-12)
    np.testing.assert_allclose(
        planner.GetOutputPort("feedforward").Eval(context),
        plan[1].feedforward(t + SCENARIO.controller.feedforward_lead),
        atol=1e-12)
    assert planner.GetOutputPort("trajectory").Eval(context) is \
        state.reference


def test_first_plan_starts_from_the_hover_reference_not_the_quadrotor(
        plan):
    """The first plan starts from the hover reference's state (at rest at
    the initial position), whatever the estimated quadrotor state: with
    the quadrotor 10 cm off and drifting, the committed plan is the one
    from HOVER_START (its reference at rest there at t = 0, 1e-9), so the
    reference and its feed-forward do not jump when batting begins."""
    drifting = HOVER_STATE.copy()
    drifting[QUADROTOR_POSITION] += [0.1, -0.05, 0.03]
    drifting[QUADROTOR_VELOCITY] = [0.2, 0.1, -0.1]
    planner, context = _planner(quadrotor_state=drifting)
    _advance(planner, context, 0.0, 0.01)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.plan_time == 0.0
    np.testing.assert_allclose(state.reference.state_at(0.0), HOVER_START,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.reference.feedforward(0.0),
                               HOVER_FEEDFORWARD, rtol=0, atol=1e-9)
    assert state.choice == plan[2]


def test_feedforward_is_the_flat_feedforward_a_motor_lag_ahead():
    """With the default feedforward "flatness" the lead is the mean of
    the motors' time constants (0.01875 s): the feedforward output is the
    reference's full feed-forward at t + lead, thrust, attitude,
    Euler-angle rates and accelerations (exactly); mid segment one the
    rates and accelerations are not zero, and the lead matters (the
    feed-forward moves by more than 1e-3 over it)."""
    assert SCENARIO.controller.feedforward == "flatness"
    lead = SCENARIO.controller.feedforward_lead
    assert lead == 0.5 * (QUAD.motor_time_constant_up
                          + QUAD.motor_time_constant_down)
    assert lead == pytest.approx(0.01875)
    planner, context = _planner()
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    got = planner.GetOutputPort("feedforward").Eval(context)
    np.testing.assert_array_equal(got, reference.feedforward(t + lead))
    assert np.abs(got[COMMAND_DERIVATIVES]).max() > 0.1
    assert np.abs(got - reference.feedforward(t)).max() > 1e-3


def test_feedforward_is_taken_lead_ahead():
    """With feedforward "lead" the lead is 1/attitude_kp
    (0.05 s), and the feed-forward thrust and attitude are the
    reference's at t + feedforward_lead; the lead matters here (they move
    by more than 1e-3 over it)."""
    scenario = _replace(SCENARIO, controller=dict(feedforward="lead"))
    lead = scenario.controller.feedforward_lead
    assert lead == pytest.approx(1.0 / scenario.controller.attitude_kp)
    assert lead == pytest.approx(0.05)
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    got = planner.GetOutputPort("feedforward").Eval(context)
    np.testing.assert_allclose(
        got[COMMAND_INPUTS], reference.feedforward(t + lead)[COMMAND_INPUTS],
        rtol=0, atol=1e-12)
    assert np.abs(got[COMMAND_INPUTS]
                  - reference.feedforward(t)[COMMAND_INPUTS]).max() > 1e-3


def test_feedforward_without_lead():
    """With the paper preset (feedforward "lead", no lead) the
    feed-forward thrust and attitude are the current values of the
    reference."""
    scenario = _replace(SCENARIO, controller=dict(preset="paper"))
    assert scenario.controller.feedforward == "lead"
    assert scenario.controller.feedforward_lead == 0.0
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    np.testing.assert_allclose(
        planner.GetOutputPort("feedforward").Eval(context)[COMMAND_INPUTS],
        reference.feedforward(t)[COMMAND_INPUTS], rtol=0, atol=1e-12)


def test_infeasible_task_keeps_hovering(attempts):
    """An infeasible task (max_tilt 0.1 rad): after several ticks the
    planner still hovers at the initial position and records the reason;
    it tried once at the first tick, and tries again only planner.replan_period
    later (ticks at 0.02 s in between make no attempt)."""
    scenario = _replace(SCENARIO, controller=dict(max_tilt=0.1))
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, PLANNER.replan_period - 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert state.failure is not None and "tilt" in state.failure
    assert state.terminal is None and state.plan_time is None
    assert state.replan_time == 0.0
    assert [time for time, _ in attempts] == [0.0]
    assert "tilt" in attempts[0][1]
    out = _outputs(planner, context, context.get_time())
    _assert_hover_outputs(out)
    _advance(planner, context, PLANNER.replan_period - 0.01,
             2 * PLANNER.replan_period - 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER and "tilt" in state.failure
    assert [time for time, _ in attempts] == pytest.approx(
        [0.0, PLANNER.replan_period], abs=1e-9)
    assert state.replan_time == pytest.approx(PLANNER.replan_period, abs=1e-9)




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
    """A valid estimate with an invalid prediction (the ball does not come down
    through the plane) records the "does not descend" failure at the first
    tick; it is retried planner.replan_period later (still failing) and not in
    between, and after a prediction turns valid the plan waits for the next
    retry, planner.replan_period after the last one."""
    planner, context = _planner(prediction=np.zeros(size(Prediction)))
    _advance(planner, context, 0.0, 0.09)  # ticks 0 ... 0.08
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.terminal is None
    assert re.search("does not descend", state.failure)
    assert state.replan_time == 0.0
    _advance(planner, context, 0.09, 0.11)  # the tick at 0.1 retries
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert re.search("does not descend", state.failure)
    assert state.replan_time == pytest.approx(PLANNER.replan_period, abs=1e-9)
    planner.prediction_port.FixValue(context, PREDICTION)
    _advance(planner, context, 0.11, 0.19)  # ticks 0.12 ... 0.18: waiting
    assert planner.planner_state(context) is state
    _advance(planner, context, 0.19, 0.21)  # the tick at 0.2 plans
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.failure is None
    assert state.plan_time == pytest.approx(2 * PLANNER.replan_period,
                                            abs=1e-9)
    assert state.replan_time == state.plan_time
    assert state.terminal.time == crossing_from_prediction(PREDICTION).time
    # Only that last attempt got as far as plan_batting.
    assert [time for time, _ in attempts] == pytest.approx(
        [2 * PLANNER.replan_period], abs=1e-9)
    assert attempts[0][1] is None


def test_preview_shifts_reference_feedforward_and_time_to_go():
    """With preview p the planner commits the same plan as without
    (planned at t from the hover reference's state), but reference,
    feedforward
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
    for t in (0.05, 0.3, 0.6, segment_two_start(reference),
              terminal.time - 0.01):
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
