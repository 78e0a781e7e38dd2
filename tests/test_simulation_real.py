"""Whole-maneuver runs of the batting simulation (simulation.py) in real
flight conditions (mocap noise and latency, radio delay, Smith predictor,
ball tracker in the loop): batting like the paper over matched seeds, the
default world batted and identified, the planning latency, bit-identical
reruns, another seed's noise, one simulation and one diagram flying many
cases and drawn worlds, a case that needs another diagram, the Table 2
targets, and commands finite and within their limits."""

import dataclasses

import numpy as np
import pytest
from helpers import REFERENCE, eq31
from scipy.integrate import solve_ivp

from helpers.simulation import (
    RUNS,
    TABLE_2,
    TABLE_2_VARIANTS,
    _assert_same_logs,
    _matched,
)
from quadbat_drake.diagram import subsystem
from quadbat_drake.estimators.ball_tracker import BallTracker
from quadbat_drake.metrics import PAPER_TABLE_1, compute_metrics
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    load_scenario,
    thrust_band,
    with_model_pinned,
    with_perfect_sensing,
)
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    BallEstimate,
    Command,
    Impact,
)
from quadbat_drake.simulation import BattingSimulation, simulate, with_case
from quadbat_drake.world import draw_world, world_values


def _assert_same_planner(a, b):
    """The planners' end states agree: events, replans and the plan."""
    for field in ("phase", "plan_time", "replan_time", "replans",
                  "return_time", "failure"):
        assert getattr(a, field) == getattr(b, field), field
    for field in ("time", "position", "normal", "phi", "theta"):
        np.testing.assert_array_equal(getattr(a.terminal, field),
                                      getattr(b.terminal, field),
                                      err_msg=field)


@pytest.fixture(scope="module")
def matched_real_runs(real_scenario):
    """The default conditions in the world the controller believes, seeds
    0 to 4 (MATCHED_SEEDS): (result, metrics) of each."""
    matched = _matched(real_scenario)
    simulation = BattingSimulation(matched)
    runs = []
    for seed in MATCHED_SEEDS:
        result = simulation.fly(dataclasses.replace(matched, seed=seed))
        runs.append((result, compute_metrics(result)))
    return runs


MATCHED_SEEDS = range(5)


def test_real_conditions_bat_like_the_paper(real_scenario, real_diagram,
                                            matched_real_runs):
    """The default conditions (mocap noise 0.5 mm, 30 ms radio delay,
    Smith predictor on, ball tracker in the loop) in the world the
    controller believes, over the noise of five seeds: every one a hit at
    the planned T within 10 cm, and the median of each final-state error
    within Table 1 (one seed is one draw of the noise: the racket's y
    velocity at the bat, about 0.04 m/s, is 0.026 to 0.041 m/s over
    these seeds). Measured medians: aiming error 0.012 m; final-state
    errors 6 mm, 0.04 m/s and 0.001 rad at most."""
    s = real_scenario
    assert s.mocap.enabled
    assert s.mocap.position_noise == 0.0005
    assert s.link.delay == 0.03
    assert s.controller.smith_predictor
    assert isinstance(subsystem(real_diagram, "ground_station::ball_tracker"),
                      BallTracker)
    for result, metrics in matched_real_runs:
        assert metrics["hit"] is True
        assert "failure" not in metrics
        # The first impact is the bat, at the planned time (the batted ball
        # may then fall back onto the racket at home, under the target).
        assert Impact(result.impact).count >= 1
        assert metrics["batting_time"] == pytest.approx(
            result.planner.terminal.time - result.scenario.ball.release_time,
            abs=0.01)
        assert metrics["aiming_error"]["norm"] <= 0.10
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        assert np.median([abs(m["final_state_error"][key])
                          for _, m in matched_real_runs]) <= paper, key


def test_the_default_world_is_batted_and_identified(real_run):
    """The default scenario draws the world around its nominal values
    (uncertainty: seed 0 has a ball 3 % lighter with 12 % less drag, a
    centre of mass 3 mm off, rotors 5 % apart): still a hit within the
    0.15 m the 20-seed target allows the worst case, the drag identified
    within 5 % (for the model's ball mass) and the COR within 0.01 of
    the world's. Measured: aiming error 0.059 m, drag 1.2 % off, COR
    0.710 against 0.712 at the centre (the contact is off it)."""
    result, metrics = real_run
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.15
    world, model = result.world["ball"], result.scenario.ball
    equivalent = world["drag_coefficient"] * model.mass / world["mass"]
    assert metrics["identified"]["ball_drag_coefficient"] == pytest.approx(
        equivalent, rel=0.05)
    assert metrics["identified"]["restitution"] == pytest.approx(
        result.world["racket"]["restitution"], abs=0.01)


def test_real_planning_latency(real_scenario, real_run, default_run):
    """t_a is measured from the throw (ball.release_time, where the ball
    leaves its initial position): the tracker needs
    estimator.confirm_samples mocap frames before it predicts, so the
    first plan comes later than with the true ball state (at the
    release), but within the paper's 0.1 s. Measured: 0.06 s, the first
    planner tick after the ball estimate is valid."""
    result, metrics = real_run
    s = result.scenario
    np.testing.assert_array_equal(result.logs["ball_state"][0, :3],
                                  real_scenario.ball.initial_position)
    t_a = metrics["planning_latency"]
    assert t_a == result.planner.plan_time - s.ball.release_time
    assert s.estimator.confirm_samples / s.mocap.rate <= t_a
    assert t_a < PAPER_TABLE_1["planning_latency"]
    assert default_run[1]["planning_latency"] == pytest.approx(
        1.0 / s.link.rate)
    # On the planner's (link rate) tick grid.
    assert t_a * s.link.rate == pytest.approx(round(t_a * s.link.rate))
    # No trajectory is confirmed while the ball is held or at the throw;
    # one is when the plan is made.
    estimate, times = (result.logs["ball_estimate"],
                       result.logs["time"])
    valid = BallEstimate(estimate.T).valid
    assert not valid[times <= s.ball.release_time].any()
    assert valid[np.argmin(np.abs(times - result.planner.plan_time))] == 1.0


def test_real_runs_are_bit_identical(real_scenario, real_run):
    """With noise on, a fresh diagram with the same scenario and seed flies
    exactly the same run again."""
    result, _ = real_run
    again = simulate(scenario=real_scenario)
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)
    _assert_same_planner(again.planner, result.planner)


def _ball_flight_error(result):
    """Largest difference of the logged ball state, up to the first
    impact, from Eq. 31 (solve_ivp, tests/helpers.py) flown with the ball
    of `result.world` (the world drawn for the run)."""
    world = dataclasses.replace(result.scenario.ball, **result.world["ball"])
    t = result.logs["time"]
    # The sample at the release instant is logged before the release.
    before = (t < Impact(result.impact).time) & (t > world.release_time)
    x0 = np.concatenate([world.initial_position, world.initial_velocity])
    reference = solve_ivp(eq31(world), (world.release_time, t[before][-1]),
                          x0, t_eval=t[before], **REFERENCE).y.T
    return np.abs(result.logs["ball_state"][before] - reference).max()


def test_another_seed_changes_the_noise(real_scenario, real_run):
    """Another seed draws other mocap noise: the state estimates differ by
    noise-sized amounts already while hovering before the first plan
    (measured: up to 2.7 mm; the drawn quadrotors differ too). It draws
    another world as well (uncertainty.scale 1): the ball of each run
    flies Eq. 31 with its own world's drag coefficient and mass
    (result.world) from the same throw, to the integrator's accuracy
    (measured: 8e-11 m; bound 1e-8), which the other seed's ball misses
    by over 1 mm. The other seed still hits."""
    result, _ = real_run
    other = simulate(scenario=dataclasses.replace(
        real_scenario, seed=real_scenario.seed + 1))
    t = result.logs["time"]
    hover = t < result.planner.plan_time
    difference = np.abs(other.logs["estimated_state"][hover, :3]
                        - result.logs["estimated_state"][hover, :3]).max()
    assert 1e-4 < difference < 0.01
    assert other.world != result.world
    for run in (result, other):
        assert run.world == world_values(draw_world(run.scenario))
        assert _ball_flight_error(run) < 1e-8
    swapped = dataclasses.replace(other, world=result.world)
    assert _ball_flight_error(swapped) > 1e-3
    assert Impact(other.impact).count == 1


def test_one_real_simulation_flies_many_cases(real_scenario,
                                              real_simulation, real_run):
    """A campaign's worker builds the diagram once: after flying another
    throw, target and seed, the default case flies again bit for bit, and
    the other case equals a fresh diagram's run of it (the noise streams,
    delay lines, filters and tracker keep no state outside the Context)."""
    result, _ = real_run
    other = dataclasses.replace(
        real_scenario, seed=11,
        ball=dataclasses.replace(real_scenario.ball,
                                 initial_velocity=[1.45, 1.8, 5.55]),
        batting=dataclasses.replace(real_scenario.batting,
                                    target=[0.3, -0.2, 0.6]))
    flown = real_simulation.fly(other)
    _assert_same_logs(simulate(scenario=other), flown)
    assert flown.scenario.batting.target == [0.3, -0.2, 0.6]
    again = real_simulation.fly()
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)
    _assert_same_planner(again.planner, result.planner)


def test_one_diagram_flies_every_drawn_world(real_scenario):
    """With the world drawn from the seed (uncertainty.scale 1), the
    diagram a BattingSimulation built for seed 0 flies seed 1 in seed 1's
    world and then seed 0 again, each exactly (bit for bit) as a fresh
    BattingSimulation of its own scenario does, and each result's world is
    world_values(draw_world(its scenario)); the two worlds differ, and so
    do their logs (the test fails if seed 0 flew in seed 1's world). On
    the first 0.3 s of the default scenario's throw (no hover: the first
    plan, the ball's flight and the start of the manoeuvre), and on the
    Eq. 2 world and perfect sensing (their own plants and ball tracker);
    the COR, set at an impact, is BallPlant's test."""
    short = dataclasses.replace(real_scenario, duration=0.3,
                                ball=dataclasses.replace(real_scenario.ball,
                                                         release_time=0.0))
    for scenario in (short, _with_uncertainty(load_scenario(
            DEFAULT_SCENARIO_PATH.parent / "paper_world.yaml"), short),
            with_perfect_sensing(short)):
        seed_1 = dataclasses.replace(scenario, seed=1)
        simulation = BattingSimulation(scenario)
        built = simulation.diagram
        one = simulation.fly(seed_1)
        zero = simulation.fly(scenario)
        assert simulation.diagram is built
        for flown, fresh in ((one, BattingSimulation(seed_1).fly()),
                             (zero, BattingSimulation(scenario).fly())):
            _assert_same_logs(flown, fresh)
            np.testing.assert_array_equal(flown.impact, fresh.impact)
            assert flown.world == fresh.world == world_values(
                draw_world(flown.scenario))
        assert one.world != zero.world
        for name in ("quadrotor_state", "ball_state"):
            assert np.abs(one.logs[name] - zero.logs[name]).max() > 1e-5, \
                name


def _with_uncertainty(scenario, like):
    """`scenario` flown as `like` (its duration and ball), with `like`'s
    uncertainty (so that its seed draws a world)."""
    return dataclasses.replace(scenario, duration=like.duration,
                               ball=like.ball, uncertainty=like.uncertainty)


def test_another_world_flies_on_the_diagram_when_the_model_is_pinned(
        real_scenario):
    """A case that moves world values (a heavier quadrotor, a wind, a
    livelier racket) flies on a diagram built for the nominal world, as
    a fresh diagram of it does, when the model is pinned (a sensitivity
    row); with the model unset it would believe the moved values, and is
    refused naming the model. On the first 0.3 s of the throw."""
    short = dataclasses.replace(real_scenario, duration=0.3,
                                ball=dataclasses.replace(real_scenario.ball,
                                                         release_time=0.0))
    pinned = with_model_pinned(short)
    moved = dataclasses.replace(
        pinned,
        quadrotor=dataclasses.replace(pinned.quadrotor, mass=0.75,
                                      disturbance_force=[0.1, 0.0, 0.0]),
        racket=dataclasses.replace(pinned.racket, restitution=0.8))
    flown = BattingSimulation(pinned).fly(moved)
    _assert_same_logs(flown, simulate(scenario=moved))
    assert flown.world == world_values(draw_world(moved)) != world_values(
        draw_world(pinned))
    unpinned = dataclasses.replace(short, quadrotor=moved.quadrotor)
    with pytest.raises(ValueError, match="^model: the case believes"):
        BattingSimulation(short).fly(unpinned)


def test_a_case_that_needs_another_diagram_is_refused(real_scenario,
                                                      real_simulation):
    """Only the throw, the target, the seed and the world are set in the
    Context: a case that differs in anything else names the section, and
    one whose motors have no lag (a world value, but a state the diagram
    has) names the time constant; fly_shared builds such a case a
    diagram of its own instead."""
    other = dataclasses.replace(
        real_scenario, link=dataclasses.replace(real_scenario.link,
                                                delay=0.04))
    with pytest.raises(ValueError, match="^link: the case differs"):
        real_simulation.fly(other)
    pinned = with_model_pinned(real_scenario)
    no_lag = dataclasses.replace(pinned, quadrotor=dataclasses.replace(
        pinned.quadrotor, motor_time_constant_up=0.0,
        motor_time_constant_down=0.0))
    with pytest.raises(ValueError,
                       match="^quadrotor.motor_time_constant_up: the case"):
        with_case(pinned, no_lag)


@pytest.mark.parametrize("variant", TABLE_2_VARIANTS)
def test_table_2_targets_in_real_conditions(variant):
    """Under the default (real) conditions each Table 2 target is hit with
    each aiming-error component within 15 cm. Measured (x, y, z) m, seed 0:
    x* = -1.0: (0.030, 0.006, -0.013); -0.5: (0.021, 0.006, -0.006);
    0.5: (-0.001, 0.011, -0.002); 1.0: (-0.007, 0.005, -0.002)."""
    scenario = load_scenario(TABLE_2, variant=variant)
    assert scenario.mocap.enabled and scenario.link.delay > 0
    assert scenario.controller.smith_predictor
    metrics = compute_metrics(simulate(scenario=scenario))
    assert metrics["hit"] is True
    for key in ("x", "y", "z"):
        assert abs(metrics["aiming_error"][key]) <= 0.15, key


@pytest.mark.parametrize("which", RUNS)
def test_commands_are_finite_and_within_limits(request, which):
    """Throughout the run the LQR's command is finite with thrust in the
    band that leaves each rotor controller.thrust_margin of its range for
    the torques (1.2 to 22.8 N) and |phi_d|, |theta_d| <= max_tilt (derived
    from the band: 1.27 rad), and the stabiliser's control is finite.
    Measured: thrust 5.6 to 8.6 N, tilt up to 0.34 rad with the true
    state; 5.2 to 8.8 N, 0.35 rad in real conditions."""
    fixture, _ = RUNS[which]
    result, _ = request.getfixturevalue(fixture)
    command, control = result.logs["command"], result.logs["control"]
    assert np.isfinite(command).all()
    assert np.isfinite(control).all()
    scenario = result.scenario
    low, high = thrust_band(scenario.controller, scenario.quadrotor)
    assert (low, high) == pytest.approx((1.2, 22.8))
    assert scenario.controller.max_tilt == pytest.approx(
        np.arccos(scenario.quadrotor.mass * 9.81 / high), abs=1e-3)
    thrust = Command(command.T).U1
    assert (thrust >= low).all()
    assert (thrust <= high).all()
    assert (np.abs(command[:, COMMAND_ATTITUDE])
            <= scenario.controller.max_tilt).all()
