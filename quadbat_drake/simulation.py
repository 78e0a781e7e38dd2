"""The batting diagram and one Simulator run of the whole maneuver."""

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from quadbat_drake.control.attitude_stabilizer import PdAttitudeStabilizer
from quadbat_drake.control.finite_horizon_lqr import FiniteHorizonLqr
from quadbat_drake.control.presets import resolve_gains
from quadbat_drake.planning.batting_planner import BattingPlanner, PlannerState
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.quadrotor_plant import QuadrotorPlant
from quadbat_drake.scenario import Scenario

# Logged output ports: log name -> (system name, port name).
LOGGED = {
    "quadrotor_state": ("quadrotor", "state"),
    "rotor_thrusts": ("quadrotor", "rotor_thrusts"),
    "ball_state": ("ball", "state"),
    "impact": ("ball", "impact"),
    "reference": ("planner", "reference"),
    "feedforward": ("planner", "feedforward"),
    "command": ("lqr", "command"),
    "control": ("stabilizer", "control"),
}


def resolve(scenario: Scenario) -> Scenario:
    """The scenario with every preset-derived value filled in."""
    return dataclasses.replace(
        scenario, controller=resolve_gains(scenario.controller))


def make_batting_diagram(scenario: Scenario) -> Diagram:
    """Plants, stabiliser, LQR and planner, with the true state fed back,
    and a logger on each port of LOGGED (named "<name>_logger")."""
    scenario = resolve(scenario)
    builder = DiagramBuilder()
    quadrotor = builder.AddNamedSystem(
        "quadrotor", QuadrotorPlant(scenario.quadrotor))
    ball = builder.AddNamedSystem(
        "ball", BallPlant(scenario.ball, scenario.racket))
    stabilizer = builder.AddNamedSystem("stabilizer", PdAttitudeStabilizer(
        scenario.quadrotor, scenario.controller))
    lqr = builder.AddNamedSystem("lqr", FiniteHorizonLqr(
        scenario.quadrotor, scenario.controller, rate=scenario.link.rate,
        max_horizon=scenario.duration))
    planner = builder.AddNamedSystem("planner", BattingPlanner(scenario))

    state = quadrotor.GetOutputPort("state")
    for system in (ball, stabilizer, lqr, planner):
        builder.Connect(state, system.GetInputPort("quadrotor_state"))
    builder.Connect(ball.GetOutputPort("state"),
                    planner.GetInputPort("ball_state"))
    for port in ("reference", "feedforward", "time_to_go"):
        builder.Connect(planner.GetOutputPort(port), lqr.GetInputPort(port))
    builder.Connect(lqr.GetOutputPort("command"),
                    stabilizer.GetInputPort("command"))
    builder.Connect(stabilizer.GetOutputPort("control"),
                    quadrotor.GetInputPort("control"))

    period = 1.0 / scenario.simulation.log_rate
    for name, (system, port) in LOGGED.items():
        logger = LogVectorOutput(
            builder.GetSubsystemByName(system).GetOutputPort(port), builder,
            period)
        logger.set_name(f"{name}_logger")
    diagram = builder.Build()
    diagram.set_name("batting")
    return diagram


@dataclass
class SimulationResult:
    """Logs (sampled at simulation.log_rate) and end state of one run."""
    scenario: Scenario  # resolved
    logs: dict[str, np.ndarray]  # name -> (N, size); "time" -> (N,)
    planner: PlannerState  # at the end of the run
    impact: np.ndarray  # the ball's impact record at the end
    sim_wall_time: float  # s, wall clock of Simulator.AdvanceTo alone


def make_simulator(diagram: Diagram, scenario: Scenario) -> Simulator:
    """A Simulator on `diagram` with the scenario's integrator settings:
    error-controlled RK3, because the impact is a witness function."""
    simulator = Simulator(diagram)
    config = SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=scenario.simulation.max_step,
        accuracy=scenario.simulation.integrator_accuracy,
        use_error_control=True,
        target_realtime_rate=0.0,
        publish_every_time_step=False)
    ApplySimulatorConfig(config, simulator)
    return simulator


def run(diagram: Diagram, scenario: Scenario,
        simulator: Simulator | None = None) -> SimulationResult:
    """Simulates `diagram` (from make_batting_diagram) for the scenario's
    duration from its default context."""
    scenario = resolve(scenario)
    if simulator is None:
        simulator = make_simulator(diagram, scenario)
    context = simulator.get_mutable_context()
    context.SetTime(0.0)
    diagram.SetDefaultContext(context)
    for name in LOGGED:  # the logs are not part of the default context
        diagram.GetSubsystemByName(f"{name}_logger").FindMutableLog(
            context).Clear()
    context.SetAccuracy(scenario.simulation.integrator_accuracy)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    wall = time.perf_counter() - start

    logs = {}
    for name in LOGGED:
        log = diagram.GetSubsystemByName(f"{name}_logger").FindLog(context)
        logs["time"] = log.sample_times().copy()
        logs[name] = log.data().T.copy()
    planner = diagram.GetSubsystemByName("planner")
    ball = diagram.GetSubsystemByName("ball")
    return SimulationResult(
        scenario=scenario, logs=logs,
        planner=planner.planner_state(
            planner.GetMyContextFromRoot(context)),
        impact=ball.impact_port.Eval(ball.GetMyContextFromRoot(context)),
        sim_wall_time=wall)


def simulate(*, scenario: Scenario) -> SimulationResult:
    """Builds the batting diagram and flies the whole maneuver once."""
    return run(make_batting_diagram(scenario), scenario)
