#!/usr/bin/env python3
"""Smith predictor ablation: the paper's experiment at several radio
delays, with and without the predictor, for each of --controllers
(controller.kind), each cell over --seeds draws of the noise and the
world (from --first-seed). Prints a markdown table of the successes and
the hits, the aiming error (median and 90th percentile of the hits) and
the median attitude error at the impact, and plots the medians against
the delay (DIR/smith_ablation.png); --update-docs writes the table into
docs/results.md's smith block."""

import dataclasses
import multiprocessing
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
    directory_argument,
    scenario_options,
)
from quadbat_drake.control.controllers import kinds_from  # noqa: E402
from quadbat_drake.metrics import compute_metrics  # noqa: E402
from quadbat_drake.outputs import (  # noqa: E402
    OutputError,
    prepare_outputs,
    replace_docs_block,
    write_figure,
)
from quadbat_drake.scenario import (  # noqa: E402
    DEFAULT_SCENARIO_PATH,
    load_task_scenario,
    with_controller,
)
from quadbat_drake.simulation import fly_shared  # noqa: E402

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

DELAYS = (0.02, 0.03, 0.04, 0.06)  # s


def variant(scenario, kind: str, delay: float, smith: bool, seed: int):
    """`scenario` flown by `kind` over a `delay` s link, with or without
    the Smith predictor, noise and world drawn from `seed`."""
    return dataclasses.replace(
        with_controller(scenario, kind, smith_predictor=smith), seed=seed,
        link=dataclasses.replace(scenario.link, delay=delay))


def _fly(scenario) -> dict:
    return compute_metrics(fly_shared(scenario))


def attitude_error(metrics: dict):
    final = metrics["final_state_error"]
    if final is None:
        return None
    return max(abs(final["phi"]), abs(final["theta"]))


def cell(runs: list[dict]) -> str:
    """successes, hits; aim median / p90 of the hits (m) | median attitude
    error (rad)"""
    aims = [m["aiming_error"]["norm"] for m in runs if m["hit"]]
    attitudes = [a for a in map(attitude_error, runs) if a is not None]
    counts = (f"{sum(m['success'] for m in runs)} of {len(runs)} succeed, "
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
    parser.add_argument("--output-dir", type=directory_argument,
                        default=Path("outputs/smith_ablation"))
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_seed_options(parser, args)
    figure = args.output_dir / "smith_ablation.png"
    try:
        kinds = kinds_from(args.controllers, "--controllers")
        scenario = load_task_scenario(
            args.config, juggling=False,
            instead="the Smith predictor is studied on a batting throw",
            **scenario_options(args))
        prepare_outputs(args.output_dir, [figure.name])
    except (ValueError, OutputError) as e:  # ScenarioError is a ValueError
        parser.error(str(e))
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    keys = [(kind, d, smith) for kind in kinds for d in DELAYS
            for smith in (True, False)]
    with multiprocessing.Pool(args.jobs) as pool:
        runs = pool.map(_fly, [variant(scenario, *key, seed)
                               for key in keys for seed in seeds])
    results = {key: runs[i * args.seeds:(i + 1) * args.seeds]
               for i, key in enumerate(keys)}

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
            aims = [np.median([m["aiming_error"]["norm"]
                               for m in results[kind, d, smith] if m["hit"]]
                              or [np.nan]) for d in DELAYS]
            atts = [np.median([a for a in map(attitude_error,
                                              results[kind, d, smith])
                               if a is not None] or [np.nan])
                    for d in DELAYS]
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
