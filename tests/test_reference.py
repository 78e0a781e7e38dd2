"""Reference trajectories of Section 4.1 (planning/reference.py): the
two-segment batting reference in its "consistent" and literal Eq. 19
("paper") variants, its continuity to the snap (at the start of a plan,
across replans and into segment two), the feed-forward of differential
flatness against Eq. 2, the consistent segment two, the start delay, the
Reference's accessors and hold, and the return and hover references. The
boundary-value polynomial is in test_reference_boundary.py."""

import dataclasses

import numpy as np
import pytest

from quadbat_drake.planning.reference import (
    DERIVATIVES,
    batting_reference,
    evaluate,
    hover_reference,
    return_reference,
    segment_two_start_state,
)
from quadbat_drake.planning.terminal_state import terminal_state
from quadbat_drake.plants.ball_model import PlaneCrossing
from quadbat_drake.quadrotor_model import (
    body_rotation,
    flat_outputs,
    translational_acceleration,
)
from quadbat_drake.scenario import GRAVITY, RacketParams
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    COMMAND_DERIVATIVES,
    COMMAND_INPUTS,
    Command,
    size,
)


MASS = 0.68  # kg
TAU = 0.35  # s, segment two
EXTENSION = 0.1  # s
START_TIME = 0.1  # s
RACKET = RacketParams()
BALL_RADIUS = 0.010  # m
# A moving start, as a replan from the middle of a reference has it:
# [p, v, a, jerk, snap].
START = np.array([[0.0, 0.0, 0.4], [0.1, -0.05, 0.02], [0.3, -0.2, 0.5],
                  [1.0, 0.5, -0.8], [-2.0, 3.0, 1.0]])
REST = np.zeros((DERIVATIVES, 3))
REST[0] = START[0]
# A made-up bat (close to the paper's experiment): the ball comes down
# through (0.2, 0.5, 0.6) at 1.2 s and must leave upwards, back.
CROSSING = PlaneCrossing(1.2, np.array([0.2, 0.5, 0.6]),
                         np.array([1.4, 1.6, -6.0]))
V_PLUS = np.array([-0.3, -0.6, 4.0])
TERMINAL = terminal_state(CROSSING, V_PLUS, RACKET, BALL_RADIUS)
T = TERMINAL.time
T1 = T - TAU


def _eq2(feedforward, mass=MASS):
    """Eq. 2's translational acceleration (yaw 0) under a feed-forward's
    thrust and attitude."""
    thrust, phi, theta = feedforward[COMMAND_INPUTS]
    return np.array(translational_acceleration(thrust, phi, theta, 0.0,
                                               mass))


def _batting(variant, start=START, terminal=TERMINAL, **kwargs):
    return batting_reference(
        start_time=kwargs.pop("start_time", START_TIME), start=start,
        terminal=terminal, mass=MASS, segment_two_duration=TAU,
        variant=variant, extension=EXTENSION, **kwargs)


@pytest.fixture(scope="module")
def consistent():
    return _batting("consistent")


@pytest.fixture(scope="module")
def paper():
    return _batting("paper")


def _reference(variant, consistent, paper):
    return consistent if variant == "consistent" else paper


def _segment_end(segment):
    """[p, ..., snap] (5, 3) at the end of a segment, from its polynomial:
    the left limit at the next break."""
    return evaluate(segment.coefficients, segment.duration)


def _chosen_tangential(thrust=None):
    """The racket's tangential velocity at T that the consistent segment
    two (of TAU s, with `thrust`) chooses."""
    return np.reshape(segment_two_start_state(
        TERMINAL, TAU, mass=MASS, variant="consistent", thrust=thrust)[3], 3)


@pytest.mark.parametrize("variant", ["consistent", "paper"])
def test_starts_at_the_given_state_to_the_snap(variant, consistent, paper):
    """At the start time the reference's position, velocity, acceleration,
    jerk and snap are the given start state (a moving, accelerating one,
    as a replan has), and state_at gives them back as (5, 3); before the
    start it is the start state too. 1e-9 (the degree-9 solve)."""
    ref = _reference(variant, consistent, paper)
    state = ref.state_at(START_TIME)
    assert state.shape == (5, 3)
    np.testing.assert_allclose(state, START, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref.derivatives(START_TIME - 0.05), START,
                               rtol=0, atol=1e-9)


@pytest.mark.parametrize("variant", ["consistent", "paper"])
def test_segment_one_meets_segment_two_to_the_snap(variant, consistent,
                                                   paper):
    """At t1 = T - tau segment one ends (its polynomial at its duration,
    the left limit) with the position, velocity, acceleration, jerk and
    snap that segment two starts with, jerk and snap zero on both sides
    (segment two is a parabola); 1e-9."""
    ref = _reference(variant, consistent, paper)
    one, two = ref.segments[-2], ref.segments[-1]
    assert two.start_time == pytest.approx(T1, abs=1e-12)
    assert one.start_time + one.duration == pytest.approx(T1, abs=1e-12)
    left = _segment_end(one)
    right = ref.derivatives(T1)
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-9)
    np.testing.assert_allclose(left[3:], 0.0, atol=1e-9)
    np.testing.assert_array_equal(right[3:], 0.0)


def _gaps(ref, t, side):
    """max |feedforward(t + side h) - feedforward(t)| for h = 10, 1 and
    0.1 us: a continuous feed-forward's gap shrinks with h (tenfold for
    each step, as it is differentiable on each side), a jump's does not."""
    return [np.abs(ref.feedforward(t + side * h) - ref.feedforward(t)).max()
            for h in (1e-5, 1e-6, 1e-7)]


def test_consistent_feedforward_is_continuous_at_t1(consistent, paper):
    """Hence the consistent reference's feed-forward (thrust, attitude,
    rates and accelerations) does not jump into segment two: the flat
    outputs of segment one's end (left limit) are segment two's constant
    racket attitude and thrust with zero rates and accelerations (1e-9),
    and approaching t1 from before, the gap shrinks tenfold with each
    tenfold shorter step (ratio < 0.2; measured 0.1). The paper variant,
    whose Eq. 19 attitude is not its acceleration's, jumps there (0.23,
    whatever the step): the control that the check can fail."""
    one = consistent.segments[-2]
    d = _segment_end(one)
    thrust, attitude, rates, accelerations = flat_outputs(d[2], d[3], d[4],
                                                          MASS)
    left = np.array([thrust, *attitude, *rates, *accelerations])
    right = consistent.feedforward(T1)
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-9)
    np.testing.assert_allclose(right[COMMAND_ATTITUDE],
                               [TERMINAL.phi, TERMINAL.theta], rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(right[COMMAND_DERIVATIVES], 0.0, atol=1e-9)
    gaps = _gaps(consistent, T1, -1)
    assert gaps[1] < 0.2 * gaps[0] and gaps[2] < 0.2 * gaps[1]
    assert gaps[2] < 1e-3
    jumps = _gaps(paper, T1, -1)
    assert min(jumps) > 0.1


def test_plan_from_hover_has_no_feedforward_jump():
    """A plan from a hover reference's state at t0 starts with the hover
    feed-forward (m g, level, no rates, no angular accelerations; 1e-9),
    which the hover reference was giving until then: the first plan does
    not kick the attitude loop, and after t0 it leaves hover continuously
    (the gap shrinks tenfold with the step: ratio < 0.2, measured 0.1)."""
    hover = hover_reference(START[0], 0.0, MASS)
    t0 = 0.3
    start = hover.state_at(t0)
    np.testing.assert_array_equal(start, REST)
    ref = _batting("consistent", start=start, start_time=t0)
    hover_ff = hover.feedforward(t0)
    np.testing.assert_allclose(hover_ff, [MASS * GRAVITY, 0, 0, 0, 0, 0, 0],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref.feedforward(t0), hover_ff, rtol=0,
                               atol=1e-9)
    gaps = _gaps(ref, t0, 1)
    assert gaps[1] < 0.2 * gaps[0] and gaps[2] < 0.2 * gaps[1]
    # ... and it is a real plan, which leaves hover soon after.
    assert np.abs(ref.feedforward(t0 + 0.1) - hover_ff).max() > 0.1


@pytest.mark.parametrize("variant", ["consistent", "paper"])
def test_replan_from_state_at_is_continuous_to_the_snap(variant):
    """A replan at t (mid segment one) from reference.state_at(t) for a
    moved bat (2 cm, 10 ms later) has the old reference's position ..
    snap at t (1e-9), hence its feed-forward there (thrust, attitude,
    rates, accelerations: 1e-9), and reaches the new terminal position at
    the new T (1e-9); it differs from the old reference later on."""
    old = _batting(variant)
    t = 0.45
    moved = terminal_state(
        dataclasses.replace(CROSSING, time=CROSSING.time + 0.01,
                            position=CROSSING.position + [0.02, 0.0, 0.0]),
        V_PLUS, RACKET, BALL_RADIUS)
    new = _batting(variant, start=old.state_at(t), terminal=moved,
                   start_time=t)
    np.testing.assert_allclose(new.derivatives(t), old.derivatives(t),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(new.feedforward(t), old.feedforward(t),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(new.derivatives(moved.time)[0],
                               moved.position, rtol=0, atol=1e-9)
    assert np.linalg.norm(new.derivatives(0.7)[0]
                          - old.derivatives(0.7)[0]) > 1e-3




def _flat_times(ref):
    """Sample times over each flown segment (not the paper's Eq. 19)."""
    return np.concatenate([
        np.linspace(s.start_time, s.start_time + s.duration, 17)
        for s in ref.segments if s.attitude is None])


def test_feedforward_attitude_and_thrust_give_the_acceleration(consistent):
    """On the consistent reference (segment one and segment two) and on a
    return, the feed-forward thrust and attitude produce the reference's
    acceleration under Eq. 2 (translational_acceleration with yaw 0):
    differential flatness, closed form, so 1e-9."""
    back = return_reference(start_time=1.3, start=consistent.state_at(1.25),
                            home=[0.0, 0.0, 0.4], duration=1.2, mass=MASS)
    for ref in (consistent, back):
        for t in _flat_times(ref):
            ff = ref.feedforward(t)
            assert ff.shape == (size(Command),)
            np.testing.assert_allclose(_eq2(ff), ref.derivatives(t)[2],
                                       rtol=0, atol=1e-9)


@pytest.mark.parametrize("variant", ["consistent", "paper"])
def test_feedforward_rates_are_the_attitude_derivatives(variant, consistent,
                                                        paper):
    """The feed-forward's Euler-angle rates and accelerations are the time
    derivatives of its attitude and rates along segment one: central
    differences with h = 10 us. Their error falls as h^2 (truncation
    h^2/6 times the next derivative, which the 1 ms differences put below
    1.3e5 rad/s^3 and rad/s^4 on this brisk segment one: 2.1e-6 at most);
    round-off, about 1e-12 / h, adds up to 1e-6. So 1e-5. Measured:
    2.1e-6 (angular accelerations, mid segment one), 7e-8 (rates)."""
    ref = _reference(variant, consistent, paper)
    one = ref.segments[-2]
    h = 1e-5
    errors = []
    for t in np.linspace(one.start_time + 2 * h,
                         one.start_time + one.duration - 2 * h, 25):
        before, now, after = (ref.feedforward(t + s) for s in (-h, 0, h))
        errors.append(np.abs((after[1:5] - before[1:5]) / (2 * h)
                             - now[3:7]))
    errors = np.array(errors)
    assert errors[:, :2].max() < 1e-5  # rates
    assert errors[:, 2:].max() < 1e-5  # accelerations


def test_paper_segment_two_outputs_eq19(paper):
    """On [t1, T] of the paper variant: the feed-forward is Eq. 19's
    constant attitude (phi_d, theta_d) and thrust m g + U10 with
    U10 = m z_dot(T) / tau, zero rates and accelerations; the velocity is
    (U10/m)(t - t1)[theta_d, -phi_d, 1] (from rest), the position ends at
    the terminal CoM with Eq. 32's z velocity; 1e-9."""
    phi_d, theta_d = TERMINAL.phi, TERMINAL.theta
    u10 = MASS * TERMINAL.racket_velocity[2] / TAU
    shape = np.array([theta_d, -phi_d, 1.0])
    p1 = TERMINAL.position - 0.5 * u10 / MASS * TAU**2 * shape
    for t in np.linspace(T1, T, 13):
        np.testing.assert_allclose(
            paper.feedforward(t),
            [MASS * GRAVITY + u10, phi_d, theta_d, 0, 0, 0, 0], rtol=0,
            atol=1e-9)
        d = paper.derivatives(t)
        np.testing.assert_allclose(d[1], u10 / MASS * (t - T1) * shape,
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(
            d[0], p1 + 0.5 * u10 / MASS * (t - T1)**2 * shape, rtol=0,
            atol=1e-9)
    np.testing.assert_allclose(paper.derivatives(T)[0], TERMINAL.position,
                               rtol=0, atol=1e-9)
    assert paper.derivatives(T)[1, 2] == pytest.approx(
        TERMINAL.racket_velocity[2], abs=1e-9)
    np.testing.assert_allclose(paper.derivatives(T1)[1], 0.0, atol=1e-9)


def test_paper_segment_two_is_inconsistent_with_eq2(paper, consistent):
    """Paper-notes item 4: the attitude and thrust of Eq. 19 do not
    produce Eq. 19's acceleration under Eq. 2. The horizontal gap is
    (U1/m) cos(phi) sin(theta) - (U10/m) theta ~ g theta, here over
    1 m/s^2 (theta ~ -0.17 rad); the consistent variant has none."""
    t = 0.5 * (T1 + T)
    gap = _eq2(paper.feedforward(t)) - paper.derivatives(t)[2]
    assert np.linalg.norm(gap[:2]) > 1.0
    assert gap[0] == pytest.approx(GRAVITY * TERMINAL.theta,
                                   abs=0.1 * GRAVITY * abs(TERMINAL.theta))
    assert gap[1] == pytest.approx(-GRAVITY * TERMINAL.phi,
                                   abs=0.1 * GRAVITY * abs(TERMINAL.phi))
    np.testing.assert_allclose(_eq2(consistent.feedforward(t)),
                               consistent.derivatives(t)[2], rtol=0,
                               atol=1e-9)




def test_consistent_ends_at_the_terminal_state(consistent):
    """At T the consistent reference is at the terminal CoM position with
    the racket velocity of the terminal state that carries the chosen
    tangential velocity; its component along n is Eq. 32's normal speed,
    written out here ((beta v- + v+) . n / (1 + beta)), and the tangential
    velocity has none. The attitude is the racket normal's (body z = -n).
    1e-9."""
    d = consistent.derivatives(T)
    np.testing.assert_allclose(d[0], TERMINAL.position, rtol=0, atol=1e-9)
    tangential = _chosen_tangential()
    chosen = dataclasses.replace(TERMINAL, tangential_velocity=tangential)
    np.testing.assert_allclose(d[1], chosen.racket_velocity, rtol=0,
                               atol=1e-9)
    beta = RACKET.restitution
    n = TERMINAL.normal
    eq32 = (beta * CROSSING.velocity + V_PLUS) @ n / (1 + beta)
    assert d[1] @ n == pytest.approx(eq32, abs=1e-9)
    assert tangential @ n == pytest.approx(0.0, abs=1e-12)
    # The tangential velocity is really used here (the chosen one is not
    # zero), so the check above is not Eq. 32's velocity alone.
    assert np.linalg.norm(tangential) > 0.1
    phi, theta = consistent.feedforward(T)[COMMAND_ATTITUDE]
    np.testing.assert_allclose(body_rotation(phi, theta)[:, 2],
                               TERMINAL.body_z, rtol=0, atol=1e-9)


@pytest.mark.parametrize("factor", [None, 0.8, 1.5])
def test_consistent_segment_two_starts_along_the_normal(factor):
    """Segment two starts (t1) with its velocity along the racket normal
    only; with the thrust unset it starts at rest (1e-12), with a given
    thrust (0.8 or 1.5 times the altitude-holding one) moving along it.
    The thrust and attitude are constant on it (the racket normal's, zero
    rates), the acceleration is Eq. 2's under them, and it still ends at
    T at the terminal position with Eq. 32's normal speed. 1e-9."""
    thrust = (None if factor is None
              else factor * MASS * GRAVITY / TERMINAL.body_z[2])
    ref = _batting("consistent", segment_two_thrust=thrust)
    n = TERMINAL.normal
    v1 = ref.derivatives(T1)[1]
    np.testing.assert_allclose(v1 - (v1 @ n) * n, 0.0, atol=1e-12)
    if factor is None:
        np.testing.assert_allclose(v1, 0.0, atol=1e-12)
    else:
        assert abs(v1 @ n) > 0.05
    times = np.linspace(T1, T + EXTENSION - 1e-9, 9)
    ff = np.array([ref.feedforward(t) for t in times])
    np.testing.assert_allclose(ff, np.tile(ff[0], (len(times), 1)), rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(ff[0, COMMAND_ATTITUDE],
                               [TERMINAL.phi, TERMINAL.theta], rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(ff[0, COMMAND_DERIVATIVES], 0.0, atol=1e-9)
    if thrust is not None:
        assert Command(ff[0]).U1 == pytest.approx(thrust, abs=1e-9)
    for t in times:
        np.testing.assert_allclose(_eq2(ref.feedforward(t)),
                                   ref.derivatives(t)[2], rtol=0, atol=1e-9)
    d = ref.derivatives(T)
    np.testing.assert_allclose(d[0], TERMINAL.position, rtol=0, atol=1e-9)
    assert d[1] @ n == pytest.approx(TERMINAL.normal_speed, abs=1e-9)
    np.testing.assert_allclose(d[1] - (d[1] @ n) * n,
                               _chosen_tangential(thrust), rtol=0, atol=1e-9)


def test_consistent_segment_two_with_a_sideways_start():
    """`sideways` (m/s) sets segment two's start velocity across the
    normal (its part along the normal is dropped): v1 is then the given
    velocity's part across n (with the thrust unset, nothing along n),
    and segment two still ends at T at the terminal position with Eq. 32's
    normal speed, its tangential velocity at T being the one
    segment_two_start_state reports; 1e-9."""
    n = TERMINAL.normal
    sideways = np.array([0.4, -0.3, 0.2])
    across = sideways - (sideways @ n) * n
    ref = _batting("consistent", sideways=sideways)
    np.testing.assert_allclose(ref.derivatives(T1)[1], across, rtol=0,
                               atol=1e-9)
    d = ref.derivatives(T)
    np.testing.assert_allclose(d[0], TERMINAL.position, rtol=0, atol=1e-9)
    assert d[1] @ n == pytest.approx(TERMINAL.normal_speed, abs=1e-9)
    tangential = np.reshape(segment_two_start_state(
        TERMINAL, TAU, mass=MASS, variant="consistent",
        sideways=sideways)[3], 3)
    np.testing.assert_allclose(d[1] - (d[1] @ n) * n, tangential, rtol=0,
                               atol=1e-9)
    # A sideways start changes the tangential velocity at T by as much.
    np.testing.assert_allclose(tangential - _chosen_tangential(), across,
                               rtol=0, atol=1e-12)


def test_segment_two_start_state_in_batches():
    """segment_two_start_state broadcasts over arrays of durations and
    thrusts: (k,) of each give p1, v1, a and the tangential velocity as
    (k, 3), each row the scalar call's (1e-12). Rows with the thrust unset
    start at rest."""
    taus = np.array([0.15, 0.25, 0.4])
    thrusts = np.array([6.0, 7.5, 9.0])
    batch = segment_two_start_state(TERMINAL, taus, mass=MASS,
                                    variant="consistent", thrust=thrusts)
    for row in batch[:4]:
        assert np.shape(row) == (3, 3)
    for k in range(3):
        single = segment_two_start_state(TERMINAL, taus[k], mass=MASS,
                                         variant="consistent",
                                         thrust=thrusts[k])
        for got, wanted in zip(batch[:4], single[:4]):
            np.testing.assert_allclose(got[k], np.reshape(wanted, 3),
                                       rtol=1e-12, atol=1e-12)
    p1, v1, *_ = segment_two_start_state(TERMINAL, taus, mass=MASS,
                                         variant="consistent")
    np.testing.assert_allclose(v1, 0.0, atol=1e-12)




def test_start_delay_holds_then_flies_segment_one():
    """From rest, `start_delay` s of hold (at the start position, hover
    feed-forward) come before segment one, which then starts from rest to
    the snap (1e-9) and still reaches the terminal state at T (1e-9)."""
    delay = 0.2
    ref = _batting("consistent", start=REST, start_delay=delay)
    assert len(ref.segments) == 3
    assert ref.segments[1].start_time == pytest.approx(START_TIME + delay,
                                                       abs=1e-12)
    for t in np.linspace(START_TIME, START_TIME + delay, 7):
        np.testing.assert_allclose(ref.derivatives(t), REST, rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(ref.feedforward(t),
                                   [MASS * GRAVITY, 0, 0, 0, 0, 0, 0],
                                   rtol=0, atol=1e-9)
    np.testing.assert_allclose(_segment_end(ref.segments[0]),
                               ref.derivatives(START_TIME + delay), rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(ref.derivatives(T)[0], TERMINAL.position,
                               rtol=0, atol=1e-9)
    # It is later than the plan without the delay.
    now = _batting("consistent", start=REST)
    assert np.linalg.norm(now.derivatives(START_TIME + delay)[0]
                          - START[0]) > 1e-3




def test_output_vector_position_and_nominal_inputs(consistent):
    """output_vector is [x, xd, y, yd, z, zd, phi, theta] from derivatives
    and the feed-forward; the `position` PiecewisePolynomial (and its
    `velocity`) is the same polynomial as derivatives, up to the snap
    (1e-9); nominal_inputs are the feed-forward's [U1, phi, theta]."""
    times = [0.3, T1 + 0.1, T]
    for t in times:
        d = consistent.derivatives(t)
        ff = Command(consistent.feedforward(t))
        np.testing.assert_array_equal(
            consistent.output_vector(t),
            [d[0, 0], d[1, 0], d[0, 1], d[1, 1], d[0, 2], d[1, 2], ff.phi,
             ff.theta])
        for k in range(DERIVATIVES):
            np.testing.assert_allclose(
                consistent.position.EvalDerivative(t, k).ravel(), d[k],
                rtol=0, atol=1e-9)
        np.testing.assert_allclose(consistent.velocity.value(t).ravel(),
                                   d[1], rtol=0, atol=1e-9)
    # One time goes through plain floats (math), many through numpy: the
    # two may differ in the last bit.
    np.testing.assert_allclose(
        consistent.nominal_inputs(times),
        [consistent.feedforward(t)[COMMAND_INPUTS] for t in times],
        rtol=1e-14, atol=1e-15)
    assert consistent.breaks == pytest.approx(
        [START_TIME, T1, T + EXTENSION], abs=1e-12)


def test_position_held_at_hover_after_the_last_segment(consistent):
    """After T + extension the reference rests where segment two ended:
    velocity .. snap zero, and the feed-forward is hover (m g, level),
    the flat outputs of rest; the position trajectory holds too."""
    end = T + EXTENSION
    last = _segment_end(consistent.segments[-1])[0]
    for t in (end + 0.01, end + 1.0, end + 50.0):
        d = consistent.derivatives(t)
        np.testing.assert_allclose(d[0], last, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(d[1:], 0.0)
        np.testing.assert_allclose(consistent.position.value(t).ravel(),
                                   last, rtol=0, atol=1e-9)
        np.testing.assert_allclose(consistent.feedforward(t),
                                   [MASS * GRAVITY, 0, 0, 0, 0, 0, 0],
                                   rtol=0, atol=1e-12)




def test_return_reference_from_state_to_rest_at_home():
    """The return starts at the given state (position .. snap) and ends at
    rest at home after `duration` (velocity .. snap zero), then holds there
    at hover thrust with level attitude; 1e-9."""
    start = np.array([[0.2, 0.5, 0.55], [0.05, 0.06, -0.3],
                      [-1.5, 2.0, -0.7], [3.0, -1.0, 2.0],
                      [10.0, 5.0, -4.0]])
    home = np.array([0.0, 0.0, 0.4])
    ref = return_reference(start_time=1.2, start=start, home=home,
                           duration=1.2, mass=MASS)
    np.testing.assert_allclose(ref.derivatives(1.2), start, rtol=0,
                               atol=1e-9)
    end = np.zeros((DERIVATIVES, 3))
    end[0] = home
    np.testing.assert_allclose(_segment_end(ref.segments[0]), end, rtol=0,
                               atol=1e-9)
    for t in (2.4 + 1e-6, 3.0, 10.0):
        np.testing.assert_allclose(ref.derivatives(t)[0], home, rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(ref.feedforward(t),
                                   [MASS * GRAVITY, 0, 0, 0, 0, 0, 0],
                                   rtol=0, atol=1e-9)
    # Mid-way it is really moving (not a hold from the start).
    assert np.linalg.norm(ref.derivatives(1.8)[0] - home) > 0.05


def test_hover_reference_holds_position_at_hover_thrust():
    """Position constant, velocity zero, thrust m g, level attitude and no
    rates at all times from the start on; 1e-12."""
    p = [0.1, -0.2, 0.4]
    ref = hover_reference(p, 0.5, MASS)
    for t in (0.5, 0.77, 3.0, 99.0, 150.0):
        np.testing.assert_allclose(
            ref.output_vector(t), [0.1, 0, -0.2, 0, 0.4, 0, 0, 0], rtol=0,
            atol=1e-12)
        np.testing.assert_allclose(ref.feedforward(t),
                                   [MASS * GRAVITY, 0, 0, 0, 0, 0, 0],
                                   rtol=0, atol=1e-12)
        expected = np.zeros((DERIVATIVES, 3))
        expected[0] = p
        np.testing.assert_allclose(ref.state_at(t), expected, rtol=0,
                                   atol=1e-12)
