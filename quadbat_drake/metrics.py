"""The numbers of the paper's Table 1 and 2, measured on one run."""

import copy
import dataclasses

import numpy as np

from quadbat_drake.aim_budget import run_aim_budget
from quadbat_drake.plants.ball_model import hermite_point
from quadbat_drake.quadrotor_model import body_rotation
from quadbat_drake.scenario import model_values, scenario_to_dict
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    IMPACT_POINT,
    QUADROTOR_POSITION,
    BallEstimate,
    Impact,
    QuadrotorState,
    RestitutionEstimate,
)
from quadbat_drake.simulation import (
    SimulationResult,
    log_at,
)

HOME_TOLERANCE = 0.05  # m, "reached home": within this and staying there
RETURN_LIMIT = 2.0  # s from the bat: home by then, or the maneuver failed
HOVER_WINDOW = 0.5  # s, the end of a run over which the hover bias is taken
_FINE = 100  # sub-samples per 10 ms log interval: 0.1 ms, 0.4 mm of path

# Table 1 of the paper (m, m/s, rad; aiming errors in m).
PAPER_TABLE_1 = {
    "final_state_error": {"x": 0.02, "y": 0.04, "z": 0.12, "vx": 0.03,
                          "vy": 0.04, "vz": 0.16, "theta": 0.02,
                          "phi": 0.01},
    "aiming_error": {"x": 0.05, "z": 0.12},
    "batting_time": 1.18, "planning_latency": 0.1,
    "return_start_latency": 0.1, "return_time": 1.15,
}


def closest_approach(times, states, target, start_time):
    """Point (m) of the ball's path after `start_time` s closest to
    `target`, refining between log samples with cubic Hermite
    interpolation of position and velocity."""
    keep = times >= start_time
    t, x = times[keep], states[keep]
    if len(t) < 2:
        return None
    s = np.linspace(0.0, 1.0, _FINE, endpoint=False)[:, None, None]
    h = np.diff(t)[None, :, None]
    p, v = x[:, BALL_POSITION], x[:, BALL_VELOCITY]
    p0, p1 = p[:-1][None], p[1:][None]
    v0, v1 = v[:-1][None] * h, v[1:][None] * h
    path = hermite_point(p0, v0, p1, v1, s)
    path = np.concatenate([path.reshape(-1, 3), p[-1:]])
    return path[np.argmin(np.linalg.norm(path - target, axis=1))]


def compute_metrics(result: SimulationResult) -> dict:
    """metrics.json content for one run (SI units, radians; every time in
    s from the release, ball.release_time, which it also records). A bat
    followed by a tumble (a tilt beyond controller.max_tilt) or by a
    return that is not home within RETURN_LIMIT s is a hit with a
    `failure`: the maneuver includes the return; a tumble before it is
    the run's failure too. `success` is the whole maneuver (is_success).
    A run that stopped early (diverged, or a system raised) has that
    `failure`, and its metrics are those of its logs (None where it
    stopped before the first sample)."""
    scenario = result.scenario
    logs = result.logs
    times = logs["time"]
    release = scenario.ball.release_time
    planner = result.planner
    impact = Impact(result.impact)
    hit = bool(impact.count >= 1)
    metrics = {"hit": hit, "release_time": release}
    before_bat = times < (float(impact.time) if hit else np.inf)
    tumble = tumbled(times[before_bat], logs["quadrotor_state"][before_bat],
                     scenario)
    if result.stopped is not None:
        metrics["failure"] = result.stopped.failure(release)
    elif tumble is not None:
        metrics["failure"] = tumble
    elif planner.failure is not None:
        metrics["failure"] = planner.failure
    elif planner.plan_time is None:
        metrics["failure"] = "the ball was never tracked"
    elif not hit:
        metrics["failure"] = "the racket missed the ball"
    if len(times) == 0:
        return _unlogged(metrics, result)
    target = np.asarray(scenario.batting.target)
    nan3 = dict(x=None, y=None, z=None, norm=None)
    metrics["aiming_error"] = nan3
    metrics["final_state_error"] = None
    metrics["racket_offset"] = None
    metrics["aim_cut_short"] = False
    metrics["batting_time"] = None
    if hit:
        t_hit = float(impact.time)
        closest = closest_approach(times, logs["ball_state"], target, t_hit)
        error = closest - target
        metrics["aiming_error"] = dict(
            x=float(error[0]), y=float(error[1]), z=float(error[2]),
            norm=float(np.linalg.norm(error)))
        # A run that ends with the ball still closing on the target gives
        # only an upper bound (its duration is too short for the flight).
        last = logs["ball_state"][-1]
        p, v = last[BALL_POSITION], last[BALL_VELOCITY]
        metrics["aim_cut_short"] = bool(
            np.allclose(closest, p) and float(v @ (target - p)) > 0)
        metrics["batting_time"] = t_hit - release
        metrics["racket_offset"] = float(np.linalg.norm(
            impact[IMPACT_POINT][:2]))
    if planner.terminal is not None:
        # At the impact; after a miss, at the planned batting time.
        t_final = (float(impact.time) if hit
                   else planner.terminal.time)
        metrics["final_state_error"] = _final_state_error(
            times, logs["quadrotor_state"], t_final, planner.terminal)
    metrics["planning_latency"] = (None if planner.plan_time is None
                                   else planner.plan_time - release)
    metrics["return_start_latency"] = (
        None if not hit or planner.return_time is None
        else planner.return_time - float(impact.time))
    metrics["return_time"] = _return_time(
        times, logs["quadrotor_state"], planner.return_time,
        scenario.quadrotor.home_position)
    q = logs["quadrotor_state"]
    states = QuadrotorState(q.T)
    metrics["max_tilt"] = float(np.abs([states.phi, states.theta]).max())
    metrics["longest_rotor_idle"] = longest_idle(times,
                                                 logs["rotor_thrusts"])
    metrics["longest_rotor_saturation"] = longest_saturation(
        times, logs["rotor_thrusts"], scenario.quadrotor.max_rotor_thrust
        * np.asarray(result.world["quadrotor"]["rotor_thrust_gains"]))
    metrics["plan"] = (None if planner.choice is None
                       else dataclasses.asdict(planner.choice))
    metrics["home_error"] = float(np.linalg.norm(
        q[-1, QUADROTOR_POSITION]
        - np.asarray(scenario.quadrotor.home_position)))
    metrics["hover_bias"] = hover_bias(
        times, q, scenario.quadrotor.home_position,
        None if metrics["return_time"] is None
        else planner.return_time + metrics["return_time"])
    if hit and "failure" not in metrics:
        failure = _after_the_bat(
            times, q, float(impact.time), scenario,
            None if metrics["return_time"] is None
            else planner.return_time + metrics["return_time"])
        if failure is not None:
            metrics["failure"] = failure
    metrics["success"] = is_success(metrics, scenario.batting.aim_tolerance)
    metrics["aim_budget"] = run_aim_budget(result) if hit else None
    metrics["racket_tilt_error"] = (
        racket_tilt_error(QuadrotorState(log_at(times, q, float(impact.time))),
                          planner.terminal)
        if hit and planner.terminal is not None else None)
    metrics["world"] = result.world
    metrics["model"] = model_values(scenario)
    metrics["identified"] = identified(result)
    metrics["sim_time"] = float(times[-1])
    metrics["sim_wall_time"] = result.sim_wall_time
    metrics["planner_compute"] = planner_compute(planner.compute)
    metrics["scenario"] = scenario_to_dict(scenario)
    return metrics


# What compute_metrics reads off the logs, and its value without them.
_FROM_LOGS = dict(
    aiming_error=dict(x=None, y=None, z=None, norm=None),
    final_state_error=None, racket_offset=None, aim_cut_short=False,
    batting_time=None, planning_latency=None, return_start_latency=None,
    return_time=None, max_tilt=None, longest_rotor_idle=None,
    longest_rotor_saturation=None, plan=None, home_error=None,
    hover_bias=None, success=False, aim_budget=None,
    racket_tilt_error=None)


def _unlogged(metrics: dict, result: SimulationResult) -> dict:
    """compute_metrics of a run that stopped before its first log sample
    (`metrics`: what it had so far): the same keys, None for what the
    logs would have given."""
    scenario = result.scenario
    metrics.update(copy.deepcopy(_FROM_LOGS))
    metrics.update(
        world=result.world, model=model_values(scenario),
        identified=identified(result),
        sim_time=0.0, sim_wall_time=result.sim_wall_time,
        planner_compute=planner_compute(result.planner.compute),
        scenario=scenario_to_dict(scenario))
    return metrics


def within_tolerance(aiming_error: dict, aim_tolerance: float) -> bool:
    """Whether every component of `aiming_error` (m) is within
    `aim_tolerance` m (batting.aim_tolerance)."""
    return max(abs(aiming_error[k]) for k in "xyz") <= aim_tolerance


def is_success(metrics: dict, aim_tolerance: float) -> bool:
    """Whether the run of `metrics` did the whole maneuver: a hit with
    every aiming-error component within `aim_tolerance` m and no
    `failure` (a tumble, not home within RETURN_LIMIT s, a divergence).
    An aim cut short (aim_cut_short: an upper bound) is judged the same
    way."""
    return bool(metrics["hit"] and "failure" not in metrics
                and within_tolerance(metrics["aiming_error"],
                                     aim_tolerance))


def planner_compute(walls) -> dict:
    """The count, median and largest (ms) of the planner's wall times
    `walls` (s, PlannerState.compute); None for no plan."""
    ms = 1000 * np.asarray(walls, dtype=float)
    return {"count": len(ms),
            "median": float(np.median(ms)) if len(ms) else None,
            "max": float(ms.max()) if len(ms) else None}


def tumbled(times, quadrotor_states, scenario, when: str = "") -> str | None:
    """The `failure` of the first of `quadrotor_states` (N, 12, at
    `times`, sim time) tilted beyond controller.max_tilt in roll or pitch
    ("tumbled <when>at t = ..."), None if none is."""
    states = QuadrotorState(quadrotor_states.T)
    tilt = np.maximum(np.abs(states.phi), np.abs(states.theta))
    limit = scenario.controller.max_tilt
    if len(tilt) == 0 or tilt.max() <= limit:
        return None
    k = int(np.argmax(tilt > limit))
    return (f"tumbled {when}at t = "
            f"{times[k] - scenario.ball.release_time:.2f} s ({tilt[k]:.2f} "
            f"rad, controller.max_tilt = {limit:.2f} rad)")


def _after_the_bat(times, quadrotor_states, t_hit, scenario,
                   home_time) -> str | None:
    """Why the maneuver failed after the bat at `t_hit` s (sim time): a
    tilt beyond controller.max_tilt, or, in a run lasting RETURN_LIMIT s
    after the bat, not home (HOME_TOLERANCE) by then (`home_time`: when
    it was home for good, None: never); None when the return held."""
    after = times >= t_hit
    tumble = tumbled(times[after], quadrotor_states[after], scenario,
                     "after the bat ")
    if tumble is not None:
        return tumble
    release = scenario.ball.release_time
    if times[-1] - t_hit < RETURN_LIMIT:
        return None  # the run ends too soon to judge the return
    if home_time is None or home_time - t_hit > RETURN_LIMIT:
        distance = np.linalg.norm(
            quadrotor_states[:, QUADROTOR_POSITION]
            - np.asarray(scenario.quadrotor.home_position), axis=1)
        k = int(np.argmin(np.abs(times - (t_hit + RETURN_LIMIT))))
        return (f"not home {RETURN_LIMIT:g} s after the bat "
                f"({distance[k]:.2f} m away at t = {times[k] - release:.2f}"
                " s)")
    return None


def identified(result: SimulationResult) -> dict:
    """What the ground station identified: the ball's drag coefficient as
    the tracker held it at the bat (the last valid estimate before the
    impact, or at the end of the run) and the COR the restitution
    estimator measured from the batted ball (None before it did)."""
    logs = result.logs
    estimates = BallEstimate(logs["ball_estimate"].T)
    impact = Impact(result.impact)
    before = logs["time"] < (impact.time if impact.count >= 1 else np.inf)
    valid = np.nonzero((estimates.valid == 1.0) & before)[0]
    drag = (float(estimates.drag_coefficient[valid[-1]]) if len(valid)
            else None)
    cor = None
    if "restitution" in logs:
        # The bat's own, not a later bounce of the ball on the racket.
        estimates = RestitutionEstimate(logs["restitution"].T)
        measured = np.nonzero(estimates.count == 1)[0]
        if len(measured):
            cor = float(estimates.restitution[measured[0]])
    return {"ball_drag_coefficient": drag, "restitution": cor}


def hover_bias(times, quadrotor_states, home, home_time) -> dict | None:
    """The mean position error (m) from `home` over the last HOVER_WINDOW
    s of the run, when the quadrotor has been home since `home_time` s
    before that window began (else None): the steady offset the
    controller leaves."""
    if home_time is None or home_time > times[-1] - HOVER_WINDOW:
        return None
    window = times >= times[-1] - HOVER_WINDOW
    bias = (quadrotor_states[window][:, QUADROTOR_POSITION].mean(axis=0)
            - np.asarray(home))
    return dict(x=float(bias[0]), y=float(bias[1]), z=float(bias[2]),
                norm=float(np.linalg.norm(bias)))


def _longest_run(times, pinned) -> float:
    """The longest time (s) any column of `pinned` (N, 4) holds."""
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.0
    longest = 0
    for column in np.asarray(pinned).T:
        run = 0
        for flag in column:
            run = run + 1 if flag else 0
            longest = max(longest, run)
    return longest * dt


def longest_idle(times, rotor_thrusts, floor: float = 1e-3) -> float:
    """The longest time (s) any rotor sits at (below `floor` N of) zero
    thrust in the logs: a rotor pinned at 0 N gives no torque."""
    return _longest_run(times, np.asarray(rotor_thrusts) <= floor)


def longest_saturation(times, rotor_thrusts, tops,
                       floor: float = 1e-3) -> float:
    """The longest time (s) any rotor sits within `floor` N of either end
    of its range: zero, or its top `tops` (N, one per rotor: the world's
    largest thrust times the rotor's thrust gain)."""
    thrusts = np.asarray(rotor_thrusts)
    return _longest_run(times, (thrusts <= floor)
                        | (thrusts >= np.asarray(tops) - floor))


def racket_tilt_error(q: QuadrotorState, terminal) -> float:
    """The racket's tilt error: the angle (rad) between its normal (body
    z) from roll and pitch of the state `q` at the impact (yaw left out,
    which the aim budget's attitude counts) and Eq. 32's at the terminal
    state."""
    cosine = float(body_rotation(q.phi, q.theta)[:, 2] @ terminal.body_z)
    return float(np.arccos(np.clip(cosine, -1.0, 1.0)))


def _final_state_error(times, quadrotor_states, t_hit, terminal) -> dict:
    """Quadrotor state at the impact minus Eq. 32's terminal state,
    interpolated linearly between log samples."""
    q = QuadrotorState(log_at(times, quadrotor_states, t_hit))
    p, v = terminal.position, terminal.racket_velocity
    return {
        "x": float(q.x - p[0]), "y": float(q.y - p[1]),
        "z": float(q.z - p[2]),
        "vx": float(q.x_dot - v[0]), "vy": float(q.y_dot - v[1]),
        "vz": float(q.z_dot - v[2]),
        "theta": float(q.theta - terminal.theta),
        "phi": float(q.phi - terminal.phi),
    }


def _return_time(times, quadrotor_states, start, home):
    """s from the return's start until the quadrotor is within
    HOME_TOLERANCE of home for the rest of the run; None if it never is."""
    if start is None:
        return None
    distance = np.linalg.norm(
        quadrotor_states[:, QUADROTOR_POSITION] - np.asarray(home), axis=1)
    away = np.nonzero((distance > HOME_TOLERANCE) | (times < start))[0]
    if len(away) == 0:
        return 0.0
    if away[-1] + 1 >= len(times):
        return None
    return float(times[away[-1] + 1] - start)
