"""Shared by the tests of the batting diagram and of whole runs
(test_diagram.py, test_simulation*.py): the shipped scenario files, the
scenario with another controller or in the world the controller believes,
what each logged signal is logged from, and comparisons of two runs'
logs."""

import dataclasses

import numpy as np

from quadbat_drake.diagram import LOGGED
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, variants


TABLE_2 = DEFAULT_SCENARIO_PATH.parent / "table2.yaml"
TABLE_2_VARIANTS = variants(TABLE_2)
PERFECT_SENSING = DEFAULT_SCENARIO_PATH.parent / "perfect_sensing.yaml"


def _matched(scenario):
    """`scenario` in the world the controller believes: no uncertainty
    draw (the rigid-body world stays)."""
    return dataclasses.replace(scenario, uncertainty=dataclasses.replace(
        scenario.uncertainty, scale=0.0))


# Systems other than the loggers of the two diagrams.
PERFECT_SYSTEMS = {"quadrotor", "ball", "true_state", "ball_tracker",
                   "restitution_estimator", "planner", "smith_predictor",
                   "lqr", "stabilizer"}
REAL_SYSTEMS = (PERFECT_SYSTEMS - {"true_state"}) | {"mocap", "estimator",
                                                     "radio_link"}


# The system and port each LOGGED signal is taken from.
LOGGED_SOURCES = {
    "quadrotor_state": ("quadrotor", "state"),
    "rotor_thrusts": ("quadrotor", "rotor_thrusts"),
    "ball_state": ("ball", "state"), "impact": ("ball", "impact"),
    "reference": ("planner", "desired_state"),
    "feedforward": ("planner", "feedforward"),
    "command": ("lqr", "command"), "control": ("stabilizer", "control"),
    "estimated_state": ("estimator", "estimated_state"),
    "predicted_state": ("smith_predictor", "predicted_state"),
    "disturbance": ("smith_predictor", "disturbance"),
    "ball_estimate": ("ball_tracker", "ball_estimate"),
    "prediction": ("ball_tracker", "prediction"),
    "restitution": ("restitution_estimator", "restitution"),
    "aim": ("learner", "aim"),
}


def _logged_in(systems):
    """The LOGGED names whose system is among `systems`."""
    assert set(LOGGED_SOURCES) == set(LOGGED)
    return {name for name, (system, _) in LOGGED_SOURCES.items()
            if system in systems}


def _assert_same_logs(a, b):
    assert a.logs.keys() == b.logs.keys()
    for name in a.logs:
        np.testing.assert_array_equal(a.logs[name], b.logs[name],
                                      err_msg=name)


RUNS = {"perfect": ("default_run", PERFECT_SYSTEMS),
        "real": ("real_run", REAL_SYSTEMS)}
