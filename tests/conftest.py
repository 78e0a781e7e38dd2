"""Fixtures shared by several test files: the plan of the shipped throw
from hover, and a record of the plan_batting calls the planner system
makes (the tests of plan_batting and of BattingPlanner); the scenario
with the true state fed back and the default scenario, each with its
simulation, its diagram and its run flown once (the tests of the batting
diagram and of whole runs)."""

import pytest

from helpers.batting_planner import CROSSING, HOVER_START, SCENARIO
from helpers.simulation import PERFECT_SENSING, _matched
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.planning import juggling_bats
from quadbat_drake.planning.batting_plan import PlanningFailure, plan_batting
from quadbat_drake.scenario import load_scenario
from quadbat_drake.simulation import BattingSimulation


@pytest.fixture(scope="module")
def plan():
    """(terminal, reference, choice) for the shipped throw from hover."""
    return plan_batting(SCENARIO, time=0.0, start=HOVER_START,
                        crossing=CROSSING)


@pytest.fixture
def attempts(monkeypatch):
    """Every plan_batting call the planner system makes, as (time, the
    PlanningFailure message or None)."""
    calls = []

    def recording(scenario, **kwargs):
        try:
            result = plan_batting(scenario, **kwargs)
        except PlanningFailure as failure:
            calls.append((kwargs["time"], str(failure)))
            raise
        calls.append((kwargs["time"], None))
        return result
    monkeypatch.setattr(juggling_bats, "plan_batting", recording)
    return calls


@pytest.fixture(scope="module")
def scenario():
    """The paper's experiment with the true state fed back, in the world
    the controller believes (the checks of the control strategy alone;
    real conditions and model error: test_simulation_real.py)."""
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
