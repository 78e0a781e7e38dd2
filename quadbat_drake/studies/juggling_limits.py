"""How low a racket COR the rotors can juggle to a given apex: from the
model, the bound of the rotors' band and the bound of the juggling
stroke's family; from flights (the racket and the toss they are flown
with), the lowest COR juggled, bisected (LimitFlights, lowest_juggled;
scripts/juggling_limit.py runs them).

A racket of COR e that meets a ball coming down at w_in and must send it
back up at w_out moves up at u = (w_out - e w_in) / (1 + e) at the bat,
and must be back at the same height and speed one flight P later. The
band bounds the vertical acceleration to [-a_down, a_up] (every rotor at
the bottom, at the top of controller.thrust_margin's band): the fastest
periodic racket decelerates, then accelerates, bang-bang, reaching
u_max = a_down a_up P / (2 (a_down + a_up)). The stroke family
(planning/juggling_stroke.py) is smoother, so it needs a livelier racket:
its periodic stroke of some push and ramp the planner tries
(stroke_shapes) must stay within the band (effort at
most 1) at its push and fall levels, vertically (no correction on it).
"""

import dataclasses
import functools
from pathlib import Path

import numpy as np

from quadbat_drake.planning.ball_flight import post_batting_velocity
from quadbat_drake.planning.effort import EffortLimits
from quadbat_drake.planning.juggling_bats import level_efforts, stroke_shapes
from quadbat_drake.planning.juggling_stroke import periodic_levels
from quadbat_drake.planning.terminal_state import terminal_state
from quadbat_drake.plants.ball_model import predict_plane_crossing
from quadbat_drake.outputs import prepare_directory
from quadbat_drake.scenario import (
    GRAVITY,
    Scenario,
    believed,
    scenario_to_dict,
)
from quadbat_drake.studies.juggling_evaluation import (
    evaluation_run,
    failed_evaluation_run,
)
from quadbat_drake.studies.runner import run_records

# The rim's COR over the centre's of the paper's racket (Fig. 6: 0.5/0.7).
RIM_RATIO = 0.5 / 0.7
# The study's toss: released this far (m) above the batting plane, moving
# this fast (m/s) sideways on each axis, up to the apex it juggles.
TOSS_HEIGHT = 0.3
TOSS_DRIFT = 0.1
_BISECTIONS = 40
COR_STEP = 0.005  # the flown CORs are rounded to this


def with_racket(scenario: Scenario, restitution: float) -> Scenario:
    """`scenario` with a racket of COR `restitution` at its centre and
    RIM_RATIO times that at its rim, in the world and in the model (a
    racket measured before it is flown)."""
    racket = dict(restitution=restitution,
                  rim_restitution=RIM_RATIO * restitution)
    return dataclasses.replace(
        scenario, racket=dataclasses.replace(scenario.racket, **racket),
        model=dataclasses.replace(scenario.model, racket=dataclasses.replace(
            scenario.model.racket, **racket)))


def tossed(scenario: Scenario, apex: float) -> Scenario:
    """`scenario` with the ball tossed from TOSS_HEIGHT m above the
    batting plane, TOSS_DRIFT m/s sideways on each axis, to come down
    through the batting point from `apex` m above the plane (more than
    TOSS_HEIGHT): juggling at that apex from the first bat, not the
    default throw's way down from 1.43 m."""
    rise = np.sqrt(2 * (apex - TOSS_HEIGHT) / GRAVITY)
    flight = rise + np.sqrt(2 * apex / GRAVITY)  # drag-free, for the drift
    point = np.array([*scenario.juggling.batting_point,
                      scenario.batting.height])
    start = point + [-TOSS_DRIFT * flight, -TOSS_DRIFT * flight,
                     TOSS_HEIGHT]
    velocity = post_batting_velocity(start, point, scenario.ball,
                                     flight_time=None,
                                     apex=apex - TOSS_HEIGHT)
    return dataclasses.replace(scenario, ball=dataclasses.replace(
        scenario.ball, initial_position=start.tolist(),
        initial_velocity=velocity.tolist()))


def periodic_bat(scenario: Scenario, apex: float,
                 restitution: float):
    """(TerminalState, period (s)) of a ball juggled straight up and down
    over the batting point, `apex` m above the batting plane, off a
    racket of COR `restitution`, as the model flies it (drag included)."""
    model = believed(scenario)
    point = np.array([*scenario.juggling.batting_point,
                      scenario.batting.height])
    after = post_batting_velocity(point, point, model.ball, flight_time=None,
                                  apex=apex)
    flight = predict_plane_crossing(point, after, point[2], model.ball)
    racket = dataclasses.replace(model.racket, restitution=restitution)
    return (terminal_state(flight, after, racket, model.ball.radius),
            flight.time)


def _lowest(feasible) -> float:
    """The lowest COR in [0, 1] for which feasible(COR) holds, by
    bisection (feasible holds above it); 1 if it does not at 1."""
    low, high = 0.0, 1.0
    if not feasible(high):
        return high
    for _ in range(_BISECTIONS):
        middle = (low + high) / 2
        low, high = (low, middle) if feasible(middle) else (middle, high)
    return high


def _vertical_band(scenario: Scenario) -> tuple[float, float]:
    """(a_down, a_up) (m/s^2): the vehicle's vertical accelerations, level,
    with every rotor at the bottom and at the top of the band."""
    model = believed(scenario).quadrotor
    limits = EffortLimits.of(model, scenario.controller)
    return (GRAVITY - 4 * limits.low / model.mass,
            4 * limits.high / model.mass - GRAVITY)


def band_bound(scenario: Scenario, apex: float) -> float:
    """The lowest COR a bang-bang racket within the band can juggle to
    `apex` m (the module's u_max), no lag or attitude margin."""
    down, up = _vertical_band(scenario)
    terminal, period = periodic_bat(scenario, apex, 1.0)
    fastest = down * up * period / (2 * (down + up))
    w_in = -terminal.ball_velocity_before[2]
    w_out = terminal.ball_velocity_after[2]
    return float(np.clip((w_out - fastest) / (w_in + fastest), 0.0, 1.0))


def periodic_effort(scenario: Scenario, apex: float,
                    restitution: float) -> float:
    """The least effort of the periodic juggling strokes the planner tries
    (each push and ramp that leaves a fall of planner.min_segment_one) to
    `apex` m off a racket of COR `restitution`: the largest of the push's,
    the bat's and the fall's levels, vertically (inf if none is left)."""
    terminal, period = periodic_bat(scenario, apex, restitution)
    push, ramp = stroke_shapes(scenario.planner)
    keep = period - push - 3 * ramp >= scenario.planner.min_segment_one
    if not keep.any():
        return np.inf
    A, f = periodic_levels(terminal, period, push[keep], ramp[keep])
    model = believed(scenario).quadrotor
    levels, _, _ = level_efforts(
        terminal, np.stack([A, np.zeros_like(A), f], -1), model.mass,
        EffortLimits.of(model, scenario.controller))
    return float(np.nan_to_num(levels, nan=np.inf).max(axis=-1).min())


def stroke_bound(scenario: Scenario, apex: float) -> float:
    """The lowest COR whose periodic juggling stroke to `apex` m is within
    the band (periodic_effort at most 1)."""
    return _lowest(lambda e: periodic_effort(scenario, apex, e) <= 1.0)


def on_off(learning: bool) -> str:
    """The learning mode's name: "on" or "off"."""
    return "on" if learning else "off"


class LimitFlights:
    """Flies the runs of a COR at an apex, a campaign each (the studies'
    runner), and keeps them: `seeds` juggling runs of `bats` bats from
    `first_seed`, in output_dir/apex_A/learning_L/cor_C/runs.jsonl
    (`resume` keeps the runs there; `config` is the scenario file, for
    the record)."""

    def __init__(self, client, scenario: Scenario, *, seeds: int,
                 first_seed: int, bats: int, min_made: int,
                 output_dir: Path, resume: bool, config: Path):
        self._client, self._scenario = client, scenario
        self._seeds, self._first_seed, self._bats = seeds, first_seed, bats
        self._min_made, self._output_dir = min_made, output_dir
        self._resume, self._config = resume, config
        self.flown = []  # (apex, learning, COR, runs) in the order flown

    def juggled(self, apex: float, learning: bool,
                restitution: float) -> bool:
        """Whether at least `min_made` seeds made every bat at `apex` m
        off a racket of COR `restitution`, `learning` on or off."""
        scenario = tossed(with_racket(dataclasses.replace(
            self._scenario, juggling=dataclasses.replace(
                self._scenario.juggling, apex_height=apex,
                learning=learning), seed=self._first_seed), restitution),
            apex)
        directory = prepare_directory(
            self._output_dir / f"apex_{apex:g}"
            / f"learning_{on_off(learning)}" / f"cor_{restitution:.3f}")
        records, _ = run_records(
            self._client, functools.partial(evaluation_run, scenario,
                                            (learning,), self._bats),
            self._seeds, directory=directory,
            identity=dict(config=str(self._config),
                          first_seed=self._first_seed,
                          scenario=scenario_to_dict(scenario),
                          seeds=self._seeds, bats=self._bats),
            extendable="seeds", resume=self._resume,
            failed=functools.partial(failed_evaluation_run, scenario,
                                     (learning,)),
            records_file="runs.jsonl", unit="run",
            desc=f"apex {apex:g} m, learning {on_off(learning)}, "
                 f"COR {restitution:.3f}")
        runs = sorted((r for r in records if r["case"] < self._seeds),
                      key=lambda r: r["case"])
        self.flown.append((apex, learning, restitution, runs))
        return sum(r["consecutive_bats"] >= self._bats
                   for r in runs) >= self._min_made


def lowest_juggled(flights: LimitFlights, apex: float, learning: bool,
                   low: float, high: float, resolution: float):
    """(lowest COR juggled, highest not) at `apex` m, `learning` on or
    off: `high` flown first, then bisected down towards `low` (not flown)
    until within `resolution`; (None, high) if `high` is not juggled."""
    if not flights.juggled(apex, learning, high):
        return None, high
    while high - low > resolution:
        middle = round((low + high) / 2 / COR_STEP) * COR_STEP
        if middle <= low or middle >= high:
            break
        if flights.juggled(apex, learning, middle):
            high = middle
        else:
            low = middle
    return high, low
