#!/usr/bin/env python3
"""Times the Simulator run of scenarios (default: the paper's experiment
and its perfect-sensing variant) and prints the real-time factors: median
over --runs runs after one warm-up run, on one pinned CPU core."""

import argparse
import os
import platform
import statistics
import sys
from importlib.metadata import version
from pathlib import Path

from quadbat_drake.outputs import replace_readme_block
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario
from quadbat_drake.simulation import make_batting_diagram, run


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
    diagram = make_batting_diagram(scenario)
    run(diagram, scenario)  # warm-up
    walls = [run(diagram, scenario).sim_wall_time for _ in range(runs)]
    median = statistics.median(walls)
    factor = scenario.duration / median
    return (f"{config.name}: {scenario.duration:.2f} s simulated, wall per "
            "run " + ", ".join(f"{w:.3f}" for w in walls) + f" s, median "
            f"{median:.3f} s -> {factor:.1f}x faster than real time"), factor


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, action="append",
                        help="scenario file (repeatable); default: the "
                        "paper's experiment and its perfect-sensing variant")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, got {args.runs}")
    configs = args.config or [DEFAULT_SCENARIO_PATH,
                              DEFAULT_SCENARIO_PATH.parent
                              / "perfect_sensing.yaml"]
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    lines = [f"machine: {cpu_name()}, {os.cpu_count()} cores (one used), "
             f"Python {platform.python_version()}, drake {version('drake')}"]
    lines += [measure(config, args.runs)[0] for config in configs]
    print("\n".join(lines))
    if args.update_readme:
        replace_readme_block("speed", "```\n" + "\n".join(lines) + "\n```")
    return 0


if __name__ == "__main__":
    sys.exit(main())
