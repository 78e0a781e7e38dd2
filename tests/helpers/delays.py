"""Shared by the tests of the radio link and the mocap latency
(test_delays*.py): the default scenario, its stabiliser period and mocap
frame, and a scenario with fields of one section replaced, validated."""

import dataclasses

from quadbat_drake.scenario import load_scenario, validate


SCENARIO = load_scenario()
STABILIZER_PERIOD = 1 / SCENARIO.controller.stabilizer_rate  # 2 ms
FRAME = 1 / SCENARIO.mocap.rate  # 5 ms


def _with(scenario, component, **changes):
    """`scenario` with fields of one section replaced, validated."""
    return validate(dataclasses.replace(scenario, **{
        component: dataclasses.replace(getattr(scenario, component),
                                       **changes)}))
