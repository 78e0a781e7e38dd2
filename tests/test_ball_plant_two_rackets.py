"""BallPlant with two vehicles' rackets (plants/ball_plant.py), the world
of two quadrotors passing a ball: each racket has its own input port,
witnesses and COR, and the impact record names the racket hit."""

import numpy as np
import pytest

from helpers.ball_plant import (
    HOVER,
    _no_drag,
    _quadrotor_state,
    _Rig,
    _run,
)
from quadbat_drake.plants.ball_plant import BallPlant, ball_world
from quadbat_drake.scenario import GRAVITY, RacketParams

VEHICLES = ("quadrotor_a", "quadrotor_b")
SEPARATION = np.array([2.0, 0.0, 0.0])  # m, from vehicle a to vehicle b
# Each vehicle's racket its own COR, uniform over the disc.
RACKETS = [RacketParams(restitution=0.8, rim_restitution=0.8),
           RacketParams(restitution=0.6, rim_restitution=0.6)]
DROP = 0.2  # m, from the ball's surface down to a racket face


def _pair():
    """A BallPlant between two still, level rackets: a's at HOVER, b's
    SEPARATION beyond it."""
    plant = BallPlant(_no_drag(), RACKETS, vehicles=VEHICLES)
    context = plant.CreateDefaultContext()
    plant.GetInputPort("quadrotor_a_state").FixValue(
        context, _quadrotor_state())
    plant.GetInputPort("quadrotor_b_state").FixValue(
        context, _quadrotor_state(position=HOVER + SEPARATION))
    return _Rig(plant, plant, context, context)


def _over(rig, i: int) -> list[float]:
    """The ball's start DROP above the centre of racket `i`'s face."""
    racket = rig.plant.rackets[i].params
    return [*(HOVER + i * SEPARATION)[:2],
            HOVER[2] + racket.offset + rig.plant.ball.radius + DROP]


def test_ports_name_the_vehicles_and_the_world_lists_each_racket():
    """One state input per vehicle, named for it; the world parameter
    holds the drag constant, then each racket's centre and rim COR."""
    plant = BallPlant(_no_drag(), RACKETS, vehicles=VEHICLES)
    assert [plant.get_input_port(i).get_name()
            for i in range(plant.num_input_ports())] == [
        "quadrotor_a_state", "quadrotor_b_state"]
    assert ball_world(_no_drag(), RACKETS)[1:] == [0.8, 0.8, 0.6, 0.6]


def test_rackets_and_vehicles_must_pair_up():
    """A racket for each vehicle, or a ValueError naming both counts."""
    with pytest.raises(ValueError, match="1 rackets for the 2 vehicles"):
        BallPlant(_no_drag(), RACKETS[:1], vehicles=VEHICLES)


@pytest.mark.parametrize("i", [0, 1])
def test_each_racket_bats_with_its_own_restitution(i):
    """Dropped over either racket, the ball bounces off that one: one
    impact, recorded with its racket's index and COR, the rebound that
    COR times the fall's speed."""
    rig = _pair()
    t_hit = np.sqrt(2.0 * DROP / GRAVITY)
    _, v, impact = _run(rig, _over(rig, i), [0.0, 0.0, 0.0], t_hit + 1e-3)
    cor = RACKETS[i].restitution
    assert (impact.count, impact.racket, impact.restitution) == (1, i, cor)
    np.testing.assert_allclose(impact.vz_after, cor * GRAVITY * t_hit,
                               rtol=1e-6)
    np.testing.assert_allclose(v[2], impact.vz_after - GRAVITY * 1e-3,
                               rtol=1e-6)


def test_a_ball_passed_from_one_racket_lands_on_the_other():
    """Thrown from over a's racket on the drag-free path that lands on
    b's face centre, the ball meets b's racket, not a's: the impact is
    b's, at b's racket centre."""
    rig = _pair()
    start = np.array(_over(rig, 0))
    goal = np.array(_over(rig, 1))
    goal[2] -= DROP  # the ball's centre as its surface meets b's face
    flight = 0.6  # s
    velocity = (goal - start) / flight + [0.0, 0.0, 0.5 * GRAVITY * flight]
    _, _, impact = _run(rig, start, velocity, flight + 1e-3)
    assert (impact.count, impact.racket) == (1, 1)
    assert impact.time == pytest.approx(flight, abs=1e-6)
    np.testing.assert_allclose([impact.point_x, impact.point_y],
                               [0.0, 0.0], atol=1e-6)
