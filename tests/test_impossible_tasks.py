"""Physically impossible batting tasks are results, not crashes.

Each scenario below asks for something the quadrotor or the ball cannot
do. scripts/simulate_batting.py (run as a subprocess) must exit 0 and write
metrics.json with hit: false and a `failure` naming the reason in words;
the planner must have checked feasibility before committing (its
reference is the initial hover throughout, so nothing infeasible was ever
flown) and the quadrotor must keep hovering safely. The planner's own
failure paths are unit-tested in tests/test_batting_plan.py, and a
tilt limit too tight for any plan (controller.max_tilt = 0.01) in
tests/test_metrics.py; here the task itself is impossible, in whole runs
under the default (real) sensing.

Each run is the default hover before the throw (ball.release_time,
2 s) and 1.5 s of flight from it (the default throw crosses the plane at
1.18 s), about 3 s of computing with the interpreter start-up; every
time in metrics.json and in the failures counts from the release.
"""

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadbat_drake.scenario import Scenario
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    COMMAND_DERIVATIVES,
    BallEstimate,
    Command,
    Prediction,
    size,
)

SCRIPT = (Path(__file__).resolve().parents[1] / "scripts"
          / "simulate_batting.py")
DURATION = 1.5  # s of flight from the release
RELEASE = Scenario().ball.release_time  # s of hover before it (the default)
RUN = RELEASE + DURATION  # s of simulated time
HOVER_RADIUS = 0.05  # m, "a few cm" from the initial position
HOVER_TILT = 0.1  # rad. Measured: at most 8.5 mm and 0.013 rad, the start-up
# transient of the state estimator under mocap noise (blind: exactly 0)
NUMBER = r"-?\d+\.\d\d"
TIME = r"\d+\.\d\d"  # s from the release: the planner plans after it
# id -> (scenario YAML after "duration: 1.5", the failure it must report
# (a regular expression, matched in full), the ball's fate in the
# tracker: "unseen", "tracked" (a confirmed estimate, but never a
# crossing prediction) or "predicted" (a valid crossing prediction)).
TASKS = {
    # Rotors of 2.5 N (10 N in all, 1.5 times the hover thrust; the band
    # left by the 5 % thrust margin is 0.125 to 2.375 N each) cannot fling
    # the ball 2.4 m up in any of the flight times the planner tries
    # (batting.flight_time_range, 0.5 to 1.1 s): the least demanding plan
    # needs 10.4 N (measured), more than all four rotors at full thrust.
    "needs_more_thrust": (
        ("quadrotor:\n  max_rotor_thrust: 2.5\n"
         "batting:\n  target: [0.191, 0.522, 3.0]\n"),
        (rf"the reference needs {NUMBER} N of thrust and rotor thrusts from "
         rf"{NUMBER} to {NUMBER} N at t = {TIME} s \(band 0\.12 to 2\.38 N, "
         r"controller\.thrust_margin\)"),
        "predicted"),
    # 2.8 m sideways in 0.4 s (the only flight time allowed): the racket
    # would have to pitch 0.63 rad, past a max_tilt of 0.5 rad. (The
    # derived limit, ~1.27 rad, is where the thrust band's top just holds
    # the altitude; well before the racket faces that far sideways the
    # rotors run out of their band for the attitude torques, the thrust
    # failure.)
    "needs_more_tilt": (
        ("batting:\n  target: [3.0, 0.0, 0.6]\n"
         "  flight_time_range: [0.4, 0.4]\n"
         "controller:\n  max_tilt: 0.5\n"),
        (rf"the reference needs {NUMBER} rad of tilt at t = {TIME} s "
         r"\(limit controller\.max_tilt = 0\.50 rad\)"),
        "predicted"),
    # Thrown from 0.3 m at 1 m/s up: the apex is 0.35 m, below the
    # batting plane at 0.6 m.
    "never_descends_through_the_plane": (
        ("ball:\n  initial_position: [-1.5, -1.5, 0.3]\n"
         "  initial_velocity: [1.0, 1.0, 1.0]\n"),
        r"the ball does not descend through the batting plane",
        "tracked"),
    # Motion capture blind for the whole run (the hover before the throw
    # included: the blackout counts from the run's start): the quadrotor
    # flies on a
    # dead-reckoned estimate, so in the world the controller believes
    # (drawn, a draught or a centre-of-mass offset carries it off: seed 0
    # strays 9.6 cm in the 2 s).
    "ball_never_seen": (
        ("mocap:\n  faults:\n    blackout_start: 0.0\n"
         f"    blackout_duration: {RUN}\n"
         "uncertainty:\n  scale: 0.0\n"),
        r"the ball was never tracked",
        "unseen"),
    # Falling through the plane about 0.14 s after the throw.
    "batting_point_out_of_reach": (
        ("ball:\n  initial_position: [-0.6, -0.6, 0.75]\n"
         "  initial_velocity: [0.5, 0.5, -1.0]\n"),
        (rf"the batting point is out of reach in the time left \({NUMBER} s"
         r" for segment one, need 0\.2 s\)"),
        "predicted"),
    # 200 m in 0.5 to 1.1 s (batting.flight_time_range) through air: no
    # launch speed gets there.
    "target_cannot_be_reached": (
        "batting:\n  target: [200.0, 0.0, 0.6]\n",
        (r"the target cannot be reached: no velocity takes the ball from "
         r"\[-?\d+\.\d+, -?\d+\.\d+, 0\.6\] to \[200\.0, 0\.0, 0\.6\] in "
         r"0\.500 to 1\.100 s"),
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
    started with |phi|, |theta| <= HOVER_TILT, every command is finite,
    its thrust within the LQR's band (controller.thrust_margin of each
    rotor's range kept free at each end) and its attitude within max_tilt,
    with no rate or acceleration fed forward (hover); and the ball tracker
    saw the ball as stated."""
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
    assert metrics["release_time"] == RELEASE
    assert metrics["sim_time"] == RUN
    assert metrics["max_tilt"] <= HOVER_TILT
    assert metrics["home_error"] <= HOVER_RADIUS

    scenario = metrics["scenario"]
    start = np.asarray(scenario["quadrotor"]["initial_position"])
    max_thrust = 4 * scenario["quadrotor"]["max_rotor_thrust"]
    margin = scenario["controller"]["thrust_margin"]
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
        assert command.shape[1] == size(Command) == 7
        thrust = Command(command.T).U1
        assert ((margin * max_thrust <= thrust)
                & (thrust <= (1 - margin) * max_thrust)).all()
        assert (np.abs(command[:, COMMAND_ATTITUDE]) <= max_tilt).all()
        np.testing.assert_array_equal(command[:, COMMAND_DERIVATIVES], 0.0)
        estimate, prediction = log["ball_estimate"], log["prediction"]
    seen = (BallEstimate(estimate.T).valid == 1.0).any()
    predicted = (Prediction(prediction.T).valid == 1.0).any()
    assert (seen, predicted) == {"unseen": (False, False),
                                 "tracked": (True, False),
                                 "predicted": (True, True)}[fate]


def _plan_from_hover(text):
    """plan_batting 0.1 s after the release for the scenario `text`, from
    rest at the initial position, the ball's crossing predicted from its
    throw at ball.release_time (a failure's times count from it)."""
    from quadbat_drake.planning.batting_plan import plan_batting
    from quadbat_drake.plants.ball_model import predict_plane_crossing
    from quadbat_drake.scenario import scenario_from_yaml

    scenario = scenario_from_yaml(text)
    ball = scenario.ball
    crossing = predict_plane_crossing(ball.initial_position,
                                      ball.initial_velocity,
                                      scenario.batting.height, ball)
    start = np.zeros((5, 3))  # [p, v, a, jerk, snap]: at rest
    start[0] = scenario.quadrotor.initial_position
    release = ball.release_time
    crossing = dataclasses.replace(crossing, time=release + crossing.time)
    return plan_batting(scenario, time=release + 0.1, crossing=crossing,
                        start=start)


def test_thrust_task_is_impossible_only_for_its_weak_rotors():
    """The thrust task fails because of the rotors alone: the same target
    with the default 6 N rotors (24 N in all) gives a plan within the
    limits (peak effort at most 1) that bats hard upwards, while the weak
    rotors refuse it with the thrust-band reason, yet still hover (2.5 N
    each, 10 N in all, against a 6.67 N weight)."""
    from quadbat_drake.planning.batting_plan import PlanningFailure
    from quadbat_drake.scenario import GRAVITY

    weak = TASKS["needs_more_thrust"][0]
    text = "batting:" + weak.split("batting:")[1]
    terminal, _, choice = _plan_from_hover(text)
    assert terminal.racket_velocity[2] > 1.0  # m/s, a hard upward bat
    assert choice.effort <= 1.0
    with pytest.raises(PlanningFailure) as failure:
        _plan_from_hover(weak)
    assert re.fullmatch(TASKS["needs_more_thrust"][1], str(failure.value))
    assert 4 * 2.5 > Scenario().quadrotor.mass * GRAVITY


def test_tilt_task_is_impossible_only_for_its_tilt_limit():
    """The tilt task fails because of controller.max_tilt alone: without
    it (the derived limit, ~1.27 rad) the same 0.4 s flight is planned
    within the limits, its racket pitched past 0.5 rad."""
    text = TASKS["needs_more_tilt"][0].split("controller:")[0]
    terminal, _, choice = _plan_from_hover(text)
    assert choice.flight_time == pytest.approx(0.4)
    assert choice.effort <= 1.0
    assert max(abs(terminal.phi), abs(terminal.theta)) > 0.5
