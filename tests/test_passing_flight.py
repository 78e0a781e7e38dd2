"""Two quadrotors passing a ball (quadbat_drake/passing.py): a run of
quadbat_drake/scenarios/passing.yaml (real sensing, 30 ms links, drawn
worlds; development seed 0) on the passing diagram, each bat planned by
its vehicle's own ground station, each keeping clear of the other's
plan: the ten passes asked for (docs/passing.md)."""

import numpy as np
import pytest

from quadbat_drake.passing import (
    PassingRun,
    _Watch,
    fly_passing,
    passing_metrics,
    with_passes,
)
from quadbat_drake.passing_diagram import VEHICLES
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_scenario,
)

PASSING = DEFAULT_SCENARIO_PATH.parent / "passing.yaml"


@pytest.fixture(scope="module")
def run() -> PassingRun:
    return fly_passing(load_scenario(PASSING), passes=10)


def test_a_run_ends_as_a_result_with_its_metrics(run):
    metrics = passing_metrics(run)
    assert metrics["success"] is True
    assert metrics["failure"] is run.failure is None
    assert metrics["consecutive_passes"] == run.passes == 10
    assert metrics["requested_passes"] == 10
    assert set(metrics["vehicles"]) == set(VEHICLES)
    for vehicle in metrics["vehicles"].values():
        assert set(vehicle) == {"max_tilt", "longest_rotor_saturation",
                                "planner_compute", "evasions", "world"}
        assert vehicle["planner_compute"]["count"] > 0
        assert vehicle["evasions"] == []  # the guard not tripped
    assert metrics["real_time_factor"] > 0


def test_the_vehicles_take_turns_and_each_pass_reaches_the_other(run):
    """a bats the throw about 1 s after it, then b and a take turns, a
    pass about every 1.1 s; each of the ten comes down within
    batting.aim_tolerance of the receiver's batting point
    (passing.batting_offset beyond its home), and is batted."""
    passes = passing_metrics(run)["passes"][:10]
    assert [p["passer"] for p in passes] == [*VEHICLES] * 5
    assert passes[0]["time"] == pytest.approx(1.0, abs=0.05)
    np.testing.assert_allclose(np.diff([p["time"] for p in passes]), 1.1,
                               atol=0.1)
    for p in passes:
        assert p["aim_error"] < run.scenario.batting.aim_tolerance
        assert p["received"]


def test_the_vehicles_keep_their_separation(run):
    metrics = passing_metrics(run)
    assert metrics["min_separation"] >= run.scenario.passing.min_separation


def test_each_planner_planned_the_ball_coming_to_it(run):
    """Both committed plans: a for the throw, b for a's pass."""
    for name in VEHICLES:
        assert run.planners[name].plan_time is not None, name


def test_a_run_without_motion_capture_flies_on_the_true_states():
    """No estimator, so no estimated states logged (before, the run
    looked their logger up and raised)."""
    outcome = fly_passing(load_scenario(
        PASSING, overrides=["mocap.enabled=false"]), passes=1)
    assert passing_metrics(outcome)["consecutive_passes"] == 1
    assert f"{VEHICLES[0]}_estimated_state" not in outcome.logs


def test_the_geometric_controller_passes_too():
    """Its bats are motion primitives (planning/motion_primitives.py),
    clear of the other's plan, each leaving a return home: seed 0's
    first four passes, each within batting.aim_tolerance of the
    receiver."""
    outcome = fly_passing(load_scenario(
        PASSING, overrides=["controller.kind=geometric"]), passes=4)
    metrics = passing_metrics(outcome)
    assert metrics["success"] is True
    assert metrics["consecutive_passes"] == 4
    assert metrics["scenario"]["controller"]["kind"] == "geometric"
    for p in metrics["passes"][:4]:
        assert p["aim_error"] < outcome.scenario.batting.aim_tolerance
    assert metrics["min_separation"] >= \
        outcome.scenario.passing.min_separation


def test_a_pass_count_is_checked():
    with pytest.raises(ScenarioError, match="passing.passes"):
        with_passes(load_scenario(PASSING), 0)


def _logs(a_x: float, ball_z: float = 1.5) -> dict:
    """One logged sample: vehicle a at x = a_x, b at its home (2, 0,
    0.4), the ball falling at 1 m/s at (1, 0, ball_z), no impact yet."""
    logs = {"time": np.array([2.5]), "impact": np.zeros((1, 13)),
            "ball_state": np.array([[1.0, 0.0, ball_z, 0.0, 0.0, -1.0]])}
    for name, x in zip(VEHICLES, (a_x, 2.0)):
        state = np.zeros((1, 12))
        state[0, :3] = [x, 0.0, 0.4]
        logs[f"{name}_state"] = state
    return logs


@pytest.mark.parametrize("a_x, ball_z, failure", [
    (0.0, 1.5, None),
    (1.1, 1.5, "the vehicles came 0.900 m apart at 0.50 s "
               "(passing.min_separation = 1 m)"),
    (0.0, 0.1, "the ball was dropped at 0.50 s"),
])
def test_the_watch_ends_a_run_at_a_breach_or_a_drop(a_x, ball_z, failure):
    watch = _Watch(load_scenario(PASSING))
    assert watch.update(_logs(a_x, ball_z)) is (failure is not None)
    assert watch.failure == failure


def test_the_watch_ends_a_diverged_run():
    logs = _logs(0.0)
    logs["quadrotor_b_state"][0, 2] = np.nan
    watch = _Watch(load_scenario(PASSING))
    assert watch.update(logs)
    assert watch.failure == "the simulation diverged at 0.50 s"
