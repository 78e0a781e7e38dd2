"""plan_batting (planning/batting_plan.py) on the shipped throw: the
optimal planner's choice within its ranges, its effort against the
reference it returns, the fixed planner, the start delay, plans from a
later time and a moving state, a plan in wind; its failures and their
messages (too much tilt or thrust, a late plan, an unreachable target)."""

import dataclasses
import re

import numpy as np
import pytest

from helpers import segment_two_start
from helpers.batting_planner import (
    CROSSING,
    HOVER_FEEDFORWARD,
    HOVER_START,
    PLANNER,
    QUAD,
    SCENARIO,
    THROW,
    _crossing,
    _replace,
)
from quadbat_drake.planning.batting_plan import (
    PlanChoice,
    PlanningFailure,
    flight_times,
    plan_batting,
)
from quadbat_drake.planning.candidate_search import EFFORT_SAMPLES
from quadbat_drake.planning.reference import batting_reference
from quadbat_drake.plants.ball_model import predict_plane_crossing, propagate
from quadbat_drake.quadrotor_model import flat_outputs, mixer_matrix
from quadbat_drake.scenario import GRAVITY, load_scenario, thrust_band
from quadbat_drake.signals import BALL_POSITION, BALL_VELOCITY, Command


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
