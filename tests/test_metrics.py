"""Tests of the Table 1 metrics (metrics.py's compute_metrics) on the
paper's experiment and an infeasible run: the keys, the final-state,
aiming and timing errors, the plan, the rotors and the tilt, the failure
records, success, and the summary table (outputs.summary_table). The
functions they are built from are tested on hand-made paths in
test_metrics_functions.py."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from quadbat_drake.metrics import (
    HOME_TOLERANCE,
    PAPER_TABLE_1,
    RETURN_LIMIT,
    compute_metrics,
)
from quadbat_drake.outputs import summary_table
from quadbat_drake.plants.ball_model import ball_acceleration
from quadbat_drake.scenario import load_scenario, with_perfect_sensing
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    Impact,
    QuadrotorState,
)
from quadbat_drake.simulation import first_impact, simulate


FINAL_KEYS = {"x", "y", "z", "vx", "vy", "vz", "theta", "phi"}
TOP_KEYS = {"success", "hit", "aiming_error", "final_state_error",
            "batting_time", "planning_latency", "return_start_latency",
            "return_time", "racket_offset", "sim_time", "sim_wall_time",
            "scenario", "max_tilt", "home_error", "longest_rotor_idle",
            "plan", "planner_compute"}
PLAN_KEYS = {"flight_time", "segment_two_duration", "segment_two_thrust",
             "start_delay", "effort"}


@pytest.fixture(scope="module")
def default_run():
    """The paper's experiment with the true state fed back (so the timing
    is the planner's alone) flown once, and its metrics."""
    result = simulate(scenario=with_perfect_sensing(load_scenario()))
    return result, compute_metrics(result)


@pytest.fixture(scope="module")
def infeasible_run():
    """A run in the default (real) conditions whose planner gives up: no
    tilt is allowed. The run and its metrics."""
    scenario = load_scenario()
    scenario.controller.max_tilt = 0.01
    result = simulate(scenario=scenario)
    return result, compute_metrics(result)


@pytest.fixture(scope="module")
def infeasible_metrics(infeasible_run):
    return infeasible_run[1]


def test_metrics_keys(default_run):
    """metrics.json has every documented key, and no failure on a hit."""
    _, metrics = default_run
    assert TOP_KEYS <= set(metrics)
    assert "failure" not in metrics
    assert set(metrics["aiming_error"]) == {"x", "y", "z", "norm"}
    assert set(metrics["final_state_error"]) == FINAL_KEYS
    assert metrics["scenario"]["batting"]["target"] == [0.0, 0.0, 0.6]


def test_planner_compute_times_each_plan(default_run):
    """planner_compute counts a wall time for the first plan and each
    replan (one more than the planner's replans here: none was refused),
    each positive and far below a second; the median at most the
    largest."""
    result, metrics = default_run
    compute = metrics["planner_compute"]
    assert compute["count"] == len(result.planner.compute) \
        == result.planner.replans + 1
    assert 0 < compute["median"] <= compute["max"] < 1000


def test_final_state_error_is_state_at_impact_minus_terminal(default_run):
    """Each final-state error is the logged quadrotor state, interpolated
    linearly at the impact time, minus the planned terminal state: Eq.
    32's position, attitude and racket speed along n, plus the velocity
    across n the planner chose for the racket (the frictionless impact
    does not see it; here it is not zero, so the check tells the two
    apart)."""
    result, metrics = default_run
    t, q = result.logs["time"], result.logs["quadrotor_state"]
    t_hit = Impact(result.impact).time
    i = np.searchsorted(t, t_hit) - 1
    w = (t_hit - t[i]) / (t[i + 1] - t[i])
    state = QuadrotorState((1 - w) * q[i] + w * q[i + 1])
    terminal = result.planner.terminal
    across = terminal.tangential_velocity
    assert abs(across @ terminal.normal) < 1e-9
    assert np.linalg.norm(across) > 0.01
    velocity = terminal.normal_speed * terminal.normal + across
    expected = {"x": state.x - terminal.position[0],
                "y": state.y - terminal.position[1],
                "z": state.z - terminal.position[2],
                "vx": state.x_dot - velocity[0],
                "vy": state.y_dot - velocity[1],
                "vz": state.z_dot - velocity[2],
                "phi": state.phi - terminal.phi,
                "theta": state.theta - terminal.theta}
    for key, value in expected.items():
        assert metrics["final_state_error"][key] == pytest.approx(
            value, abs=1e-12), key


def test_aiming_error_matches_an_independent_ball_flight(default_run):
    """The aiming error equals the closest approach to the target of the
    batted ball (the world's, as drawn) integrated by scipy (DOP853) from
    the first log sample after the impact."""
    result, metrics = default_run
    scenario = result.scenario
    world_ball = dataclasses.replace(scenario.ball, **result.world["ball"])
    t, ball = result.logs["time"], result.logs["ball_state"]
    i = np.searchsorted(t, Impact(result.impact).time)
    flight = solve_ivp(
        lambda _, x: np.concatenate([x[BALL_VELOCITY], ball_acceleration(
            x[BALL_VELOCITY], world_ball)]),
        (t[i], t[-1]), ball[i], method="DOP853", rtol=1e-12, atol=1e-12,
        dense_output=True)
    target = np.asarray(scenario.batting.target)
    grid = np.linspace(t[i], t[-1], 20_001)
    k = np.argmin(np.linalg.norm(flight.sol(grid)[BALL_POSITION].T - target,
                                 axis=1))
    best = minimize_scalar(
        lambda s: np.linalg.norm(flight.sol(s)[BALL_POSITION] - target),
        bounds=(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]),
        method="bounded", options={"xatol": 1e-10})
    error = flight.sol(best.x)[BALL_POSITION] - target
    aiming = metrics["aiming_error"]
    # The metric refines the 10 ms log into 0.1 ms sub-samples (about
    # 0.4 mm of path).
    np.testing.assert_allclose([aiming["x"], aiming["y"], aiming["z"]],
                               error, atol=5e-4)
    assert aiming["norm"] == pytest.approx(np.linalg.norm(error), abs=1e-5)


def test_timing_metrics(default_run):
    """Batting time is the impact time and the planning latency the
    first plan's time, both from the release; the return starts at the
    first planner tick after the bat, and return_time is when the
    quadrotor settles within HOME_TOLERANCE of home for good."""
    result, metrics = default_run
    t_hit = Impact(result.impact).time
    release = result.scenario.ball.release_time
    assert release > 0
    assert metrics["release_time"] == release
    assert metrics["batting_time"] == t_hit - release
    assert metrics["planning_latency"] == result.planner.plan_time - release
    tick = 1.0 / result.scenario.link.rate
    assert 0.0 < metrics["return_start_latency"] <= tick + 1e-9
    assert metrics["return_start_latency"] == pytest.approx(
        result.planner.return_time - t_hit)

    t, q = result.logs["time"], result.logs["quadrotor_state"]
    home = np.asarray(result.scenario.quadrotor.home_position)
    distance = np.linalg.norm(q[:, :3] - home, axis=1)
    settled = t >= result.planner.return_time + metrics["return_time"]
    assert settled.any()
    assert (distance[settled] <= HOME_TOLERANCE).all()
    assert distance[np.argmax(settled) - 1] > HOME_TOLERANCE
    assert metrics["home_error"] == pytest.approx(distance[-1])
    assert metrics["sim_time"] == pytest.approx(release
                                                + result.scenario.duration)


def test_plan_is_the_planner_choice(default_run):
    """metrics["plan"] is the PlanChoice of the plan flown, field by
    field: a batted flight time in batting.flight_time_range, a
    segment-two duration in planner.segment_two_range, a start delay
    that left segment one its 0.2 s, and a peak effort within the limits
    (at most 1)."""
    result, metrics = default_run
    plan = metrics["plan"]
    choice = result.planner.choice
    assert PLAN_KEYS <= set(plan)
    for key in plan:
        assert plan[key] == getattr(choice, key), key
    scenario = result.scenario
    low, high = scenario.batting.flight_time_range
    assert low - 1e-9 <= plan["flight_time"] <= high + 1e-9
    low, high = scenario.planner.segment_two_range
    assert low - 1e-9 <= plan["segment_two_duration"] <= high + 1e-9
    terminal = result.planner.terminal
    assert (terminal.time - plan["segment_two_duration"]
            - result.planner.replan_time - plan["start_delay"]) >= 0.2 - 1e-9
    assert 0.0 < plan["effort"] <= 1.0


def test_plan_of_a_failure_is_none(infeasible_metrics):
    """No plan was committed: no choice to report."""
    assert infeasible_metrics["plan"] is None


def test_no_rotor_idles_in_the_paper_experiment(default_run):
    """The reference stays inside the rotors' band, so no rotor is ever
    pinned at zero thrust (where it gives no torque)."""
    result, metrics = default_run
    assert metrics["longest_rotor_idle"] == 0.0
    assert result.logs["rotor_thrusts"].min() > 1e-3


def test_max_tilt_and_racket_offset(default_run):
    """max_tilt is the largest |phi| or |theta| logged; the racket offset
    is the contact point's distance from the racket axis (< its radius)."""
    result, metrics = default_run
    q = result.logs["quadrotor_state"]
    assert metrics["max_tilt"] == max(np.abs(q[:, 3]).max(),
                                      np.abs(q[:, 4]).max())
    assert 0.0 <= metrics["racket_offset"] < result.scenario.racket.radius




def test_planner_failure_is_recorded(infeasible_run):
    """With a tilt limit no reference can meet, the planner never commits:
    no hit, the failure names the limit, and every batting metric is
    None. The quadrotor hovers where it started: its reference is the
    initial hover all along, it stays within 1 cm horizontally and 2 cm in
    all, and ends within 1 cm. (Measured: 3.0 mm horizontally, 8.7 mm in
    all, 7.9 mm at the end, mostly in z: the motors spin up faster than
    down (12.5 vs 25 ms), so the noise of the thrust commands raises the
    mean thrust. With the true state fed back it hovers exactly.)"""
    result, metrics = infeasible_run
    assert metrics["hit"] is False
    assert "controller.max_tilt" in metrics["failure"]
    assert metrics["aiming_error"] == dict(x=None, y=None, z=None, norm=None)
    for key in ("final_state_error", "batting_time", "planning_latency",
                "return_start_latency", "return_time", "racket_offset"):
        assert metrics[key] is None, key
    assert result.planner.phase == "hover"
    start = np.asarray(result.scenario.quadrotor.initial_position)
    hover = np.array([start[0], 0.0, start[1], 0.0, start[2], 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(
        result.logs["reference"],
        np.tile(hover, (len(result.logs["time"]), 1)))
    offset = result.logs["quadrotor_state"][:, :3] - start
    assert np.linalg.norm(offset[:, :2], axis=1).max() < 0.01
    assert np.linalg.norm(offset, axis=1).max() < 0.02
    assert metrics["home_error"] < 0.01


def test_racket_miss_is_recorded(default_run):
    """A run without an impact is a miss by the racket; the final-state
    error is then taken at the planned batting time."""
    result, _ = default_run
    impact = result.impact.copy()
    impact[:] = 0.0
    missed = dataclasses.replace(result, impact=impact)
    metrics = compute_metrics(missed)
    assert metrics["hit"] is False
    assert metrics["failure"] == "the racket missed the ball"
    assert metrics["aiming_error"]["norm"] is None
    assert metrics["batting_time"] is None
    assert metrics["return_start_latency"] is None

    t, q = result.logs["time"], result.logs["quadrotor_state"]
    terminal = result.planner.terminal
    x_at_plan = np.interp(terminal.time, t, QuadrotorState(q.T).x)
    assert metrics["final_state_error"]["x"] == pytest.approx(
        x_at_plan - terminal.position[0], abs=1e-12)
    assert Impact(impact).count == 0


def test_a_second_impact_does_not_replace_the_bat(default_run):
    """The ball's impact record holds its last impact; when the batted ball
    falls back onto the racket (the target is above home), first_impact
    still finds the first, the bat, in the impact log, and the batting
    metrics come from it."""
    result, metrics = default_run
    assert Impact(result.impact).count == 1
    second = result.impact.copy()
    Impact(second).count = 2
    Impact(second).time = later = result.scenario.ball.release_time + 3.0
    second[2:] = 0.01  # another contact point and velocities
    logs = dict(result.logs)
    logs["impact"] = result.logs["impact"].copy()
    logs["impact"][logs["time"] >= later] = second
    np.testing.assert_array_equal(first_impact(logs["impact"], second),
                                  result.impact)
    bounced = compute_metrics(dataclasses.replace(
        result, impact=first_impact(logs["impact"], second), logs=logs))
    for key in ("hit", "aiming_error", "final_state_error", "batting_time",
                "racket_offset", "return_start_latency", "return_time"):
        assert bounced[key] == metrics[key], key
    assert "failure" not in bounced




def test_a_hit_within_tolerance_that_returns_home_is_a_success(default_run):
    """The paper's throw with the true state fed back: a hit, every
    aiming-error component within batting.aim_tolerance, no failure."""
    _, metrics = default_run
    assert metrics["hit"] is True and "failure" not in metrics
    assert max(abs(metrics["aiming_error"][k]) for k in "xyz") \
        <= metrics["scenario"]["batting"]["aim_tolerance"]
    assert metrics["success"] is True


def test_a_hit_whose_return_failed_is_no_success(default_run):
    """The same run with the quadrotor tilted past controller.max_tilt
    from 0.5 s after the bat on: still a hit, with its aim, but a tumble,
    so not a success."""
    result, metrics = default_run
    logs = dict(result.logs)
    logs["quadrotor_state"] = logs["quadrotor_state"].copy()
    later = logs["time"] > Impact(result.impact).time + 0.5
    logs["quadrotor_state"][later, 3] = result.scenario.controller.max_tilt \
        + 0.1
    tumbled = compute_metrics(dataclasses.replace(result, logs=logs))
    assert tumbled["hit"] is True
    assert tumbled["aiming_error"] == metrics["aiming_error"]
    assert tumbled["failure"].startswith("tumbled after the bat")
    assert tumbled["success"] is False


def test_a_tumble_before_the_bat_is_the_failure(default_run):
    """The same run tilted past controller.max_tilt 0.3 s before the bat:
    its failure is that tumble, with its time from the release, not
    whatever followed; a miss that tumbled says so too (the impact
    removed)."""
    result, metrics = default_run
    t_hit = Impact(result.impact).time
    logs = dict(result.logs)
    logs["quadrotor_state"] = logs["quadrotor_state"].copy()
    k = int(np.argmax(logs["time"] > t_hit - 0.3))
    logs["quadrotor_state"][k, 4] = -(result.scenario.controller.max_tilt
                                     + 0.2)
    tumbled = compute_metrics(dataclasses.replace(result, logs=logs))
    release = result.scenario.ball.release_time
    limit = result.scenario.controller.max_tilt
    assert tumbled["failure"] == (
        f"tumbled at t = {logs['time'][k] - release:.2f} s "
        f"({limit + 0.2:.2f} rad, controller.max_tilt = {limit:.2f} rad)")
    assert tumbled["hit"] is True and tumbled["success"] is False
    missed = compute_metrics(dataclasses.replace(
        result, logs=logs, impact=np.zeros_like(result.impact)))
    assert missed["hit"] is False
    assert missed["failure"] == tumbled["failure"]


def test_a_hit_not_home_in_time_is_no_success(default_run):
    """A hit whose quadrotor is still 0.3 m from home RETURN_LIMIT s after
    the bat is no success either."""
    result, _ = default_run
    logs = dict(result.logs)
    logs["quadrotor_state"] = logs["quadrotor_state"].copy()
    late = logs["time"] >= Impact(result.impact).time + RETURN_LIMIT - 0.1
    logs["quadrotor_state"][late, 0] += 0.3
    away = compute_metrics(dataclasses.replace(result, logs=logs))
    assert away["hit"] is True
    assert away["failure"].startswith(f"not home {RETURN_LIMIT:g} s")
    assert away["success"] is False


def test_an_aim_cut_short_is_judged_by_the_same_rule(default_run):
    """A run that ends while the batted ball still closes on the target
    (its logs cut 0.7 s and 0.78 s after the bat) has only an upper bound
    of the aim: no success above the tolerance (here z, 0.36 m), a
    success within it (0.10 m). The return is not judged that soon."""
    result, _ = default_run
    t_hit = Impact(result.impact).time
    n = len(result.logs["time"])
    tolerance = result.scenario.batting.aim_tolerance

    def cut(after):
        keep = result.logs["time"] <= t_hit + after
        logs = {key: value[keep] if len(value) == n else value
                for key, value in result.logs.items()}
        return compute_metrics(dataclasses.replace(result, logs=logs))
    early, late = cut(0.7), cut(0.78)
    for metrics in (early, late):
        assert metrics["aim_cut_short"] and "failure" not in metrics
    assert abs(early["aiming_error"]["z"]) > tolerance
    assert early["success"] is False
    assert max(abs(late["aiming_error"][k]) for k in "xyz") <= tolerance
    assert late["success"] is True


def test_the_scenario_tolerance_decides(default_run):
    """batting.aim_tolerance just below the run's largest aiming-error
    component turns its success into a failure; at that component it is
    a success again."""
    result, metrics = default_run
    largest = max(abs(metrics["aiming_error"][k]) for k in "xyz")

    def verdict(tolerance):
        scenario = dataclasses.replace(result.scenario, batting=dataclasses.
                                       replace(result.scenario.batting,
                                               aim_tolerance=tolerance))
        return compute_metrics(dataclasses.replace(
            result, scenario=scenario))["success"]
    assert verdict(np.nextafter(largest, 0.0)) is False
    assert verdict(largest) is True


def _rows(table: str) -> dict[str, list[str]]:
    """Table lines keyed by quantity (the words before the numbers)."""
    rows = {}
    for line in table.splitlines()[1:]:
        name, values = line[:24].strip(), line[24:].split()
        rows[name] = values
    return rows


def test_summary_table_has_paper_and_measured_values(default_run):
    """Each row shows |measured| and the paper's Table 1 value."""
    _, metrics = default_run
    table = summary_table(metrics)
    assert table.splitlines()[0].split() == ["quantity", "measured", "paper"]
    rows = _rows(table)
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        measured = abs(metrics["final_state_error"][key])
        assert rows[f"final {key}"] == [f"{measured:.3f}", f"{paper:.3f}"]
    for key in ("x", "z"):
        measured = abs(metrics["aiming_error"][key])
        assert rows[f"aiming {key}"] == [
            f"{measured:.3f}", f"{PAPER_TABLE_1['aiming_error'][key]:.3f}"]
    assert rows["aiming norm"] == [f"{metrics['aiming_error']['norm']:.3f}",
                                   "-"]
    for key in ("batting_time", "planning_latency", "return_start_latency",
                "return_time"):
        assert rows[key] == [f"{metrics[key]:.3f}",
                             f"{PAPER_TABLE_1[key]:.3f}"]
    assert rows["success"] == ["True"]
    assert rows["hit"] == ["True"]
    assert "failure" not in table


def test_summary_table_of_a_failure(infeasible_metrics):
    """Missing values print as "-" and the failure is the last line."""
    table = summary_table(infeasible_metrics)
    rows = _rows(table.rsplit("\n", 1)[0])
    assert rows["final x"] == ["-", "0.020"]
    assert rows["aiming norm"] == ["-", "-"]
    assert rows["batting_time"] == ["-", "1.180"]
    assert rows["success"] == ["False"]
    assert rows["hit"] == ["False"]
    assert table.splitlines()[-1] == (
        f"failure: {infeasible_metrics['failure']}")
