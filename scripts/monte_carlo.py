#!/usr/bin/env python3
"""Monte Carlo campaign over the operating envelope: random throws (1.5 to
3 m away horizontally, descending through the batting plane 0.9 to 1.6 s
after the throw, batting points within 0.8 m of home) and targets within
1.2 m of the batting point, each flown under the scenario's conditions
with its own seed. Prints the hit rate and the aiming errors, writes
cases.json and envelope.png (the aiming error over the batting point's
distance from home and the time to the batting plane, misses marked);
--ablation flies the same cases with each LQR model and each planner too;
--update-readme writes the summary into README.md."""

import argparse
import dataclasses
import io
import json
import multiprocessing
import os
import sys
from pathlib import Path

import numpy as np

from quadbat_drake.envelope import sample_case
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.outputs import replace_readme_block, write_atomically
from quadbat_drake.planning.ball_flight import predict_plane_crossing
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario
from quadbat_drake.simulation import simulate

AIM_LIMIT = 0.15  # m


# The ablation: name -> controller settings ({hover, reference} LQR
# crossed with the fixed planner and set-point lead (the planner and
# feed-forward before the envelope work) or the optimal planner and
# flatness feed-forward (the default)).
VARIANTS = {
    "reference LQR, optimal planner + flatness (default)": {},
    "hover LQR, optimal planner + flatness": dict(lqr_model="hover"),
    "reference LQR, fixed planner + lead": dict(planner="fixed",
                                               feedforward="lead"),
    "hover LQR, fixed planner + lead": dict(lqr_model="hover",
                                           planner="fixed",
                                           feedforward="lead"),
}


def fly(case):
    index, scenario = case
    crossing = predict_plane_crossing(
        scenario.ball.initial_position, scenario.ball.initial_velocity,
        scenario.batting.height, scenario.ball)
    metrics = compute_metrics(simulate(scenario=scenario))
    home = np.asarray(scenario.quadrotor.home_position)
    return {"case": index, "hit": metrics["hit"],
            "failure": metrics.get("failure"),
            "aiming_error": metrics["aiming_error"],
            "max_tilt": metrics["max_tilt"],
            "longest_rotor_idle": metrics["longest_rotor_idle"],
            "plan": metrics["plan"],
            "batting_distance": float(np.linalg.norm(
                crossing.position[:2] - home[:2])),
            "time_to_plane": crossing.time,
            "throw": scenario.ball.initial_position,
            "velocity": scenario.ball.initial_velocity,
            "target": scenario.batting.target}


def summarise(results) -> dict:
    """Hit and within-limit counts, aiming-error percentiles of the hits,
    peak tilt and the median case's longest rotor idle time."""
    hits = [r for r in results if r["hit"]]
    norms = np.array([r["aiming_error"]["norm"] for r in hits])
    worst = np.array([max(abs(r["aiming_error"][k]) for k in "xyz")
                      for r in hits])
    nan = float("nan")
    return dict(
        cases=len(results), hits=len(hits),
        within=int(np.sum(worst <= AIM_LIMIT)),
        median=float(np.median(norms)) if hits else nan,
        p90=float(np.percentile(norms, 90)) if hits else nan,
        largest=float(norms.max()) if hits else nan,
        max_tilt=max(r["max_tilt"] for r in results),
        idle=float(np.median([r["longest_rotor_idle"] for r in results])),
        failures=sorted({r["failure"] for r in results if not r["hit"]}))


def envelope_figure(results, path: Path) -> None:
    """Aiming error of each case over the batting point's distance from
    home and the time to the batting plane; misses marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    hits = [r for r in results if r["hit"]]
    misses = [r for r in results if not r["hit"]]
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    points = ax.scatter([r["batting_distance"] for r in hits],
                        [r["time_to_plane"] for r in hits],
                        c=[r["aiming_error"]["norm"] for r in hits],
                        cmap="viridis", vmin=0.0, vmax=0.3, s=18)
    ax.scatter([r["batting_distance"] for r in misses],
               [r["time_to_plane"] for r in misses], marker="x", c="red",
               s=30, label="miss")
    fig.colorbar(points, label="aiming error norm (m)")
    ax.set_xlabel("batting point's horizontal distance from home (m)")
    ax.set_ylabel("time from the throw to the batting plane (s)")
    if misses:
        ax.legend(loc="upper right")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    write_atomically(path, buffer.getvalue())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_SCENARIO_PATH)
    parser.add_argument("--cases", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--output-dir", type=Path,
                        default=Path("outputs/monte_carlo"))
    parser.add_argument("--ablation", action="store_true")
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args()
    if args.cases < 1 or args.jobs < 1 or args.seed < 0:
        parser.error("--cases and --jobs must be positive, --seed "
                     "non-negative")
    base = load_scenario(args.config)
    rng = np.random.default_rng(args.seed)
    cases = []
    for i in range(args.cases):
        case = sample_case(base, rng)
        cases.append((i, dataclasses.replace(case, seed=args.seed + i)))
    variants = VARIANTS if args.ablation else {"": {}}
    rows, all_results = [], {}
    with multiprocessing.Pool(args.jobs) as pool:
        for name, settings in variants.items():
            flown = [(i, dataclasses.replace(case, controller=dataclasses.
                                             replace(case.controller,
                                                     **settings)))
                     for i, case in cases]
            all_results[name] = results = pool.map(fly, flown)
            rows.append((name, summarise(results)))
    summary = rows[0][1]
    n = args.cases
    text = "\n".join([
        f"- {n} cases (seed {args.seed}) from `{args.config.name}`: "
        f"{summary['hits']} hits ({100 * summary['hits'] / n:.1f} %), "
        f"{summary['within']} with every aiming-error component within "
        f"{AIM_LIMIT} m ({100 * summary['within'] / n:.1f} %)",
        f"- aiming error norm of the hits: median {summary['median']:.3f} "
        f"m, 90th percentile {summary['p90']:.3f} m, largest "
        f"{summary['largest']:.3f} m",
        f"- peak tilt over all cases {summary['max_tilt']:.2f} rad; longest "
        f"time a rotor sits at 0 N, median case: "
        f"{1000 * summary['idle']:.0f} ms",
        "- misses: " + ("; ".join(summary["failures"])
                        if summary["failures"] else "none")])
    if args.ablation:
        text += "\n\n" + "\n".join(
            ["| variant | hits | within 0.15 m | median (m) | 90th pct (m) "
             "| peak tilt (rad) |", "|---|---|---|---|---|---|"]
            + [f"| {name} | {100 * r['hits'] / n:.1f} % | "
               f"{100 * r['within'] / n:.1f} % | {r['median']:.3f} | "
               f"{r['p90']:.3f} | {r['max_tilt']:.2f} |"
               for name, r in rows])
    print(text)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    write_atomically(args.output_dir / "cases.json", (json.dumps(
        all_results if args.ablation else all_results[""], indent=1)
        + "\n").encode())
    envelope_figure(next(iter(all_results.values())),
                    args.output_dir / "envelope.png")
    if args.update_readme:
        block = "ablation" if args.ablation else "envelope"
        if args.config.resolve() != DEFAULT_SCENARIO_PATH.resolve():
            block += f" {args.config.stem}"
        replace_readme_block(block, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
