"""Passing: one Simulator run of two quadrotors batting one ball to each
other (passing_diagram.py), stopped at the requested passes or the first
failure, and its metrics.

A pass is a bat by one vehicle that the other bats in turn; the throw's
first bat (vehicle a's) is the first pass once b bats it. Every
CHECK_PERIOD s the run checks its logs: a state no longer finite (a
divergence), a vehicle that tumbled, the ball dropped, the vehicles
closer than passing.min_separation, a vehicle batting its own pass, or no
bat within juggling.max_bat_interval ends it with that failure. An
exception in a flight ends it as a failure too (a divergence or a
fault), never a traceback.
"""

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from tqdm import tqdm

from quadbat_drake.diagram import has_subsystem, subsystem
from quadbat_drake.juggling import (
    CHECK_PERIOD,
    MISS_DEPTH,
    ball_position_at,
)
from quadbat_drake.metrics import longest_saturation, planner_compute
from quadbat_drake.passing_diagram import (
    VEHICLES,
    make_passing_diagram,
    passing_logged,
    separations,
    set_passing_initial_conditions,
    vehicle_scenarios,
)
from quadbat_drake.plants.ball_model import predict_plane_crossing
from quadbat_drake.scenario import (
    Scenario,
    model_values,
    scenario_to_dict,
    validate,
)
from quadbat_drake.signals import (
    IMPACT_VELOCITY_AFTER,
    BallState,
    Impact,
    QuadrotorState,
)
from quadbat_drake.simulation import fault_of
from quadbat_drake.world import draw_world, world_values

TUMBLE_TILT = np.pi / 2  # rad of roll or pitch: a vehicle tumbled


def passing_duration(scenario: Scenario, passes: int) -> float:
    """The longest run (s) `passes` passes may take: a bat for each and
    one more, each within juggling.max_bat_interval, and the throw."""
    return (passes + 2) * scenario.juggling.max_bat_interval


def with_passes(scenario: Scenario, passes: int) -> Scenario:
    """`scenario` asking for `passes` passes (passing.passes) over the
    duration fly_passing flies for them, validated (a ScenarioError
    naming the key when too many or too few)."""
    asked = dataclasses.replace(scenario, passing=dataclasses.replace(
        scenario.passing, passes=passes))
    return validate(dataclasses.replace(
        asked, duration=passing_duration(asked, passes)))


class _Watch:
    """Checks a passing run as its logs come in: the bats made, by whom,
    and why it must stop."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.bats = []  # (time (s, sim), racket) of each impact
        self.failure = None

    @property
    def passes(self) -> int:
        return max(len(self.bats) - 1, 0)

    def update(self, logs: dict) -> bool:
        """Takes a drain of the logs; True when the run is over."""
        times = logs["time"]
        impacts = Impact(logs["impact"].T) if len(times) else None
        release = self.scenario.ball.release_time
        for k in range(len(times)):
            if impacts.count[k] > len(self.bats):
                racket = int(impacts.racket[k])
                if self.bats and self.bats[-1][1] == racket:
                    self.failure = (f"{VEHICLES[racket]} batted its own "
                                    f"pass at {times[k] - release:.2f} s")
                    return True
                self.bats.append((float(impacts.time[k]), racket))
            self.failure = self._failure(times[k], logs, k)
            if self.failure is not None:
                return True
            if self.passes >= self.scenario.passing.passes:
                return True
        return False

    def _failure(self, t, logs, k) -> str | None:
        scenario = self.scenario
        since = t - scenario.ball.release_time
        if not all(np.isfinite(logs[name][k]).all()
                   for name in ("ball_state", *(f"{v}_state"
                                                for v in VEHICLES))):
            return f"the simulation diverged at {since:.2f} s"
        ball = BallState(logs["ball_state"][k])
        states = [QuadrotorState(logs[f"{name}_state"][k])
                  for name in VEHICLES]
        for name, q in zip(VEHICLES, states):
            if max(abs(q.phi), abs(q.theta)) > TUMBLE_TILT:
                return f"{name} tumbled at {since:.2f} s"
        apart = float(separations(*(logs[f"{name}_state"][k:k + 1]
                                    for name in VEHICLES))[0])
        if apart < scenario.passing.min_separation:
            return (f"the vehicles came {apart:.3f} m apart at {since:.2f} s "
                    f"(passing.min_separation = "
                    f"{scenario.passing.min_separation:g} m)")
        if ball.z < min(q.z for q in states) - MISS_DEPTH and ball.vz < 0:
            return f"the ball was dropped at {since:.2f} s"
        last = self.bats[-1][0] if self.bats else scenario.ball.release_time
        if t - last > scenario.juggling.max_bat_interval:
            return (f"no bat within juggling.max_bat_interval = "
                    f"{scenario.juggling.max_bat_interval:g} s at "
                    f"{since:.2f} s")
        return None


@dataclass
class PassingRun:
    """A passing run: its scenario, logs (name -> (N, size), "time" ->
    (N,)), the Simulator's wall time (s), the passes made, why it ended
    (None: all made), and each vehicle's planner state at the end."""
    scenario: Scenario
    logs: dict
    sim_wall_time: float
    passes: int
    failure: str | None
    planners: dict


def fly_passing(scenario: Scenario, *, passes: int | None = None,
                progress: bool = False) -> PassingRun:
    """Flies a passing scenario until `passes` passes (default
    passing.passes) or the first failure, checking every CHECK_PERIOD s;
    with `progress`, a tqdm bar of the passes on stderr."""
    passes = scenario.passing.passes if passes is None else passes
    scenario = with_passes(scenario, passes)
    diagram = make_passing_diagram(scenario)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    set_passing_initial_conditions(diagram, context, scenario)
    config = scenario.simulation.simulator
    context.SetAccuracy(config.accuracy)
    ApplySimulatorConfig(config, simulator)
    simulator.Initialize()
    loggers = {name: subsystem(diagram, f"{name}_logger")
               for name in passing_logged()
               if has_subsystem(diagram, f"{name}_logger")}
    watch = _Watch(scenario)
    drains, wall, failure = [], 0.0, None
    end = scenario.ball.release_time + scenario.duration
    with tqdm(total=passes, unit="pass", disable=not progress,
              leave=False) as bar:
        t, over = 0.0, False
        while not over and t < end:
            t = min(t + CHECK_PERIOD, end)
            start = time.perf_counter()
            try:
                simulator.AdvanceTo(t)
            except Exception as e:  # noqa: BLE001 -- a failure, not a crash
                failure = fault_of(e, diagram)
            wall += time.perf_counter() - start
            drains.append(_drain(loggers, context))
            over = watch.update(drains[-1]) or failure is not None
            bar.update(min(watch.passes, passes) - bar.n)
    logs = {name: np.concatenate([d[name] for d in drains])
            for name in drains[0]}
    failure = watch.failure or failure
    if failure is None and watch.passes < passes:
        failure = f"the run reached its duration ({scenario.duration:g} s)"
    planners = {}
    for name in VEHICLES:
        planner = subsystem(diagram, f"{name}_ground_station::planner")
        planners[name] = planner.planner_state(
            planner.GetMyContextFromRoot(context))
    return PassingRun(scenario, logs, wall, min(watch.passes, passes),
                      failure, planners)


def _drain(loggers: dict, context) -> dict:
    """The samples of each logger since the last drain, the loggers
    emptied: name -> (N, size), "time" -> (N,)."""
    logs = {}
    for name, logger in loggers.items():
        log = logger.FindMutableLog(context)
        logs[name] = log.data().T.copy()
        # the loggers sample together, at simulation.log_rate
        logs.setdefault("time", log.sample_times().copy())
        log.Clear()
    return logs


def pass_metrics(run: PassingRun) -> list[dict]:
    """One record per bat: its time (s from the release), the passer and
    the receiver, where the batted ball comes down through the batting
    plane (flown on from the impact in the world's drag, m) and its
    distance from the receiver's batting point (where the passer aims:
    passing.batting_offset beyond the receiver's home; the aim error at
    the receiver), and whether the receiver's racket met it."""
    scenario = run.scenario
    logs = run.logs
    times, balls = logs["time"], logs["ball_state"]
    impacts = Impact(logs["impact"].T)
    ball = draw_world(scenario).ball
    # each receiver's batting point: where its passer aims
    aimed = [np.asarray(v.juggling.batting_point)
             for v in vehicle_scenarios(scenario)][::-1]
    first = [int(np.argmax(impacts.count >= n))
             for n in range(1, int(impacts.count.max(initial=0)) + 1)]
    records = []
    for n, k in enumerate(first):
        impact = Impact(logs["impact"][k])
        passer = int(impact.racket)
        receiver = 1 - passer
        t = float(impact.time)
        crossing = predict_plane_crossing(
            ball_position_at(times, balls, t),
            np.array(impact[IMPACT_VELOCITY_AFTER]),
            scenario.batting.height, ball)
        landing = None if crossing is None else crossing.position[:2]
        records.append({
            "time": t - scenario.ball.release_time,
            "passer": VEHICLES[passer], "receiver": VEHICLES[receiver],
            "landing_point": None if landing is None else landing.tolist(),
            "aim_error": (None if landing is None else float(
                np.linalg.norm(landing - aimed[receiver]))),
            "received": n + 1 < len(first),
        })
    return records


def passing_metrics(run: PassingRun) -> dict:
    """metrics.json of a passing run (SI units; times from the release,
    ball.release_time)."""
    scenario, logs = run.scenario, run.logs
    passes = pass_metrics(run)
    received = [p["aim_error"] for p in passes
                if p["received"] and p["aim_error"] is not None]
    times = logs["time"]
    vehicles = {}
    for name, vehicle in zip(VEHICLES, vehicle_scenarios(scenario)):
        world = draw_world(vehicle)
        states = logs[f"{name}_state"]
        vehicles[name] = {
            "max_tilt": float(np.abs(states[:, 3:5]).max()),
            "longest_rotor_saturation": longest_saturation(
                times, logs[f"{name}_rotor_thrusts"],
                world.quadrotor.max_rotor_thrust
                * np.asarray(world.quadrotor.rotor_thrust_gains)),
            "planner_compute": planner_compute(
                run.planners[name].compute),
            "evasions": [t - scenario.ball.release_time
                         for t in run.planners[name].evasions],
            "world": world_values(world),
        }
    sim_time = float(times[-1]) if len(times) else 0.0
    return {
        "success": run.failure is None,
        "consecutive_passes": run.passes,
        "requested_passes": scenario.passing.passes,
        "failure": run.failure,
        "passes": passes,
        "aim_error": ({"median": float(np.median(received)),
                       "p90": float(np.percentile(received, 90)),
                       "max": float(np.max(received))}
                      if received else None),
        "min_separation": float(separations(
            logs["quadrotor_a_state"], logs["quadrotor_b_state"]).min()),
        "vehicles": vehicles,
        "model": model_values(scenario),
        "release_time": scenario.ball.release_time,
        "sim_time": sim_time,
        "sim_wall_time": run.sim_wall_time,
        "real_time_factor": (sim_time / run.sim_wall_time
                             if run.sim_wall_time else None),
        "scenario": scenario_to_dict(scenario),
    }
