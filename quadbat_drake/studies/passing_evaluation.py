"""The passing evaluation's runs (scripts/evaluate_passing.py): run i of
the study (its seed and learning as the juggling evaluation's,
juggling_evaluation.evaluation_case), its record, and the record of a
run that raised, for the runner (runner.run_records)."""

from quadbat_drake.passing import fly_passing, passing_metrics
from quadbat_drake.passing_diagram import VEHICLES, vehicle_scenarios
from quadbat_drake.scenario import Scenario, model_values
from quadbat_drake.studies.juggling_evaluation import evaluation_case
from quadbat_drake.studies.runner import error_failure
from quadbat_drake.world import draw_world, world_values


def evaluation_run(scenario: Scenario, learning_modes: tuple, passes: int,
                   index: int) -> dict:
    """The record of run `index` (evaluation_case) with `passes` passes
    asked, a campaign task (runner.run_records): the run's index as
    "case", seed, learning, success, the consecutive passes and the
    failure, each received pass's aim error at the receiver (m), the
    least separation (m), each vehicle's planner compute (ms) and
    separation guard evasions (s), simulated and wall time (s), each
    vehicle's `world` and the `model`."""
    flown = evaluation_case(scenario, learning_modes, index)
    metrics = passing_metrics(fly_passing(flown, passes=passes))
    vehicles = metrics["vehicles"]
    return {"case": index, "seed": flown.seed,
            "learning": flown.juggling.learning,
            "success": metrics["success"],
            "consecutive_passes": metrics["consecutive_passes"],
            "failure": metrics["failure"],
            "aim_error": [p["aim_error"] for p in metrics["passes"]
                          if p["received"]],
            "min_separation": metrics["min_separation"],
            "planner_compute": {name: vehicles[name]["planner_compute"]
                                for name in VEHICLES},
            "evasions": {name: vehicles[name]["evasions"]
                         for name in VEHICLES},
            "sim_time": metrics["sim_time"],
            "sim_wall_time": metrics["sim_wall_time"],
            "world": {name: vehicles[name]["world"] for name in VEHICLES},
            "model": metrics["model"], "error": None}


def failed_evaluation_run(scenario: Scenario, learning_modes: tuple,
                          index: int, error: Exception) -> dict:
    """The record of run `index` when it raised `error` (or its worker
    died): no passes, the error as its failure."""
    flown = evaluation_case(scenario, learning_modes, index)
    failure, message = error_failure(error)
    return {"case": index, "seed": flown.seed,
            "learning": flown.juggling.learning, "success": False,
            "consecutive_passes": 0, "failure": failure, "aim_error": [],
            "min_separation": None, "planner_compute": None,
            "evasions": None, "sim_time": None, "sim_wall_time": None,
            "world": {name: world_values(draw_world(vehicle))
                      for name, vehicle in zip(VEHICLES,
                                               vehicle_scenarios(flown))},
            "model": model_values(flown), "error": message}
