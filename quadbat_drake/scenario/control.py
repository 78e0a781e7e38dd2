"""The controller's sections: the Smith predictor, what every control
strategy's section holds (ControllerParams; each strategy's own is a
dataclass deriving from it, in its module under control/), and the
batting planner's tuning."""

import copy
import dataclasses
import math
import typing
from dataclasses import dataclass

from quadbat_drake.scenario.kinds import controller_kinds, kind_of
from quadbat_drake.scenario.rules import (
    ASCENDING, NON_NEGATIVE, NON_NEGATIVE_LIST, POSITIVE, POSITIVE_LIST,
    RATE, ScenarioError, checked, duration_range, one_of, optional)
from quadbat_drake.scenario.world import GRAVITY, QuadrotorParams

# s, the least step of a planner search (its candidates are each step of
# a range of at most a few seconds)
SEARCH_STEP = (lambda v: v >= 0.01, "must be at least 0.01 s")


@dataclass
class SmithParams:
    """The Smith predictor's nominal model (Section 4.3, Fig. 3), on the
    model's mass (model.quadrotor.mass); an unset delay is the link's."""
    # s, estimated delay
    delay: typing.Optional[float] = checked(None, optional(NON_NEGATIVE))
    # s, low-pass F on the mismatch
    filter_time_constant: float = checked(0.04, NON_NEGATIVE)
    # s, per inertial axis x, y, z: time constants of the constant-
    # disturbance estimate (the velocity mismatch integrated into an
    # acceleration bias that the LQR cancels); 0: none on that axis.
    disturbance_time_constant: list[float] = checked(
        lambda: [1.0, 1.0, 0.3],
        (lambda v: len(v) == 3 and min(v) >= 0,
         "must be 3 non-negative numbers"))
    # Per axis x, y, along the thrust: true, that estimate is made while
    # the planner's reference is at rest (the hover before the throw, home
    # after the return) and held while it moves; false, it is made
    # throughout. A wind is constant; the thrust error is not (the motor
    # lag's mean surplus grows with the maneuver's thrust changes).
    hold_disturbance_while_maneuvering: list[bool] = checked(
        lambda: [True, True, False],
        (lambda v: len(v) == 3, "expected 3 booleans"))


@dataclass
class ControllerParams:
    """The controller: section, what every control strategy's holds. A
    strategy is a dataclass deriving from this one, registered under its
    kind (kinds.register_controller), that holds its own parameters
    besides these and builds its systems (add_ground, add_on_board).
    These are what the stations, the batting planner and the metrics read
    of any strategy. A value left unset (None) is settled when its
    Scenario is built (settled)."""
    # The strategy (kinds.py): "subspace_lqr" (the paper's), "geometric"
    # or another registered one. Unset: the kind the section's class is
    # registered as.
    kind: str = checked("", (
        lambda v: v in controller_kinds(),
        lambda: f"must be one of {', '.join(controller_kinds())}"))
    # The ground part predicts the vehicle's state over the link's delay
    # (smith:).
    smith_predictor: bool = True
    # Hz, the on-board loop (the radio link's delay counts its samples)
    stabilizer_rate: float = checked(500.0, RATE)
    # What the batting planner's feedforward carries besides the
    # reference's state: "flatness" (its Euler-angle rates and
    # accelerations) or "lead" (the set-point and thrust taken
    # feedforward_lead s ahead, nothing more). Unset: flatness, unless
    # the kind's settings say otherwise.
    feedforward: typing.Optional[str] = checked(
        None, optional(one_of("flatness", "lead")))
    # s, how far ahead of the reference the feedforward is taken. Unset:
    # for flatness, the mean of the motors' time constants up and down
    # (quadrotor.*), the lag of the torque two rotors make speeding up
    # and slowing down, which the reference's rates and accelerations do
    # not foresee; for lead, the attitude loop's low-frequency lag (the
    # kind's set_point_lag).
    feedforward_lead: typing.Optional[float] = checked(
        None, optional(NON_NEGATIVE))
    # Fraction of max_rotor_thrust kept free at each end of every rotor's
    # range for the attitude torques: the reference must fit inside, and
    # the thrust command is limited to the band it leaves.
    thrust_margin: float = checked(
        0.05, (lambda v: 0 <= v < 0.5, "must be in [0, 0.5)"))
    # rad, the largest roll or pitch of the reference and of the command
    # (beyond it the vehicle has tumbled). Unset: the tilt at which the
    # thrust band's top just holds the altitude, acos(m g / (4 (1 -
    # thrust_margin) max_rotor_thrust)).
    max_tilt: typing.Optional[float] = checked(None, optional((
        lambda v: 0 < v < math.pi / 2, "must be in (0, pi/2)")))
    # Not a setting: what settled derived (name -> value), so that a copy
    # (dataclasses.replace) derives afresh each value it still holds; a
    # value equal to the derived one counts as derived.
    derived: dataclasses.InitVar[typing.Optional[dict]] = None

    def __post_init__(self, derived):
        self.derived = derived
        self.kind = self.kind or kind_of(type(self))

    def settled(self, quadrotor: QuadrotorParams) -> "ControllerParams":
        """A copy with every unset value derived: the kind's own
        (defaults), then the feedforward, its lead and the tilt limit,
        for `quadrotor` (what the controller believes of it). The values
        an earlier settling derived (self.derived) and that the copy
        still holds are derived again: the settings or the quadrotor may
        have changed since."""
        values = {f.name: getattr(self, f.name)
                  for f in dataclasses.fields(self)}
        for name, value in (self.derived or {}).items():
            if values[name] == value:
                values[name] = None
        derived = {name: value for name, value in self.defaults(values).items()
                   if values[name] is None}
        values.update(copy.deepcopy(derived))  # a scenario's lists are its own
        if values["feedforward"] is None:
            values["feedforward"] = derived["feedforward"] = "flatness"
        if values["feedforward_lead"] is None:
            values["feedforward_lead"] = derived["feedforward_lead"] = (
                motor_lag(quadrotor) if values["feedforward"] == "flatness"
                else type(self)(**values).set_point_lag())
        if values["max_tilt"] is None:
            values["max_tilt"] = derived["max_tilt"] = math.acos(min(
                1.0, quadrotor.mass * GRAVITY
                / thrust_band(self, quadrotor)[1]))
        return type(self)(**values, derived=derived)

    def defaults(self, values: dict) -> dict:
        """The kind's values for its unset settings (name -> value), given
        the section's `values` (name -> value, None where unset)."""
        return {}

    def set_point_lag(self) -> float:
        """s, the low-frequency lag of the kind's attitude loop behind its
        set-point: feedforward "lead"'s default lead."""
        raise ScenarioError(
            f"controller.feedforward_lead: controller.kind {self.kind} has "
            "no default for feedforward: lead; set it")

    def check(self, scenario) -> None:
        """Raises ScenarioError where the kind cannot fly `scenario` (a
        Scenario): validate's checks across sections."""

    def add_ground(self, builder, scenario, estimates) -> dict:
        """Adds the strategy's ground-station systems to `builder`, acting
        on `estimates` (control/controllers.Estimates); returns the output
        ports the station exports, by name (control/controllers.py)."""
        raise NotImplementedError(f"controller.kind {self.kind}")

    def add_on_board(self, builder, scenario):
        """Adds the strategy's on-board systems to `builder`; returns their
        (command input, quadrotor_state input, control output) ports."""
        raise NotImplementedError(f"controller.kind {self.kind}")


def thrust_band(params: ControllerParams,
                quadrotor: QuadrotorParams) -> tuple[float, float]:
    """(lowest, highest) collective thrust (N) that leaves every rotor
    thrust_margin of its range for the torques."""
    top = 4 * quadrotor.max_rotor_thrust
    return params.thrust_margin * top, (1 - params.thrust_margin) * top


def motor_lag(quadrotor: QuadrotorParams) -> float:
    """s, the lag of a roll or pitch torque: two rotors speed up and two
    slow down, so the mean of the motors' two time constants."""
    return 0.5 * (quadrotor.motor_time_constant_up
                  + quadrotor.motor_time_constant_down)


@dataclass
class PlannerParams:
    """The batting planner's tuning (planning/batting_planner.py and the
    plan it makes, planning/batting_plan.py, candidate_search.py,
    juggling_bats.py): the candidates each plan tries, the return home,
    when it replans and when a bat is over. (The resolutions of its effort
    samples are the modules' own.)"""
    # "optimal": the batted flight time, the segment-two length and the
    # start of segment one are chosen per throw for the least peak effort;
    # "fixed": batting.flight_time and segment_two_duration (shortened
    # when time is short), segment one starting at once.
    kind: str = checked("optimal", one_of("optimal", "fixed"))
    # The reference's segment two: "consistent" or "paper" (Eq. 19)
    reference: str = checked("consistent", one_of("consistent", "paper"))
    # s, T - t1, for kind: fixed
    segment_two_duration: float = checked(0.35, POSITIVE)
    # s, for kind: optimal
    segment_two_range: list[float] = checked(lambda: [0.1, 0.5],
                                             duration_range(5))
    # s, batting point to home
    return_duration: float = checked(1.2, POSITIVE)
    # s, segment two runs on past the batting time in case the bat is late
    extension: float = checked(0.1, POSITIVE)
    # m, a rising ball this close to the quadrotor was batted
    bat_range: float = checked(0.3, POSITIVE)
    # s, shortest time to reach the start of segment two (juggling: the
    # shortest fall before the stroke)
    min_segment_one: float = checked(0.2, POSITIVE)
    # s, shortest segment two the fixed planner tries
    min_segment_two: float = checked(0.15, POSITIVE)
    # s, between the segment-two durations tried (at least 10 ms: the
    # search tries every step of each range, and a plan must fit its tick)
    segment_two_step: float = checked(0.05, SEARCH_STEP)
    # s, between the batted flight times tried (batting.flight_time_range)
    flight_time_step: float = checked(0.1, SEARCH_STEP)
    # s, between the start delays tried (from a reference at rest)
    start_delay_step: float = checked(0.2, SEARCH_STEP)
    # Segment-two thrusts tried, relative to the one that holds the
    # altitude at the racket's tilt.
    segment_two_thrusts: list[float] = checked(lambda: [0.5, 1.0, 1.5],
                                               POSITIVE_LIST)
    # Sideways velocities at t1 tried, in units of segment one's average
    # velocity (0: segment two starts still across the normal).
    cruise_factors: list[float] = checked(lambda: [0.0, 0.75, 1.5, 2.25],
                                          NON_NEGATIVE_LIST)
    # s, the juggling strokes tried (planning/juggling_stroke.py): each
    # push with each ramp, the fall taking the rest of the time to the
    # bat; the first of each makes the shortest stroke.
    push_durations: list[float] = checked(
        lambda: [0.0, 0.05, 0.1, 0.15, 0.2], NON_NEGATIVE_LIST, ASCENDING)
    ramp_durations: list[float] = checked(
        lambda: [0.06, 0.08, 0.1, 0.12], POSITIVE_LIST, ASCENDING)
    # The return durations tried, in order, in units of
    # planner.return_duration (the last flown if none is within
    # return_effort) ...
    return_stretches: list[float] = checked(lambda: [1.0, 1.5, 2.0, 3.0],
                                            POSITIVE_LIST)
    # ... and those a batting plan must leave one of within return_effort
    # (the defaults: those home within metrics.RETURN_LIMIT, 2 s, of the
    # bat).
    return_checks: list[float] = checked(lambda: [1.0, 1.5], POSITIVE_LIST)
    # peak effort a return may have (planning/effort.py)
    return_effort: float = checked(
        0.6, (lambda v: 0 < v <= 1, "must be in (0, 1]"))
    # peak efforts this close count as equal
    effort_tolerance: float = checked(0.15, NON_NEGATIVE)
    # relative: aim sensitivities this close count as equal too
    sensitivity_tolerance: float = checked(0.1, NON_NEGATIVE)
    # s, at most one new plan per this interval (a refused plan is tried
    # again after it)
    replan_period: float = checked(0.1, NON_NEGATIVE)
    # s after each link tick (1 / link.rate) that the planner runs:
    # passing sets vehicle b's to half a tick, so that each vehicle's plan
    # is checked against the other's latest (planning/clearance.py)
    tick_offset: float = checked(0.0, NON_NEGATIVE)
    # m, batting point change that triggers a new plan
    replan_distance: float = checked(0.005, NON_NEGATIVE)
    # s, batting time change that triggers a new plan
    replan_time: float = checked(0.003, NON_NEGATIVE)
    # s, no new plan this close to segment two (late replans leave
    # transients the LQR cannot settle before the bat)
    replan_cutoff: float = checked(0.3, NON_NEGATIVE)
    # A single throw's replan whose peak effort is above both this and
    # the current plan's is dropped (the plan flown), unless the batting
    # point moved more than forced_replan_distance: a late replan for a
    # centimetre of prediction noise asks for tens of rad/s^2, whose
    # attitude transient at the bat costs more aim than the centimetre.
    replan_effort: float = checked(
        0.5, (lambda v: 0 < v <= 1, "must be in (0, 1]"))
    # m, a batting point moved this far is replanned whatever its effort
    # (the ball would meet the racket far from its centre)
    forced_replan_distance: float = checked(0.03, NON_NEGATIVE)
    # s, juggling: a predicted crossing this soon after the last bat is
    # the batted ball's old flight, coasting in the tracker
    min_bat_interval: float = checked(0.2, POSITIVE)
