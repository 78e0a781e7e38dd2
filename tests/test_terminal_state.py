"""Terminal state at the batting point (planning/terminal_state.py): Eq. 32
worked by hand for a made-up crossing, the angles against the body z axis
of Eq. 2, and the impact law the terminal state is meant to satisfy."""

import numpy as np
import pytest

from quadbat_drake.planning.terminal_state import terminal_state
from quadbat_drake.plants.ball_model import PlaneCrossing
from quadbat_drake.scenario import RacketParams

BALL_RADIUS = 0.010  # m
RACKET = RacketParams(restitution=0.7, offset=0.05)
# A made-up crossing: the ball comes down through z = 0.6 at 1.25 s.
CROSSING = PlaneCrossing(1.25, np.array([0.3, -0.2, 0.6]),
                         np.array([1.2, 0.5, -5.5]))
V_PLUS = np.array([-0.6, 0.9, 3.5])  # m/s, wanted velocity after the bat


def _body_z(phi, theta):
    """Body z axis in the inertial frame for yaw 0: the direction of the
    thrust in Eq. 2."""
    return np.array([np.cos(phi) * np.sin(theta), -np.sin(phi),
                     np.cos(phi) * np.cos(theta)])


def _bounce(v_ball, racket_velocity, racket_normal, restitution):
    """Frictionless impact with a coefficient of restitution: the velocity
    relative to the racket keeps its tangential part and has its normal
    part reversed and scaled by the COR."""
    relative = v_ball - racket_velocity
    normal = relative @ racket_normal
    return v_ball - (1 + restitution) * normal * racket_normal


def test_eq32_by_hand():
    """n, normal speed, phi, theta and the CoM position for a made-up
    crossing, written out from Eq. 32 (and the racket-offset placement);
    all closed-form, so 1e-12."""
    ts = terminal_state(CROSSING, V_PLUS, RACKET, BALL_RADIUS)
    v_minus = CROSSING.velocity
    beta = 0.7
    diff = v_minus - V_PLUS
    n = diff / np.sqrt(diff @ diff)
    speed = (beta * v_minus + V_PLUS) @ n / (1 + beta)
    # Numbers for this crossing, so that a sign slip shows up plainly.
    assert n[2] < -0.9
    np.testing.assert_allclose(ts.normal, n, rtol=0, atol=1e-12)
    assert ts.normal_speed == pytest.approx(speed, abs=1e-12)
    assert ts.theta == pytest.approx(np.arctan(n[0] / n[2]), abs=1e-12)
    assert ts.phi == pytest.approx(np.arcsin(n[1]), abs=1e-12)
    np.testing.assert_allclose(ts.body_z, -n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ts.racket_velocity, speed * n, rtol=0,
                               atol=1e-12)
    assert ts.time == 1.25
    np.testing.assert_array_equal(ts.ball_position, CROSSING.position)
    np.testing.assert_array_equal(ts.ball_velocity_before, v_minus)
    np.testing.assert_array_equal(ts.ball_velocity_after, V_PLUS)
    expected = CROSSING.position - (BALL_RADIUS + 0.05) * (-n)
    np.testing.assert_allclose(ts.position, expected, rtol=0, atol=1e-12)
    # The CoM is below the ball (the racket is on top of the quadrotor),
    # one ball radius plus the racket offset away.
    assert ts.position[2] < CROSSING.position[2]
    assert np.linalg.norm(CROSSING.position - ts.position) == \
        pytest.approx(BALL_RADIUS + 0.05, abs=1e-12)


def test_eq32_angles_give_the_racket_normal_as_body_z():
    """The Eq. 32 angles (phi = asin n2, theta = atan(n1/n3)) put the body
    z axis of Eq. 2 (yaw 0) on -n: the attitude and the normal agree
    (paper-notes item 5). Seeded random downward-incoming balls; 1e-12."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        v_minus = rng.uniform([-2, -2, -7], [2, 2, -3])
        v_plus = rng.uniform([-2, -2, 2], [2, 2, 6])
        ts = terminal_state(PlaneCrossing(1.0, np.zeros(3), v_minus),
                            v_plus, RACKET, BALL_RADIUS)
        np.testing.assert_allclose(_body_z(ts.phi, ts.theta), ts.body_z,
                                   rtol=0, atol=1e-12)
        assert ts.body_z[2] > 0  # the racket faces up


@pytest.mark.parametrize("restitution", [0.5, 0.7, 1.0])
def test_racket_at_terminal_state_sends_the_ball_off_with_v_plus(
        restitution):
    """The point of Eq. 32: a racket with normal body_z moving with
    racket_velocity (normal speed times n), hit by a ball arriving with
    v-, returns it with exactly v+ under the frictionless COR law. Seeded
    random v-, v+; the law and Eq. 32 are exact algebra, so 1e-12."""
    racket = RacketParams(restitution=restitution,
                          rim_restitution=min(0.5, restitution))
    rng = np.random.default_rng(7)
    for _ in range(10):
        v_minus = rng.uniform([-3, -3, -8], [3, 3, -2])
        v_plus = rng.uniform([-3, -3, 1], [3, 3, 6])
        ts = terminal_state(PlaneCrossing(0.9, np.zeros(3), v_minus),
                            v_plus, racket, BALL_RADIUS)
        out = _bounce(v_minus, ts.racket_velocity, ts.body_z, restitution)
        np.testing.assert_allclose(out, v_plus, rtol=0, atol=1e-12)


def test_a_racket_at_rest_would_not_give_v_plus():
    """Control for the test above: the racket's own motion matters here
    (the normal speed is far from zero), so the impact law really checks
    the speed line of Eq. 32 and not only the normal's direction."""
    ts = terminal_state(CROSSING, V_PLUS, RACKET, BALL_RADIUS)
    out = _bounce(CROSSING.velocity, np.zeros(3), ts.body_z, 0.7)
    assert abs(ts.normal_speed) > 0.1
    assert np.linalg.norm(out - V_PLUS) > 0.1
