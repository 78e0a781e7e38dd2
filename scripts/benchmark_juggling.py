#!/usr/bin/env python3
"""Times one juggling run of --bats bats (default scenario, --seed), pinned
to one CPU core: its real-time factor, the bats it made, and its memory
(peak resident set, and the bytes its logs hold per simulated second and
per bat); beside it, in the same minutes, the default batting flight's
real-time factor before the run, after every --every simulated s of it
and after it (each in a process of its own, after a warm-up flight), and
the median over the run's stretches of each stretch's factor over the
mean of the two flights around it; --update-docs writes
docs/results.md's block of that bat count."""

import json
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np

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


class Interleaved:
    """The juggling run in stretches of `every` simulated s, a default
    batting flight (batting_factor) between each two: each stretch's
    real-time factor over the mean of the flights just before and after
    it."""

    def __init__(self, every: float):
        self.every = every
        self.batting = []  # real-time factors, in the order flown
        self.ratios = []
        self._start = (0.0, 0.0)  # (t, wall) where the stretch began

    def between(self, t: float, wall: float) -> None:
        """juggle()'s hook: ends a stretch every `every` s."""
        if t - self._start[0] >= self.every:
            self.close(t, wall)

    def close(self, t: float, wall: float) -> None:
        """Ends the stretch at (t, wall): flies the flight after it."""
        t0, wall0 = self._start
        if t > t0 and wall > wall0:
            self.batting.append(batting_factor())
            around = 0.5 * (self.batting[-2] + self.batting[-1])
            self.ratios.append((t - t0) / (wall - wall0) / around)
        self._start = (t, wall)

    def median_ratio(self) -> float:
        """The median of the stretches' ratios."""
        return float(np.median(self.ratios))


def main(argv=None) -> int:
    parser = ScriptParser(prog="benchmark_juggling.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=CONFIG)
    parser.add_argument("--bats", type=int, default=200)
    parser.add_argument("--seed", type=int,
                        default=JUGGLING_EVALUATION_FIRST_SEED)
    parser.add_argument("--every", type=float, default=30.0,
                        help="simulated s of juggling between two default "
                             "batting flights (default 30)")
    parser.add_argument("--update-docs", action="store_true",
                        help="docs/results.md's 'juggling speed BATS' block")
    args = parser.parse_args(argv)
    if not args.every > 0:
        parser.error(f"--every: must be positive, got {args.every:g}")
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
    pairs = Interleaved(args.every)
    pairs.batting.append(batting_factor())
    before = _rss_mib()
    result, made, failure = juggle(scenario, between=pairs.between)
    peak = _rss_mib()
    sim_time = float(result.logs["time"][-1])
    pairs.close(sim_time, result.sim_wall_time)
    factor = sim_time / result.sim_wall_time
    log_bytes = sum(a.nbytes for a in result.logs.values())
    per_second = log_bytes / sim_time
    lines = [
        f"$ benchmark_juggling.py --bats {args.bats}",
        f"machine: {machine()}; one core",
        f"{args.config.name} seed {args.seed}: {made} of {args.bats} bats "
        f"({failure or 'all made'}), {sim_time:.1f} s simulated in "
        f"{result.sim_wall_time:.1f} s: real-time factor {factor:.2f}",
        f"the default batting flight before, between every {args.every:g} "
        f"simulated s and after: real-time factor "
        f"{', '.join(f'{b:.2f}' for b in pairs.batting)}; each stretch of "
        f"the juggling run over the mean of the flights around it, "
        f"median: {pairs.median_ratio():.2f} (of {len(pairs.ratios)})",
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
