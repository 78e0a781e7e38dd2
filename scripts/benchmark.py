#!/usr/bin/env python3
"""Times the Simulator run of scenarios (default: the paper's experiment
and its perfect-sensing variant) and prints the real-time factors: median
over --runs runs after one warm-up run, on one pinned CPU core; then
times the batting planner (one plan_batting call, as at each plan and
replan inside the 50 Hz loop) on --plans envelope throws, and one ball
tracker frame with 3 and with 100 static markers."""

import argparse
import os
import platform
import statistics
import sys
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np

from quadbat_drake.envelope import sample_case
from quadbat_drake.estimators.ball_tracker import BallTracker
from quadbat_drake.outputs import replace_readme_block
from quadbat_drake.planning.ball_flight import (
    predict_plane_crossing,
    propagate,
)
from quadbat_drake.planning.batting_planner import (
    PlanningFailure,
    plan_batting,
)
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario
from quadbat_drake.sensors.mocap_sensor import MocapSensor
from quadbat_drake.simulation import BattingSimulation, resolve

PLAN_TIME = 0.08  # s after the throw: the tracker's first prediction


def cpu_name() -> str:
    """The CPU model from /proc/cpuinfo, or what platform knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def measure(config: Path, runs: int) -> tuple[str, float]:
    """(a line of results, real-time factor) for one scenario file."""
    scenario = load_scenario(config)
    simulation = BattingSimulation(scenario)
    simulation.fly()  # warm-up
    walls = [simulation.fly().sim_wall_time for _ in range(runs)]
    median = statistics.median(walls)
    factor = scenario.duration / median
    return (f"{config.name}: {scenario.duration:.2f} s simulated, wall per "
            "run " + ", ".join(f"{w:.3f}" for w in walls) + f" s, median "
            f"{median:.3f} s -> {factor:.1f}x faster than real time"), factor


def time_plans(count: int) -> str:
    """A line with the wall time of plan_batting (first plan, from hover
    at PLAN_TIME, on the true crossing) over `count` envelope throws."""
    base = load_scenario(DEFAULT_SCENARIO_PATH)
    rng = np.random.default_rng(0)
    walls, refused = [], 0
    for _ in range(count):
        scenario = resolve(sample_case(base, rng))
        ball = scenario.ball
        crossing = predict_plane_crossing(
            ball.initial_position, ball.initial_velocity,
            scenario.batting.height, ball)
        q = scenario.quadrotor
        start = hover_reference(q.initial_position, 0.0,
                                q.mass).state_at(PLAN_TIME)
        begin = time.perf_counter()
        try:
            plan_batting(scenario, time=PLAN_TIME, start=start,
                         crossing=crossing)
        except PlanningFailure:
            refused += 1
        walls.append(time.perf_counter() - begin)
    ms = 1000 * np.array(walls)
    return (f"plan_batting on {count} envelope throws ({refused} refused): "
            f"median {np.median(ms):.1f} ms, 90th percentile "
            f"{np.percentile(ms, 90):.1f} ms, worst {ms.max():.1f} ms")


def time_tracker(markers: int, frames: int = 400) -> float:
    """Mean wall time (ms) of one BallTracker frame, the paper's throw seen
    by the default mocap with `markers` static markers."""
    scenario = load_scenario(DEFAULT_SCENARIO_PATH)
    scenario.mocap.static_markers = markers
    sensor, tracker = MocapSensor(scenario.mocap), BallTracker(scenario)
    ball = scenario.ball
    period = 1.0 / scenario.mocap.rate
    quadrotor = np.concatenate([scenario.quadrotor.initial_position,
                                np.zeros(9)])
    state = tracker.tracker_state(tracker.CreateDefaultContext())
    wall = 0.0
    for k in range(frames):
        p, v = propagate(ball.initial_position, ball.initial_velocity,
                         k * period, ball)
        _, points = sensor.capture(k * period, quadrotor, [*p, *v])
        begin = time.perf_counter()
        state = tracker.process_frame(state, points)
        wall += time.perf_counter() - begin
    return 1000 * wall / frames


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, action="append",
                        help="scenario file (repeatable); default: the "
                        "paper's experiment and its perfect-sensing variant")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--plans", type=int, default=50)
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args()
    if args.runs < 1 or args.plans < 1:
        parser.error(f"--runs and --plans must be at least 1, got "
                     f"{args.runs} and {args.plans}")
    configs = args.config or [DEFAULT_SCENARIO_PATH,
                              DEFAULT_SCENARIO_PATH.parent
                              / "perfect_sensing.yaml"]
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    lines = [f"machine: {cpu_name()}, {os.cpu_count()} cores (one used), "
             f"Python {platform.python_version()}, drake {version('drake')}"]
    lines += [measure(config, args.runs)[0] for config in configs]
    lines.append(time_plans(args.plans))
    few, many = time_tracker(3), time_tracker(100)
    lines.append(f"ball tracker, one frame: {few:.3f} ms with 3 static "
                 f"markers, {many:.3f} ms with 100 ({many / few:.1f}x)")
    print("\n".join(lines))
    if args.update_readme:
        replace_readme_block("speed", "```\n" + "\n".join(lines) + "\n```")
    return 0


if __name__ == "__main__":
    sys.exit(main())
