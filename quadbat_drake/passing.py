"""Two quadrotors passing one ball (the scenario's passing section): each
vehicle's own scenario, the world of both, and their separation.

Vehicle a is the scenario's quadrotor; vehicle b flies from the same
positions passing.separation m further along +x. Each vehicle's scenario
is a juggling scenario of its own, whose bats send the ball to the other
vehicle's batting point (its juggling.batting_point), so that each
station is built from its vehicle's scenario as a single vehicle's is.
Vehicle a's world and the ball are those draw_world draws from the
scenario's seed; vehicle b's world is drawn from a seed of its own
(b_seed), around the same model.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.quadrotor import make_quadrotor
from quadbat_drake.scenario import Scenario
from quadbat_drake.signals import QUADROTOR_POSITION

VEHICLES = ("quadrotor_a", "quadrotor_b")
_B_STREAM = 1  # b's seed: (scenario seed, _B_STREAM)


def b_seed(seed: int) -> int:
    """The seed of vehicle b's scenario (its drawn world) for the passing
    scenario's `seed`."""
    return int(np.random.SeedSequence([seed, _B_STREAM]).generate_state(1)[0])


def vehicle_scenarios(scenario: Scenario) -> list[Scenario]:
    """[a's, b's] scenarios of the passing `scenario`: a's is `scenario`
    with its bats aimed at b's batting point; b's has the quadrotor's
    initial and home positions moved passing.separation m along +x, its
    bats aimed at a's batting point (a's home, x and y), and the seed
    b_seed."""
    shift = np.array([scenario.passing.separation, 0.0, 0.0])
    home = np.asarray(scenario.quadrotor.home_position, dtype=float)
    a = dataclasses.replace(scenario, juggling=dataclasses.replace(
        scenario.juggling, batting_point=(home + shift)[:2].tolist()))
    q = scenario.quadrotor
    b = dataclasses.replace(
        scenario, seed=b_seed(scenario.seed),
        quadrotor=dataclasses.replace(
            q, initial_position=(np.asarray(q.initial_position)
                                 + shift).tolist(),
            home_position=(home + shift).tolist()),
        juggling=dataclasses.replace(scenario.juggling,
                                     batting_point=home[:2].tolist()))
    return [a, b]


def make_passing_world(worlds: list[Scenario]) -> Diagram:
    """The "world" station of passing: a quadrotor for each drawn vehicle
    world of `worlds` (named VEHICLES, in order) and the ball of the
    first, which bats off either racket. Inputs `<vehicle>_control`;
    outputs `<vehicle>_state`, `<vehicle>_rotor_thrusts`, `ball_state`,
    `impact` (its racket: the vehicle's index)."""
    builder = DiagramBuilder()
    ball = builder.AddNamedSystem("ball", BallPlant(
        worlds[0].ball, [world.racket for world in worlds],
        max_step=worlds[0].simulation.simulator.max_step_size,
        vehicles=VEHICLES))
    for name, world in zip(VEHICLES, worlds):
        quadrotor = builder.AddNamedSystem(
            name, make_quadrotor(world.quadrotor, world.racket))
        builder.Connect(quadrotor.GetOutputPort("state"),
                        ball.GetInputPort(f"{name}_state"))
        builder.ExportInput(quadrotor.GetInputPort("control"),
                            f"{name}_control")
        builder.ExportOutput(quadrotor.GetOutputPort("state"),
                             f"{name}_state")
        builder.ExportOutput(quadrotor.GetOutputPort("rotor_thrusts"),
                             f"{name}_rotor_thrusts")
    builder.ExportOutput(ball.GetOutputPort("state"), "ball_state")
    builder.ExportOutput(ball.GetOutputPort("impact"), "impact")
    diagram = builder.Build()
    diagram.set_name("world")
    return diagram


def separations(a_states, b_states) -> np.ndarray:
    """The distance (m) between the vehicles' centres of mass at each of
    their QuadrotorState samples (n, 12) and (n, 12)."""
    a, b = np.asarray(a_states), np.asarray(b_states)
    return np.linalg.norm(a[:, QUADROTOR_POSITION] - b[:, QUADROTOR_POSITION],
                          axis=1)
