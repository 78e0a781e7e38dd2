"""The batting diagram and one Simulator run of the whole maneuver."""

import copy
import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus
from pydrake.systems.primitives import DiscreteTimeDelay, LogVectorOutput

from quadbat_drake.control.attitude_stabilizer import PdAttitudeStabilizer
from quadbat_drake.control.finite_horizon_lqr import FiniteHorizonLqr
from quadbat_drake.control.smith_predictor import SmithPredictor
from quadbat_drake.estimators.ball_tracker import BallTracker
from quadbat_drake.estimators.perfect_ball_tracker import PerfectBallTracker
from quadbat_drake.estimators.quadrotor_state_estimator import (
    QuadrotorStateEstimator,
)
from quadbat_drake.estimators.restitution_estimator import (
    RestitutionEstimator,
)
from quadbat_drake.planning.batting_planner import BattingPlanner, PlannerState
from quadbat_drake.planning.juggling_learner import JugglingLearner
from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.plants.quadrotor import make_quadrotor
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import Scenario, believed, model_values
from quadbat_drake.sensors.mocap_sensor import MocapSensor, PointFrame
from quadbat_drake.signals import (
    Command,
    Impact,
    QuadrotorPose,
    size,
    zeros,
)
from quadbat_drake.world import DRAWN_FIELDS, draw_world, world_values

# Logged output ports: log name -> (system name, port name, log rate:
# None for simulation.log_rate, or the name of the simulation parameter
# that holds it). Entries whose system is not in the diagram (perfect
# sensing, no Smith predictor) are skipped.
LOGGED = {
    "quadrotor_state": ("quadrotor", "state", None),
    "rotor_thrusts": ("quadrotor", "rotor_thrusts", None),
    "ball_state": ("ball", "state", None),
    "impact": ("ball", "impact", None),
    "reference": ("planner", "desired_state", None),
    "feedforward": ("planner", "feedforward", None),
    "command": ("lqr", "command", None),
    "control": ("stabilizer", "control", None),
    "estimated_state": ("estimator", "estimated_state", None),
    "predicted_state": ("smith_predictor", "predicted_state", None),
    "disturbance": ("smith_predictor", "disturbance", None),
    "ball_estimate": ("ball_tracker", "ball_estimate", None),
    "prediction": ("ball_tracker", "prediction", "prediction_log_rate"),
    "restitution": ("restitution_estimator", "restitution", None),
    "aim": ("learner", "aim", None),
}


def log_rate(name: str, scenario: Scenario) -> float:
    """The rate (Hz) at which the LOGGED signal `name` is sampled."""
    return getattr(scenario.simulation, LOGGED[name][2] or "log_rate")


# Drake computes the discrete updates of one instant from the state before
# any of them, so a system that samples another at the same instants sees
# it one sample late. The delay lines below are shortened by those samples
# so that the configured delay is the delay end to end.


def link_delay_steps(scenario: Scenario) -> int:
    """Steps of the radio delay line (period 1/stabilizer_rate): the LQR's
    command reaches the stabiliser's output link.delay s after the LQR
    computed it, two of those samples being the link's and the
    stabiliser's own sampling."""
    return int(round(scenario.link.delay
                     * scenario.controller.stabilizer_rate)) - 2


def mocap_latency_frames(scenario: Scenario) -> int:
    """The mocap latency in whole frames: the age of the newest frame the
    estimator and the tracker can use."""
    return int(round(scenario.mocap.latency * scenario.mocap.rate))


def end_time(scenario: Scenario) -> float:
    """The simulated time (s) at which a run ends: the hover before the
    release (ball.release_time), then `duration`."""
    return scenario.ball.release_time + scenario.duration


def smith_delay(scenario: Scenario) -> float:
    """The Smith predictor's delay estimate (s): smith.delay, else the
    command's transport delay (at least the stabiliser's sampling)."""
    if scenario.smith.delay is not None:
        return scenario.smith.delay
    return max(scenario.link.delay, 1.0 / scenario.controller.stabilizer_rate)


# The blocks of the paper's test bed (Fig. 4), each added by one function:
# the world (the quadrotor and the ball), the motion-capture system, the
# ground station (estimator, ball tracker, planner, Smith predictor, LQR),
# the radio link and the on-board stabiliser. The diagram stays flat, so
# every system keeps its name (the logs and the tests find them by it).


def _add_world(builder, world):
    """The quadrotor and the ball plants of the drawn `world`
    (world.draw_world); returns both."""
    quadrotor = builder.AddNamedSystem(
        "quadrotor", make_quadrotor(world.quadrotor, world.racket))
    ball = builder.AddNamedSystem("ball", BallPlant(
        world.ball, world.racket,
        max_step=world.simulation.simulator.max_step_size))
    builder.Connect(quadrotor.GetOutputPort("state"),
                    ball.GetInputPort("quadrotor_state"))
    return quadrotor, ball


def _add_motion_capture(builder, scenario, quadrotor, ball):
    """The mocap sensor and its latency lines; returns the (quadrotor
    pose, points) output ports as the ground station receives them."""
    mocap = builder.AddNamedSystem(
        "mocap", MocapSensor(scenario.mocap, scenario.seed))
    builder.Connect(quadrotor.GetOutputPort("state"),
                    mocap.GetInputPort("quadrotor_state"))
    builder.Connect(ball.GetOutputPort("state"),
                    mocap.GetInputPort("ball_state"))
    pose, points = (mocap.GetOutputPort("quadrotor_pose"),
                    mocap.GetOutputPort("points"))
    # The sensor's capture is an unrestricted update, which Drake applies
    # before the discrete ones: the pose delay line latches the new frame
    # and the estimator, sampling the line, sees it one frame late (frames
    # - 1 steps, zero for one frame). The tracker and the point delay line
    # are unrestricted updates like the sensor's: each sees its input one
    # frame late (frames - 2 steps; none for one frame).
    frames = mocap_latency_frames(scenario)
    period = 1.0 / scenario.mocap.rate
    if frames > 0:
        pose_delay = builder.AddNamedSystem(
            "mocap_latency_pose",
            DiscreteTimeDelay(period, frames - 1, size(QuadrotorPose)))
        builder.Connect(pose, pose_delay.get_input_port())
        pose = pose_delay.get_output_port()
    if frames > 1:
        points_delay = builder.AddNamedSystem(
            "mocap_latency_points", DiscreteTimeDelay(
                period, frames - 2, AbstractValue.Make(
                    PointFrame(-1.0, np.zeros((0, 3))))))
        builder.Connect(points, points_delay.get_input_port())
        points = points_delay.get_output_port()
    return pose, points


def _add_estimators(builder, scenario, quadrotor, ball):
    """The state estimator and the ball tracker on the mocap frames; or,
    with mocap disabled, the true quadrotor state and the perfect ball
    tracker. Returns the (estimated state, ball estimate, prediction)
    output ports."""
    if not scenario.mocap.enabled:
        # The true ball: its state and the world's drag (ball.ball), as a
        # tracker that had identified it exactly would predict.
        perfect = builder.AddNamedSystem("ball_tracker", PerfectBallTracker(
            ball.ball, scenario.batting.height))
        builder.Connect(ball.GetOutputPort("state"),
                        perfect.GetInputPort("ball_state"))
        return (quadrotor.GetOutputPort("state"),
                perfect.GetOutputPort("ball_estimate"),
                perfect.GetOutputPort("prediction"))
    pose, points = _add_motion_capture(builder, scenario, quadrotor, ball)
    estimator = builder.AddNamedSystem("estimator", QuadrotorStateEstimator(
        scenario.quadrotor, scenario.mocap, scenario.estimator))
    builder.Connect(pose, estimator.GetInputPort("quadrotor_pose"))
    juggling = scenario.juggling
    tracker = builder.AddNamedSystem("ball_tracker", BallTracker(
        scenario.ball, scenario.batting.height, scenario.mocap,
        scenario.estimator,
        learn_drag=juggling.enabled and juggling.learning))
    builder.Connect(points, tracker.GetInputPort("points"))
    return (estimator.GetOutputPort("estimated_state"),
            tracker.GetOutputPort("ball_estimate"),
            tracker.GetOutputPort("prediction"))


def _add_restitution_estimator(builder, scenario, quadrotor_state,
                               ball_estimate):
    """The COR estimator, measuring each bat from the estimates; returns
    its `restitution` output port."""
    cor = builder.AddNamedSystem("restitution_estimator",
                                 RestitutionEstimator(
                                     scenario.racket, scenario.ball,
                                     scenario.mocap))
    builder.Connect(quadrotor_state, cor.GetInputPort("quadrotor_state"))
    builder.Connect(ball_estimate, cor.GetInputPort("ball_estimate"))
    return cor.GetOutputPort("restitution")


def _add_learner(builder, scenario, ball_estimate, prediction,
                 restitution, planner):
    """Juggling: the learner that aims the planner's next bat."""
    learner = builder.AddNamedSystem("learner", JugglingLearner(scenario))
    builder.Connect(ball_estimate, learner.GetInputPort("ball_estimate"))
    builder.Connect(prediction, learner.GetInputPort("prediction"))
    builder.Connect(restitution, learner.GetInputPort("restitution"))
    builder.Connect(learner.GetOutputPort("aim"),
                    planner.GetInputPort("aim"))


def _add_ground_station(builder, scenario, quadrotor, ball):
    """Estimators (the COR estimator on their outputs), planner, Smith
    predictor (if enabled) and LQR; returns the LQR's command output
    port."""
    estimated_state, ball_estimate, prediction = _add_estimators(
        builder, scenario, quadrotor, ball)
    restitution = _add_restitution_estimator(builder, scenario,
                                             estimated_state, ball_estimate)
    use_smith = scenario.controller.smith_predictor
    preview = smith_delay(scenario) if use_smith else 0.0
    planner = builder.AddNamedSystem("planner", BattingPlanner(
        scenario, preview=preview))
    builder.Connect(estimated_state, planner.GetInputPort("quadrotor_state"))
    builder.Connect(ball_estimate, planner.GetInputPort("ball_estimate"))
    builder.Connect(prediction, planner.GetInputPort("prediction"))
    if scenario.juggling.enabled:
        _add_learner(builder, scenario, ball_estimate, prediction,
                     restitution, planner)

    # A juggling bat is planned at most max_bat_interval s ahead.
    horizon = (scenario.juggling.max_bat_interval
               if scenario.juggling.enabled else scenario.duration)
    lqr = builder.AddNamedSystem("lqr", FiniteHorizonLqr(
        scenario.quadrotor, scenario.controller, rate=scenario.link.rate,
        max_horizon=min(horizon, scenario.duration), preview=preview))
    for port in ("reference", "feedforward", "time_to_go", "trajectory"):
        builder.Connect(planner.GetOutputPort(port), lqr.GetInputPort(port))
    if not use_smith:
        builder.Connect(estimated_state, lqr.GetInputPort("quadrotor_state"))
        return lqr.GetOutputPort("command")
    smith = scenario.smith
    predictor = builder.AddNamedSystem("smith_predictor", SmithPredictor(
        scenario.controller, rate=scenario.link.rate,
        mass=scenario.quadrotor.mass,
        delay=smith_delay(scenario),
        filter_time_constant=smith.filter_time_constant,
        disturbance_time_constant=smith.disturbance_time_constant,
        hold_while_maneuvering=smith.hold_disturbance_while_maneuvering,
        initial_state=np.concatenate(
            [scenario.quadrotor.initial_position, np.zeros(9)])))
    builder.Connect(estimated_state, predictor.GetInputPort("measured_state"))
    if builder.HasSubsystemNamed("estimator"):
        builder.Connect(
            builder.GetSubsystemByName("estimator").GetOutputPort(
                "measurement_time"),
            predictor.GetInputPort("measurement_time"))
    builder.Connect(lqr.GetOutputPort("command"),
                    predictor.GetInputPort("command"))
    builder.Connect(planner.GetOutputPort("reference"),
                    predictor.GetInputPort("reference"))
    builder.Connect(predictor.GetOutputPort("predicted_state"),
                    lqr.GetInputPort("quadrotor_state"))
    builder.Connect(predictor.GetOutputPort("disturbance"),
                    lqr.GetInputPort("disturbance"))
    builder.Connect(predictor.GetOutputPort("disturbance"),
                    planner.GetInputPort("disturbance"))
    return lqr.GetOutputPort("command")


def _add_radio_link(builder, scenario, command):
    """The link's transport delay (none at link.delay 0); returns the
    command output port as it arrives on board."""
    if scenario.link.delay == 0:
        return command
    link = builder.AddNamedSystem("radio_link", DiscreteTimeDelay(
        1.0 / scenario.controller.stabilizer_rate,
        link_delay_steps(scenario), size(Command)))
    builder.Connect(command, link.get_input_port())
    return link.get_output_port()


def _add_on_board(builder, scenario, command, quadrotor):
    """The attitude stabiliser, from the received command to the rotors."""
    stabilizer = builder.AddNamedSystem("stabilizer", PdAttitudeStabilizer(
        scenario.quadrotor, scenario.controller))
    builder.Connect(command, stabilizer.GetInputPort("command"))
    builder.Connect(quadrotor.GetOutputPort("state"),
                    stabilizer.GetInputPort("quadrotor_state"))
    builder.Connect(stabilizer.GetOutputPort("control"),
                    quadrotor.GetInputPort("control"))


def _add_loggers(builder, scenario):
    """A logger ("<name>_logger") on each port of LOGGED in the diagram."""
    for name, (system, port, _) in LOGGED.items():
        if not builder.HasSubsystemNamed(system):
            continue
        logger = LogVectorOutput(
            builder.GetSubsystemByName(system).GetOutputPort(port), builder,
            1.0 / log_rate(name, scenario))
        logger.set_name(f"{name}_logger")


def make_batting_diagram(scenario: Scenario) -> Diagram:
    """The whole experiment: the world (drawn around its nominal values,
    world.draw_world), motion capture, the ground station, the radio link
    and the on-board stabiliser, the last three on the model's values
    (scenario.believed), with a logger on each port of LOGGED (named
    "<name>_logger")."""
    builder = DiagramBuilder()
    quadrotor, ball = _add_world(builder, draw_world(scenario))
    model = believed(scenario)
    command = _add_ground_station(builder, model, quadrotor, ball)
    command = _add_radio_link(builder, model, command)
    _add_on_board(builder, model, command, quadrotor)
    _add_loggers(builder, scenario)
    diagram = builder.Build()
    diagram.set_name("batting")
    return diagram


def set_world(diagram: Diagram, context, world: Scenario) -> None:
    """The drawn values of `world` (world.draw_world) in the plants of
    `diagram` (and the perfect ball tracker's truth) in `context`."""
    quadrotor = diagram.GetSubsystemByName("quadrotor")
    quadrotor.set_world(quadrotor.GetMyMutableContextFromRoot(context),
                        world.quadrotor)
    ball = diagram.GetSubsystemByName("ball")
    ball.set_world(ball.GetMyMutableContextFromRoot(context), world.ball,
                   world.racket)
    tracker = diagram.GetSubsystemByName("ball_tracker")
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
    ball = diagram.GetSubsystemByName("ball")
    ball.set_initial_state(ball.GetMyMutableContextFromRoot(context),
                           scenario.ball.initial_position,
                           scenario.ball.initial_velocity)
    planner = diagram.GetSubsystemByName("planner")
    planner.set_target(planner.GetMyMutableContextFromRoot(context),
                       scenario.batting.target)
    if diagram.HasSubsystemNamed("mocap"):
        mocap = diagram.GetSubsystemByName("mocap")
        mocap.set_seed(mocap.GetMyMutableContextFromRoot(context),
                       scenario.seed)
    if diagram.HasSubsystemNamed("radio_link"):
        link = diagram.GetSubsystemByName("radio_link")
        hover = zeros(Command)
        hover.U1 = hover_thrust(believed(scenario).quadrotor)
        link.GetMyMutableContextFromRoot(context).SetDiscreteState(
            np.tile(hover[:], link_delay_steps(scenario) + 1))


@dataclass
class SimulationResult:
    """Logs (sampled at simulation.log_rate) and end state of one run."""
    scenario: Scenario  # the one flown
    world: dict  # the world drawn for it (world.world_values)
    logs: dict[str, np.ndarray]  # name -> (N, size); "time" -> (N,)
    planner: PlannerState  # at the end of the run
    impact: np.ndarray  # the ball's record of its first impact (the bat)
    sim_wall_time: float  # s, wall clock of Simulator.AdvanceTo alone
    # s, when the run diverged and stopped (the logs end before it; see
    # BattingSimulation.advance); None when it flew its whole duration
    diverged_at: float | None = None


def divergence_failure(time: float) -> str:
    """The `failure` of a run that diverged at `time` s from the release."""
    return f"the simulation diverged at t = {time:.3f} s"


# The monitor's answer at almost every step, made once: making it anew
# cost about 40 us a step, 5 % of a run.
_SUCCEEDED = EventStatus.Succeeded()


def _finite_state(context) -> bool:
    """Whether the quadrotor's and the ball's state (the diagram's whole
    continuous state) in the root `context` is finite."""
    return bool(np.isfinite(
        context.get_continuous_state_vector().CopyToVector()).all())


def make_simulator(diagram: Diagram, scenario: Scenario) -> Simulator:
    """A Simulator on `diagram` with simulation.simulator's settings,
    stopping at the first step that leaves the quadrotor's or the ball's
    state non-finite."""
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulation.simulator, simulator)
    simulator.set_monitor(lambda context: (
        _SUCCEEDED if _finite_state(context)
        else EventStatus.ReachedTermination(diagram, "non-finite state")))
    return simulator


def with_case(scenario: Scenario, case: Scenario) -> Scenario:
    """`scenario` with the case of `case`: its throw (ball initial
    position and velocity), target, seed and world (the values a world
    draws in its quadrotor, ball and racket sections, world.DRAWN_FIELDS,
    and its uncertainty). Raises ValueError when `case` differs from
    `scenario` in anything else, switches the motor lag on or off, or
    believes other values (model_values), which a diagram built for
    `scenario` could not fly."""
    def world(section, **throw):
        drawn = {name: copy.deepcopy(getattr(getattr(case, section), name))
                 for name in DRAWN_FIELDS[section]}
        return dataclasses.replace(getattr(scenario, section), **drawn,
                                   **throw)

    flown = dataclasses.replace(
        scenario, seed=case.seed, uncertainty=case.uncertainty,
        quadrotor=world("quadrotor"), racket=world("racket"),
        ball=world("ball",
                   initial_position=list(case.ball.initial_position),
                   initial_velocity=list(case.ball.initial_velocity)),
        batting=dataclasses.replace(scenario.batting,
                                    target=list(case.batting.target)))
    for section in dataclasses.fields(Scenario):
        name = section.name
        if getattr(case, name) != getattr(flown, name):
            raise ValueError(
                f"{name}: the case differs from the scenario the diagram "
                "was built for beyond its throw, target, seed and world")
    if ((case.quadrotor.motor_time_constant_up > 0)
            != (scenario.quadrotor.motor_time_constant_up > 0)):
        raise ValueError(
            "quadrotor.motor_time_constant_up: the case's motor lag is on "
            "where the diagram's is off, or off where it is on")
    if model_values(flown) != model_values(scenario):
        raise ValueError(
            "model: the case believes other values than the scenario the "
            "diagram was built for (pin model.* to fly another world)")
    return flown


class BattingSimulation:
    """The batting diagram and its Simulator, built once for a scenario
    and flown for any case of it: a throw, a target and a seed, and the
    world the seed draws, which are set in the Context (a campaign's
    workers build one each)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.world = world_values(draw_world(scenario))
        self.diagram = make_batting_diagram(scenario)
        self.simulator = make_simulator(self.diagram, scenario)

    def fly(self, case: Scenario | None = None) -> SimulationResult:
        """Flies the scenario, or the throw, target and seed of `case`
        (see with_case), from the default context: the hover before the
        release, then the scenario's duration."""
        scenario = self.start(case)
        start = time.perf_counter()
        diverged_at = self.advance(end_time(scenario))
        wall = time.perf_counter() - start
        return self.result(scenario, self.drain_logs(until=diverged_at),
                           wall, diverged_at)

    def advance(self, until: float) -> float | None:
        """Advances the flight to `until` s. Returns None, or the time (s)
        at which it diverged and stopped: the step that left the
        quadrotor's or the ball's state non-finite (the simulator's
        monitor), or the evaluation that raised on it (Drake's NaN check
        of the forces on the rigid body, a Python system's math on an
        infinite state; other errors propagate)."""
        context = self.simulator.get_context()
        try:
            self.simulator.AdvanceTo(until)
        except (RuntimeError, ArithmeticError, ValueError) as e:
            nan_force = isinstance(e, RuntimeError) and "NaN" in str(e)
            if not nan_force and _finite_state(context):
                raise
            return context.get_time()
        return None if _finite_state(context) else context.get_time()

    def start(self, case: Scenario | None = None) -> Scenario:
        """Sets up a flight of the scenario (or of `case`, see with_case)
        at time 0 from the default context; returns the scenario flown.
        Advance it with `simulator.AdvanceTo`."""
        scenario = (self.scenario if case is None
                    else with_case(self.scenario, case))
        self.world = world_values(draw_world(scenario))
        diagram, simulator = self.diagram, self.simulator
        context = simulator.get_mutable_context()
        context.SetTime(0.0)
        diagram.SetDefaultContext(context)
        set_initial_conditions(diagram, context, scenario)
        self.drain_logs()  # the logs are not part of the default context
        config = scenario.simulation.simulator
        # Also the witness isolation's tolerance for a fixed-step
        # integrator (Simulator::GetCurrentWitnessTimeIsolation).
        context.SetAccuracy(config.accuracy)
        # A new integrator: none of the previous case's step sizes.
        ApplySimulatorConfig(config, simulator)
        simulator.Initialize()
        return scenario

    def drain_logs(self, until: float | None = None) -> dict[str, np.ndarray]:
        """The samples logged since the last drain (those before `until`
        s, when given: a diverged run's), and the loggers emptied (a
        long run keeps no more than a drain's worth in Drake's logs):
        name -> (N, size), "time" -> (N,) (the logs at
        simulation.log_rate), "<name>_time" for the others."""
        context = self.simulator.get_context()
        logs = {}
        for name in LOGGED:
            if not self.diagram.HasSubsystemNamed(f"{name}_logger"):
                continue
            log = self.diagram.GetSubsystemByName(
                f"{name}_logger").FindMutableLog(context)
            times = log.sample_times().copy()
            keep = slice(None) if until is None else times < until
            logs["time" if LOGGED[name][2] is None else f"{name}_time"] = \
                times[keep]
            logs[name] = log.data().T[keep].copy()
            log.Clear()
        return logs

    def result(self, scenario: Scenario, logs: dict, wall: float,
               diverged_at: float | None = None) -> SimulationResult:
        """The SimulationResult of the flight now in the context, with
        its `logs`, `wall` s of AdvanceTo and the time it `diverged_at`
        (s, see advance)."""
        context = self.simulator.get_context()
        planner = self.diagram.GetSubsystemByName("planner")
        ball = self.diagram.GetSubsystemByName("ball")
        return SimulationResult(
            scenario=scenario, world=self.world, logs=logs,
            planner=planner.planner_state(
                planner.GetMyContextFromRoot(context)),
            impact=first_impact(
                logs["impact"],
                ball.impact_port.Eval(ball.GetMyContextFromRoot(context))),
            sim_wall_time=wall, diverged_at=diverged_at)


def first_impact(impact_log: np.ndarray, last: np.ndarray) -> np.ndarray:
    """The record of the first impact, the bat. The ball's `impact` output
    holds the last one, and the batted ball can fall back onto the racket
    (the target is above home); the first logged sample that shows an
    impact still holds the first."""
    if Impact(last).count <= 1:
        return last
    return impact_log[np.argmax(Impact(impact_log.T).count >= 1)]


def simulate(*, scenario: Scenario) -> SimulationResult:
    """Builds the batting diagram and flies the whole maneuver once."""
    return BattingSimulation(scenario).fly()


# This process's BattingSimulations, the last flown last (fly_shared).
_SHARED: list[BattingSimulation] = []
MAX_SHARED = 4  # a study flies a few scenario files, each many cases


def fly_shared(scenario: Scenario) -> SimulationResult:
    """Flies `scenario` on a diagram this process already built for a
    scenario of which it is a case (with_case: another throw, target,
    seed or world), else on a new one, kept for the next call: the same
    result as simulate(scenario=scenario), bit for bit, without a build
    per case."""
    for simulation in reversed(_SHARED):
        try:
            with_case(simulation.scenario, scenario)
        except ValueError:
            continue
        _SHARED.remove(simulation)
        break
    else:
        simulation = BattingSimulation(scenario)
        del _SHARED[:-MAX_SHARED + 1]
    _SHARED.append(simulation)
    return simulation.fly(scenario)
