#!/usr/bin/env python3
"""The ball tracker's convergence, like the paper's Fig. 7: the predicted
batting point and time against the time since the throw, in the paper's
experiment, and the spread of the prediction once converged;
--update-docs writes the numbers into docs/results.md."""

import dataclasses
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadbat_drake.cli import (  # noqa: E402
    ScriptParser,
    add_scenario_options,
    directory_argument,
    scenario_options,
)
from quadbat_drake.outputs import (  # noqa: E402
    OutputError,
    prepare_outputs,
    write_figure,
)
from quadbat_drake.plants.ball_model import predict_plane_crossing  # noqa: E402
from quadbat_drake.scenario import (  # noqa: E402
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_task_scenario,
)
from quadbat_drake.signals import (  # noqa: E402
    PREDICTION_POSITION,
    Impact,
    Prediction,
)
from quadbat_drake.simulation import simulate  # noqa: E402

from docs_blocks import replace_docs_block  # noqa: E402

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

CONVERGED_AFTER = 0.4  # s after the release (the paper: "after about 0.4 s")
FIGURE_RATE = 50.0  # Hz, predictions logged for the figure


def main(argv=None) -> int:
    parser = ScriptParser(prog="tracker_convergence.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_SCENARIO_PATH)
    parser.add_argument("--output-dir", type=directory_argument,
                        default=Path("outputs/tracker_convergence"))
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    figure = args.output_dir / "tracker_convergence.png"
    try:
        scenario = load_task_scenario(
            args.config, juggling=False,
            instead="the tracker is studied on a batting throw",
            **scenario_options(args))
        prepare_outputs(args.output_dir, [figure.name])
    except (ScenarioError, OutputError) as e:
        parser.error(str(e))
    if not scenario.mocap.enabled:
        parser.error(f"--config {args.config}: mocap.enabled is false, "
                     "there is no tracker to study")
    scenario.simulation.prediction_log_rate = FIGURE_RATE
    result = simulate(scenario=scenario)
    # The truth is the ball of the world drawn for the run, not the model's.
    world_ball = dataclasses.replace(scenario.ball, **result.world["ball"])
    truth = predict_plane_crossing(world_ball.initial_position,
                                   world_ball.initial_velocity,
                                   scenario.batting.height, world_ball)
    if truth is None:
        parser.error("the scenario's ball, as drawn for this run, does not "
                     "descend through the batting plane (batting.height "
                     f"{scenario.batting.height:g} m): there is no batting "
                     "point to predict")
    release = scenario.ball.release_time
    times = result.logs["prediction_time"] - release
    prediction = result.logs["prediction"]
    impact = Impact(result.impact)  # the bat
    impact_time = impact.time - release if impact.count >= 1 else np.inf
    valid = (Prediction(prediction.T).valid == 1.0) & (times < impact_time)
    t, p = times[valid], prediction[valid]
    if t.size == 0:
        stopped = (f" (the run stopped: {result.stopped.failure(release)})"
                   if result.stopped else "")
        parser.error("the tracker made no valid prediction before the "
                     f"bat{stopped}")
    converged = t >= CONVERGED_AFTER
    position = p[:, PREDICTION_POSITION]
    batting_time = Prediction(p.T).time - release
    spread = position[converged, :2].std(axis=0)
    bias = position[converged, :2].mean(axis=0) - truth.position[:2]
    time_spread = batting_time[converged].std()

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6, 7))
    for axis, (label, values, true) in zip(axes, [
            ("x at the bat (m)", position[:, 0], truth.position[0]),
            ("y at the bat (m)", position[:, 1], truth.position[1]),
            ("batting time (s)", batting_time, truth.time)]):
        axis.plot(t, values, ".-", label="predicted")
        axis.axhline(true, color="k", linestyle=":", label="true")
        axis.set_ylabel(label)
    axes[0].legend()
    axes[-1].set_xlabel("time since the throw (s)")
    fig.tight_layout()
    write_figure(fig, figure, dpi=120)

    text = "\n".join([
        f"- first valid prediction (logged at {FIGURE_RATE:g} Hz) "
        f"{t[0]:.3f} s after "
        "the throw "
        f"(confirm_samples = {scenario.estimator.confirm_samples} frames)",
        f"- after {CONVERGED_AFTER} s: standard deviation of the predicted "
        f"batting point x {spread[0]:.4f} m, y {spread[1]:.4f} m, of the "
        f"batting time {time_spread:.4f} s; mean minus true x "
        f"{bias[0]:+.4f} m, y {bias[1]:+.4f} m, against the drawn world's "
        "crossing (the paper: about 0.05 m)",
        f"- figure: `{figure}`"])
    print(text)
    if args.update_docs:
        replace_docs_block("tracker", text, script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
