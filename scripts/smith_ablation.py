#!/usr/bin/env python3
"""Smith predictor ablation: the paper's experiment at several radio
delays, with and without the predictor. Prints a markdown table of the
aiming error and the attitude error at the impact, and plots them against
the delay; --update-readme writes the table into README.md."""

import argparse
import dataclasses
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from quadbat_drake.metrics import compute_metrics  # noqa: E402
from quadbat_drake.outputs import replace_readme_block  # noqa: E402
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario  # noqa: E402
from quadbat_drake.simulation import simulate  # noqa: E402

DELAYS = (0.02, 0.03, 0.04, 0.06)  # s


def fly(scenario, delay: float, smith: bool) -> dict:
    scenario = dataclasses.replace(
        scenario, link=dataclasses.replace(scenario.link, delay=delay),
        controller=dataclasses.replace(scenario.controller,
                                       smith_predictor=smith))
    return compute_metrics(simulate(scenario=scenario))


def attitude_error(metrics: dict):
    final = metrics["final_state_error"]
    if final is None:
        return None
    return max(abs(final["phi"]), abs(final["theta"]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_SCENARIO_PATH)
    parser.add_argument("--output-dir", type=Path,
                        default=Path("outputs/smith_ablation"))
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args()
    scenario = load_scenario(args.config)
    results = {(d, smith): fly(scenario, d, smith)
               for d in DELAYS for smith in (True, False)}

    def cell(metrics):
        aim = metrics["aiming_error"]["norm"]
        att = attitude_error(metrics)
        aim_text = "miss" if aim is None else f"{aim:.3f}"
        att_text = "-" if att is None else f"{att:.3f}"
        return f"{aim_text} | {att_text}"

    lines = ["| delay (s) | with Smith: aiming error (m) | attitude error "
             "(rad) | without: aiming error (m) | attitude error (rad) |",
             "|---|---|---|---|---|"]
    for d in DELAYS:
        lines.append(f"| {d:.2f} | {cell(results[d, True])} | "
                     f"{cell(results[d, False])} |")
    text = "\n".join(lines)
    print(text)

    args.output_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6, 6))
    for smith, style in ((True, "o-"), (False, "s--")):
        label = "with Smith predictor" if smith else "without"
        aims = [results[d, smith]["aiming_error"]["norm"] for d in DELAYS]
        atts = [attitude_error(results[d, smith]) for d in DELAYS]
        axes[0].plot(DELAYS, [float("nan") if a is None else a
                              for a in aims], style, label=label)
        axes[1].plot(DELAYS, [float("nan") if a is None else a
                              for a in atts], style, label=label)
    axes[0].set_ylabel("aiming error (m)")
    axes[1].set_ylabel("attitude error at impact (rad)")
    axes[1].set_xlabel("radio delay (s)")
    axes[0].legend()
    fig.tight_layout()
    figure = args.output_dir / "smith_ablation.png"
    fig.savefig(figure, dpi=120)
    print(f"figure: {figure}")
    if args.update_readme:
        replace_readme_block("smith", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
