#!/usr/bin/env python3
"""Two quadrotors pass a ball until --passes passes or a drop; writes
metrics.json, log.npz and figures.

Exit codes: 0 when the simulation ran (a drop is a result), 2 for a bad
configuration or argument (one line on stderr), 1 for anything else.
"""

import sys

from quadbat_drake.cli import (
    ScriptParser,
    add_run_options,
    add_scenario_options,
    default_output_dir,
    scenario_options,
)
from quadbat_drake.outputs import (
    PASSING_FIGURES,
    RUN_FILES,
    OutputError,
    prepare_run_directory,
    write_log,
    write_metrics,
)
from quadbat_drake.passing import fly_passing, passing_metrics, with_passes
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_task_scenario,
)

DEFAULT_CONFIG = DEFAULT_SCENARIO_PATH.with_name("passing.yaml")


def _summary_lines(metrics: dict) -> list[str]:
    """The run in a few lines: passes, failure, aim error (m), the
    closest approach of the vehicles (m), plan compute (ms) and the
    real-time factor."""
    aim = metrics["aim_error"]
    lines = [f"consecutive passes {metrics['consecutive_passes']} / "
             f"{metrics['requested_passes']}",
             f"failure: {metrics['failure'] or 'none'}",
             "aim error at the receiver (m): " + (
                 "-" if aim is None else f"median {aim['median']:.3f}, "
                 f"p90 {aim['p90']:.3f}, max {aim['max']:.3f}"),
             f"min separation {metrics['min_separation']:.2f} m"]
    for name, vehicle in metrics["vehicles"].items():
        compute = vehicle["planner_compute"]
        lines.append(
            f"{name}: max tilt {vehicle['max_tilt']:.2f} rad, plans "
            f"{compute['count']}" + ("" if compute["median"] is None else
                                     f", median {compute['median']:.1f} ms,"
                                     f" max {compute['max']:.1f} ms"))
    lines.append(f"real-time factor {metrics['real_time_factor']:.2f}")
    return lines


def main(argv=None) -> int:
    parser = ScriptParser(prog="pass_ball.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_CONFIG,
                         help="a scenario with passing.enabled: true "
                              "(default: scenarios/passing.yaml)")
    add_run_options(parser, "passes", "passing.passes")
    args = parser.parse_args(argv)
    try:
        scenario = load_task_scenario(
            args.config, juggling=True, passing=True,
            instead="fly it with simulate_batting.py",
            **scenario_options(args))
        if args.seed is not None:
            scenario.seed = args.seed
        scenario = with_passes(scenario, scenario.passing.passes
                               if args.passes is None else args.passes)
        directory = args.output_dir or default_output_dir(args)
        prepare_run_directory(directory, RUN_FILES + PASSING_FIGURES)
    except (ScenarioError, OutputError) as e:
        print(f"pass_ball.py: {e}", file=sys.stderr)
        return 2

    run = fly_passing(scenario, progress=sys.stderr.isatty())
    metrics = passing_metrics(run)
    write_metrics(metrics, directory / "metrics.json")
    write_log(run.logs, directory / "log.npz")
    if not args.no_plots:
        from quadbat_drake.plotting import save_passing_figures
        save_passing_figures(run.logs, metrics, directory)
    print("\n".join(_summary_lines(metrics)))
    print(f"outputs in {directory}/")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(1)
