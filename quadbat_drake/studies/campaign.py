"""Monte Carlo campaigns over the operating envelope, on the studies'
runner (runner.py): case i of a campaign takes its throw, target and
seed from (campaign seed, i) alone, is flown on a worker, and its record
is streamed to cases.jsonl as it finishes; then the summary (rates with
95 % Wilson intervals, the success rate first) and the envelope map."""

import dataclasses
import functools
import json
from collections import Counter
from pathlib import Path

import numpy as np
from distributed import Client
from scipy.stats import binomtest

from quadbat_drake.aim_budget import GROUPS
from quadbat_drake.metrics import compute_metrics, within_tolerance
from quadbat_drake.outputs import write_atomically, write_figure
from quadbat_drake.plants.ball_model import predict_plane_crossing
from quadbat_drake.scenario import Scenario, model_values, scenario_to_dict
from quadbat_drake.simulation import fly_shared
from quadbat_drake.studies.envelope import sample_case
from quadbat_drake.studies.runner import error_failure, run_records
from quadbat_drake.world import draw_world, world_values


def case_scenario(base: Scenario, seed: int, index: int) -> Scenario:
    """Case `index` of the campaign `seed` over `base`: a random throw and
    target inside the envelope and its own noise seed, all drawn from
    (seed, index) alone, so a case does not depend on how the campaign
    is split."""
    case = sample_case(base, np.random.default_rng([seed, index]))
    return dataclasses.replace(case, seed=_noise_seed(seed, index))


def _noise_seed(seed: int, index: int) -> int:
    """The noise seed of case `index` of the campaign `seed`."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def _fly(case: Scenario) -> dict:
    """compute_metrics of one flight of `case` on this process's diagram
    (fly_shared: built once per campaign)."""
    return compute_metrics(fly_shared(case))


def fly_case(base: Scenario, seed: int, index: int) -> dict:
    """The record of case `index` of the campaign `seed` over `base`
    (case_record); a case that raises, drawn or flown, gives a failed
    record instead (failed_case)."""
    try:
        case = case_scenario(base, seed, index)
        return case_record(case, index, _fly(case))
    except Exception as e:  # noqa: BLE001 -- a failed case, not a crash
        return failed_case(base, seed, index, e)


def failed_case(base: Scenario, seed: int, index: int,
                error: Exception) -> dict:
    """failed_record of case `index` of the campaign `seed` over `base`;
    when the case itself cannot be drawn (no throw of the envelope reaches
    the batting plane under `base`'s ball), that of `base` with the case's
    noise seed."""
    try:
        case = case_scenario(base, seed, index)
    except Exception:  # noqa: BLE001 -- `error` is what the record says
        case = dataclasses.replace(base, seed=_noise_seed(seed, index))
    return failed_record(case, index, error)


def case_record(case: Scenario, index: int, metrics: dict) -> dict:
    """The cases.jsonl record of case `index` from its `metrics`: the
    success, the hit, the aiming error (m, None on a miss), peak tilt
    (rad), longest rotor idle and saturation times (s), plan choice, the
    `world` flown and the `model` believed, beside the case (_record);
    and under "timing" the planner's compute (metrics.planner_compute,
    ms): wall times, the one part of a record that differs from run to
    run."""
    hit = metrics["hit"]
    return _record(case, index, success=metrics["success"], hit=hit,
                   aiming_error=metrics["aiming_error"] if hit else None,
                   failure=metrics.get("failure"),
                   max_tilt=metrics["max_tilt"],
                   longest_rotor_idle=metrics["longest_rotor_idle"],
                   longest_rotor_saturation=metrics[
                       "longest_rotor_saturation"],
                   plan=metrics["plan"],
                   racket_tilt_error=metrics["racket_tilt_error"],
                   aim_budget=metrics["aim_budget"],
                   world=metrics["world"], model=metrics["model"],
                   error=None,
                   timing={"planner_compute": metrics["planner_compute"]})


def failed_record(case: Scenario, index: int, error: Exception) -> dict:
    """The record of case `index` when flying it raised `error` (or its
    worker died): a miss with the error's message."""
    failure, message = error_failure(error)
    return _record(case, index, success=False, hit=False, aiming_error=None,
                   failure=failure,
                   max_tilt=None, longest_rotor_idle=None,
                   longest_rotor_saturation=None, plan=None,
                   racket_tilt_error=None, aim_budget=None,
                   world=world_values(draw_world(case)),
                   model=model_values(case), error=message, timing=None)


def _record(case: Scenario, index: int, *, success, hit, aiming_error,
            failure, **outcome) -> dict:
    """A record: the case's index and seed, `success`, `hit`,
    `aiming_error`, `failure`, the aim tolerance they were judged by (m,
    batting.aim_tolerance), its throw (m, m/s), target and predicted
    batting point (m), the batting point's horizontal distance from home
    (m), the time from the throw to the batting plane (s; these three
    None for a throw that does not descend through it), and `outcome`."""
    ball = case.ball
    crossing = predict_plane_crossing(ball.initial_position,
                                      ball.initial_velocity,
                                      case.batting.height, ball)
    home = np.asarray(case.quadrotor.home_position)
    if crossing is None:
        point = distance = time = None
    else:
        point, time = crossing.position.tolist(), float(crossing.time)
        distance = float(np.linalg.norm(crossing.position[:2] - home[:2]))
    return {"case": index, "seed": case.seed, "success": success,
            "hit": hit, "aiming_error": aiming_error, "failure": failure,
            "aim_tolerance": case.batting.aim_tolerance,
            "throw": ball.initial_position,
            "velocity": ball.initial_velocity,
            "target": case.batting.target,
            "batting_point": point, "batting_distance": distance,
            "time_to_plane": time, **outcome}


def run_campaign(client: Client, base: Scenario, *, seed: int, cases: int,
                 directory: Path, config: Path, resume: bool = False,
                 desc: str | None = None) -> tuple[list[dict], int]:
    """Flies cases 0 to `cases` - 1 of the campaign `seed` over `base`
    (loaded from `config`) on `client` (run_records: streamed to
    directory/cases.jsonl, `resume` keeps the cases flown), and writes
    directory/summary.json. Returns every record of the file and the
    number of cases flown."""
    records, flown = run_records(
        client, functools.partial(fly_case, base, seed), cases,
        directory=directory, identity=campaign_identity(base, seed, cases,
                                                        config),
        resume=resume, desc=desc,
        failed=functools.partial(failed_case, base, seed),
        postfix=lambda records: f"success="
        f"{100 * sum(r['success'] for r in records) / len(records):.1f} %")
    write_atomically(directory / "summary.json", (json.dumps(
        summarise(records), indent=1) + "\n").encode())
    return records, flown


def campaign_identity(base: Scenario, seed: int, cases: int,
                      config: Path) -> dict:
    """The identity of a campaign (run_records): its scenario file and
    scenario, seed and number of cases."""
    return dict(config=str(config), scenario=scenario_to_dict(base),
                seed=seed, cases=cases)


def summarise(records: list[dict]) -> dict:
    """The success count and rate with its 95 % Wilson interval, the aim
    tolerance (m, the cases' batting.aim_tolerance), then the hits and
    the hits with every aiming-error component within the tolerance
    (counts and rates with Wilson intervals), aiming-error norm
    percentiles of the hits (m; None without hits), their racket tilt
    errors (rad) and aim budgets (budget_summary), peak tilt (rad), the
    median case's longest rotor idle time (s), the median and largest
    case's longest rotor saturation (s, either end of the range), the
    median and 90th percentile over the cases of their median planner
    compute per plan (ms), the count of cases that raised, the distinct
    failures of the misses, and apart from the hits the bats whose
    return failed (a tumble, or not home within metrics.RETURN_LIMIT)
    with their distinct failures."""
    n = len(records)
    hits = [r for r in records if r["hit"]]
    returns_failed = [r for r in hits if r["failure"] is not None]
    within = sum(within_tolerance(r["aiming_error"], r["aim_tolerance"])
                 for r in hits)
    successes = sum(r["success"] for r in records)
    norms = [r["aiming_error"]["norm"] for r in hits]
    tilts = [r["racket_tilt_error"] for r in hits]
    idle = [r["longest_rotor_idle"] for r in records
            if r["longest_rotor_idle"] is not None]
    saturated = [r["longest_rotor_saturation"] for r in records
                 if r.get("longest_rotor_saturation") is not None]
    compute = [r["timing"]["planner_compute"]["median"] for r in records
               if r.get("timing")
               and r["timing"]["planner_compute"]["median"] is not None]
    return {
        "cases": n, "success": successes, "success_rate": successes / n,
        "success_rate_ci95": _wilson(successes, n),
        "aim_tolerance": records[0]["aim_tolerance"],
        "hits": len(hits), "within_limit": within,
        "hit_rate": len(hits) / n, "hit_rate_ci95": _wilson(len(hits), n),
        "within_limit_rate": within / n,
        "within_limit_rate_ci95": _wilson(within, n),
        "median_aim": _percentile(norms, 50),
        "p90_aim": _percentile(norms, 90),
        "largest_aim": _percentile(norms, 100),
        # rad, over the hits: the racket normal at the impact against
        # Eq. 32's (median, 90th percentile, worst)
        "racket_tilt_error": [_percentile(tilts, q) for q in (50, 90, 100)],
        "aim_budget": budget_summary(hits),
        "max_tilt": max((r["max_tilt"] for r in records
                         if r["max_tilt"] is not None), default=None),
        "median_rotor_idle": _percentile(idle, 50),
        "median_rotor_saturation": _percentile(saturated, 50),
        "largest_rotor_saturation": _percentile(saturated, 100),
        # wall times (ms), which differ from run to run: the median and
        # 90th percentile over the cases of their median compute per plan
        "timing": {"median_plan_compute": _percentile(compute, 50),
                   "p90_plan_compute": _percentile(compute, 90)},
        "failed_cases": sum(r["error"] is not None for r in records),
        "failures": sorted({r["failure"] for r in records if not r["hit"]}),
        "returns_failed": len(returns_failed),
        # their kinds: the messages without their times and distances
        "return_failures": sorted({
            r["failure"].split(" at t =")[0].split(" (")[0]
            for r in returns_failed}),
    }


def budget_summary(hits: list[dict]) -> dict:
    """The aim budgets (aim_budget.py) of the hits: each group's median
    contribution (m, its norm), and by group the count of hits beyond the
    aim tolerance that the group dominates."""
    budgets = [r["aim_budget"] for r in hits if r["aim_budget"]]
    missed = [r["aim_budget"] for r in hits if r["aim_budget"]
              and not within_tolerance(r["aiming_error"],
                                       r["aim_tolerance"])]
    return {
        "median": {group: _percentile([b[group]["norm"] for b in budgets],
                                      50) for group in GROUPS},
        "dominant_beyond_tolerance": dict(Counter(
            b["dominant"] for b in missed).most_common()),
    }


def _wilson(k: int, n: int) -> list[float]:
    """95 % Wilson score interval of the rate of `k` in `n`."""
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95,
                                       method="wilson")
    return [float(ci.low), float(ci.high)]


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def envelope_figure(records: list[dict], path: Path) -> None:
    """Aiming error of each case over the batting point's distance from
    home and the time to the batting plane; misses marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    hits = [r for r in records if r["hit"]]
    misses = [r for r in records
              if not r["hit"] and r["batting_distance"] is not None]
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
    write_figure(fig, path)
