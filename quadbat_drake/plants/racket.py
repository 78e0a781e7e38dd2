"""Racket geometry and restitution: a disc fixed to the quadrotor body."""

import numpy as np

from quadbat_drake.scenario import RacketParams


def body_rotation(phi, theta, psi) -> np.ndarray:
    """R_WB for Z-Y-X Euler angles: R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def angular_velocity(quadrotor_state) -> np.ndarray:
    """Angular velocity (rad/s, inertial frame) from Euler angle rates."""
    _, theta, psi = quadrotor_state[3:6]
    phi_dot, theta_dot, psi_dot = quadrotor_state[9:12]
    return np.array([
        np.cos(psi) * np.cos(theta) * phi_dot - np.sin(psi) * theta_dot,
        np.sin(psi) * np.cos(theta) * phi_dot + np.cos(psi) * theta_dot,
        -np.sin(theta) * phi_dot + psi_dot,
    ])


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
        R = body_rotation(*q[3:6])
        return q[:3] + self.params.offset * R[:, 2], R

    def point_velocity(self, quadrotor_state, point) -> np.ndarray:
        """Inertial velocity (m/s) of the racket's material point `point`."""
        q = np.asarray(quadrotor_state)
        return q[6:9] + np.cross(angular_velocity(q), point - q[:3])

    def restitution(self, radial_distance: float) -> float:
        """COR at `radial_distance` m from the racket's centre."""
        p = self.params
        s = min(radial_distance / p.radius, 1.0)
        return p.restitution - (p.restitution - p.rim_restitution) * s * s
