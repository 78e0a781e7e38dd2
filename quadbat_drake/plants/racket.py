"""Racket geometry and restitution: a disc fixed to the quadrotor body."""

import numpy as np

from quadbat_drake.quadrotor_model import angular_velocity, body_rotation
from quadbat_drake.scenario import RacketParams
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
)


class Racket:
    """A disc of `radius` m centred `offset` m along body z from the CoM,
    with body z as its normal. Its COR falls quadratically with the
    distance from the centre, from `restitution` to `rim_restitution`
    (the trend of Fig. 6)."""

    def __init__(self, params: RacketParams):
        self.params = params

    def frame(self, quadrotor_state):
        """(centre (m), rotation R_WB) of the racket in the inertial frame."""
        q = np.asarray(quadrotor_state)
        R = body_rotation(*q[QUADROTOR_ATTITUDE])
        return q[QUADROTOR_POSITION] + self.params.offset * R[:, 2], R

    def point_velocity(self, quadrotor_state, point) -> np.ndarray:
        """Inertial velocity (m/s) of the racket's material point `point`."""
        q = np.asarray(quadrotor_state)
        return q[QUADROTOR_VELOCITY] + np.cross(
            angular_velocity(q), point - q[QUADROTOR_POSITION])

    def restitution(self, radial_distance: float) -> float:
        """COR at `radial_distance` m from the racket's centre."""
        p = self.params
        s = min(radial_distance / p.radius, 1.0)
        return p.restitution - (p.restitution - p.rim_restitution) * s * s
