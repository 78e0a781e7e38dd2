"""Physically impossible batting tasks are results, not crashes.

Each scenario below asks for something the quadrotor or the ball cannot
do. scripts/simulate_batting.py (run as a subprocess) must exit 0 and write
metrics.json with hit: false and a `failure` naming the reason in words;
the planner must have checked feasibility before committing (its
reference is the initial hover throughout, so nothing infeasible was ever
flown) and the quadrotor must keep hovering safely. The planner's own
failure paths are unit-tested in tests/test_batting_planner.py, and a
tilt limit too tight for any plan (controller.max_tilt = 0.01) in
tests/test_metrics.py; here the task itself is impossible, in whole runs
under the default (real) sensing.

Each run is 1.5 s of flight (the default throw crosses the plane at
1.18 s), about 1.5 s of computing with the interpreter start-up.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadbat_drake.estimators.ball_tracker import (
    ESTIMATE_VALID,
    PREDICTION_VALID,
)
from quadbat_drake.scenario import Scenario

SCRIPT = (Path(__file__).resolve().parents[1] / "scripts"
          / "simulate_batting.py")
DURATION = 1.5  # s
HOVER_RADIUS = 0.05  # m, "a few cm" from the initial position
HOVER_TILT = 0.1  # rad. Measured: at most 14 mm and 0.029 rad, the start-up
# transient of the state estimator under mocap noise (blind: exactly 0)
NUMBER = r"-?\d+\.\d\d"
# id -> (scenario YAML after "duration: 1.5", the failure it must report
# (a regular expression, matched in full), the ball's fate in the
# tracker: "unseen", "tracked" (a confirmed estimate, but never a
# crossing prediction) or "predicted" (a valid crossing prediction)).
TASKS = {
    # 10 N in all (1.5 times the hover thrust) cannot fling the ball 3.4 m
    # up in 0.6 s.
    "needs_more_thrust": (
        ("quadrotor:\n  max_rotor_thrust: 2.5\n"
         "batting:\n  target: [0.191, 0.522, 4.0]\n  flight_time: 0.6\n"),
        (rf"the reference needs {NUMBER} N of thrust at t = {NUMBER} s "
         r"\(limit 10\.00 N\)"),
        "predicted"),
    # 2.8 m sideways in 0.3 s: the racket would have to face sideways.
    "needs_more_tilt": (
        "batting:\n  target: [3.0, 0.0, 0.6]\n  flight_time: 0.3\n",
        (rf"the reference needs {NUMBER} rad of tilt at t = {NUMBER} s "
         r"\(limit controller\.max_tilt = 0\.75 rad\)"),
        "predicted"),
    # Thrown from 0.3 m at 1 m/s up: the apex is 0.35 m, below the
    # batting plane at 0.6 m.
    "never_descends_through_the_plane": (
        ("ball:\n  initial_position: [-1.5, -1.5, 0.3]\n"
         "  initial_velocity: [1.0, 1.0, 1.0]\n"),
        r"the ball does not descend through the batting plane",
        "tracked"),
    # Motion capture blind for the whole run.
    "ball_never_seen": (
        ("mocap:\n  faults:\n    blackout_start: 0.0\n"
         f"    blackout_duration: {DURATION}\n"),
        r"the ball was never tracked",
        "unseen"),
    # Falling through the plane about 0.14 s after the throw.
    "batting_point_out_of_reach": (
        ("ball:\n  initial_position: [-0.6, -0.6, 0.75]\n"
         "  initial_velocity: [0.5, 0.5, -1.0]\n"),
        (rf"the batting point is out of reach in the time left \({NUMBER} s"
         r" for segment one, need 0\.2 s\)"),
        "predicted"),
    # 200 m in 0.8 s through air: no launch speed gets there.
    "target_cannot_be_reached": (
        "batting:\n  target: [200.0, 0.0, 0.6]\n",
        (r"the target cannot be reached: no velocity takes the ball from "
         r"\[-?\d+\.\d+, -?\d+\.\d+, 0\.6\] to \[200\.0, 0\.0, 0\.6\] in "
         r"0\.800 s"),
        "predicted"),
    # A target 2.4 m above the plane on a path whose apex is 0.3 m above
    # it. (Before the fix this raised brentq's ValueError inside the
    # planner's update, and the run crashed with exit code 1.)
    "target_above_the_apex": (
        "batting:\n  target: [0.0, 0.0, 3.0]\n  apex_height: 0.3\n",
        (r"the target cannot be reached: no path from the batting point to "
         r"the target has its apex as low as 0\.3 m above the batting point"),
        "predicted"),
}


@pytest.mark.parametrize("task", TASKS)
def test_impossible_task_is_a_result(tmp_path, task):
    """Exit 0, no stderr; metrics.json: hit false, the failure in words,
    and no batting metric (nothing was committed); the summary table ends
    with the same failure; log.npz: the reference is the initial hover
    throughout, the quadrotor stays within HOVER_RADIUS of where it
    started with |phi|, |theta| <= HOVER_TILT, every command is finite and
    within the limits; and the ball tracker saw the ball as stated."""
    text, failure, fate = TASKS[task]
    config = tmp_path / f"{task}.yaml"
    config.write_text(f"duration: {DURATION}\n{text}")
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--config", str(config),
         "--output-dir", str(out), "--no-plots"], check=False,
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["hit"] is False
    assert re.fullmatch(failure, metrics["failure"]), metrics["failure"]
    lines = proc.stdout.splitlines()
    assert lines[-2] == f"failure: {metrics['failure']}"
    assert lines[-1] == f"outputs in {out}/"
    for key in ("planning_latency", "batting_time", "final_state_error",
                "return_time", "return_start_latency", "racket_offset"):
        assert metrics[key] is None, key
    assert metrics["aiming_error"] == {"x": None, "y": None, "z": None,
                                       "norm": None}
    assert metrics["sim_time"] == DURATION
    assert metrics["max_tilt"] <= HOVER_TILT
    assert metrics["home_error"] <= HOVER_RADIUS

    scenario = metrics["scenario"]
    start = np.asarray(scenario["quadrotor"]["initial_position"])
    max_thrust = 4 * scenario["quadrotor"]["max_rotor_thrust"]
    max_tilt = scenario["controller"]["max_tilt"]
    with np.load(out / "log.npz") as log:
        hover = [start[0], 0.0, start[1], 0.0, start[2], 0.0, 0.0, 0.0]
        np.testing.assert_array_equal(
            log["reference"], np.tile(hover, (len(log["time"]), 1)))
        q = log["quadrotor_state"]
        assert np.isfinite(q).all()
        assert np.linalg.norm(q[:, :3] - start, axis=1).max() \
            <= HOVER_RADIUS
        assert np.abs(q[:, 3:5]).max() <= HOVER_TILT
        command = log["command"]
        assert np.isfinite(command).all()
        assert ((0 <= command[:, 0]) & (command[:, 0] <= max_thrust)).all()
        assert (np.abs(command[:, 1:]) <= max_tilt).all()
        estimate, prediction = log["ball_estimate"], log["prediction"]
    seen = (estimate[:, ESTIMATE_VALID] == 1.0).any()
    predicted = (prediction[:, PREDICTION_VALID] == 1.0).any()
    assert (seen, predicted) == {"unseen": (False, False),
                                 "tracked": (True, False),
                                 "predicted": (True, True)}[fate]


def test_thrust_task_is_impossible_only_for_its_weak_rotors():
    """The thrust task fails because of the rotors alone: the same target
    with the default 6 N rotors (24 N in all) gives a feasible plan, and
    the weak rotors still hover (2.5 N each, 10 N in all, against a
    6.67 N weight)."""
    from quadbat_drake.planning.ball_flight import predict_plane_crossing
    from quadbat_drake.planning.batting_planner import plan_batting
    from quadbat_drake.scenario import GRAVITY, scenario_from_yaml
    from quadbat_drake.simulation import resolve

    text = TASKS["needs_more_thrust"][0].split("batting:")[1]
    scenario = resolve(scenario_from_yaml("batting:" + text))
    ball = scenario.ball
    crossing = predict_plane_crossing(ball.initial_position,
                                      ball.initial_velocity,
                                      scenario.batting.height, ball)
    start = np.asarray(scenario.quadrotor.initial_position)
    terminal, _ = plan_batting(scenario, time=0.1, crossing=crossing,
                               start=(start, np.zeros(3), np.zeros(3)))
    assert terminal.racket_velocity[2] > 1.0  # m/s, a hard upward bat
    assert 4 * 2.5 > Scenario().quadrotor.mass * GRAVITY
