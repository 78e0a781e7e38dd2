"""Whole-maneuver runs of the batting simulation (simulation.py) with the
true state fed back: the paper's experiment batted as in the paper, the
Table 2 targets and their shipped variants, Drake's LQR solver flying the
same maneuver, bit-identical reruns, the paper preset's miss, fixed steps
against error-controlled ones, and the logs (uniformly sampled, starting
at the initial state). Real flight conditions are in
test_simulation_real.py, the diagram's structure in test_diagram.py."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig

from helpers.simulation import (
    RUNS,
    TABLE_2,
    TABLE_2_VARIANTS,
    _assert_same_logs,
    _logged_in,
    _matched,
)
from quadbat_drake.diagram import LOGGED
from quadbat_drake.diagram import log_rate as log_rate_of
from quadbat_drake.metrics import (
    HOME_TOLERANCE,
    PAPER_TABLE_1,
    compute_metrics,
)
from quadbat_drake.scenario import (
    load_scenario,
    scenario_to_dict,
    with_perfect_sensing,
)
from quadbat_drake.signals import (
    IMPACT_VELOCITY_AFTER,
    Aim,
    BallEstimate,
    Disturbance,
    Impact,
    Prediction,
    RestitutionEstimate,
    size,
)
from quadbat_drake.simulation import end_time, simulate


def _with_controller(scenario, **changes):
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller,
                                                 **changes))


def test_perfect_sensing_bats_like_the_paper(default_run):
    """With the true state: one impact, aiming error within 5 cm, every
    final-state error within Table 1, and home again by the end.
    Measured: aiming error 1.1 cm; final-state errors at most 10 mm,
    0.003 m/s and 0.0001 rad; the bat 1.2 ms before the planned 1.18 s."""
    result, metrics = default_run
    assert Impact(result.impact).count == 1
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.05
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        assert abs(metrics["final_state_error"][key]) <= paper, key
    assert metrics["home_error"] <= HOME_TOLERANCE
    assert metrics["return_time"] is not None
    assert metrics["batting_time"] == pytest.approx(
        PAPER_TABLE_1["batting_time"], abs=0.02)


@pytest.mark.parametrize("variant", TABLE_2_VARIANTS)
def test_table_2_targets_are_hit(variant):
    """With the true state, in the world the controller believes, each
    Table 2 target is batted to within 10 cm."""
    metrics = compute_metrics(simulate(
        scenario=_matched(with_perfect_sensing(
            load_scenario(TABLE_2, variant=variant)))))
    assert metrics["hit"] is True
    assert metrics["aiming_error"]["norm"] <= 0.10


def test_four_table_2_variants_are_shipped():
    """The four targets x* = -1.0, -0.5, 0.5, 1.0 of Table 2, each the
    paper's experiment but for its target."""
    paper = scenario_to_dict(load_scenario())
    targets = []
    for variant in TABLE_2_VARIANTS:
        values = scenario_to_dict(load_scenario(TABLE_2, variant=variant))
        targets.append(values["batting"].pop("target"))
        paper["batting"].pop("target", None)
        assert values == paper, variant
    assert sorted(x for x, _, _ in targets) == [-1.0, -0.5, 0.5, 1.0]
    assert all((y, z) == (0.0, 0.6) for _, y, z in targets)


def test_drake_lqr_flies_the_same_maneuver(scenario, default_run):
    """Drake's finite-horizon LQR and the hand-written Riccati recursion
    give the same flight, here with the LQR linearised along the
    reference (Drake linearising TranslationalDynamics about it, the
    recursion using translational_model). Measured: 4e-15 largest
    difference of any quadrotor state; 1e-9 leaves room for rounding but
    not for a gain difference (which would show at 1e-4 and above)."""
    result, _ = default_run
    drake = simulate(scenario=_with_controller(scenario, lqr_solver="drake"))
    assert drake.logs["quadrotor_state"].shape == (
        result.logs["quadrotor_state"].shape)
    np.testing.assert_allclose(drake.logs["quadrotor_state"],
                               result.logs["quadrotor_state"], rtol=0,
                               atol=1e-9)
    assert Impact(drake.impact).count == 1


def test_runs_are_bit_identical(scenario, default_run):
    """A fresh diagram flies exactly the same run again."""
    result, _ = default_run
    again = simulate(scenario=scenario)
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)


def test_the_same_simulation_flies_again_bit_for_bit(simulation,
                                                     default_run):
    """Flying the built diagram and Simulator again gives the same result
    bit for bit: no state is kept outside the Context, and each flight
    starts with a new integrator."""
    result, _ = default_run
    again = simulation.fly()
    _assert_same_logs(result, again)
    np.testing.assert_array_equal(again.impact, result.impact)
    assert again.planner.plan_time == result.planner.plan_time
    assert again.planner.return_time == result.planner.return_time




def test_paper_preset_misses(scenario):
    """Documents what the paper's Section 5.2 gains do here (not a tuning
    target): the cascade of the kp = 10, kd = 12 attitude loop and the LQR
    is unstable (paper-notes item 6), so the quadrotor tumbles before
    the bat (its failure), misses the ball, tilts past 90 degrees
    (measured: 2.08 rad, it flips) and ends far from home (measured:
    34 m)."""
    paper = simulate(scenario=_with_controller(scenario, preset="paper"))
    metrics = compute_metrics(paper)
    assert paper.scenario.controller.attitude_kp == 10.0
    assert paper.scenario.controller.attitude_kd == 12.0
    assert metrics["hit"] is False
    assert metrics["failure"].startswith("tumbled at t = ")
    assert metrics["max_tilt"] > 0.6
    assert metrics["home_error"] > 0.5




# Width of each LOGGED signal.
LOG_SIZES = {"quadrotor_state": 12, "rotor_thrusts": 4, "ball_state": 6,
             "impact": 13, "reference": 8, "feedforward": 7, "command": 7,
             "control": 4, "estimated_state": 12, "predicted_state": 12,
             "disturbance": size(Disturbance),
             "ball_estimate": size(BallEstimate),
             "prediction": size(Prediction),
             "restitution": size(RestitutionEstimate),
             "aim": size(Aim)}


def test_fixed_steps_fly_as_error_controlled_steps(scenario, default_run):
    """The default integrator, RK3 at fixed 2 ms steps, against Drake's
    error-controlled RK3 at accuracy 1e-7 on the same maneuver: the impact
    time within 1e-5 s, the batted velocity within 1e-3 m/s and the aiming
    error within 1 mm (measured: 4e-8 s, 2e-6 m/s, 3e-7 m)."""
    result, metrics = default_run
    fine = dataclasses.replace(scenario, simulation=dataclasses.replace(
        scenario.simulation, simulator=SimulatorConfig(
            integration_scheme="runge_kutta3", max_step_size=0.002,
            accuracy=1e-7, use_error_control=True)))
    reference = simulate(scenario=fine)
    assert Impact(reference.impact).time == pytest.approx(
        Impact(result.impact).time, abs=1e-5)
    np.testing.assert_allclose(reference.impact[IMPACT_VELOCITY_AFTER],
                               result.impact[IMPACT_VELOCITY_AFTER],
                               rtol=0, atol=1e-3)
    assert compute_metrics(reference)["aiming_error"]["norm"] == \
        pytest.approx(metrics["aiming_error"]["norm"], abs=1e-3)


@pytest.mark.parametrize("which", RUNS)
def test_logs_are_uniformly_sampled(request, which):
    """Each signal whose system is in the diagram is logged from 0 s to the
    end (the hover before the release and the duration after it) at its
    rate (simulation.log_rate, times in "time"; or its own, times in
    "<name>_time"), with its documented width."""
    fixture, systems = RUNS[which]
    result, _ = request.getfixturevalue(fixture)
    assert LOG_SIZES.keys() == LOGGED.keys()
    duration = end_time(result.scenario)
    assert duration == result.scenario.ball.release_time + \
        result.scenario.duration
    logs = result.logs
    present = _logged_in(systems)
    own_rate = {name for name in present if LOGGED[name][2] is not None}
    assert own_rate == {"prediction"}
    assert logs.keys() == present | {"time"} | {
        f"{name}_time" for name in own_rate}
    for name in present:
        rate = log_rate_of(name, result.scenario)
        t = logs[f"{name}_time" if name in own_rate else "time"]
        n = round(duration * rate) + 1
        assert t.shape == (n,), name
        assert t[0] == 0.0, name
        assert t[-1] == pytest.approx(duration), name
        np.testing.assert_allclose(np.diff(t), 1.0 / rate, rtol=1e-9,
                                   err_msg=name)
        assert logs[name].shape == (n, LOG_SIZES[name]), name


def test_logs_start_at_the_initial_state(default_run):
    """The first samples are the scenario's initial quadrotor state and
    the ball held at rest at its initial position (so logs[i] belongs
    with time[i]); it is there until the release and thrown then."""
    result, _ = default_run
    s = result.scenario
    np.testing.assert_array_equal(result.logs["quadrotor_state"][0, :3],
                                  s.quadrotor.initial_position)
    t, ball = result.logs["time"], result.logs["ball_state"]
    held = t <= s.ball.release_time
    np.testing.assert_array_equal(
        ball[held], np.tile([*s.ball.initial_position, 0.0, 0.0, 0.0],
                            (held.sum(), 1)))
    assert np.all(ball[~held][0, 3:5] != 0.0)
