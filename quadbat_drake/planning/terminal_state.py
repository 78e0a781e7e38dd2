"""The quadrotor's terminal state at the batting point (Eq. 32)."""

from dataclasses import dataclass, field

import numpy as np

from quadbat_drake.plants.ball_model import PlaneCrossing
from quadbat_drake.scenario import RacketParams


@dataclass(frozen=True)
class TerminalState:
    """What the quadrotor must reach at the batting time T.

    `normal` is Eq. 32's n = (v- - v+)/|v- - v+|, pointing into the racket
    (paper-notes item 5); the racket's own normal, the body z axis, is -n.
    """
    time: float  # s, batting time T
    ball_position: np.ndarray  # m, r_b^- (ball centre at the bat)
    ball_velocity_before: np.ndarray  # m/s, v^-
    ball_velocity_after: np.ndarray  # m/s, v^+
    normal: np.ndarray  # n of Eq. 32
    normal_speed: float  # m/s, racket speed along n (Eq. 32, 2nd line)
    phi: float  # rad, sin^-1(n2)
    theta: float  # rad, tan^-1(n1/n3)
    position: np.ndarray  # m, quadrotor CoM at T
    # m/s, the racket's velocity across n at T: the frictionless impact
    # does not see it, so the planner chooses it (zero from Eq. 32).
    tangential_velocity: np.ndarray = field(
        default_factory=lambda: np.zeros(3))

    @property
    def body_z(self) -> np.ndarray:
        """Racket normal (body z axis) at T."""
        return -self.normal

    @property
    def racket_velocity(self) -> np.ndarray:
        """Racket velocity at T (m/s): the normal speed times n, plus the
        chosen tangential velocity."""
        return self.normal_speed * self.normal + self.tangential_velocity


def terminal_state(crossing: PlaneCrossing, velocity_after,
                   racket: RacketParams, ball_radius: float) -> TerminalState:
    """Eq. 32 for a ball crossing the batting plane and the velocity it must
    leave with. Eq. 32 places the racket at r_b^-; here the racket centre is
    placed one ball radius below the ball centre along the racket normal,
    and the CoM `racket.offset` below that."""
    v_before = np.asarray(crossing.velocity, dtype=float)
    v_after = np.asarray(velocity_after, dtype=float)
    beta = racket.restitution
    n = (v_before - v_after) / np.linalg.norm(v_before - v_after)
    speed = float((beta * v_before + v_after) @ n / (1 + beta))
    phi = float(np.arcsin(n[1]))
    theta = float(np.arctan(n[0] / n[2]))
    body_z = -n
    position = crossing.position - (ball_radius + racket.offset) * body_z
    return TerminalState(
        time=crossing.time, ball_position=np.asarray(crossing.position),
        ball_velocity_before=v_before, ball_velocity_after=v_after,
        normal=n, normal_speed=speed, phi=phi, theta=theta,
        position=position)
