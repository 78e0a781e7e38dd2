#!/usr/bin/env python3
"""Flies one batting maneuver and writes metrics.json, log.npz and figures.

Exit codes: 0 when the simulation ran (a miss, or a run that diverged, is
a result), 2 for a bad configuration or argument (one line on stderr), 1
for anything else.
"""

import sys

from quadbat_drake.cli import (
    ScriptParser,
    add_run_options,
    add_scenario_options,
    default_output_dir,
    scenario_options,
)
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.outputs import (
    BAT_FIGURES,
    RUN_FILES,
    OutputError,
    prepare_run_directory,
    summary_table,
    write_log,
    write_metrics,
)
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_task_scenario,
    validate,
)
from quadbat_drake.simulation import simulate


def main(argv=None) -> int:
    parser = ScriptParser(prog="simulate_batting.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_SCENARIO_PATH,
                         help="a batting scenario (default: the paper's)")
    add_run_options(parser)
    args = parser.parse_args(argv)
    try:
        scenario = load_task_scenario(args.config, juggling=False,
                                      instead="fly it with juggle.py",
                                      **scenario_options(args))
        if args.seed is not None:
            scenario.seed = args.seed
            validate(scenario)
        directory = args.output_dir or default_output_dir(args)
        prepare_run_directory(directory, RUN_FILES + BAT_FIGURES)
    except (ScenarioError, OutputError) as e:
        print(f"simulate_batting.py: {e}", file=sys.stderr)
        return 2

    result = simulate(scenario=scenario)
    metrics = compute_metrics(result)
    write_metrics(metrics, directory / "metrics.json")
    write_log(result.logs, directory / "log.npz")
    if not args.no_plots:
        from quadbat_drake.plotting import save_figures
        save_figures(result, directory)
    print(summary_table(metrics))
    print(f"outputs in {directory}/")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(1)
