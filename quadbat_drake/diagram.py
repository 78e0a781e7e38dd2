"""The batting diagram: the paper's test bed (Fig. 4) as stations, each a
Drake Diagram with named, exported ports, wired by make_batting_diagram
(the pattern of Drake's MakeHardwareStation):

    world ──quadrotor_state, ball_state──> motion_capture
      ^                                      │ quadrotor_pose, points
      │ control                              v
    on_board <─command─ radio_link <─command─ ground_station

- "world": the quadrotor ("quadrotor") and the ball with the racket
  ("ball"), drawn around the nominal values (world.draw_world). Input
  `control`; outputs `quadrotor_state`, `rotor_thrusts`, `ball_state`,
  `impact`.
- "motion_capture": the mocap ("mocap") and its latency lines
  ("mocap_latency_pose", "mocap_latency_points"). Inputs
  `quadrotor_state`, `ball_state`; outputs `quadrotor_pose`, `points`.
  Absent with perfect sensing (mocap.enabled false): the ground station
  then takes the world's `quadrotor_state` and `ball_state` themselves.
- "ground_station": the estimator ("estimator"), the ball tracker
  ("ball_tracker"), the COR estimator ("restitution_estimator") and the
  controller's ground part (control/controllers.py; the paper's:
  "planner", "learner", "smith_predictor", "lqr"). Outputs `command`,
  the estimates and the controller's monitored signals.
- "radio_link": the command's transport delay (a DiscreteTimeDelay; none
  at link.delay 0).
- "on_board": the controller's on-board part (the paper's:
  "stabilizer"). Inputs `command`, `quadrotor_state`; output `control`.

A system is found by its path from the diagram: the station's name and
the system's, joined by "::" as Drake's GetSystemPathName joins them
("ground_station::planner", "world::ball"; subsystem, has_subsystem).
The ground station, the link and the on-board station run on the
model's values (scenario.believed).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    DiscreteTimeDelay,
    LogVectorOutput,
    PassThrough,
)

from quadbat_drake.control.controllers import Estimates
from quadbat_drake.estimators.ball_tracker import BallTracker
from quadbat_drake.estimators.perfect_ball_tracker import PerfectBallTracker
from quadbat_drake.estimators.quadrotor_state_estimator import (
    QuadrotorStateEstimator,
)
from quadbat_drake.estimators.restitution_estimator import (
    RestitutionEstimator,
)
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.quadrotor import make_quadrotor
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import BallParams, Scenario, believed
from quadbat_drake.sensors.mocap_sensor import MocapSensor, PointFrame
from quadbat_drake.signals import (
    BallEstimate,
    Command,
    Prediction,
    QuadrotorPose,
    QuadrotorState,
    size,
    zeros,
)
from quadbat_drake.world import draw_world

# Logged output ports: log name -> (station, port, log rate: None for
# log_rate, or the name of the simulation parameter that holds it).
# Entries whose port the diagram does not have (perfect sensing, no
# Smith predictor, no juggling) are skipped.
LOGGED = {
    "quadrotor_state": ("world", "quadrotor_state", None),
    "rotor_thrusts": ("world", "rotor_thrusts", None),
    "ball_state": ("world", "ball_state", None),
    "impact": ("world", "impact", None),
    "reference": ("ground_station", "desired_state", None),
    "feedforward": ("ground_station", "feedforward", None),
    "command": ("ground_station", "command", None),
    "control": ("on_board", "control", None),
    "estimated_state": ("ground_station", "estimated_state", None),
    "predicted_state": ("ground_station", "predicted_state", None),
    "disturbance": ("ground_station", "disturbance", None),
    "ball_estimate": ("ground_station", "ball_estimate", None),
    "prediction": ("ground_station", "prediction", "prediction_log_rate"),
    "restitution": ("ground_station", "restitution", None),
    "aim": ("ground_station", "aim", None),
}


def log_rate(name: str, scenario: Scenario) -> float:
    """The rate (Hz) at which the LOGGED signal `name` is sampled."""
    return getattr(scenario.simulation, LOGGED[name][2] or "log_rate")


def subsystem(diagram: Diagram, path: str):
    """The system at `path` ("station::name", or a top-level name) in
    `diagram`."""
    system = diagram
    for name in path.split("::"):
        system = system.GetSubsystemByName(name)
    return system


def has_subsystem(diagram: Diagram, path: str) -> bool:
    """Whether `diagram` has a system at `path` (see subsystem)."""
    system = diagram
    for name in path.split("::"):
        if not (isinstance(system, Diagram)
                and system.HasSubsystemNamed(name)):
            return False
        system = system.GetSubsystemByName(name)
    return True


def systems(diagram: Diagram) -> dict:
    """path -> system of every system in `diagram`'s stations (its
    sub-Diagrams) and at its top level (the stations themselves not; see
    subsystem)."""
    found = {}
    for system in diagram.GetSystems():
        name = system.get_name()
        if isinstance(system, Diagram):
            found.update({f"{name}::{inner.get_name()}": inner
                          for inner in system.GetSystems()})
        else:
            found[name] = system
    return found


def connections(diagram: Diagram) -> dict:
    """(path, input port name) -> (path, output port name) of every
    connection between the systems in `diagram`'s stations (and its own
    systems), seen through the stations' exported ports: where each input
    of a system in a station comes from, by path (see subsystem)."""
    def sources(system, index):  # (path, output port) behind an output
        name = system.get_name()
        if isinstance(system, Diagram):
            inner, inner_index = system.get_output_port_locator(index)
            return (f"{name}::{inner.get_name()}",
                    inner.get_output_port(inner_index).get_name())
        return name, system.get_output_port(index).get_name()

    def sinks(system, index):  # the (path, input port)s behind an input
        name = system.get_name()
        if isinstance(system, Diagram):
            return [(f"{name}::{inner.get_name()}",
                     inner.get_input_port(inner_index).get_name())
                    for inner, inner_index in system.GetInputPortLocators(
                        system.get_input_port(index).get_index())]
        return [(name, system.get_input_port(index).get_name())]

    found = {}
    for (system, index), (source, output) in diagram.connection_map().items():
        for sink in sinks(system, index):
            found[sink] = sources(source, output)
    for station in diagram.GetSystems():
        if not isinstance(station, Diagram):
            continue
        name = station.get_name()
        for (system, index), (source, output) in \
                station.connection_map().items():
            found[(f"{name}::{system.get_name()}",
                   system.get_input_port(index).get_name())] = (
                f"{name}::{source.get_name()}",
                source.get_output_port(output).get_name())
    return found


# Drake computes the discrete updates of one instant from the state before
# any of them, so a system that samples another at the same instants sees
# it one sample late. The delay lines below are shortened by those samples
# so that the configured delay is the delay end to end.


def link_delay_steps(scenario: Scenario) -> int:
    """Steps of the radio delay line (period 1/stabilizer_rate): the
    ground station's command reaches the on-board output link.delay s
    after it was computed, two of those samples being the link's and the
    on-board controller's own sampling."""
    return int(round(scenario.link.delay
                     * scenario.controller.stabilizer_rate)) - 2


def mocap_latency_frames(scenario: Scenario) -> int:
    """The mocap latency in whole frames: the age of the newest frame the
    estimator and the tracker can use."""
    return int(round(scenario.mocap.latency * scenario.mocap.rate))


def _named(builder: DiagramBuilder, name: str) -> Diagram:
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def make_world(world: Scenario) -> Diagram:
    """The "world" station: the quadrotor and the ball plants of the drawn
    `world` (world.draw_world)."""
    builder = DiagramBuilder()
    quadrotor = builder.AddNamedSystem(
        "quadrotor", make_quadrotor(world.quadrotor, world.racket))
    ball = builder.AddNamedSystem("ball", BallPlant(
        world.ball, world.racket,
        max_step=world.simulation.simulator.max_step_size))
    builder.Connect(quadrotor.GetOutputPort("state"),
                    ball.GetInputPort("quadrotor_state"))
    builder.ExportInput(quadrotor.GetInputPort("control"), "control")
    builder.ExportOutput(quadrotor.GetOutputPort("state"), "quadrotor_state")
    builder.ExportOutput(quadrotor.GetOutputPort("rotor_thrusts"),
                         "rotor_thrusts")
    builder.ExportOutput(ball.GetOutputPort("state"), "ball_state")
    builder.ExportOutput(ball.GetOutputPort("impact"), "impact")
    return _named(builder, "world")


def make_motion_capture(scenario: Scenario,
                        vehicles=("quadrotor",)) -> Diagram:
    """The "motion_capture" station: the mocap sensor of `vehicles` (their
    names) and the ball, and its latency lines, the frames as the ground
    stations receive them: inputs `<vehicle>_state` and `ball_state`,
    outputs `<vehicle>_pose` and `points`."""
    builder = DiagramBuilder()
    mocap = builder.AddNamedSystem(
        "mocap", MocapSensor(scenario.mocap, scenario.seed, vehicles))
    for name in (*vehicles, "ball"):
        builder.ExportInput(mocap.GetInputPort(f"{name}_state"),
                            f"{name}_state")
    # The sensor's capture is an unrestricted update, which Drake applies
    # before the discrete ones: the pose delay line latches the new frame
    # and the estimator, sampling the line, sees it one frame late (frames
    # - 1 steps, zero for one frame). The tracker and the point delay line
    # are unrestricted updates like the sensor's: each sees its input one
    # frame late (frames - 2 steps; none for one frame).
    frames = mocap_latency_frames(scenario)
    period = 1.0 / scenario.mocap.rate
    for name in vehicles:
        pose = mocap.GetOutputPort(f"{name}_pose")
        if frames > 0:
            pose_delay = builder.AddNamedSystem(
                "mocap_latency_pose" if len(vehicles) == 1
                else f"mocap_latency_{name}_pose",
                DiscreteTimeDelay(period, frames - 1, size(QuadrotorPose)))
            builder.Connect(pose, pose_delay.get_input_port())
            pose = pose_delay.get_output_port()
        builder.ExportOutput(pose, f"{name}_pose")
    points = mocap.GetOutputPort("points")
    if frames > 1:
        points_delay = builder.AddNamedSystem(
            "mocap_latency_points", DiscreteTimeDelay(
                period, frames - 2, AbstractValue.Make(
                    PointFrame(-1.0, np.zeros((0, 3))))))
        builder.Connect(points, points_delay.get_input_port())
        points = points_delay.get_output_port()
    builder.ExportOutput(points, "points")
    return _named(builder, "motion_capture")


def _add_ball_tracker(builder, scenario: Scenario, true_ball: BallParams):
    """The ball tracker ("ball_tracker") on the mocap frames (its input
    exported as `points`), or with mocap disabled the perfect ball
    tracker of `true_ball` (its input exported as `ball_state`)."""
    if scenario.mocap.enabled:
        juggling = scenario.juggling
        tracker = builder.AddNamedSystem("ball_tracker", BallTracker(
            scenario.ball, scenario.batting.height, scenario.mocap,
            scenario.estimator,
            learn_drag=juggling.enabled and juggling.learning))
        builder.ExportInput(tracker.GetInputPort("points"), "points")
    else:
        # The true ball: its state and the world's drag, as a tracker
        # that had identified it exactly would predict.
        tracker = builder.AddNamedSystem("ball_tracker", PerfectBallTracker(
            true_ball, scenario.batting.height))
        builder.ExportInput(tracker.GetInputPort("ball_state"), "ball_state")
    return tracker


def _ball_inputs(builder) -> tuple:
    """The ball's (estimate, prediction) output ports of PassThroughs
    whose inputs are exported as `ball_estimate` and `prediction`: a
    ground station of a ball tracker shared with another."""
    ports = []
    for name, layout in (("ball_estimate", BallEstimate),
                         ("prediction", Prediction)):
        passed = builder.AddNamedSystem(name, PassThrough(size(layout)))
        builder.ExportInput(passed.get_input_port(), name)
        ports.append(passed.get_output_port())
    return tuple(ports)


def _add_estimators(builder, scenario: Scenario, true_ball: BallParams,
                    ball=None) -> Estimates:
    """The state estimator on the mocap frames (the station's input
    `quadrotor_pose`); or, with mocap disabled, the true quadrotor state
    passed through (input `quadrotor_state`). The ball's (estimate,
    prediction) ports `ball`, or unset the ball tracker's
    (_add_ball_tracker). Then the COR estimator on their estimates."""
    if scenario.mocap.enabled:
        estimator = builder.AddNamedSystem(
            "estimator", QuadrotorStateEstimator(
                scenario.quadrotor, scenario.mocap, scenario.estimator))
        builder.ExportInput(estimator.GetInputPort("quadrotor_pose"),
                            "quadrotor_pose")
        state = estimator.GetOutputPort("estimated_state")
        measurement_time = estimator.GetOutputPort("measurement_time")
    else:
        true_state = builder.AddNamedSystem(
            "true_state", PassThrough(size(QuadrotorState)))
        builder.ExportInput(true_state.get_input_port(), "quadrotor_state")
        state, measurement_time = true_state.get_output_port(), None
    if ball is None:
        tracker = _add_ball_tracker(builder, scenario, true_ball)
        ball = (tracker.GetOutputPort("ball_estimate"),
                tracker.GetOutputPort("prediction"))
    ball_estimate, prediction = ball
    cor = builder.AddNamedSystem("restitution_estimator",
                                 RestitutionEstimator(
                                     scenario.racket, scenario.ball,
                                     scenario.mocap,
                                     scenario.restitution_estimator))
    builder.Connect(state, cor.GetInputPort("quadrotor_state"))
    builder.Connect(ball_estimate, cor.GetInputPort("ball_estimate"))
    return Estimates(quadrotor_state=state,
                     measurement_time=measurement_time,
                     ball_estimate=ball_estimate, prediction=prediction,
                     restitution=cor.GetOutputPort("restitution"))


def make_ball_tracking(scenario: Scenario, true_ball: BallParams) -> Diagram:
    """The "ball_tracking" station: one ball tracker (_add_ball_tracker)
    for the ground stations of several vehicles; outputs
    `ball_estimate`, `prediction`."""
    builder = DiagramBuilder()
    tracker = _add_ball_tracker(builder, scenario, true_ball)
    for name in ("ball_estimate", "prediction"):
        builder.ExportOutput(tracker.GetOutputPort(name), name)
    return _named(builder, "ball_tracking")


def make_ground_station(scenario: Scenario, true_ball: BallParams, *,
                        shared_ball: bool = False) -> Diagram:
    """The "ground_station" station: the estimators (with perfect sensing,
    the ball tracker knows `true_ball`, the world's) and the controller's
    ground part (scenario.controller.add_ground). It exports the
    controller's ports (`command` and its monitored signals) and the
    estimates (`estimated_state` when there is an estimator,
    `ball_estimate`, `prediction`, `restitution`; passing, the planner's
    `trajectory`, and its input `other_trajectory`). With `shared_ball`, a
    ball_tracking station's estimates come in (inputs `ball_estimate`,
    `prediction`) instead of its own tracker's, and are not exported."""
    builder = DiagramBuilder()
    estimates = _add_estimators(
        builder, scenario, true_ball,
        _ball_inputs(builder) if shared_ball else None)
    exported = {} if shared_ball else dict(
        ball_estimate=estimates.ball_estimate,
        prediction=estimates.prediction)
    exported["restitution"] = estimates.restitution
    if estimates.measurement_time is not None:
        exported["estimated_state"] = estimates.quadrotor_state
    exported.update(scenario.controller.add_ground(
        builder, scenario, estimates))
    if scenario.passing.enabled:  # the planners' plans and states, to
        planner = builder.GetSubsystemByName("planner")  # each other
        for port in ("other_trajectory", "other_state"):
            builder.ExportInput(planner.GetInputPort(port), port)
        exported["trajectory"] = planner.GetOutputPort("trajectory")
    for name, port in exported.items():
        builder.ExportOutput(port, name)
    return _named(builder, "ground_station")


def make_on_board(scenario: Scenario) -> Diagram:
    """The "on_board" station: the controller's on-board part
    (scenario.controller.add_on_board)."""
    builder = DiagramBuilder()
    command, state, control = scenario.controller.add_on_board(
        builder, scenario)
    builder.ExportInput(command, "command")
    builder.ExportInput(state, "quadrotor_state")
    builder.ExportOutput(control, "control")
    return _named(builder, "on_board")


def add_radio_link(builder, scenario: Scenario, command,
                   name: str = "radio_link"):
    """The link's transport delay (`name`; none at link.delay 0); returns
    the command output port as it arrives on board."""
    if scenario.link.delay == 0:
        return command
    link = builder.AddNamedSystem(name, DiscreteTimeDelay(
        1.0 / scenario.controller.stabilizer_rate,
        link_delay_steps(scenario), size(Command)))
    builder.Connect(command, link.get_input_port())
    return link.get_output_port()


def _add_loggers(builder, scenario: Scenario, stations: dict) -> None:
    """A logger ("<name>_logger") on each port of LOGGED the stations
    have."""
    for name, (station, port, _) in LOGGED.items():
        if station not in stations or not stations[station].HasOutputPort(
                port):
            continue
        logger = LogVectorOutput(stations[station].GetOutputPort(port),
                                 builder, 1.0 / log_rate(name, scenario))
        logger.set_name(f"{name}_logger")


def make_batting_diagram(scenario: Scenario) -> Diagram:
    """The whole experiment ("batting"): the stations of the module's
    docstring, wired, with a logger on each port of LOGGED (named
    "<name>_logger")."""
    builder = DiagramBuilder()
    model = believed(scenario)
    drawn = draw_world(scenario)
    world = builder.AddSystem(make_world(drawn))
    if model.mocap.enabled:
        mocap = builder.AddSystem(make_motion_capture(model))
    ground = builder.AddSystem(make_ground_station(model, drawn.ball))
    if model.mocap.enabled:
        for port in ("quadrotor_state", "ball_state"):
            builder.Connect(world.GetOutputPort(port),
                            mocap.GetInputPort(port))
        for port in ("quadrotor_pose", "points"):
            builder.Connect(mocap.GetOutputPort(port),
                            ground.GetInputPort(port))
    else:
        for port in ("quadrotor_state", "ball_state"):
            builder.Connect(world.GetOutputPort(port),
                            ground.GetInputPort(port))
    command = add_radio_link(builder, model,
                              ground.GetOutputPort("command"))
    on_board = builder.AddSystem(make_on_board(model))
    builder.Connect(command, on_board.GetInputPort("command"))
    builder.Connect(world.GetOutputPort("quadrotor_state"),
                    on_board.GetInputPort("quadrotor_state"))
    builder.Connect(on_board.GetOutputPort("control"),
                    world.GetInputPort("control"))
    _add_loggers(builder, scenario, {"world": world, "ground_station": ground,
                                     "on_board": on_board})
    return _named(builder, "batting")


def set_world(diagram: Diagram, context, world: Scenario) -> None:
    """The drawn values of `world` (world.draw_world) in the plants of
    `diagram` (and the perfect ball tracker's truth) in `context`."""
    quadrotor = subsystem(diagram, "world::quadrotor")
    quadrotor.set_world(quadrotor.GetMyMutableContextFromRoot(context),
                        world.quadrotor)
    ball = subsystem(diagram, "world::ball")
    ball.set_world(ball.GetMyMutableContextFromRoot(context), world.ball,
                   world.racket)
    tracker = subsystem(diagram, "ground_station::ball_tracker")
    if isinstance(tracker, PerfectBallTracker):
        tracker.set_world(tracker.GetMyMutableContextFromRoot(context),
                          world.ball)


def set_initial_conditions(diagram: Diagram, context,
                           scenario: Scenario) -> None:
    """The case of `scenario` in `context`: its world (drawn from its
    seed), throw, target and seed; and the radio link full of hover
    commands (its default is zeros, which would drop the quadrotor for
    the delay's length)."""
    set_world(diagram, context, draw_world(scenario))
    ball = subsystem(diagram, "world::ball")
    ball.set_initial_state(ball.GetMyMutableContextFromRoot(context),
                           scenario.ball.initial_position,
                           scenario.ball.initial_velocity)
    if has_subsystem(diagram, "ground_station::planner"):
        planner = subsystem(diagram, "ground_station::planner")
        planner.set_target(planner.GetMyMutableContextFromRoot(context),
                           scenario.batting.target)
    if has_subsystem(diagram, "motion_capture::mocap"):
        mocap = subsystem(diagram, "motion_capture::mocap")
        mocap.set_seed(mocap.GetMyMutableContextFromRoot(context),
                       scenario.seed)
    fill_radio_link(diagram, context, scenario)


def fill_radio_link(diagram: Diagram, context, scenario: Scenario,
                    name: str = "radio_link") -> None:
    """The radio link `name` of `diagram`, if it has one, full of hover
    commands of `scenario`'s model in `context` (its default is zeros,
    which would drop the quadrotor for the delay's length)."""
    if has_subsystem(diagram, name):
        link = subsystem(diagram, name)
        hover = zeros(Command)
        hover.U1 = hover_thrust(believed(scenario).quadrotor)
        link.GetMyMutableContextFromRoot(context).SetDiscreteState(
            np.tile(hover[:], link_delay_steps(scenario) + 1))
