"""A run that goes wrong is a result, never a traceback: a simulation
that diverges (through Drake's NaN check, a math error or a non-finite
state) or in which a system raises (a fault) stops with its logs up to
then and a `failure` naming what happened, in simulate(), the script
(exit 0, every output written), juggle() and a campaign case; a run past
its wall-time budget stops with that failure; a world drawn beyond the
bounds a file must keep is clipped to them."""

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from helpers import run_script

from quadbat_drake.juggling import juggle, juggling_metrics
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    GRAVITY,
    Scenario,
    load_scenario,
    scenario_from_yaml,
    validate,
)
from quadbat_drake.simulation import (
    MAX_MESSAGE,
    BattingSimulation,
    Stop,
    max_wall_time,
    simulate,
)
from quadbat_drake.studies import campaign
from quadbat_drake.world import draw_world

JUGGLING = DEFAULT_SCENARIO_PATH.with_name("juggling.yaml")

# Valid scenarios whose simulation diverges within a few steps, through
# each way a divergence shows: a world drawn at a million times the
# default deviations (the case) and motors with a 10 us lag,
# integrated at the 2 ms steps of RK3 (|1 - h/tau + ...| = 1.3e6 a step),
# on the rigid body (Drake's check raises "Spatial force applied on body
# body contains NaN") and on the Eq. 2 plant (math.cos of an infinite
# angle raises ValueError); a ball thrown at 1e200 m/s, whose drag
# overflows to a NaN state that raises nothing (the simulator's monitor
# stops the run). Each flies the default hover before the throw
# (ball.release_time): the quadrotor's cases diverge in it, from the start
# of the run (a failure time before the release, negative), the ball's
# from its release.
LAG = "quadrotor: {motor_time_constant_up: 1.0e-5, "
DIVERGING = {
    "absurd_uncertainty_scale": "duration: 0.5\nuncertainty: {scale: 1e6}\n",
    "rigid_body_nan_force": (
        "duration: 0.5\n" + LAG + "motor_time_constant_down: 1.0e-5}\n"),
    "eq2_math_error": (
        "duration: 0.5\n" + LAG + "motor_time_constant_down: 1.0e-5, "
        "dynamics: paper}\n"),
    "ball_nan_state": (
        "duration: 0.5\nball: {initial_velocity: [0.0, 0.0, 1.0e200]}\n"),
}
# the time in s from the release (negative: in the hover before it)
DIVERGED = re.compile(r"the simulation diverged at t = (-?\d+\.\d{3}) s")
RELEASE = Scenario().ball.release_time  # s, the default hover
# s of simulated time from which each case diverges: the run's start, or
# the release for the ball
DIVERGES_FROM = {case: RELEASE if case == "ball_nan_state" else 0.0
                 for case in DIVERGING}


def _assert_logs_before(logs, t):
    """Every sample logged before `t` s, the states finite, one at least
    (t = 0)."""
    assert len(logs["time"]) >= 1
    assert logs["time"].max() < t
    assert logs["prediction_time"].max(initial=0.0) < t
    for name in ("quadrotor_state", "ball_state"):
        assert len(logs[name]) == len(logs["time"])
        assert np.isfinite(logs[name]).all(), name


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("case", DIVERGING)
def test_diverging_run_is_a_result(case):
    """simulate() stops where the run diverged (within the first 50 ms of
    the run, or of the release for the ball: measured 2 to 8 ms) and
    returns the logs before it; compute_metrics gives that failure, its
    time from the release (ball.release_time), in valid JSON."""
    scenario = scenario_from_yaml(DIVERGING[case])
    assert scenario.ball.release_time == RELEASE > 0.0
    result = simulate(scenario=scenario)
    t = result.stopped.time
    assert result.stopped.fault is None
    assert 0 < t - DIVERGES_FROM[case] < 0.05
    _assert_logs_before(result.logs, t)
    metrics = compute_metrics(result)
    assert metrics["failure"] == result.stopped.failure(RELEASE) == (
        f"the simulation diverged at t = {t - RELEASE:.3f} s")
    assert metrics["hit"] is False
    json.dumps(metrics, allow_nan=False)


def test_diverging_run_exits_0_with_the_failure(tmp_path):
    """simulate_batting.py on a diverging run: exit code 0, no traceback,
    the failure printed and in metrics.json (its time from the release;
    log.npz's in simulated time), and log.npz of the samples before it."""
    config = tmp_path / "diverging.yaml"
    config.write_text(DIVERGING["absurd_uncertainty_scale"])
    out = tmp_path / "out"
    proc = run_script("simulate_batting.py", "--config", str(config),
                      "--output-dir", str(out), "--no-plots", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    match = DIVERGED.fullmatch(metrics["failure"])
    assert match, metrics["failure"]
    assert f"failure: {metrics['failure']}" in proc.stdout.splitlines()
    assert metrics["hit"] is False
    with np.load(out / "log.npz") as logs:
        _assert_logs_before(dict(logs),
                            RELEASE + float(match.group(1)) + 0.0005)


class _Raising:
    """Stands in for a Simulator: AdvanceTo raises `error`; the context is
    `simulator`'s."""

    def __init__(self, simulator, error):
        self._simulator, self._error = simulator, error

    def AdvanceTo(self, t):  # noqa: N802 -- Drake's name
        raise self._error

    def get_context(self):
        return self._simulator.get_context()


def test_every_error_in_a_flight_stops_it():
    """advance() takes for a divergence Drake's NaN error, or an error with
    the state non-finite; any other error, of any type, on a finite state,
    is a fault: a Stop naming where it was raised and what ("the
    simulator" when no system of the diagram is on its traceback, as for
    Drake's own checks) and its message's first line, cut short."""
    simulation = BattingSimulation(scenario_from_yaml("duration: 0.5\n"))
    simulation.start()
    simulator = simulation.simulator
    nan = RuntimeError("Spatial force applied on body body contains NaN.")
    simulation.simulator = _Raising(simulator, nan)
    assert simulation.advance(0.1) == Stop(0.0)
    for error, fault in (
            (RuntimeError("boom"), "the simulator raised RuntimeError: boom"),
            (ValueError("math domain error\ndetails"),
             "the simulator raised ValueError: math domain error"),
            (KeyError(), "the simulator raised KeyError"),
            (OverflowError("x" * 1000), "the simulator raised "
             "OverflowError: " + "x" * (MAX_MESSAGE - 3) + "...")):
        simulation.simulator = _Raising(simulator, error)
        assert simulation.advance(0.1) == Stop(0.0, fault)
    state = simulator.get_mutable_context().get_mutable_continuous_state()
    state.SetFromVector(np.full(state.size(), np.inf))
    assert simulation.advance(0.1) == Stop(0.0)  # the OverflowError, now


# A drag of a million times the ball's: the tracker's EKF goes singular in
# the hover (its first frames), a LinAlgError from numpy.
FAULTING = "ball: {drag_coefficient: 1.0e6}\n"
FAULT = re.compile(r"ground_station::ball_tracker raised LinAlgError: "
                   r"Singular matrix at t = (-?\d+\.\d{3}) s")


def test_a_fault_in_a_flight_is_a_result():
    """A system that raises in a flight (the ball tracker, here) ends it:
    simulate() returns the logs before the fault, and compute_metrics
    that failure, naming the system and the error, in valid JSON."""
    result = simulate(scenario=scenario_from_yaml(FAULTING))
    t = result.stopped.time
    assert result.stopped.fault.startswith("ground_station::ball_tracker")
    assert 0 < t < RELEASE
    _assert_logs_before(result.logs, t)
    metrics = compute_metrics(result)
    assert FAULT.fullmatch(metrics["failure"]), metrics["failure"]
    assert (metrics["hit"], metrics["success"]) == (False, False)
    json.dumps(metrics, allow_nan=False)


def test_a_run_stopped_before_its_first_sample_has_every_metric():
    """A run that stops at its first instant (a drawn world of 1e300
    times the deviations: non-finite at once) has no log samples: its
    metrics have a normal run's keys, None where the logs would say, and
    the failure; simulate_batting.py writes them, draws no figure, and
    exits 0."""
    faulted = scenario_from_yaml("uncertainty: {scale: 1.0e300}\n")
    result = simulate(scenario=faulted)
    assert result.stopped == Stop(0.0) and len(result.logs["time"]) == 0
    metrics = compute_metrics(result)
    normal = compute_metrics(simulate(scenario=scenario_from_yaml(
        "duration: 0.2\n")))
    assert list(metrics) == list(normal)
    assert metrics["failure"] == f"the simulation diverged at t = " \
        f"{-RELEASE:.3f} s"
    assert metrics["max_tilt"] is None and metrics["success"] is False
    json.dumps(metrics, allow_nan=False)


def test_a_faulting_run_exits_0_with_the_failure(tmp_path):
    """simulate_batting.py on a run whose tracker raises: exit code 0, no
    traceback, the failure printed and in metrics.json, every output
    written."""
    config = tmp_path / "faulting.yaml"
    config.write_text(FAULTING)
    proc = run_script("simulate_batting.py", "--config", str(config),
                      "--output-dir", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert FAULT.fullmatch(metrics["failure"]), metrics["failure"]
    assert f"failure: {metrics['failure']}" in proc.stdout
    for name in ("log.npz", "paths_3d.png", "position_history.png",
                 "speed_attitude.png"):
        assert (tmp_path / "out" / name).is_file(), name


def test_a_run_past_its_wall_time_budget_is_stopped_with_that_failure():
    """simulation.max_wall_time: a run still going after it (0.2 s here,
    for a 6 s run) stops at the step that ended past it, with the logs
    before it and a failure that says so; unset, the budget is 60 s and
    50 s per simulated second."""
    scenario = scenario_from_yaml("simulation: {max_wall_time: 0.2}\n")
    result = simulate(scenario=scenario)
    assert result.stopped is not None
    _assert_logs_before(result.logs, result.stopped.time)
    failure = compute_metrics(result)["failure"]
    assert re.fullmatch(r"the run took more than its wall-time budget "
                        r"\(0\.2 s, simulation\.max_wall_time\) at t = "
                        r"-?\d+\.\d{3} s", failure), failure
    assert max_wall_time(Scenario()) == 60.0 + 50.0 * (
        Scenario().ball.release_time + Scenario().duration)


def test_diverging_juggling_run_is_a_result():
    """juggle() stops at the divergence (in the hover before the throw,
    within 50 ms of the start) with no bat made and that failure, its
    time from the release; juggling_metrics keeps it."""
    base = load_scenario(JUGGLING)
    scenario = dataclasses.replace(base, quadrotor=dataclasses.replace(
        base.quadrotor, motor_time_constant_up=1e-5,
        motor_time_constant_down=1e-5))
    result, made, failure = juggle(scenario, bats=3)
    t = result.stopped.time
    assert 0 < t < 0.05
    release = scenario.ball.release_time
    assert release > 0.0
    assert (made, failure) == (0, result.stopped.failure(release))
    assert failure.startswith("the simulation diverged")
    _assert_logs_before(result.logs, t)
    metrics = juggling_metrics(result, made, failure)
    assert (metrics["consecutive_bats"], metrics["failure"]) == (0, failure)


def test_diverging_campaign_case_records_the_failure():
    """A campaign case that diverges is a record with that failure, not an
    error (it used to be "error: RuntimeError: Spatial force ...")."""
    base = scenario_from_yaml(DIVERGING["rigid_body_nan_force"])
    record = campaign.fly_case(base, 7, 4)
    assert record["error"] is None
    assert record["hit"] is False
    assert DIVERGED.fullmatch(record["failure"]), record["failure"]
    assert campaign.summarise([record])["failures"] == [record["failure"]]


def test_faulting_campaign_case_records_the_failure():
    """A campaign case whose Smith predictor raises (attitude gains of
    1e9: its model's math leaves the domain) is a record with that
    failure, not an error."""
    record = campaign.fly_case(scenario_from_yaml(
        "controller: {attitude_kp: 1.0e9, attitude_kd: 1.0e9}\n"), 7, 4)
    assert record["error"] is None
    assert (record["hit"], record["success"]) == (False, False)
    assert re.fullmatch(r"ground_station::smith_predictor raised "
                        r"ValueError: math domain error at t = "
                        r"-\d+\.\d{3} s", record["failure"]), \
        record["failure"]


def test_world_drawn_beyond_the_bounds_is_clipped_to_them():
    """The uncertainty's deviations in units are not bounded: drawn at
    0.2 m and 20 N, seed 0's centre of mass lies 0.30 m from the body
    origin and its wind is 10.9 N (measured unclipped), beyond what a file
    may set. world.py shortens both to the bounds, along their drawn
    directions, so the world validates; it tumbles in the hover (a
    failure whenever it happens)."""
    scenario = scenario_from_yaml(
        "duration: 0.5\n"
        "uncertainty: {center_of_mass_offset: 0.2, wind_force: 20.0}\n")
    world = draw_world(scenario)
    q = world.quadrotor
    unclipped = draw_world(dataclasses.replace(
        scenario, quadrotor=dataclasses.replace(
            scenario.quadrotor, arm_length=10.0, mass=10.0,
            max_rotor_thrust=60.0)))
    for vector, most in ((q.center_of_mass_offset, q.arm_length / 2),
                         (q.disturbance_force, q.mass * GRAVITY)):
        assert math.hypot(*vector) == pytest.approx(most, rel=1e-12)
    for clipped, drawn in (
            (q.center_of_mass_offset,
             unclipped.quadrotor.center_of_mass_offset),
            (q.disturbance_force, unclipped.quadrotor.disturbance_force)):
        assert math.hypot(*drawn) > 1.5 * math.hypot(*clipped)
        np.testing.assert_allclose(
            np.divide(clipped, math.hypot(*clipped)),
            np.divide(drawn, math.hypot(*drawn)), rtol=1e-12)
    validate(dataclasses.replace(world, uncertainty=dataclasses.replace(
        world.uncertainty, scale=0.0)))
    result = simulate(scenario=scenario)
    assert result.stopped is None
    assert compute_metrics(result)["failure"].startswith("tumbled at t = ")
