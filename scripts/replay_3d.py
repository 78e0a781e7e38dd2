#!/usr/bin/env python3
"""Writes a 3D replay (Meshcat, standalone HTML) of a run that
simulate_batting.py, juggle.py or pass_ball.py saved: RUN_DIR/log.npz and
metrics.json in, RUN_DIR/replay.html out."""

import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from quadbat_drake.cli import ScriptParser
from quadbat_drake.outputs import OutputError, prepare_outputs
from quadbat_drake.replay import check_replayable, write_replay
from quadbat_drake.scenario import ScenarioError, scenario_from_yaml
from quadbat_drake.scenario.rules import MAX_SHOWN, cut_short


def main(argv=None) -> int:
    parser = ScriptParser(prog="replay_3d.py",
                          description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path,
                        help="a simulate_batting.py, juggle.py or "
                             "pass_ball.py output directory")
    args = parser.parse_args(argv)
    metrics_path, log_path = args.run_dir / "metrics.json", \
        args.run_dir / "log.npz"
    try:
        metrics = json.loads(metrics_path.read_bytes())
        if not isinstance(metrics, dict) or "scenario" not in metrics:
            parser.error(f"{metrics_path}: no scenario (not the metrics of "
                         "a run of simulate_batting.py, juggle.py or "
                         "pass_ball.py)")
        # JSON is YAML: the settled scenario loads back as it was.
        scenario = scenario_from_yaml(json.dumps(metrics["scenario"]),
                                      source=str(metrics_path))
    except OSError as e:
        parser.error(f"{metrics_path}: cannot read ({e.strerror})")
    except ValueError as e:  # not JSON, or its scenario not valid
        parser.error(f"{metrics_path}: {e}" if isinstance(e, ScenarioError)
                     else f"{metrics_path}: not JSON")
    try:
        log = np.load(log_path, allow_pickle=False)
        if not isinstance(log, np.lib.npyio.NpzFile):
            raise ValueError("one array, not an archive of them")
        with log:
            logs = {name: log[name] for name in log.files}
        check_replayable(logs)
    except OSError as e:
        parser.error(f"{log_path}: cannot read ({e.strerror or e})")
    except (ValueError, EOFError, zipfile.BadZipFile) as e:
        parser.error(f"{log_path}: not a log of a run "
                     f"({cut_short(str(e), MAX_SHOWN)})")
    path = args.run_dir / "replay.html"
    try:
        prepare_outputs(args.run_dir, [path.name], option="run_dir")
    except OutputError as e:
        parser.error(str(e))
    write_replay(logs, scenario, path)
    print(f"wrote {path} (open it in a browser)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
