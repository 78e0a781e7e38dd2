"""The ground station's planner: plan_batting (planning/batting_plan.py,
its candidate search planning/candidate_search.py) on the shipped throw
(the optimal planner's choice within its ranges, its effort against the
reference it returns, the fixed planner, the start delay, plans from a
moving state), its failures and their messages, and the BattingPlanner
system (planning/batting_planner.py: ports, state, ticks at the link
rate, planning from the ball tracker's estimate and prediction, the
preview, replanning from the reference's state and how often the
prediction is looked at, the switch to the return (the bat, the batting
time passed with no ball still coming, the extension), hovering on an
infeasible task, the feed-forward and its lead)."""

import dataclasses
import re

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from helpers import segment_two_start
from quadbat_drake.estimators.ball_tracker import crossing_prediction
from quadbat_drake.planning import batting_planner
from quadbat_drake.planning.batting_plan import (
    PlanChoice,
    PlanningFailure,
    flight_times,
    plan_batting,
)
from quadbat_drake.planning.batting_planner import (
    BATTING,
    HOVER,
    RETURNING,
    BattingPlanner,
    PlannerState,
    crossing_from_prediction,
)
from quadbat_drake.planning.candidate_search import (
    _REFINE_BATCH,
    EFFORT_SAMPLES,
    refine,
)
from quadbat_drake.planning.reference import batting_reference
from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.quadrotor_model import flat_outputs, mixer_matrix
from quadbat_drake.scenario import GRAVITY, load_scenario, thrust_band
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    COMMAND_DERIVATIVES,
    COMMAND_INPUTS,
    ESTIMATE_STATE,
    PREDICTION_POSITION,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    Aim,
    BallEstimate,
    BallState,
    Command,
    Disturbance,
    Prediction,
    QuadrotorState,
    size,
    zeros,
)
from quadbat_drake.control.smith_predictor import smith_delay

SCENARIO = load_scenario()
PLANNER = SCENARIO.planner  # the tuning the shipped scenario plans with
QUAD = SCENARIO.quadrotor
HOVER_STATE = np.concatenate([QUAD.initial_position, np.zeros(9)])
# [p, v, a, jerk, snap] of the quadrotor hovering at its initial position.
HOVER_START = np.zeros((5, 3))
HOVER_START[0] = QUAD.initial_position
THROW = np.concatenate([SCENARIO.ball.initial_position,
                        SCENARIO.ball.initial_velocity])
HOVER_THRUST = QUAD.mass * GRAVITY
HOVER_OUTPUT = [0, 0, 0, 0, 0.4, 0, 0, 0]
HOVER_FEEDFORWARD = [HOVER_THRUST, 0, 0, 0, 0, 0, 0]
PERIOD = 1.0 / SCENARIO.link.rate  # s
PREVIEW = smith_delay(SCENARIO)  # s, what the batting diagram uses


def _replace(scenario, **sections):
    """The scenario with fields of its sections replaced:
    _replace(s, batting=dict(target=...))."""
    return dataclasses.replace(scenario, **{
        name: dataclasses.replace(getattr(scenario, name), **fields)
        for name, fields in sections.items()})


def _estimate(ball_state, valid=True):
    """A `ball_estimate` vector (BallEstimate layout, no uncertainty)."""
    estimate = zeros(BallEstimate)
    estimate.valid = 1.0 if valid else 0.0
    estimate[ESTIMATE_STATE] = ball_state
    return estimate[:]


def _prediction(ball_state, time=0.0, scenario=SCENARIO):
    """The `prediction` vector of a ball in state `ball_state` at `time` s,
    as PerfectBallTracker makes it."""
    return crossing_prediction(np.asarray(ball_state, dtype=float),
                               np.zeros((6, 6)), time,
                               scenario.batting.height, scenario.ball)


def _crossing(ball_state, time=0.0):
    return crossing_from_prediction(_prediction(ball_state, time))


def _moved(prediction, offset=(0.0, 0.0, 0.0), delay=0.0):
    """`prediction` with the batting point moved by `offset` (m) and the
    batting time by `delay` (s)."""
    moved = np.array(prediction, dtype=float)
    moved[PREDICTION_POSITION] += offset
    Prediction(moved).time += delay
    return moved


PREDICTION = _prediction(THROW)  # the shipped throw, seen at t = 0
CROSSING = crossing_from_prediction(PREDICTION)


@pytest.fixture(scope="module")
def plan():
    """(terminal, reference, choice) for the shipped throw from hover."""
    return plan_batting(SCENARIO, time=0.0, start=HOVER_START,
                        crossing=CROSSING)


@pytest.fixture
def attempts(monkeypatch):
    """Every plan_batting call the planner system makes, as (time, the
    PlanningFailure message or None)."""
    calls = []

    def recording(scenario, **kwargs):
        try:
            result = plan_batting(scenario, **kwargs)
        except PlanningFailure as failure:
            calls.append((kwargs["time"], str(failure)))
            raise
        calls.append((kwargs["time"], None))
        return result
    monkeypatch.setattr(batting_planner, "plan_batting", recording)
    return calls


def _planner(scenario=SCENARIO, quadrotor_state=HOVER_STATE,
             ball_state=THROW, *, estimate=None, prediction=None,
             preview=0.0):
    """A standalone planner with fixed inputs: by default the ball
    estimate is `ball_state` (valid) and the prediction that of
    `ball_state` seen at t = 0."""
    planner = BattingPlanner(scenario, preview=preview)
    context = planner.CreateDefaultContext()
    planner.quadrotor_state_port.FixValue(context, quadrotor_state)
    planner.ball_estimate_port.FixValue(
        context, _estimate(ball_state) if estimate is None else estimate)
    planner.prediction_port.FixValue(
        context, _prediction(ball_state, 0.0, scenario)
        if prediction is None else prediction)
    return planner, context


def _advance(planner, context, start, end):
    """Simulate the planner alone from `start` to `end` s."""
    context.SetTime(start)
    simulator = Simulator(planner, context)
    simulator.Initialize()
    simulator.AdvanceTo(end)


def _outputs(planner, context, t):
    """All four vector outputs at time `t` (the state is left as it is)."""
    context.SetTime(t)
    return {name: planner.GetOutputPort(name).Eval(context).copy()
            for name in ("reference", "feedforward", "time_to_go",
                         "desired_state")}


def _assert_hover_outputs(out):
    """The outputs of a planner hovering at the initial position."""
    np.testing.assert_allclose(out["reference"], HOVER_OUTPUT, atol=1e-12)
    np.testing.assert_allclose(out["desired_state"], HOVER_OUTPUT,
                               atol=1e-12)
    np.testing.assert_allclose(out["feedforward"], HOVER_FEEDFORWARD,
                               atol=1e-12)
    assert out["time_to_go"][0] == -1.0


def _efforts(scenario, reference, times):
    """The effort (planning/effort.py's definition, written out here from
    Eq. 1 and Eq. 20) of the reference's feed-forward at `times`: rotor
    thrusts from the mixer matrix inverted on [U1, Ixx phi_ddot,
    Iyy theta_ddot, 0], each as a fraction of the way from hover to its
    band's edge on its side, and the tilt over max_tilt."""
    q, c = scenario.quadrotor, scenario.controller
    ff = Command(np.array([reference.feedforward(t) for t in times]).T)
    zero = np.zeros(len(times))
    torques = np.stack([ff.U1, q.inertia[0] * ff.phi_ddot,
                        q.inertia[1] * ff.theta_ddot, zero], axis=1)
    rotors = torques @ np.linalg.inv(mixer_matrix(q)).T
    hover = q.mass * GRAVITY / 4
    low = c.thrust_margin * q.max_rotor_thrust
    high = (1 - c.thrust_margin) * q.max_rotor_thrust
    rotor = np.maximum((rotors - hover) / (high - hover),
                       (hover - rotors) / (hover - low)).max(axis=1)
    return np.maximum(rotor,
                      np.abs([ff.phi, ff.theta]).max(axis=0) / c.max_tilt)


def _planner_samples(time, terminal, choice):
    """The times the planner samples a candidate's effort at: 16 across
    segment one (from the end of the start delay to t1), and segment two
    (constant; here 5 times across it and its extension)."""
    begin = time + choice.start_delay
    t1 = terminal.time - choice.segment_two_duration
    return np.concatenate([
        np.linspace(begin, t1, EFFORT_SAMPLES),
        np.linspace(t1, terminal.time + PLANNER.extension - 1e-9, 5)])


def _on_grid(value, low, step):
    """value is low + k step for a whole k >= 0 (to round-off)."""
    k = (value - low) / step
    return k > -1e-9 and abs(k - round(k)) < 1e-6


# --- plan_batting ------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_bound_ordered_search_finds_every_choosable_candidate(seed):
    """refine, given lower bounds of the candidates' peak efforts,
    evaluates every candidate that select could choose (peak within 1
    and within planner.effort_tolerance of the least such peak) with its exact
    peak, so the choice is the exhaustive one's; the others it evaluates
    (or not) are beyond that band. The bounds are drawn below the peaks
    (some equal, some far below), the peaks around the band's edge."""
    rng = np.random.default_rng(seed)
    n = 20 * _REFINE_BATCH + 7  # enough that a bound too tight shows
    peaks = rng.uniform(0.2, 1.4, n)
    lower = peaks - rng.choice([0.0, 0.02, 0.3], n) * rng.uniform(0, 1, n)
    calls = []

    def evaluate(index):
        calls.append(len(index))
        return peaks[index]
    found = refine(lower, evaluate,
                   lambda best: min(best + PLANNER.effort_tolerance, 1.0))
    least = peaks[peaks <= 1.0].min()
    band = (peaks <= 1.0) & (peaks <= least + PLANNER.effort_tolerance)
    np.testing.assert_array_equal(found[band], peaks[band])
    evaluated = ~np.isnan(found)
    np.testing.assert_array_equal(found[evaluated], peaks[evaluated])
    assert np.nanmin(np.where(found <= 1.0, found, np.nan)) == least
    assert evaluated.sum() < n  # the bounds did spare some
    assert max(calls) <= _REFINE_BATCH


def test_bound_ordered_search_without_a_feasible_candidate():
    """With no peak within 1, every candidate whose bound is within 1 is
    evaluated (the planner then explains the least one's excess)."""
    peaks = np.array([1.2, 1.5, 1.1, 3.0])
    lower = np.array([0.9, 1.6, 1.05, 0.5])
    found = refine(lower, lambda index: peaks[index], lambda best: 1.0)
    np.testing.assert_array_equal(found[[0, 3]], peaks[[0, 3]])
    assert np.isnan(found[[1, 2]]).all()


def test_plan_of_the_shipped_throw(plan):
    """The shipped throw is batted at the paper's point and time
    ((0.20, 0.52, 0.6), t_r = 1.18 s; the scenario's velocity is rounded
    to 0.1 mm/s, so 1 mm and 1 ms), and the post-batting velocity carries
    the ball to the target in the chosen flight time (shooting converges
    to 1e-7 m; 1e-6). The reference starts at the hovering quadrotor (to
    the snap) and reaches the terminal position at T with the terminal
    state's racket velocity, whose tangential part (the planner's choice)
    is across the normal; 1e-9."""
    terminal, reference, choice = plan
    assert terminal.time == pytest.approx(1.18, abs=1e-3)
    np.testing.assert_allclose(terminal.ball_position, [0.20, 0.52, 0.6],
                               rtol=0, atol=1e-3)
    landed, _ = propagate(terminal.ball_position,
                          terminal.ball_velocity_after, choice.flight_time,
                          SCENARIO.ball)
    np.testing.assert_allclose(landed, SCENARIO.batting.target, rtol=0,
                               atol=1e-6)
    # The ball arriving at the bat is the thrown ball, flown to T.
    p, v = propagate(THROW[BALL_POSITION], THROW[BALL_VELOCITY],
                     terminal.time, SCENARIO.ball)
    np.testing.assert_allclose(p, terminal.ball_position, atol=1e-6)
    np.testing.assert_allclose(v, terminal.ball_velocity_before, atol=1e-5)
    np.testing.assert_allclose(reference.state_at(0.0), HOVER_START,
                               rtol=0, atol=1e-9)
    at_bat = reference.derivatives(terminal.time)
    np.testing.assert_allclose(at_bat[0], terminal.position, atol=1e-9)
    np.testing.assert_allclose(at_bat[1], terminal.racket_velocity,
                               atol=1e-9)
    assert terminal.tangential_velocity @ terminal.normal == pytest.approx(
        0.0, abs=1e-12)
    assert at_bat[1] @ terminal.normal == pytest.approx(
        terminal.normal_speed, abs=1e-9)


@pytest.mark.parametrize("overrides, expected", [
    ((), [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1]),
    (("planner.flight_time_step=0.2",), [0.5, 0.7, 0.9, 1.1]),
    (("planner.flight_time_step=0.25",), [0.5, 0.75, 1.0]),
], ids=["shipped", "step_0.2", "step_0.25"])
def test_flight_times_are_on_the_planner_step(overrides, expected):
    """The optimal planner tries batting.flight_time_range (0.5 to 1.1 s)
    in planner.flight_time_step steps, as the YAML sets them."""
    assert flight_times(load_scenario(overrides=overrides)) == pytest.approx(
        expected, abs=1e-12)


def test_optimal_choice_is_within_the_ranges(plan):
    """The optimal planner's PlanChoice: a batted flight time on the
    planner.flight_time_step grid of batting.flight_time_range, a segment-two
    duration on the planner.segment_two_step grid of
    planner.segment_two_range, a start delay on the planner.start_delay_step
    grid that leaves segment one at least planner.min_segment_one, a
    segment-two thrust (if set) within the thrust band, and a peak effort in
    [0, 1]. The reference is built from it: segment two starts at T - duration,
    segment one after the delay."""
    terminal, reference, choice = plan
    assert isinstance(choice, PlanChoice)
    lo, hi = SCENARIO.batting.flight_time_range
    assert lo - 1e-9 <= choice.flight_time <= hi + 1e-9
    assert _on_grid(choice.flight_time, lo, PLANNER.flight_time_step)
    lo, hi = SCENARIO.planner.segment_two_range
    tau = choice.segment_two_duration
    assert lo - 1e-9 <= tau <= hi + 1e-9
    assert _on_grid(tau, lo, PLANNER.segment_two_step)
    assert _on_grid(choice.start_delay, 0.0, PLANNER.start_delay_step)
    assert (terminal.time - tau - choice.start_delay
            >= PLANNER.min_segment_one - 1e-9)
    if choice.segment_two_thrust is not None:
        low, high = thrust_band(SCENARIO.controller, QUAD)
        assert low <= choice.segment_two_thrust <= high
    assert 0.0 <= choice.effort <= 1.0
    assert segment_two_start(reference) == pytest.approx(
        terminal.time - tau, abs=1e-12)
    assert reference.segments[-2].start_time == pytest.approx(
        choice.start_delay, abs=1e-12)


# Plans whose effort is checked against their reference: (scenario, plan
# time, start state, crossing). The moving start has jerk and snap too.
_MOVING = np.array([[0.05, 0.1, 0.45], [0.3, 0.4, 0.1], [0.5, 0.8, -0.2],
                    [1.0, -0.5, 0.3], [-2.0, 3.0, 1.0]])
_EFFORT_CASES = {
    "shipped": (SCENARIO, 0.0, HOVER_START, CROSSING),
    "moving_start": (SCENARIO, 0.2, _MOVING, CROSSING),
    "one_second_earlier": (SCENARIO, 0.0, HOVER_START, dataclasses.replace(
        CROSSING, time=CROSSING.time + 1.0)),
    "paper": (_replace(SCENARIO, planner=dict(reference="paper")), 0.0,
              HOVER_START, CROSSING),
    "fixed": (_replace(SCENARIO, planner=dict(kind="fixed")), 0.0,
              HOVER_START, CROSSING),
}
# The planner samples segment one at 16 points; the reference's peak
# effort between them is a little higher. Over these plans, at 0.1 ms:
# Measured: 0.021 (fixed), 0.009 (paper), 0.0034 (shipped), 0.0014
# (moving start), 0.0013 (one second earlier). (Not a bound for every
# throw: brisker plans, e.g. a target at (3.5, -3, 1) planned at 0.4 s,
# miss up to 0.12.)
EFFORT_SAMPLING_EXCESS = 0.03


@pytest.mark.parametrize("case", list(_EFFORT_CASES))
def test_choice_effort_is_the_peak_effort_of_the_reference(case):
    """choice.effort is the reference's own peak effort: at the planner's
    sample times (16 across segment one, and segment two) the effort of
    the returned reference's feed-forward, computed here from the mixer
    matrix, peaks at exactly choice.effort (1e-9), and it is at most 1.
    Sampled densely (0.1 ms from the plan's start to T + planner.extension) the
    peak is at least that and exceeds it by at most
    EFFORT_SAMPLING_EXCESS: what 16 samples of a degree-9 segment one miss
    of its peak."""
    scenario, time, start, crossing = _EFFORT_CASES[case]
    terminal, reference, choice = plan_batting(scenario, time=time,
                                               start=start,
                                               crossing=crossing)
    assert choice.effort <= 1.0
    samples = _efforts(scenario, reference,
                       _planner_samples(time, terminal, choice))
    assert samples.max() == pytest.approx(choice.effort, abs=1e-9)
    dense = _efforts(scenario, reference,
                     np.arange(time, terminal.time + PLANNER.extension, 1e-4))
    assert dense.max() >= choice.effort - 1e-9
    assert dense.max() <= choice.effort + EFFORT_SAMPLING_EXCESS


def test_optimal_is_no_worse_than_fixed(plan):
    """The optimal planner's candidates include the fixed planner's
    (batting.flight_time, segment_two_duration, no delay, the variant's own
    thrust), and it picks within planner.effort_tolerance of its least effort:
    its choice is at most planner.effort_tolerance above the fixed plan's
    effort. Here it is well below (measured: 0.31 against 0.89)."""
    fixed = plan_batting(_replace(SCENARIO, planner=dict(kind="fixed")),
                         time=0.0, start=HOVER_START, crossing=CROSSING)[2]
    assert plan[2].effort <= fixed.effort + PLANNER.effort_tolerance
    assert plan[2].effort < fixed.effort - 0.1


def test_fixed_planner_uses_the_scenario_values():
    """planner.kind "fixed" bats with batting.flight_time (the ball
    reaches the target in it: 1e-6) and planner.segment_two_duration
    when that plan is within the limits, with no start delay and the
    variant's own segment-two thrust; segment two starts at
    T - segment_two_duration (1e-9)."""
    scenario = _replace(SCENARIO, planner=dict(kind="fixed"))
    terminal, reference, choice = plan_batting(
        scenario, time=0.0, start=HOVER_START, crossing=CROSSING)
    assert choice.flight_time == SCENARIO.batting.flight_time
    assert choice.segment_two_duration == pytest.approx(
        SCENARIO.planner.segment_two_duration, abs=1e-12)
    assert choice.start_delay == 0.0
    assert choice.segment_two_thrust is None
    assert choice.effort <= 1.0
    landed, _ = propagate(terminal.ball_position,
                          terminal.ball_velocity_after,
                          SCENARIO.batting.flight_time, SCENARIO.ball)
    np.testing.assert_allclose(landed, SCENARIO.batting.target, rtol=0,
                               atol=1e-6)
    assert segment_two_start(reference) == pytest.approx(
        terminal.time - SCENARIO.planner.segment_two_duration, abs=1e-9)
    assert len(reference.segments) == 2  # no hold


def test_fixed_planner_shortens_segment_two_when_needed():
    """The fixed planner tries segment_two_duration, then shorter ones in
    planner.segment_two_step steps, and takes the first within the limits: with
    segment_two_duration 0.5 s it takes 0.35 s, because the same plan with
    segment two of 0.5, 0.45 or 0.4 s (built here with batting_reference) needs
    more than the limits at the planner's sample times (effort above 1), and
    0.35 s does not. With 1.05 s, which leaves segment one less than
    planner.min_segment_one, it still plans, with a shorter segment two."""
    scenario = _replace(SCENARIO, planner=dict(
        kind="fixed", segment_two_duration=0.5))
    terminal, _, choice = plan_batting(scenario, time=0.0,
                                       start=HOVER_START, crossing=CROSSING)
    assert choice.segment_two_duration == pytest.approx(0.35, abs=1e-9)
    assert choice.effort <= 1.0
    for tau, feasible in ((0.5, False), (0.45, False), (0.4, False),
                          (0.35, True)):
        reference = batting_reference(
            start_time=0.0, start=HOVER_START, terminal=terminal,
            mass=QUAD.mass, segment_two_duration=tau,
            variant=SCENARIO.planner.reference, extension=PLANNER.extension)
        trial = dataclasses.replace(choice, segment_two_duration=tau)
        peak = _efforts(scenario, reference,
                        _planner_samples(0.0, terminal, trial)).max()
        assert (peak <= 1.0) == feasible, (tau, peak)
    late = _replace(SCENARIO, planner=dict(kind="fixed",
                                           segment_two_duration=1.05))
    assert CROSSING.time - 1.05 < PLANNER.min_segment_one
    shortened = plan_batting(late, time=0.0, start=HOVER_START,
                             crossing=CROSSING)[2]
    assert shortened.segment_two_duration < 1.05 - 1e-9
    assert (CROSSING.time - shortened.segment_two_duration
            >= PLANNER.min_segment_one - 1e-9)


def test_start_delay_only_from_rest():
    """From rest, with time to spare (the shipped throw seen 1 s earlier:
    2.18 s to the bat), the optimal planner holds before segment one
    (start_delay > 0: a shorter, later segment one is the calmer one
    here); the reference rests at the start until then (hover
    feed-forward) and segment one starts from rest. From the same place
    moving at 1 mm/s there is no delay (a hold would break the velocity):
    segment one starts at once from that state (1e-9). The fixed planner
    never delays."""
    later = dataclasses.replace(CROSSING, time=CROSSING.time + 1.0)
    _, reference, choice = plan_batting(SCENARIO, time=0.0,
                                        start=HOVER_START, crossing=later)
    assert choice.start_delay > 0.0
    assert len(reference.segments) == 3
    assert reference.segments[1].start_time == pytest.approx(
        choice.start_delay, abs=1e-12)
    for t in np.linspace(0.0, choice.start_delay, 5):
        np.testing.assert_allclose(reference.state_at(t), HOVER_START,
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(reference.feedforward(t),
                                   HOVER_FEEDFORWARD, rtol=0, atol=1e-9)
    moving = HOVER_START.copy()
    moving[1] = [0.001, 0.0, 0.0]
    _, reference, choice = plan_batting(SCENARIO, time=0.0, start=moving,
                                        crossing=later)
    assert choice.start_delay == 0.0
    assert len(reference.segments) == 2
    np.testing.assert_allclose(reference.state_at(0.0), moving, rtol=0,
                               atol=1e-9)
    fixed = plan_batting(_replace(SCENARIO, planner=dict(kind="fixed")),
                         time=0.0, start=HOVER_START, crossing=later)[2]
    assert fixed.start_delay == 0.0


def test_crossing_from_prediction_round_trips():
    """crossing_from_prediction reads the Prediction layout back into
    the PlaneCrossing of predict_plane_crossing, its time made absolute
    (here the throw seen at 0.3 s): exactly. An invalid prediction gives
    None."""
    p, v = propagate(THROW[BALL_POSITION], THROW[BALL_VELOCITY],
                     0.3, SCENARIO.ball)
    crossing = _crossing(np.concatenate([p, v]), 0.3)
    direct = predict_plane_crossing(p, v, SCENARIO.batting.height,
                                    SCENARIO.ball)
    assert crossing.time == 0.3 + direct.time
    np.testing.assert_array_equal(crossing.position, direct.position)
    np.testing.assert_array_equal(crossing.velocity, direct.velocity)
    assert crossing_from_prediction(np.zeros(size(Prediction))) is None


def test_ball_below_the_plane_moving_down_fails():
    """A ball already under the batting plane and falling never crosses
    it downwards: its prediction is invalid, and the planner (with the
    ball estimate valid) makes no plan, and the message says so."""
    ball = np.array([0.0, 0.0, 0.3, 0.0, 0.0, -1.0])
    assert predict_plane_crossing(ball[BALL_POSITION], ball[BALL_VELOCITY],
                                  SCENARIO.batting.height,
                                  SCENARIO.ball) is None
    prediction = _prediction(ball)
    assert Prediction(prediction).valid == 0.0
    assert crossing_from_prediction(prediction) is None
    planner, context = _planner(ball_state=ball)
    _advance(planner, context, 0.0, 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert state.terminal is None and state.plan_time is None
    assert state.failure is not None
    assert re.search("does not descend", state.failure)


def test_late_plan_is_out_of_reach():
    """Planning at 1.0 s (ball state flown on to then) leaves less than
    planner.min_segment_one before t1 even for the shortest segment two: the
    message gives the time left (T - shortest segment two - 1.0 s)."""
    p, v = propagate(THROW[BALL_POSITION], THROW[BALL_VELOCITY],
                     1.0, SCENARIO.ball)
    crossing = _crossing(np.concatenate([p, v]), 1.0)
    left = crossing.time - SCENARIO.planner.segment_two_range[0] - 1.0
    assert left < PLANNER.min_segment_one
    with pytest.raises(PlanningFailure, match=re.escape(
            f"the batting point is out of reach in the time left "
            f"({left:.2f} s for segment one, need "
            f"{PLANNER.min_segment_one} s)")):
        plan_batting(SCENARIO, time=1.0, start=HOVER_START,
                     crossing=crossing)


def test_plan_from_a_later_time_keeps_absolute_times(plan):
    """Planning at 0.3 s from the ball state flown on to 0.3 s gives the
    same batting time (absolute, not relative to the plan): 1e-6 s. The
    same through predict_plane_crossing with its time shifted by 0.3 s."""
    p, v = propagate(THROW[BALL_POSITION], THROW[BALL_VELOCITY],
                     0.3, SCENARIO.ball)
    terminal, reference, _ = plan_batting(
        SCENARIO, time=0.3, start=HOVER_START,
        crossing=_crossing(np.concatenate([p, v]), 0.3))
    assert terminal.time == pytest.approx(plan[0].time, abs=1e-6)
    np.testing.assert_allclose(reference.derivatives(0.3)[0],
                               QUAD.initial_position, atol=1e-12)
    direct = predict_plane_crossing(p, v, SCENARIO.batting.height,
                                    SCENARIO.ball)
    shifted, _, _ = plan_batting(
        SCENARIO, time=0.3, start=HOVER_START,
        crossing=dataclasses.replace(direct, time=direct.time + 0.3))
    assert shifted.time == pytest.approx(plan[0].time, abs=1e-6)


def test_plan_starts_from_the_given_state(plan):
    """`start` is the full [p, v, a, jerk, snap] at `time`: a plan from a
    moving, accelerating state starts there to the snap (1e-9), so its
    feed-forward there is the flat outputs of that state (attitude, rates
    and angular accelerations: no jump; 1e-9), and it still bats the same
    ball at the same time, reaching its terminal state at T (1e-9)."""
    terminal, reference, _ = plan_batting(SCENARIO, time=0.2,
                                          start=_MOVING, crossing=CROSSING)
    assert reference.segments[0].start_time == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(reference.state_at(0.2), _MOVING, rtol=0,
                               atol=1e-9)
    thrust, attitude, rates, accelerations = flat_outputs(
        _MOVING[2], _MOVING[3], _MOVING[4], QUAD.mass)
    np.testing.assert_allclose(reference.feedforward(0.2),
                               [thrust, *attitude, *rates, *accelerations],
                               rtol=0, atol=1e-9)
    assert terminal.time == plan[0].time
    np.testing.assert_array_equal(terminal.ball_position,
                                  plan[0].ball_position)
    at_bat = reference.derivatives(terminal.time)
    np.testing.assert_allclose(at_bat[0], terminal.position, atol=1e-9)
    np.testing.assert_allclose(at_bat[1], terminal.racket_velocity,
                               atol=1e-9)


_TILT = (r"the reference needs (\d+\.\d\d) rad of tilt at t = (\d+\.\d\d) s "
         r"\(limit controller\.max_tilt = (\d+\.\d\d) rad\)")
_THRUST = (r"the reference needs \d+\.\d\d N of thrust and rotor thrusts "
           r"from (-?\d+\.\d\d) to (-?\d+\.\d\d) N at t = (\d+\.\d\d) s "
           r"\(band (\d+\.\d\d) to (\d+\.\d\d) N, controller\.thrust_margin\)")
RELEASE = SCENARIO.ball.release_time  # s of hover before the throw


def _refusal_at_release(scenario):
    """The PlanningFailure message of the shipped throw planned, as the
    planner system does, at its release (simulated time
    ball.release_time, the crossing CROSSING.time s after it)."""
    assert RELEASE > 0.0  # else the message's time would not show the shift
    with pytest.raises(PlanningFailure) as failure:
        plan_batting(scenario, time=RELEASE, start=HOVER_START,
                     crossing=dataclasses.replace(
                         CROSSING, time=CROSSING.time + RELEASE))
    return str(failure.value)


def test_too_much_tilt_fails():
    """A task needing more tilt than controller.max_tilt (0.1 rad: every
    batted flight time of the range needs a steeper racket) is refused,
    with the tilt needed, when (s from the release, within the plan:
    from 0 to the batting time) and the limit named: "the reference needs
    X rad of tilt at t = T s (limit controller.max_tilt = 0.10 rad)",
    X > 0.10."""
    message = _refusal_at_release(
        _replace(SCENARIO, controller=dict(max_tilt=0.1)))
    match = re.fullmatch(_TILT, message)
    assert match, message
    assert match[3] == "0.10"
    assert float(match[1]) > 0.1
    assert 0.0 <= float(match[2]) <= CROSSING.time


def test_too_much_thrust_fails():
    """With 2.0 N rotors (hover needs 1.67 N each; the band is 0.10 to
    1.90 N, thrust_margin 0.05 of the range kept free at each end) the
    throw is refused for thrust: "the reference needs U N of thrust and
    rotor thrusts from a to b N at t = T s (band lo to hi N,
    controller.thrust_margin)", with a rotor thrust outside the band, T
    in s from the release, within the plan (0 to the batting time)."""
    message = _refusal_at_release(
        _replace(SCENARIO, quadrotor=dict(max_rotor_thrust=2.0)))
    match = re.fullmatch(_THRUST, message)
    assert match, message
    low, high, when, band_low, band_high = (float(x) for x in match.groups())
    assert (band_low, band_high) == (0.10, 1.90)
    assert low < band_low or high > band_high
    assert 0.0 <= when <= CROSSING.time


@pytest.mark.parametrize("sections, tail", [
    (dict(batting=dict(target=[1000.0, 0.0, 0.6])), "in 0.500 to 1.100 s"),
    (dict(batting=dict(target=[1000.0, 0.0, 0.6]),
          planner=dict(kind="fixed")), "in 0.800 s"),
    (dict(batting=dict(apex_height=0.001)), "as low as 0.001 m above the "
     "batting point"),
], ids=["optimal", "fixed", "apex"])
def test_unreachable_target_fails(sections, tail):
    """A target no batted ball reaches (1 km away: every flight time of
    the range, or the fixed one, needs more than the shooting's speed
    limit; an apex lower than the target needs) is refused with "the
    target cannot be reached: ...", the shooting's reason."""
    with pytest.raises(PlanningFailure) as failure:
        plan_batting(_replace(SCENARIO, **sections), time=0.0,
                     start=HOVER_START, crossing=CROSSING)
    message = str(failure.value)
    assert message.startswith("the target cannot be reached: ")
    assert message.endswith(tail)


# --- BattingPlanner: structure -----------------------------------------------

def test_ports_and_state():
    """Inputs quadrotor_state (12), ball_estimate (15), prediction (10) and
    aim (9, read when juggling); outputs reference (8), feedforward
    (Command, 7), time_to_go (1), desired_state (8) and trajectory
    (abstract: the current Reference itself); one abstract state and
    nothing else."""
    planner, context = _planner()
    assert [planner.get_input_port(i).get_name()
            for i in range(planner.num_input_ports())] == \
        ["quadrotor_state", "ball_estimate", "prediction", "aim",
         "disturbance"]
    assert planner.GetInputPort("aim").size() == size(Aim) == 9
    assert planner.GetInputPort("disturbance").size() == size(Disturbance)
    assert planner.GetInputPort("quadrotor_state").size() == 12
    assert planner.GetInputPort("ball_estimate").size() \
        == size(BallEstimate) == 15
    assert planner.GetInputPort("prediction").size() == size(Prediction) \
        == 10
    assert [planner.get_output_port(i).get_name()
            for i in range(planner.num_output_ports())] == \
        ["reference", "feedforward", "time_to_go", "desired_state",
         "trajectory"]
    assert planner.GetOutputPort("reference").size() == 8
    assert planner.GetOutputPort("feedforward").size() == size(Command) \
        == 7
    assert planner.GetOutputPort("time_to_go").size() == 1
    assert planner.GetOutputPort("desired_state").size() == 8
    assert planner.GetOutputPort("trajectory").Eval(context) is \
        planner.planner_state(context).reference
    assert context.num_abstract_states() == 1
    assert context.num_discrete_state_groups() == 0
    assert context.num_continuous_states() == 0


@pytest.mark.parametrize("preview", [0.0, PREVIEW])
def test_before_any_tick_it_hovers(preview):
    """The default context hovers at the initial position at hover thrust,
    with no time to go, with or without a preview."""
    planner, context = _planner(preview=preview)
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.failure is None
    assert state.replans == 0 and state.replan_time is None
    out = _outputs(planner, context, 0.3)
    _assert_hover_outputs(out)


def test_first_tick_commits_the_plan(plan, attempts):
    """A short run from t = 0 (ticks at 0, 0.02, 0.04): the tick at 0 plans
    (once, from the hover reference's state) and commits the plan and its
    choice; the reference, trajectory, feed-forward and time to go then
    follow the plan, and an unchanged prediction makes no replan."""
    planner, context = _planner()
    _advance(planner, context, 0.0, 0.05)
    state = planner.planner_state(context)
    assert state.phase == BATTING
    assert state.plan_time == 0.0 and state.replan_time == 0.0
    assert state.replans == 0
    assert state.failure is None and state.return_time is None
    assert attempts == [(0.0, None)]
    assert state.terminal.time == pytest.approx(plan[0].time, abs=1e-12)
    assert state.choice == plan[2]
    t = context.get_time()
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == \
        pytest.approx(state.terminal.time - t, abs=1e-12)
    for name in ("reference", "desired_state"):
        np.testing.assert_allclose(
            planner.GetOutputPort(name).Eval(context),
            plan[1].output_vector(t), atol=1e-12)
    np.testing.assert_allclose(
        planner.GetOutputPort("feedforward").Eval(context),
        plan[1].feedforward(t + SCENARIO.controller.feedforward_lead),
        atol=1e-12)
    assert planner.GetOutputPort("trajectory").Eval(context) is \
        state.reference


def test_first_plan_starts_from_the_hover_reference_not_the_quadrotor(
        plan):
    """The first plan starts from the hover reference's state (at rest at
    the initial position), whatever the estimated quadrotor state: with
    the quadrotor 10 cm off and drifting, the committed plan is the one
    from HOVER_START (its reference at rest there at t = 0, 1e-9), so the
    reference and its feed-forward do not jump when batting begins."""
    drifting = HOVER_STATE.copy()
    drifting[QUADROTOR_POSITION] += [0.1, -0.05, 0.03]
    drifting[QUADROTOR_VELOCITY] = [0.2, 0.1, -0.1]
    planner, context = _planner(quadrotor_state=drifting)
    _advance(planner, context, 0.0, 0.01)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.plan_time == 0.0
    np.testing.assert_allclose(state.reference.state_at(0.0), HOVER_START,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.reference.feedforward(0.0),
                               HOVER_FEEDFORWARD, rtol=0, atol=1e-9)
    assert state.choice == plan[2]


def test_feedforward_is_the_flat_feedforward_a_motor_lag_ahead():
    """With the default feedforward "flatness" the lead is the mean of
    the motors' time constants (0.01875 s): the feedforward output is the
    reference's full feed-forward at t + lead, thrust, attitude,
    Euler-angle rates and accelerations (exactly); mid segment one the
    rates and accelerations are not zero, and the lead matters (the
    feed-forward moves by more than 1e-3 over it)."""
    assert SCENARIO.controller.feedforward == "flatness"
    lead = SCENARIO.controller.feedforward_lead
    assert lead == 0.5 * (QUAD.motor_time_constant_up
                          + QUAD.motor_time_constant_down)
    assert lead == pytest.approx(0.01875)
    planner, context = _planner()
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    got = planner.GetOutputPort("feedforward").Eval(context)
    np.testing.assert_array_equal(got, reference.feedforward(t + lead))
    assert np.abs(got[COMMAND_DERIVATIVES]).max() > 0.1
    assert np.abs(got - reference.feedforward(t)).max() > 1e-3


def test_feedforward_is_taken_lead_ahead():
    """With feedforward "lead" the lead is 1/attitude_kp
    (0.05 s), and the feed-forward thrust and attitude are the
    reference's at t + feedforward_lead; the lead matters here (they move
    by more than 1e-3 over it)."""
    scenario = _replace(SCENARIO, controller=dict(feedforward="lead"))
    lead = scenario.controller.feedforward_lead
    assert lead == pytest.approx(1.0 / scenario.controller.attitude_kp)
    assert lead == pytest.approx(0.05)
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    got = planner.GetOutputPort("feedforward").Eval(context)
    np.testing.assert_allclose(
        got[COMMAND_INPUTS], reference.feedforward(t + lead)[COMMAND_INPUTS],
        rtol=0, atol=1e-12)
    assert np.abs(got[COMMAND_INPUTS]
                  - reference.feedforward(t)[COMMAND_INPUTS]).max() > 1e-3


def test_feedforward_without_lead():
    """With the paper preset (feedforward "lead", no lead) the
    feed-forward thrust and attitude are the current values of the
    reference."""
    scenario = _replace(SCENARIO, controller=dict(preset="paper"))
    assert scenario.controller.feedforward == "lead"
    assert scenario.controller.feedforward_lead == 0.0
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, 0.3)
    t = context.get_time()
    reference = planner.planner_state(context).reference
    np.testing.assert_allclose(
        planner.GetOutputPort("feedforward").Eval(context)[COMMAND_INPUTS],
        reference.feedforward(t)[COMMAND_INPUTS], rtol=0, atol=1e-12)


def test_infeasible_task_keeps_hovering(attempts):
    """An infeasible task (max_tilt 0.1 rad): after several ticks the
    planner still hovers at the initial position and records the reason;
    it tried once at the first tick, and tries again only planner.replan_period
    later (ticks at 0.02 s in between make no attempt)."""
    scenario = _replace(SCENARIO, controller=dict(max_tilt=0.1))
    planner, context = _planner(scenario)
    _advance(planner, context, 0.0, PLANNER.replan_period - 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert state.failure is not None and "tilt" in state.failure
    assert state.terminal is None and state.plan_time is None
    assert state.replan_time == 0.0
    assert [time for time, _ in attempts] == [0.0]
    assert "tilt" in attempts[0][1]
    out = _outputs(planner, context, context.get_time())
    _assert_hover_outputs(out)
    _advance(planner, context, PLANNER.replan_period - 0.01,
             2 * PLANNER.replan_period - 0.01)
    state = planner.planner_state(context)
    assert state.phase == HOVER and "tilt" in state.failure
    assert [time for time, _ in attempts] == pytest.approx(
        [0.0, PLANNER.replan_period], abs=1e-9)
    assert state.replan_time == pytest.approx(PLANNER.replan_period, abs=1e-9)


# --- BattingPlanner: sensing inputs and the preview --------------------------

def test_no_plan_while_the_ball_estimate_is_invalid(attempts):
    """While ball_estimate is invalid (no confirmed ball), a valid
    prediction is not planned from: the planner keeps hovering, with no
    failure and no attempt. The first tick with a valid estimate plans."""
    planner, context = _planner(estimate=_estimate(THROW, valid=False))
    _advance(planner, context, 0.0, 0.305)
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.failure is None
    assert state.terminal is None and state.plan_time is None
    assert state.replan_time is None
    assert attempts == []
    out = _outputs(planner, context, 0.305)
    _assert_hover_outputs(out)
    planner.ball_estimate_port.FixValue(context, _estimate(THROW))
    _advance(planner, context, 0.305, 0.325)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.failure is None
    assert state.plan_time == pytest.approx(0.32, abs=1e-9)
    assert [time for time, _ in attempts] == pytest.approx([0.32], abs=1e-9)
    assert state.terminal.time == crossing_from_prediction(PREDICTION).time


def test_invalid_prediction_fails_and_retries_after_the_period(attempts):
    """A valid estimate with an invalid prediction (the ball does not come down
    through the plane) records the "does not descend" failure at the first
    tick; it is retried planner.replan_period later (still failing) and not in
    between, and after a prediction turns valid the plan waits for the next
    retry, planner.replan_period after the last one."""
    planner, context = _planner(prediction=np.zeros(size(Prediction)))
    _advance(planner, context, 0.0, 0.09)  # ticks 0 ... 0.08
    state = planner.planner_state(context)
    assert state.phase == HOVER and state.terminal is None
    assert re.search("does not descend", state.failure)
    assert state.replan_time == 0.0
    _advance(planner, context, 0.09, 0.11)  # the tick at 0.1 retries
    state = planner.planner_state(context)
    assert state.phase == HOVER
    assert re.search("does not descend", state.failure)
    assert state.replan_time == pytest.approx(PLANNER.replan_period, abs=1e-9)
    planner.prediction_port.FixValue(context, PREDICTION)
    _advance(planner, context, 0.11, 0.19)  # ticks 0.12 ... 0.18: waiting
    assert planner.planner_state(context) is state
    _advance(planner, context, 0.19, 0.21)  # the tick at 0.2 plans
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.failure is None
    assert state.plan_time == pytest.approx(2 * PLANNER.replan_period,
                                            abs=1e-9)
    assert state.replan_time == state.plan_time
    assert state.terminal.time == crossing_from_prediction(PREDICTION).time
    # Only that last attempt got as far as plan_batting.
    assert [time for time, _ in attempts] == pytest.approx(
        [2 * PLANNER.replan_period], abs=1e-9)
    assert attempts[0][1] is None


def test_preview_shifts_reference_feedforward_and_time_to_go():
    """With preview p the planner commits the same plan as without
    (planned at t from the hover reference's state), but reference,
    feedforward
    and time_to_go are those of the planner without preview p s later:
    the reference at t + p, the feed-forward at t + p + lead, time to go
    T - t - p; desired_state stays the reference at t. Same arithmetic,
    so exact (time to go: 1e-12), and the shift is not negligible."""
    lead = SCENARIO.controller.feedforward_lead
    shifted, shifted_context = _planner(preview=PREVIEW)
    plain, plain_context = _planner()
    _advance(shifted, shifted_context, 0.0, 0.05)
    _advance(plain, plain_context, 0.0, 0.05)
    state = shifted.planner_state(shifted_context)
    assert state.phase == BATTING and state.plan_time == 0.0
    assert state.replans == 0
    terminal, reference = state.terminal, state.reference
    plain_state = plain.planner_state(plain_context)
    assert terminal.time == plain_state.terminal.time
    for t in (0.05, 0.3, 0.6, segment_two_start(reference),
              terminal.time - 0.01):
        got = _outputs(shifted, shifted_context, t)
        now = _outputs(plain, plain_context, t)
        later = _outputs(plain, plain_context, t + PREVIEW)
        np.testing.assert_array_equal(got["reference"], later["reference"])
        np.testing.assert_array_equal(got["reference"],
                                      reference.output_vector(t + PREVIEW))
        np.testing.assert_array_equal(got["feedforward"],
                                      later["feedforward"])
        np.testing.assert_array_equal(
            got["feedforward"], reference.feedforward(t + PREVIEW + lead))
        assert got["time_to_go"][0] == pytest.approx(
            now["time_to_go"][0] - PREVIEW, abs=1e-12)
        assert got["time_to_go"][0] == pytest.approx(
            later["time_to_go"][0], abs=1e-12)
        assert got["time_to_go"][0] == pytest.approx(
            terminal.time - t - PREVIEW, abs=1e-12)
        np.testing.assert_array_equal(got["desired_state"],
                                      now["desired_state"])
        np.testing.assert_array_equal(got["desired_state"],
                                      reference.output_vector(t))
        np.testing.assert_array_equal(now["desired_state"], now["reference"])
    mid = _outputs(shifted, shifted_context, 0.5)
    assert np.abs(mid["reference"] - mid["desired_state"]).max() > 1e-3


# --- BattingPlanner: replanning ----------------------------------------------

MOVE_TIME = 0.105  # s, the prediction changes then (just after a check)
# s, the next check: planner.replan_period after the last one
REPLAN_TICK = 0.2


def _replan_after_move(prediction, preview=PREVIEW, scenario=SCENARIO):
    """A planner that planned at 0 from PREDICTION (and looked at it again,
    unchanged, at planner.replan_period) and sees `prediction` from MOVE_TIME
    on; returns it after the tick at REPLAN_TICK, the next check, with its
    state from before the move. The ticks between MOVE_TIME and REPLAN_TICK do
    not look at the prediction: the state stays the same object."""
    planner, context = _planner(scenario, preview=preview)
    _advance(planner, context, 0.0, MOVE_TIME)
    before = planner.planner_state(context)
    assert before.phase == BATTING and before.plan_time == 0.0
    assert before.replan_time == 0.0 and before.replans == 0
    assert before.check_time == pytest.approx(
        REPLAN_TICK - PLANNER.replan_period, abs=1e-9)
    assert MOVE_TIME > before.check_time
    planner.prediction_port.FixValue(context, prediction)
    _advance(planner, context, MOVE_TIME, REPLAN_TICK - 0.005)
    assert planner.planner_state(context) is before
    _advance(planner, context, REPLAN_TICK - 0.005, REPLAN_TICK + 0.005)
    return planner, context, before


def _assert_checked_only(state, before, t):
    """`state` is `before` after a look at the prediction at the tick at
    `t` s that made no new plan: every field but check_time and compute
    is the very same object as before's (plan, terminal state, replans,
    replan_time, failure, ...), check_time advanced to t, and compute
    has before's wall times and, if the look tried a plan, its own."""
    assert state is not before
    for field in dataclasses.fields(PlannerState):
        if field.name not in ("check_time", "compute"):
            assert getattr(state, field.name) is getattr(before, field.name), \
                field.name
    assert state.compute[:len(before.compute)] == before.compute
    assert len(state.compute) - len(before.compute) in (0, 1)
    assert state == dataclasses.replace(before, check_time=state.check_time,
                                        compute=state.compute)
    assert state.check_time == pytest.approx(t, abs=1e-9)
    assert before.check_time is None or state.check_time > before.check_time


# Components each below planner.replan_distance, the distance above it.
DIAGONAL = 1.2 * PLANNER.replan_distance * np.array([0.6, 0.8, 0.0])


@pytest.mark.parametrize("offset, delay", [
    (DIAGONAL, 0.0),
    (np.zeros(3), 1.5 * PLANNER.replan_time),
    (np.array([0.0, 0.0, 0.05]), -0.01),
], ids=["point_moved", "time_moved", "both_moved"])
def test_moved_prediction_replans_continuously(offset, delay, attempts):
    """A batting point moved by more than planner.replan_distance (in distance;
    each component less) or a batting time moved by more than
    planner.replan_time between two looks at the prediction makes a new plan at
    the next look (planner.replan_period after the last one, not the next
    tick), for the moved crossing, starting at t + preview from the old
    reference's state there (position to snap, 1e-9: the reference stays
    smooth, and so does its feed-forward, attitude, rates and angular
    accelerations), and reaching the new terminal state. The outputs follow the
    new plan."""
    assert np.all(np.abs(DIAGONAL) < PLANNER.replan_distance)
    assert np.linalg.norm(DIAGONAL) > PLANNER.replan_distance
    moved = _moved(PREDICTION, offset, delay)
    planner, context, before = _replan_after_move(moved)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.failure is None
    assert state.replans == 1
    assert state.plan_time == 0.0
    assert state.replan_time == pytest.approx(REPLAN_TICK, abs=1e-9)
    assert state.check_time == state.replan_time
    start = REPLAN_TICK + PREVIEW
    assert [time for time, _ in attempts] == pytest.approx([0.0, start],
                                                           abs=1e-9)
    assert attempts[1][1] is None
    terminal, new, old = state.terminal, state.reference, before.reference
    crossing = crossing_from_prediction(moved)
    assert terminal.time == crossing.time
    np.testing.assert_array_equal(terminal.ball_position, crossing.position)
    np.testing.assert_array_equal(terminal.ball_velocity_before,
                                  crossing.velocity)
    assert new.segments[0].start_time == pytest.approx(start, abs=1e-12)
    np.testing.assert_allclose(new.state_at(start), old.state_at(start),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(new.feedforward(start),
                               old.feedforward(start), rtol=0, atol=1e-9)
    at_bat = new.derivatives(terminal.time)
    np.testing.assert_allclose(at_bat[0], terminal.position, rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(at_bat[1], terminal.racket_velocity, rtol=0,
                               atol=1e-9)
    # It is the plan made from there, and it differs from the old one.
    expected_terminal, expected, choice = plan_batting(
        SCENARIO, time=start, crossing=crossing, start=old.state_at(start))
    assert expected_terminal.time == terminal.time
    assert state.choice == choice
    for t in (start, 0.5, terminal.time):
        np.testing.assert_allclose(new.output_vector(t),
                                   expected.output_vector(t), rtol=0,
                                   atol=1e-12)
    assert np.abs(new.output_vector(0.6)
                  - old.output_vector(0.6)).max() > 1e-4
    t = context.get_time()
    out = _outputs(planner, context, t)
    np.testing.assert_array_equal(out["reference"],
                                  new.output_vector(t + PREVIEW))
    assert out["time_to_go"][0] == pytest.approx(
        terminal.time - t - PREVIEW, abs=1e-12)


@pytest.mark.parametrize("forced", [False, True])
def test_a_replan_harder_than_the_gate_is_dropped(forced, attempts):
    """A moved prediction whose replan would be above planner.replan_effort
    and the current plan's effort is tried and dropped: the plan flown
    stays (only check_time moves on), unless the batting point moved more
    than planner.forced_replan_distance, which replans whatever the
    effort. (The shipped throw's replan is above an effort of 0.01.)"""
    moved = _moved(PREDICTION, DIAGONAL)
    distance = float(np.linalg.norm(DIAGONAL))
    scenario = _replace(SCENARIO, planner=dict(
        replan_effort=0.01,
        forced_replan_distance=0.5 * distance if forced else 2 * distance))
    planner, context, before = _replan_after_move(moved, scenario=scenario)
    state = planner.planner_state(context)
    assert before.choice.effort > 0.01
    assert len(attempts) == 2 and attempts[1][1] is None
    if forced:
        assert state.replans == 1
        assert state.terminal.time == crossing_from_prediction(moved).time
    else:
        _assert_checked_only(state, before, REPLAN_TICK)
        assert state.replans == 0


def test_a_replan_no_harder_than_the_plan_is_taken(attempts):
    """A replan within the current plan's effort passes the gate however
    low planner.replan_effort is: the gate only refuses plans that ask
    for more than the one flown."""
    moved = _moved(PREDICTION, DIAGONAL)
    planner, context, before = _replan_after_move(
        moved, scenario=_replace(SCENARIO, planner=dict(
            replan_effort=0.01, forced_replan_distance=1.0)))
    state = planner.planner_state(context)
    if state.replans == 1:
        assert state.choice.effort <= before.choice.effort
    else:
        assert attempts[1][1] is None
        replanned = plan_batting(
            SCENARIO, time=REPLAN_TICK + PREVIEW,
            crossing=crossing_from_prediction(moved),
            start=before.reference.state_at(REPLAN_TICK + PREVIEW))
        assert replanned[2].effort > before.choice.effort


@pytest.mark.parametrize("offset, delay", [
    (0.8 * PLANNER.replan_distance * np.array([0.6, 0.8, 0.0]), 0.0),
    (np.zeros(3), 0.8 * PLANNER.replan_time),
    (0.8 * PLANNER.replan_distance * np.array([0.0, 0.0, -1.0]),
     -0.8 * PLANNER.replan_time),
], ids=["point", "time", "both"])
def test_small_prediction_changes_do_not_replan(offset, delay, attempts):
    """A prediction within planner.replan_distance and planner.replan_time of
    the plan's crossing keeps the plan (no attempt at all), however often it is
    looked at: each look (every planner.replan_period) only moves check_time
    on, and the ticks in between leave the state as it is."""
    planner, context, before = _replan_after_move(
        _moved(PREDICTION, offset, delay))
    state = planner.planner_state(context)
    _assert_checked_only(state, before, REPLAN_TICK)
    for check in (REPLAN_TICK + PLANNER.replan_period,
                  REPLAN_TICK + 2 * PLANNER.replan_period):
        t = context.get_time()
        _advance(planner, context, t, check - 0.005)
        assert planner.planner_state(context) is state
        _advance(planner, context, check - 0.005, check + 0.005)
        checked = planner.planner_state(context)
        _assert_checked_only(checked, state, check)
        state = checked
    _assert_checked_only(state, before, 0.4)
    assert state.replans == 0 and state.replan_time == 0.0
    assert attempts == [(0.0, None)]


def _cutoff_context(prediction, preview):
    """A planner batting with the plan made at 0 from PREDICTION (the
    replan clock at 0, long due), that sees `prediction`; its replans
    are not gated by their effort (planner.replan_effort 1)."""
    planner, context = _planner(
        _replace(SCENARIO, planner=dict(replan_effort=1.0)),
        prediction=prediction, preview=preview)
    terminal, reference, choice = plan_batting(
        SCENARIO, time=0.0, start=HOVER_START, crossing=CROSSING)
    state = PlannerState(BATTING, reference, terminal=terminal,
                         plan_time=0.0, replan_time=0.0, choice=choice)
    context.SetAbstractState(0, state)
    return planner, context, state


@pytest.mark.parametrize("preview", [0.0, PREVIEW])
def test_no_replan_after_the_cutoff(preview, attempts):
    """A new plan would start at t + preview; once that is later than
    t1 - planner.replan_cutoff (planner.replan_cutoff s before segment two) the
    planner no longer replans, however far the prediction moved and
    however long it has been since the last plan: no attempt from the
    first such tick to T. The last tick before the cutoff still replans."""
    moved = _moved(PREDICTION, 4 * DIAGONAL)
    planner, context, state = _cutoff_context(moved, preview)
    t1 = segment_two_start(state.reference)
    assert t1 == pytest.approx(
        state.terminal.time - state.choice.segment_two_duration, abs=1e-12)
    cutoff = t1 - PLANNER.replan_cutoff
    last = np.floor((cutoff - preview) / PERIOD) * PERIOD  # last tick before
    assert last + preview <= cutoff < last + PERIOD + preview
    _advance(planner, context, last - 0.5 * PERIOD, last + 0.5 * PERIOD)
    assert attempts == [(pytest.approx(last + preview, abs=1e-9), None)]
    replanned = planner.planner_state(context)
    assert replanned.replans == 1
    assert replanned.replan_time == pytest.approx(last, abs=1e-9)

    attempts.clear()
    planner, context, state = _cutoff_context(moved, preview)
    _advance(planner, context, last + 0.5 * PERIOD,
             state.terminal.time - 0.005)
    assert attempts == []
    after = planner.planner_state(context)
    assert after is state and after.replans == 0


@pytest.mark.parametrize("overrides", [(), ("planner.replan_period=0.06",)],
                         ids=["shipped", "replan_period_0.06"])
def test_replans_at_most_every_period(overrides, attempts):
    """A prediction that drifts at every tick (by 4 mm, over
    planner.replan_distance within two ticks) is replanned for exactly every
    planner.replan_period (the shipped 0.1 s, or 0.06 s set in the YAML), at
    the ticks planner.replan_period after the last look at it (here the last
    plan), never in between; each new plan continues the last one to the snap
    (1e-9)."""
    scenario = load_scenario(overrides=overrides)
    period = scenario.planner.replan_period
    assert period == (0.06 if overrides else 0.1)
    ticks_per_period = int(round(period / PERIOD))
    planner, context = _planner(scenario, preview=PREVIEW)
    _advance(planner, context, 0.0, 0.5 * PERIOD)
    step = np.array([0.004, 0.0, 0.0])
    history = [planner.planner_state(context)]
    for k in range(1, 4 * ticks_per_period + 1):
        planner.prediction_port.FixValue(context,
                                         _moved(PREDICTION, k * step))
        _advance(planner, context, (k - 0.5) * PERIOD, (k + 0.5) * PERIOD)
        state = planner.planner_state(context)
        if state is not history[-1]:
            history.append(state)
    assert 4 * period + PREVIEW < (
        segment_two_start(history[0].reference) - PLANNER.replan_cutoff)
    times = [s.replan_time for s in history]
    assert times == pytest.approx([j * period for j in range(5)], abs=1e-9)
    assert [s.check_time for s in history] == times
    assert [s.replans for s in history] == [0, 1, 2, 3, 4]
    assert [time for time, _ in attempts] == pytest.approx(
        [0.0] + [j * period + PREVIEW for j in range(1, 5)],
        abs=1e-9)
    for previous, state in zip(history, history[1:]):
        start = state.replan_time + PREVIEW
        np.testing.assert_allclose(state.reference.state_at(start),
                                   previous.reference.state_at(start),
                                   rtol=0, atol=1e-9)
        ticks = int(round(state.replan_time / PERIOD))
        np.testing.assert_allclose(state.terminal.ball_position,
                                   PREDICTION[PREDICTION_POSITION]
                                   + ticks * step, rtol=0, atol=1e-12)


class _CountingPrediction(LeafSystem):
    """A `prediction` source, `prediction(t)` at time t, that records the
    time of every evaluation of its output (with caching disabled, every
    Eval of the port it feeds)."""

    def __init__(self, prediction):
        super().__init__()
        self._prediction = prediction
        self.times = []
        self.DeclareVectorOutputPort("prediction", size(Prediction),
                                     self._calc,
                                     prerequisites_of_calc={
                                         self.time_ticket()})

    def _calc(self, context, output):
        self.times.append(context.get_time())
        output.SetFromVector(self._prediction(context.get_time()))


def test_prediction_is_evaluated_at_most_once_per_period():
    """While batting, the prediction port (in the batting diagram, the
    tracker's propagation to the batting plane) is evaluated at most once per
    planner.replan_period: at the first plan (0), then at each look, every
    planner.replan_period from the last one, until the cutoff, and never after
    (through the return), whether or not the look replans. Here the prediction
    drifts at every tick, by 3 mm per planner.replan_period, so every other
    look replans (6 mm > planner.replan_distance) and the others do not; each
    look sets check_time to its tick. Counted at the source of the port, with
    the diagram's caching disabled. The fixed planner keeps segment two's
    length across these replans, so the cutoff stays put (the optimal one may
    choose another, moving the cutoff with it), and its replans are not
    gated by their effort (planner.replan_effort 1)."""
    scenario = _replace(SCENARIO,
                        planner=dict(kind="fixed", replan_effort=1.0))
    ticks_per_period = int(round(PLANNER.replan_period / PERIOD))
    step = np.array([0.6e-3, 0.0, 0.0])  # m per tick
    assert ticks_per_period * np.linalg.norm(step) < PLANNER.replan_distance
    assert (2 * ticks_per_period * np.linalg.norm(step)
            > PLANNER.replan_distance)
    source = _CountingPrediction(
        lambda t: _moved(PREDICTION, round(t / PERIOD) * step))
    builder = DiagramBuilder()
    planner = builder.AddSystem(BattingPlanner(scenario, preview=PREVIEW))
    builder.AddSystem(source)
    builder.Connect(source.get_output_port(), planner.prediction_port)
    for port, value in ((planner.quadrotor_state_port, HOVER_STATE),
                        (planner.ball_estimate_port, _estimate(THROW))):
        builder.Connect(builder.AddSystem(ConstantVectorSource(value))
                        .get_output_port(), port)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    root.DisableCaching()
    context = planner.GetMyContextFromRoot(root)
    simulator.Initialize()
    end = _ticks_after(crossing_from_prediction(PREDICTION).time) + PERIOD
    states = []  # the planner state after each tick
    for k in range(int(round(end / PERIOD)) + 1):
        simulator.AdvanceTo((k + 0.5) * PERIOD)
        states.append(planner.planner_state(context))
    ticks = [k * PERIOD for k in range(len(states))]
    assert states[-1].phase == RETURNING  # it ran through the return
    batting = [s for s in states if s.phase == BATTING]
    t1 = {segment_two_start(s.reference) for s in batting}
    assert len(t1) == 1  # the replans kept segment two's start
    cutoff = t1.pop() - PLANNER.replan_cutoff
    looks = [j * PLANNER.replan_period
             for j in range(int(cutoff / PLANNER.replan_period) + 2)
             if j * PLANNER.replan_period + PREVIEW <= cutoff]
    assert len(looks) >= 4
    assert source.times == pytest.approx(looks, abs=1e-9)
    assert np.diff(source.times).min() >= PLANNER.replan_period - 1e-9
    # Far fewer evaluations than batting ticks (one a tick before).
    assert len(batting) > (ticks_per_period - 1) * len(source.times)
    # Each evaluation was a look recorded at its tick, and only those
    # ticks changed the state before the return.
    changed = [t for t, s, previous in zip(ticks[1:], states[1:], states)
               if s is not previous and s.phase == BATTING]
    assert changed == pytest.approx(looks[1:], abs=1e-9)
    assert sorted({s.check_time for s in batting}) == pytest.approx(
        looks, abs=1e-9)
    # Every other look replanned; the others only moved check_time on.
    assert sorted({s.replan_time for s in batting}) == pytest.approx(
        looks[::2], abs=1e-9)
    assert states[-1].replans == len(looks[::2]) - 1 >= 1
    assert states[-1].check_time == pytest.approx(looks[-1], abs=1e-9)


@pytest.mark.parametrize("prediction, message", [
    # The ball would cross the plane half planner.min_segment_one after the new
    # plan's start: out of reach whatever the segments.
    (_moved(PREDICTION, delay=REPLAN_TICK + PREVIEW
            + 0.5 * PLANNER.min_segment_one - Prediction(PREDICTION).time),
     "out of reach"),
    # A 10 m dash: beyond the thrust band or the tilt limit.
    (_moved(PREDICTION, [10.0, 0.0, 0.0]), "the reference needs"),
    (np.zeros(size(Prediction)), None),
], ids=["out_of_reach", "too_far", "invalid_prediction"])
def test_failing_replan_keeps_the_old_plan(prediction, message, attempts):
    """A moved prediction whose new plan fails (out of reach, beyond the
    limits), or a prediction gone invalid, leaves the planner state as it
    was but for the time of the look (check_time): the old plan, no replan
    counted, replan_time unchanged, no failure recorded; the outputs follow
    the old plan. A feasible move afterwards is replanned at the next look,
    planner.replan_period later (not at the next tick)."""
    planner, context, before = _replan_after_move(prediction)
    if message is None:
        assert attempts == [(0.0, None)]
    else:
        assert [time for time, _ in attempts] == pytest.approx(
            [0.0, REPLAN_TICK + PREVIEW], abs=1e-9)
        assert message in attempts[1][1]
    state = planner.planner_state(context)
    _assert_checked_only(state, before, REPLAN_TICK)
    assert state.replans == 0 and state.failure is None
    assert state.replan_time == 0.0
    t = context.get_time()
    out = _outputs(planner, context, t)
    np.testing.assert_array_equal(out["reference"],
                                  before.reference.output_vector(t + PREVIEW))
    assert out["time_to_go"][0] == pytest.approx(
        before.terminal.time - t - PREVIEW, abs=1e-12)
    checked = state
    planner.prediction_port.FixValue(context, _moved(PREDICTION, DIAGONAL))
    check = REPLAN_TICK + PLANNER.replan_period
    _advance(planner, context, t, check - 0.005)
    assert planner.planner_state(context) is checked
    _advance(planner, context, check - 0.005, check + 0.005)
    state = planner.planner_state(context)
    assert state.replans == 1 and state.failure is None
    assert state.replan_time == pytest.approx(check, abs=1e-9)
    assert state.check_time == state.replan_time
    np.testing.assert_allclose(state.terminal.ball_position,
                               PREDICTION[PREDICTION_POSITION] + DIAGONAL,
                               rtol=0, atol=1e-12)
    assert [time for time, _ in attempts][-1] == pytest.approx(
        check + PREVIEW, abs=1e-9)
    assert attempts[-1][1] is None
    assert len(attempts) == (2 if message is None else 3)


# --- BattingPlanner: the return ----------------------------------------------

def _batting_context(plan, quadrotor_state, ball_state, scenario=SCENARIO,
                     estimate=None):
    """A planner whose context is already batting with `plan` (made at 0),
    its prediction still the one planned from."""
    terminal, reference, choice = plan
    planner, context = _planner(scenario, quadrotor_state, ball_state,
                                estimate=estimate, prediction=PREDICTION)
    context.SetAbstractState(0, PlannerState(
        BATTING, reference, terminal=terminal, plan_time=0.0,
        replan_time=0.0, choice=choice))
    return planner, context


def _at_bat(plan):
    """Quadrotor at the terminal state; ball just batted, rising beside
    it."""
    terminal = plan[0]
    q = np.concatenate([terminal.position, [terminal.phi, terminal.theta, 0],
                        terminal.racket_velocity, np.zeros(3)])
    ball = np.concatenate([terminal.ball_position + [0, 0, 0.02],
                           terminal.ball_velocity_after])
    assert np.linalg.norm(ball[BALL_POSITION] - q[QUADROTOR_POSITION]) \
        < PLANNER.bat_range
    assert BallState(ball).vz > 0
    return q, ball


def test_rising_ball_near_the_bat_starts_the_return(plan):
    """After t1 = T - tau a rising ball within planner.bat_range is the bat:
    the next tick (1.10 s) switches to the return, which starts from the
    batting reference's state then (position to snap, 1e-9; not the
    quadrotor's, which is elsewhere here) and ends at rest at home
    return_duration later."""
    q, ball = _at_bat(plan)
    planner, context = _batting_context(plan, q, ball)
    assert segment_two_start(plan[1]) < 1.10 < plan[0].time
    _advance(planner, context, 1.095, 1.105)
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(1.10, abs=1e-9)
    ref = state.reference
    np.testing.assert_allclose(ref.state_at(state.return_time),
                               plan[1].state_at(state.return_time), rtol=0,
                               atol=1e-9)
    assert np.linalg.norm(ref.state_at(state.return_time)[0]
                          - q[QUADROTOR_POSITION]) > 1e-3
    end = state.return_time + SCENARIO.planner.return_duration
    np.testing.assert_allclose(ref.derivatives(end)[0], QUAD.home_position,
                               atol=1e-9)
    np.testing.assert_allclose(ref.derivatives(end + 0.5)[1:], 0.0,
                               atol=1e-12)
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == -1.0
    np.testing.assert_allclose(
        planner.GetOutputPort("reference").Eval(context),
        ref.output_vector(context.get_time()), atol=1e-12)


@pytest.mark.parametrize("rate, expected", [(50.0, 1.10), (25.0, 1.12)])
def test_ticks_come_at_the_link_rate(plan, rate, expected):
    """The update is periodic at the link rate, phase 0: from 1.081 s the
    return starts on the next multiple of the link period."""
    q, ball = _at_bat(plan)
    scenario = _replace(SCENARIO, link=dict(rate=rate))
    planner, context = _batting_context(plan, q, ball, scenario)
    _advance(planner, context, 1.081, expected - 0.002)
    assert planner.planner_state(context).phase == BATTING
    _advance(planner, context, expected - 0.002, expected + 0.002)
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(expected, abs=1e-9)


def test_rising_ball_far_away_or_early_is_no_bat(plan):
    """A rising ball farther than planner.bat_range, a rising ball near the
    quadrotor before t1 = T - tau, or a rising ball near it whose estimate
    is not valid, does not start the return."""
    q, ball = _at_bat(plan)
    far = ball.copy()
    far[BALL_POSITION] = (q[QUADROTOR_POSITION]
                          + [0.0, 0.0, 2 * PLANNER.bat_range])
    planner, context = _batting_context(plan, q, far)
    _advance(planner, context, 1.095, 1.145)
    assert planner.planner_state(context).phase == BATTING

    planner, context = _batting_context(
        plan, q, ball, estimate=_estimate(ball, valid=False))
    _advance(planner, context, 1.095, 1.145)
    assert planner.planner_state(context).phase == BATTING

    assert 1.145 < plan[0].time  # all before the batting time
    early = segment_two_start(plan[1]) - 0.1
    planner, context = _batting_context(plan, q, ball)
    _advance(planner, context, early - 0.05, early)
    assert planner.planner_state(context).phase == BATTING


def _ticks_after(time):
    """The first planner tick strictly after `time` s (kept well clear of
    it, so the tick is unambiguous)."""
    tick = (np.floor(time / PERIOD) + 1) * PERIOD
    assert tick - PERIOD < time - 1e-9 and tick > time + 1e-9
    return tick


def _assert_returning_from(planner, context, tick, plan):
    """The planner switched to the return at `tick`, from the state of the
    plan's batting reference then (position to snap, 1e-9), to home."""
    state = planner.planner_state(context)
    assert state.phase == RETURNING
    assert state.return_time == pytest.approx(tick, abs=1e-9)
    ref = state.reference
    np.testing.assert_allclose(ref.state_at(state.return_time),
                               plan[1].state_at(state.return_time), rtol=0,
                               atol=1e-9)
    end = state.return_time + SCENARIO.planner.return_duration
    np.testing.assert_allclose(ref.derivatives(end)[0], QUAD.home_position,
                               atol=1e-9)
    assert planner.GetOutputPort("time_to_go").Eval(context)[0] == -1.0


def _coming(q, offset):
    """A ball `offset` (m) from the quadrotor, falling at 2 m/s."""
    return np.concatenate([q[QUADROTOR_POSITION] + offset, [0.0, 0.0, -2.0]])


# Balls past T that do not hold the return back, and what they show.
_NOT_COMING = {
    # Missed: falling, already below the quadrotor (and far from it).
    "below": lambda q: (np.array([2.0, 2.0, 0.3, 0.0, 0.0, -3.0]), True),
    # Falling just below the quadrotor, within planner.bat_range.
    "just_below": lambda q: (_coming(q, [0.0, 0.0, -0.05]), True),
    # Lost: the estimate is invalid (its state, still coming, is ignored).
    "invalid": lambda q: (_coming(q, [0.5, 0.0, 0.4]), False),
    # Rising beyond planner.bat_range above it (not the bat, not coming
    # either).
    "rising_far": lambda q: (np.concatenate([q[QUADROTOR_POSITION]
                                             + [0.0, 0.0, 0.6],
                                             [0.0, 0.0, 1.0]]), True),
}


@pytest.mark.parametrize("ball", list(_NOT_COMING))
def test_past_the_batting_time_the_return_starts_unless_the_ball_is_coming(
        plan, ball):
    """No bat seen, and past T the ball is not (validly) seen coming down above
    the quadrotor: below it, lost, or rising far away. The planner keeps
    batting through the last tick before T and starts the return at the first
    tick after T (not after T + planner.extension), from the batting
    reference's state."""
    terminal = plan[0]
    q, _ = _at_bat(plan)
    state, valid = _NOT_COMING[ball](q)
    ball, z = BallState(state), QuadrotorState(q).z
    assert valid or ball.vz < 0 and ball.z > z
    assert not valid or not (ball.vz < 0 and ball.z > z)
    planner, context = _batting_context(
        plan, q, state, estimate=_estimate(state, valid=valid))
    tick = _ticks_after(terminal.time)
    _advance(planner, context, tick - 3.5 * PERIOD, tick - 0.5 * PERIOD)
    assert planner.planner_state(context).phase == BATTING
    _advance(planner, context, tick - 0.5 * PERIOD, tick + 0.5 * PERIOD)
    _assert_returning_from(planner, context, tick, plan)


@pytest.mark.parametrize("offset", [[0.5, 0.0, 0.4], [0.0, 0.0, 0.1]],
                         ids=["far", "within_bat_range"])
def test_a_late_ball_coming_down_above_delays_the_return(plan, offset):
    """A valid estimate of a ball still falling above the quadrotor (late: far,
    or already within planner.bat_range but not yet rising) keeps the planner
    batting past T, through the last tick before T + planner.extension; it
    returns at the first tick after T + planner.extension at the latest."""
    terminal = plan[0]
    q, _ = _at_bat(plan)
    planner, context = _batting_context(plan, q, _coming(q, offset))
    last = _ticks_after(terminal.time + PLANNER.extension)
    _advance(planner, context, terminal.time - 0.5 * PERIOD,
             last - 0.5 * PERIOD)
    state = planner.planner_state(context)
    assert state.phase == BATTING and state.return_time is None
    _advance(planner, context, last - 0.5 * PERIOD, last + 0.5 * PERIOD)
    _assert_returning_from(planner, context, last, plan)


@pytest.mark.parametrize("then", ["below", "batted", "invalid"])
def test_a_late_ball_returns_when_it_passes_is_batted_or_is_lost(plan, then):
    """A late ball coming down above the quadrotor holds the return past T
    until the tick at which it is seen below the quadrotor, is batted (rising
    within planner.bat_range), or its estimate turns invalid: the return starts
    at exactly that tick (here the third after T, before T +
    planner.extension)."""
    terminal = plan[0]
    q, batted = _at_bat(plan)
    coming = _coming(q, [0.0, 0.0, 0.2])
    planner, context = _batting_context(plan, q, coming)
    tick = _ticks_after(terminal.time) + 2 * PERIOD
    assert tick < terminal.time + PLANNER.extension
    _advance(planner, context, terminal.time - 0.5 * PERIOD,
             tick - 0.5 * PERIOD)
    assert planner.planner_state(context).phase == BATTING
    estimate = {
        "below": _estimate(_coming(q, [0.0, 0.0, -0.02])),
        "batted": _estimate(batted),
        "invalid": _estimate(coming, valid=False),
    }[then]
    planner.ball_estimate_port.FixValue(context, estimate)
    _advance(planner, context, tick - 0.5 * PERIOD, tick + 0.5 * PERIOD)
    _assert_returning_from(planner, context, tick, plan)


def test_before_the_batting_time_only_the_bat_starts_the_return(plan):
    """Before T, none of the past-T triggers counts: a ball below the
    quadrotor, an invalid estimate, a ball rising far away leave the
    planner batting through the last tick before T."""
    terminal = plan[0]
    q, _ = _at_bat(plan)
    tick = _ticks_after(terminal.time)
    for ball, make in _NOT_COMING.items():
        state, valid = make(q)
        planner, context = _batting_context(
            plan, q, state, estimate=_estimate(state, valid=valid))
        _advance(planner, context, segment_two_start(plan[1]) + 0.005,
                 tick - 0.5 * PERIOD)
        assert planner.planner_state(context).phase == BATTING, ball


def test_a_plan_in_wind_holds_the_racket_attitude(plan):
    """Planned for a constant horizontal acceleration d (wind: 0.3 m/s^2
    along x, -0.1 along y), the reference reaches its terminal state and
    holds Eq. 32's racket attitude over segment two, its thrust vector
    m (a + g z - d) (flatness under d) along the racket normal; the plan
    made without wind, flown in it, would need its attitude off by about
    |d| / g to follow it (what the LQR's cancellation did before)."""
    d = np.array([0.3, -0.1, 0.0])
    terminal, reference, _ = plan_batting(SCENARIO, time=0.0,
                                          start=HOVER_START,
                                          crossing=CROSSING, disturbance=d)
    np.testing.assert_array_equal(reference.disturbance, d)
    t1 = segment_two_start(reference)
    times = np.linspace(t1, terminal.time, 7)
    inputs = reference.nominal_inputs(times)
    np.testing.assert_allclose(inputs[:, 1:], np.tile(
        [terminal.phi, terminal.theta], (7, 1)), atol=1e-9)
    np.testing.assert_allclose(reference.state_at(terminal.time)[0],
                               terminal.position, atol=1e-9)
    accelerations = reference.derivatives_at(times)[0][:, 2]
    thrust_vectors = SCENARIO.quadrotor.mass * (
        accelerations - d + [0.0, 0.0, GRAVITY])
    np.testing.assert_allclose(thrust_vectors / np.linalg.norm(
        thrust_vectors, axis=1)[:, None], np.tile(terminal.body_z, (7, 1)),
        atol=1e-9)
    calm_terminal, calm, _ = plan
    calm_times = np.linspace(segment_two_start(calm), calm_terminal.time, 7)
    windy_calm = dataclasses.replace(calm, disturbance=d)
    tilt_error = np.abs(windy_calm.nominal_inputs(calm_times)[:, 1:]
                        - calm.nominal_inputs(calm_times)[:, 1:]).max()
    assert 0.5 * 0.3 / GRAVITY < tilt_error < 2 * 0.3 / GRAVITY
