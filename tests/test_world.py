"""The world drawn around its nominal values (quadbat_drake/world.py):
draw_world off at scale 0, reproducible per seed, one deviation moving
its own values only, the clipping that keeps every value physical, the
centre-of-mass offset left alone for Eq. 2 dynamics, the spread over many
seeds against the requested standard deviation, and world_values as the
record from which a case flies the same world again."""

import copy
import dataclasses
import json

import numpy as np
import pytest
from helpers import flatten, get_path, set_path

from quadbat_drake.scenario import (
    ModelParams,
    Scenario,
    UncertaintyParams,
    believed,
    scenario_to_dict,
    validate,
)
from quadbat_drake.scenario.checks import check_ranges
from quadbat_drake.world import (
    MIN_FACTOR,
    MIN_RESTITUTION,
    draw_world,
    world_values,
)

NOMINAL = Scenario()

# uncertainty.* deviation -> the world values it draws (world_values keys).
DRAWS = {
    "quadrotor_mass": {"quadrotor.mass"},
    "quadrotor_inertia": {"quadrotor.inertia"},
    "rotor_thrust": {"quadrotor.rotor_thrust_gains"},
    "motor_time_constant": {"quadrotor.motor_time_constant_up",
                            "quadrotor.motor_time_constant_down"},
    "center_of_mass_offset": {"quadrotor.center_of_mass_offset"},
    "wind_force": {"quadrotor.disturbance_force"},
    "ball_drag_coefficient": {"ball.drag_coefficient"},
    "ball_mass": {"ball.mass"},
    "restitution": {"racket.restitution", "racket.rim_restitution"},
}
# The values drawn as a factor on the nominal one (the others: an offset
# added to it, in m or N).
RELATIVE = {"quadrotor.mass", "quadrotor.inertia",
            "quadrotor.rotor_thrust_gains",
            "quadrotor.motor_time_constant_up",
            "quadrotor.motor_time_constant_down", "ball.drag_coefficient",
            "ball.mass", "racket.restitution", "racket.rim_restitution"}


def _scenario(*, seed=0, dynamics=None, **deviations) -> Scenario:
    """The defaults with another seed, quadrotor.dynamics and uncertainty
    fields; a new Scenario, settled."""
    quadrotor = (NOMINAL.quadrotor if dynamics is None else
                 dataclasses.replace(NOMINAL.quadrotor, dynamics=dynamics))
    return dataclasses.replace(
        NOMINAL, seed=seed, quadrotor=quadrotor,
        uncertainty=dataclasses.replace(NOMINAL.uncertainty, **deviations))


def _values(scenario) -> dict:
    """world_values of the world drawn for `scenario`, flat."""
    return flatten(world_values(draw_world(scenario)))


def _differences(a: dict, b: dict) -> set:
    assert a.keys() == b.keys()
    return {key for key in a if a[key] != b[key]}


# The model's values (model.* key paths).
MODEL_KEYS = {f"model.{section}.{name}"
              for section, fields in scenario_to_dict(ModelParams()).items()
              for name in fields}


def _pinned(world: Scenario, scenario: Scenario) -> Scenario:
    """`world` believing what `scenario` believes: its model.* set to
    `scenario`'s beliefs (a new Scenario, settled for them)."""
    pinned = copy.deepcopy(world)
    beliefs = believed(scenario)
    for key in MODEL_KEYS:
        set_path(pinned, key,
                 copy.deepcopy(get_path(beliefs, key.removeprefix("model."))))
    return dataclasses.replace(pinned)


def test_draws_cover_the_uncertainty_section():
    """DRAWS names every deviation of uncertainty: but scale, and the
    values they draw are exactly world_values' (a new field needs a case
    here); at scale 0 world_values is the nominal values."""
    fields = {f.name for f in dataclasses.fields(UncertaintyParams)}
    assert set(DRAWS) == fields - {"scale"}
    nominal = _values(_scenario(scale=0.0))
    assert set().union(*DRAWS.values()) == nominal.keys()
    assert RELATIVE <= nominal.keys()
    for key, value in nominal.items():
        assert value == get_path(NOMINAL, key), key


def test_scale_zero_returns_the_scenario_unchanged():
    """uncertainty.scale 0 switches the draw off, whatever the deviations
    and the seed: draw_world returns the scenario itself."""
    scenario = _scenario(seed=5, scale=0.0, quadrotor_mass=0.5,
                         restitution=10.0)
    before = scenario_to_dict(scenario)
    assert draw_world(scenario) is scenario
    assert scenario_to_dict(scenario) == before


def test_same_seed_same_world_other_seed_another():
    """The same seed draws the same world, from a fresh scenario too; the
    scenario drawn from is left alone, and the world differs from it in
    the drawn values (each of them: the default deviations are all
    positive) and, the world being a Scenario settled for its own drawn
    mass and motors, in the derived controller.max_tilt and
    feedforward_lead (which the simulation does not use: its controllers
    are built from believed(scenario)). Another
    seed draws other values, every one of them (the wind's z stays 0: only
    x and y are drawn)."""
    scenario = _scenario(seed=3)
    before = scenario_to_dict(scenario)
    world = draw_world(scenario)
    assert scenario_to_dict(scenario) == before
    assert world_values(world) == world_values(draw_world(scenario))
    assert world_values(world) == world_values(draw_world(_scenario(seed=3)))
    drawn = set(_values(scenario))
    assert _differences(flatten(scenario_to_dict(world)),
                        flatten(scenario_to_dict(scenario))) == drawn | {
        "controller.max_tilt", "controller.feedforward_lead"}
    values, other = _values(scenario), _values(_scenario(seed=4))
    for key in drawn:
        a, b = np.atleast_1d(values[key]), np.atleast_1d(other[key])
        if key == "quadrotor.disturbance_force":
            a, b = a[:2], b[:2]
            assert values[key][2] == other[key][2] == 0.0
        assert np.all(a != b), key


@pytest.mark.parametrize("deviation", DRAWS)
def test_one_deviation_moves_its_own_values_only(deviation):
    """Each deviation is drawn from its own fixed place in the seed's
    stream: doubling one changes exactly the values it draws, each by
    twice its draw (1 + 2 sigma z; an offset 2 sigma z; none clipped at
    the defaults), and setting it to 0 puts them back to nominal; every
    other drawn value stays bit for bit. Over five seeds."""
    sigma = getattr(NOMINAL.uncertainty, deviation)
    for seed in range(5):
        base = _values(_scenario(seed=seed))
        doubled = _values(_scenario(seed=seed, **{deviation: 2 * sigma}))
        off = _values(_scenario(seed=seed, **{deviation: 0.0}))
        assert _differences(doubled, base) == DRAWS[deviation]
        assert _differences(off, base) == DRAWS[deviation]
        for key in DRAWS[deviation]:
            nominal = np.asarray(get_path(NOMINAL, key), dtype=float)
            np.testing.assert_array_equal(off[key], nominal)
            if key in RELATIVE:
                change = np.asarray(base[key]) / nominal - 1.0
                twice = np.asarray(doubled[key]) / nominal - 1.0
            else:
                change = np.asarray(base[key]) - nominal
                twice = np.asarray(doubled[key]) - nominal
            np.testing.assert_allclose(twice, 2 * change, rtol=1e-9,
                                       atol=1e-15, err_msg=key)


def test_scale_multiplies_every_deviation():
    """scale 2 draws the world of every deviation doubled (to rounding:
    the product scale * sigma is formed in another order)."""
    doubled = {name: 2 * getattr(NOMINAL.uncertainty, name)
               for name in DRAWS}
    for seed in (0, 9):
        a = _values(_scenario(seed=seed, scale=2.0))
        b = _values(_scenario(seed=seed, **doubled))
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-14,
                                       atol=1e-18, err_msg=key)


def test_motor_lag_up_and_down_share_one_factor():
    """One draw scales both motor time constants (a slower motor is
    slower both ways): their ratio stays the nominal 1:2."""
    for seed in range(5):
        values = _values(_scenario(seed=seed, motor_time_constant=0.3))
        up = values["quadrotor.motor_time_constant_up"]
        down = values["quadrotor.motor_time_constant_down"]
        assert up != NOMINAL.quadrotor.motor_time_constant_up
        assert up / NOMINAL.quadrotor.motor_time_constant_up == \
            pytest.approx(down / NOMINAL.quadrotor.motor_time_constant_down,
                          rel=1e-15)


HUGE = {name: 10.0 for name in DRAWS}  # 1000 % (10 m, 10 N) deviations


def test_clipping_keeps_every_value_physical():
    """With deviations of 10 (the quadrotor's mass alone, then all of
    them) over 200 seeds: every relative value is at least MIN_FACTOR
    times its nominal one, and exactly that for the draws below it (about
    half of them: 1 + 10 z < 0.1 for z < -0.09); the COR (a factor on
    it too) lies in [MIN_FACTOR 0.7, 1], inside (0, 1], with both ends
    reached, and the rim's at most the centre's; every drawn world,
    believing the nominal values, keeps every range rule (a world this
    heavy may not lift off: validate refuses such a file, a draw is
    flown as drawn). A racket of nominal COR 0.05 (rim 0.04) reaches the floor
    MIN_RESTITUTION instead of MIN_FACTOR 0.05."""
    seeds = range(200)
    masses = np.array([_values(_scenario(seed=seed, quadrotor_mass=10.0))[
        "quadrotor.mass"] for seed in seeds])
    floor = MIN_FACTOR * NOMINAL.quadrotor.mass
    assert masses.min() == floor
    assert 0.3 < np.mean(masses == floor) < 0.6
    assert masses.max() > 5 * NOMINAL.quadrotor.mass  # the draw is wide
    hits = {key: 0 for key in RELATIVE}
    cor = []
    for seed in seeds:
        scenario = _scenario(seed=seed, **HUGE)
        world = draw_world(scenario)
        check_ranges(_pinned(world, scenario))
        values = flatten(world_values(world))
        for key in RELATIVE - {"racket.restitution",
                               "racket.rim_restitution"}:
            ratio = (np.asarray(values[key])
                     / np.asarray(get_path(NOMINAL, key)))
            assert np.all(ratio >= MIN_FACTOR * (1 - 1e-15)), key
            hits[key] += np.any(ratio <= MIN_FACTOR * (1 + 1e-15))
        centre = values["racket.restitution"]
        rim = values["racket.rim_restitution"]
        assert 0 < MIN_RESTITUTION <= centre <= 1.0
        assert MIN_RESTITUTION <= rim <= centre
        cor.append(centre)
    assert min(cor) == MIN_FACTOR * NOMINAL.racket.restitution
    assert max(cor) == 1.0
    assert all(hits[key] > 0 for key in hits if "restitution" not in key)
    dead = dataclasses.replace(NOMINAL.racket, restitution=0.05,
                               rim_restitution=0.04)
    cor, rims = [], []
    for seed in seeds:
        world = draw_world(dataclasses.replace(
            _scenario(seed=seed, restitution=10.0), racket=dead))
        cor.append(world.racket.restitution)
        rims.append(world.racket.rim_restitution)
    assert min(cor) == min(rims) == MIN_RESTITUTION
    assert max(cor) == 1.0
    assert np.all(np.array(rims) <= cor)


def test_center_of_mass_offset_not_drawn_for_eq2_dynamics():
    """quadrotor.dynamics "paper" (Eq. 2, which has no centre-of-mass
    offset): the offset stays at its nominal zero however large its
    deviation, and the drawn world validates; every other value is the
    one rigid_body dynamics draws from the same seed (the offset's draws
    are still taken from the stream)."""
    for seed in range(5):
        paper = _values(_scenario(seed=seed, dynamics="paper", **HUGE))
        rigid = _values(_scenario(seed=seed, dynamics="rigid_body", **HUGE))
        assert paper["quadrotor.center_of_mass_offset"] == [0.0, 0.0, 0.0]
        assert np.all(np.abs(rigid["quadrotor.center_of_mass_offset"]) > 0)
        assert _differences(paper, rigid) == {
            "quadrotor.center_of_mass_offset"}
        scenario = _scenario(seed=seed, dynamics="paper", **HUGE)
        validate(_pinned(draw_world(scenario), scenario))


def test_spread_over_seeds_matches_the_requested_deviation():
    """Over 2000 seeds the relative deviation of the quadrotor's mass
    (requested: 4 %) and of the ball's drag coefficient (20 %) have those
    standard deviations and zero mean, and are uncorrelated. Sampling
    tolerance: 4 standard errors, 4 / sqrt(2 (N - 1)) = 6.3 % of sigma for
    the spread, 4 sigma / sqrt(N) for the mean, 4 / sqrt(N) = 0.09 for the
    correlation (the seeds are fixed, so the test is deterministic;
    measured: within 1.5 standard errors)."""
    n = 2000
    requested = {"quadrotor.mass": 0.04, "ball.drag_coefficient": 0.20}
    draws = {key: [] for key in requested}
    for seed in range(n):
        values = _values(_scenario(seed=seed, quadrotor_mass=0.04,
                                   ball_drag_coefficient=0.20))
        for key in requested:
            draws[key].append(values[key] / get_path(NOMINAL, key) - 1.0)
    for key, sigma in requested.items():
        x = np.array(draws[key])
        print(f"\n{key}: std {x.std(ddof=1) / sigma:.4f} sigma, mean "
              f"{x.mean() / sigma:+.4f} sigma")
        assert x.std(ddof=1) == pytest.approx(
            sigma, rel=4 / np.sqrt(2 * (n - 1)))
        assert abs(x.mean()) < 4 * sigma / np.sqrt(n)
    r = np.corrcoef(draws["quadrotor.mass"],
                    draws["ball.drag_coefficient"])[0, 1]
    assert abs(r) < 4 / np.sqrt(n)


@pytest.mark.parametrize("seed, deviations", [
    (0, {}), (1, {}), (7, {"dynamics": "paper"}), (2, HUGE)],
    ids=["seed0", "seed1", "paper_dynamics", "clipped"])
def test_world_values_fly_the_same_world_again(seed, deviations):
    """world_values is the whole record of a drawn world: its values put
    into the scenario with uncertainty.scale 0 give a scenario whose
    draw_world is that world (world_values equal, and the quadrotor, ball
    and racket sections equal), clipped draws included; and the record
    survives JSON (metrics.json) exactly. With model.* pinned to what the
    scenario believed (else the controller would believe the drawn values)
    the replay validates and believes the same."""
    scenario = _scenario(seed=seed, **deviations)
    world = draw_world(scenario)
    values = world_values(world)
    replay = copy.deepcopy(scenario)
    for key, value in flatten(values).items():
        set_path(replay, key, copy.deepcopy(value))
    replay = dataclasses.replace(replay, uncertainty=dataclasses.replace(
        replay.uncertainty, scale=0.0))
    again = draw_world(replay)
    assert world_values(again) == values
    for section in ("quadrotor", "ball", "racket"):
        assert getattr(again, section) == getattr(world, section), section
    assert json.loads(json.dumps(values)) == values
    pinned = _pinned(replay, scenario)
    validate(pinned)
    assert world_values(draw_world(pinned)) == values
    for key in MODEL_KEYS:
        key = key.removeprefix("model.")
        assert get_path(believed(pinned), key) == get_path(
            believed(scenario), key), key
    assert pinned.controller == scenario.controller


def test_drawn_inertia_is_a_rigid_body():
    """Over 2000 seeds at twice the default inertia deviation, each drawn
    principal moment is at most the sum of the other two (the triangle
    inequality Drake's SpatialInertia checks); some draws are clipped to
    it, and those stay valid scenarios."""
    clipped = 0
    for seed in range(2000):
        scenario = _scenario(seed=seed, quadrotor_inertia=0.2)
        inertia = draw_world(scenario).quadrotor.inertia
        assert 2 * max(inertia) <= sum(inertia) * (1 + 1e-12)
        clipped += 2 * max(inertia) == pytest.approx(sum(inertia))
    assert clipped > 0
