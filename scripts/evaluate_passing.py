#!/usr/bin/env python3
"""Passing over many seeds, with learning on and off, on Dask: the
default passing scenario (real conditions, the default model
uncertainty, each vehicle's world drawn), --passes passes asked of each
of --seeds seeds from --first-seed (default the passing evaluation seeds,
seeds.py), on a LocalCluster of --workers processes or on the running
scheduler at --scheduler. Streams one record per run to DIR/runs.jsonl as
runs finish (--resume runs only those not there yet; more --seeds extend
them), writes DIR/campaign.json and prints a markdown table (runs that
made every pass, consecutive passes, the aim error at the receiver, the
least separation, the separation guard's evasions, the plans' compute);
--update-docs puts the table into docs/results.md's passing block
(another scenario's, or variant's, into a block named after it; another
--passes than 50, such as the moonshot's 200, into one named after the
count too). Exit codes: 0 when the runs ran (failed runs are results), 2
for a bad configuration or argument (one line on stderr), 1 for anything
else."""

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
from quadbat_drake.outputs import OutputError, prepare_directory
from quadbat_drake.passing import with_passes
from quadbat_drake.scenario import (
    ScenarioError,
    load_task_scenario,
)
from quadbat_drake.seeds import PASSING_EVALUATION_FIRST_SEED
from quadbat_drake.studies.juggling_evaluation import (
    LEARNING_MODES,
    run_evaluation,
)
from quadbat_drake.studies.passing_evaluation import (
    evaluation_run,
    failed_evaluation_run,
)
from quadbat_drake.studies.runner import (
    CampaignError,
    add_campaign_options,
    check_workers,
    open_client,
)

from docs_blocks import check_docs_blocks, config_block, replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md
PASSES = 50  # passes asked of each run by default

CONFIG = Path(__file__).resolve().parents[1] / "quadbat_drake" / \
    "scenarios" / "passing.yaml"


def _spread(values, digits: int = 3) -> str:
    """"median / p90 / max" of `values`, "- / - / -" for none."""
    if len(values) == 0:
        return "- / - / -"
    return (f"{np.median(values):.{digits}f} / "
            f"{np.percentile(values, 90):.{digits}f} / "
            f"{np.max(values):.{digits}f}")


def _row(label, runs, passes) -> str:
    made = np.array([r["consecutive_passes"] for r in runs])
    aims = [e for r in runs for e in r["aim_error"] if e is not None]
    apart = [r["min_separation"] for r in runs
             if r["min_separation"] is not None]
    computes = [c for r in runs if r["planner_compute"]
                for c in r["planner_compute"].values() if c["count"]]
    separation = f"{min(apart):.2f}" if apart else "-"
    evasions = [sum(len(e) for e in r["evasions"].values()) for r in runs
                if r["evasions"]]
    compute = (f"{np.median([c['median'] for c in computes]):.1f} / "
               f"{max(c['max'] for c in computes):.1f}" if computes else "-")
    return (f"| {label} | {int((made >= passes).sum())} of {len(runs)} | "
            f"{int(np.median(made))} | {int(made.min())} | "
            f"{int(made.max())} | {_spread(aims)} | {separation} | "
            f"{sum(evasions)} ({sum(e > 0 for e in evasions)}) | "
            f"{compute} |")


def table(results, passes) -> str:
    """The seeds flown, and the markdown table of learning on and off."""
    seeds = sorted({r["seed"] for r in results})
    lines = [f"Seeds {seeds[0]} to {seeds[-1]} ({len(seeds)}), {passes} "
             "passes asked of each.", "",
             f"| learning | made all {passes} passes | median consecutive "
             "passes | fewest | most | aim error at the receiver, median / "
             "p90 / max (m) | least separation (m) | separation guard "
             "evasions (runs with one) | plan compute, median of the runs' "
             "medians / worst (ms) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for learning in (True, False):
        runs = [r for r in results if r["learning"] == learning]
        if runs:
            lines.append(_row("on" if learning else "off", runs, passes))
    return "\n".join(lines)


def _arguments(argv):
    parser = ScriptParser(prog="evaluate_passing.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=CONFIG)
    add_seed_options(parser, seeds=10, first=PASSING_EVALUATION_FIRST_SEED)
    parser.add_argument("--passes", type=int, default=PASSES)
    parser.add_argument("--learning", choices=tuple(LEARNING_MODES),
                        default="both")
    add_campaign_options(parser,
                         output_dir=Path("outputs") / "passing_evaluation",
                         kept="the runs already in runs.jsonl")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_seed_options(parser, args)
    check_count(parser, "--passes", args.passes)  # at most: with_passes
    check_workers(parser, args)
    check_docs_blocks(parser, args, SCRIPT,
                      _block(args.config, args.variant, args.passes))
    return args


def main(argv=None) -> int:
    args = _arguments(argv)
    try:
        scenario = load_task_scenario(
            args.config, juggling=True, passing=True,
            instead="evaluate it with evaluate_accuracy.py",
            **scenario_options(args))
        scenario.seed = args.first_seed  # evaluation_case: the first seed
        with_passes(scenario, args.passes)  # pass_ball.py's check
        directory = prepare_directory(args.output_dir)
        with open_client(args.workers, args.scheduler) as client:
            results = run_evaluation(
                client, scenario, args.learning, evaluation_run,
                failed_evaluation_run, count="passes", asked=args.passes,
                config=args.config, seeds=args.seeds, directory=directory,
                resume=args.resume)
    except (ScenarioError, OutputError, CampaignError) as e:
        print(f"evaluate_passing.py: {e}", file=sys.stderr)
        return 2
    text = table(results, args.passes)
    print(text)
    if args.update_docs:
        replace_docs_block(_block(args.config, args.variant, args.passes),
                           text, script=SCRIPT)
    return 0


def _block(config: Path, variant: str | None, passes: int) -> str:
    """The docs block of `config`'s table (of its `variant`) with `passes`
    asked: another scenario's is named after its file (and the variant),
    another count than PASSES after the count ("passing 200")."""
    block = config_block("passing", config, CONFIG)
    if variant is not None:
        block = f"{block} {variant}"
    return block if passes == PASSES else f"{block} {passes}"


if __name__ == "__main__":
    sys.exit(main())
