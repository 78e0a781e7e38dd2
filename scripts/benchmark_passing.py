#!/usr/bin/env python3
"""Times a passing flight beside a one-vehicle juggling flight, pinned to
one CPU core, taking turns: the first --seconds simulated s of each (the
hover before the throw included; the passing flight flown on past a
drop), --rounds rounds after a warm-up flight of each, each on a diagram
built once; prints each one's real-time factor (median of the rounds)
and the passing flight's over the juggling one's (the median of the
rounds' ratios); then flies passing.yaml (its own seed) to --plan-passes
passes on the same core and prints both vehicles' plans' compute
(median, 99th percentile, worst: the real-time tick's budget);
--update-docs writes docs/results.md's passing speed block."""

import platform
import statistics
import sys
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from quadbat_drake.cli import ScriptParser, check_count, pin_to_one_core
from quadbat_drake.juggling import with_bats
from quadbat_drake.passing import fly_passing, with_passes
from quadbat_drake.passing_diagram import (
    make_passing_diagram,
    set_passing_initial_conditions,
)
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario
from quadbat_drake.simulation import BattingSimulation

from docs_blocks import check_docs_blocks, cpu_name, replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md
SCENARIOS = DEFAULT_SCENARIO_PATH.parent


class PassingFlight:
    """passing.yaml's diagram and Simulator; fly(seconds) flies it from
    the start and returns the wall time (s) of the Simulator's run."""

    def __init__(self):
        self.scenario = with_passes(load_scenario(SCENARIOS / "passing.yaml"),
                                    1)
        self.diagram = make_passing_diagram(self.scenario)
        self.simulator = Simulator(self.diagram)

    def fly(self, seconds: float) -> float:
        context = self.simulator.get_mutable_context()
        context.SetTime(0.0)
        self.diagram.SetDefaultContext(context)
        set_passing_initial_conditions(self.diagram, context, self.scenario)
        config = self.scenario.simulation.simulator
        context.SetAccuracy(config.accuracy)
        ApplySimulatorConfig(config, self.simulator)
        self.simulator.Initialize()
        begin = time.perf_counter()
        self.simulator.AdvanceTo(seconds)
        return time.perf_counter() - begin


class JugglingFlight:
    """juggling.yaml's BattingSimulation; fly(seconds) as PassingFlight's."""

    def __init__(self):
        self.simulation = BattingSimulation(with_bats(
            load_scenario(SCENARIOS / "juggling.yaml"), 10))

    def fly(self, seconds: float) -> float:
        self.simulation.start()
        begin = time.perf_counter()
        self.simulation.advance(seconds)
        return time.perf_counter() - begin


def measure(seconds: float, rounds: int) -> str:
    """The lines of the passing and the juggling flights' real-time
    factors, flown in turns, and the median of the rounds' ratios."""
    flights = {"passing.yaml, two vehicles": PassingFlight(),
               "juggling.yaml, one vehicle": JugglingFlight()}
    walls = {name: [] for name in flights}
    for flight in flights.values():
        flight.fly(seconds)  # warm-up
    for _ in range(rounds):
        for name, flight in flights.items():
            walls[name].append(flight.fly(seconds))
    passing, juggling = walls.values()
    ratios = [b / a for a, b in zip(passing, juggling)]
    lines = [f"machine: {cpu_name()}, one core, Python "
             f"{platform.python_version()}, drake {version('drake')}"]
    lines += [f"{name}: {seconds:g} s simulated, median wall "
              f"{statistics.median(w):.3f} s -> "
              f"{seconds / statistics.median(w):.2f}x faster than real time"
              for name, w in walls.items()]
    lines.append(f"passing over juggling, real-time factor: "
                 f"{statistics.median(ratios):.2f} (median of {rounds} "
                 "rounds' ratios)")
    return "\n".join(lines)


def time_plans(passes: int) -> str:
    """The line of both vehicles' plan compute over one passing.yaml run
    to `passes` passes (or its first failure)."""
    run = fly_passing(load_scenario(SCENARIOS / "passing.yaml"),
                      passes=passes)
    ms = 1000 * np.concatenate([planner.compute
                                for planner in run.planners.values()])
    return (f"plans of both vehicles over one passing.yaml run "
            f"({run.passes} passes): {len(ms)} plans, median "
            f"{np.median(ms):.1f} ms, 99th percentile "
            f"{np.percentile(ms, 99):.1f} ms, worst {ms.max():.1f} ms")


def main(argv=None) -> int:
    parser = ScriptParser(prog="benchmark_passing.py",
                          description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0,
                        help="simulated s of each flight (2 to 60)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--plan-passes", type=int, default=20,
                        help="passes of the run whose plans are timed")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_count(parser, "--rounds", args.rounds)
    check_count(parser, "--plan-passes", args.plan_passes)
    if not 2.0 <= args.seconds <= 60.0:
        parser.error(f"--seconds: must be in [2, 60], got {args.seconds:g}")
    check_docs_blocks(parser, args, SCRIPT, "passing speed")
    pin_to_one_core()
    text = measure(args.seconds, args.rounds) + "\n" + time_plans(
        args.plan_passes)
    print(text)
    if args.update_docs:
        replace_docs_block("passing speed", "```\n" + text + "\n```",
                           script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
