#!/usr/bin/env python3
"""Times a Dask campaign of --cases envelope cases on 1 and 2 workers;
then, pinned to one CPU core, the Simulator run of scenarios (default: the
paper's experiment and its perfect-sensing variant) and prints the
real-time factors (median over --runs runs after one warm-up run); then
the batting planner (one plan_batting call, as at each plan and replan
inside the 50 Hz loop) on --plans envelope throws, and one ball tracker
frame with 3 and with 100 static markers; --profile adds where a default
run's time goes (each Python callback's calls and exclusive time per
call)."""

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from quadbat_drake.cli import (
    ScriptParser,
    add_scenario_options,
    check_count,
    pin_to_one_core,
    scenario_options,
)
from quadbat_drake.estimators.ball_tracker import BallTracker
from quadbat_drake.planning.batting_plan import (
    PlanningFailure,
    plan_batting,
)
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    Scenario,
    ScenarioError,
    load_scenario,
    load_task_scenario,
)
from quadbat_drake.sensors.mocap_sensor import MocapSensor
from quadbat_drake.simulation import BattingSimulation, end_time
from quadbat_drake.studies.campaign import fly_case, run_campaign
from quadbat_drake.studies.envelope import sample_case
from quadbat_drake.studies.runner import open_client

from docs_blocks import machine, replace_docs_block
from speed_floor import FloorFlight

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

PLAN_TIME = 0.08  # s after the throw: the tracker's first prediction


def measure(config: Path, scenario: Scenario, runs: int,
            floor: FloorFlight | None = None) -> tuple[str, float]:
    """(a line of results, real-time factor) for the `scenario` of one
    scenario file; with `floor`, each run is followed by a run of it and
    the line adds the median of the runs' walls over the floor's."""
    simulation = BattingSimulation(scenario)
    simulation.fly()  # warm-up
    walls, floors = [], []
    if floor is not None:
        floor.fly()
    for _ in range(runs):
        walls.append(simulation.fly().sim_wall_time)
        if floor is not None:
            floors.append(floor.fly())
    median = statistics.median(walls)
    simulated = end_time(scenario)  # the hover before the throw included
    factor = simulated / median
    line = (f"{config.name}: {simulated:.2f} s simulated, wall per "
            "run " + ", ".join(f"{w:.3f}" for w in walls) + f" s, median "
            f"{median:.3f} s -> {factor:.1f}x faster than real time")
    if floor is not None:
        ratio = statistics.median(w / f for w, f in zip(walls, floors))
        line += (f"; {ratio:.1f} times the wall of its structure in Drake "
                 "alone (speed_floor.py's first diagram, flown after each "
                 "run; the median of the pairs)")
    return line, factor


def time_plans(count: int) -> str:
    """A line with the wall time of plan_batting (first plan, from hover
    at PLAN_TIME, on the true crossing) over `count` envelope throws."""
    base = load_scenario(DEFAULT_SCENARIO_PATH)
    rng = np.random.default_rng(0)
    walls, refused = [], 0
    for _ in range(count):
        scenario = sample_case(base, rng)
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
            f"{np.percentile(ms, 90):.1f} ms, 99th percentile "
            f"{np.percentile(ms, 99):.1f} ms, worst {ms.max():.1f} ms")


def time_tracker(markers: int, frames: int = 400) -> float:
    """Mean wall time (ms) of one BallTracker frame, the paper's throw seen
    by the default mocap with `markers` static markers."""
    scenario = load_scenario(DEFAULT_SCENARIO_PATH)
    scenario.mocap.static_markers = markers
    sensor = MocapSensor(scenario.mocap)
    tracker = BallTracker(scenario.ball, scenario.batting.height,
                          scenario.mocap, scenario.estimator)
    ball = scenario.ball
    period = 1.0 / scenario.mocap.rate
    quadrotor = np.concatenate([scenario.quadrotor.initial_position,
                                np.zeros(9)])
    state = tracker.tracker_state(tracker.CreateDefaultContext())
    p, v = ball.initial_position, ball.initial_velocity
    wall = 0.0
    for k in range(frames):
        _, points = sensor.capture(k * period, quadrotor, [*p, *v])
        p, v = propagate(p, v, period, ball)
        begin = time.perf_counter()
        state = tracker.process_frame(state, points)
        wall += time.perf_counter() - begin
    return 1000 * wall / frames


def time_campaign(cases: int) -> list[str]:
    """Lines with a Dask campaign's cases per second on 1 and 2 workers
    (LocalCluster) over `cases` envelope cases of the default scenario,
    after each worker has flown a warm-up case (it imports Drake and builds
    its diagram: the start-up, timed apart), and the steady per-case
    overhead: the 1-worker wall per case less that of flying the same
    cases in this process, before and after it (the mean: this VM's
    speed drifts)."""
    base = load_scenario(DEFAULT_SCENARIO_PATH)
    fly_case(base, 0, cases)  # builds this process's diagram

    def in_process() -> float:  # s per case
        begin = time.perf_counter()
        for i in range(cases):
            fly_case(base, 0, i)
        return (time.perf_counter() - begin) / cases
    lines, walls = [], [in_process()]
    with tempfile.TemporaryDirectory() as scratch:
        for workers in (1, 2):
            begin = time.perf_counter()
            with open_client(workers) as client:
                run_campaign(client, base, seed=1, cases=workers,
                             directory=Path(scratch), config=Path("-"))
                start_up = time.perf_counter() - begin
                begin = time.perf_counter()
                run_campaign(client, base, seed=0, cases=cases,
                             directory=Path(scratch), config=Path("-"))
                wall = time.perf_counter() - begin
            lines.append(f"campaign of {cases} cases on {workers} "
                         f"worker(s): {cases / wall:.2f} cases/s (start-up "
                         f"and a first case per worker: {start_up:.1f} s)")
            if workers == 1:  # the same cases in this process after it
                walls.append(in_process())
                overhead = wall / cases - statistics.mean(walls)
    lines.append(f"in this process {1 / walls[0]:.2f} cases/s before the "
                 f"1-worker campaign, {1 / walls[1]:.2f} after it; per-case "
                 f"overhead of the campaign {1000 * overhead:.0f} ms (its "
                 "wall per case less the mean of the two)")
    return lines


class CallbackClock:
    """The exclusive wall time of every Python callback a diagram built
    while it is installed makes (a LeafSystem method handed to a Declare
    or Make call: outputs, events, witnesses, and the derivative and
    witness overrides of the project's systems): each call's time less
    that of the callbacks it evaluates through its input ports."""

    OVERRIDES = ("DoCalcTimeDerivatives", "DoGetWitnessFunctions")

    def __init__(self):
        self.costs = {}  # name -> [calls, seconds]
        self._stack = []
        self._restore = []

    def _wrap(self, name, callback):
        costs, stack = self.costs, self._stack
        entry = costs.setdefault(name, [0, 0.0])
        clock = time.perf_counter

        def timed(*args):
            stack.append(0.0)
            begin = clock()
            try:
                return callback(*args)
            finally:
                spent = clock() - begin
                nested = stack.pop()
                entry[0] += 1
                entry[1] += spent - nested
                if stack:
                    stack[-1] += spent
        return timed

    def __enter__(self):
        def declaring(original):
            def declare(system, *args, **kwargs):
                args = [self._wrap(f"{type(system).__name__}."
                                   f"{a.__func__.__name__}", a)
                        if isinstance(getattr(a, "__self__", None),
                                      LeafSystem) else a for a in args]
                return original(system, *args, **kwargs)
            return declare
        for name in dir(LeafSystem):
            if name.startswith(("Declare", "Make")):
                original = getattr(LeafSystem, name)
                setattr(LeafSystem, name, declaring(original))
                self._restore.append((LeafSystem, name, original))
        for cls in _project_systems():
            for name in self.OVERRIDES:
                if name in vars(cls):
                    original = vars(cls)[name]
                    setattr(cls, name, self._wrap(
                        f"{cls.__name__}.{name}", original))
                    self._restore.append((cls, name, original))
        return self

    def __exit__(self, *_):
        for owner, name, original in reversed(self._restore):
            setattr(owner, name, original)
        self._restore.clear()


def _project_systems():
    """The LeafSystem classes of the quadbat_drake package."""
    found, todo = [], [LeafSystem]
    while todo:
        for sub in todo.pop().__subclasses__():
            todo.append(sub)
            if sub.__module__.startswith("quadbat_drake."):
                found.append(sub)
    return found


def callback_costs(config: Path) -> str:
    """Where one run of `config` spends its time: each Python callback's
    calls, exclusive time per call and share of the run (CallbackClock,
    after a warm-up run), the rest being Drake's own stepping and its
    C++ systems, with the integrator's step and derivative counts."""
    scenario = load_scenario(config)
    clock = CallbackClock()
    with clock:
        simulation = BattingSimulation(scenario)
        simulation.fly()
        for entry in clock.costs.values():
            entry[:] = [0, 0.0]
        wall = simulation.fly().sim_wall_time
    integrator = simulation.simulator.get_integrator()
    python = sum(seconds for _, seconds in clock.costs.values())
    lines = [f"where a run of {config.name} goes ({wall:.2f} s, with the "
             f"clock on each callback; {integrator.get_num_steps_taken()} "
             f"integrator steps, {integrator.get_num_derivative_evaluations()}"
             f" derivative evaluations): Python callbacks {python:.2f} s, "
             f"Drake's stepping and C++ systems {wall - python:.2f} s"]
    lines += [f"  {100 * seconds / wall:4.1f} %  {name} ({calls} calls, "
              f"{1e6 * seconds / calls:.0f} us each)"
              for name, (calls, seconds) in sorted(
                  clock.costs.items(), key=lambda item: -item[1][1])
              if seconds >= 0.005 * wall]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = ScriptParser(prog="benchmark.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=None, multiple=True)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--plans", type=int, default=300)
    parser.add_argument("--cases", type=int, default=20,
                        help="cases of the campaign timing")
    parser.add_argument("--profile", action="store_true",
                        help="also print where a default run's time goes: "
                        "each Python callback's calls and time per call")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    for option, value in (("--runs", args.runs), ("--plans", args.plans),
                          ("--cases", args.cases)):
        check_count(parser, option, value)
    configs = args.config or [DEFAULT_SCENARIO_PATH,
                              DEFAULT_SCENARIO_PATH.parent
                              / "perfect_sensing.yaml"]
    try:
        scenarios = [load_task_scenario(
            config, juggling=False,
            instead="time it with benchmark_juggling.py",
            **scenario_options(args)) for config in configs]
    except ScenarioError as e:
        parser.error(str(e))
    lines = [f"machine: {machine()}"]
    # The campaign's workers first, on every core; the rest on one.
    lines += time_campaign(args.cases)
    pin_to_one_core()
    lines += [measure(config, scenario, args.runs, FloorFlight(scenario, 0)
                      if config == DEFAULT_SCENARIO_PATH else None)[0]
              for config, scenario in zip(configs, scenarios)]
    lines.append(time_plans(args.plans))
    few, many = time_tracker(3), time_tracker(100)
    lines.append(f"ball tracker, one frame: {few:.3f} ms with 3 static "
                 f"markers, {many:.3f} ms with 100 ({many / few:.1f}x)")
    if args.profile:
        lines.append(callback_costs(DEFAULT_SCENARIO_PATH))
    print("\n".join(lines))
    if args.update_docs:
        replace_docs_block("speed", "```\n" + "\n".join(lines) + "\n```",
                           script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
