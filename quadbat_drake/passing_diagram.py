"""The diagram of two quadrotors passing one ball (the scenario's passing
section; the runs: passing.py): each vehicle's own scenario, the world of
both, the stations of each, and their separation.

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
from pydrake.systems.primitives import LogVectorOutput

from quadbat_drake.diagram import (
    add_radio_link,
    fill_radio_link,
    make_ball_tracking,
    make_ground_station,
    make_motion_capture,
    make_on_board,
)
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.quadrotor import make_quadrotor
from quadbat_drake.scenario import Scenario, believed
from quadbat_drake.signals import QUADROTOR_POSITION
from quadbat_drake.world import draw_world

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
    b_seed, its planner running half a link tick after a's
    (planner.tick_offset)."""
    shift = np.array([scenario.passing.separation, 0.0, 0.0])
    beyond = np.array([scenario.passing.batting_offset, 0.0, 0.0])
    home = np.asarray(scenario.quadrotor.home_position, dtype=float)
    a = dataclasses.replace(scenario, juggling=dataclasses.replace(
        scenario.juggling,
        batting_point=(home + shift + beyond)[:2].tolist()))
    q = scenario.quadrotor
    b = dataclasses.replace(
        scenario, seed=b_seed(scenario.seed),
        planner=dataclasses.replace(scenario.planner,
                                    tick_offset=(scenario.planner.tick_offset
                                                 + 0.5 / scenario.link.rate)
                                    % (1.0 / scenario.link.rate)),
        quadrotor=dataclasses.replace(
            q, initial_position=(np.asarray(q.initial_position)
                                 + shift).tolist(),
            home_position=(home + shift).tolist()),
        juggling=dataclasses.replace(scenario.juggling,
                                     batting_point=(home - beyond)[:2]
                                     .tolist()))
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


def make_passing_diagram(scenario: Scenario) -> Diagram:
    """The two vehicles' experiment ("passing"): the world of both
    (make_passing_world), one motion capture of both and the ball, one
    ball tracker ("ball_tracking"), and per vehicle a ground station, a
    radio link and an on-board station ("<vehicle>_ground_station",
    "<vehicle>_radio_link", "<vehicle>_on_board"), each built from its
    vehicle's scenario (vehicle_scenarios) as a single vehicle's are, on
    its model's values, each planner reading the other's plan and state;
    a logger ("<name>_logger") on each port of passing_logged."""
    vehicles = vehicle_scenarios(scenario)
    models = [believed(v) for v in vehicles]
    worlds = [draw_world(v) for v in vehicles]
    sensing = models[0]
    builder = DiagramBuilder()
    world = builder.AddSystem(make_passing_world(worlds))
    tracking = builder.AddSystem(make_ball_tracking(sensing, worlds[0].ball))
    if sensing.mocap.enabled:
        mocap = builder.AddSystem(make_motion_capture(sensing, VEHICLES))
        for name in (*VEHICLES, "ball"):
            builder.Connect(world.GetOutputPort(f"{name}_state"),
                            mocap.GetInputPort(f"{name}_state"))
        builder.Connect(mocap.GetOutputPort("points"),
                        tracking.GetInputPort("points"))
    else:
        builder.Connect(world.GetOutputPort("ball_state"),
                        tracking.GetInputPort("ball_state"))
    stations = {"world": world}
    for name, model in zip(VEHICLES, models):
        ground = make_ground_station(model, worlds[0].ball, shared_ball=True)
        ground.set_name(f"{name}_ground_station")
        builder.AddSystem(ground)
        stations[ground.get_name()] = ground
        if sensing.mocap.enabled:
            builder.Connect(mocap.GetOutputPort(f"{name}_pose"),
                            ground.GetInputPort("quadrotor_pose"))
        else:
            builder.Connect(world.GetOutputPort(f"{name}_state"),
                            ground.GetInputPort("quadrotor_state"))
        for port in ("ball_estimate", "prediction"):
            builder.Connect(tracking.GetOutputPort(port),
                            ground.GetInputPort(port))
        command = add_radio_link(builder, model,
                                 ground.GetOutputPort("command"),
                                 f"{name}_radio_link")
        on_board = make_on_board(model)
        on_board.set_name(f"{name}_on_board")
        builder.AddSystem(on_board)
        builder.Connect(command, on_board.GetInputPort("command"))
        builder.Connect(world.GetOutputPort(f"{name}_state"),
                        on_board.GetInputPort("quadrotor_state"))
        builder.Connect(on_board.GetOutputPort("control"),
                        world.GetInputPort(f"{name}_control"))
    # Each planner reads the other's plan and the other's state: its
    # estimate, with motion capture (both stations on one ground station)
    for one, other in (VEHICLES, VEHICLES[::-1]):
        source = stations[f"{one}_ground_station"]
        target = stations[f"{other}_ground_station"]
        builder.Connect(source.GetOutputPort("trajectory"),
                        target.GetInputPort("other_trajectory"))
        builder.Connect(source.GetOutputPort("estimated_state")
                        if sensing.mocap.enabled
                        else world.GetOutputPort(f"{one}_state"),
                        target.GetInputPort("other_state"))
    for name, (station, port) in passing_logged().items():
        if stations[station].HasOutputPort(port):
            LogVectorOutput(stations[station].GetOutputPort(port), builder,
                            1.0 / scenario.simulation.log_rate).set_name(
                                f"{name}_logger")
    diagram = builder.Build()
    diagram.set_name("passing")
    return diagram


def passing_logged() -> dict:
    """Logged ports of the passing diagram: log name -> (station, port),
    sampled at simulation.log_rate: the ball, its impacts and, per
    vehicle, its true state and rotor thrusts, its estimated state, its
    reference and its command."""
    logged = {"ball_state": ("world", "ball_state"),
              "impact": ("world", "impact")}
    for name in VEHICLES:
        ground = f"{name}_ground_station"
        logged.update({
            f"{name}_state": ("world", f"{name}_state"),
            f"{name}_rotor_thrusts": ("world", f"{name}_rotor_thrusts"),
            f"{name}_estimated_state": (ground, "estimated_state"),
            f"{name}_reference": (ground, "desired_state"),
            f"{name}_command": (ground, "command")})
    return logged


def set_passing_initial_conditions(diagram: Diagram, context,
                                   scenario: Scenario) -> None:
    """The start of a passing run of `scenario` in `context`, on the
    diagram make_passing_diagram built for it (whose defaults hold its
    drawn worlds, throw and seed): each vehicle's radio link full of its
    hover commands."""
    for name, vehicle in zip(VEHICLES, vehicle_scenarios(scenario)):
        fill_radio_link(diagram, context, vehicle, f"{name}_radio_link")
