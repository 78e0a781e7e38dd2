"""Tests of the batting diagram and of whole-maneuver runs."""

import dataclasses

import numpy as np
import pytest
from helpers import REFERENCE, eq31
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.primitives import DiscreteTimeDelay_
from scipy.integrate import solve_ivp

from quadbat_drake.control.smith_predictor import SmithPredictor
from quadbat_drake.diagram import (
    LOGGED,
    connections,
    has_subsystem,
    link_delay_steps,
    make_batting_diagram,
    subsystem,
)
from quadbat_drake.diagram import log_rate as log_rate_of
from quadbat_drake.estimators.ball_tracker import BallTracker
from quadbat_drake.estimators.perfect_ball_tracker import PerfectBallTracker
from quadbat_drake.estimators.quadrotor_state_estimator import (
    QuadrotorStateEstimator,
)
from quadbat_drake.metrics import (
    HOME_TOLERANCE,
    PAPER_TABLE_1,
    compute_metrics,
)
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    load_scenario,
    scenario_to_dict,
    thrust_band,
    variants,
    with_model_pinned,
    with_perfect_sensing,
)
from quadbat_drake.sensors.mocap_sensor import MocapSensor
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    IMPACT_VELOCITY_AFTER,
    Aim,
    BallEstimate,
    Command,
    Disturbance,
    Impact,
    Prediction,
    RestitutionEstimate,
    size,
)
from quadbat_drake.simulation import (
    BattingSimulation,
    end_time,
    simulate,
    with_case,
)
from quadbat_drake.world import draw_world, world_values

TABLE_2 = DEFAULT_SCENARIO_PATH.parent / "table2.yaml"
TABLE_2_VARIANTS = variants(TABLE_2)
PERFECT_SENSING = DEFAULT_SCENARIO_PATH.parent / "perfect_sensing.yaml"


def _with_controller(scenario, **changes):
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller,
                                                 **changes))


def _matched(scenario):
    """`scenario` in the world the controller believes: no uncertainty
    draw (the rigid-body world stays)."""
    return dataclasses.replace(scenario, uncertainty=dataclasses.replace(
        scenario.uncertainty, scale=0.0))


@pytest.fixture(scope="module")
def scenario():
    """The paper's experiment with the true state fed back, in the world
    the controller believes (the checks of the control strategy alone);
    real conditions and model error are tested below."""
    return _matched(load_scenario(PERFECT_SENSING))


@pytest.fixture(scope="module")
def simulation(scenario):
    return BattingSimulation(scenario)


@pytest.fixture(scope="module")
def diagram(simulation):
    return simulation.diagram


@pytest.fixture(scope="module")
def default_run(simulation):
    """The paper's experiment flown once, with its metrics."""
    result = simulation.fly()
    return result, compute_metrics(result)


@pytest.fixture(scope="module")
def real_scenario():
    """The default scenario: the paper's experiment in real flight
    conditions (mocap noise and latency, radio delay, Smith predictor, ball
    tracker in the loop)."""
    return load_scenario()


@pytest.fixture(scope="module")
def real_simulation(real_scenario):
    return BattingSimulation(real_scenario)


@pytest.fixture(scope="module")
def real_diagram(real_simulation):
    return real_simulation.diagram


@pytest.fixture(scope="module")
def real_run(real_simulation):
    """The default scenario flown once, with its metrics."""
    result = real_simulation.fly()
    return result, compute_metrics(result)


# --- structure --------------------------------------------------------------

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


# Systems other than the loggers, and every connection between them (input
# -> output, by name), of the two diagrams.
PERFECT_SYSTEMS = {"quadrotor", "ball", "true_state", "ball_tracker",
                   "restitution_estimator", "planner", "smith_predictor",
                   "lqr", "stabilizer"}
REAL_SYSTEMS = (PERFECT_SYSTEMS - {"true_state"}) | {"mocap", "estimator",
                                                     "radio_link"}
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
# are simulation.py's business, checked end to end by tests/test_delays.py.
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


# The system and port each LOGGED signal is taken from.
LOGGED_SOURCES = {
    "quadrotor_state": ("quadrotor", "state"),
    "rotor_thrusts": ("quadrotor", "rotor_thrusts"),
    "ball_state": ("ball", "state"), "impact": ("ball", "impact"),
    "reference": ("planner", "desired_state"),
    "feedforward": ("planner", "feedforward"),
    "command": ("lqr", "command"), "control": ("stabilizer", "control"),
    "estimated_state": ("estimator", "estimated_state"),
    "predicted_state": ("smith_predictor", "predicted_state"),
    "disturbance": ("smith_predictor", "disturbance"),
    "ball_estimate": ("ball_tracker", "ball_estimate"),
    "prediction": ("ball_tracker", "prediction"),
    "restitution": ("restitution_estimator", "restitution"),
    "aim": ("learner", "aim"),
}


def _logged_in(systems):
    """The LOGGED names whose system is among `systems`."""
    assert set(LOGGED_SOURCES) == set(LOGGED)
    return {name for name, (system, _) in LOGGED_SOURCES.items()
            if system in systems}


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


# --- the paper's experiment -------------------------------------------------

def test_perfect_sensing_bats_like_the_paper(default_run):
    """With the true state: one impact, aiming error within 5 cm, every
    final-state error within Table 1, and home again by the end.
    Measured: aiming error 1.1 cm; final-state errors at most 10 mm,
    0.003 m/s and 0.0001 rad; the bat 1.2 ms before the planned 1.18 s."""
    result, metrics = default_run
    assert Impact(result.impact).count == 1
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.05
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        assert abs(metrics["final_state_error"][key]) <= paper, key
    assert metrics["home_error"] <= HOME_TOLERANCE
    assert metrics["return_time"] is not None
    assert metrics["batting_time"] == pytest.approx(
        PAPER_TABLE_1["batting_time"], abs=0.02)


@pytest.mark.parametrize("variant", TABLE_2_VARIANTS)
def test_table_2_targets_are_hit(variant):
    """With the true state, in the world the controller believes, each
    Table 2 target is batted to within 10 cm."""
    metrics = compute_metrics(simulate(
        scenario=_matched(with_perfect_sensing(
            load_scenario(TABLE_2, variant=variant)))))
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.10


def test_four_table_2_variants_are_shipped():
    """The four targets x* = -1.0, -0.5, 0.5, 1.0 of Table 2, each the
    paper's experiment but for its target."""
    paper = scenario_to_dict(load_scenario())
    targets = []
    for variant in TABLE_2_VARIANTS:
        values = scenario_to_dict(load_scenario(TABLE_2, variant=variant))
        targets.append(values["batting"].pop("target"))
        paper["batting"].pop("target", None)
        assert values == paper, variant
    assert sorted(x for x, _, _ in targets) == [-1.0, -0.5, 0.5, 1.0]
    assert all((y, z) == (0.0, 0.6) for _, y, z in targets)


def test_drake_lqr_flies_the_same_maneuver(scenario, default_run):
    """Drake's finite-horizon LQR and the hand-written Riccati recursion
    give the same flight, here with the LQR linearised along the
    reference (Drake linearising TranslationalDynamics about it, the
    recursion using translational_model). Measured: 4e-15 largest
    difference of any quadrotor state; 1e-9 leaves room for rounding but
    not for a gain difference (which would show at 1e-4 and above)."""
    result, _ = default_run
    drake = simulate(scenario=_with_controller(scenario, lqr_solver="drake"))
    assert drake.logs["quadrotor_state"].shape == (
        result.logs["quadrotor_state"].shape)
    np.testing.assert_allclose(drake.logs["quadrotor_state"],
                               result.logs["quadrotor_state"], rtol=0,
                               atol=1e-9)
    assert Impact(drake.impact).count == 1


# --- reproducibility --------------------------------------------------------

def _assert_same_logs(a, b):
    assert a.logs.keys() == b.logs.keys()
    for name in a.logs:
        np.testing.assert_array_equal(a.logs[name], b.logs[name],
                                      err_msg=name)


def _assert_same_planner(a, b):
    """The planners' end states agree: events, replans and the plan."""
    for field in ("phase", "plan_time", "replan_time", "replans",
                  "return_time", "failure"):
        assert getattr(a, field) == getattr(b, field), field
    for field in ("time", "position", "normal", "phi", "theta"):
        np.testing.assert_array_equal(getattr(a.terminal, field),
                                      getattr(b.terminal, field),
                                      err_msg=field)


def test_runs_are_bit_identical(scenario, default_run):
    """A fresh diagram flies exactly the same run again."""
    result, _ = default_run
    again = simulate(scenario=scenario)
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)


def test_the_same_simulation_flies_again_bit_for_bit(simulation,
                                                     default_run):
    """Flying the built diagram and Simulator again gives the same result
    bit for bit: no state is kept outside the Context, and each flight
    starts with a new integrator."""
    result, _ = default_run
    again = simulation.fly()
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)
    assert again.planner.plan_time == result.planner.plan_time
    assert again.planner.return_time == result.planner.return_time


# --- the paper's gains ------------------------------------------------------

def test_paper_preset_misses(scenario):
    """Documents what the paper's Section 5.2 gains do here (not a tuning
    target): the cascade of the kp = 10, kd = 12 attitude loop and the LQR
    is unstable (paper-notes item 6), so the quadrotor tumbles before
    the bat (its failure), misses the ball, tilts past 90 degrees
    (measured: 2.08 rad, it flips) and ends far from home (measured:
    34 m)."""
    paper = simulate(scenario=_with_controller(scenario, preset="paper"))
    metrics = compute_metrics(paper)
    assert paper.scenario.controller.attitude_kp == 10.0
    assert paper.scenario.controller.attitude_kd == 12.0
    assert metrics["hit"] is False
    assert metrics["failure"].startswith("tumbled at t = ")
    assert metrics["max_tilt"] > 0.6
    assert metrics["home_error"] > 0.5


# --- logs -------------------------------------------------------------------

# Width of each LOGGED signal.
LOG_SIZES = {"quadrotor_state": 12, "rotor_thrusts": 4, "ball_state": 6,
             "impact": 12, "reference": 8, "feedforward": 7, "command": 7,
             "control": 4, "estimated_state": 12, "predicted_state": 12,
             "disturbance": size(Disturbance),
             "ball_estimate": size(BallEstimate),
             "prediction": size(Prediction),
             "restitution": size(RestitutionEstimate),
             "aim": size(Aim)}
RUNS = {"perfect": ("default_run", PERFECT_SYSTEMS),
        "real": ("real_run", REAL_SYSTEMS)}


def test_fixed_steps_fly_as_error_controlled_steps(scenario, default_run):
    """The default integrator, RK3 at fixed 2 ms steps, against Drake's
    error-controlled RK3 at accuracy 1e-7 on the same maneuver: the impact
    time within 1e-5 s, the batted velocity within 1e-3 m/s and the aiming
    error within 1 mm (measured: 4e-8 s, 2e-6 m/s, 3e-7 m)."""
    result, metrics = default_run
    fine = dataclasses.replace(scenario, simulation=dataclasses.replace(
        scenario.simulation, simulator=SimulatorConfig(
            integration_scheme="runge_kutta3", max_step_size=0.002,
            accuracy=1e-7, use_error_control=True)))
    reference = simulate(scenario=fine)
    assert Impact(reference.impact).time == pytest.approx(
        Impact(result.impact).time, abs=1e-5)
    np.testing.assert_allclose(reference.impact[IMPACT_VELOCITY_AFTER],
                               result.impact[IMPACT_VELOCITY_AFTER],
                               rtol=0, atol=1e-3)
    assert compute_metrics(reference)["aiming_error"]["norm"] == \
        pytest.approx(metrics["aiming_error"]["norm"], abs=1e-3)


@pytest.mark.parametrize("which", RUNS)
def test_logs_are_uniformly_sampled(request, which):
    """Each signal whose system is in the diagram is logged from 0 s to the
    end (the hover before the release and the duration after it) at its
    rate (simulation.log_rate, times in "time"; or its own, times in
    "<name>_time"), with its documented width."""
    fixture, systems = RUNS[which]
    result, _ = request.getfixturevalue(fixture)
    assert LOG_SIZES.keys() == LOGGED.keys()
    duration = end_time(result.scenario)
    assert duration == result.scenario.ball.release_time + \
        result.scenario.duration
    logs = result.logs
    present = _logged_in(systems)
    own_rate = {name for name in present if LOGGED[name][2] is not None}
    assert own_rate == {"prediction"}
    assert logs.keys() == present | {"time"} | {
        f"{name}_time" for name in own_rate}
    for name in present:
        rate = log_rate_of(name, result.scenario)
        t = logs[f"{name}_time" if name in own_rate else "time"]
        n = round(duration * rate) + 1
        assert t.shape == (n,), name
        assert t[0] == 0.0, name
        assert t[-1] == pytest.approx(duration), name
        np.testing.assert_allclose(np.diff(t), 1.0 / rate, rtol=1e-9,
                                   err_msg=name)
        assert logs[name].shape == (n, LOG_SIZES[name]), name


def test_logs_start_at_the_initial_state(default_run):
    """The first samples are the scenario's initial quadrotor state and
    the ball held at rest at its initial position (so logs[i] belongs
    with time[i]); it is there until the release and thrown then."""
    result, _ = default_run
    s = result.scenario
    np.testing.assert_array_equal(result.logs["quadrotor_state"][0, :3],
                                  s.quadrotor.initial_position)
    t, ball = result.logs["time"], result.logs["ball_state"]
    held = t <= s.ball.release_time
    np.testing.assert_array_equal(
        ball[held], np.tile([*s.ball.initial_position, 0.0, 0.0, 0.0],
                            (held.sum(), 1)))
    assert np.all(ball[~held][0, 3:5] != 0.0)


# --- real flight conditions -------------------------------------------------

@pytest.fixture(scope="module")
def matched_real_runs(real_scenario):
    """The default conditions in the world the controller believes, seeds
    0 to 4 (MATCHED_SEEDS): (result, metrics) of each."""
    matched = _matched(real_scenario)
    simulation = BattingSimulation(matched)
    runs = []
    for seed in MATCHED_SEEDS:
        result = simulation.fly(dataclasses.replace(matched, seed=seed))
        runs.append((result, compute_metrics(result)))
    return runs


MATCHED_SEEDS = range(5)


def test_real_conditions_bat_like_the_paper(real_scenario, real_diagram,
                                            matched_real_runs):
    """The default conditions (mocap noise 0.5 mm, 30 ms radio delay,
    Smith predictor on, ball tracker in the loop) in the world the
    controller believes, over the noise of five seeds: every one a hit at
    the planned T within 10 cm, and the median of each final-state error
    within Table 1 (one seed is one draw of the noise: the racket's y
    velocity at the bat, about 0.04 m/s, is 0.026 to 0.041 m/s over
    these seeds). Measured medians: aiming error 0.012 m; final-state
    errors 6 mm, 0.04 m/s and 0.001 rad at most."""
    s = real_scenario
    assert s.mocap.enabled
    assert s.mocap.position_noise == 0.0005
    assert s.link.delay == 0.03
    assert s.controller.smith_predictor
    assert isinstance(subsystem(real_diagram, "ground_station::ball_tracker"),
                      BallTracker)
    for result, metrics in matched_real_runs:
        assert metrics["hit"] is True
        assert "failure" not in metrics
        # The first impact is the bat, at the planned time (the batted ball
        # may then fall back onto the racket at home, under the target).
        assert Impact(result.impact).count >= 1
        assert metrics["batting_time"] == pytest.approx(
            result.planner.terminal.time - result.scenario.ball.release_time,
            abs=0.01)
        assert metrics["aiming_error"]["norm"] <= 0.10
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        assert np.median([abs(m["final_state_error"][key])
                          for _, m in matched_real_runs]) <= paper, key


def test_the_default_world_is_batted_and_identified(real_run):
    """The default scenario draws the world around its nominal values
    (uncertainty: seed 0 has a ball 3 % lighter with 12 % less drag, a
    centre of mass 3 mm off, rotors 5 % apart): still a hit within the
    0.15 m the 20-seed target allows the worst case, the drag identified
    within 5 % (for the model's ball mass) and the COR within 0.01 of
    the world's. Measured: aiming error 0.059 m, drag 1.2 % off, COR
    0.710 against 0.712 at the centre (the contact is off it)."""
    result, metrics = real_run
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.15
    world, model = result.world["ball"], result.scenario.ball
    equivalent = world["drag_coefficient"] * model.mass / world["mass"]
    assert metrics["identified"]["ball_drag_coefficient"] == pytest.approx(
        equivalent, rel=0.05)
    assert metrics["identified"]["restitution"] == pytest.approx(
        result.world["racket"]["restitution"], abs=0.01)


def test_real_planning_latency(real_scenario, real_run, default_run):
    """t_a is measured from the throw (ball.release_time, where the ball
    leaves its initial position): the tracker needs
    estimator.confirm_samples mocap frames before it predicts, so the
    first plan comes later than with the true ball state (at the
    release), but within the paper's 0.1 s. Measured: 0.06 s, the first
    planner tick after the ball estimate is valid."""
    result, metrics = real_run
    s = result.scenario
    np.testing.assert_array_equal(result.logs["ball_state"][0, :3],
                                  real_scenario.ball.initial_position)
    t_a = metrics["planning_latency"]
    assert t_a == result.planner.plan_time - s.ball.release_time
    assert s.estimator.confirm_samples / s.mocap.rate <= t_a
    assert t_a < PAPER_TABLE_1["planning_latency"]
    assert default_run[1]["planning_latency"] == pytest.approx(
        1.0 / s.link.rate)
    # On the planner's (link rate) tick grid.
    assert t_a * s.link.rate == pytest.approx(round(t_a * s.link.rate))
    # No trajectory is confirmed while the ball is held or at the throw;
    # one is when the plan is made.
    estimate, times = (result.logs["ball_estimate"],
                       result.logs["time"])
    valid = BallEstimate(estimate.T).valid
    assert not valid[times <= s.ball.release_time].any()
    assert valid[np.argmin(np.abs(times - result.planner.plan_time))] == 1.0


def test_real_runs_are_bit_identical(real_scenario, real_run):
    """With noise on, a fresh diagram with the same scenario and seed flies
    exactly the same run again."""
    result, _ = real_run
    again = simulate(scenario=real_scenario)
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)
    _assert_same_planner(again.planner, result.planner)


def _ball_flight_error(result):
    """Largest difference of the logged ball state, up to the first
    impact, from Eq. 31 (solve_ivp, tests/helpers.py) flown with the ball
    of `result.world` (the world drawn for the run)."""
    world = dataclasses.replace(result.scenario.ball, **result.world["ball"])
    t = result.logs["time"]
    # The sample at the release instant is logged before the release.
    before = (t < Impact(result.impact).time) & (t > world.release_time)
    x0 = np.concatenate([world.initial_position, world.initial_velocity])
    reference = solve_ivp(eq31(world), (world.release_time, t[before][-1]),
                          x0, t_eval=t[before], **REFERENCE).y.T
    return np.abs(result.logs["ball_state"][before] - reference).max()


def test_another_seed_changes_the_noise(real_scenario, real_run):
    """Another seed draws other mocap noise: the state estimates differ by
    noise-sized amounts already while hovering before the first plan
    (measured: up to 2.7 mm; the drawn quadrotors differ too). It draws
    another world as well (uncertainty.scale 1): the ball of each run
    flies Eq. 31 with its own world's drag coefficient and mass
    (result.world) from the same throw, to the integrator's accuracy
    (measured: 8e-11 m; bound 1e-8), which the other seed's ball misses
    by over 1 mm. The other seed still hits."""
    result, _ = real_run
    other = simulate(scenario=dataclasses.replace(
        real_scenario, seed=real_scenario.seed + 1))
    t = result.logs["time"]
    hover = t < result.planner.plan_time
    difference = np.abs(other.logs["estimated_state"][hover, :3]
                        - result.logs["estimated_state"][hover, :3]).max()
    assert 1e-4 < difference < 0.01
    assert other.world != result.world
    for run in (result, other):
        assert run.world == world_values(draw_world(run.scenario))
        assert _ball_flight_error(run) < 1e-8
    swapped = dataclasses.replace(other, world=result.world)
    assert _ball_flight_error(swapped) > 1e-3
    assert Impact(other.impact).count == 1


def test_one_real_simulation_flies_many_cases(real_scenario,
                                              real_simulation, real_run):
    """A campaign's worker builds the diagram once: after flying another
    throw, target and seed, the default case flies again bit for bit, and
    the other case equals a fresh diagram's run of it (the noise streams,
    delay lines, filters and tracker keep no state outside the Context)."""
    result, _ = real_run
    other = dataclasses.replace(
        real_scenario, seed=11,
        ball=dataclasses.replace(real_scenario.ball,
                                 initial_velocity=[1.45, 1.8, 5.55]),
        batting=dataclasses.replace(real_scenario.batting,
                                    target=[0.3, -0.2, 0.6]))
    flown = real_simulation.fly(other)
    _assert_same_logs(simulate(scenario=other), flown)
    assert flown.scenario.batting.target == [0.3, -0.2, 0.6]
    again = real_simulation.fly()
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)
    _assert_same_planner(again.planner, result.planner)


def test_one_diagram_flies_every_drawn_world(real_scenario):
    """With the world drawn from the seed (uncertainty.scale 1), the
    diagram a BattingSimulation built for seed 0 flies seed 1 in seed 1's
    world and then seed 0 again, each exactly (bit for bit) as a fresh
    BattingSimulation of its own scenario does, and each result's world is
    world_values(draw_world(its scenario)); the two worlds differ, and so
    do their logs (the test fails if seed 0 flew in seed 1's world). On
    the first 0.3 s of the default scenario's throw (no hover: the first
    plan, the ball's flight and the start of the manoeuvre), and on the
    Eq. 2 world and perfect sensing (their own plants and ball tracker);
    the COR, set at an impact, is BallPlant's test."""
    short = dataclasses.replace(real_scenario, duration=0.3,
                                ball=dataclasses.replace(real_scenario.ball,
                                                         release_time=0.0))
    for scenario in (short, _with_uncertainty(load_scenario(
            DEFAULT_SCENARIO_PATH.parent / "paper_world.yaml"), short),
            with_perfect_sensing(short)):
        seed_1 = dataclasses.replace(scenario, seed=1)
        simulation = BattingSimulation(scenario)
        built = simulation.diagram
        one = simulation.fly(seed_1)
        zero = simulation.fly(scenario)
        assert simulation.diagram is built
        for flown, fresh in ((one, BattingSimulation(seed_1).fly()),
                             (zero, BattingSimulation(scenario).fly())):
            _assert_same_logs(flown, fresh)
            np.testing.assert_array_equal(flown.impact, fresh.impact)
            assert flown.world == fresh.world == world_values(
                draw_world(flown.scenario))
        assert one.world != zero.world
        for name in ("quadrotor_state", "ball_state"):
            assert np.abs(one.logs[name] - zero.logs[name]).max() > 1e-5, \
                name


def _with_uncertainty(scenario, like):
    """`scenario` flown as `like` (its duration and ball), with `like`'s
    uncertainty (so that its seed draws a world)."""
    return dataclasses.replace(scenario, duration=like.duration,
                               ball=like.ball, uncertainty=like.uncertainty)


def test_another_world_flies_on_the_diagram_when_the_model_is_pinned(
        real_scenario):
    """A case that moves world values (a heavier quadrotor, a wind, a
    livelier racket) flies on a diagram built for the nominal world, as
    a fresh diagram of it does, when the model is pinned (a sensitivity
    row); with the model unset it would believe the moved values, and is
    refused naming the model. On the first 0.3 s of the throw."""
    short = dataclasses.replace(real_scenario, duration=0.3,
                                ball=dataclasses.replace(real_scenario.ball,
                                                         release_time=0.0))
    pinned = with_model_pinned(short)
    moved = dataclasses.replace(
        pinned,
        quadrotor=dataclasses.replace(pinned.quadrotor, mass=0.75,
                                      disturbance_force=[0.1, 0.0, 0.0]),
        racket=dataclasses.replace(pinned.racket, restitution=0.8))
    flown = BattingSimulation(pinned).fly(moved)
    _assert_same_logs(flown, simulate(scenario=moved))
    assert flown.world == world_values(draw_world(moved)) != world_values(
        draw_world(pinned))
    unpinned = dataclasses.replace(short, quadrotor=moved.quadrotor)
    with pytest.raises(ValueError, match="^model: the case believes"):
        BattingSimulation(short).fly(unpinned)


def test_a_case_that_needs_another_diagram_is_refused(real_scenario,
                                                      real_simulation):
    """Only the throw, the target, the seed and the world are set in the
    Context: a case that differs in anything else names the section, and
    one whose motors have no lag (a world value, but a state the diagram
    has) names the time constant; fly_shared builds such a case a
    diagram of its own instead."""
    other = dataclasses.replace(
        real_scenario, link=dataclasses.replace(real_scenario.link,
                                                delay=0.04))
    with pytest.raises(ValueError, match="^link: the case differs"):
        real_simulation.fly(other)
    pinned = with_model_pinned(real_scenario)
    no_lag = dataclasses.replace(pinned, quadrotor=dataclasses.replace(
        pinned.quadrotor, motor_time_constant_up=0.0,
        motor_time_constant_down=0.0))
    with pytest.raises(ValueError,
                       match="^quadrotor.motor_time_constant_up: the case"):
        with_case(pinned, no_lag)


@pytest.mark.parametrize("variant", TABLE_2_VARIANTS)
def test_table_2_targets_in_real_conditions(variant):
    """Under the default (real) conditions each Table 2 target is hit with
    each aiming-error component within 15 cm. Measured (x, y, z) m, seed 0:
    x* = -1.0: (0.030, 0.006, -0.013); -0.5: (0.021, 0.006, -0.006);
    0.5: (-0.001, 0.011, -0.002); 1.0: (-0.007, 0.005, -0.002)."""
    scenario = load_scenario(TABLE_2, variant=variant)
    assert scenario.mocap.enabled and scenario.link.delay > 0
    assert scenario.controller.smith_predictor
    metrics = compute_metrics(simulate(scenario=scenario))
    assert metrics["hit"] is True
    for key in ("x", "y", "z"):
        assert abs(metrics["aiming_error"][key]) <= 0.15, key


@pytest.mark.parametrize("which", RUNS)
def test_commands_are_finite_and_within_limits(request, which):
    """Throughout the run the LQR's command is finite with thrust in the
    band that leaves each rotor controller.thrust_margin of its range for
    the torques (1.2 to 22.8 N) and |phi_d|, |theta_d| <= max_tilt (derived
    from the band: 1.27 rad), and the stabiliser's control is finite.
    Measured: thrust 5.6 to 8.6 N, tilt up to 0.34 rad with the true
    state; 5.2 to 8.8 N, 0.35 rad in real conditions."""
    fixture, _ = RUNS[which]
    result, _ = request.getfixturevalue(fixture)
    command, control = result.logs["command"], result.logs["control"]
    assert np.isfinite(command).all()
    assert np.isfinite(control).all()
    scenario = result.scenario
    low, high = thrust_band(scenario.controller, scenario.quadrotor)
    assert (low, high) == pytest.approx((1.2, 22.8))
    assert scenario.controller.max_tilt == pytest.approx(
        np.arccos(scenario.quadrotor.mass * 9.81 / high), abs=1e-3)
    thrust = Command(command.T).U1
    assert (thrust >= low).all()
    assert (thrust <= high).all()
    assert (np.abs(command[:, COMMAND_ATTITUDE])
            <= scenario.controller.max_tilt).all()
