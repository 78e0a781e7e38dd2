"""Two quadrotors passing a ball, the world part (quadbat_drake/passing.py):
each vehicle's scenario, the world of both in which the ball bats off
either racket, the separation of the vehicles, and the passing section's
checks."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from quadbat_drake.diagram import subsystem
from quadbat_drake.passing_diagram import (
    VEHICLES,
    b_seed,
    make_passing_world,
    separations,
    vehicle_scenarios,
)
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import ScenarioError, scenario_from_yaml
from quadbat_drake.signals import BallState, Impact, QuadrotorState
from quadbat_drake.world import draw_world

PASSING = """
seed: 7
quadrotor: {initial_position: [0.0, 0.0, 0.4], home_position: [0.0, 0.0, 0.4]}
juggling: {enabled: true}
passing: {enabled: true, separation: 2.0}
"""


def test_each_vehicle_aims_at_the_other_from_its_own_station():
    """a keeps the scenario's positions and seed and aims at b's batting
    point; b flies from 2 m further along x, aims at a's, and draws its
    world from a seed of its own around the same model."""
    scenario = scenario_from_yaml(PASSING)
    a, b = vehicle_scenarios(scenario)
    assert (a.seed, a.quadrotor) == (scenario.seed, scenario.quadrotor)
    assert a.juggling.batting_point == [2.0, 0.0]
    assert b.quadrotor.initial_position == [2.0, 0.0, 0.4]
    assert b.quadrotor.home_position == [2.0, 0.0, 0.4]
    assert b.juggling.batting_point == [0.0, 0.0]
    assert b.seed == b_seed(scenario.seed) != scenario.seed
    assert (b.quadrotor.mass, b.model) == (a.quadrotor.mass, a.model)
    world_a, world_b = draw_world(a), draw_world(b)
    assert world_a.quadrotor == draw_world(scenario).quadrotor
    assert world_a.ball == draw_world(scenario).ball
    assert world_b.quadrotor.mass != world_a.quadrotor.mass
    assert world_b.racket.restitution != world_a.racket.restitution


def _hovering_world(ball_start):
    """The passing world of the nominal vehicles (no draw), both held at
    hover thrust, the ball released at rest from `ball_start` at t = 0,
    on the scenario's integrator; (diagram, simulator)."""
    scenario = scenario_from_yaml(PASSING + "uncertainty: {scale: 0}\n"
                                  "ball: {release_time: 0.0}\n")
    worlds = [draw_world(v) for v in vehicle_scenarios(scenario)]
    world = make_passing_world(worlds)
    simulator = Simulator(world)
    ApplySimulatorConfig(scenario.simulation.simulator, simulator)
    context = simulator.get_mutable_context()
    for name, vehicle in zip(VEHICLES, worlds):
        world.GetInputPort(f"{name}_control").FixValue(
            context, [hover_thrust(vehicle.quadrotor), 0.0, 0.0, 0.0])
    ball = subsystem(world, "ball")
    ball.set_initial_state(ball.GetMyMutableContextFromRoot(context),
                           ball_start, [0.0, 0.0, 0.0])
    return world, simulator


def test_the_world_holds_both_vehicles_and_the_ball_bats_off_either():
    """Named ports for each vehicle; two vehicles at hover stay at their
    stations; a ball dropped over b's racket bounces off b's, and the
    impact says so."""
    world, simulator = _hovering_world([2.0, 0.0, 0.8])
    assert [world.get_input_port(i).get_name()
            for i in range(world.num_input_ports())] == [
        "quadrotor_a_control", "quadrotor_b_control"]
    assert {world.get_output_port(i).get_name()
            for i in range(world.num_output_ports())} == {
        "quadrotor_a_state", "quadrotor_a_rotor_thrusts",
        "quadrotor_b_state", "quadrotor_b_rotor_thrusts",
        "ball_state", "impact"}
    # In 2 ms steps, as the stabilisers' updates make them in a run: the
    # impact witnesses' gate counts on Simulator steps of at most the
    # integrator's maximum step, and a diagram without events takes
    # longer ones.
    for t in np.arange(1, 151) * 0.002:
        simulator.AdvanceTo(t)
    context = simulator.get_context()
    a, b = (QuadrotorState(world.GetOutputPort(f"{name}_state").Eval(
        context)) for name in VEHICLES)
    np.testing.assert_allclose([a.x, a.y, a.z], [0.0, 0.0, 0.4], atol=1e-6)
    np.testing.assert_allclose([b.x, b.y, b.z], [2.0, 0.0, 0.4], atol=1e-6)
    impact = Impact(world.GetOutputPort("impact").Eval(context))
    assert (impact.count, impact.racket) == (1, 1)
    assert BallState(world.GetOutputPort("ball_state").Eval(context)).vz > 0


def test_separations_are_the_distances_between_the_centres_of_mass():
    a = np.zeros((2, 12))
    b = np.zeros((2, 12))
    b[:, :3] = [[2.0, 0.0, 0.0], [0.6, 0.8, 0.0]]
    np.testing.assert_allclose(separations(a, b), [2.0, 1.0])


@pytest.mark.parametrize("text, message", [
    ("passing: {enabled: true}", "passing.enabled: needs juggling.enabled"),
    ("juggling: {enabled: true}\npassing: {enabled: true, separation: 1.5,"
     " min_separation: 1.5}",
     r"passing.min_separation: must be below passing.separation \(1.5 m\)"),
    ("passing: {passes: 0}", "passing.passes: must be at least 1"),
])
def test_a_passing_section_that_cannot_fly_is_refused(text, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_yaml(text)


def test_a_scenario_without_passing_is_unchanged():
    """The section defaults to off, and a vehicle's scenario is a
    scenario like any other (a replaced copy)."""
    scenario = scenario_from_yaml("")
    assert scenario.passing.enabled is False
    a, _ = vehicle_scenarios(dataclasses.replace(scenario))
    assert a.quadrotor == scenario.quadrotor


def test_each_vehicle_aims_beyond_the_other_s_home_by_the_offset():
    """passing.batting_offset moves each batting point away from the
    other vehicle; the homes stay."""
    scenario = scenario_from_yaml(PASSING)
    a, b = vehicle_scenarios(dataclasses.replace(
        scenario, passing=dataclasses.replace(scenario.passing,
                                              batting_offset=0.1)))
    assert a.juggling.batting_point == pytest.approx([2.1, 0.0])
    assert b.juggling.batting_point == pytest.approx([-0.1, 0.0])
    assert b.quadrotor.home_position == [2.0, 0.0, 0.4]


def test_the_variants_file_is_passing_yaml_with_one_thing_moved():
    """passing_variants.yaml's paper_racket is passing.yaml's scenario;
    each other variant differs from it in its one value."""
    from quadbat_drake.scenario import (
        DEFAULT_SCENARIO_PATH,
        load_scenario,
        scenario_to_dict,
        variants,
    )
    files = DEFAULT_SCENARIO_PATH.parent
    path = files / "passing_variants.yaml"
    base = load_scenario(files / "passing.yaml")
    assert scenario_to_dict(load_scenario(path, variant="paper_racket")) \
        == scenario_to_dict(base)
    moved = {"separation_1.5": ("passing", "separation", 1.5),
             "separation_3.0": ("passing", "separation", 3.0),
             "apex_1.0": ("juggling", "apex_height", 1.0),
             "apex_2.0": ("juggling", "apex_height", 2.0),
             "lively_racket": ("racket", "restitution", 0.85),
             "geometric": ("controller", "kind", "geometric")}
    assert set(variants(path)) == {"paper_racket", *moved}
    for name, (section, key, value) in moved.items():
        flown = load_scenario(path, variant=name)
        assert getattr(getattr(flown, section), key) == value
        changed = {s for s, v in scenario_to_dict(flown).items()
                   if v != scenario_to_dict(base)[s]}
        assert changed == {section}, name
