#!/usr/bin/env python3
"""Writes a 3D replay (Meshcat, standalone HTML) of a run that
simulate_batting.py or juggle.py saved: RUN_DIR/log.npz and metrics.json
in, RUN_DIR/replay.html out."""

import json
import sys
from pathlib import Path

import numpy as np

from quadbat_drake.cli import ScriptParser
from quadbat_drake.replay import write_replay
from quadbat_drake.scenario import ScenarioError, scenario_from_yaml


def main() -> int:
    parser = ScriptParser(prog="replay_3d.py",
                          description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path,
                        help="a simulate_batting.py or juggle.py output "
                             "directory")
    args = parser.parse_args()
    try:
        metrics = json.loads((args.run_dir / "metrics.json").read_text())
        with np.load(args.run_dir / "log.npz") as log:
            logs = {name: log[name] for name in log.files}
        # JSON is YAML: the settled scenario loads back as it was.
        scenario = scenario_from_yaml(json.dumps(metrics["scenario"]))
    except (OSError, ValueError, KeyError, ScenarioError) as e:
        print(f"replay_3d.py: {args.run_dir}: not a simulate_batting.py "
              f"or juggle.py output directory ({e})", file=sys.stderr)
        return 2
    path = args.run_dir / "replay.html"
    write_replay(logs, scenario, path)
    print(f"wrote {path} (open it in a browser)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
