#!/usr/bin/env python3
"""Juggles a ball bat after bat; writes metrics.json, log.npz and figures.

Exit codes: 0 when the simulation ran (a miss is a result), 2 for a bad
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
from quadbat_drake.juggling import juggle, juggling_metrics, with_bats
from quadbat_drake.outputs import (
    JUGGLING_FIGURES,
    RUN_FILES,
    OutputError,
    prepare_run_directory,
    write_log,
    write_metrics,
)
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_task_scenario,
)

DEFAULT_CONFIG = DEFAULT_SCENARIO_PATH.with_name("juggling.yaml")


def _fmt(summary: dict | None, key: str) -> str:
    return "-" if summary is None else f"{summary[key]:.3f}"


def _summary_lines(metrics: dict) -> list[str]:
    """The run in a few lines: bats made, failure, error statistics (m),
    re-acquisition (s) and the real-time factor."""
    lines = [f"consecutive bats {metrics['consecutive_bats']} / "
             f"{metrics['requested_bats']}",
             f"failure: {metrics['failure'] or 'none'}",
             f"{'':<24}{'median':>8}{'p90':>8}{'max':>8}"]
    for label, key in (("|apex error| (m)", "abs_apex_error"),
                       ("landing error (m)", "landing_error"),
                       ("re-acquired after (s)", "reacquired_after")):
        summary = metrics[key]
        lines.append(f"{label:<24}" + "".join(
            f"{_fmt(summary, k):>8}" for k in ("median", "p90", "max")))
    lines.append(f"real-time factor {metrics['real_time_factor']:.2f}")
    return lines


def main(argv=None) -> int:
    parser = ScriptParser(prog="juggle.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_CONFIG,
                         help="a scenario with juggling.enabled: true "
                              "(default: scenarios/juggling.yaml)")
    add_run_options(parser, "bats", "juggling.bats")
    args = parser.parse_args(argv)
    try:
        scenario = load_task_scenario(
            args.config, juggling=True,
            instead="fly it with simulate_batting.py",
            **scenario_options(args))
        if args.seed is not None:
            scenario.seed = args.seed
        scenario = with_bats(scenario, scenario.juggling.bats
                             if args.bats is None else args.bats)
        directory = args.output_dir or default_output_dir(args)
        prepare_run_directory(directory, RUN_FILES + JUGGLING_FIGURES)
    except (ScenarioError, OutputError) as e:
        print(f"juggle.py: {e}", file=sys.stderr)
        return 2

    # tqdm's bar (on stderr) only on a terminal: juggle() draws it whenever
    # asked, into a log file too.
    result, made, failure = juggle(scenario, progress=sys.stderr.isatty())
    metrics = juggling_metrics(result, made, failure)
    write_metrics(metrics, directory / "metrics.json")
    write_log(result.logs, directory / "log.npz")
    if not args.no_plots:
        from quadbat_drake.plotting import save_juggling_figures
        save_juggling_figures(result, metrics, directory)
    print("\n".join(_summary_lines(metrics)))
    print(f"outputs in {directory}/")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(1)
