"""The Smith predictor's ablation (quadbat_drake/studies/smith_ablation.py):
its cells, run i of the study and its record."""

import dataclasses

from quadbat_drake.scenario import load_scenario
from quadbat_drake.studies.smith_ablation import (
    DELAYS,
    cells,
    failed_smith_run,
    smith_case,
    smith_run,
)

BASE = dataclasses.replace(load_scenario(), seed=3)
KINDS = ["subspace_lqr", "geometric"]


def test_a_cell_is_its_kind_delay_and_predictor():
    """Run i is cell i mod the cell count at seed first + i div it; its
    scenario flies the cell's kind over the cell's delay, with or without
    the predictor."""
    every = cells(KINDS)
    assert len(every) == 2 * len(DELAYS) * 2
    cell, scenario = smith_case(BASE, KINDS, len(every) + 11)
    assert cell == every[11] == ("geometric", DELAYS[1], False)
    assert scenario.seed == 4
    assert scenario.controller.kind == "geometric"
    assert scenario.link.delay == DELAYS[1]
    assert scenario.controller.smith_predictor is False


def test_a_failed_run_is_a_record_of_the_same_keys():
    """The record of a run that raised has the keys of one that flew (the
    runner's resume checks them)."""
    flown = smith_run(BASE, KINDS, 0)
    failed = failed_smith_run(BASE, KINDS, 0, RuntimeError("boom"))
    assert list(failed) == list(flown)
    assert (failed["kind"], failed["delay"], failed["smith"]) == (
        "subspace_lqr", DELAYS[0], True)
    assert failed["failure"] == "error: RuntimeError: boom"
    assert flown["error"] is None and flown["hit"] is True
