#!/usr/bin/env python3
"""Monte Carlo campaign over the operating envelope: random throws (1.5 to
3 m away horizontally, descending through the batting plane 0.9 to 1.6 s
after the throw, batting points within 0.8 m of home) and targets within
1.2 m of the batting point, each flown under the scenario's conditions
with its own seed. Prints the hit rate and the aiming errors;
--update-readme writes the summary into README.md."""

import argparse
import dataclasses
import json
import multiprocessing
import os
import sys
from pathlib import Path

import numpy as np

from quadbat_drake.metrics import compute_metrics
from quadbat_drake.outputs import replace_readme_block, write_atomically
from quadbat_drake.planning.ball_flight import (
    predict_plane_crossing,
    velocity_to_reach,
)
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario
from quadbat_drake.simulation import simulate

THROW_DISTANCE = (1.5, 3.0)  # m, horizontal, throw point to batting point
CROSSING_TIME = (0.9, 1.6)  # s after the throw
BATTING_RADIUS = 0.8  # m, batting point from home, horizontally
TARGET_RADIUS = 1.2  # m, target from the batting point, on the plane
THROW_HEIGHT = (0.8, 1.2)  # m
AIM_LIMIT = 0.15  # m


def sample_case(scenario, rng):
    """A scenario with a random throw and target inside the envelope."""
    height = scenario.batting.height
    home = np.asarray(scenario.quadrotor.home_position)
    while True:
        radius = BATTING_RADIUS * np.sqrt(rng.random())
        angle = rng.uniform(0, 2 * np.pi)
        bat = home[:2] + radius * np.array([np.cos(angle), np.sin(angle)])
        distance = rng.uniform(*THROW_DISTANCE)
        angle = rng.uniform(0, 2 * np.pi)
        throw = np.array([*(bat + distance * np.array(
            [np.cos(angle), np.sin(angle)])), rng.uniform(*THROW_HEIGHT)])
        time = rng.uniform(*CROSSING_TIME)
        velocity = velocity_to_reach(throw, [*bat, height], time,
                                     scenario.ball)
        crossing = predict_plane_crossing(throw, velocity, height,
                                          scenario.ball)
        # The first descending crossing must be the intended one.
        if crossing is not None and abs(crossing.time - time) < 1e-3:
            break
    radius = TARGET_RADIUS * np.sqrt(rng.random())
    angle = rng.uniform(0, 2 * np.pi)
    target = [*(bat + radius * np.array([np.cos(angle), np.sin(angle)])),
              height]
    return dataclasses.replace(
        scenario,
        ball=dataclasses.replace(scenario.ball,
                                 initial_position=throw.tolist(),
                                 initial_velocity=velocity.tolist()),
        batting=dataclasses.replace(scenario.batting, target=target))


def fly(case):
    index, scenario = case
    metrics = compute_metrics(simulate(scenario=scenario))
    return {"case": index, "hit": metrics["hit"],
            "failure": metrics.get("failure"),
            "aiming_error": metrics["aiming_error"],
            "throw": scenario.ball.initial_position,
            "velocity": scenario.ball.initial_velocity,
            "target": scenario.batting.target}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_SCENARIO_PATH)
    parser.add_argument("--cases", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--output-dir", type=Path,
                        default=Path("outputs/monte_carlo"))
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
    with multiprocessing.Pool(args.jobs) as pool:
        results = pool.map(fly, cases)

    hits = [r for r in results if r["hit"]]
    norms = np.array([r["aiming_error"]["norm"] for r in hits])
    components = np.array([[abs(r["aiming_error"][k]) for k in "xyz"]
                           for r in hits]).reshape(-1, 3)
    within = int(np.sum(components.max(axis=1) <= AIM_LIMIT)) if hits else 0
    failures = sorted({r["failure"] for r in results if not r["hit"]})
    text = "\n".join([
        f"- {args.cases} cases (seed {args.seed}) from `{args.config.name}`"
        f": {len(hits)} hits ({100 * len(hits) / args.cases:.0f} %), "
        f"{within} with every aiming-error component within {AIM_LIMIT} m "
        f"({100 * within / args.cases:.0f} %)",
        "- aiming error norm of the hits: median "
        f"{np.median(norms) if hits else float('nan'):.3f} m, 90th "
        f"percentile {np.percentile(norms, 90) if hits else float('nan'):.3f}"
        f" m, largest {norms.max() if hits else float('nan'):.3f} m",
        "- misses: " + ("; ".join(failures) if failures else "none")])
    print(text)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    write_atomically(args.output_dir / "cases.json",
                     (json.dumps(results, indent=1) + "\n").encode())
    if args.update_readme:
        replace_readme_block("envelope", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
