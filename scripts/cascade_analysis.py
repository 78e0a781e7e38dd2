#!/usr/bin/env python3
"""The cascade's linear stability at hover: the spectral radius of the
closed loop over one link period (the sampled PD attitude loop under the
stationary LQR, quadbat_drake/control/cascade_analysis.py) for each gain
preset, per axis, without the motor lag and with the slower (down) one;
below 1 is stable. Prints a markdown table; --update-docs writes it into
docs/results.md's cascade block."""

import sys
from pathlib import Path

from quadbat_drake.cli import (
    ScriptParser,
    add_scenario_options,
    scenario_options,
)
from quadbat_drake.control.cascade_analysis import spectral_radius
from quadbat_drake.control.subspace_lqr import PRESETS, SubspaceLqrParams
from quadbat_drake.scenario import Scenario, ScenarioError, load_scenario

from docs_blocks import replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md


def table(scenario: Scenario) -> str:
    """The radius of each preset's x, y and z loops, without lag and with
    `scenario`'s slower motor time constant."""
    lag = scenario.quadrotor.motor_time_constant_down
    columns = [(axis, tau) for tau in (0.0, lag) for axis in ("x", "y", "z")]
    lines = ["| preset | " + " | ".join(
                 f"{axis}, {'no lag' if tau == 0 else f'{1e3 * tau:g} ms lag'}"
                 for axis, tau in columns) + " |",
             "|---|" + "---|" * len(columns)]
    for preset in PRESETS:
        flown = Scenario(quadrotor=scenario.quadrotor, link=scenario.link,
                         controller=SubspaceLqrParams(
                             preset=preset,
                             stabilizer_rate=scenario.controller
                             .stabilizer_rate))
        radii = [spectral_radius(flown, axis=axis, motor_time_constant=tau)
                 for axis, tau in columns]
        lines.append(f"| {preset} | " + " | ".join(
            f"{r:.3f}" + (" (unstable)" if r >= 1 else "") for r in radii)
            + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = ScriptParser(prog="cascade_analysis.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=None)
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.config, **scenario_options(args))
    except ScenarioError as e:
        print(f"cascade_analysis.py: {e}", file=sys.stderr)
        return 2
    text = table(scenario)
    print(text)
    if args.update_docs:
        replace_docs_block("cascade", text, script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
