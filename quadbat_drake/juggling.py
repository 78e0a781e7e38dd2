"""Juggling: one Simulator run of bat after bat, stopped at the requested
bats or the first miss, and the metrics of each bat."""

import dataclasses
import time

import numpy as np
from tqdm import tqdm

from quadbat_drake.metrics import planner_compute
from quadbat_drake.plants.ball_model import predict_plane_crossing
from quadbat_drake.scenario import (
    GRAVITY,
    Scenario,
    model_values,
    scenario_to_dict,
    validate,
)
from quadbat_drake.signals import (
    AIM_TARGET,
    BALL_POSITION,
    BALL_VELOCITY,
    IMPACT_POINT,
    IMPACT_VELOCITY_AFTER,
    IMPACT_VELOCITY_BEFORE,
    QUADROTOR_ATTITUDE,
    QUADROTOR_POSITION,
    Aim,
    BallEstimate,
    BallState,
    Impact,
    QuadrotorState,
    RestitutionEstimate,
)
from quadbat_drake.simulation import (
    BattingSimulation,
    SimulationResult,
    end_time,
)
from quadbat_drake.world import draw_world

CHECK_PERIOD = 0.1  # s of simulated time between the run's checks
MISS_DEPTH = 0.2  # m, a falling ball this far below the CoM was missed
MIN_APEX_FRACTION = 0.5  # of juggling.apex_height: lower is not a bat
TUMBLE_TILT = np.pi / 2  # rad of roll or pitch: the quadrotor tumbled


def juggling_duration(scenario: Scenario, bats: int) -> float:
    """The longest run (s) `bats` bats may take: juggling.max_bat_interval
    for each and for the throw."""
    return (bats + 1) * scenario.juggling.max_bat_interval


def with_bats(scenario: Scenario, bats: int) -> Scenario:
    """`scenario` asking for `bats` bats (juggling.bats) over the duration
    juggle() flies for them, validated: the one check of a bat count
    (juggle.py's --bats, evaluate_juggling.py's, juggling_limit.py's), a
    ScenarioError naming juggling.bats when too many or too few."""
    juggling = dataclasses.replace(scenario.juggling, bats=bats)
    asked = dataclasses.replace(scenario, juggling=juggling)
    return validate(dataclasses.replace(
        asked, duration=juggling_duration(asked, bats)))


class _Watch:
    """Checks a juggling run as its logs come in: the bats made, and why
    it must stop."""

    def __init__(self, scenario: Scenario, bats: int):
        self.scenario = scenario
        self.requested = bats
        self.bats = 0  # impacts so far
        # s, time of the latest (the throw at first)
        self.last_bat = scenario.ball.release_time
        self.highest = -np.inf  # m, the ball's highest z since then
        self.failure = None

    def update(self, logs: dict) -> bool:
        """Takes a drain of the logs; True when the run is over."""
        times = logs["time"]
        if not len(times):
            return False
        impacts = Impact(logs["impact"].T)
        for k in range(len(times)):
            if impacts.count[k] > self.bats:
                self.bats = int(impacts.count[k])
                self.last_bat, self.highest = float(impacts.time[k]), -np.inf
            ball = BallState(logs["ball_state"][k])
            self.highest = max(self.highest, ball.z)
            self.failure = self._failure(
                times[k], ball, QuadrotorState(logs["quadrotor_state"][k]))
            if self.failure is not None:
                return True
            if (self.bats >= self.requested and ball.vz < 0
                    and times[k] > self.last_bat):
                return True
        return False

    def _failure(self, t, ball: BallState,
                 quadrotor: QuadrotorState) -> str | None:
        juggling = self.scenario.juggling
        since_release = t - self.scenario.ball.release_time
        if max(abs(quadrotor.phi), abs(quadrotor.theta)) > TUMBLE_TILT:
            return f"the quadrotor tumbled at {since_release:.2f} s"
        if ball.z < quadrotor.z - MISS_DEPTH and ball.vz < 0:
            return f"the racket missed the ball at {since_release:.2f} s"
        if self.bats and ball.vz < 0 and t > self.last_bat:
            rise = self.highest - self.scenario.batting.height
            if rise < MIN_APEX_FRACTION * juggling.apex_height:
                return (f"bat {self.bats} sent the ball only {rise:.2f} m "
                        f"above the batting plane")
        if t - self.last_bat > juggling.max_bat_interval:
            return (f"no bat within juggling.max_bat_interval = "
                    f"{juggling.max_bat_interval:g} s at "
                    f"{since_release:.2f} s")
        return None


def juggle(scenario: Scenario, *, bats: int | None = None,
           progress: bool = False,
           between=None) -> tuple[SimulationResult, int, str | None]:
    """Flies a juggling scenario until `bats` bats (default juggling.bats)
    or the first failure (a divergence of the simulation among them),
    checking every CHECK_PERIOD s; with `progress`, a tqdm bar of the bats
    on stderr; between(t, wall), if given, after each check (t: the
    simulated time reached, s; wall: the Simulator's wall time so far, s;
    what it does is not timed). Returns the result (logs of the whole
    run, up to a divergence), the consecutive bats and the failure (None
    when all were made).
    The run's duration is juggling_duration's."""
    bats = bats if bats is not None else scenario.juggling.bats
    scenario = with_bats(scenario, bats)
    simulation = BattingSimulation(scenario)
    simulation.start()
    watch = _Watch(scenario, bats)
    drains, wall = [], 0.0
    with tqdm(total=bats, unit="bat", disable=not progress,
              leave=False) as bar:
        t, over, end = 0.0, False, end_time(scenario)
        while not over and t < end:
            t = min(t + CHECK_PERIOD, end)
            start = time.perf_counter()
            stopped = simulation.advance(t)
            wall += time.perf_counter() - start
            drains.append(simulation.drain_logs(
                until=None if stopped is None else stopped.time))
            over = watch.update(drains[-1]) or stopped is not None
            bar.update(min(watch.bats, bats) - bar.n)
            if between is not None:
                between(t, wall)
    logs = {name: np.concatenate([d[name] for d in drains])
            for name in drains[0]}
    made = min(watch.bats, bats)
    failure = watch.failure
    if failure is None and watch.bats < bats:
        release = scenario.ball.release_time
        failure = (stopped.failure(release) if stopped is not None
                   else f"the run reached its duration "
                        f"({scenario.duration:g} s)")
    if failure is not None and failure.startswith("bat "):
        made -= 1  # the bat that sent the ball too low does not count
    return (simulation.result(scenario, logs, wall, stopped), made,
            failure)


def ball_position_at(times, states, t):
    """The ball's position (m) at `t` s, flown on from the last sample
    before it (drag-free over that sample interval: the velocity jumps at
    an impact)."""
    k = max(int(np.searchsorted(times, t, side="right")) - 1, 0)
    dt = t - times[k]
    return (states[k, BALL_POSITION] + states[k, BALL_VELOCITY] * dt
            + 0.5 * np.array([0.0, 0.0, -GRAVITY]) * dt**2)


def _summary(values) -> dict | None:
    """Median, 90th percentile and largest of |values| (None left out)."""
    values = np.abs([v for v in values if v is not None])
    if not len(values):
        return None
    return {"median": float(np.median(values)),
            "p90": float(np.percentile(values, 90)),
            "max": float(values.max())}


def bat_metrics(result: SimulationResult, made: int) -> list[dict]:
    """One record per bat: its time (s from the release), batting point
    (m, the ball's centre), racket offset (m, contact point from the
    racket centre), the
    COR applied, the apex reached (m above the batting plane; None when
    the run ended first) and its error from juggling.apex_height, where
    the batted ball crosses the batting plane descending (as it flew off
    the racket, in the world's drag: m) and its distance from
    juggling.batting_point, the aim the planner held (target, apex, COR),
    the drag coefficient the tracker held at the bat, and how long after
    the bat the tracker first showed the ball rising (s)."""
    scenario = result.scenario
    logs = result.logs
    times, balls = logs["time"], logs["ball_state"]
    flight = BallState(balls.T)
    impacts = Impact(logs["impact"].T)
    estimates = BallEstimate(logs["ball_estimate"].T)
    height = scenario.batting.height
    nominal = np.asarray(scenario.juggling.batting_point)
    ball = draw_world(scenario).ball
    first = [int(np.argmax(impacts.count >= n)) for n in range(1, made + 2)
             if (impacts.count >= n).any()]
    records = []
    for n in range(made):
        k = first[n]
        impact = Impact(logs["impact"][k])
        t = float(impact.time)
        end = first[n + 1] if n + 1 < len(first) else len(times)
        position = ball_position_at(times, balls, t)
        v_after = np.array(impact[IMPACT_VELOCITY_AFTER])
        after = np.arange(k, end)
        top = after[np.argmax(flight.z[after])] if len(after) else None
        apex = None
        # The ball came down (the top before the last sample, or the last
        # sample already falling: the run stops at the first one).
        if top is not None and (top < after[-1] or flight.vz[top] < 0):
            apex = float(flight.z[top] + flight.vz[top]**2 / (2 * GRAVITY)
                         - height)
        crossing = predict_plane_crossing(position, v_after, height, ball)
        landing = None if crossing is None else crossing.position[:2]
        before = np.nonzero((times < t) & (estimates.valid == 1.0))[0]
        rising = np.nonzero((times > t) & (estimates.valid == 1.0)
                            & (estimates.vz > 0))[0]
        aim = Aim(logs["aim"][k]) if "aim" in logs else None
        records.append({
            "time": t - result.scenario.ball.release_time,
            "batting_point": position.tolist(),
            "racket_offset": float(np.linalg.norm(impact[IMPACT_POINT][:2])),
            "restitution": float(impact.restitution),
            "velocity_before": list(map(float,
                                        impact[IMPACT_VELOCITY_BEFORE])),
            "velocity_after": v_after.tolist(),
            "apex": apex,
            "apex_error": (None if apex is None
                           else apex - scenario.juggling.apex_height),
            "landing_point": None if landing is None else landing.tolist(),
            "landing_error": (None if landing is None else float(
                np.linalg.norm(landing - nominal))),
            "aim": None if aim is None else {
                "target": list(map(float, aim[AIM_TARGET])),
                "apex_height": float(aim.apex_height),
                "restitution": float(aim.restitution)},
            "drag_coefficient": (float(estimates.drag_coefficient[before[-1]])
                                 if len(before) else None),
            "reacquired_after": (float(times[rising[0]] - t)
                                 if len(rising) and (
                                     n + 1 >= len(first)
                                     or rising[0] < first[n + 1])
                                 else None),
        })
    return records


def juggling_metrics(result: SimulationResult, made: int,
                     failure: str | None) -> dict:
    """metrics.json of a juggling run (SI units; times from the release,
    ball.release_time, which it also records)."""
    bats = bat_metrics(result, made)
    logs = result.logs
    sim_time = float(logs["time"][-1])
    return {
        "release_time": result.scenario.ball.release_time,
        "consecutive_bats": made,
        "requested_bats": result.scenario.juggling.bats,
        "failure": failure,
        "bats": bats,
        "abs_apex_error": _summary([b["apex_error"] for b in bats]),
        "landing_error": _summary([b["landing_error"] for b in bats]),
        "reacquired_after": _summary([b["reacquired_after"] for b in bats]),
        "max_tilt": float(np.abs(logs["quadrotor_state"][
            :, QUADROTOR_ATTITUDE][:, :2]).max()),
        "max_offset_from_home": float(np.linalg.norm(
            logs["quadrotor_state"][:, QUADROTOR_POSITION]
            - result.scenario.quadrotor.home_position, axis=1).max()),
        "world": result.world,
        "model": model_values(result.scenario),
        "identified": identified_now(result),
        "sim_time": sim_time,
        "sim_wall_time": result.sim_wall_time,
        "planner_compute": planner_compute(result.planner.compute),
        "real_time_factor": sim_time / result.sim_wall_time,
        "scenario": scenario_to_dict(result.scenario),
    }


def identified_now(result: SimulationResult) -> dict:
    """The drag coefficient and COR (the mean over the bats) the ground
    station held at the end of the run (metrics.identified takes both at
    the first bat)."""
    logs = result.logs
    estimates = BallEstimate(logs["ball_estimate"].T)
    valid = np.nonzero(estimates.valid == 1.0)[0]
    cor = RestitutionEstimate(logs["restitution"][-1])
    return {"ball_drag_coefficient": (
        float(estimates.drag_coefficient[valid[-1]]) if len(valid)
        else None),
        "restitution": (float(cor.mean_restitution) if cor.count >= 1
                        else None)}
