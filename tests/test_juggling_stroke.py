"""The juggling stroke (planning/juggling_stroke.py): its pieces meet to
the snap, it reaches the bat's state with zero vertical acceleration at
the racket normal, its follow-through is the periodic stroke's, and the
planner juggles the paper's racket bat after bat within the band."""

import dataclasses

import numpy as np
import pytest

from quadbat_drake.planning.ball_flight import post_batting_velocity
from quadbat_drake.planning.batting_plan import PlanningFailure
from quadbat_drake.planning.juggling_bats import plan_juggling_bat
from quadbat_drake.planning.juggling_bats import next_bat_interval
from quadbat_drake.planning.juggling_stroke import (
    FOLLOW_THROUGH,
    drift_free_ratio,
    levels,
    periodic_levels,
    stroke_reference,
)
from quadbat_drake.planning.reference import (
    DERIVATIVES,
    boundary_samples,
    hover_reference,
)
from quadbat_drake.planning.terminal_state import terminal_state
from quadbat_drake.plants.ball_model import (
    PlaneCrossing,
    predict_plane_crossing,
)
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    GRAVITY,
    load_scenario,
)

SCENARIO = load_scenario(DEFAULT_SCENARIO_PATH.with_name("juggling.yaml"))
MASS = SCENARIO.quadrotor.mass
APEX = 1.0  # m above the batting plane
HEIGHT = SCENARIO.batting.height
SPEED = np.sqrt(2 * GRAVITY * APEX)  # m/s, drag-free, at the plane


def _terminal(time, restitution=0.7, drift=(0.03, -0.02)):
    """A bat at `time` s of a ball falling from APEX with a little
    horizontal `drift` (m/s), sent back up to APEX over (0, 0)."""
    crossing = PlaneCrossing(time, np.array([0.02, -0.01, HEIGHT]),
                             np.array([*drift, -SPEED]))
    velocity = post_batting_velocity(crossing.position, [0, 0, HEIGHT],
                                     SCENARIO.ball, flight_time=None,
                                     apex=APEX)
    racket = dataclasses.replace(SCENARIO.racket, restitution=restitution)
    return terminal_state(crossing, velocity, racket,
                          SCENARIO.ball.radius)


START = hover_reference([0, 0, 0.4], 0.0, MASS).state_at(0.0)
WIND = [0.2, -0.1, 0.0]  # m/s^2


def _stroke(push=0.1, ramp=0.08):
    terminal = _terminal(1.2)
    return terminal, stroke_reference(
        start_time=0.0, start=START, terminal=terminal, mass=MASS,
        push=push, ramp=ramp, period=0.9, disturbance=WIND)


@pytest.mark.parametrize("push", [0.0, 0.1])
def test_the_pieces_meet_to_the_snap(push):
    """At every joint of the stroke, position to snap agree on both sides
    within 1e-6 (relative to the size of each derivative)."""
    _, reference = _stroke(push=push)
    for left, right in zip(reference.segments, reference.segments[1:]):
        assert left.start_time + left.duration == pytest.approx(
            right.start_time, abs=1e-12)
        before = left.at_time(left.duration)
        after = right.at_time(0.0)
        for k in range(DERIVATIVES):
            scale = max(1.0, np.abs(before[k]).max())
            assert np.abs(before[k] - after[k]).max() <= 1e-6 * scale


def test_the_bat_is_met_at_the_top_of_the_racket_speed():
    """At T: the bat's position and racket velocity (1e-9), zero vertical
    acceleration, jerk and snap (the racket speed's maximum: a ball 10 ms
    late or early meets the same speed within 5e-4 m/s, measured 1.7e-4,
    where the push's acceleration would add 0.1 m/s), and the attitude
    the racket normal from the catch ramp to the end of the
    follow-through."""
    terminal, reference = _stroke()
    d = reference.state_at(terminal.time)
    assert d[0] == pytest.approx(terminal.position, abs=1e-9)
    assert d[1] == pytest.approx(terminal.racket_velocity, abs=1e-9)
    assert d[2:, 2] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    catch = terminal.time - 0.1 - 2 * 0.08
    times = np.linspace(catch, terminal.time + 0.08 + FOLLOW_THROUGH - 1e-6,
                        50)
    attitude = reference.feedforwards(times)[:, 1:3]
    assert attitude == pytest.approx(
        np.tile([terminal.phi, terminal.theta], (50, 1)), abs=1e-9)
    speed = [reference.state_at(terminal.time + dt)[1, 2]
             for dt in (-0.01, 0.01)]
    assert speed == pytest.approx([d[1, 2]] * 2, abs=5e-4)


def test_the_drift_free_ratio_is_the_least_mean_square_snap():
    """From [0, v, a, 0, 0] to rest at the start over 1 s, the degree-9
    piece's mean square snap is least at v = -drift_free_ratio() a (about
    0.213), less than at 0.9 and 1.1 times it and a fifth of v = 0's."""
    def mean_square_snap(v):
        start = np.array([[0.0], [v], [1.0], [0.0], [0.0]])
        snap = boundary_samples(start, np.zeros((5, 1)), 1.0, 401)[:, 4, 0]
        return float(np.mean(snap**2))
    k = drift_free_ratio()
    assert k == pytest.approx(0.213, abs=1e-3)
    best = mean_square_snap(-k)
    assert best < mean_square_snap(-0.9 * k)
    assert best < mean_square_snap(-1.1 * k)
    assert best < 0.2 * mean_square_snap(0.0)


def test_a_slanted_bat_leaves_the_next_fall_little_to_level():
    """The thrown ball's first bat (1 m/s sideways on each axis: the racket
    tilted 0.1 rad): the racket's velocity across its normal (exactly
    across it) gives the vehicle, where the next plan starts, a sideways
    velocity within 5 % of -drift_free_ratio() times its sideways
    acceleration times the next fall (measured 2 %), and the next stroke
    needs at least 0.1 less effort than after the same bat without it
    (measured 0.57 against 0.69)."""
    crossing = PlaneCrossing(3.0, np.array([0.0, 0.0, HEIGHT]),
                             np.array([0.97, 0.97, -5.14]))
    start = hover_reference([0, 0, 0.4], 0.0, MASS).state_at(2.0)
    terminal, reference, choice = plan_juggling_bat(
        SCENARIO, time=2.0, start=start, crossing=crossing,
        target=[0.0, 0.0, HEIGHT], apex=APEX)
    assert terminal.tangential_velocity @ terminal.normal == pytest.approx(
        0.0, abs=1e-12)
    assert np.abs(terminal.tangential_velocity[:2]).min() > 0.1
    push, ramp = choice.push_duration, choice.ramp_duration
    period = next_bat_interval(SCENARIO, terminal, SCENARIO.ball)
    begin = terminal.time + ramp
    released = reference.state_at(begin)
    drift_free = (-drift_free_ratio() * released[2, :2]
                  * (period - push - 3 * ramp))
    assert released[1, :2] == pytest.approx(drift_free, rel=0.05)
    flight = predict_plane_crossing(
        terminal.ball_position, terminal.ball_velocity_after, HEIGHT,
        SCENARIO.ball)
    normal_only = stroke_reference(
        start_time=2.0, start=start, mass=MASS, push=push, ramp=ramp,
        period=period, terminal=dataclasses.replace(
            terminal, tangential_velocity=np.zeros(3)))
    efforts = [plan_juggling_bat(
        SCENARIO, time=begin, start=r.state_at(begin),
        crossing=dataclasses.replace(flight,
                                     time=terminal.time + flight.time),
        target=[0.0, 0.0, HEIGHT], apex=APEX)[2].effort
        for r in (reference, normal_only)]
    assert efforts[0] <= efforts[1] - 0.1


def test_the_follow_through_falls_into_the_periodic_stroke():
    """The stroke planned from the follow-through's fall to a bat like the
    last, one period later, falls at the follow-through's acceleration:
    periodic_levels is the fixed point of levels (1e-9 m/s^2)."""
    terminal, reference = _stroke()
    ramp, push, period = 0.08, 0.1, 0.9
    begin = terminal.time + ramp
    start = reference.state_at(begin)
    follow = periodic_levels(terminal, period, push, ramp)[1]
    assert start[2, 2] == pytest.approx(follow, abs=1e-9)
    _, fall = levels(start, begin,
                     dataclasses.replace(terminal,
                                         time=terminal.time + period),
                     push, ramp)
    assert fall == pytest.approx(follow, abs=1e-9)


def test_no_fall_left_is_nan():
    """A push and ramps longer than the time to the bat leave no fall:
    NaN, not a stroke."""
    A, f = levels(START, 0.0, _terminal(0.3), np.array([0.1, 0.2]),
                  np.array([0.05, 0.1]))
    assert np.isfinite(A[0]) and np.isfinite(f[0])
    assert np.isnan(A[1]) and np.isnan(f[1])


@pytest.mark.parametrize("restitution", [0.7, 0.5])
def test_the_paper_racket_is_juggled_bat_after_bat(restitution):
    """Eight bats planned one after the other, each from the last one's
    follow-through at the end of its release ramp, for the ball the last
    bat sent up (drag included): every plan within the band (effort at
    most 1), the paper's centre (0.7) and rim (0.5). The stroke of
    before (a coast after the bat, then the single throw's segments)
    failed the second bat at a COR of 0.5."""
    scenario = dataclasses.replace(SCENARIO, racket=dataclasses.replace(
        SCENARIO.racket, restitution=restitution))
    crossing = PlaneCrossing(3.0, np.array([0.0, 0.0, HEIGHT]),
                             np.array([0.02, 0.0, -SPEED]))
    time, start = 2.0, hover_reference([0, 0, 0.4], 0.0, MASS).state_at(2.0)
    efforts = []
    for _ in range(8):
        try:
            terminal, reference, choice = plan_juggling_bat(
                scenario, time=time, start=start, crossing=crossing,
                target=[0.0, 0.0, HEIGHT], apex=APEX)
        except PlanningFailure as failure:
            pytest.fail(f"bat {len(efforts) + 1}: {failure}")
        efforts.append(choice.effort)
        flight = predict_plane_crossing(
            terminal.ball_position, terminal.ball_velocity_after, HEIGHT,
            scenario.ball)
        assert flight.time == next_bat_interval(scenario, terminal,
                                                scenario.ball)
        crossing = dataclasses.replace(flight,
                                       time=terminal.time + flight.time)
        time = terminal.time + choice.ramp_duration
        start = reference.state_at(time)
    assert max(efforts) <= 1.0


def test_a_later_plan_follows_the_current_reference():
    """Reference.followed_by: the current reference until the later one
    begins (the segment across its start cut there), then the later."""
    _, first = _stroke()
    begin = first.segments[2].start_time + 0.01
    later = hover_reference([0.3, 0.0, 0.5], begin, MASS)
    joined = first.followed_by(later)
    before = np.linspace(0.0, begin - 1e-6, 20)
    assert joined.derivatives_at(before)[0] == pytest.approx(
        first.derivatives_at(before)[0], abs=1e-12)
    after = np.linspace(begin, begin + 0.5, 20)
    assert joined.derivatives_at(after)[0] == pytest.approx(
        later.derivatives_at(after)[0], abs=1e-12)
    assert len(joined.segments) == 3 + len(later.segments)
