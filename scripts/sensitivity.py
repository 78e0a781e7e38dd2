#!/usr/bin/env python3
"""How much model error the method survives: the paper's throw under the
default real conditions, with one world parameter at a time set off the
model's value (the model stays nominal, the uncertainty draw off), then
all of them drawn together (the default uncertainty, and twice it); hit
rate and aiming error over --seeds seeds, and the tracker's prediction
spread 0.4 s after the throw beside the paper's 5 cm. Prints a markdown
table; writes DIR/sensitivity.png; --update-readme puts the table into
README.md's sensitivity block."""

import argparse
import dataclasses
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadbat_drake.metrics import compute_metrics  # noqa: E402
from quadbat_drake.outputs import (  # noqa: E402
    prepare_directory,
    replace_readme_block,
    write_figure,
)
from quadbat_drake.scenario import believed, load_scenario  # noqa: E402
from quadbat_drake.signals import Prediction  # noqa: E402
from quadbat_drake.simulation import simulate  # noqa: E402

FACTORS = (0.8, 0.9, 1.1, 1.2)  # world value over the model's
EXTRA = {"ball drag coefficient": (1.3,)}  # the issue's +30 % case
SPREAD_TIME = 0.4  # s after the throw (the paper: about 5 cm then)
PAPER_SPREAD = 0.05  # m


def _scaled(section, name, factor):
    value = getattr(section, name)
    if isinstance(value, list):
        return dataclasses.replace(section, **{name: [v * factor
                                                      for v in value]})
    return dataclasses.replace(section, **{name: value * factor})


def _motor_lag(q, factor):
    return dataclasses.replace(
        q, motor_time_constant_up=q.motor_time_constant_up * factor,
        motor_time_constant_down=q.motor_time_constant_down * factor)


def _rotor_one(q, factor):
    return dataclasses.replace(
        q, rotor_thrust_gains=[factor] + q.rotor_thrust_gains[1:])


def _restitution(r, factor):
    e = min(r.restitution * factor, 1.0)
    return dataclasses.replace(r, restitution=e,
                               rim_restitution=min(r.rim_restitution
                                                   * factor, e))


# name -> (section, function(section value, factor) -> new value)
PARAMETERS = {
    "quadrotor mass": ("quadrotor", lambda q, f: _scaled(q, "mass", f)),
    "quadrotor inertia": ("quadrotor",
                          lambda q, f: _scaled(q, "inertia", f)),
    "rotor 1 thrust coefficient": ("quadrotor", _rotor_one),
    "motor time constants": ("quadrotor", _motor_lag),
    "ball drag coefficient": ("ball",
                              lambda b, f: _scaled(b, "drag_coefficient",
                                                   f)),
    "ball mass": ("ball", lambda b, f: _scaled(b, "mass", f)),
    "COR": ("racket", _restitution),
}
# Absolute perturbations (nominal zero): name -> (section, field, value
# per unit of factor - 1, unit).
ABSOLUTE = {
    "wind (x force)": ("quadrotor", "disturbance_force", [1.0, 0.0, 0.0],
                       "N"),
    "centre of mass (x)": ("quadrotor", "center_of_mass_offset",
                           [0.1, 0.0, 0.0], "m"),
}


def settings(base):
    """(parameter, label, scenario) of every perturbation."""
    nominal = dataclasses.replace(base, uncertainty=dataclasses.replace(
        base.uncertainty, scale=0.0))
    yield "none", "matched", nominal
    for name, (section, change) in PARAMETERS.items():
        for f in FACTORS + EXTRA.get(name, ()):
            yield name, f"{f - 1:+.0%}", dataclasses.replace(
                nominal, **{section: change(getattr(nominal, section), f)})
    for name, (section, field, unit_value, unit) in ABSOLUTE.items():
        for f in FACTORS:
            value = [v * (f - 1) for v in unit_value]
            yield name, f"{value[0]:+.2f} {unit}", dataclasses.replace(
                nominal, **{section: dataclasses.replace(
                    getattr(nominal, section), **{field: value})})
    for scale in (1.0, 2.0):
        yield "all (drawn)", f"{scale:g}x default uncertainty", \
            dataclasses.replace(base, uncertainty=dataclasses.replace(
                base.uncertainty, scale=scale))


def fly(scenario) -> dict:
    """Hit, aiming error and prediction spread of one run."""
    result = simulate(scenario=scenario)
    metrics = compute_metrics(result)
    times = result.logs["prediction_time"]
    prediction = Prediction(result.logs["prediction"][
        np.searchsorted(times, SPREAD_TIME - 1e-9)])
    # The drag coefficient the world's drag constant means for the
    # model's ball (the tracker identifies the constant).
    model, world = believed(scenario).ball, result.world["ball"]
    drag = metrics["identified"]["ball_drag_coefficient"]
    final = metrics["final_state_error"] or {}
    bias = metrics["hover_bias"]
    return dict(hit=metrics["hit"],
                aim=metrics["aiming_error"]["norm"],
                spread=(float(prediction.position_std)
                        if prediction.valid == 1.0 else None),
                drag_error=None if drag is None else abs(
                    drag / (world["drag_coefficient"] * model.mass
                            / world["mass"]) - 1),
                z_error=None if "z" not in final else abs(final["z"]),
                hover_bias=None if bias is None else bias["norm"])


def _stats(values) -> str:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if not len(v):
        return "-"
    return (f"{np.median(v):.3f} / {np.percentile(v, 90):.3f} / "
            f"{v.max():.3f}")


def _median(values, digits: int) -> str:
    v = [x for x in values if x is not None]
    return f"{np.median(v):.{digits}f}" if v else "-"


def _worst(values, spec: str = ".1%") -> str:
    v = [x for x in values if x is not None]
    return format(max(v), spec) if v else "-"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=None,
                        help="scenario YAML (default: the paper's)")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--output-dir", type=Path,
                        default=Path("outputs/sensitivity"))
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args()
    if args.seeds < 1 or args.jobs < 1:
        parser.error("--seeds and --jobs must be positive")
    try:
        base = load_scenario(args.config)
        directory = prepare_directory(args.output_dir)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rows = list(settings(base))
    flights = [dataclasses.replace(scenario, seed=seed)
               for _, _, scenario in rows for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(fly, flights, chunksize=2))
    n = args.seeds
    lines = [f"Paper experiment, default real conditions, {n} seeds per "
             "row; aiming error norm median / 90th percentile / worst over "
             "the hits; prediction spread: the tracker's horizontal "
             f"standard deviation of the batting point {SPREAD_TIME} s "
             f"after the throw, median (paper: about {PAPER_SPREAD} m).",
             "Final z error at the bat and hover bias (the mean offset "
             "from home over the run's last 0.5 s): median / worst; drag "
             "identified: the tracker's relative error at the bat, worst.",
             "", "| world off the model | by | hits | aiming error (m) | "
             "prediction spread (m) | final z error (m) | hover bias (m) "
             "| drag identified |", "|---|---|---|---|---|---|---|---|"]
    figure_rows = []
    for i, (name, label, _) in enumerate(rows):
        chunk = runs[i * n:(i + 1) * n]
        hits = [r for r in chunk if r["hit"]]
        spreads = [r["spread"] for r in chunk if r["spread"] is not None]
        lines.append(
            f"| {name} | {label} | {len(hits)} of {n} | "
            f"{_stats([r['aim'] for r in hits])} | "
            f"{_median(spreads, 4)} | "
            f"{_median([r['z_error'] for r in chunk], 4)} / "
            f"{_worst([r['z_error'] for r in chunk], '.4f')} | "
            f"{_median([r['hover_bias'] for r in chunk], 4)} / "
            f"{_worst([r['hover_bias'] for r in chunk], '.4f')} | "
            f"{_worst([r['drag_error'] for r in chunk])} |")
        figure_rows.append((f"{name} {label}",
                            [r["aim"] for r in hits]))
    text = "\n".join(lines)
    print(text)
    _figure(figure_rows, directory / "sensitivity.png")
    if args.update_readme:
        replace_readme_block("sensitivity", text)
    return 0


def _figure(rows, path: Path) -> None:
    """Aiming errors per perturbation, one box each."""
    fig, ax = plt.subplots(figsize=(8, 0.3 * len(rows) + 1))
    ax.boxplot([r[1] or [np.nan] for r in rows], orientation="horizontal",
               tick_labels=[r[0] for r in rows])
    ax.set_xlabel("aiming error (m)")
    ax.set_xscale("log")
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    write_figure(fig, path)


if __name__ == "__main__":
    sys.exit(main())
