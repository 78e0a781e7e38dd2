"""Fixtures shared by several test files: the plan of the shipped throw
from hover, and a record of the plan_batting calls the planner system
makes (the tests of plan_batting and of BattingPlanner)."""

import pytest

from helpers.batting_planner import CROSSING, HOVER_START, SCENARIO
from quadbat_drake.planning import batting_planner
from quadbat_drake.planning.batting_plan import PlanningFailure, plan_batting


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
    monkeypatch.setattr(batting_planner, "plan_batting", recording)
    return calls
