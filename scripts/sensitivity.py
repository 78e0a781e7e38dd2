#!/usr/bin/env python3
"""How much model error the method survives: the paper's throw under the
default real conditions, with one world parameter at a time set off the
model's value (the model pinned at the nominal values, the uncertainty
draw off), then all of them drawn together (the default uncertainty,
twice it, and the default without the COR's); successes, hits and
aiming error over --seeds seeds, and the tracker's prediction spread
0.4 s after the release beside the paper's 5 cm
(quadbat_drake/studies/sensitivity.py).
Runs on Dask (the studies' runner: --workers or --scheduler, --resume);
prints a markdown table; writes DIR/runs.jsonl (one record per run as it
finishes: its row, seed, world, model and results) and
DIR/sensitivity.png;
--update-docs puts the table into docs/results.md's sensitivity block and
the figure into docs/figures/sensitivity.png."""

import functools
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadbat_drake.cli import (  # noqa: E402
    ScriptParser,
    add_scenario_options,
    add_seed_options,
    check_seed_options,
    scenario_options,
)
from quadbat_drake.outputs import (  # noqa: E402
    OutputError,
    prepare_directory,
    write_figure,
)
from quadbat_drake.scenario import (  # noqa: E402
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_task_scenario,
    scenario_to_dict,
)
from quadbat_drake.studies.runner import (  # noqa: E402
    CampaignError,
    add_campaign_options,
    check_workers,
    open_client,
    run_records,
)
from quadbat_drake.studies.sensitivity import (  # noqa: E402
    SPREAD_TIME,
    failed_sensitivity_run,
    perturbations,
    sensitivity_run,
)

from docs_blocks import FIGURES, replace_docs_block  # noqa: E402

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md

PAPER_SPREAD = 0.05  # m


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


def main(argv=None) -> int:
    parser = ScriptParser(prog="sensitivity.py",
                          description=__doc__.split("\n\n")[0])
    add_scenario_options(parser, default=DEFAULT_SCENARIO_PATH)
    add_seed_options(parser, seeds=10)
    add_campaign_options(parser, output_dir=Path("outputs/sensitivity"),
                         kept="the runs already in runs.jsonl")
    parser.add_argument("--update-docs", action="store_true")
    args = parser.parse_args(argv)
    check_seed_options(parser, args)
    check_workers(parser, args)
    try:
        base = load_task_scenario(
            args.config, juggling=False,
            instead="its sensitivity is not studied",
            **scenario_options(args))
        base.seed = args.first_seed  # sensitivity_case: the first seed
        rows = list(perturbations(base))
        directory = prepare_directory(args.output_dir)
        with open_client(args.workers, args.scheduler) as client:
            records, _ = run_records(
                client, functools.partial(sensitivity_run, base),
                args.seeds * len(rows), directory=directory,
                identity=dict(config=str(args.config),
                              first_seed=args.first_seed,
                              scenario=scenario_to_dict(base),
                              seeds=args.seeds),
                extendable="seeds", resume=args.resume,
                failed=functools.partial(failed_sensitivity_run, base),
                records_file="runs.jsonl", unit="run")
    except (ScenarioError, OutputError, CampaignError) as e:
        print(f"sensitivity.py: {e}", file=sys.stderr)
        return 2
    records.sort(key=lambda r: r["case"])
    # runs[i * n + k]: row i, seed k (the records run seed by seed)
    n = args.seeds
    seeds = range(args.first_seed, args.first_seed + n)
    runs = [records[k * len(rows) + i]
            for i in range(len(rows)) for k in range(n)]
    lines = [f"Paper experiment, default real conditions, {n} seeds per "
             f"row ({seeds[0]} to {seeds[-1]}); successes: hits with every "
             "aiming-error component within "
             f"{base.batting.aim_tolerance:g} m, home in time, no tumble; "
             "aiming error norm median / 90th percentile / worst over the "
             "hits; prediction spread: the tracker's horizontal "
             f"standard deviation of the batting point {SPREAD_TIME} s "
             f"after the release, median (paper: about {PAPER_SPREAD} m). "
             "The model is pinned at the nominal values in every row "
             "(`model` in runs.jsonl).",
             "Final z error at the bat and hover bias (the mean offset "
             "from home over the run's last 0.5 s): median / worst; drag "
             "identified: the tracker's relative error at the bat, worst.",
             "", "| world off the model | by | successes | hits | aiming "
             "error of the hits (m) | prediction spread (m) | final z error "
             "(m) | hover bias (m) | drag identified |",
             "|---|---|---|---|---|---|---|---|---|"]
    figure_rows = []
    for i, (name, label, _) in enumerate(rows):
        chunk = runs[i * n:(i + 1) * n]
        hits = [r for r in chunk if r["hit"]]
        spreads = [r["spread"] for r in chunk if r["spread"] is not None]
        lines.append(
            f"| {name} | {label} | "
            f"{sum(r['success'] for r in chunk)} of {n} | "
            f"{len(hits)} of {n} | "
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
    if args.update_docs:
        replace_docs_block("sensitivity", text, script=SCRIPT)
        _figure(figure_rows, FIGURES / "sensitivity.png")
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
