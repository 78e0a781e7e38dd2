#!/usr/bin/env python3
"""The lowest racket COR juggled at each apex, beside the bounds of the
rotors' band.

For each apex (--apexes, m above the batting plane), bisects the racket's
COR (its centre's; the rim's juggling_limits.RIM_RATIO times it, in the
world and in the model: a racket measured before it is flown) between
the stroke family's bound (juggling_limits.stroke_bound: below it no
periodic stroke the planner tries fits the band, so it is not flown) and
--high (flown first), until the two are --resolution apart. A COR is
juggled when at least --min-made of --seeds seeds (from --first-seed,
default the juggling evaluation seeds of seeds.py) make
--bats bats with learning on (one of five may fail: all five would count
one slow-rotor world against every COR), with learning on and off
(--learning), in the default juggling
scenario otherwise (real sensing, the world drawn around the model) but
for the ball, tossed to the apex studied from near the racket
(juggling_limits.tossed). Each COR's runs are a campaign of their own,
streamed to DIR/apex_A/learning_L/cor_C/runs.jsonl (with the `world`
flown and the `model` believed; --resume keeps those there), on a
LocalCluster of --workers processes or the running --scheduler. Prints a
markdown table (apex, learning, lowest COR juggled, highest not, the
stroke family's and the band's bounds) and the runs of each COR flown;
--update-docs puts both into docs/results.md's "juggling limit" block.
Exit codes: 0 when the runs ran (failed runs are results), 2 for a bad
configuration or argument (one line on stderr), 1 for anything else."""

import sys
from pathlib import Path

import numpy as np

from quadbat_drake.cli import (
    ScriptParser,
    add_scenario_options,
    add_seed_options,
    check_count,
    check_seed_options,
    scenario_options,
)
from quadbat_drake.juggling import with_bats
from quadbat_drake.outputs import OutputError
from quadbat_drake.scenario import ScenarioError, load_task_scenario
from quadbat_drake.seeds import JUGGLING_EVALUATION_FIRST_SEED
from quadbat_drake.studies.juggling_limits import (
    COR_STEP,
    TOSS_HEIGHT,
    LimitFlights,
    band_bound,
    lowest_juggled,
    on_off,
    stroke_bound,
)
from quadbat_drake.studies.runner import (
    CampaignError,
    add_campaign_options,
    check_workers,
    open_client,
)

from docs_blocks import replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

CONFIG = Path(__file__).resolve().parents[1] / "quadbat_drake" / \
    "scenarios" / "juggling.yaml"


def _arguments(argv):
    parser = ScriptParser(prog="juggling_limit.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=CONFIG)
    parser.add_argument("--apexes", type=float, nargs="+",
                        default=[0.5, 1.0, 1.5])
    add_seed_options(parser, seeds=5, first=JUGGLING_EVALUATION_FIRST_SEED)
    parser.add_argument("--min-made", type=int, default=4,
                        help="seeds that must make every bat (default 4)")
    parser.add_argument("--bats", type=int, default=200)
    parser.add_argument("--learning", nargs="+", choices=("on", "off"),
                        default=["on", "off"],
                        help="the learning modes bisected (default both)")
    parser.add_argument("--high", type=float, default=0.7,
                        help="the COR flown first (default: the paper's "
                             "racket's centre, 0.7)")
    parser.add_argument("--resolution", type=float, default=0.05)
    add_campaign_options(parser, output_dir=Path("outputs") / "juggling_limit",
                         kept="the runs already in each runs.jsonl")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_seed_options(parser, args)
    check_count(parser, "--bats", args.bats)  # at most: with_bats
    check_workers(parser, args)
    if not 1 <= args.min_made <= args.seeds:
        parser.error(f"--min-made: must be from 1 to --seeds ({args.seeds})"
                     f", got {args.min_made}")
    for apex in args.apexes:
        if not apex > TOSS_HEIGHT:
            parser.error(f"--apexes: must exceed the toss's height "
                         f"({TOSS_HEIGHT:g} m), got {apex:g}")
    if not 0 < args.high <= 1:
        parser.error(f"--high: must be in (0, 1], got {args.high:g}")
    if not args.resolution >= COR_STEP:
        parser.error(f"--resolution: must be at least {COR_STEP}, got "
                     f"{args.resolution:g}")
    return args


def _runs_row(apex, learning, restitution, runs, bats) -> str:
    made = np.array([r["consecutive_bats"] for r in runs])
    errors = np.abs([e for r in runs for e in r["apex_error"]
                     if e is not None])
    median = f"{np.median(errors):.3f}" if len(errors) else "-"
    return (f"| {apex:g} | {on_off(learning)} | {restitution:.3f} | "
            f"{int((made >= bats).sum())} "
            f"of {len(runs)} | {int(made.min())} | {median} |")


def tables(rows, flown, seeds: int, made: int, bats: int) -> str:
    """The limit table and the runs of each COR flown, in markdown."""
    lines = [f"| apex (m) | learning | lowest COR juggled (at least "
             f"{made} of {seeds} seeds make {bats} bats) | highest COR not "
             "juggled | stroke family's bound | band's bound |",
             "|---|---|---|---|---|---|"]
    for apex, learning, lowest, highest, stroke, band in rows:
        below = (f"{highest:.3f} (the stroke's bound, not flown)"
                 if highest == stroke else f"{highest:.3f}")
        lines.append(f"| {apex:g} | {on_off(learning)} | "
                     f"{'none' if lowest is None else f'{lowest:.3f}'} | "
                     f"{below} | {stroke:.3f} | {band:.3f} |")
    lines += ["", f"| apex (m) | learning | COR | made {bats} bats | "
              "fewest bats | abs apex error, median (m) |",
              "|---|---|---|---|---|---|"]
    lines += [_runs_row(*flight, bats) for flight in flown]
    return "\n".join(lines)


def main(argv=None) -> int:
    args = _arguments(argv)
    try:
        scenario = load_task_scenario(
            args.config, juggling=True,
            instead="fly its envelope with monte_carlo.py",
            **scenario_options(args))
        with_bats(scenario, args.bats)  # juggle.py's check of --bats
        rows = []
        with open_client(args.workers, args.scheduler) as client:
            flights = LimitFlights(
                client, scenario, seeds=args.seeds,
                first_seed=args.first_seed, bats=args.bats,
                min_made=args.min_made, output_dir=args.output_dir,
                resume=args.resume, config=args.config)
            for apex in args.apexes:
                stroke = stroke_bound(scenario, apex)
                band = band_bound(scenario, apex)
                for learning in (mode == "on" for mode in args.learning):
                    lowest, highest = lowest_juggled(
                        flights, apex, learning, stroke,
                        max(args.high, stroke), args.resolution)
                    rows.append((apex, learning, lowest, highest, stroke,
                                 band))
    except (ScenarioError, OutputError, CampaignError) as e:
        print(f"juggling_limit.py: {e}", file=sys.stderr)
        return 2
    text = tables(rows, flights.flown, args.seeds, args.min_made, args.bats)
    print(text)
    if args.update_docs:
        replace_docs_block("juggling limit", text, script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
