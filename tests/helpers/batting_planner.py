"""Shared by the tests of plan_batting and of the BattingPlanner system
(test_batting_plan.py, test_batting_planner*.py): the shipped scenario,
its throw and the hover it starts from, their prediction and crossing,
and a standalone BattingPlanner with fixed inputs, simulated alone."""

import dataclasses

import numpy as np
from pydrake.systems.analysis import Simulator

from quadbat_drake.estimators.ball_tracker import crossing_prediction
from quadbat_drake.planning.batting_planner import (
    BattingPlanner,
    crossing_from_prediction,
)
from quadbat_drake.scenario import GRAVITY, load_scenario
from quadbat_drake.signals import ESTIMATE_STATE, BallEstimate, zeros
from quadbat_drake.control.smith_predictor import smith_delay


SCENARIO = load_scenario()
PLANNER = SCENARIO.planner  # the tuning the shipped scenario plans with
QUAD = SCENARIO.quadrotor
HOVER_STATE = np.concatenate([QUAD.initial_position, np.zeros(9)])
# [p, v, a, jerk, snap] of the quadrotor hovering at its initial position.
HOVER_START = np.zeros((5, 3))
HOVER_START[0] = QUAD.initial_position
THROW = np.concatenate([SCENARIO.ball.initial_position,
                        SCENARIO.ball.initial_velocity])
HOVER_THRUST = QUAD.mass * GRAVITY
HOVER_FEEDFORWARD = [HOVER_THRUST, 0, 0, 0, 0, 0, 0]
PERIOD = 1.0 / SCENARIO.link.rate  # s
PREVIEW = smith_delay(SCENARIO)  # s, what the batting diagram uses


def _replace(scenario, **sections):
    """The scenario with fields of its sections replaced:
    _replace(s, batting=dict(target=...))."""
    return dataclasses.replace(scenario, **{
        name: dataclasses.replace(getattr(scenario, name), **fields)
        for name, fields in sections.items()})


def _estimate(ball_state, valid=True):
    """A `ball_estimate` vector (BallEstimate layout, no uncertainty)."""
    estimate = zeros(BallEstimate)
    estimate.valid = 1.0 if valid else 0.0
    estimate[ESTIMATE_STATE] = ball_state
    return estimate[:]


def _prediction(ball_state, time=0.0, scenario=SCENARIO):
    """The `prediction` vector of a ball in state `ball_state` at `time` s,
    as PerfectBallTracker makes it."""
    return crossing_prediction(np.asarray(ball_state, dtype=float),
                               np.zeros((6, 6)), time,
                               scenario.batting.height, scenario.ball)


def _crossing(ball_state, time=0.0):
    return crossing_from_prediction(_prediction(ball_state, time))


PREDICTION = _prediction(THROW)  # the shipped throw, seen at t = 0
CROSSING = crossing_from_prediction(PREDICTION)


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
    """All four vector outputs at time `t` (the state is left as it is)."""
    context.SetTime(t)
    return {name: planner.GetOutputPort(name).Eval(context).copy()
            for name in ("reference", "feedforward", "time_to_go",
                         "desired_state")}


def _ticks_after(time):
    """The first planner tick strictly after `time` s (kept well clear of
    it, so the tick is unambiguous)."""
    tick = (np.floor(time / PERIOD) + 1) * PERIOD
    assert tick - PERIOD < time - 1e-9 and tick > time + 1e-9
    return tick
