"""The accuracy study (quadbat_drake/studies/accuracy.py): run i of the
study and its record."""

import dataclasses

from quadbat_drake.scenario import load_scenario, with_sections
from quadbat_drake.studies.accuracy import (
    KEPT,
    accuracy_case,
    accuracy_run,
    failed_accuracy_run,
)

PAPER = load_scenario()
FLIGHTS = {"paper": PAPER,
           "preset": with_sections(PAPER, controller=dict(preset="paper"))}


def test_more_seeds_extend_the_runs():
    """Run i is flight i mod the flight count at seed first + i div it."""
    name, scenario = accuracy_case(FLIGHTS, 40, 5)
    assert name == "preset" and scenario.seed == 42
    assert scenario == dataclasses.replace(FLIGHTS["preset"], seed=42)


def test_a_failed_run_is_a_record_of_the_same_keys():
    """The record of a run that raised has the keys of one that flew (the
    runner's resume checks them); a flight without a failure records
    None."""
    flown = accuracy_run(FLIGHTS, 0, 0)
    failed = failed_accuracy_run(FLIGHTS, 0, 0, RuntimeError("boom"))
    assert list(failed) == list(flown)
    assert set(KEPT) < set(flown)
    assert flown["hit"] is True and flown["failure"] is None
    assert (failed["flight"], failed["seed"], failed["hit"]) == ("paper", 0,
                                                                 False)
    assert failed["failure"] == "error: RuntimeError: boom"
