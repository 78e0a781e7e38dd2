"""plan_batting's apex and restitution arguments
(planning/batting_plan.py), as juggling plans with them, on
scenarios/juggling.yaml."""

import numpy as np
import pytest

from helpers.juggling import APEX, HEIGHT, SCENARIO
from quadbat_drake.planning.batting_plan import plan_batting
from quadbat_drake.plants.ball_model import apex_height, predict_plane_crossing


START = np.zeros((5, 3))
START[0] = SCENARIO.quadrotor.initial_position
CROSSING = predict_plane_crossing(SCENARIO.ball.initial_position,
                                  SCENARIO.ball.initial_velocity, HEIGHT,
                                  SCENARIO.ball)
TARGET = [0.0, 0.0, HEIGHT]


def _terminal(**kwargs):
    terminal, _, _ = plan_batting(SCENARIO, time=0.0, start=START,
                                  crossing=CROSSING, target=TARGET, **kwargs)
    return terminal


@pytest.mark.parametrize("apex", [0.6, 1.0, 1.4])
def test_plan_batting_apex(apex):
    """plan_batting(apex=...): the batted ball (ball_velocity_after from
    the terminal state's ball position, scenario.ball's drag) rises
    `apex` m above the batting point (to 0.1 mm), and a higher apex
    takes a faster ball."""
    terminal = _terminal(apex=apex)
    rise = apex_height(terminal.ball_position, terminal.ball_velocity_after,
                       SCENARIO.ball) - terminal.ball_position[2]
    assert rise == pytest.approx(apex, abs=1e-4)
    lower = _terminal(apex=apex - 0.2)
    assert terminal.ball_velocity_after[2] > lower.ball_velocity_after[2]


def test_plan_batting_restitution():
    """plan_batting(restitution=...): the same batted velocity (apex 1 m)
    whatever the COR, the terminal state satisfies the impact law with
    that COR ((v+ - u) . n = -e (v- - u) . n, u the racket velocity), and
    a higher COR gives a lower racket speed along its normal (measured:
    0.40, -0.07, -0.34 m/s for 0.7, 0.85, 0.95: the racket pushes, then
    gives way); unset, it is racket.restitution's."""
    terminals = {cor: _terminal(apex=APEX, restitution=cor)
                 for cor in (0.5, 0.7, 0.85)}
    speeds = []
    for cor, terminal in terminals.items():
        np.testing.assert_allclose(terminal.ball_velocity_after,
                                   terminals[0.7].ball_velocity_after,
                                   atol=1e-12)
        n, u = terminal.normal, terminal.racket_velocity
        assert (terminal.ball_velocity_after - u) @ n == pytest.approx(
            -cor * (terminal.ball_velocity_before - u) @ n, abs=1e-9)
        speeds.append(float(u @ terminal.body_z))
    print(f"\nracket speed along its normal: {np.round(speeds, 3)} m/s")
    assert speeds[0] > speeds[1] > speeds[2]
    assert SCENARIO.racket.restitution == 0.7
    default = _terminal(apex=APEX)
    assert default.normal_speed == terminals[0.7].normal_speed
