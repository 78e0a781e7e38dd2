#!/usr/bin/env python3
"""Juggling over many seeds, with learning on and off: the default
juggling scenario (real conditions, the default model uncertainty), --bats
bats asked of each of --seeds seeds. Prints a markdown table (runs that
made every bat, consecutive bats, apex and landing errors); writes
DIR/results.json and DIR/juggling_learning.png (the learning curve: the
median error at each bat over the seeds); --update-readme puts the table
into README.md's juggling block."""

import argparse
import dataclasses
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadbat_drake.juggling import juggle, juggling_metrics  # noqa: E402
from quadbat_drake.outputs import (  # noqa: E402
    prepare_directory,
    replace_readme_block,
    write_atomically,
    write_figure,
)
from quadbat_drake.scenario import load_scenario  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "quadbat_drake" / \
    "scenarios" / "juggling.yaml"


def _run(args):
    """One seed, learning on or off: its summary and per-bat errors."""
    config, seed, learning, bats = args
    scenario = load_scenario(config)
    scenario = dataclasses.replace(
        scenario, seed=seed, juggling=dataclasses.replace(
            scenario.juggling, learning=learning))
    result, made, failure = juggle(scenario, bats=bats)
    metrics = juggling_metrics(result, made, failure)
    return {
        "seed": seed, "learning": learning,
        "consecutive_bats": made, "failure": failure,
        "apex_error": [b["apex_error"] for b in metrics["bats"]],
        "landing_error": [b["landing_error"] for b in metrics["bats"]],
        "reacquired_after": metrics["reacquired_after"],
        "sim_time": metrics["sim_time"],
        "sim_wall_time": metrics["sim_wall_time"],
    }


def _errors(runs, key):
    """|key| over every bat of `runs` (None left out)."""
    return np.abs([e for r in runs for e in r[key] if e is not None])


def _row(label, runs, bats):
    made = np.array([r["consecutive_bats"] for r in runs])
    apex, landing = _errors(runs, "apex_error"), _errors(runs, "landing_error")
    return (f"| {label} | {int((made >= bats).sum())} of {len(runs)} | "
            f"{int(np.median(made))} | {int(made.min())} | "
            f"{np.median(apex):.3f} / {np.percentile(apex, 90):.3f} | "
            f"{np.median(landing):.3f} / {np.percentile(landing, 90):.3f} |")


def table(results, bats) -> str:
    """The markdown table of learning on and off."""
    lines = [f"| learning | made all {bats} bats | median consecutive "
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=CONFIG)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--bats", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--learning", choices=("both", "on", "off"),
                        default="both")
    parser.add_argument("--output-dir", type=Path,
                        default=Path("outputs") / "juggling_evaluation")
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.bats < 1 or args.jobs < 1:
        print("evaluate_juggling.py: --seeds, --bats and --jobs must be "
              "at least 1", file=sys.stderr)
        return 2
    directory = prepare_directory(args.output_dir)
    modes = {"both": (True, False), "on": (True,), "off": (False,)}
    tasks = [(args.config, seed, learning, args.bats)
             for learning in modes[args.learning]
             for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(_run, tasks))
    write_atomically(directory / "results.json",
                     (json.dumps(results, indent=1) + "\n").encode())
    plot_learning(results, args.bats, directory / "juggling_learning.png")
    text = table(results, args.bats)
    print(text)
    if args.update_readme:
        block = "juggling"  # another scenario's block is named after it
        if args.config.resolve() != CONFIG.resolve():
            block += f" {args.config.stem}"
        replace_readme_block(block, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
