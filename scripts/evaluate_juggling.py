#!/usr/bin/env python3
"""Juggling over many seeds, with learning on and off, on Dask: the
default juggling scenario (real conditions, the default model
uncertainty), --bats bats asked of each of --seeds seeds from
--first-seed (default the juggling evaluation seeds, seeds.py), on a
LocalCluster of --workers processes or on the running scheduler at
--scheduler. Streams one record per run to DIR/runs.jsonl as runs finish
(--resume runs only those not there yet; more --seeds extend them),
writes DIR/campaign.json and DIR/juggling_learning.png (the learning
curve: the median error at each bat over the seeds) and prints a
markdown table (runs that made every bat, consecutive bats, apex and
landing errors); --update-docs puts the table into docs/results.md's
juggling block and the curve into docs/figures/juggling_learning.png
(another scenario's table into a block named after its file).
Exit codes: 0 when the runs ran (failed runs are results), 2 for a bad
configuration or argument (one line on stderr), 1 for anything else."""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadbat_drake.cli import (  # noqa: E402
    ScriptParser,
    add_scenario_options,
    add_seed_options,
    check_count,
    check_seed_options,
    scenario_options,
)
from quadbat_drake.juggling import with_bats  # noqa: E402
from quadbat_drake.outputs import (  # noqa: E402
    OutputError,
    prepare_directory,
    write_figure,
)
from quadbat_drake.scenario import (  # noqa: E402
    ScenarioError,
    load_task_scenario,
)
from quadbat_drake.seeds import JUGGLING_EVALUATION_FIRST_SEED  # noqa: E402
from quadbat_drake.studies.juggling_evaluation import (  # noqa: E402
    LEARNING_MODES,
    evaluation_run,
    failed_evaluation_run,
    run_evaluation,
)
from quadbat_drake.studies.runner import (  # noqa: E402
    CampaignError,
    add_campaign_options,
    check_workers,
    open_client,
)

from docs_blocks import (  # noqa: E402
    FIGURES,
    check_docs_blocks,
    config_block,
    replace_docs_block,
)

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

CONFIG = Path(__file__).resolve().parents[1] / "quadbat_drake" / \
    "scenarios" / "juggling.yaml"


def _errors(runs, key):
    """|key| over every bat of `runs` (None left out)."""
    return np.abs([e for r in runs for e in r[key] if e is not None])


def _spread(errors) -> str:
    """"median / p90" of `errors` (m), "- / -" when no bat measured one."""
    if len(errors) == 0:
        return "- / -"
    return f"{np.median(errors):.3f} / {np.percentile(errors, 90):.3f}"


def _row(label, runs, bats):
    made = np.array([r["consecutive_bats"] for r in runs])
    return (f"| {label} | {int((made >= bats).sum())} of {len(runs)} | "
            f"{int(np.median(made))} | {int(made.min())} | "
            f"{_spread(_errors(runs, 'apex_error'))} | "
            f"{_spread(_errors(runs, 'landing_error'))} |")


def table(results, bats) -> str:
    """The seeds flown, and the markdown table of learning on and off."""
    seeds = sorted({r["seed"] for r in results})
    lines = [f"Seeds {seeds[0]} to {seeds[-1]} ({len(seeds)}), {bats} bats "
             "asked of each.", "",
             f"| learning | made all {bats} bats | median consecutive "
             "bats | fewest | abs apex error, median / p90 (m) | landing "
             "error, median / p90 (m) |", "|---|---|---|---|---|---|"]
    for learning in (True, False):
        runs = [r for r in results if r["learning"] == learning]
        if runs:
            lines.append(_row("on" if learning else "off", runs, bats))
    return "\n".join(lines)


def _curve(runs, key, bats):
    """Median |key| over the runs at each bat index (NaN where no run)."""
    curve = np.full(bats, np.nan)
    for i in range(bats):
        values = [abs(r[key][i]) for r in runs
                  if i < len(r[key]) and r[key][i] is not None]
        if values:
            curve[i] = np.median(values)
    return curve


def plot_learning(results, bats, path: Path) -> None:
    """The median apex and landing errors at each bat, learning on/off."""
    figure, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    index = np.arange(1, bats + 1)
    for learning, style in ((True, "-"), (False, "--")):
        runs = [r for r in results if r["learning"] == learning]
        if not runs:
            continue
        label = f"learning {'on' if learning else 'off'}"
        for axis, key in zip(axes, ("apex_error", "landing_error")):
            axis.plot(index, _curve(runs, key, bats), style, label=label)
    axes[0].set_ylabel("|apex error| (m), median")
    axes[1].set_ylabel("landing error (m), median")
    axes[1].set_xlabel("bat")
    axes[0].legend()
    for axis in axes:
        axis.grid(True, alpha=0.3)
    figure.tight_layout()
    write_figure(figure, path, dpi=110)


def _arguments(argv):
    parser = ScriptParser(prog="evaluate_juggling.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=CONFIG)
    add_seed_options(parser, seeds=20, first=JUGGLING_EVALUATION_FIRST_SEED)
    parser.add_argument("--bats", type=int, default=200)
    parser.add_argument("--learning", choices=tuple(LEARNING_MODES),
                        default="both")
    add_campaign_options(parser,
                         output_dir=Path("outputs") / "juggling_evaluation",
                         kept="the runs already in runs.jsonl")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_seed_options(parser, args)
    check_count(parser, "--bats", args.bats)  # at most: with_bats
    check_workers(parser, args)
    check_docs_blocks(parser, args, SCRIPT, _block(args.config))
    return args


def main(argv=None) -> int:
    args = _arguments(argv)
    try:
        scenario = load_task_scenario(
            args.config, juggling=True,
            instead="evaluate it with evaluate_accuracy.py",
            **scenario_options(args))
        scenario.seed = args.first_seed  # evaluation_case: the first seed
        with_bats(scenario, args.bats)  # juggle.py's check of --bats
        directory = prepare_directory(args.output_dir)
        with open_client(args.workers, args.scheduler) as client:
            results = run_evaluation(
                client, scenario, args.learning, evaluation_run,
                failed_evaluation_run, count="bats", asked=args.bats,
                config=args.config, seeds=args.seeds, directory=directory,
                resume=args.resume)
    except (ScenarioError, OutputError, CampaignError) as e:
        print(f"evaluate_juggling.py: {e}", file=sys.stderr)
        return 2
    plot_learning(results, args.bats, directory / "juggling_learning.png")
    text = table(results, args.bats)
    print(text)
    if args.update_docs:
        replace_docs_block(_block(args.config), text, script=SCRIPT)
        if args.config.resolve() == CONFIG.resolve():
            plot_learning(results, args.bats,
                          FIGURES / "juggling_learning.png")
    return 0


def _block(config: Path) -> str:
    """The docs block of `config`'s table: another scenario's is named
    after its file."""
    return config_block("juggling", config, CONFIG)


if __name__ == "__main__":
    sys.exit(main())
