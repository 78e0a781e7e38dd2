"""Tests of the batting diagram and of whole-maneuver runs."""

import dataclasses

import numpy as np
import pytest

from quadbat_drake.metrics import (
    HOME_TOLERANCE,
    PAPER_TABLE_1,
    compute_metrics,
)
from quadbat_drake.plants.ball_plant import IMPACT_COUNT
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    load_scenario,
    with_perfect_sensing,
)
from quadbat_drake.simulation import (
    LOGGED,
    make_batting_diagram,
    make_simulator,
    run,
    simulate,
)

TABLE_2_SCENARIOS = sorted(
    DEFAULT_SCENARIO_PATH.parent.glob("table2_target_x_*.yaml"))
PERFECT_SENSING = DEFAULT_SCENARIO_PATH.parent / "perfect_sensing.yaml"


def _with_controller(scenario, **changes):
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller,
                                                 **changes))


@pytest.fixture(scope="module")
def scenario():
    """The paper's experiment with the true state fed back (the checks of
    the control strategy alone); real conditions are tested below."""
    return load_scenario(PERFECT_SENSING)


@pytest.fixture(scope="module")
def diagram(scenario):
    return make_batting_diagram(scenario)


@pytest.fixture(scope="module")
def default_run(scenario, diagram):
    """The paper's experiment flown once, with its metrics."""
    result = run(diagram, scenario)
    return result, compute_metrics(result)


# --- structure --------------------------------------------------------------

def _connections(diagram):
    """{(input system, input port): (output system, output port)}, by
    name."""
    connections = {}
    for (isys, iport), (osys, oport) in diagram.connection_map().items():
        key = (isys.get_name(), isys.get_input_port(iport).get_name())
        connections[key] = (osys.get_name(),
                            osys.get_output_port(oport).get_name())
    return connections


def test_diagram_systems(diagram):
    """The diagram is "batting" and holds the plants, controllers, planner
    and one "<name>_logger" per LOGGED signal."""
    assert diagram.get_name() == "batting"
    names = {system.get_name() for system in diagram.GetSystems()}
    assert {"quadrotor", "ball", "stabilizer", "lqr", "planner"} <= names
    assert {f"{name}_logger" for name in LOGGED} <= names


def test_diagram_connections(diagram):
    """The control chain planner -> lqr -> stabilizer -> quadrotor, the
    ball's racket input and each logger are wired by port name."""
    connections = _connections(diagram)
    assert connections[("stabilizer", "command")] == ("lqr", "command")
    assert connections[("quadrotor", "control")] == ("stabilizer", "control")
    for port in ("reference", "feedforward", "time_to_go"):
        assert connections[("lqr", port)] == ("planner", port)
    # The racket is wherever the true quadrotor is.
    assert connections[("ball", "quadrotor_state")] == ("quadrotor", "state")
    for name, source in LOGGED.items():
        assert connections[(f"{name}_logger", "data")] == source


# --- the paper's experiment -------------------------------------------------

def test_perfect_sensing_bats_like_the_paper(default_run):
    """With the true state: one impact, aiming error within 5 cm, every
    final-state error within Table 1, and home again by the end."""
    result, metrics = default_run
    assert result.impact[IMPACT_COUNT] == 1
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.05
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        assert abs(metrics["final_state_error"][key]) <= paper, key
    assert metrics["home_error"] <= HOME_TOLERANCE
    assert metrics["return_time"] is not None
    assert metrics["batting_time"] == pytest.approx(
        PAPER_TABLE_1["batting_time"], abs=0.02)


@pytest.mark.parametrize("path", TABLE_2_SCENARIOS,
                         ids=[p.stem for p in TABLE_2_SCENARIOS])
def test_table_2_targets_are_hit(path):
    """With the true state, each Table 2 target is batted to within
    10 cm."""
    metrics = compute_metrics(simulate(
        scenario=with_perfect_sensing(load_scenario(path))))
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.10


def test_four_table_2_scenarios_are_shipped():
    """The four targets x* = -1.0, -0.5, 0.5, 1.0 of Table 2."""
    targets = sorted(load_scenario(p).batting.target[0]
                     for p in TABLE_2_SCENARIOS)
    assert targets == [-1.0, -0.5, 0.5, 1.0]


def test_drake_lqr_flies_the_same_maneuver(scenario, default_run):
    """Drake's finite-horizon LQR and the hand-written Riccati recursion
    give the same flight. Measured: 1.1e-13 largest difference of any
    quadrotor state; 1e-9 leaves room for rounding but not for a gain
    difference (which would show at 1e-4 and above)."""
    result, _ = default_run
    drake = simulate(scenario=_with_controller(scenario, lqr_solver="drake"))
    assert drake.logs["quadrotor_state"].shape == (
        result.logs["quadrotor_state"].shape)
    np.testing.assert_allclose(drake.logs["quadrotor_state"],
                               result.logs["quadrotor_state"], rtol=0,
                               atol=1e-9)
    assert drake.impact[IMPACT_COUNT] == 1


# --- reproducibility --------------------------------------------------------

def _assert_same_logs(a, b):
    assert a.logs.keys() == b.logs.keys()
    for name in a.logs:
        np.testing.assert_array_equal(a.logs[name], b.logs[name],
                                      err_msg=name)


def test_runs_are_bit_identical(scenario, default_run):
    """A fresh diagram flies exactly the same run again."""
    result, _ = default_run
    again = simulate(scenario=scenario)
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)


def test_second_simulator_on_the_same_diagram(scenario, diagram,
                                              default_run):
    """A second Simulator on the diagram already flown gives the same
    result: no state is kept outside the Context."""
    result, _ = default_run
    second = run(diagram, scenario)
    _assert_same_logs(result, second)
    np.testing.assert_array_equal(second.impact, result.impact)
    assert second.planner.plan_time == result.planner.plan_time
    assert second.planner.return_time == result.planner.return_time


def test_reused_simulator_starts_afresh(scenario, diagram, default_run):
    """Running one Simulator twice restarts from the default context with
    empty logs. (The Simulator's integrator keeps some step-size history,
    so the ball's path then differs at ~1e-12, not bit for bit.)"""
    result, _ = default_run
    simulator = make_simulator(diagram, scenario)
    run(diagram, scenario, simulator)
    again = run(diagram, scenario, simulator)
    assert again.logs.keys() == result.logs.keys()
    for name in result.logs:
        np.testing.assert_allclose(again.logs[name], result.logs[name],
                                   rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_array_equal(again.impact[IMPACT_COUNT], 1)


# --- the paper's gains ------------------------------------------------------

def test_paper_preset_misses(scenario):
    """Documents what the paper's Section 5.2 gains do here (not a tuning
    target): the cascade of the kp = 10, kd = 12 attitude loop and the LQR
    is unstable (paper-notes item 6), so the quadrotor misses the ball,
    tilts by ~0.86 rad (measured) and ends ~1 m from home."""
    paper = simulate(scenario=_with_controller(scenario, preset="paper"))
    metrics = compute_metrics(paper)
    assert paper.scenario.controller.attitude_kp == 10.0
    assert paper.scenario.controller.attitude_kd == 12.0
    assert metrics["hit"] is False
    assert metrics["failure"] == "the racket missed the ball"
    assert metrics["max_tilt"] > 0.6
    assert metrics["home_error"] > 0.5


# --- logs -------------------------------------------------------------------

def test_logs_are_uniformly_sampled(default_run):
    """Every signal is sampled at simulation.log_rate from 0 s to the end,
    with the documented sizes."""
    result, _ = default_run
    rate = result.scenario.simulation.log_rate
    assert rate >= 200.0
    logs = result.logs
    t = logs["time"]
    n = round(result.scenario.duration * rate) + 1
    assert t.shape == (n,)
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(result.scenario.duration)
    np.testing.assert_allclose(np.diff(t), 1.0 / rate, rtol=1e-9)
    assert logs["quadrotor_state"].shape == (n, 12)
    assert logs["ball_state"].shape == (n, 6)
    assert logs["reference"].shape == (n, 8)
    for name in LOGGED:
        assert logs[name].shape[0] == n, name


def test_logs_start_at_the_initial_state(default_run):
    """The first samples are the scenario's initial quadrotor and ball
    states (so logs[i] belongs with time[i])."""
    result, _ = default_run
    s = result.scenario
    np.testing.assert_array_equal(result.logs["quadrotor_state"][0, :3],
                                  s.quadrotor.initial_position)
    np.testing.assert_array_equal(result.logs["ball_state"][0],
                                  [*s.ball.initial_position,
                                   *s.ball.initial_velocity])
