"""The operating envelope of the Monte Carlo campaigns: random throws and
targets around home."""

import dataclasses

import numpy as np

from quadbat_drake.planning.ball_flight import velocity_to_reach
from quadbat_drake.plants.ball_model import predict_plane_crossing
from quadbat_drake.scenario import Scenario

THROW_DISTANCE = (1.5, 3.0)  # m, horizontal, throw point to batting point
CROSSING_TIME = (0.9, 1.6)  # s after the throw
BATTING_RADIUS = 0.8  # m, batting point from home, horizontally
TARGET_RADIUS = 1.2  # m, target from the batting point, on the plane
THROW_HEIGHT = (0.8, 1.2)  # m


def sample_case(scenario: Scenario, rng: np.random.Generator) -> Scenario:
    """A copy of `scenario` with a random throw and target inside the
    envelope: throws THROW_DISTANCE m away horizontally from a batting
    point within BATTING_RADIUS m of home, descending through the batting
    plane CROSSING_TIME s after the throw; targets within TARGET_RADIUS m
    of the batting point."""
    height = scenario.batting.height
    home = np.asarray(scenario.quadrotor.home_position)
    while True:
        radius = BATTING_RADIUS * np.sqrt(rng.random())
        angle = rng.uniform(0, 2 * np.pi)
        bat = home[:2] + radius * np.array([np.cos(angle), np.sin(angle)])
        distance = rng.uniform(*THROW_DISTANCE)
        angle = rng.uniform(0, 2 * np.pi)
        throw = np.array([*(bat + distance * np.array(
            [np.cos(angle), np.sin(angle)])), rng.uniform(*THROW_HEIGHT)])
        time = rng.uniform(*CROSSING_TIME)
        velocity = velocity_to_reach(throw, [*bat, height], time,
                                     scenario.ball)
        crossing = predict_plane_crossing(throw, velocity, height,
                                          scenario.ball)
        # The first descending crossing must be the intended one.
        if crossing is not None and abs(crossing.time - time) < 1e-3:
            break
    radius = TARGET_RADIUS * np.sqrt(rng.random())
    angle = rng.uniform(0, 2 * np.pi)
    target = [*(bat + radius * np.array([np.cos(angle), np.sin(angle)])),
              height]
    return dataclasses.replace(
        scenario,
        ball=dataclasses.replace(scenario.ball,
                                 initial_position=throw.tolist(),
                                 initial_velocity=velocity.tolist()),
        batting=dataclasses.replace(scenario.batting, target=target))
