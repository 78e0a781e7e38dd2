"""The sensitivity study's rows (quadbat_drake/studies/sensitivity.py): the
world moves, the model does not; a run that stops early is a row; run i
of the study and its record."""

import dataclasses

from helpers import flatten

from quadbat_drake.scenario import Scenario, model_values
from quadbat_drake.studies.sensitivity import (
    ABSOLUTE,
    EXTRA,
    FACTORS,
    PARAMETERS,
    failed_sensitivity_run,
    measure,
    perturbations,
    sensitivity_case,
    sensitivity_run,
)
from quadbat_drake.world import draw_world, world_values

NOMINAL_MODEL = model_values(Scenario())


def _rows():
    return list(perturbations(Scenario()))


def test_every_row_believes_the_nominal_model():
    """In every row, the moved ones and the drawn ones alike, the
    controller believes the nominal quadrotor, ball and COR (a model left
    unset would follow the moved world: a matched run), and so derives
    the nominal controller (the motors' lead among its values)."""
    for name, by, scenario in _rows():
        assert model_values(scenario) == NOMINAL_MODEL, (name, by)
        assert scenario.controller == Scenario().controller, (name, by)


def test_each_row_moves_its_world_parameter_alone():
    """A single-parameter row's world differs from the matched row's in
    its own section only, and does differ; the draw is off there and on
    in the drawn rows."""
    rows = _rows()
    (_, _, matched), *others = rows
    assert matched.uncertainty.scale == 0
    matched_world = flatten(world_values(draw_world(matched)))
    count = sum(len(FACTORS + EXTRA.get(name, ())) for name in PARAMETERS)
    count += len(FACTORS) * len(ABSOLUTE)
    single = others[:count]
    sections = {name: section for name, (section, *_) in
                {**PARAMETERS, **ABSOLUTE}.items()}
    for name, by, scenario in single:
        assert scenario.uncertainty.scale == 0
        world = flatten(world_values(draw_world(scenario)))
        moved = {key.split(".")[0] for key in world
                 if world[key] != matched_world[key]}
        assert moved == {sections[name]}, (name, by)
        for section in {"quadrotor", "ball", "racket"} - moved:
            assert getattr(scenario, section) == getattr(matched, section)
    drawn = others[count:]
    assert [s.uncertainty.scale for _, _, s in drawn] == [1.0, 2.0, 1.0]
    for _, _, scenario in drawn:
        assert dataclasses.replace(scenario, uncertainty=matched.uncertainty,
                                   model=matched.model) == matched
    *_, (_, _, no_cor) = drawn
    assert no_cor.uncertainty.restitution == 0.0
    assert no_cor.uncertainty.quadrotor_mass == Scenario().uncertainty \
        .quadrotor_mass > 0


def test_a_run_stopped_before_the_spread_is_sampled_is_a_row():
    """A run that ends before SPREAD_TIME after the release (here the ball
    tracker fails before the throw under a drag coefficient of a million)
    is a failed row without a spread, not an error."""
    scenario = Scenario()
    scenario.ball.drag_coefficient = 1.0e6
    run = measure(scenario)
    assert run["success"] is False and run["failure"]
    assert run["spread"] is None


def test_more_seeds_extend_the_runs_and_a_failed_run_is_a_record():
    """Run i is row i mod the row count at seed first + i div it (so a
    study with more seeds keeps the runs of one with fewer); the record
    of a run that raised has the keys of one that flew (the runner's
    resume checks them), its row and seed."""
    base = dataclasses.replace(Scenario(), seed=7)
    rows = _rows()
    name, by, scenario = sensitivity_case(base, len(rows) + 2)
    assert (name, by) == rows[2][:2] and scenario.seed == 8
    assert scenario.model == rows[2][2].model
    flown = sensitivity_run(base, 0)
    failed = failed_sensitivity_run(base, 0, RuntimeError("boom"))
    assert list(failed) == list(flown)
    assert (failed["row"], failed["seed"], failed["success"]) == (
        "none", 7, False)
    assert failed["failure"] == "error: RuntimeError: boom"
    assert flown["error"] is None and flown["seed"] == 7
