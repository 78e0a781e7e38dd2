"""The Smith predictor's ablation: the paper's experiment at several
radio delays, with and without the predictor, for each controller kind;
run i of the study and its record, for the runner (runner.run_records)."""

import dataclasses

from quadbat_drake.metrics import compute_metrics
from quadbat_drake.scenario import Scenario, model_values, with_controller
from quadbat_drake.simulation import fly_shared
from quadbat_drake.studies.runner import error_failure
from quadbat_drake.world import draw_world, world_values

DELAYS = (0.02, 0.03, 0.04, 0.06)  # s


def cells(kinds) -> list[tuple[str, float, bool]]:
    """(kind, delay (s), with the Smith predictor) of every cell, in the
    table's order."""
    return [(kind, delay, smith) for kind in kinds for delay in DELAYS
            for smith in (True, False)]


def variant(scenario: Scenario, kind: str, delay: float,
            smith: bool) -> Scenario:
    """`scenario` flown by `kind` over a `delay` s link, with or without
    the Smith predictor."""
    return dataclasses.replace(
        with_controller(scenario, kind, smith_predictor=smith),
        link=dataclasses.replace(scenario.link, delay=delay))


def smith_case(base: Scenario, kinds, index: int):
    """(cell, scenario) of run `index` of the study over `base`: cell
    index % the cell count (cells), seed base.seed (the first) + index //
    the cell count (so that more seeds extend the runs)."""
    every = cells(kinds)
    seed, k = divmod(index, len(every))
    return every[k], dataclasses.replace(variant(base, *every[k]),
                                         seed=base.seed + seed)


def attitude_error(final_state_error: dict | None) -> float | None:
    """rad, the larger of the roll and pitch errors at the impact."""
    if final_state_error is None:
        return None
    return max(abs(final_state_error["phi"]),
               abs(final_state_error["theta"]))


def _record(index: int, cell, scenario: Scenario, **results) -> dict:
    kind, delay, smith = cell
    return {"case": index, "kind": kind, "delay": delay, "smith": smith,
            "seed": scenario.seed, **results}


def smith_run(base: Scenario, kinds, index: int) -> dict:
    """The record of run `index` (smith_case): its cell and seed, the
    success, the hit, the aiming error norm (m, None on a miss), the
    attitude error at the impact (rad), the failure, the `world` flown and
    the `model` believed."""
    cell, scenario = smith_case(base, kinds, index)
    metrics = compute_metrics(fly_shared(scenario))
    return _record(
        index, cell, scenario, success=metrics["success"],
        hit=metrics["hit"],
        aim=metrics["aiming_error"]["norm"] if metrics["hit"] else None,
        attitude_error=attitude_error(metrics["final_state_error"]),
        failure=metrics.get("failure"), world=metrics["world"],
        model=metrics["model"], error=None)


def failed_smith_run(base: Scenario, kinds, index: int,
                     error: Exception) -> dict:
    """The record of run `index` when it raised `error` (or its worker
    died): a miss with the error as its failure."""
    cell, scenario = smith_case(base, kinds, index)
    failure, message = error_failure(error)
    return _record(
        index, cell, scenario, success=False, hit=False, aim=None,
        attitude_error=None,
        failure=failure,
        world=world_values(draw_world(scenario)),
        model=model_values(scenario), error=message)
