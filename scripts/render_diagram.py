#!/usr/bin/env python3
"""Writes the batting diagram's graph to diagrams/batting_diagram.{dot,svg}
(for another --config, diagrams/<its stem>_diagram.{dot,svg}; a passing
scenario's is the passing diagram of both vehicles).

The SVG is rendered by a system `dot` when one is on PATH, else by the
`graphviz-pure` command that the project installs.
"""

import shutil
import subprocess
import sys
from pathlib import Path

from quadbat_drake.cli import (
    ScriptParser,
    add_scenario_options,
    directory_argument,
    scenario_options,
)
from quadbat_drake.diagram import make_batting_diagram
from quadbat_drake.passing_diagram import make_passing_diagram
from quadbat_drake.outputs import (
    OutputError,
    prepare_outputs,
    write_atomically,
)
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_scenario,
)

from docs_blocks import DIAGRAMS


def stable_graphviz(diagram) -> str:
    """GetGraphvizString with its edges sorted: Drake lists them in an
    order that changes from run to run, and the committed file should
    change only when the diagram does."""
    lines = diagram.GetGraphvizString().splitlines()
    edges = sorted(line for line in lines if " -> " in line)
    others = [line for line in lines if " -> " not in line]
    closing = others.pop()  # the graph's closing brace
    return "\n".join(others + edges + [closing]) + "\n"


def main(argv=None) -> int:
    parser = ScriptParser(prog="render_diagram.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_SCENARIO_PATH)
    parser.add_argument("--output-dir", type=directory_argument,
                        default=DIAGRAMS)
    args = parser.parse_args(argv)
    stem = ("batting" if args.config == DEFAULT_SCENARIO_PATH
            else args.config.stem)
    dot_path = args.output_dir / f"{stem}_diagram.dot"
    svg_path = args.output_dir / f"{stem}_diagram.svg"
    try:
        scenario = load_scenario(args.config, **scenario_options(args))
        prepare_outputs(args.output_dir, [dot_path.name, svg_path.name])
    except (ScenarioError, OutputError) as e:
        parser.error(str(e))
    diagram = (make_passing_diagram(scenario) if scenario.passing.enabled
               else make_batting_diagram(scenario))
    write_atomically(dot_path, stable_graphviz(diagram).encode())
    renderer = shutil.which("dot") or shutil.which("graphviz-pure") or str(
        Path(sys.executable).parent / "graphviz-pure")
    svg = subprocess.run([renderer, "-Tsvg", str(dot_path)], check=True,
                         capture_output=True).stdout
    write_atomically(svg_path, svg)
    print(f"wrote {dot_path} and {svg_path} (rendered by {renderer})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
