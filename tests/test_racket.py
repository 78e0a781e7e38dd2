"""Tests of the racket (plants/racket.py): the velocity of a point of the
racket is the derivative of its position, and the restitution falls from
the centre's to the rim's."""

import numpy as np
import pytest

from helpers.ball_plant import _quadrotor_state
from quadbat_drake.plants.racket import Racket, body_rotation
from quadbat_drake.scenario import RacketParams
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_POSE,
    QUADROTOR_POSITION,
    QUADROTOR_RATES,
)


def test_racket_point_velocity_is_the_derivative_of_the_point():
    """Racket.point_velocity (CoM velocity plus omega x r, omega from the
    Z-Y-X Euler rates) equals the central difference of a body-fixed
    point x(t) + R(t) b at a general attitude and rates. h = 1e-5 s keeps
    truncation and round-off below 1e-9 m/s; 1e-7 is asserted."""
    q = _quadrotor_state(position=(0.3, -0.2, 0.5), angles=(0.3, -0.4, 1.1),
                         velocity=(0.5, -1.0, 2.0), rates=(2.0, -3.0, 4.0))
    body_point = np.array([0.02, -0.04, 0.05])
    racket = Racket(RacketParams())

    def point(t):
        q_t = q[QUADROTOR_POSE] + t * q[QUADROTOR_RATES]
        return q_t[QUADROTOR_POSITION] \
            + body_rotation(*q_t[QUADROTOR_ATTITUDE]) @ body_point

    h = 1e-5
    expected = (point(h) - point(-h)) / (2.0 * h)
    np.testing.assert_allclose(racket.point_velocity(q, point(0.0)),
                               expected, rtol=0, atol=1e-7)


def test_restitution_falls_from_centre_to_rim():
    """Racket.restitution: 0.7 at the centre, 0.5 at and beyond the rim,
    quadratic and decreasing in between (the Fig. 6 trend)."""
    params = RacketParams()
    racket = Racket(params)
    radii = np.linspace(0.0, params.radius, 14)
    values = np.array([racket.restitution(r) for r in radii])
    assert values[0] == params.restitution == 0.7
    assert values[-1] == pytest.approx(params.rim_restitution, abs=1e-15)
    assert racket.restitution(2.0 * params.radius) == pytest.approx(
        params.rim_restitution, abs=1e-15)
    assert np.all(np.diff(values) < 0)
    np.testing.assert_allclose(
        values, 0.7 - 0.2 * (radii / params.radius) ** 2, rtol=1e-12)
