#!/usr/bin/env python3
"""The speed floor of the batting diagram: its physics and its event
structure with trivial callbacks, timed on one pinned core (median of
--runs runs after a warm-up, each simulating the scenario's hover and
flight), so the real run's figure (scripts/benchmark.py) has something to
be measured against.

Three diagrams, each adding to the one before:
- Drake: the quadrotor as a MultibodyPlant body with four Propellers, its
  rotor lag a LinearSystem, the ball an AffineSystem (gravity, no drag),
  the radio and mocap delay lines and the project's loggers at their
  rates; no Python at all.
- + Python events: a trivial Python system (it copies a vector) for each
  of the project's Python systems with periodic events, at its rate and
  of its update kind: motion capture, state estimator, ball tracker and
  COR estimator at the mocap rate, planner, LQR and Smith predictor at
  the link rate, the stabiliser at its rate.
- + Python on the integrator's path: the ball's derivative as a trivial
  Python system, the one Python call the project makes at each
  derivative evaluation (the rotors' lag and gyroscopic torque are
  Drake's SymbolicVectorSystem, C++).
"""

import platform
import statistics
import sys
import time
from pathlib import Path
from importlib.metadata import version

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant, Propeller, PropellerInfo
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import (
    BasicVector,
    ContinuousStateIndex,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import (
    AffineSystem,
    ConstantVectorSource,
    DiscreteTimeDelay,
    LinearSystem,
    LogVectorOutput,
)

from quadbat_drake.cli import ScriptParser, check_count, pin_to_one_core
from quadbat_drake.diagram import (
    LOGGED,
    link_delay_steps,
    log_rate,
    mocap_latency_frames,
)
from quadbat_drake.plants.rigid_body_quadrotor import rotor_positions
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import GRAVITY, Scenario, load_scenario
from quadbat_drake.simulation import end_time

from docs_blocks import cpu_name, replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

DIAGRAMS = ("Drake", "+ Python events", "+ Python on the integrator's path")


class TrivialEvents(LeafSystem):
    """A periodic discrete or unrestricted update that copies its input
    into its state: the cost of a Python event and nothing else."""

    def __init__(self, name: str, rate: float, size: int,
                 unrestricted: bool):
        super().__init__()
        self.set_name(name)
        self._input = self.DeclareVectorInputPort("u", size)
        index = self.DeclareDiscreteState(size)
        self.DeclareStateOutputPort("y", index)
        if unrestricted:
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                1.0 / rate, 0.0, self._unrestricted)
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0,
                                                    self._discrete)

    def _discrete(self, context, discrete_state):
        discrete_state.set_value(self._input.Eval(context))

    def _unrestricted(self, context, state):
        state.get_mutable_discrete_state().set_value(
            self._input.Eval(context))


class TrivialDerivatives(LeafSystem):
    """Continuous states whose derivative is a Python call, x' = u - x,
    and whose output is the state (no Python call, as the project's
    plants)."""

    def __init__(self, name: str, initial):
        super().__init__()
        self.set_name(name)
        self._input = self.DeclareVectorInputPort("u", len(initial))
        self.DeclareContinuousState(BasicVector(initial))
        self.DeclareStateOutputPort("y", ContinuousStateIndex(0))

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetFromVector(
            self._input.Eval(context)
            - context.get_continuous_state_vector().value())


def make_floor_diagram(scenario: Scenario, level: int):
    """DIAGRAMS[level] for `scenario`'s vehicle, rates and loggers."""
    q, c = scenario.quadrotor, scenario.controller
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(0.0))
    body = plant.AddRigidBody("body", SpatialInertia.MakeFromCentralInertia(
        q.mass, np.zeros(3), RotationalInertia(*q.inertia)))
    plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(
        q.initial_position))
    plant.Finalize()
    k = q.yaw_moment_coefficient
    propellers = builder.AddNamedSystem("propellers", Propeller([
        PropellerInfo(body.index(), RigidTransform(p), 1.0, moment)
        for p, moment in zip(rotor_positions(q), [k, -k, k, -k])]))
    builder.Connect(plant.get_body_poses_output_port(),
                    propellers.get_body_poses_input_port())
    hover = np.full(4, hover_thrust(q) / 4)
    command = builder.AddNamedSystem("command", ConstantVectorSource(hover))
    ball_initial = [*scenario.ball.initial_position,
                    *scenario.ball.initial_velocity]
    tau = q.motor_time_constant_up
    rotors = builder.AddNamedSystem("rotors", LinearSystem(
        -np.eye(4) / tau, np.eye(4) / tau, np.eye(4), np.zeros((4, 4))))
    builder.Connect(propellers.get_spatial_forces_output_port(),
                    plant.get_applied_spatial_force_input_port())
    if level < 2:
        ball = builder.AddNamedSystem("ball", AffineSystem(
            np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]]),
            np.zeros((6, 0)), [0, 0, 0, 0, 0, -GRAVITY], np.eye(6),
            np.zeros((6, 0)), np.zeros(6)))
    else:
        ball = builder.AddSystem(TrivialDerivatives("ball", ball_initial))
        builder.Connect(ball.get_output_port(), ball.get_input_port())
    builder.Connect(command.get_output_port(), rotors.get_input_port())
    builder.Connect(rotors.get_output_port(),
                    propellers.get_command_input_port())
    # The delay lines and the loggers, as the project's.
    state = plant.get_state_output_port()
    mocap = 1.0 / scenario.mocap.rate
    builder.AddNamedSystem("mocap_latency_pose", DiscreteTimeDelay(
        mocap, max(mocap_latency_frames(scenario), 1), 13))
    builder.Connect(state, builder.GetSubsystemByName(
        "mocap_latency_pose").get_input_port())
    radio = builder.AddNamedSystem("radio_link", DiscreteTimeDelay(
        1.0 / c.stabilizer_rate, max(link_delay_steps(scenario), 1), 4))
    builder.Connect(rotors.get_output_port(), radio.get_input_port())
    for name in LOGGED:
        if name == "aim" and not scenario.juggling.enabled:
            continue
        source = state if name != "ball_state" else ball.get_output_port()
        LogVectorOutput(source, builder, 1.0 / log_rate(name, scenario))
    if level >= 1:
        for name, rate, unrestricted in (
                ("mocap", scenario.mocap.rate, True),
                ("estimator", scenario.mocap.rate, False),
                ("ball_tracker", scenario.mocap.rate, True),
                ("restitution_estimator", scenario.mocap.rate, True),
                ("planner", scenario.link.rate, True),
                ("lqr", scenario.link.rate, False),
                ("smith_predictor", scenario.link.rate, True),
                ("stabilizer", c.stabilizer_rate, False)):
            events = builder.AddSystem(TrivialEvents(name, rate, 13,
                                                     unrestricted))
            builder.Connect(state, events.get_input_port())
    return builder.Build()


class FloorFlight:
    """DIAGRAMS[level] of `scenario` on its own Simulator; fly() flies it
    from the start once and returns the wall time (s)."""

    def __init__(self, scenario: Scenario, level: int):
        self.scenario, self.level = scenario, level
        self.diagram = make_floor_diagram(scenario, level)
        self.simulator = Simulator(self.diagram)

    def fly(self) -> float:
        scenario, simulator = self.scenario, self.simulator
        context = simulator.get_mutable_context()
        context.SetTime(0.0)
        self.diagram.SetDefaultContext(context)
        if self.level < 2:  # the AffineSystem's default state is zero
            self.diagram.GetSubsystemByName(
                "ball").GetMyMutableContextFromRoot(
                    context).SetContinuousState(
                        [*scenario.ball.initial_position,
                         *scenario.ball.initial_velocity])
        ApplySimulatorConfig(scenario.simulation.simulator, simulator)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(end_time(scenario))
        return time.perf_counter() - start


def time_floor(scenario: Scenario, level: int, runs: int) -> str:
    """A line with the median wall time (s) of `runs` runs of
    DIAGRAMS[level] after a warm-up, and its real-time factor."""
    flight = FloorFlight(scenario, level)
    flight.fly()  # warm-up
    median = statistics.median(flight.fly() for _ in range(runs))
    simulated = end_time(scenario)
    return (f"{DIAGRAMS[level]}: {simulated:.2f} s simulated, median wall "
            f"{median:.3f} s -> {simulated / median:.1f}x faster than real "
            f"time")


def main(argv=None) -> int:
    parser = ScriptParser(prog="speed_floor.py",
                          description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_count(parser, "--runs", args.runs)
    scenario = load_scenario()
    pin_to_one_core()
    lines = [f"machine: {cpu_name()}, one core, Python "
             f"{platform.python_version()}, drake {version('drake')}"]
    lines += [time_floor(scenario, level, args.runs)
              for level in range(len(DIAGRAMS))]
    print("\n".join(lines))
    if args.update_docs:
        replace_docs_block("speed floor",
                           "```\n" + "\n".join(lines) + "\n```",
                           script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
