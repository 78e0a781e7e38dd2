"""The passing evaluation (studies/passing_evaluation.py,
scripts/evaluate_passing.py): run i's seed and learning, its record, a
failed run's record, and the table, without Dask (the runner's tests fly
studies on it)."""

import pytest

import evaluate_passing
from quadbat_drake.passing_diagram import VEHICLES
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario
from quadbat_drake.studies.passing_evaluation import (
    evaluation_case,
    evaluation_run,
    failed_evaluation_run,
)

PASSING = load_scenario(DEFAULT_SCENARIO_PATH.parent / "passing.yaml")
MODES = (True, False)


def test_runs_take_seeds_in_order_and_each_learning_mode():
    cases = [evaluation_case(PASSING, MODES, i) for i in range(4)]
    assert [(c.seed, c.juggling.learning) for c in cases] == [
        (0, True), (0, False), (1, True), (1, False)]


@pytest.fixture(scope="module")
def record() -> dict:
    return evaluation_run(PASSING, MODES, 1, 1)


def test_a_run_s_record(record):
    """Run 1: seed 0, learning off, one pass asked: a's pass to b, batted
    back by b (development seed 0, test_passing_flight.py)."""
    assert (record["case"], record["seed"], record["learning"]) == (
        1, 0, False)
    assert record["success"] is True
    assert record["consecutive_passes"] == 1
    assert len(record["aim_error"]) == 1
    assert record["min_separation"] >= PASSING.passing.min_separation
    assert set(record["planner_compute"]) == set(VEHICLES)
    assert record["evasions"] == {name: [] for name in VEHICLES}
    assert set(record["world"]) == set(VEHICLES)
    assert record["world"]["quadrotor_a"] != record["world"]["quadrotor_b"]


def test_a_failed_run_s_record_and_the_table(record):
    failed = failed_evaluation_run(PASSING, MODES, 2, RuntimeError("boom"))
    assert (failed["seed"], failed["learning"], failed["success"]) == (
        1, True, False)
    assert failed["failure"] == "error: RuntimeError: boom"
    text = evaluate_passing.table([record, failed], 1)
    assert "Seeds 0 to 1 (2), 1 passes asked of each." in text
    assert "| on | 0 of 1 | 0 | 0 | 0 | - / - / - | - | 0 (0) | - |" in text
    assert "| off | 1 of 1 | 1 | 1 | 1 |" in text


def test_each_count_and_variant_of_passes_has_its_docs_block():
    """50 passes into the passing block (a variant's named after it),
    another count into one named after the count: the moonshot's 200
    does not overwrite the 50-pass table."""
    config = evaluate_passing.CONFIG
    variants = config.parent / "passing_variants.yaml"
    assert evaluate_passing._block(config, None, 50) == "passing"
    assert evaluate_passing._block(config, None, 200) == "passing 200"
    assert evaluate_passing._block(variants, "geometric", 50) == \
        "passing passing_variants geometric"
    assert evaluate_passing._block(variants, "geometric", 200) == \
        "passing passing_variants geometric 200"
