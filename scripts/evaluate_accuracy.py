#!/usr/bin/env python3
"""Flies the paper's experiment and the four Table 2 targets, with the true
state fed back in the world the controller believes (one run: nothing is
random) and under the default real flight conditions (--seeds draws of
the noise and of the world around its nominal values, from
--first-seed, by default the evaluation seeds: median, 90th percentile
and worst; on Dask, the studies' runner: --workers or --scheduler,
--resume, each kind's records streamed to DIR/KIND/runs.jsonl), and
prints the measured
errors beside the paper's Table 1 and Table 2 (markdown), for each of
--controllers (controller.kind; default the paper's, subspace_lqr);
--update-docs writes them into docs/results.md's accuracy block (another
controller's into its "accuracy KIND" block)."""

import dataclasses
import functools
import sys
from pathlib import Path

import numpy as np

from quadbat_drake.cli import (
    ScriptParser,
    add_seed_options,
    check_seed_options,
)
from quadbat_drake.control.controllers import kinds_from
from quadbat_drake.metrics import PAPER_TABLE_1, RETURN_LIMIT, compute_metrics
from quadbat_drake.outputs import OutputError, prepare_directory
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_scenario,
    scenario_to_dict,
    with_controller,
    with_perfect_sensing,
    with_sections,
)
from quadbat_drake.simulation import fly_shared
from quadbat_drake.studies.accuracy import accuracy_run, failed_accuracy_run
from quadbat_drake.studies.runner import (
    CampaignError,
    add_campaign_options,
    check_workers,
    open_client,
    run_records,
)

from docs_blocks import check_docs_blocks, replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

SCENARIOS = DEFAULT_SCENARIO_PATH.parent
TABLE_2 = {  # target x* (m): paper's (dx, dy, dz) aiming errors (m)
    -1.0: (-0.02, -0.06, -0.04), -0.5: (0.03, -0.08, -0.02),
    0.5: (-0.02, 0.09, -0.06), 1.0: (0.15, 0.04, 0.14),
}


def _table2_variant(x: float) -> str:
    """The variant of table2.yaml that bats to x* = `x` m."""
    return f"target_x_{'minus' if x < 0 else 'plus'}_{abs(x):.1f}"


def _f(value, digits=3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def table_1(metrics: dict, title: str) -> list[str]:
    final = metrics["final_state_error"] or {}
    failure = (f", failure: {metrics['failure']}" if metrics.get("failure")
               else "")
    lines = [f"**{title}**: success = {metrics['success']}, hit = "
             f"{metrics['hit']}{failure}, aiming error "
             f"norm {_f(metrics['aiming_error']['norm'])} m, largest tilt "
             f"{_f(metrics['max_tilt'])} rad, {_f(metrics['home_error'])} m "
             "from home at the end", "",
             "| quantity | measured | paper (Table 1) |", "|---|---|---|"]
    units = {"x": "m", "y": "m", "z": "m", "vx": "m/s", "vy": "m/s",
             "vz": "m/s", "theta": "rad", "phi": "rad"}
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        value = final.get(key)
        lines.append(f"| final-state error {key} ({units[key]}) | "
                     f"{_f(None if value is None else abs(value))} | "
                     f"{paper} |")
    for key in ("x", "y", "z"):
        paper = PAPER_TABLE_1["aiming_error"].get(key)
        value = metrics["aiming_error"][key]
        lines.append(f"| aiming error {key} (m) | "
                     f"{_f(None if value is None else abs(value))} | "
                     f"{_f(paper, 2)} |")
    for key, label in (("batting_time", "t_r"), ("planning_latency", "t_a"),
                       ("return_start_latency", "t_b"),
                       ("return_time", "t_h")):
        lines.append(f"| {label} (s) | {_f(metrics[key])} | "
                     f"{'< ' if label in ('t_a', 't_b') else ''}"
                     f"{PAPER_TABLE_1[key]} |")
    return lines


def table_2(results: dict) -> list[str]:
    lines = ["| target x* (m) | success | hit | measured dx, dy, dz (m) | "
             "norm (m) | paper dx, dy, dz (m) |", "|---|---|---|---|---|---|"]
    for x, metrics in results.items():
        a = metrics["aiming_error"]
        paper = ", ".join(f"{v:.2f}" for v in TABLE_2[x])
        lines.append(f"| {x:+.1f} | {metrics['success']} | "
                     f"{metrics['hit']} | {_f(a['x'])}, "
                     f"{_f(a['y'])}, {_f(a['z'])} | {_f(a['norm'])} | "
                     f"{paper} |")
    return lines


def _with_paper_preset(scenario):
    """`scenario` with controller.preset: paper (None for a kind that has
    no presets)."""
    if not hasattr(scenario.controller, "preset"):
        return None
    return with_sections(scenario, controller=dict(preset="paper"))


def _defaults(scenario) -> str:
    """What the rows flown with the scenario's own settings are called."""
    return ("default preset" if hasattr(scenario.controller, "preset")
            else "default settings")


def section(title: str, base, results_2) -> list[str]:
    lines = [f"#### {title}", ""]
    lines += table_1(compute_metrics(fly_shared(base)),
                     f"Paper experiment, {_defaults(base)}")
    paper = _with_paper_preset(base)
    if paper is not None:
        lines += [""] + table_1(compute_metrics(fly_shared(paper)),
                                "Same throw, `controller.preset: paper`")
    lines += ["", "Table 2 targets (the variants of `table2.yaml`), "
              f"{_defaults(base)}:", ""] + table_2(results_2)
    return lines


def _perfect(scenario):
    """`scenario` with perfect sensing and no draw of the world."""
    perfect = with_perfect_sensing(scenario)
    return dataclasses.replace(perfect, uncertainty=dataclasses.replace(
        perfect.uncertainty, scale=0.0))


def _stats(values) -> str:
    v = np.asarray(values, dtype=float)
    return (f"{np.median(v):.3f} / {np.percentile(v, 90):.3f} / "
            f"{v.max():.3f}")


def _successes(runs) -> int:
    return sum(m["success"] for m in runs)


def _largest_tilt(runs) -> float:
    """rad, the largest tilt of the `runs` that measured one."""
    return max((m["max_tilt"] for m in runs if m["max_tilt"] is not None),
               default=float("nan"))


def seeds_section(paper_runs, preset_runs, table2_runs, seeds, first,
                  tolerance, defaults="default preset") -> list[str]:
    """The real-conditions tables over `seeds` noise draws from seed
    `first` (`preset_runs` None: no paper-preset rows); a success is
    within `tolerance` m (batting.aim_tolerance) on every aiming-error
    component; `defaults` names the rows flown with the scenario's own
    settings."""
    hits = [m for m in paper_runs if m["hit"]]
    lines = [f"**Paper experiment, {defaults}, {seeds} seeds "
             f"({first} to {first + seeds - 1})**: "
             f"{_successes(paper_runs)} of {seeds} succeed (a hit with "
             f"every aiming-error component within {tolerance:g} m, home "
             f"within {RETURN_LIMIT:g} s of the bat, no tumble); "
             f"{len(hits)} of {seeds} hit; aiming error norm of the hits "
             "median / 90th percentile / worst "
             f"{_stats([m['aiming_error']['norm'] for m in hits])} m; "
             f"largest tilt {_largest_tilt(paper_runs):.3f} rad", "",
             "| quantity | median over the hits | paper (Table 1) |",
             "|---|---|---|"]
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        values = [abs(m["final_state_error"][key]) for m in hits]
        lines.append(f"| final-state error {key} | "
                     f"{np.median(values):.3f} | {paper} |")
    for key in ("x", "y", "z"):
        values = [abs(m["aiming_error"][key]) for m in hits]
        paper = PAPER_TABLE_1["aiming_error"].get(key)
        lines.append(f"| aiming error {key} (m) | {np.median(values):.3f} "
                     f"| {_f(paper, 2)} |")
    for key, label in (("batting_time", "t_r"), ("planning_latency", "t_a"),
                       ("return_start_latency", "t_b"),
                       ("return_time", "t_h")):
        values = [m[key] for m in hits if m[key] is not None]
        lines.append(f"| {label} (s) | "
                     f"{np.median(values) if values else float('nan'):.3f} "
                     f"| {'< ' if label in ('t_a', 't_b') else ''}"
                     f"{PAPER_TABLE_1[key]} |")
    if preset_runs is not None:
        preset_hits = sum(m["hit"] for m in preset_runs)
        lines += ["", f"**Same throw, `controller.preset: paper`, {seeds} "
                  f"seeds**: {_successes(preset_runs)} of {seeds} succeed, "
                  f"{preset_hits} of {seeds} hit; largest tilt "
                  f"{_largest_tilt(preset_runs):.3f} rad; "
                  "failures: " + "; ".join(sorted({
                      m["failure"] for m in preset_runs
                      if m["failure"]}))]
    lines += ["", f"Table 2 targets, {defaults}, {seeds} seeds (|aiming "
              "error| per component, 90th percentile over the hits; norm "
              "median / 90th percentile / worst):", "",
              "| target x* (m) | successes | hits | p90 dx, dy, dz (m) | "
              "norm (m) | paper dx, dy, dz (m) |",
              "|---|---|---|---|---|---|"]
    for x, runs in table2_runs.items():
        hit = [m for m in runs if m["hit"]]
        p90 = [np.percentile([abs(m["aiming_error"][k]) for m in hit], 90)
               for k in "xyz"] if hit else [float("nan")] * 3
        paper = ", ".join(f"{v:.2f}" for v in TABLE_2[x])
        norms = [m["aiming_error"]["norm"] for m in hit] or [float("nan")]
        lines.append(f"| {x:+.1f} | {_successes(runs)} of {len(runs)} | "
                     f"{len(hit)} of {len(runs)} | "
                     + ", ".join(f"{v:.3f}" for v in p90)
                     + f" | {_stats(norms)} | {paper} |")
    return lines


def evaluate(client, kind: str, args, directory: Path) -> str:
    """The accuracy tables of controller.kind `kind` (markdown); the
    real-conditions runs on `client` (the studies' runner), their records
    in directory/runs.jsonl."""
    seeds, first = args.seeds, args.first_seed
    real = with_controller(load_scenario(DEFAULT_SCENARIO_PATH), kind)
    table2 = {x: with_controller(load_scenario(SCENARIOS / "table2.yaml",
                                     variant=_table2_variant(x)), kind)
              for x in TABLE_2}
    lines = section(
        "Perfect sensing (true state fed back, no delay, no noise, the "
        "world the controller believes)", _perfect(real),
        {x: compute_metrics(fly_shared(_perfect(table2[x])))
         for x in TABLE_2})
    paper = _with_paper_preset(real)
    flights = {"paper": real, **({"preset": paper} if paper else {}),
               **{_flight(x): table2[x] for x in TABLE_2}}
    records, _ = run_records(
        client, functools.partial(accuracy_run, flights, first),
        seeds * len(flights), directory=prepare_directory(directory),
        identity=dict(first_seed=first, seeds=seeds, kind=kind, flights={
            name: scenario_to_dict(s) for name, s in flights.items()}),
        extendable="seeds", resume=args.resume,
        failed=functools.partial(failed_accuracy_run, flights, first),
        records_file="runs.jsonl", desc=kind, unit="run")
    runs = {name: [] for name in flights}  # each flight's, seed by seed
    for record in sorted(records, key=lambda r: r["case"]):
        runs[record["flight"]].append(record)
    lines += ["", "#### Real flight conditions (the default: mocap noise "
              "and latency, stray points, dropouts, 30 ms radio delay, "
              "Smith predictor, tracker in the loop, the world drawn "
              "around the model)", ""]
    lines += seeds_section(
        runs["paper"], runs.get("preset"),
        {x: runs[_flight(x)] for x in TABLE_2}, seeds, first,
        real.batting.aim_tolerance, _defaults(real))
    return "\n".join(lines)


def _flight(x: float) -> str:
    """The study's name of the flight to Table 2's x* = `x` m."""
    return f"table2 {x:+.1f}"


def main(argv=None) -> int:
    parser = ScriptParser(prog="evaluate_accuracy.py",
                          description=__doc__.split("\n\n")[0])
    add_seed_options(parser, seeds=20)
    add_campaign_options(parser, output_dir=Path("outputs/accuracy"),
                         kept="the runs already in each KIND/runs.jsonl")
    parser.add_argument("--controllers", default="subspace_lqr",
                        help="controller kinds, comma-separated (default "
                             "subspace_lqr)")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_seed_options(parser, args)
    check_workers(parser, args)
    try:
        kinds = kinds_from(args.controllers, "--controllers")
    except ValueError as e:
        parser.error(str(e))
    check_docs_blocks(parser, args, SCRIPT, *map(_block, kinds))
    texts = {}
    try:
        prepare_directory(args.output_dir)
        with open_client(args.workers, args.scheduler) as client:
            for kind in kinds:
                texts[kind] = evaluate(client, kind, args,
                                       args.output_dir / kind)
    except (ScenarioError, OutputError, CampaignError) as e:
        print(f"evaluate_accuracy.py: {e}", file=sys.stderr)
        return 2
    for kind, text in texts.items():
        print(f"### controller.kind: {kind}\n\n{text}\n")
        if args.update_docs:
            replace_docs_block(_block(kind), text, script=SCRIPT)
    return 0


def _block(kind: str) -> str:
    """The docs block of controller.kind `kind`'s tables."""
    return "accuracy" if kind == "subspace_lqr" else f"accuracy {kind}"


if __name__ == "__main__":
    sys.exit(main())
