"""The juggling evaluation's runs (scripts/evaluate_juggling.py and the
COR limit's bisection, scripts/juggling_limit.py): run i of a study, its
record, and the record of a run that raised, for the runner
(runner.run_records); and an evaluation's runs over seeds and learning
modes on the runner, the passing evaluation's too (run_evaluation)."""

import dataclasses
import functools
from pathlib import Path

from distributed import Client

from quadbat_drake.juggling import juggle, juggling_metrics
from quadbat_drake.scenario import Scenario, model_values, scenario_to_dict
from quadbat_drake.studies.runner import error_failure, run_records
from quadbat_drake.world import draw_world, world_values


# --learning's choices: the learning modes a study flies
LEARNING_MODES = {"both": (True, False), "on": (True,), "off": (False,)}


def evaluation_case(scenario: Scenario, learning_modes: tuple,
                    index: int) -> Scenario:
    """Run `index` of a juggling (or passing) evaluation over `scenario`:
    seed scenario.seed (the first) + index // len(learning_modes), learning
    learning_modes[index % len(learning_modes)] (so that more seeds
    extend the runs)."""
    seed, mode = divmod(index, len(learning_modes))
    return dataclasses.replace(scenario, seed=scenario.seed + seed,
                               juggling=dataclasses.replace(
                                   scenario.juggling,
                                   learning=learning_modes[mode]))


def evaluation_run(scenario: Scenario, learning_modes: tuple, bats: int,
                   index: int) -> dict:
    """The record of run `index` (evaluation_case) with `bats` bats asked,
    a campaign task (runner.run_records): the run's index as "case",
    seed, learning, the consecutive bats and the failure, each bat's apex
    and landing errors (m), the re-acquisition summary, simulated and
    wall time (s), and the `world` flown and the `model` believed."""
    flown = evaluation_case(scenario, learning_modes, index)
    metrics = juggling_metrics(*juggle(flown, bats=bats))
    return {"case": index, "seed": flown.seed,
            "learning": flown.juggling.learning,
            "consecutive_bats": metrics["consecutive_bats"],
            "failure": metrics["failure"],
            "apex_error": [b["apex_error"] for b in metrics["bats"]],
            "landing_error": [b["landing_error"] for b in metrics["bats"]],
            "reacquired_after": metrics["reacquired_after"],
            "sim_time": metrics["sim_time"],
            "sim_wall_time": metrics["sim_wall_time"],
            "world": metrics["world"], "model": metrics["model"],
            "error": None}


def failed_evaluation_run(scenario: Scenario, learning_modes: tuple,
                          index: int, error: Exception) -> dict:
    """The record of run `index` when it raised `error` (or its worker
    died): no bats, the error as its failure."""
    flown = evaluation_case(scenario, learning_modes, index)
    failure, message = error_failure(error)
    return {"case": index, "seed": flown.seed,
            "learning": flown.juggling.learning, "consecutive_bats": 0,
            "failure": failure,
            "apex_error": [], "landing_error": [], "reacquired_after": None,
            "sim_time": None, "sim_wall_time": None,
            "world": world_values(draw_world(flown)),
            "model": model_values(flown), "error": message}


def run_evaluation(client: Client, scenario: Scenario, learning: str, run,
                   failed, *, count: str, asked: int, config: Path,
                   seeds: int, directory: Path, resume: bool) -> list[dict]:
    """The records, by run index, of an evaluation on `client`: `seeds`
    seeds from scenario.seed, each in the modes LEARNING_MODES[learning],
    run i's record run(scenario, modes, asked, i) (`asked`: the bats or
    passes asked, named `count`) or, raised, failed(scenario, modes, i,
    error); streamed to directory/runs.jsonl (runner.run_records: with
    `resume`, the runs of the same identity kept; more seeds extend
    them)."""
    modes = LEARNING_MODES[learning]
    records, _ = run_records(
        client, functools.partial(run, scenario, modes, asked),
        seeds * len(modes), directory=directory,
        identity={"config": str(config), "first_seed": scenario.seed,
                  "scenario": scenario_to_dict(scenario), "seeds": seeds,
                  count: asked, "learning": learning},
        extendable="seeds", resume=resume,
        failed=functools.partial(failed, scenario, modes),
        records_file="runs.jsonl", unit="run")
    return sorted(records, key=lambda r: r["case"])
