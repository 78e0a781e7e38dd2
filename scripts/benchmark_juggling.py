#!/usr/bin/env python3
"""Times one juggling run of --bats bats (default scenario, --seed), pinned
to one CPU core: its real-time factor, the bats it made, and its memory
(peak resident set, and the bytes its logs hold per simulated second and
per bat); beside it, in the same minutes, the default batting flight's
real-time factor just before and just after (each in a process of its
own, after a warm-up flight), and the juggling run's over their mean;
--update-docs writes docs/results.md's block of that bat count."""

import json
import resource
import subprocess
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
PEERS_SCRIPT = Path(__file__).resolve().parent / "benchmark_peers.py"


def _rss_mib() -> float:
    """Peak resident set size of this process so far (MiB; Linux: KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def batting_factor() -> float:
    """The default batting flight's real-time factor, flown in a process
    of its own (benchmark_peers.py's, so that this one's memory stays the
    juggling run's): its Simulator run after a warm-up flight."""
    proc = subprocess.run([sys.executable, str(PEERS_SCRIPT), "--ours"],
                          capture_output=True, text=True, check=True,
                          timeout=600)
    flight = json.loads(proc.stdout.strip().splitlines()[-1])
    return flight["simulated"] / flight["wall"]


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
    batting_before = batting_factor()
    before = _rss_mib()
    result, made, failure = juggle(scenario)
    peak = _rss_mib()
    batting_after = batting_factor()
    sim_time = float(result.logs["time"][-1])
    factor = sim_time / result.sim_wall_time
    log_bytes = sum(a.nbytes for a in result.logs.values())
    per_second = log_bytes / sim_time
    lines = [
        f"$ benchmark_juggling.py --bats {args.bats}",
        f"machine: {machine()}; one core",
        f"{args.config.name} seed {args.seed}: {made} of {args.bats} bats "
        f"({failure or 'all made'}), {sim_time:.1f} s simulated in "
        f"{result.sim_wall_time:.1f} s: real-time factor {factor:.2f}",
        f"the default batting flight just before and after: real-time "
        f"factor {batting_before:.2f} and {batting_after:.2f}; the juggling "
        f"run's over their mean: "
        f"{2 * factor / (batting_before + batting_after):.2f}",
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
