"""The accuracy study under real flight conditions (scripts/
evaluate_accuracy.py): the paper's throw, with the paper's preset when
the controller has presets, and the four Table 2 targets, each over many
seeds; run i of the study and its record, for the runner
(runner.run_records)."""

import dataclasses

from quadbat_drake.metrics import compute_metrics
from quadbat_drake.scenario import Scenario, model_values
from quadbat_drake.simulation import fly_shared
from quadbat_drake.studies.runner import error_failure
from quadbat_drake.world import draw_world, world_values

# What a record keeps of a run's metrics (metrics.compute_metrics): the
# accuracy tables' quantities.
KEPT = ("success", "hit", "failure", "aiming_error", "final_state_error",
        "max_tilt", "home_error", "batting_time", "planning_latency",
        "return_start_latency", "return_time")


def accuracy_case(flights: dict, first_seed: int,
                  index: int) -> tuple[str, Scenario]:
    """(flight, scenario) of run `index` of the study of `flights` (name
    -> Scenario): flight index % their count, seed first_seed + index //
    their count (so that more seeds extend the runs)."""
    names = list(flights)
    seed, k = divmod(index, len(names))
    return names[k], dataclasses.replace(flights[names[k]],
                                         seed=first_seed + seed)


def accuracy_run(flights: dict, first_seed: int, index: int) -> dict:
    """The record of run `index` (accuracy_case): its flight and seed,
    the metrics of KEPT (failure None when there is none), the `world`
    flown and the `model` believed."""
    name, scenario = accuracy_case(flights, first_seed, index)
    metrics = compute_metrics(fly_shared(scenario))
    return {"case": index, "flight": name, "seed": scenario.seed,
            **{key: metrics.get(key) for key in KEPT},
            "world": metrics["world"], "model": metrics["model"],
            "error": None}


def failed_accuracy_run(flights: dict, first_seed: int, index: int,
                        error: Exception) -> dict:
    """The record of run `index` when it raised `error` (or its worker
    died): a miss with the error as its failure, nothing measured."""
    name, scenario = accuracy_case(flights, first_seed, index)
    failure, message = error_failure(error)
    return {"case": index, "flight": name, "seed": scenario.seed,
            **{key: None for key in KEPT}, "success": False, "hit": False,
            "failure": failure,
            "world": world_values(draw_world(scenario)),
            "model": model_values(scenario), "error": message}
