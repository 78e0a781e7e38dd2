#!/usr/bin/env python3
"""Monte Carlo campaign over the operating envelope, on Dask: random throws
(1.5 to 3 m away horizontally, descending through the batting plane 0.9 to
1.6 s after the throw, batting points within 0.8 m of home) and targets
within 1.2 m of the batting point, each flown under the scenario's
conditions with its own seed, on a LocalCluster of --workers processes or
on the running scheduler at --scheduler. Streams the per-case records to
cases.jsonl as cases finish (--resume flies only the cases not there yet),
writes summary.json (the success rate, then the hit rates, with 95 %
Wilson intervals), campaign.json and envelope.png (the aiming error over
the batting point's distance from home and the time to the batting plane,
misses marked) and prints the summary;
--ablation flies the same cases with each LQR model and each planner too,
each variant in its own subdirectory; --compare KIND,KIND,... flies them
with each controller.kind (subspace_lqr, geometric, ...), each in its own
subdirectory with its own envelope.png, and tabulates them side by side;
--update-docs writes the summary (and the table) into docs/results.md,
and the default campaign's envelope.png into docs/figures/.

Exit codes: 0 when the campaign ran (misses and failed cases are results),
2 for a bad configuration or argument (one line on stderr), 1 for anything
else.
"""

import argparse
import functools
import sys
import time
from collections import Counter
from pathlib import Path

from quadbat_drake.cli import (
    SEEDS_END,
    ScriptParser,
    add_scenario_options,
    check_count,
    check_publishable_campaign,
    scenario_options,
)
from quadbat_drake.control.controllers import kinds_from
from quadbat_drake.metrics import RETURN_LIMIT
from quadbat_drake.outputs import OutputError, prepare_directory
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_task_scenario,
    with_controller,
    with_sections,
)
from quadbat_drake.seeds import EVALUATION_CAMPAIGN
from quadbat_drake.studies.campaign import (
    envelope_figure,
    run_campaign,
    summarise,
)
from quadbat_drake.studies.runner import (
    CampaignError,
    add_campaign_options,
    check_workers,
    open_client,
)

from docs_blocks import (
    FIGURES,
    check_docs_blocks,
    config_block,
    replace_docs_block,
)

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

# The ablation: subdirectory -> (name, the sections' settings) ({hover,
# reference} LQR crossed with the fixed planner and set-point lead (the
# planner and feed-forward before the envelope work) or the optimal planner
# and flatness feed-forward (the default)).
FIXED_LEAD = dict(planner=dict(kind="fixed"),
                  controller=dict(feedforward="lead"))
VARIANTS = {
    "default": ("reference LQR, optimal planner + flatness (default)", {}),
    "hover": ("hover LQR, optimal planner + flatness",
              dict(controller=dict(lqr_model="hover"))),
    "fixed_lead": ("reference LQR, fixed planner + lead", FIXED_LEAD),
    "hover_fixed_lead": ("hover LQR, fixed planner + lead", dict(
        FIXED_LEAD, controller=dict(lqr_model="hover", feedforward="lead"))),
}


def _arguments(argv) -> argparse.Namespace:
    parser = ScriptParser(prog="monte_carlo.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_SCENARIO_PATH)
    parser.add_argument("--cases", type=int, default=40)
    parser.add_argument("--seed", type=int, default=EVALUATION_CAMPAIGN,
                        help="the campaign seed (default the evaluation "
                             f"campaign, {EVALUATION_CAMPAIGN}; "
                             "quadbat_drake/seeds.py)")
    add_campaign_options(parser, output_dir=Path("outputs/monte_carlo"),
                         kept="the cases already in cases.jsonl")
    parser.add_argument("--ablation", action="store_true")
    parser.add_argument("--compare", metavar="KINDS",
                        help="controller kinds to fly on the same cases, "
                             "comma-separated (subspace_lqr,geometric)")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_count(parser, "--cases", args.cases)
    check_workers(parser, args)
    check_count(parser, "--seed", args.seed, least=0, most=SEEDS_END - 1)
    if args.compare is not None:
        if args.ablation:
            parser.error("--compare: not with --ablation")
        try:
            args.compare = kinds_from(args.compare, "--compare")
        except ValueError as e:
            parser.error(str(e))
    check_publishable_campaign(parser, args)
    check_docs_blocks(parser, args, SCRIPT, _block(args))
    return args


def _block(args) -> str:
    """The docs block of the campaign: another scenario's is named after
    its file."""
    return config_block("ablation" if args.ablation else "compare"
                        if args.compare is not None else "envelope",
                        args.config, DEFAULT_SCENARIO_PATH)


def _number(value, spec: str = ".3f", scale: float = 1.0) -> str:
    return "-" if value is None else format(scale * value, spec)


def _rate(summary: dict, key: str) -> str:
    """A rate of the summary in %, with its 95 % Wilson interval."""
    low, high = summary[f"{key}_ci95"]
    return (f"{100 * summary[key]:.1f} %, 95 % interval {100 * low:.1f} "
            f"to {100 * high:.1f} %")


def summary_text(summary: dict, config: Path, seed: int) -> str:
    """The docs block of a campaign's summary."""
    n = summary["cases"]
    tolerance = summary["aim_tolerance"]
    return "\n".join([
        f"- {n} cases (seed {seed}) from `{config.name}`: "
        f"{summary['success']} successes "
        f"({_rate(summary, 'success_rate')}): a hit with every "
        f"aiming-error component within {tolerance:g} m, home within "
        f"{RETURN_LIMIT:g} s of the bat, no tumble",
        f"- hits: {summary['hits']} ({_rate(summary, 'hit_rate')}); hits "
        f"with every aiming-error component within {tolerance:g} m: "
        f"{summary['within_limit']} "
        f"({_rate(summary, 'within_limit_rate')})",
        f"- aiming error norm of the hits: median "
        f"{_number(summary['median_aim'])} m, 90th percentile "
        f"{_number(summary['p90_aim'])} m, largest "
        f"{_number(summary['largest_aim'])} m",
        "- racket tilt error at the impact (the normal against Eq. 32's) "
        "of the hits: median / 90th percentile / worst "
        + " / ".join(_number(v, ".1f", 1000)
                     for v in summary["racket_tilt_error"]) + " mrad",
        "- aim budget of the hits (aim_budget.py), median contribution: "
        + ", ".join(f"{group} {_number(v)} m" for group, v
                    in summary["aim_budget"]["median"].items())
        + "; hits beyond the tolerance, by dominant contribution: "
        + (", ".join(f"{group} {count}" for group, count in
                     summary["aim_budget"]["dominant_beyond_tolerance"]
                     .items()) or "none"),
        f"- peak tilt over all cases {_number(summary['max_tilt'], '.2f')} "
        f"rad; longest time a rotor sits at 0 N, median case: "
        f"{_number(summary['median_rotor_idle'], '.0f', 1000)} ms",
        "- misses: " + ("; ".join(summary["failures"])
                        if summary["failures"] else "none"),
        f"- bats whose return failed (counted among the hits above): "
        f"{summary['returns_failed']}"
        + ("".join(f"; {f}" for f in summary["return_failures"]))])


def ablation_table(rows) -> str:
    """The ablation's table over (name, summary) rows."""
    tolerance = rows[0][1]["aim_tolerance"]
    return "\n".join(
        [f"| variant | success | hits | hits within {tolerance:g} m | aim "
         "median of the hits (m) | aim 90th pct of the hits (m) | peak "
         "tilt (rad) |", "|---|---|---|---|---|---|---|"]
        + [f"| {name} | {100 * s['success_rate']:.1f} % | "
           f"{100 * s['hit_rate']:.1f} % | "
           f"{100 * s['within_limit_rate']:.1f} % | "
           f"{_number(s['median_aim'])} | {_number(s['p90_aim'])} | "
           f"{_number(s['max_tilt'], '.2f')} |"
           for name, s in rows])


def compare_table(rows) -> str:
    """The controllers' table over (kind, summary) rows: rates with their
    95 % Wilson intervals."""
    def rate(s, key):
        low, high = s[f"{key}_ci95"]
        return f"{100 * s[key]:.1f} % ({100 * low:.1f} to {100 * high:.1f})"
    tolerance = rows[0][1]["aim_tolerance"]
    return "\n".join(
        ["| controller | success (95 % interval) | hits (95 % interval) | "
         f"hits with every component within {tolerance:g} m | aim median / "
         "p90 of the hits (m) | peak tilt (rad) | longest rotor "
         "saturation, median / largest case (ms) | planner compute per "
         "plan, median / p90 case (ms) |",
         "|---|---|---|---|---|---|---|---|"]
        + [f"| {kind} | {rate(s, 'success_rate')} | {rate(s, 'hit_rate')} | "
           f"{rate(s, 'within_limit_rate')} | {_number(s['median_aim'])} / "
           f"{_number(s['p90_aim'])} | {_number(s['max_tilt'], '.2f')} | "
           f"{_number(s['median_rotor_saturation'], '.0f', 1000)} / "
           f"{_number(s['largest_rotor_saturation'], '.0f', 1000)} | "
           f"{_number(s['timing']['median_plan_compute'], '.1f')} / "
           f"{_number(s['timing']['p90_plan_compute'], '.1f')} |"
           for kind, s in rows])


def failure_kinds(records) -> str:
    """The kinds of failure among `records` (a failure's message up to
    its numbers in brackets or its time), each with its count: misses
    first, then the hits whose return failed."""
    def kinds(failures):
        counts = Counter(failure.split(" (")[0].split(" at t =")[0]
                         for failure in failures)
        return ", ".join(f"{n} {kind}" for kind, n in counts.most_common())
    misses = [r["failure"] or "a miss" for r in records if not r["hit"]]
    returns = [r["failure"] for r in records if r["hit"] and r["failure"]]
    return (f"misses: {kinds(misses) or 'none'}; bats whose return failed: "
            f"{kinds(returns) or 'none'}")


def _variants(args) -> dict:
    """subdirectory -> (name, the scenario of the campaign from the base
    scenario) of the campaigns."""
    if args.compare is not None:
        return {kind: (kind, functools.partial(with_controller, kind=kind))
                for kind in args.compare}
    chosen = VARIANTS if args.ablation else {"": VARIANTS["default"]}
    return {slug: (name, functools.partial(with_sections, **settings))
            for slug, (name, settings) in chosen.items()}


def main(argv=None) -> int:
    args = _arguments(argv)
    variants = _variants(args)
    try:
        base = load_task_scenario(
            args.config, juggling=False,
            instead="evaluate it with evaluate_juggling.py",
            **scenario_options(args))
        directory = prepare_directory(args.output_dir)
        with open_client(args.workers, args.scheduler) as client:
            workers = len(client.nthreads())
            start = time.perf_counter()
            rows, flown, flights = [], 0, []
            for slug, (name, make) in variants.items():
                variant = make(base)
                records, count = run_campaign(
                    client, variant, seed=args.seed, cases=args.cases,
                    directory=prepare_directory(directory / slug),
                    config=args.config, resume=args.resume,
                    desc=slug or None)
                rows.append((name, summarise(records)))
                flown += count
                flights.append(records)
            wall = time.perf_counter() - start
    except (ScenarioError, OutputError, CampaignError) as e:
        print(f"monte_carlo.py: {e}", file=sys.stderr)
        return 2
    if args.compare is None:
        envelope_figure(flights[0], directory / "envelope.png")
        text = summary_text(rows[0][1], args.config, args.seed)
    else:
        for slug, records in zip(variants, flights):
            envelope_figure(records, directory / slug / "envelope.png")
        text = (f"{args.cases} cases (seed {args.seed}) from "
                f"`{args.config.name}`, each flown by every controller:\n\n"
                + compare_table(rows) + "\n\n" + "\n".join(
                    f"- {kind}: {failure_kinds(records)}"
                    for (kind, _), records in zip(rows, flights)))
    if args.ablation:
        text += "\n\n" + ablation_table(rows)
    print(text)
    print(f"{flown} cases flown in {wall:.1f} s on {workers} workers: "
          f"{flown / wall:.2f} cases/s")
    if args.update_docs:
        block = _block(args)
        replace_docs_block(block, text, script=SCRIPT)
        if block == "envelope":
            envelope_figure(flights[0], FIGURES / "envelope.png")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(1)
