"""The batting diagram's structure (diagram.py, make_batting_diagram): the
systems of the perfect-sensing, real-conditions and mocap-latency
diagrams and their types, the true state fed back under perfect sensing,
every connection by name, and what is logged."""

import dataclasses

import pytest
from pydrake.systems.primitives import DiscreteTimeDelay_

from helpers.simulation import (
    LOGGED_SOURCES,
    PERFECT_SYSTEMS,
    REAL_SYSTEMS,
    _logged_in,
)
from quadbat_drake.control.smith_predictor import SmithPredictor
from quadbat_drake.diagram import (
    connections,
    has_subsystem,
    link_delay_steps,
    make_batting_diagram,
    subsystem,
)
from quadbat_drake.estimators.ball_tracker import BallTracker
from quadbat_drake.estimators.perfect_ball_tracker import PerfectBallTracker
from quadbat_drake.estimators.quadrotor_state_estimator import (
    QuadrotorStateEstimator,
)
from quadbat_drake.sensors.mocap_sensor import MocapSensor
from quadbat_drake.signals import Command, size


# The station that holds each system (diagram.py), for the tables below,
# which name the systems alone: a system's path is "station::name".
STATIONS = {"quadrotor": "world", "ball": "world",
            "mocap": "motion_capture",
            "mocap_latency_pose": "motion_capture",
            "mocap_latency_points": "motion_capture",
            "true_state": "ground_station", "estimator": "ground_station",
            "ball_tracker": "ground_station",
            "restitution_estimator": "ground_station",
            "planner": "ground_station", "smith_predictor": "ground_station",
            "lqr": "ground_station", "stabilizer": "on_board"}


def _path(name: str) -> str:
    return f"{STATIONS[name]}::{name}" if name in STATIONS else name


def _named(path: str) -> str:
    """The system's name of a path, checking its station."""
    station, _, name = path.rpartition("::")
    assert station == STATIONS.get(name, ""), path
    return name


def _connections(diagram):
    """{(input system, input port): (output system, output port)}, by
    system name, through the stations (diagram.connections)."""
    return {(_named(i), iport): (_named(o), oport)
            for (i, iport), (o, oport) in connections(diagram).items()}


def _systems(diagram) -> set:
    """The names of the systems in the stations and the top level (not
    the stations themselves)."""
    names = set()
    for system in diagram.GetSystems():
        if system.get_name() in STATIONS.values():
            names |= {_named(f"{system.get_name()}::{inner.get_name()}")
                      for inner in system.GetSystems()}
        else:
            names.add(system.get_name())
    return names


# Every connection between the systems of the two diagrams (input ->
# output, by name).
PERFECT_CONNECTIONS = {
    ("ball", "quadrotor_state"): ("quadrotor", "state"),
    ("ball_tracker", "ball_state"): ("ball", "state"),
    # The true state, passed through as the ground station's estimate.
    ("true_state", "u"): ("quadrotor", "state"),
    ("restitution_estimator", "quadrotor_state"): ("true_state", "y"),
    ("restitution_estimator", "ball_estimate"): ("ball_tracker",
                                                 "ball_estimate"),
    ("planner", "quadrotor_state"): ("true_state", "y"),
    ("planner", "ball_estimate"): ("ball_tracker", "ball_estimate"),
    ("planner", "prediction"): ("ball_tracker", "prediction"),
    ("smith_predictor", "measured_state"): ("true_state", "y"),
    ("smith_predictor", "command"): ("lqr", "command"),
    ("smith_predictor", "reference"): ("planner", "reference"),
    ("lqr", "quadrotor_state"): ("smith_predictor", "predicted_state"),
    ("lqr", "disturbance"): ("smith_predictor", "disturbance"),
    ("planner", "disturbance"): ("smith_predictor", "disturbance"),
    ("lqr", "reference"): ("planner", "reference"),
    ("lqr", "feedforward"): ("planner", "feedforward"),
    ("lqr", "time_to_go"): ("planner", "time_to_go"),
    ("lqr", "trajectory"): ("planner", "trajectory"),
    ("stabilizer", "command"): ("lqr", "command"),
    ("stabilizer", "quadrotor_state"): ("quadrotor", "state"),
    ("quadrotor", "control"): ("stabilizer", "control"),
}
REAL_CONNECTIONS = {  # without mocap latency lines
    # The racket is wherever the true quadrotor is; so is the on-board
    # stabiliser's IMU state.
    ("ball", "quadrotor_state"): ("quadrotor", "state"),
    ("stabilizer", "quadrotor_state"): ("quadrotor", "state"),
    ("quadrotor", "control"): ("stabilizer", "control"),
    # Mocap sees the true bodies.
    ("mocap", "quadrotor_state"): ("quadrotor", "state"),
    ("mocap", "ball_state"): ("ball", "state"),
    ("estimator", "quadrotor_pose"): ("mocap", "quadrotor_pose"),
    ("ball_tracker", "points"): ("mocap", "points"),
    # The ground station uses estimates only.
    ("planner", "quadrotor_state"): ("estimator", "estimated_state"),
    ("planner", "ball_estimate"): ("ball_tracker", "ball_estimate"),
    ("restitution_estimator", "quadrotor_state"): ("estimator",
                                                   "estimated_state"),
    ("restitution_estimator", "ball_estimate"): ("ball_tracker",
                                                 "ball_estimate"),
    ("planner", "prediction"): ("ball_tracker", "prediction"),
    ("smith_predictor", "measured_state"): ("estimator", "estimated_state"),
    ("smith_predictor", "command"): ("lqr", "command"),
    ("smith_predictor", "reference"): ("planner", "reference"),
    ("smith_predictor", "measurement_time"): ("estimator",
                                              "measurement_time"),
    ("lqr", "quadrotor_state"): ("smith_predictor", "predicted_state"),
    ("lqr", "disturbance"): ("smith_predictor", "disturbance"),
    ("planner", "disturbance"): ("smith_predictor", "disturbance"),
    ("lqr", "reference"): ("planner", "reference"),
    ("lqr", "feedforward"): ("planner", "feedforward"),
    ("lqr", "time_to_go"): ("planner", "time_to_go"),
    ("lqr", "trajectory"): ("planner", "trajectory"),
    # The command crosses the radio link.
    ("radio_link", "u"): ("lqr", "command"),
    ("stabilizer", "command"): ("radio_link", "delayed_u"),
}
# The mocap latency lines, each inserted between a mocap output and its
# reader: line -> (mocap port, reading system, its input port). Which lines
# a latency needs (the samplers add a frame of their own) and their lengths
# are simulation.py's business, checked end to end by
# tests/test_delays_end_to_end.py.
LATENCY_LINES = {
    "mocap_latency_pose": ("quadrotor_pose", "estimator", "quadrotor_pose"),
    "mocap_latency_points": ("points", "ball_tracker", "points"),
}
# name -> (diagram fixture, real conditions, latency lines it must have;
# None: the ones it has).
DIAGRAMS = {"perfect": ("diagram", False, ()),
            "real": ("real_diagram", True, None),
            "real_3_frame_latency": ("latency_diagram", True,
                                     tuple(LATENCY_LINES))}


def _expected_structure(diagram, real, lines):
    """(systems, connections) the diagram must have."""
    if not real:
        return PERFECT_SYSTEMS, PERFECT_CONNECTIONS
    if lines is None:
        lines = [line for line in LATENCY_LINES
                 if has_subsystem(diagram, _path(line))]
    systems, connections = REAL_SYSTEMS | set(lines), dict(REAL_CONNECTIONS)
    for line in lines:
        mocap_port, reader, reader_port = LATENCY_LINES[line]
        connections[(line, "u")] = ("mocap", mocap_port)
        connections[(reader, reader_port)] = (line, "delayed_u")
    return systems, connections


@pytest.fixture(scope="module")
def latency_diagram(real_scenario):
    """Real conditions with 15 ms (3 frames) of mocap latency."""
    return make_batting_diagram(dataclasses.replace(
        real_scenario, mocap=dataclasses.replace(real_scenario.mocap,
                                                 latency=0.015)))


@pytest.mark.parametrize("which", DIAGRAMS)
def test_diagram_systems(request, which):
    """The diagram is "batting" and holds exactly the plants, sensing,
    planner and controllers of its conditions, and one "<name>_logger" per
    LOGGED signal whose system is there."""
    fixture, real, lines = DIAGRAMS[which]
    diagram = request.getfixturevalue(fixture)
    systems, _ = _expected_structure(diagram, real, lines)
    assert diagram.get_name() == "batting"
    names = _systems(diagram)
    loggers = {name for name in names if name.endswith("_logger")}
    assert names - loggers == systems
    assert loggers == {f"{name}_logger" for name in _logged_in(systems)}


def test_perfect_sensing_diagram_feeds_back_the_true_state(diagram):
    """mocap.enabled false: the perfect tracker, no estimator, no radio
    link, and so no logs of their signals; the Smith predictor at the
    stabiliser's 2 ms sampling, for its disturbance estimate."""
    assert isinstance(subsystem(diagram, "ground_station::ball_tracker"),
                      PerfectBallTracker)
    for absent in ("motion_capture", "ground_station::estimator",
                   "radio_link", "estimated_state_logger"):
        assert not has_subsystem(diagram, absent), absent
    assert subsystem(diagram,
                     "ground_station::smith_predictor").delay == 0.002


@pytest.mark.parametrize("which", ["real", "real_3_frame_latency"])
def test_real_diagram_system_types(request, real_scenario, which):
    """Real conditions fly the sensor, the estimator, the ball tracker
    (Algorithm 1), the Smith predictor and the radio delay line, whose
    length is the one the initial conditions fill, of 7-long commands."""
    d = request.getfixturevalue(DIAGRAMS[which][0])
    delay_line = DiscreteTimeDelay_[float]
    for name, cls in (("mocap", MocapSensor),
                      ("estimator", QuadrotorStateEstimator),
                      ("ball_tracker", BallTracker),
                      ("smith_predictor", SmithPredictor),
                      ("radio_link", delay_line),
                      *((line, delay_line) for line in LATENCY_LINES
                        if has_subsystem(d, _path(line)))):
        assert isinstance(subsystem(d, _path(name)), cls), name
    link = subsystem(d, "radio_link")
    # A delay line of N steps holds N + 1 samples.
    assert (link.GetMyContextFromRoot(d.CreateDefaultContext())
            .get_discrete_state_vector().size()
            == size(Command) * (link_delay_steps(real_scenario) + 1))


@pytest.mark.parametrize("which", DIAGRAMS)
def test_diagram_connections(request, which):
    """Every input is wired as its conditions say, by port name, and each
    logger to its LOGGED port."""
    fixture, real, lines = DIAGRAMS[which]
    diagram = request.getfixturevalue(fixture)
    systems, expected = _expected_structure(diagram, real, lines)
    connections = _connections(diagram)
    wiring = {key: source for key, source in connections.items()
              if not key[0].endswith("_logger")}
    assert wiring == expected
    logged = _logged_in(systems)
    assert len(connections) == len(expected) + len(logged)
    for name in logged:
        assert connections[(f"{name}_logger", "data")] == \
            LOGGED_SOURCES[name], name
