#!/usr/bin/env python3
"""Times one juggling run of --bats bats (default scenario, --seed),
pinned to one CPU core: its real-time factor, the bats it made, and its
memory (peak resident set, and the bytes its logs hold per simulated
second and per bat); --update-docs writes docs/results.md's block of that
bat count."""

import resource
import sys
from pathlib import Path

from quadbat_drake.cli import (
    ScriptParser,
    add_scenario_options,
    pin_to_one_core,
    scenario_options,
)
from quadbat_drake.juggling import juggle, with_bats
from quadbat_drake.scenario import ScenarioError, load_task_scenario
from quadbat_drake.seeds import JUGGLING_EVALUATION_FIRST_SEED

from docs_blocks import check_docs_blocks, machine, replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

CONFIG = Path(__file__).resolve().parents[1] / "quadbat_drake" / \
    "scenarios" / "juggling.yaml"


def _rss_mib() -> float:
    """Peak resident set size of this process so far (MiB; Linux: KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None) -> int:
    parser = ScriptParser(prog="benchmark_juggling.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=CONFIG)
    parser.add_argument("--bats", type=int, default=200)
    parser.add_argument("--seed", type=int,
                        default=JUGGLING_EVALUATION_FIRST_SEED)
    parser.add_argument("--update-docs", action="store_true",
                        help="docs/results.md's 'juggling speed BATS' block")
    args = parser.parse_args(argv)
    check_docs_blocks(parser, args, SCRIPT, f"juggling speed {args.bats}")
    try:
        scenario = load_task_scenario(
            args.config, juggling=True,
            instead="time it with benchmark.py",
            **scenario_options(args))
        scenario.seed = args.seed
        scenario = with_bats(scenario, args.bats)  # juggle.py's check
    except ScenarioError as e:
        parser.error(str(e))
    pin_to_one_core()
    before = _rss_mib()
    result, made, failure = juggle(scenario)
    peak = _rss_mib()
    sim_time = float(result.logs["time"][-1])
    log_bytes = sum(a.nbytes for a in result.logs.values())
    per_second = log_bytes / sim_time
    lines = [
        f"$ benchmark_juggling.py --bats {args.bats}",
        f"machine: {machine()}; one core",
        f"{args.config.name} seed {args.seed}: {made} of {args.bats} bats "
        f"({failure or 'all made'}), {sim_time:.1f} s simulated in "
        f"{result.sim_wall_time:.1f} s: real-time factor "
        f"{sim_time / result.sim_wall_time:.2f}",
        f"memory: peak RSS {peak:.0f} MiB ({before:.0f} MiB before the "
        f"run); logs {log_bytes / 2**20:.1f} MiB, "
        f"{per_second / 2**10:.1f} KiB per simulated s, "
        f"{per_second * sim_time / max(made, 1) / 2**10:.1f} KiB per bat"]
    print("\n".join(lines))
    if args.update_docs:
        replace_docs_block(f"juggling speed {args.bats}",
                           "```\n" + "\n".join(lines) + "\n```",
                           script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
