"""The aim budget (quadbat_drake/aim_budget.py): the plan's own bat aims
at the target; a small pure attitude, velocity, ball or COR perturbation
is the budget's own group alone, and its linear contribution is within
10 % of the change the impact and the batted flight give; a flown run's
budget adds up to its measured aiming error."""

import dataclasses

import numpy as np
import pytest

from quadbat_drake.aim_budget import GROUPS, BatValues, aim_budget, aim_error
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.planning.batting_plan import plan_batting
from quadbat_drake.planning.batting_planner import crossing_from_prediction
from quadbat_drake.estimators.ball_tracker import crossing_prediction
from quadbat_drake.scenario import load_scenario, with_perfect_sensing
from quadbat_drake.simulation import simulate

SCENARIO = load_scenario()
TARGET = np.asarray(SCENARIO.batting.target)
OFFSET = SCENARIO.racket.offset
START = np.zeros((5, 3))
START[0] = SCENARIO.quadrotor.initial_position


@pytest.fixture(scope="module")
def planned():
    """The BatValues of the shipped throw's plan at its batting time."""
    throw = np.concatenate([SCENARIO.ball.initial_position,
                            SCENARIO.ball.initial_velocity])
    crossing = crossing_from_prediction(crossing_prediction(
        throw, np.zeros((6, 6)), 0.0, SCENARIO.batting.height,
        SCENARIO.ball))
    terminal, _, _ = plan_batting(SCENARIO, time=0.0, start=START,
                                  crossing=crossing)
    return BatValues(terminal.position, terminal.racket_velocity,
                     np.array([terminal.phi, terminal.theta, 0.0]),
                     np.zeros(3),
                     np.concatenate([terminal.ball_position,
                                     terminal.ball_velocity_before]),
                     SCENARIO.racket.restitution)


def _budget(planned, flown):
    return aim_budget(planned, flown, target=TARGET, ball=SCENARIO.ball,
                      racket_offset=OFFSET)


def test_the_plan_aims_at_the_target(planned):
    """Eq. 32's terminal state, shot with the planner's drag model, sends
    the ball within 5 mm of the target."""
    error = aim_error(planned.vector(), target=TARGET, ball=SCENARIO.ball,
                      racket_offset=OFFSET)
    assert np.linalg.norm(error) < 0.005


@pytest.mark.parametrize("group, change", [
    ("attitude", dict(attitude=np.array([0.0, 0.003, 0.0]))),
    ("attitude", dict(attitude=np.array([-0.002, 0.0, 0.0]))),
    ("attitude", dict(attitude=np.array([0.0, 0.0, 0.03]))),
    ("velocity", dict(velocity=np.array([0.0, 0.0, 0.03]))),
    ("position", dict(position=np.array([0.0, 0.0, 0.02]))),
    ("ball", dict(ball=np.array([0.0] * 3 + [0.05, 0.0, 0.0]))),
    ("restitution", dict(restitution=-0.02)),
])
def test_a_small_perturbation_is_its_group_alone(planned, group, change):
    """A perturbation of one group: that group's contribution is within
    10 % of the change of the aim error it causes (the impact and the
    flight computed again), and every other group contributes nothing."""
    values = {name: (getattr(planned, name) + delta)
              for name, delta in change.items()}
    flown = dataclasses.replace(planned, **values)
    budget = _budget(planned, flown)
    key = ("x", "y", "z")
    linear = np.array([budget[group][k] for k in key])
    measured = (np.array([budget["nonlinear"][k] for k in key])
                - np.array([budget["planned_aim"][k] for k in key]))
    assert np.linalg.norm(measured) > 0.005  # a visible change
    assert np.linalg.norm(linear - measured) <= 0.1 * np.linalg.norm(
        measured)
    assert budget["dominant"] == group
    for other in set(GROUPS) - {group}:
        assert budget[other]["norm"] == 0.0


def test_the_racket_rotation_counts_off_its_centre(planned):
    """The racket turning at 1 rad/s about x moves its surface along the
    normal where the ball meets it 3 cm from the centre (and not at the
    centre, to first order): the rates group alone, within 10 % of the
    change it causes."""
    body_x = np.array([np.cos(planned.attitude[1]), 0.0,
                       -np.sin(planned.attitude[1])])
    off = dataclasses.replace(planned, ball=planned.ball
                              + np.concatenate([0.03 * body_x, [0, 0, 0]]))
    flown = dataclasses.replace(off, rates=np.array([0.0, 1.0, 0.0]))
    budget = _budget(off, flown)
    linear = np.array([budget["rates"][k] for k in "xyz"])
    measured = np.array([budget["nonlinear"][k] - budget["planned_aim"][k]
                         for k in "xyz"])
    assert np.linalg.norm(measured) > 0.005
    assert np.linalg.norm(linear - measured) <= 0.1 * np.linalg.norm(
        measured)
    centred = _budget(planned, dataclasses.replace(
        planned, rates=np.array([0.0, 1.0, 0.0])))
    assert centred["rates"]["norm"] < 0.1 * budget["rates"]["norm"]


def test_one_mrad_of_tilt_is_about_a_centimetre(planned):
    """The paper's throw: 1 mrad of pitch moves the aim by the aim
    sensitivity (1 + COR) |v_rel . n| t_flight per radian (batting_plan's
    drag-free estimate), within 30 %: about a centimetre."""
    flown = dataclasses.replace(planned,
                                attitude=planned.attitude + [0, 0.001, 0])
    shift = _budget(planned, flown)["attitude"]["norm"]
    u, v_r = planned.ball[3:], planned.velocity
    n = np.array([np.sin(planned.attitude[1]), -np.sin(planned.attitude[0]),
                  1.0])
    n /= np.linalg.norm(n)
    flight = 0.8  # s, about the chosen batted flight
    expected = 0.001 * (1 + planned.restitution) * abs((u - v_r) @ n) \
        * flight
    assert 0.005 < shift < 0.02
    assert shift == pytest.approx(expected, rel=0.3)


def test_a_flown_run_adds_up_to_its_aiming_error():
    """The paper's experiment with the true state fed back: metrics.json's
    aim_budget, evaluated on the flown values, is the measured aiming
    error within 5 mm, and its linear sum within 5 mm more."""
    metrics = compute_metrics(simulate(
        scenario=with_perfect_sensing(load_scenario())))
    budget = metrics["aim_budget"]
    measured = np.array([metrics["aiming_error"][k] for k in "xyz"])
    nonlinear = np.array([budget["nonlinear"][k] for k in "xyz"])
    linear = np.array([budget["linear"][k] for k in "xyz"])
    assert np.linalg.norm(nonlinear - measured) < 0.005
    assert np.linalg.norm(linear - measured) < 0.01
    assert budget["dominant"] in GROUPS
    assert metrics["racket_tilt_error"] < 0.01
