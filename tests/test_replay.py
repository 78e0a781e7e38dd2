"""The 3D replay: a standalone Meshcat page with the run's animation."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadbat_drake.replay import replay_html
from quadbat_drake.scenario import Scenario
from quadbat_drake.signals import BallState, QuadrotorState, size

REPO = Path(__file__).resolve().parents[1]


def _logs(duration: float) -> dict:
    """A quadrotor flying along x and a ball falling, logged at 100 Hz."""
    times = np.arange(0.0, duration + 1e-9, 0.01)
    quadrotor = np.zeros((len(times), size(QuadrotorState)))
    q = QuadrotorState(quadrotor.T)  # rows of the log, in place
    q.x, q.z, q.theta = 0.5 * times, 0.4, 0.1 * np.sin(times)
    ball = np.zeros((len(times), size(BallState)))
    BallState(ball.T).z = 2.0 - 0.5 * 9.81 * times**2
    return {"time": times, "quadrotor_state": quadrotor, "ball_state": ball}


def test_replay_page_is_standalone_and_holds_every_frame():
    """The page is one HTML document (no server needed: Meshcat's
    StaticHtml), and a run twice as long adds about as much animation
    data again, so the frames are really in it."""
    short = replay_html(_logs(1.0), Scenario())
    long = replay_html(_logs(2.0), Scenario())
    still = replay_html(_logs(0.05), Scenario())
    assert short.lstrip().lower().startswith(("<!doctype html", "<html"))
    per_second = len(long) - len(short)
    assert per_second > 0
    assert abs((len(short) - len(still)) - per_second) < 0.2 * per_second


def test_replay_script(tmp_path):
    """simulate_batting.py's output directory in, replay.html out; a
    directory without a run is a one-line error with exit code 2."""
    run = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "simulate_batting.py"),
         "--config", str(REPO / "quadbat_drake" / "scenarios"
                         / "perfect_sensing.yaml"),
         "--output-dir", str(tmp_path), "--no-plots"],
        capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    replay = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "replay_3d.py"),
         str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert replay.returncode == 0, replay.stderr
    assert (tmp_path / "replay.html").stat().st_size > 100_000
    empty = tmp_path / "empty"
    empty.mkdir()
    bad = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "replay_3d.py"), str(empty)],
        capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2
    lines = [line for line in bad.stderr.splitlines()
             if not line.startswith("INFO:drake")]
    assert len(lines) == 1
    assert lines[0] == (f"replay_3d.py: {empty}/metrics.json: cannot read "
                        "(No such file or directory)")


def _passing_logs(seconds: float) -> dict:
    """pass_ball.py's logs of both vehicles, `seconds` long: a copy of
    _logs' quadrotor each, b 2 m along x."""
    from quadbat_drake.passing_diagram import VEHICLES
    one = _logs(seconds)
    logs = {"time": one["time"], "ball_state": one["ball_state"]}
    for i, name in enumerate(VEHICLES):
        state = one["quadrotor_state"].copy()
        state[:, 0] += 2.0 * i
        logs[f"{name}_state"] = state
    return logs


def test_a_passing_run_replays_both_vehicles():
    """The logs of pass_ball.py (a state per vehicle) replay each
    vehicle: a second of them adds about twice the animation data of a
    second of one vehicle and the ball, less the ball's share; a
    vehicle's state missing is named."""
    from quadbat_drake.replay import check_replayable, replayed_vehicles
    logs = _passing_logs(1.0)
    assert replayed_vehicles(logs) == ("quadrotor_a", "quadrotor_b")
    assert replayed_vehicles(_logs(1.0)) == ("quadrotor",)
    check_replayable(logs)
    one = (len(replay_html(_logs(2.0), Scenario()))
           - len(replay_html(_logs(1.0), Scenario())))
    two = (len(replay_html(_passing_logs(2.0), Scenario()))
           - len(replay_html(logs, Scenario())))
    assert 1.3 * one < two < 2.0 * one
    del logs["quadrotor_b_state"]
    with pytest.raises(ValueError, match="quadrotor_b_state"):
        check_replayable(logs)
