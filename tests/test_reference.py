"""Reference trajectories of Section 4.1 (planning/reference.py): the
quintic, thrust and attitude from an acceleration (Eq. 2), the two-segment
batting reference in its "consistent" and literal Eq. 19 ("paper")
variants, and the return and hover references."""

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from quadbat_drake.planning.ball_flight import PlaneCrossing
from quadbat_drake.planning.reference import (
    _FEEDFORWARD_SAMPLE,
    batting_reference,
    hover_reference,
    quintic_coefficients,
    return_reference,
    thrust_and_attitude,
)
from quadbat_drake.planning.terminal_state import terminal_state
from quadbat_drake.scenario import GRAVITY, RacketParams

MASS = 0.68  # kg
TAU = 0.35  # s, segment two
EXTENSION = 0.1  # s
START_TIME = 0.1  # s
START_POSITION = np.array([0.0, 0.0, 0.4])
START_VELOCITY = np.array([0.1, -0.05, 0.02])
# A made-up bat (close to the paper's experiment): the ball comes down
# through (0.2, 0.5, 0.6) at 1.2 s and must leave upwards, back.
TERMINAL = terminal_state(
    PlaneCrossing(1.2, np.array([0.2, 0.5, 0.6]), np.array([1.4, 1.6, -6.0])),
    np.array([-0.3, -0.6, 4.0]), RacketParams(), 0.010)
T = TERMINAL.time
T1 = T - TAU


def _eq2_acceleration(thrust, phi, theta, mass=MASS):
    """Translational part of Eq. 2 with yaw 0."""
    return thrust / mass * np.array([np.cos(phi) * np.sin(theta),
                                     -np.sin(phi),
                                     np.cos(phi) * np.cos(theta)]) \
        - np.array([0.0, 0.0, GRAVITY])


def _eq2_of_feedforward(reference, t):
    thrust, phi, theta = reference.feedforward(t)
    return _eq2_acceleration(thrust, phi, theta)


def _batting(variant, start_acceleration=np.zeros(3)):
    return batting_reference(
        start_time=START_TIME,
        start=(START_POSITION, START_VELOCITY, start_acceleration),
        terminal=TERMINAL, mass=MASS, segment_two_duration=TAU,
        variant=variant, extension=EXTENSION)


@pytest.fixture(scope="module")
def consistent():
    return _batting("consistent")


@pytest.fixture(scope="module")
def paper():
    return _batting("paper")


def _derivatives(trajectory, t, orders=(0, 1, 2)):
    return [trajectory.EvalDerivative(t, k).ravel() for k in orders]


# --- quintic and Eq. 2 inversion -------------------------------------------

def test_quintic_meets_both_boundary_states():
    """Position, velocity and acceleration of the quintic at local times 0
    and h equal the requested ones (seeded random 3-D boundary states);
    round-off only, so 1e-9."""
    rng = np.random.default_rng(11)
    h = 0.73
    start = [rng.normal(size=3) for _ in range(3)]
    end = [rng.normal(size=3) for _ in range(3)]
    c = quintic_coefficients(start, end, h)
    assert c.shape == (6, 3)
    for tau, wanted in ((0.0, start), (h, end)):
        for k, value in enumerate(wanted):
            got = np.array([P.polyval(tau, P.polyder(c[:, i], k))
                            for i in range(3)])
            np.testing.assert_allclose(got, value, rtol=0, atol=1e-9)


@pytest.mark.parametrize("acceleration", [
    [0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, -1.5, 3.0], [-3.0, 2.5, -4.0]])
def test_thrust_and_attitude_invert_eq2(acceleration):
    """The thrust and attitude (yaw 0) returned for an acceleration give
    that acceleration back under Eq. 2; closed form, so 1e-12."""
    thrust, (phi, theta) = thrust_and_attitude(acceleration, MASS)
    assert thrust > 0
    np.testing.assert_allclose(_eq2_acceleration(thrust, phi, theta),
                               acceleration, rtol=0, atol=1e-12)


def test_thrust_and_attitude_at_hover():
    """Zero acceleration is hover: thrust m g, level attitude."""
    thrust, attitude = thrust_and_attitude(np.zeros(3), MASS)
    assert thrust == pytest.approx(MASS * GRAVITY, abs=1e-12)
    np.testing.assert_allclose(attitude, [0.0, 0.0], atol=1e-15)


# --- batting reference, "consistent" -----------------------------------------

def test_consistent_reaches_the_terminal_state_at_T(consistent):
    """At T: position = terminal CoM position, velocity = Eq. 32's racket
    velocity vector, attitude = the Eq. 32 angles. Polynomial evaluation,
    so 1e-9."""
    np.testing.assert_allclose(consistent.position.value(T).ravel(),
                               TERMINAL.position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(consistent.velocity.value(T).ravel(),
                               TERMINAL.racket_velocity, rtol=0, atol=1e-9)
    np.testing.assert_allclose(consistent.attitude.value(T).ravel(),
                               [TERMINAL.phi, TERMINAL.theta], rtol=0,
                               atol=1e-9)


def test_consistent_segment_two_is_constant_and_obeys_eq2(consistent):
    """On [t1, T + extension] attitude and thrust are constant, the
    attitude is the racket normal's, and the acceleration they produce
    under Eq. 2 is the position's second derivative (paper-notes item 4).
    The thrust is the one that leaves no velocity along the normal at t1.
    All exact algebra on polynomials, so 1e-9."""
    times = np.linspace(T1 + 1e-6, T + EXTENSION - 1e-6, 23)
    ff = np.array([consistent.feedforward(t) for t in times])
    np.testing.assert_allclose(ff, np.tile(ff[0], (len(times), 1)), rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(ff[0, 1:], [TERMINAL.phi, TERMINAL.theta],
                               rtol=0, atol=1e-9)
    for t in times:
        np.testing.assert_allclose(_eq2_of_feedforward(consistent, t),
                                   consistent.acceleration_at(t), rtol=0,
                                   atol=1e-9)
    v1 = consistent.velocity.value(T1).ravel()
    assert v1 @ TERMINAL.body_z == pytest.approx(0.0, abs=1e-9)


def test_consistent_is_continuous_at_t1(consistent):
    """Segment one's end and segment two's start agree in position,
    velocity and acceleration (the quintic's end condition); 1e-9."""
    assert consistent.position.get_segment_times()[1] == pytest.approx(
        T1, abs=1e-12)
    left = consistent.position.slice(0, 1)
    right = consistent.position.slice(1, 1)
    for a, b in zip(_derivatives(left, T1), _derivatives(right, T1)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


@pytest.mark.parametrize("variant", ["consistent", "paper"])
def test_starts_at_the_given_state(variant, consistent, paper):
    """At the start time the reference is at the given position and
    velocity, with zero acceleration (a hovering start); 1e-12."""
    ref = consistent if variant == "consistent" else paper
    p, v, a = _derivatives(ref.position, START_TIME)
    np.testing.assert_allclose(p, START_POSITION, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v, START_VELOCITY, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a, np.zeros(3), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref.velocity.value(START_TIME).ravel(),
                               START_VELOCITY, rtol=0, atol=1e-12)


@pytest.mark.parametrize("variant", ["consistent", "paper"])
def test_starts_at_a_given_acceleration(variant):
    """`start` is a full (position, velocity, acceleration) triple, as a
    replan from the current reference needs: a reference from a non-zero
    acceleration starts with it (1e-9), its feed-forward there is Eq. 2
    inverted from it (1e-9), it is continuous at t1 and still reaches
    the same terminal state at T as the one from rest (1e-9), and the
    start acceleration really changes segment one."""
    accel = np.array([1.2, -0.8, 2.5])
    ref = _batting(variant, start_acceleration=accel)
    rest = _batting(variant)
    p, v, a = _derivatives(ref.position, START_TIME)
    np.testing.assert_allclose(p, START_POSITION, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v, START_VELOCITY, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a, accel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref.acceleration_at(START_TIME), accel,
                               rtol=0, atol=1e-9)
    thrust, attitude = thrust_and_attitude(accel, MASS)
    np.testing.assert_allclose(ref.feedforward(START_TIME),
                               [thrust, *attitude], rtol=0, atol=1e-9)
    left = ref.position.slice(0, 1)
    right = ref.position.slice(1, 1)
    for x, y in zip(_derivatives(left, T1), _derivatives(right, T1)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9)
    for t in (T1, T, T + EXTENSION):
        np.testing.assert_allclose(ref.position.value(t).ravel(),
                                   rest.position.value(t).ravel(), rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(ref.velocity.value(t).ravel(),
                                   rest.velocity.value(t).ravel(), rtol=0,
                                   atol=1e-9)
    mid = 0.5 * (START_TIME + T1)
    assert np.linalg.norm(ref.position.value(mid).ravel()
                          - rest.position.value(mid).ravel()) > 1e-3


def _second_derivative_bound(reference, start, end, mass=MASS):
    """max |f''| over [start, end] of the exact (Eq. 2 inverted) thrust and
    attitude, by central differences on a 1 ms grid."""
    h = 1e-3

    def exact(t):
        thrust, attitude = thrust_and_attitude(reference.acceleration_at(t),
                                               mass)
        return np.concatenate([[thrust], attitude])
    f = np.array([exact(t) for t in np.arange(start, end + h / 2, h)])
    second = (f[2:] - 2 * f[1:-1] + f[:-2]) / h**2
    return np.abs(second).max(axis=0), f[:, 0].max()


def test_consistent_segment_one_feedforward_reproduces_acceleration(
        consistent):
    """In segment one the feed-forward thrust and attitude are Eq. 2
    inverted from the quintic's acceleration, sampled every <= 5 ms and
    linearly interpolated. At the samples they reproduce the acceleration
    to 1e-9. Between samples the interpolation error of f is at most
    h^2/8 max|f''|; Eq. 2's acceleration moves by at most |dU|/m +
    (U/m)(|dphi| + |dtheta|), which bounds the acceleration error (1.5x
    margin for estimating max|f''| by differences)."""
    duration = T1 - START_TIME
    count = int(np.ceil(duration / _FEEDFORWARD_SAMPLE))
    h = duration / count
    nodes = START_TIME + np.arange(count) * h  # t1 itself is a break
    for t in nodes:
        np.testing.assert_allclose(_eq2_of_feedforward(consistent, t),
                                   consistent.acceleration_at(t), rtol=0,
                                   atol=1e-9)
    f2, thrust_max = _second_derivative_bound(consistent, START_TIME, T1)
    interp = h**2 / 8 * f2
    bound = 1.5 * (interp[0] / MASS
                   + thrust_max / MASS * (interp[1] + interp[2]))
    errors = [np.linalg.norm(_eq2_of_feedforward(consistent, t)
                             - consistent.acceleration_at(t))
              for t in nodes + h / 2]
    assert max(errors) <= bound
    # The bound is small: the feed-forward is good to a few mm/s^2.
    assert bound < 1e-2


# --- batting reference, "paper" (Eq. 19 as printed) --------------------------

def test_paper_segment_two_is_eq19(paper):
    """On [t1, T]: constant attitude (phi_d, theta_d), thrust m g + U10 with
    U10 = m z_dot(T) / tau, velocity (U10/m)(t - t1)[theta_d, -phi_d, 1]
    (from rest), position ending at the terminal CoM; 1e-9."""
    phi_d, theta_d = TERMINAL.phi, TERMINAL.theta
    u10 = MASS * TERMINAL.racket_velocity[2] / TAU
    shape = np.array([theta_d, -phi_d, 1.0])
    p1 = TERMINAL.position - 0.5 * u10 / MASS * TAU**2 * shape
    for t in np.linspace(T1 + 1e-6, T, 13):
        np.testing.assert_allclose(
            paper.feedforward(t), [MASS * GRAVITY + u10, phi_d, theta_d],
            rtol=0, atol=1e-9)
        np.testing.assert_allclose(paper.velocity.value(t).ravel(),
                                   u10 / MASS * (t - T1) * shape, rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(
            paper.position.value(t).ravel(),
            p1 + 0.5 * u10 / MASS * (t - T1)**2 * shape, rtol=0, atol=1e-9)
    np.testing.assert_allclose(paper.position.value(T).ravel(),
                               TERMINAL.position, rtol=0, atol=1e-9)
    assert paper.velocity.value(T)[2, 0] == pytest.approx(
        TERMINAL.racket_velocity[2], abs=1e-9)
    np.testing.assert_allclose(paper.velocity.value(T1).ravel(), 0.0,
                               atol=1e-9)


def test_paper_segment_two_is_inconsistent_with_eq2(paper, consistent):
    """Paper-notes item 4: the attitude and thrust of Eq. 19 do not
    produce Eq. 19's acceleration under Eq. 2. The horizontal gap is
    (U1/m) cos(phi) sin(theta) - (U10/m) theta ~ g theta, here over
    1 m/s^2 (theta ~ -0.16 rad); the consistent variant has none."""
    t = 0.5 * (T1 + T)
    gap = _eq2_of_feedforward(paper, t) - paper.acceleration_at(t)
    assert np.linalg.norm(gap[:2]) > 1.0
    assert gap[0] == pytest.approx(GRAVITY * TERMINAL.theta,
                                   abs=0.1 * GRAVITY * abs(TERMINAL.theta))
    assert gap[1] == pytest.approx(-GRAVITY * TERMINAL.phi,
                                   abs=0.1 * GRAVITY * abs(TERMINAL.phi))
    np.testing.assert_allclose(
        _eq2_of_feedforward(consistent, t), consistent.acceleration_at(t),
        rtol=0, atol=1e-9)


def test_paper_segment_one_meets_eq19_start(paper):
    """Segment one of the paper variant ends where Eq. 19 starts (at rest,
    with Eq. 19's acceleration), continuously; 1e-9."""
    left = paper.position.slice(0, 1)
    right = paper.position.slice(1, 1)
    for a, b in zip(_derivatives(left, T1), _derivatives(right, T1)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


# --- Reference accessors and the hold ----------------------------------------

def test_output_vector_and_feedforward_layout(consistent):
    """output_vector is [x, xd, y, yd, z, zd, phi, theta] and feedforward
    is [U1, phi, theta]: checked against the component trajectories."""
    for t in (0.3, T1 + 0.1, T):
        p = consistent.position.value(t).ravel()
        v = consistent.velocity.value(t).ravel()
        att = consistent.attitude.value(t).ravel()
        thrust = consistent.thrust.value(t).ravel()
        np.testing.assert_array_equal(
            consistent.output_vector(t),
            [p[0], v[0], p[1], v[1], p[2], v[2], att[0], att[1]])
        np.testing.assert_array_equal(consistent.feedforward(t),
                                      [thrust[0], att[0], att[1]])
    # And the pieces are what they claim to be: velocity = d position/dt.
    np.testing.assert_allclose(consistent.velocity.value(0.3).ravel(),
                               consistent.position.EvalDerivative(0.3, 1)
                               .ravel(), rtol=0, atol=1e-12)


def test_position_held_after_the_last_segment(consistent):
    """After T + extension the position stays where segment two ended,
    the velocity is zero and the feed-forward keeps its last value."""
    end = T + EXTENSION
    last = consistent.position.slice(1, 1).value(end).ravel()
    ff_end = consistent.feedforward(end)
    for t in (end + 0.01, end + 1.0, end + 50.0):
        np.testing.assert_allclose(consistent.position.value(t).ravel(),
                                   last, rtol=0, atol=1e-12)
        np.testing.assert_allclose(consistent.velocity.value(t).ravel(),
                                   0.0, atol=1e-12)
        np.testing.assert_allclose(consistent.feedforward(t), ff_end,
                                   rtol=0, atol=1e-12)


# --- return and hover --------------------------------------------------------

def test_return_reference_from_state_to_rest_at_home():
    """The return starts at the given position, velocity and acceleration
    and ends at rest at home after `duration`, then holds there at hover
    thrust with level attitude; 1e-9."""
    start = (np.array([0.2, 0.5, 0.55]), np.array([0.05, 0.06, -0.3]),
             np.array([-1.5, 2.0, -0.7]))
    home = np.array([0.0, 0.0, 0.4])
    ref = return_reference(start_time=1.2, start=start, home=home,
                           duration=1.2, mass=MASS)
    for got, wanted in zip(_derivatives(ref.position, 1.2), start):
        np.testing.assert_allclose(got, wanted, rtol=0, atol=1e-9)
    for got, wanted in zip(_derivatives(ref.position.slice(0, 1), 2.4),
                           (home, np.zeros(3), np.zeros(3))):
        np.testing.assert_allclose(got, wanted, rtol=0, atol=1e-9)
    for t in (2.4 + 1e-6, 3.0, 10.0):
        np.testing.assert_allclose(ref.position.value(t).ravel(), home,
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(ref.feedforward(t),
                                   [MASS * GRAVITY, 0.0, 0.0], rtol=0,
                                   atol=1e-9)
    # Mid-way it is really moving (not a hold from the start).
    assert np.linalg.norm(ref.position.value(1.8).ravel() - home) > 0.05


def test_hover_reference_holds_position_at_hover_thrust():
    """Position constant, velocity zero, thrust m g, level attitude at all
    times from the start on; 1e-12."""
    p = [0.1, -0.2, 0.4]
    ref = hover_reference(p, 0.5, MASS)
    for t in (0.5, 0.77, 3.0, 99.0, 150.0):
        np.testing.assert_allclose(
            ref.output_vector(t), [0.1, 0, -0.2, 0, 0.4, 0, 0, 0], rtol=0,
            atol=1e-12)
        np.testing.assert_allclose(ref.feedforward(t),
                                   [MASS * GRAVITY, 0.0, 0.0], rtol=0,
                                   atol=1e-12)
