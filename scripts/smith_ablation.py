#!/usr/bin/env python3
"""Smith predictor ablation: the paper's experiment at several radio
delays, with and without the predictor, for each of --controllers
(controller.kind), each cell over --seeds draws of the noise and the
world (from --first-seed). Prints a markdown table of the successes and
the hits, the aiming error (median and 90th percentile of the hits) and
the median attitude error at the impact, and plots the medians against
the delay (DIR/smith_ablation.png). Runs on Dask (the studies' runner:
--workers or --scheduler, --resume), each run's record streamed to
DIR/runs.jsonl (quadbat_drake/studies/smith_ablation.py); --update-docs
writes the table into docs/results.md's smith block."""

import functools
import sys
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from quadbat_drake.cli import (  # noqa: E402
    ScriptParser,
    add_scenario_options,
    add_seed_options,
    check_seed_options,
    scenario_options,
)
from quadbat_drake.control.controllers import kinds_from  # noqa: E402
from quadbat_drake.outputs import (  # noqa: E402
    OutputError,
    prepare_outputs,
    write_figure,
)
from quadbat_drake.scenario import (  # noqa: E402
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_task_scenario,
    scenario_to_dict,
)
from quadbat_drake.studies.runner import (  # noqa: E402
    CampaignError,
    add_campaign_options,
    check_workers,
    open_client,
    run_records,
)
from quadbat_drake.studies.smith_ablation import (  # noqa: E402
    DELAYS,
    cells,
    failed_smith_run,
    smith_run,
)

from docs_blocks import replace_docs_block  # noqa: E402

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

def cell(runs: list[dict]) -> str:
    """successes, hits; aim median / p90 of the hits (m) | median attitude
    error (rad), of the records `runs`"""
    aims = [r["aim"] for r in runs if r["hit"]]
    attitudes = [r["attitude_error"] for r in runs
                 if r["attitude_error"] is not None]
    counts = (f"{sum(r['success'] for r in runs)} of {len(runs)} succeed, "
              f"{len(aims)} hit")
    aim = (f"{np.median(aims):.3f} / {np.percentile(aims, 90):.3f}" if aims
           else "-")
    attitude = f"{np.median(attitudes):.3f}" if attitudes else "-"
    return f"{counts}; {aim} | {attitude}"


def main(argv=None) -> int:
    parser = ScriptParser(prog="smith_ablation.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_SCENARIO_PATH)
    parser.add_argument("--controllers", default="subspace_lqr,geometric",
                        help="controller kinds, comma-separated")
    add_seed_options(parser, seeds=10)
    add_campaign_options(parser, output_dir=Path("outputs/smith_ablation"),
                         kept="the runs already in runs.jsonl")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_seed_options(parser, args)
    check_workers(parser, args)
    figure = args.output_dir / "smith_ablation.png"
    try:
        kinds = kinds_from(args.controllers, "--controllers")
        scenario = load_task_scenario(
            args.config, juggling=False,
            instead="the Smith predictor is studied on a batting throw",
            **scenario_options(args))
    except ValueError as e:  # ScenarioError is a ValueError
        parser.error(str(e))
    scenario.seed = args.first_seed  # smith_case: the first seed
    keys = cells(kinds)
    try:
        directory = args.output_dir
        prepare_outputs(directory, [figure.name])
        with open_client(args.workers, args.scheduler) as client:
            records, _ = run_records(
                client, functools.partial(smith_run, scenario, kinds),
                args.seeds * len(keys), directory=directory,
                identity=dict(config=str(args.config),
                              first_seed=args.first_seed,
                              scenario=scenario_to_dict(scenario),
                              seeds=args.seeds, controllers=kinds),
                extendable="seeds", resume=args.resume,
                failed=functools.partial(failed_smith_run, scenario, kinds),
                records_file="runs.jsonl", unit="run")
    except (ScenarioError, OutputError, CampaignError) as e:
        print(f"smith_ablation.py: {e}", file=sys.stderr)
        return 2
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    results = {key: [] for key in keys}  # each cell's, seed by seed
    for r in sorted(records, key=lambda r: r["case"]):
        results[r["kind"], r["delay"], r["smith"]].append(r)

    lines = [f"{args.seeds} seeds ({seeds[0]} to {seeds[-1]}) a cell.", "",
             "| controller | delay (s) | with Smith: successes, hits; "
             "aiming error median / p90 of the hits (m) | attitude error, "
             "median (rad) | without: successes, hits; aiming error median "
             "/ p90 of the hits (m) | attitude error, median (rad) |",
             "|---|---|---|---|---|---|"]
    for kind in kinds:
        for d in DELAYS:
            lines.append(f"| {kind} | {d:.2f} | "
                         f"{cell(results[kind, d, True])} | "
                         f"{cell(results[kind, d, False])} |")
    text = "\n".join(lines)
    print(text)

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6, 6))
    for kind in kinds:
        for smith, style in ((True, "o-"), (False, "s--")):
            label = f"{kind}, {'with' if smith else 'without'} Smith"
            aims = [np.median([r["aim"] for r in results[kind, d, smith]
                               if r["hit"]] or [np.nan]) for d in DELAYS]
            atts = [np.median([r["attitude_error"]
                               for r in results[kind, d, smith]
                               if r["attitude_error"] is not None]
                              or [np.nan]) for d in DELAYS]
            axes[0].plot(DELAYS, aims, style, label=label)
            axes[1].plot(DELAYS, atts, style, label=label)
    axes[0].set_ylabel("aiming error, median (m)")
    axes[1].set_ylabel("attitude error at impact, median (rad)")
    axes[1].set_xlabel("radio delay (s)")
    axes[0].legend(fontsize="small")
    fig.tight_layout()
    write_figure(fig, figure)
    print(f"figure: {figure}")
    if args.update_docs:
        replace_docs_block("smith", text, script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
